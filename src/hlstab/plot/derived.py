"""Quantities derived from stored results when they are read (no physics, no drawing):
cut jumps and axis crossings of eigenvalues along a speed sweep, current-zero intervals
and oscillation cycles of a time history, values of the stored config."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Crossing", "axis_crossings", "config_value", "crossing_criticality", "current_zero_intervals",
           "current_zero_mask", "cycle_bounds", "cycle_ranges", "find_jumps", "mode_roles",
           "runs_of"]

Float = NDArray[np.float64]


def find_jumps(
    values: NDArray[np.complex128], x: Float | None = None, factor: float = 6.0
) -> NDArray[np.bool_]:
    """``jump[i]`` is True where the step from sample ``i`` to ``i + 1`` is a jump.

    A jump (an eigenvalue crossing a cut of the physical sheet, docs/model.md
    section 5) is a step whose rate ``|ds| / dx`` is much larger (``factor``
    times) than the median rate of the steps around it (four on each side);
    such steps are not joined by lines.  ``x`` (the speeds) defaults to the
    sample index.  Steps touching a NaN are not jumps (the line breaks there
    anyway).
    """
    z = np.asarray(values, dtype=np.complex128)
    xs = np.arange(z.size, dtype=float) if x is None else np.asarray(x, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.abs(np.diff(z)) / np.abs(np.diff(xs))
    jump = np.zeros(rate.shape, dtype=bool)
    finite = np.isfinite(rate)
    if finite.sum() < 3:
        return jump
    scale = float(np.nanmax(np.abs(z[np.isfinite(z)])))
    floor = 1e-9 * max(scale, 1e-300) / max(float(np.nanmax(np.abs(np.diff(xs)))), 1e-300)
    for i in np.flatnonzero(finite):
        lo, hi = max(0, i - 4), min(rate.size, i + 5)
        around = np.concatenate([rate[lo:i], rate[i + 1 : hi]])
        around = around[np.isfinite(around)]
        if around.size == 0:
            continue
        if rate[i] > factor * max(float(np.median(around)), floor):
            jump[i] = True
    return jump


def runs_of(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Inclusive index ranges ``(first, last)`` of the True runs of ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(int))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


@dataclass(frozen=True)
class Crossing:
    """An eigenvalue crossing ``Re s = 0`` between two speed samples (linear interpolation)."""

    v_ratio: float
    omega: float
    mode: int
    destabilising: bool


def axis_crossings(
    v: Float, ev: NDArray[np.complex128], jumps: NDArray[np.bool_]
) -> list[Crossing]:
    """Sign changes of ``Re s`` of one mode between consecutive speeds (not across jumps)."""
    out: list[Crossing] = []
    re = ev.real
    for i in range(v.size - 1):
        a, b = re[i], re[i + 1]
        if not (np.isfinite(a) and np.isfinite(b)) or jumps[i]:
            continue
        if (a < 0 <= b) or (a >= 0 > b) or (a <= 0 < b) or (a > 0 >= b):
            if a == b:
                continue
            t = a / (a - b)
            vv = v[i] + t * (v[i + 1] - v[i])
            w = ev.imag[i] + t * (ev.imag[i + 1] - ev.imag[i])
            out.append(Crossing(float(vv), float(w), -1, bool(b > a)))
    return out


def mode_roles(ev: NDArray[np.complex128]) -> tuple[int | None, int | None]:
    """``(real, upper)``: the modes holding the real eigenvalue and the upper member of the
    complex pair, when the file's first three modes have that structure (docs/model.md
    section 6: one real eigenvalue and a complex pair); ``(None, None)`` otherwise."""
    if ev.shape[1] < 3:
        return None, None
    veh = ev[:, :3]
    finite = np.isfinite(veh)
    if not finite.any():
        return None, None
    scale = float(np.nanmax(np.abs(veh[finite])))
    tol = 1e-9 * max(scale, 1e-300)
    real_ok = np.all(np.abs(veh[:, 1].imag[np.isfinite(veh[:, 1])]) <= tol)
    up = veh[:, 2]
    pair_ok = np.all(up.imag[np.isfinite(up)] > tol)
    return (1, 2) if real_ok and pair_ok else (None, None)


def current_zero_mask(current: Float, rel: float = 1e-6) -> NDArray[np.bool_]:
    """Samples where the (unidirectional) current sits at zero."""
    ref = float(np.nanmax(np.abs(current))) if current.size else 0.0
    return np.asarray(current <= rel * max(ref, 1e-300))


def current_zero_intervals(sim: Any) -> list[tuple[float, float]]:
    """``[(start, end)]`` (s) of the intervals with the current at zero.

    ``sim`` is a `SimulationResult`.  From its
    ``current_off`` intervals (an open end, NaN, runs to the end of
    the history), else from the samples where the current is zero (each run extended
    to the next sample).
    """
    t = sim.time
    if sim.current_off is not None:
        out = []
        for a, b in sim.current_off:
            if not np.isfinite(a):
                continue
            out.append((float(a), float(b) if np.isfinite(b) else float(t[-1])))
        return out
    zero = current_zero_mask(sim.current)
    return [(float(t[a]), float(t[min(b + 1, t.size - 1)])) for a, b in runs_of(zero)]


def cycle_bounds(rate: Float) -> NDArray[np.intp]:
    """Sample indices of the gap's minima (the gap rate turning from - to +): the bounds
    of the oscillation's cycles, whatever its mean does."""
    r = np.asarray(rate, dtype=float)
    return np.flatnonzero((r[:-1] < 0) & (r[1:] >= 0)) + 1


