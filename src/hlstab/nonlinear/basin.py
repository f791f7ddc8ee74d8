"""Critical disturbances: the safe basin of a linearly stable point (docs/model.md section 13).

For a linearly stable grid point the **critical perturbation** in one direction (closing:
the gap smaller, opening: larger) is the smallest initial gap offset -- the atlas's
perturbation (docs/model.md section 12): the vehicle displaced, everything else at the
steady state -- from which the run does not return to the equilibrium (it collides, is
lost, settles on a cycle, or is still unsettled at the end of the run: an undecided run
is not counted as a return).

`critical_offsets` finds it for many points of one speed at once, every step one call
of the batched integrator `hlstab.nonlinear.batch.simulate_batch` over all the points
still searching:

1. **bracketing scan** up the increasing offsets ``ladder`` (the last one is
   ``max_offset``): a point stops at the first rung from which it does not return, so
   every rung below it returned; a point that returns from every rung has no critical
   offset below ``max_offset`` (``+inf``);
2. **bisection** of every bracket ``[lo, hi]`` (``lo`` returns, ``hi`` does not) until
   ``hi - lo <= tolerance``; the reported value is ``hi``, an offset from which the run
   was seen to fail.  Where the outcome is not monotone in the offset, the value is
   therefore never larger than the smallest failing offset found on the scan.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .batch import OUTCOME_CODES, BatchPoints, BatchSettings, simulate_batch

if TYPE_CHECKING:
    from .plant import Plant
    from .rational import StateSpaceGuideway

__all__ = ["DIRECTIONS", "NOT_COMPUTED", "CriticalOffsets", "critical_offsets", "scan_ladder"]

Float = NDArray[np.float64]

#: the two perturbation directions: name -> sign of the gap offset
DIRECTIONS = {"closing": -1.0, "opening": 1.0}
#: outcome code of a point that was not searched (linearly unstable or marginal)
NOT_COMPUTED = -1
DECAYS = OUTCOME_CODES["decays"]


@dataclass
class CriticalOffsets:
    """Per point: ``value`` (m, positive: the critical offset; ``+inf`` where every rung up
    to ``max_offset`` returned), ``lower`` (m: the largest offset seen to return below it),
    ``outcome`` (the outcome code of the run from ``value``; ``decays`` for ``+inf``: the
    run from ``max_offset``) and ``runs`` (simulations of the point)."""

    value: Float
    lower: Float
    outcome: NDArray[np.int8]
    runs: NDArray[np.int64]


def scan_ladder(max_offset: float, steps: int, ratio: float = 2.0) -> Float:
    """The rungs of the bracketing scan: ``max_offset / ratio**k`` for ``k = steps-1 .. 0``
    (increasing, the last one ``max_offset``)."""
    if not max_offset > 0 or steps < 1 or not ratio > 1:
        raise ValueError("max_offset must be > 0, steps >= 1 and ratio > 1")
    return max_offset / ratio ** np.arange(steps - 1, -1, -1, dtype=float)


def _fails(plant: Plant, guideway: StateSpaceGuideway, gains: tuple[Float, Float], offset: Float,
           settings: BatchSettings) -> NDArray[np.int8]:
    """Outcome codes of the runs of the points ``gains = (Kp, Kd)`` from the gap offsets
    ``offset`` (signed, m)."""
    res = simulate_batch(plant, guideway, BatchPoints(gains[0], gains[1], offset, 0.0),
                         settings, threads=1)
    return res.outcome


def critical_offsets(system: tuple[Plant, StateSpaceGuideway], gains: tuple[Float, Float],
                     direction: float | Float, search: tuple[Float, float] | tuple[Float, float, float],
                     settings: BatchSettings | None = None) -> CriticalOffsets:
    """The critical offsets of the points ``gains = (Kp, Kd)`` (V/m, V s/m; all linearly
    stable: the caller's test) in ``direction`` (-1 closing, +1 opening; one for all points
    or one per point, so that both directions run in the same batches) on one
    ``system = (plant, state-space guideway)``; ``search = (ladder, tolerance)`` (m: the
    increasing rungs of the scan, `scan_ladder`, and the bisection's bracket width), or
    ``(ladder, tolerance, screen)``: points that already fail at a rung ``<= screen`` are
    not bisected (their value is that rung, an upper bound: the gain design's screen of a
    required disturbance).  See the module docstring."""
    plant, guideway = system
    settings = settings or BatchSettings()
    ladder, tolerance = np.asarray(search[0], dtype=float), float(search[1])
    screen = float(search[2]) if len(search) > 2 else -np.inf
    if ladder.ndim != 1 or ladder.size == 0 or np.any(np.diff(ladder) <= 0) or ladder[0] <= 0:
        raise ValueError("ladder: positive increasing offsets expected")
    if not tolerance > 0:
        raise ValueError("tolerance must be > 0")
    Kp = np.atleast_1d(np.asarray(gains[0], dtype=float))
    Kd = np.broadcast_to(np.asarray(gains[1], dtype=float), Kp.shape).copy()
    P = Kp.size
    lo, hi = np.zeros(P), np.full(P, np.inf)
    outcome = np.full(P, DECAYS, np.int8)
    runs = np.zeros(P, np.int64)
    sign = np.sign(np.broadcast_to(np.asarray(direction, dtype=float), (P,)))
    alive = np.arange(P)
    for rung in ladder:  # 1. the scan
        if alive.size == 0:
            break
        out = _fails(plant, guideway, (Kp[alive], Kd[alive]), sign[alive] * rung, settings)
        runs[alive] += 1
        bad = out != DECAYS
        hi[alive[bad]], outcome[alive[bad]] = rung, out[bad]
        lo[alive[~bad]] = rung
        alive = alive[~bad]
    act = np.nonzero(np.isfinite(hi) & (hi > screen) & (hi - lo > tolerance))[0]
    while act.size:  # 2. the bisection, all brackets together
        mid = 0.5 * (lo[act] + hi[act])
        out = _fails(plant, guideway, (Kp[act], Kd[act]), sign[act] * mid, settings)
        runs[act] += 1
        bad = out != DECAYS
        hi[act[bad]], outcome[act[bad]] = mid[bad], out[bad]
        lo[act[~bad]] = mid[~bad]
        act = act[hi[act] - lo[act] > tolerance]
    return CriticalOffsets(value=hi, lower=lo, outcome=outcome, runs=runs)
