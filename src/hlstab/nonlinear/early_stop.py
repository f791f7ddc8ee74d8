"""The early stop of the batched integrator (`hlstab.nonlinear.batch`; docs/model.md
section 12): decisions on windows of fixed length in time, so that the kernel's ``block``
changes no outcome, and ``decays`` only where the linearised integrated equations are
stable with a margin (`linear_abscissa`, `decay_allowed`), so that a deviation that has
dipped and would grow again is not stopped.  A test runs grids with and without early stop
at several blocks, linearly unstable points included: same outcomes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .batch_kernel import COLLIDED, LOST, RUNNING, STOPPED
from .classify import Cycle, classify, upward_crossings
from .outcomes import OUTCOME_CODES

if TYPE_CHECKING:
    from .batch import BatchSettings, GuidewayModes
    from .plant import Plant

__all__ = ["Monitor", "cycle_means", "decay_allowed", "early_stop", "linear_abscissa"]

Float = NDArray[np.float64]


def linear_abscissa(plant: Plant, modes: GuidewayModes, gains: Float) -> Float:
    """The spectral abscissa (1/s) of the integrated equations linearised about the
    equilibrium, per gain pair ``gains[i] = (Kp, Kd)``: the largest real part of the
    eigenvalues of their Jacobian (docs/model.md sections 6, 8: the state-space guideway
    instead of the exact receptance, so it is the linear verdict of the model integrated).

    With ``ke = 2 C b`` (``dF = ke d eta``): ``xi_j' = p_j xi_j - ke eta``,
    ``z' = vz``, ``vz' = ke eta / M``, ``2 C eta' = (Kp - R b) dD + Kd dD' - R Delta_ss eta``,
    ``dD = Re(a . xi) - z``, ``dD' = Re(ap . xi) - SR ke eta - vz`` (``a = c r``,
    ``ap = c r p``, ``SR`` the direct term).  A real pole has one real state, a pair two.
    """
    g = np.atleast_2d(np.asarray(gains, dtype=float))
    real = modes.p.imag == 0.0
    rows_w, rows_wp, blocks = [], [], []
    for j in range(modes.p.size):
        p, a, ap = modes.p[j], modes.a[j], modes.ap[j]
        if real[j]:
            blocks.append(np.array([[p.real]]))
            rows_w.append([a.real])
            rows_wp.append([ap.real])
        else:
            blocks.append(np.array([[p.real, -p.imag], [p.imag, p.real]]))
            rows_w.append([a.real, -a.imag])
            rows_wp.append([ap.real, -ap.imag])
    nm = sum(b.shape[0] for b in blocks)
    n = nm + 3
    iz, iv, ie = nm, nm + 1, nm + 2
    ke = 2.0 * plant.C * plant.b
    A = np.zeros((n, n))
    k = 0
    cw, cwp = np.zeros(n), np.zeros(n)  # dD and dD' as rows over the state
    for b, rw, rwp in zip(blocks, rows_w, rows_wp, strict=True):
        m = b.shape[0]
        A[k:k + m, k:k + m] = b
        A[k, ie] = -ke  # the force drives the real part of every mode
        cw[k:k + m], cwp[k:k + m] = rw, rwp
        k += m
    cw[iz] = -1.0
    cwp[iv] = -1.0
    cwp[ie] = -modes.direct * ke
    A[iz, iv] = 1.0
    A[iv, ie] = ke / plant.M
    J = np.broadcast_to(A, (g.shape[0], n, n)).copy()
    rb = plant.R * plant.b
    J[:, ie, :] = ((g[:, :1] - rb) * cw[None, :] + g[:, 1:2] * cwp[None, :]) / (2.0 * plant.C)
    J[:, ie, ie] -= plant.R * plant.gap / (2.0 * plant.C)
    ev = np.linalg.eigvals(J)
    return np.asarray(ev.real.max(axis=1), dtype=np.float64)


def decay_allowed(abscissa: Float, settings: BatchSettings) -> NDArray[np.bool_]:
    """Where an early stop may call a point ``decays``: the equilibrium is linearly stable
    (`linear_abscissa` below zero) and decays fast enough that `classify`'s end windows,
    ``0.1 duration`` apart, would see the deviation shrink by more than twice the settle
    tolerance.  Elsewhere (unstable, marginal, too slow) the point runs to the end: a
    deviation that has dipped can grow again, and a full run would see it do so."""
    limit = math.log1p(-min(2.0 * settings.settle_tolerance, 0.5)) / (0.1 * settings.duration)
    return np.asarray(np.isfinite(abscissa) & (abscissa < limit))


@dataclass
class Monitor:
    """Early-stop bookkeeping of one chunk: the statistics of the completed windows (fixed
    length in time, aligned at ``t = 0``; `early_stop`)."""

    cols: int  # samples per window
    done: int  # windows evaluated so far
    dev0: Float
    prev_dev: Float
    prev_half: Float
    prev_mean: Float
    count: NDArray[np.int64]
    decided: NDArray[np.int8]
    n_valid: NDArray[np.int64]
    cycles: dict[int, Cycle]
    may_decay: NDArray[np.bool_]
    settings: BatchSettings
    gap: float  # nominal gap (m)


def cycle_means(seg: Float) -> tuple[Float, NDArray[np.int64]]:
    """Per row: the mean over whole cycles (first to last upward crossing of the row's mean)
    and the number of upward crossings; the plain mean where there are fewer than two."""
    plain = seg.mean(axis=1)
    up = upward_crossings(seg, plain)
    ups = up.sum(axis=1)
    n = up.shape[1]
    first = np.argmax(up, axis=1)
    last = n - 1 - np.argmax(up[:, ::-1], axis=1)
    csum = np.concatenate([np.zeros((seg.shape[0], 1)), np.cumsum(seg, axis=1)], axis=1)
    rows = np.arange(seg.shape[0])
    count = np.maximum(last - first, 1)
    whole = (csum[rows, last + 1] - csum[rows, first + 1]) / count
    return np.where(ups >= 2, whole, plain), ups


def early_stop(mon: Monitor, hist: Float, filled: int, status: NDArray[np.int8],
                events: Float) -> None:
    """Evaluate every window completed by column ``filled`` (in order) and stop the points
    whose outcome is certain at its end.

    Decisions are taken at window ends only, on points alive there (running, or with an
    event after that window): so they do not depend on ``block``.  ``decays``: the
    deviation's maximum over the window is below ``decay_ratio`` of the first window's and
    below the previous window's, at a point where `decay_allowed`.  ``limit_cycle``:
    half range and whole-cycle mean changed by less than ``0.5 tol W / max(0.2 duration,
    W)`` (relative to the half range) over ``settle_blocks`` consecutive windows, at least
    three cycles in each, and `classify` calls the history so far a limit cycle.
    """
    s, gap, w = mon.settings, mon.gap, mon.cols
    tol_w = 0.5 * s.settle_tolerance * (w * s.output_step) / max(0.2 * s.duration, w * s.output_step)
    while (mon.done + 1) * w <= filled:
        k = mon.done
        mon.done += 1
        c0, c1 = k * w, (k + 1) * w
        ended = (status == COLLIDED) | (status == LOST)
        alive = np.nonzero((status == RUNNING) | (ended & (events[:, 2] > c1 + 1)))[0]
        if alive.size == 0:
            continue
        seg = hist[alive, c0 : c1 + 1]
        dev = np.abs(seg - gap).max(axis=1)
        half = 0.5 * (seg.max(axis=1) - seg.min(axis=1))
        mean, ups = cycle_means(seg)
        if k == 0:
            mon.dev0[alive] = dev
            mon.prev_dev[alive], mon.prev_half[alive], mon.prev_mean[alive] = dev, half, mean
            continue
        small = dev <= s.decay_ratio * mon.dev0[alive]
        decays = (small & ((dev < mon.prev_dev[alive]) | (dev == 0.0)) & mon.may_decay[alive])
        steady = (~small & (ups >= 3)
                  & (np.abs(half - mon.prev_half[alive]) <= tol_w * half)
                  & (np.abs(mean - mon.prev_mean[alive]) <= tol_w * half))
        mon.count[alive] = np.where(steady, mon.count[alive] + 1, 0)
        mon.prev_dev[alive], mon.prev_half[alive], mon.prev_mean[alive] = dev, half, mean
        stop = alive[decays]
        status[stop] = STOPPED
        mon.decided[stop] = OUTCOME_CODES["decays"]
        mon.n_valid[stop] = c1 + 1
        t = (s.output_step * np.arange(c1 + 1)).astype(np.float64)
        for i in alive[~decays & (mon.count[alive] >= s.settle_blocks)]:
            cy = classify(t, hist[i, : c1 + 1], gap, None, s.settle_tolerance)
            if cy.outcome == "limit_cycle":
                status[i] = STOPPED
                mon.decided[i] = OUTCOME_CODES["limit_cycle"]
                mon.n_valid[i] = c1 + 1
                mon.cycles[int(i)] = cy
