"""The fold of cycles at the clamp onset, continued in the gain plane (docs/model.md
section 13).

Where a branch in ``Kd`` turns at its clamp onset (a **non-smooth fold**: the clipping
half-branch leaves back along the smooth one, docs/cycles.md), the fold curve is the
**clamp-onset curve**: the smooth (unclipped) harmonic-balance cycle
(`hlstab.nonlinear.cycles.harmonic`, ``clamp=False``) with the extra scalar condition

    phi(y) = q(theta*) / b = 0,    q'(theta*) = 0,

the smallest ``q = I / Delta`` over the period (the grid minimum refined by Newton on the
harmonics' derivative; ``I = q Delta`` with ``Delta > 0``, so the smallest current is 0
exactly there). Its gradient is the basis row at ``theta*`` (the minimum's own motion
does not enter: ``q'(theta*) = 0``). The ``n + 1`` equations in ``(y, Kd, Kp)`` form a
curve, continued by pseudo-arclength (`hlstab.nonlinear.cycles.continuation`'s corrector
and tangent) with ``Kp`` as its parameter. The cycle on it does not clip, so harmonic
balance converges spectrally there (docs/cycles.md shows it against the harmonics).

**The turn condition, at every point.** Near the onset the clipped cycle is, to first
order in the clipping depth ``eps`` (how far the smooth current would go below 0), the
smooth cycle with an impulse ``2 C eps delta(t - t*)`` in the coil equation: while the
clamp holds ``q = 0`` the coil's reaction integrates to ``2 C eps`` over the window of
length ``O(sqrt(eps))``, the force differs by ``O(eps^2)``, and after it ``q`` is ``eps``
above the smooth one (the current-off saltation ``S = I - e_q e_q^T`` of shooting). In
harmonics the impulse is ``eps r`` with ``r = 2 C / (T U_ss) (1, cos k theta*, -sin k
theta*)`` in the coil rows, and ``eps = -2 b grad(phi) . dy`` (the series takes the jump's
mid value at ``theta*``). So the clipping half-branch solves ``(J + 2 b r grad(phi)^T) dy
= -H_Kd dKd`` where the smooth one solves ``J dy = -H_Kd dKd``; by Sherman-Morrison its
``dphi/dKd`` is the smooth one's divided by the **turn margin**

    m = 1 + 2 b grad(phi)^T J^{-1} r = det(J + 2 b r grad(phi)^T) / det(J).

The smooth half exists where ``phi >= 0``, the clipping half where its depth is positive:
on the same side in ``Kd`` (the branch turns at the onset) exactly when ``m < 0``; for
``m > 0`` the branch goes through the onset and clips beyond it (a fold, if any, comes
later: `hlstab.nonlinear.cycles.fold_track`). Each point reports the ``Kd`` offsets of
the two half-branches' first-order neighbours at ``|phi| = turn_depth`` (``turn``: both of
one sign where it turns), and ``m``; the curve ends (``"not_a_fold"``) before the first
point where ``m`` changes sign, located by bisection, with the ``Kp`` bracket in its
message: it never jumps onto a later fold. ``m`` changes sign through 0 (the clipping
half-branch is vertical in ``Kd`` there: beyond, the branch goes through the onset) or
through a pole (``det J = 0``: the smooth branch's own fold passes through the onset, as
at 0.5 c_cr, where the smooth fold 2 V s/m before the onset and the onset's turn both end
at Kp = 19.07 and 24.27 kV/m); the message says which. Shooting's corner (the
clipping-side monodromy) confirms the turn independently (tests). Pure physics on arrays: no config objects.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from .continuation import Continuation, ContinuationOptions, CorrectorError
from .fold_curve import ContinuedFold, FoldPoint, GainPlaneSystem
from .harmonic import HarmonicBalance

__all__ = ["OnsetCurveOptions", "OnsetSystem", "continue_onset", "onset_start"]

Float = NDArray[np.float64]


@dataclass
class OnsetSystem(GainPlaneSystem):
    """The clamp-onset system (module docstring) on
    `hlstab.nonlinear.cycles.fold_curve.GainPlaneSystem`; ``hb`` is a smooth balance
    (``clamp=False``)."""

    newton: int = 8

    def __post_init__(self) -> None:
        if self.hb.parameter != "kd" or self.hb.clamp:
            raise ValueError("hb: the onset system needs a smooth balance (clamp=False) along 'kd'")

    def _q(self, y: Float) -> Float:
        m = self.hb.basis.size
        return y[m:2 * m]

    def row(self, theta: float, order: int = 0) -> Float:
        """The basis row (``d^order / dtheta^order``) at phase ``theta``."""
        N = self.hb.basis.N
        k = np.arange(1, N + 1)
        c, s = np.cos(k * theta), np.sin(k * theta)
        kk = k.astype(float) ** order
        if order == 0:
            return np.concatenate([[1.0], 2 * c, -2 * s])
        if order == 1:
            return np.concatenate([[0.0], -2 * kk * s, -2 * kk * c])
        return np.concatenate([[0.0], -2 * kk * c, 2 * kk * s])  # order 2

    def min_phase(self, y: Float) -> float:
        """``theta*``: the smallest ``q`` of the series, from the grid minimum refined by
        Newton on ``q'(theta) = 0``."""
        qc = self._q(y)
        B = self.hb.basis
        n = max(512, 16 * B.N)
        theta = 2 * np.pi * int(np.argmin(B.evaluate(qc, n))) / n
        for _ in range(self.newton):
            d1, d2 = float(self.row(theta, 1) @ qc), float(self.row(theta, 2) @ qc)
            if d2 <= 0:
                break
            step = d1 / d2
            theta -= float(np.clip(step, -np.pi / n, np.pi / n))
            if abs(step) < 1e-14:
                break
        return theta

    def condition(self, y: Float) -> tuple[float, Float, float]:
        """``phi`` (the smallest ``q`` over ``b``), its gradient in ``y`` and ``theta*``."""
        theta = self.min_phase(y)
        e = self.row(theta)
        grad = np.zeros(y.size)
        m = self.hb.basis.size
        grad[m:2 * m] = e
        return float(e @ self._q(y)), grad, theta

    def residual(self, x: Float, p: float) -> Float:
        self.hb.kp = p
        y, kd = self.split(x)
        return np.concatenate([self.hb.residual(y, kd), [self.condition(y)[0]]])

    def jacobian(self, x: Float, p: float) -> tuple[Float, Float]:
        self.hb.kp = p
        y, kd = self.split(x)
        J, dkd = self.hb.jacobian(y, kd)
        dkp = self.hb.gain_derivatives(y, kd)["kp"]
        n = y.size
        A = np.zeros((n + 1, n + 1))
        A[:n, :n], A[:n, n] = J, dkd * self.kd_scale
        A[n, :n] = self.condition(y)[1]
        return A, np.concatenate([dkp, [0.0]])

    def impulse(self, y: Float, theta: float) -> Float:
        """``r``: the harmonic-balance residual of a unit clipping depth (A/m) at ``theta``."""
        hb = self.hb
        sus, B = hb.suspension, hb.basis
        _, _, omega = hb.split(y)
        r = np.zeros(y.size)
        N = B.N
        k = np.arange(1, N + 1)
        row = np.concatenate([[1.0], np.cos(k * theta), -np.sin(k * theta)])
        r[2 * N + 1:2 * N + 1 + B.size] = 2 * sus.C * omega / (2 * np.pi) * row / sus.U_ss
        return r

    def turn(self, x: Float, p: float, depth: float) -> tuple[float, tuple[float, float]]:
        """The turn margin ``m`` and the ``Kd`` offsets of the smooth and the clipping
        half-branch at ``|phi| = depth`` (first order; module docstring)."""
        self.hb.kp = p
        y, kd = self.split(x)
        J, dkd = self.hb.jacobian(y, kd)
        _, grad, theta = self.condition(y)
        r = self.impulse(y, theta)
        b = self.hb.suspension.b
        sol = np.linalg.solve(J, np.column_stack([dkd, r]))
        slope = -float(grad @ sol[:, 0])  # dphi/dKd along the smooth half-branch
        margin = 1.0 + 2.0 * b * float(grad @ sol[:, 1])
        if slope == 0 or not np.isfinite(slope * margin):
            return margin, (np.nan, np.nan)
        return margin, (depth / slope, -depth * margin / slope)