def cycle_ranges(t: Float, y: Float, bounds: NDArray[np.intp]) -> tuple[Float, Float, Float]:
    """``(t_mid, y_min, y_max)`` of ``y`` over each cycle between consecutive ``bounds``
    (the stretches before the first and after the last bound included)."""
    edges = np.unique(np.concatenate([[0], bounds, [t.size]]))
    mids, lo, hi = [], [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b - a < 1:
            continue
        seg = y[a:b]
        mids.append(0.5 * (t[a] + t[b - 1]))
        lo.append(float(np.min(seg)))
        hi.append(float(np.max(seg)))
    return np.asarray(mids), np.asarray(lo), np.asarray(hi)


def config_value(config_text: str, section: str, key: str) -> float | None:
    """``[section] key`` of a stored config (TOML text), as a number (``None`` if absent)."""
    import tomllib

    try:
        cfg = tomllib.loads(str(config_text))
        return float(cfg[section][key])
    except (KeyError, TypeError, ValueError, tomllib.TOMLDecodeError):
        return None


def crossing_criticality(data: Any, v_ratio: float) -> str | None:
    """``"super"``/``"sub"`` of a Hopf crossing at ``v_ratio`` of a speed sweep at one gain pair,
    read from the file: the criticality of the boundary sample nearest to the gain pair
    (relative gain distance) in the two slices around ``v_ratio``; ``None`` if the file has
    no criticality there, it is undetermined, or the two slices disagree (a Bautin point
    nearby).  Reading only: the criticality was computed by the sweep."""
    v = np.asarray(data.v_ratio, dtype=float)
    kp0, kd0 = float(data.kp[0]), float(data.kd[0])
    sp, sd = max(abs(kp0), 1.0), max(abs(kd0), 1.0)
    hi = int(np.searchsorted(v, v_ratio))
    found = set()
    for i in (hi - 1, hi):
        b = data.boundaries.get(i) if 0 <= i < v.size else None
        if b is None or "criticality" not in b.extra:
            continue
        crit = np.asarray(b.extra["criticality"].data, dtype=int)
        dist = np.hypot((b.kp - kp0) / sp, (b.kd - kd0) / sd)
        dist = np.where(np.isfinite(dist) & (b.omega > 0), dist, np.inf)
        if np.isfinite(dist).any():
            found.add(int(crit[int(np.argmin(dist))]))
    if len(found) != 1:
        return None
    return {-1: "super", 1: "sub"}.get(found.pop())
