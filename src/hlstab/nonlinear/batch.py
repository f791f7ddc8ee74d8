"""Batched nonlinear integrator: the outcome of many grid points at one speed (MODEL.md sec. 8, 12).

(Module docstring completed below with the scheme.)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Float = NDArray[np.float64]

#: outcome names (MODEL.md section 12) and their int8 codes (index)
OUTCOMES = ("decays", "limit_cycle", "collision", "lost", "unsettled")
OUTCOME_CODES = {name: i for i, name in enumerate(OUTCOMES)}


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


def final_cycle(time: Float, gap: Float) -> slice | None:
    """Samples of the final cycle as ``classify`` finds it (between the last two upward
    crossings of the mean gap of the last 20 % of the run, plus one sample), or ``None``."""
    t = np.asarray(time, dtype=float)
    y = np.asarray(gap, dtype=float)
    if t.size < 3:
        return None
    T = float(t[-1] - t[0])
    tail = t >= t[-1] - 0.2 * T
    level = float(y[tail].mean())
    s = y - level
    up = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    if len(up) < 2:
        return None
    return slice(int(up[-2]), int(up[-1]) + 2)


def cycle_figures(time: Float, gap: Float, force: Float, outcome: str) -> dict[str, float]:
    """``min_gap`` (m), ``max_force`` (N) and ``current_off_fraction`` of a run.

    For a limit cycle they are taken over its final cycle (:func:`final_cycle`),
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