@dataclass(frozen=True)
class OnsetCurveOptions:
    """Numerics of the onset curve: the pseudo-arclength in the scaled norm of ``(y,
    Kd/kd_scale, Kp/Kp_min)`` (``p_min``/``p_max`` bound ``Kp`` in V/m, ``max_points`` a
    direction), ``turn_depth`` the ``|phi|`` of the fold check's neighbours."""

    continuation: ContinuationOptions = field(default_factory=lambda: ContinuationOptions(
        step=0.05, max_step=0.3, max_points=50, tol=1e-10, max_iter=10, max_turn=0.3))
    turn_depth: float = 1e-3


def _point(system: OnsetSystem, x: Float, kp: float, tangent: Float,
           opts: OnsetCurveOptions) -> tuple[FoldPoint, float]:
    orbit = system.orbit(x, kp)
    res = float(np.linalg.norm(system.residual(x, kp), np.inf))
    margin, turn = system.turn(x, kp, opts.turn_depth)
    y, kd = system.split(x)
    return FoldPoint(kp=kp, kd=kd, x=x, tangent=tangent, orbit=orbit, clipped=0, turn=turn,
                     residual=res, method="onset"), margin


def _det_sign(system: OnsetSystem, x: Float, kp: float) -> float:
    """The sign of ``det J`` of the smooth balance at ``x`` (a change: its own fold)."""
    system.hb.kp = kp
    y, kd = system.split(x)
    return float(np.linalg.slogdet(system.hb.jacobian(y, kd)[0])[0])


