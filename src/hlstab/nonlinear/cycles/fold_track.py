"""Folds of cycles followed in ``Kp`` (docs/model.md section 13): the turning-point tracker
for folds of clipping cycles and the entry that picks the method.

`hlstab.nonlinear.cycles.fold_curve` says why a fold of clipping cycles is tracked as the
turning point of the branch in ``Kd`` rather than continued by the minimally augmented
system, and how both end. `fold_curves` locates the fold next to a branch point, then
follows it in ``Kp`` to one or both sides: by the augmented system where the fold's cycle
is smooth, by the tracker where it clips.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from .continuation import BranchPoint, Continuation, ContinuationOptions, CorrectorError
from .fold_curve import (
    ContinuedFold,
    Float,
    FoldCurveOptions,
    FoldPoint,
    clipped_points,
    clips,
    continue_fold,
    fold_start,
    not_a_fold,
)
from .harmonic import HarmonicBalance

__all__ = ["GrazesFirst", "fold_curves", "locate_turn", "track_fold"]


class GrazesFirst(CorrectorError):
    """The branch grazes (minimum gap 0) before it turns: no fold at this ``Kp``."""


def _branch(hb: HarmonicBalance) -> Continuation:
    return Continuation(hb, hb.p_scale, ContinuationOptions(tol=1e-10, max_iter=12))


def _zb(bp: BranchPoint, ps: float) -> Float:
    return np.concatenate([bp.y, [bp.p / ps]])


def locate_turn(hb: HarmonicBalance, z: Float, t: Float, s_fold: float,
                opts: FoldCurveOptions) -> tuple[BranchPoint, tuple[float, float]]:
    """From the branch point ``z = (y, Kd/kd_scale)`` of ``hb`` (at its ``kp``), with
    tangent direction ``t``, walk the branch towards its turn in ``Kd`` (``s_fold`` +1:
    a maximum of ``Kd``, -1: a minimum) and locate it by bisection on the sign of the
    tangent's ``Kd`` component. Returns the fold and the fold check: the ``Kd`` offsets
    from it of the walk's branch points on either side (`_bisect`); a `CorrectorError` if
    the walk finds no turn."""
    cont = _branch(hb)
    ps = hb.p_scale
    if t[-1] * s_fold < 0:
        t = -t
    cur = cont.point(z, t, multipliers=False)
    if cur.tangent[-1] * s_fold <= 0:  # already past it (the tangent there points back)
        cur = cont.point(z, -cur.tangent, multipliers=False)
    prev: BranchPoint | None = None
    h = opts.walk_step
    steps = 0
    while steps < opts.walk_points:
        zc = _zb(cur, ps)
        try:
            z1, _ = cont.correct(zc + h * cur.tangent, cur.tangent)
            new = cont.point(z1, cur.tangent, multipliers=False)
        except (CorrectorError, np.linalg.LinAlgError):
            h *= 0.5
            if h < 1e-3 * opts.walk_step:
                raise CorrectorError(f"the branch at Kp = {hb.kp:.6g} V/m does not continue "
                                     f"past Kd = {cur.p:.6g} V s/m towards its turn") from None
            continue
        steps += 1
        if new.orbit.min_gap <= 0:
            raise GrazesFirst(f"the branch at Kp = {hb.kp:.6g} V/m grazes at Kd = {new.p:.6g} V s/m "
                              "before it turns")
        if new.tangent[-1] * s_fold <= 0:
            return _bisect(cont, (prev, cur, new), h, s_fold, opts.bisections)
        prev, cur = cur, new
        h = min(2.0 * h, 16 * opts.walk_step)
    raise CorrectorError(f"no turn of the branch within {opts.walk_points} steps from Kd = "
                         f"{float(z[-1]) * ps:.6g} V s/m at Kp = {hb.kp:.6g} V/m")


def _bisect(cont: Continuation, walk: tuple[BranchPoint | None, BranchPoint, BranchPoint], h: float,
            s_fold: float, n: int) -> tuple[BranchPoint, tuple[float, float]]:
    """The turn between the walk's last two points ``cur``, ``end`` (``walk = (prev, cur,
    end)``) by ``n`` bisections; the fold check's neighbours are the walk points on either
    side of it (``prev``, or a step back from ``cur``, or a step past ``end`` where the
    fold is ``cur`` or ``end`` itself), NaN where no such point corrects."""
    prev, cur, end = walk
    ps = cont.p_scale
    lo, hi = 0.0, h
    before, after = cur, end
    zc = _zb(cur, ps)
    for _ in range(n):
        mid = 0.5 * (lo + hi)
        try:
            z, _ = cont.correct(zc + mid * cur.tangent, cur.tangent)
        except CorrectorError:
            break
        bp = cont.point(z, cur.tangent, multipliers=False)
        if bp.tangent[-1] * s_fold > 0:
            lo, before = mid, bp
        else:
            hi, after = mid, bp
    fold = before if s_fold * (before.p - after.p) >= 0 else after
    left: BranchPoint | None = cur if fold is not cur else (prev or _step(cont, cur, -h))
    right: BranchPoint | None = end if fold is not end else _step(cont, end, h)
    offsets = tuple(np.nan if b is None else b.p - fold.p for b in (left, right))
    return fold, (offsets[0], offsets[1])


def _step(cont: Continuation, bp: BranchPoint, h: float) -> BranchPoint | None:
    """The branch point at arclength ``h`` (either sign) from ``bp``; None if it does not
    correct."""
    try:
        z, _ = cont.correct(_zb(bp, cont.p_scale) + h * bp.tangent, bp.tangent)
    except (CorrectorError, np.linalg.LinAlgError):
        return None
    return cont.point(z, bp.tangent, multipliers=False)


def _turning_point(hb: HarmonicBalance, fold: BranchPoint, turn: tuple[float, float]) -> FoldPoint:
    ps = hb.p_scale
    x = _zb(fold, ps)
    res = float(np.linalg.norm(hb.residual(fold.y, fold.p), np.inf))
    return FoldPoint(kp=hb.kp, kd=fold.p, x=x, tangent=fold.tangent, orbit=fold.orbit,
                     clipped=clipped_points(hb, fold.y, fold.p), turn=turn, residual=res,
                     method="turning")


def track_fold(hb: HarmonicBalance, first: FoldPoint, direction: float,
               opts: FoldCurveOptions | None = None,
               progress: Callable[[int, FoldPoint], None] | None = None) -> ContinuedFold:
    """The fold of clipping cycles from ``first`` (a ``"turning"`` point: its neighbours
    say whether it is a maximum or a minimum of ``Kd``) followed towards increasing
    (``direction > 0``) or decreasing ``Kp`` by the turning-point tracker
    (`hlstab.nonlinear.cycles.fold_curve`); ``hb`` is a balance along ``"kd"``, its ``kp``
    is moved."""
    opts = opts or FoldCurveOptions()
    if not first.turns:
        raise ValueError("first: not a turn of the branch (its neighbours lie on both sides)")
    s_fold = -float(np.sign(first.turn[0]))
    co = opts.continuation
    kp_min = hb.suspension.Kp_min
    first_step, largest, smallest = (f * kp_min for f in opts.kp_step)
    dk = first_step * (1.0 if direction > 0 else -1.0)
    curve = ContinuedFold(v=hb.v)
    if not_a_fold(curve, first, opts):
        return curve
    curve.points.append(first)
    ps = hb.p_scale
    while len(curve.points) < co.max_points:
        cur = curve.points[-1]
        kp = cur.kp + dk
        if len(curve.points) >= 2:  # secant in Kp of the last two folds
            prev = curve.points[-2]
            r = (kp - cur.kp) / (cur.kp - prev.kp)
            x_pred = cur.x + r * (cur.x - prev.x)
        else:
            x_pred = cur.x
        kd_pred = float(x_pred[-1]) * ps
        hb.kp = kp
        try:
            z, _ = _branch(hb).correct(x_pred, cur.tangent)
            t = _branch(hb).tangent(z, cur.tangent)
            fold, turn = locate_turn(hb, z, t, s_fold, opts)
            if abs(fold.p - kd_pred) > opts.max_kd_jump * abs(kd_pred):
                raise CorrectorError(f"the fold's Kd {fold.p:.6g} V s/m is far from the "
                                     f"prediction {kd_pred:.6g}")
            da = abs(fold.orbit.amplitude - cur.orbit.amplitude)
            if da > opts.max_amplitude_jump * cur.orbit.amplitude:
                raise CorrectorError(f"the fold's amplitude changes by {da:.3g} m")
        except (CorrectorError, np.linalg.LinAlgError) as exc:
            dk *= 0.5
            hb.kp = cur.kp
            if abs(dk) < smallest:
                if isinstance(exc, GrazesFirst):  # the fold meets grazing here: the curve ends
                    curve.status = "grazing"
                    curve.message = (f"the fold meets grazing between Kp = {cur.kp:.6g} and "
                                     f"{cur.kp + 2 * dk:.6g} V/m: {exc}")
                else:
                    curve.status = "failed"
                    curve.message = (f"Kp step below {smallest:.3g} V/m after Kp = {cur.kp:.6g} V/m, "
                                     f"Kd = {cur.kd:.6g} V s/m: {exc}")
                return curve
            continue
        new = _turning_point(hb, fold, turn)
        if _ends(curve, new, co):
            return curve
        if progress is not None:
            progress(len(curve.points) - 1, new)
        dk = float(np.sign(dk)) * min(1.5 * abs(dk), largest)
    curve.status, curve.message = "max_points", f"{co.max_points} points"
    return curve


def _ends(curve: ContinuedFold, new: FoldPoint, co: ContinuationOptions) -> bool:
    """Append ``new`` unless the curve ends before it; True (status set) if it ends."""
    cur, kp = curve.points[-1], new.kp
    if new.orbit.min_gap <= 0:
        curve.status, curve.message = "grazing", (
            f"the fold's cycle grazes (minimum gap 0) between Kp = {cur.kp:.6g} and {kp:.6g} V/m")
        return True
    if not_a_fold(curve, new, FoldCurveOptions()):
        return True
    if new.clipped == 0:
        curve.status, curve.message = "clamp_onset", (
            f"the fold's cycle stops clipping between Kp = {cur.kp:.6g} and {kp:.6g} V/m "
            "(beyond, the fold is one of smooth cycles)")
        return True
    curve.points.append(new)
    if not co.p_min <= kp <= co.p_max:
        curve.status = "bounds"
        curve.message = f"Kp = {kp:.6g} V/m left [{co.p_min:g}, {co.p_max:g}]"
        return True
    return False


def fold_curves(hb: HarmonicBalance, point: tuple[Float, float], s_fold: float,
                directions: tuple[float, ...] = (1.0, -1.0),
                opts: FoldCurveOptions | None = None) -> list[ContinuedFold]:
    """The fold next to the branch point ``point = (y, kd)`` of ``hb`` (along ``"kd"`` at
    its ``kp``; ``s_fold`` +1 where the branch's ``Kd`` has its maximum there, -1 a minimum),
    followed in ``Kp`` to each of ``directions`` (+1 increasing). One curve a direction,
    each starting at that fold; a `CorrectorError` if no fold is found next to the point."""
    opts = opts or FoldCurveOptions()
    y, kd = point
    hb = replace(hb, parameter="kd")
    kp0 = hb.kp
    ps = hb.p_scale
    z = np.concatenate([y, [kd / ps]])
    e_p = np.zeros(z.size)
    e_p[-1] = 1.0
    t = _branch(hb).tangent(z, e_p * s_fold)
    fold, turn = locate_turn(hb, z, t, s_fold, opts)
    first = _turning_point(hb, fold, turn)
    out = []
    if not clips(hb, first):  # a fold of smooth cycles: the augmented system
        system, start = fold_start(hb, fold.y, fold.p, opts)
        for d in directions:
            out.append(continue_fold(system, start, d, opts))
        return out
    for d in directions:
        hb.kp = kp0
        out.append(track_fold(hb, first, d, opts))
    return out
