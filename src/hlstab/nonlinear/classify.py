"""The verdict on a simulated gap history: decays, limit cycle, grows or collision (docs/model.md section 9).

`classify` turns a gap history into one of `OUTCOMES` with the
final cycle's amplitude, period and mean gap (`Cycle`).  Pure numpy:
result readers may import it without the physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["OUTCOMES", "SEVERITY", "Cycle", "classify", "classify_magnets", "end_level", "final_cycle",
           "upward_crossings"]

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


def _verdict(A_end: float, A_ref: float, A_first: float, gap_ss: float,
             settle_tolerance: float) -> tuple[str, float]:
    """``decays`` | ``limit_cycle`` | ``grows`` from an end spread against a reference spread."""
    change = (A_end - A_ref) / max(A_end, A_ref, 1e-300)
    if A_end <= 1e-9 * gap_ss or A_end <= 1e-6 * A_first:
        return "decays", change
    if abs(change) <= settle_tolerance:
        return "limit_cycle", change
    return ("decays" if change < 0 else "grows"), change


@dataclass(frozen=True)
class _Crossings:
    """Upward crossings of the end level: their indices, times and the cycles' half ranges."""

    up: NDArray[np.intp]
    times: Float
    amps: list[float]


def upward_crossings(y: NDArray[np.float64], level: NDArray[np.float64] | float) -> NDArray[np.bool_]:
    """Where ``y`` crosses ``level`` upwards, along the last axis: ``True`` at sample ``k`` when
    ``y[k] < level <= y[k + 1]`` (``level`` a scalar or one value per row).  The one
    definition of a cycle's bound that `classify`, `final_cycle` and the batched
    integrator's early stop (`hlstab.nonlinear.batch`) share."""
    s = y - (np.asarray(level)[..., None] if np.ndim(level) else level)
    return np.asarray((s[..., :-1] < 0) & (s[..., 1:] >= 0))


def end_level(t: Float, y: Float) -> float:
    """The level the cycles are counted about: the mean of the last 20 % of the run."""
    tail = t >= t[-1] - 0.2 * float(t[-1] - t[0])
    return float(y[tail].mean()) if tail.any() else float(y[-1])


def final_cycle(time: Float, gap: Float) -> slice | None:
    """Samples of the final cycle as `classify` finds it (between the last two upward
    crossings of the mean gap of the last 20 % of the run, plus one sample), or ``None``."""
    t = np.asarray(time, dtype=float)
    y = np.asarray(gap, dtype=float)
    if t.size < 3:
        return None
    up = np.nonzero(upward_crossings(y, end_level(t, y)))[0]
    if len(up) < 2:
        return None
    return slice(int(up[-2]), int(up[-1]) + 2)


def _crossings(t: Float, y: Float, T: float) -> _Crossings:
    s = y - end_level(t, y)
    up = np.nonzero(upward_crossings(s, 0.0))[0]
    tc = t[up] + (t[up + 1] - t[up]) * (-s[up]) / (s[up + 1] - s[up])
    amps = [_half_range(y[i0 : i1 + 2]) for i0, i1 in zip(up[:-1], up[1:], strict=True)]
    return _Crossings(up, tc, amps)


def _final_cycle(t: Float, y: Float, c: _Crossings) -> tuple[float, float, float]:
    """Amplitude, period and mean gap of the last complete cycle (``nan`` without one)."""
    if not c.amps:
        return math.nan, math.nan, math.nan
    seg = slice(int(c.up[-2]), int(c.up[-1]) + 2)  # = final_cycle(t, y)
    mean_gap = float(np.trapezoid(y[seg], t[seg]) / (t[seg][-1] - t[seg][0]))
    return c.amps[-1], float(c.times[-1] - c.times[-2]), mean_gap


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
      more than ``settle_tolerance``); in between, a ``limit_cycle`` only if
      the run has a complete cycle - a motion without one (a steady drift)
      ``grows`` if its end is farther from ``gap_ss`` than the window before,
      else it ``decays``.

    A motion that has died out (below ``1e-9`` of the gap, or ``1e-6`` of the
    first window's) ``decays``.
    """
    t = np.asarray(time, dtype=float)
    y = np.asarray(gap, dtype=float)
    T = float(t[-1] - t[0]) if t.size > 1 else 0.0
    c = _crossings(t, y, T)
    amplitude, period, mean_gap = _final_cycle(t, y, c)
    if stop == "collision":  # a history cut short by the contact has no final cycle
        return Cycle("collision", math.nan, math.nan, math.nan, math.nan, math.nan)
    if stop == "lost":
        return Cycle("grows", amplitude, period, mean_gap, math.nan, math.nan)
    A_first = _half_range(y[t <= t[0] + 0.1 * T])
    if len(c.amps) >= 2:
        win = max(0.2 * T, 4.0 * period)
        recent = np.nonzero(c.times[:-1] >= t[-1] - win)[0]
        if len(recent) >= 3:
            verdict, change = _verdict(c.amps[recent[-1]], c.amps[recent[0]], A_first, gap_ss,
                                       settle_tolerance)
            return Cycle(verdict, amplitude, period, mean_gap, float(change), float(win))
    # no oscillation to speak of at the end: compare the spread of two windows
    win = 0.1 * T
    end = t >= t[-1] - win
    prev = (t >= t[-1] - 2.0 * win) & ~end
    A_end, A_prev = _half_range(y[end]), _half_range(y[prev])
    if not (A_prev > 0):
        A_prev = A_first
    verdict, change = _verdict(A_end, A_prev, A_first, gap_ss, settle_tolerance)
    if verdict == "limit_cycle" and not math.isfinite(amplitude):  # no cycle: a drift
        far_end = abs(float(y[end].mean()) - gap_ss) if end.any() else math.nan
        far_prev = abs(float(y[prev].mean()) - gap_ss) if prev.any() else math.nan
        verdict = "grows" if far_end > far_prev else "decays"
    return Cycle(verdict, amplitude, period, mean_gap, float(change), float(win))


#: the outcomes from the worst down: the verdict of several magnets is their worst
SEVERITY = ("collision", "grows", "limit_cycle", "decays")


def classify_magnets(time: Float, gaps: Float, gap_ss: float, stop: str | None = None,
                     settle_tolerance: float = 0.01) -> tuple[Cycle, int]:
    """The verdict of ``N`` magnets' gap histories (``gaps``: ``T x N``): `classify` of each,
    the worst outcome of `SEVERITY` (the largest amplitude among equals), and that magnet's
    index (docs/model.md section 14: a collision at any magnet ends the run)."""
    g = np.asarray(gaps, dtype=float)
    cycles = [classify(time, g[:, k], gap_ss, stop, settle_tolerance) for k in range(g.shape[1])]

    def rank(k: int) -> tuple[int, float]:
        c = cycles[k]
        amp = c.amplitude if math.isfinite(c.amplitude) else -1.0
        return SEVERITY.index(c.outcome), -amp

    k = min(range(len(cycles)), key=rank)
    return cycles[k], k