def _margin_zero(system: OnsetSystem, cont: Continuation, start: tuple[FoldPoint, Float], h: float,
                 opts: OnsetCurveOptions) -> tuple[float, float, bool]:
    """``(Kp, Kd)`` where the turn margin changes sign within the step ``h`` from ``start =
    (point, z)`` (bisection on the step; the point's own margin is negative: it turns), and
    whether it does so through a pole (``det J`` changes sign: the smooth branch's own fold
    meets the onset there) rather than through 0."""
    cur, zc = start
    lo, hi = 0.0, h
    kp, kd = cur.kp, cur.kd
    ps = cont.p_scale
    det0 = _det_sign(system, cur.x, cur.kp)
    pole = False
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        z, _ = cont.correct(zc + mid * cur.tangent, cur.tangent)
        x, kp = z[:-1], float(z[-1]) * ps
        kd = system.split(x)[1]
        if system.turn(x, kp, opts.turn_depth)[0] < 0:
            lo = mid
        else:
            hi, pole = mid, _det_sign(system, x, kp) != det0
    return kp, kd, pole


def onset_start(hb: HarmonicBalance, y: Float, kd: float,
                opts: OnsetCurveOptions | None = None) -> tuple[OnsetSystem, FoldPoint, float]:
    """The clamp onset next to the cycle ``(y, kd)`` of ``hb`` (along ``"kd"`` at its
    ``kp``), corrected at fixed ``Kp`` on the smooth balance; the system, the point and its
    turn margin. A `CorrectorError` if it does not converge."""
    opts = opts or OnsetCurveOptions()
    system = OnsetSystem(replace(hb, parameter="kd", clamp=False))
    kp = hb.kp
    ps = hb.suspension.Kp_min
    cont = Continuation(system, ps, replace(opts.continuation, max_iter=40, divergence=1e6))
    e_p = np.zeros(y.size + 2)
    e_p[-1] = 1.0
    z, _ = cont.correct(np.concatenate([y, [kd / system.kd_scale, kp / ps]]), e_p)
    x, kp = z[:-1], float(z[-1]) * ps
    t = cont.tangent(z, e_p)
    point, margin = _point(system, x, kp, t, opts)
    return system, point, margin


