"""Batched nonlinear integrator: the outcome of many grid points at one speed (docs/model.md sec. 8, 12).

The equations are those of the fast solver (`hlstab.nonlinear.solvers.fast.FastSystem`):
the guideway is the stable rational fit ``G0hat(s) ~ sum_j r_j / (s - p_j)`` (one fit per
speed, `hlstab.nonlinear.rational.state_space_guideway`, shared by every point), here
in modal form: one complex state per real pole or conjugate pair,

    xi_j' = p_j xi_j + f,   f = M g - F,   w0 - w0_ss = sum_j c_j Re(r_j xi_j)

(``c_j`` = 1 for a real pole, 2 for a pair), so the response of the fit is unchanged; the
vehicle ``z = u - u_ss``, ``z' = u'``, ``u'' = -f / M``; the flux ``q = I / Delta`` with
``2 C q' = U - R q Delta``, ``F = C q^2``, ``U = Kp (Delta - Delta_ss) + Kd Delta' + U_ss``
(optionally ``|U| <= U_max``), ``Delta = Delta_ss + (w0 - w0_ss) - z``.

Scheme (chosen by measurement, docs/atlas.md): ETDRK4 of Cox & Matthews with a fixed step
``h``.  Its linear part is the diagonal ``p_j`` of the guideway modes, integrated exactly
(the fit's fast real poles, up to ~1e5 rad/s, are what makes the fast solver stiff); the
magnet states have no linear part, so for them the scheme is the classical RK4.  The rest
of the model is not stiff (the loop through the fast modes has a rate of order ``Kd b sum r``,
below 10 1/s).  Fourth order; the coefficients are evaluated with the contour integral of
Kassam & Trefethen where ``|p h|`` is small.

Events are located inside the step by linear interpolation and the step is re-taken up
to the event: the current reaching zero (``I >= 0``: the power stage is unidirectional;
``F = 0`` while it sits at zero, until the controller's voltage turns positive), the gap
closing (collision: time and impact speed) and the gap above ``max_gap`` (lost).

Every point runs its own loop (numba, ``prange`` over points; no reduction across points,
so the results do not depend on the number of threads).  The kernel runs ``block``
seconds at a time; the early stop is decided on windows of fixed length in time
(``window``, 1 s, aligned at ``t = 0``), whatever the block, so the block changes no
outcome: a point stops once its outcome is certain (collided, lost; decayed below
``1e-3`` of the first window's deviation and still shrinking, only where the linearised
integrated equations are stable with a margin, `decay_allowed`; or a cycle settled over
``settle_blocks`` consecutive windows that `hlstab.nonlinear.classify.classify` calls a
limit cycle); a point that reaches the end is classified by the fast solver's own
`classify` on its history, so the verdicts are those of ``hlstab simulate``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple, TypedDict, Unpack

import numba
import numpy as np
from numpy.typing import NDArray

from ..compiled import interruptible
from .batch_kernel import (
    B_,
    CM,
    COLLIDED,
    GAP,
    GMAX,
    LOST,
    M_,
    MG,
    R_,
    RUNNING,
    SR,
    STOPPED,
    UMAX,
    USS,
    advance,
    coefficients,
)
from .classify import classify, final_cycle
from .early_stop import Monitor, decay_allowed, early_stop, linear_abscissa
from .outcomes import FIGURES, OUTCOME_CODES, OUTCOMES
from .plant import resolve_max_gap

if TYPE_CHECKING:
    from ..model.guideway import Guideway
    from .plant import Plant
    from .rational import StateSpaceGuideway

Float = NDArray[np.float64]

__all__ = ["FIGURES", "OUTCOMES", "OUTCOME_CODES", "BatchPoints", "BatchResult", "BatchSettings",
           "BatchState", "GuidewayModes", "cycle_figures", "final_cycle", "initial_states",
           "linear_abscissa", "shared_band", "simulate_batch", "single_outcome"]


def single_outcome(verdict: str, stop: str | None) -> str:
    """The atlas outcome of a single run from ``classify``'s verdict and the run's stop reason.

    ``classify`` says ``grows`` for a lost vehicle and for an oscillation still
    growing at the end of the run; the atlas calls the first ``lost`` and the
    second ``unsettled`` (no outcome reached by the end of the run).
    """
    if stop == "collision" or verdict == "collision":
        return "collision"
    if stop == "lost":
        return "lost"
    if verdict == "grows":
        return "unsettled"
    return verdict


def cycle_figures(time: Float, gap: Float, force: Float, outcome: str) -> dict[str, float]:
    """``min_gap`` (m), ``max_force`` (N) and ``current_off_fraction`` of a run.

    For a limit cycle they are taken over its final cycle (`final_cycle`),
    the share of the period with the current at zero as the fraction of the
    cycle's samples with ``F = 0``; otherwise ``min_gap`` and ``max_force`` are
    over the whole run and ``current_off_fraction`` is ``nan``.
    """
    g = np.asarray(gap, dtype=float)
    F = np.asarray(force, dtype=float)
    if outcome == "limit_cycle":
        seg = final_cycle(time, g)
        if seg is not None:
            # samples [i0, i1] span the cycle; the extra sample after the crossing is left out
            s2 = slice(seg.start, seg.stop - 1)
            return {"min_gap": float(g[seg].min()), "max_force": float(F[seg].max()),
                    "current_off_fraction": float(np.mean(F[s2] == 0.0))}
    return {"min_gap": float(g.min()) if g.size else math.nan,
            "max_force": float(F.max()) if F.size else math.nan,
            "current_off_fraction": math.nan}


# --------------------------------------------------------------------------- driver

@dataclass
class GuidewayModes:
    """The state-space guideway in modal form (module docstring): poles ``p``, residues ``r``
    and weights ``c`` (1 for a real pole, 2 for a conjugate pair, upper member kept)."""

    p: NDArray[np.complex128]
    r: NDArray[np.complex128]
    c: Float
    direct: float

    @classmethod
    def from_state_space(cls, guideway: StateSpaceGuideway) -> GuidewayModes:
        poles = np.asarray(guideway.poles, dtype=np.complex128)
        res = np.asarray(guideway.residues, dtype=np.complex128)
        keep = poles.imag >= 0.0
        c = np.where(poles[keep].imag > 0.0, 2.0, 1.0)
        return cls(p=poles[keep], r=res[keep], c=c, direct=float(np.real(res.sum())))

    @property
    def a(self) -> NDArray[np.complex128]:
        return self.c * self.r

    @property
    def ap(self) -> NDArray[np.complex128]:
        return self.c * self.r * self.p


@dataclass
class BatchState:
    """The state of every point of a batch: modes ``xi`` (complex, points x modes), the
    vehicle ``z = u - u_ss`` (m) and ``vz = u'`` (m/s), ``eta = q - b`` (A/m), and whether
    the current flows (``on``)."""

    xi: NDArray[np.complex128]
    z: Float
    vz: Float
    eta: Float
    on: NDArray[np.bool_]

    def take(self, idx: NDArray[np.intp]) -> BatchState:
        return BatchState(self.xi[idx].copy(), self.z[idx].copy(), self.vz[idx].copy(),
                          self.eta[idx].copy(), self.on[idx].copy())


@dataclass
class BatchResult:
    """Per-point outcomes (codes of `OUTCOMES`) and figures (`FIGURES`, SI, ``nan``
    where they do not apply), the end state of every point and run statistics."""

    outcome: NDArray[np.int8]
    figures: dict[str, Float]
    end: BatchState
    stats: dict[str, float] = field(default_factory=dict)

    def __getattr__(self, name: str) -> Float:
        figs = self.__dict__.get("figures", {})
        if name in figs:
            return figs[name]
        raise AttributeError(name)

    @property
    def outcome_names(self) -> list[str]:
        return [OUTCOMES[int(k)] for k in self.outcome]


@dataclass(frozen=True)
class BatchSettings:
    """Run settings of a batch (SI).

    ``duration``, ``output_step`` (the history's sample spacing, as the fast solver's),
    ``steps_per_output`` (grid steps per sample: ``h = output_step / steps_per_output``),
    ``max_gap`` (``None``: 20 x the nominal gap), ``settle_tolerance`` (as
    `classify`), ``block`` (s: how long the compiled kernel runs between returns to
    Python; it changes no outcome and no figure), ``window`` (s: the fixed length of the
    early-stop windows, aligned at ``t = 0``), ``settle_blocks`` (consecutive settled
    windows for an early stop of a cycle), ``decay_ratio`` (deviation below this share of
    that of the first window: decayed), ``early_stop``, ``max_points`` (points integrated
    together: bounds the history memory).
    """

    duration: float = 30.0
    output_step: float = 1e-3
    steps_per_output: int = 1
    max_gap: float | None = None
    settle_tolerance: float = 0.01
    block: float = 1.0
    settle_blocks: int = 4
    decay_ratio: float = 1e-3
    early_stop: bool = True
    max_points: int = 256
    current_offset: float = 0.0
    window: float = 1.0

    def check(self) -> None:
        if not self.duration > 0 or not self.output_step > 0 or self.output_step > self.duration:
            raise ValueError("duration and output_step must be > 0, output_step <= duration")
        if self.steps_per_output < 1 or self.settle_blocks < 1 or self.max_points < 1:
            raise ValueError("steps_per_output, settle_blocks and max_points must be >= 1")
        if not (self.block > 0 and self.window > 0):
            raise ValueError("block and window must be > 0")


def _plant_vector(plant: Plant, modes: GuidewayModes, max_gap: float) -> Float:
    prm = np.zeros(10)
    prm[M_], prm[CM], prm[R_], prm[GAP] = plant.M, plant.C, plant.R, plant.gap
    prm[MG], prm[B_], prm[USS] = plant.weight, plant.b, plant.U_ss
    prm[UMAX] = plant.U_max if math.isfinite(plant.U_max) else 1e300
    prm[GMAX], prm[SR] = max_gap, modes.direct
    return prm


def initial_states(plant: Plant, modes: GuidewayModes, gains: Float, offsets: tuple[Float, Float],
                   current_offset: float = 0.0) -> BatchState:
    """The fast solver's initial state (``FastSystem.initial_state``) for every point, from
    its ``offsets = (gap_offset, velocity_offset)``."""
    gap_offset, velocity_offset = offsets
    P = len(gap_offset)
    q0 = (plant.I_ss + current_offset) / (plant.gap + gap_offset)
    eta = q0 - plant.b
    z = -np.asarray(gap_offset, dtype=float)
    vz = np.asarray(velocity_offset, dtype=float).copy()
    # voltage with the current at zero, beam at rest: Dp = -u'
    U_off = gains[:, 0] * gap_offset + gains[:, 1] * (-vz + modes.direct * plant.weight) + plant.U_ss
    on = (q0 > 0) | (U_off > 0)
    return BatchState(np.zeros((P, modes.p.size), np.complex128), z, vz, eta, on)


class BatchPoints(NamedTuple):
    """The points of a batch: gains ``Kp`` (V/m), ``Kd`` (V s/m) and the initial
    ``gap_offset`` (m) and ``velocity_offset`` (m/s), arrays or scalars (broadcast to
    ``Kp``'s size)."""

    Kp: Float | float
    Kd: Float | float
    gap_offset: Float | float = 1e-3
    velocity_offset: Float | float = 0.0


class BatchOptions(TypedDict, total=False):
    """Keyword options of `simulate_batch`: ``start`` (given initial states instead of
    the offsets: continuation) and ``threads`` (numba threads; the results do not depend
    on them)."""

    start: BatchState | None
    threads: int | None


def simulate_batch(plant: Plant, guideway: StateSpaceGuideway, points: BatchPoints,
                   settings: BatchSettings | None = None,
                   **options: Unpack[BatchOptions]) -> BatchResult:
    """Run every point ``(Kp[i], Kd[i], gap_offset[i], velocity_offset[i])`` of ``points``
    on one plant (``plant.Kp``, ``plant.Kd`` are not used) and one state-space guideway and
    classify it.

    ``options`` (`BatchOptions`): ``start`` replaces the initial offsets by given
    states (continuation); ``threads``.  Points are integrated ``settings.max_points`` at a
    time.
    """
    settings = settings or BatchSettings()
    settings.check()
    start, threads = options.get("start"), options.get("threads")
    Kp = np.atleast_1d(np.asarray(points.Kp, dtype=float))
    P = Kp.size
    Kd = np.broadcast_to(np.asarray(points.Kd, dtype=float), (P,))
    g0 = np.broadcast_to(np.asarray(points.gap_offset, dtype=float), (P,)).copy()
    v0 = np.broadcast_to(np.asarray(points.velocity_offset, dtype=float), (P,)).copy()
    if np.any(plant.gap + g0 <= 0):
        raise ValueError("gap_offset closes the gap before the run starts")
    if threads is not None:
        numba.set_num_threads(max(1, min(int(threads), getattr(numba.config, "NUMBA_NUM_THREADS", 1))))
    modes = GuidewayModes.from_state_space(guideway)
    gains = np.column_stack([Kp, Kd])
    state = start if start is not None else initial_states(plant, modes, gains, (g0, v0),
                                                           settings.current_offset)
    outcome = np.zeros(P, np.int8)
    figures = {name: np.full(P, math.nan) for name, _, _ in FIGURES}
    end = BatchState(state.xi.copy(), state.z.copy(), state.vz.copy(), state.eta.copy(),
                     state.on.copy())
    for lo in range(0, P, settings.max_points):
        idx = np.arange(lo, min(P, lo + settings.max_points))
        sub = _run_chunk(plant, modes, gains[idx], state.take(idx), settings)
        outcome[idx] = sub.outcome
        for name in figures:
            figures[name][idx] = sub.figures[name]
        end.xi[idx], end.z[idx], end.vz[idx] = sub.end.xi, sub.end.z, sub.end.vz
        end.eta[idx], end.on[idx] = sub.end.eta, sub.end.on
    return BatchResult(outcome=outcome, figures=figures, end=end)


def _initial_sample(modes: GuidewayModes, plant: Plant, xi: NDArray[np.complex128], mag: Float,
                    on: NDArray[np.bool_]) -> tuple[Float, Float]:
    w = (xi * modes.a).real.sum(axis=1)
    D = plant.gap + w - mag[:, 0]
    q = plant.b + mag[:, 2]
    return D, np.where(on, plant.C * q * q, 0.0)


def _finish(mon: Monitor, hist: Float, force: NDArray[np.float32], status: NDArray[np.int8],
            events: Float) -> tuple[NDArray[np.int8], dict[str, Float]]:
    """Outcome and figures of every point of a chunk (classify for the points that ran out)."""
    s, gap = mon.settings, mon.gap
    P = len(status)
    n_out = hist.shape[1]
    outcome = np.zeros(P, np.int8)
    figs = {name: np.full(P, math.nan) for name, _, _ in FIGURES}
    t_all = (s.output_step * np.arange(n_out)).astype(np.float64)
    for i in range(P):
        if status[i] in (COLLIDED, LOST):
            n = int(events[i, 2])
            name = "collision" if status[i] == COLLIDED else "lost"
            figs["stop_time"][i] = events[i, 0]
            if name == "collision":
                figs["collision_time"][i] = events[i, 0]
                figs["impact_speed"][i] = events[i, 1]
            cy = None
        elif status[i] == STOPPED:
            n = int(mon.n_valid[i])
            name = OUTCOMES[int(mon.decided[i])]
            figs["stop_time"][i] = t_all[n - 1]
            cy = mon.cycles.get(i)
        else:
            n = n_out
            cy = classify(t_all, hist[i], gap, None, s.settle_tolerance)
            name = single_outcome(cy.outcome, None)
            figs["stop_time"][i] = t_all[-1]
        outcome[i] = OUTCOME_CODES[name]
        extra = cycle_figures(t_all[:n], hist[i, :n], force[i, :n].astype(float), name)
        for key, val in extra.items():
            figs[key][i] = val
        if name == "collision":
            figs["min_gap"][i] = 0.0
        if cy is not None:
            figs["settle_change"][i] = cy.settle_change
            if name == "limit_cycle":
                figs["amplitude"][i], figs["period"][i] = cy.amplitude, cy.period
                figs["mean_gap"][i] = cy.mean_gap
    return outcome, figs


def _run_chunk(plant: Plant, modes: GuidewayModes, gains: Float, state: BatchState,
               s: BatchSettings) -> BatchResult:
    h = s.output_step / s.steps_per_output
    n_out = int(math.floor(s.duration / s.output_step * (1 + 1e-12)))
    P = len(gains)
    prm = _plant_vector(plant, modes, resolve_max_gap(plant, s.max_gap))
    p, a, ap = modes.p, modes.a, modes.ap
    cf, cs = coefficients(p, a, ap, h)
    hist = np.full((P, n_out + 1), np.nan)
    force = np.full((P, n_out + 1), np.nan, dtype=np.float32)
    m = modes.p.size
    xs = np.ascontiguousarray(np.concatenate([state.xi.real, state.xi.imag], axis=1))
    mag = np.zeros((P, 5))
    mag[:, 0], mag[:, 1], mag[:, 2] = state.z, state.vz, state.eta
    on = state.on.copy()
    hist[:, 0], force[:, 0] = _initial_sample(modes, plant, state.xi, mag, on)
    status = np.zeros(P, np.int8)
    events = np.full((P, 3), math.nan)
    nan = np.full(P, math.nan)
    may_decay = (decay_allowed(linear_abscissa(plant, modes, gains), s) if s.early_stop
                 else np.zeros(P, bool))
    mon = Monitor(max(1, int(round(s.window / s.output_step))), 0, nan.copy(), nan.copy(),
                   nan.copy(), nan.copy(), np.zeros(P, np.int64), np.zeros(P, np.int8),
                   np.full(P, n_out + 1), {}, may_decay, s, plant.gap)
    block_out = max(1, int(round(s.block / s.output_step)))
    col = 0
    while col < n_out and (status == RUNNING).any():
        nb = min(block_out, n_out - col)
        with interruptible():  # Ctrl-C inside the kernel stays a KeyboardInterrupt
            advance(on, (xs, mag, status, events), (gains, prm), (p, a, ap, cf, cs),
                    (h, col * s.output_step, nb * s.steps_per_output, s.steps_per_output, col,
                     hist, force))
        if s.early_stop:
            early_stop(mon, hist, col + nb, status, events)
        col += nb
    outcome, figs = _finish(mon, hist, force, status, events)
    end = BatchState(xs[:, :m] + 1j * xs[:, m:], mag[:, 0].copy(), mag[:, 1].copy(), mag[:, 2].copy(), on)
    return BatchResult(outcome=outcome, figures=figs, end=end)


def shared_band(guideway: Guideway, plant: Plant, Kp: Float, Kd: Float) -> float:
    """The fit band (rad/s) of one speed shared by every gain pair: the largest of the fast
    solver's automatic bands (`hlstab.nonlinear.solvers.fast.automatic_band`) over the
    distinct gain pairs, so every point's band is covered."""
    from dataclasses import replace

    from .solvers.fast import automatic_band

    pairs = np.unique(np.column_stack([np.ravel(Kp), np.ravel(Kd)]), axis=0)
    return max(automatic_band(guideway, plant.v, replace(plant, Kp=float(kp), Kd=float(kd)))
               for kp, kd in pairs)
