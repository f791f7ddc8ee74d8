"""The verdict on a simulated gap history: decays, limit cycle, grows or collision (MODEL.md section 9).

:func:`classify` turns a gap history into one of :data:`OUTCOMES` with the
final cycle's amplitude, period and mean gap (:class:`Cycle`).  Pure numpy:
result readers may import it without the physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["OUTCOMES", "Cycle", "classify"]

Float = NDArray[np.float64]

OUTCOMES = ("decays", "limit_cycle", "grows", "collision")


@dataclass(frozen=True)
class Cycle:
    """The verdict on a gap history and its final cycle (SI).

    ``amplitude`` is half the gap's peak-to-peak over the final cycle,
    ``period`` its duration (between the last two upward crossings of the mean
    gap of the end of the run), ``mean_gap`` the gap averaged over it;
    ``nan`` when there is no complete cycle.  ``settle_change`` is the relative
    change of the half peak-to-peak between the two last windows compared.
    """

    outcome: str
    amplitude: float
    period: float
    mean_gap: float
    settle_change: float
    window: float


def _half_range(y: Float) -> float:
    return 0.5 * float(y.max() - y.min()) if y.size else math.nan


def classify(time: Float, gap: Float, gap_ss: float, stop: str | None = None,
             settle_tolerance: float = 0.01) -> Cycle:
    """Outcome of a run: ``collision`` | ``grows`` | ``limit_cycle`` | ``decays``.

    * ``collision`` if the run stopped on one; ``grows`` if the vehicle was lost
      (gap above its maximum);
    * an oscillating end (at least three cycles, i.e. upward crossings of the
      mean gap of the last 20 % of the run, in the last ``max(20 % of the run,
      4 periods)``): the amplitude (half the peak-to-peak) of the last cycle is
      compared with that of the first cycle of that stretch: within
      ``settle_tolerance`` it is a ``limit_cycle``, otherwise it ``decays`` or
      ``grows``.  Cycle by cycle, so a drifting mean gap does not count;
    * otherwise the half peak-to-peak of the gap over the last 10 % of the run
      against the 10 % before: ``decays`` if smaller, ``grows`` if larger (by
      more than ``settle_tolerance``), ``limit_cycle`` in between.

    A motion that has died out (below ``1e-9`` of the gap, or ``1e-6`` of the
    first window's) ``decays``.
    """
    t = np.asarray(time, dtype=float)
    y = np.asarray(gap, dtype=float)
    T = float(t[-1] - t[0]) if t.size > 1 else 0.0
    tail = t >= t[-1] - 0.2 * T
    level = float(y[tail].mean()) if tail.any() else float(y[-1])
    s = y - level
    up = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    tc = t[up] + (t[up + 1] - t[up]) * (-s[up]) / (s[up + 1] - s[up])
    amps: list[float] = []
    for i0, i1 in zip(up[:-1], up[1:], strict=True):
        amps.append(_half_range(y[i0 : i1 + 2]))
    amplitude = period = mean_gap = math.nan
    if len(amps) >= 1:
        i0, i1 = up[-2], up[-1]
        amplitude = amps[-1]
        period = float(tc[-1] - tc[-2])
        seg = slice(i0, i1 + 2)
        mean_gap = float(np.trapezoid(y[seg], t[seg]) / (t[seg][-1] - t[seg][0]))
    if stop == "collision":  # a history cut short by the contact has no final cycle
        return Cycle("collision", math.nan, math.nan, math.nan, math.nan, math.nan)
    if stop == "lost":
        return Cycle("grows", amplitude, period, mean_gap, math.nan, math.nan)
    first = t <= t[0] + 0.1 * T
    A_first = _half_range(y[first])
    if len(amps) >= 2:
        win = max(0.2 * T, 4.0 * period)
        starts = tc[:-1]
        recent = np.nonzero(starts >= t[-1] - win)[0]
        if len(recent) >= 3:
            A_old, A_end = amps[recent[0]], amps[recent[-1]]
            change = (A_end - A_old) / max(A_end, A_old, 1e-300)
            if A_end <= 1e-9 * gap_ss or A_end <= 1e-6 * A_first:
                verdict = "decays"
            elif abs(change) <= settle_tolerance:
                verdict = "limit_cycle"
            else:
                verdict = "decays" if change < 0 else "grows"
            return Cycle(verdict, amplitude, period, mean_gap, float(change), float(win))
    # no oscillation to speak of at the end: compare the spread of two windows
    win = 0.1 * T
    end = t >= t[-1] - win
    prev = (t >= t[-1] - 2.0 * win) & ~end
    A_end, A_prev = _half_range(y[end]), _half_range(y[prev])
    if not (A_prev > 0):
        A_prev = A_first
    change = (A_end - A_prev) / max(A_end, A_prev, 1e-300)
    if A_end <= 1e-9 * gap_ss or A_end <= 1e-6 * A_first:
        verdict = "decays"
    elif abs(change) <= settle_tolerance:
        verdict = "limit_cycle"
    else:
        verdict = "decays" if change < 0 else "grows"
    return Cycle(verdict, amplitude, period, mean_gap, float(change), float(win))