def continue_onset(system: OnsetSystem, first: FoldPoint, direction: float,
                   opts: OnsetCurveOptions | None = None,
                   progress: Callable[[int, FoldPoint], None] | None = None) -> ContinuedFold:
    """The onset curve from ``first`` (`onset_start`) towards increasing (``direction >
    0``) or decreasing ``Kp``; it ends at the bounds, after ``max_points``, where the
    branch stops turning at the onset (``"not_a_fold"``), where the cycle grazes, or
    ``"failed"`` below the smallest step (the message says where and why)."""
    opts = opts or OnsetCurveOptions()
    co = opts.continuation
    ps = system.hb.suspension.Kp_min
    cont = Continuation(system, ps, co)
    sign = 1.0 if direction * first.tangent[-1] >= 0 else -1.0
    curve = ContinuedFold(v=system.hb.v)
    if not first.turns:
        curve.status = "not_a_fold"
        curve.message = (f"at Kp = {first.kp:.6g} V/m the branch goes through its clamp onset at "
                         f"Kd = {first.kd:.6g} V s/m (turn margin > 0): no fold there")
        return curve
    curve.points.append(replace(first, tangent=sign * first.tangent))
    h = co.step
    while len(curve.points) < co.max_points:
        cur = curve.points[-1]
        zc = np.concatenate([cur.x, [cur.kp / ps]])
        try:
            z, its = cont.correct(zc + h * cur.tangent, cur.tangent)
            t = cont.tangent(z, cur.tangent)
            turn = float(np.arccos(np.clip(t @ cur.tangent, -1.0, 1.0)))
            if turn > co.max_turn:
                raise CorrectorError(f"the tangent turns by {turn:.3g} rad")
            x, kp = z[:-1], float(z[-1]) * ps
            new, margin = _point(system, x, kp, t, opts)
            da = abs(new.orbit.amplitude - cur.orbit.amplitude)
            if da > co.max_amplitude_change * cur.orbit.amplitude:
                raise CorrectorError(f"the amplitude changes by {da:.3g} m in one step")
        except (CorrectorError, np.linalg.LinAlgError) as exc:
            h *= 0.5
            if h < co.min_step:
                curve.status = "failed"
                curve.message = (f"step below {co.min_step:g} after Kp = {cur.kp:.6g} V/m, "
                                 f"Kd = {cur.kd:.6g} V s/m: {exc}")
                return curve
            continue
        if new.orbit.min_gap <= 0:
            curve.status, curve.message = "grazing", (
                f"the onset's cycle grazes (minimum gap 0) between Kp = {cur.kp:.6g} and "
                f"{kp:.6g} V/m")
            return curve
        if not new.turns:
            kp0, kd0, pole = _margin_zero(system, cont, (cur, zc), h, opts)
            why = ("the smooth branch's own fold passes through the onset there (det J changes "
                   "sign): beyond, the onset is not a turn (a smooth fold, if any, is one of "
                   "the minimally augmented system)" if pole else
                   "beyond, it goes through the onset and clips, a fold, if any, lies on "
                   "clipping cycles")
            curve.status, curve.message = "not_a_fold", (
                f"the branch stops turning at its clamp onset at Kp = {kp0:.6g} V/m, Kd = "
                f"{kd0:.6g} V s/m (turn margin {'infinite' if pole else '0'}, located between "
                f"Kp = {cur.kp:.6g} and {kp:.6g} V/m; {margin:.3g} at the latter): {why}")
            return curve
        curve.points.append(new)
        if progress is not None:
            progress(len(curve.points) - 1, new)
        if not co.p_min <= kp <= co.p_max:
            curve.status = "bounds"
            curve.message = f"Kp = {kp:.6g} V/m left [{co.p_min:g}, {co.p_max:g}]"
            return curve
        if its <= co.easy_iterations:
            h = min(1.5 * h, co.max_step)
    curve.status, curve.message = "max_points", f"{co.max_points} points"
    return curve
