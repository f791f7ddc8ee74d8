"""The fold of cycles continued in the gain plane at one speed (docs/model.md section 13).

A fold of cycles of the harmonic-balance system ``H(y, Kd; Kp) = 0``
(`hlstab.nonlinear.cycles.harmonic`) is a point where ``H_y`` is singular: the
one-parameter branch in ``Kd`` turns there. It is continued in ``Kp`` as the solution
curve of the **minimally augmented system**

    H(y, Kd; Kp) = 0,    g(y, Kd, Kp) = 0,

where ``g`` is the last component of the bordered solve
``[[H_y, b], [c^T, 0]] [v; g] = [0; 1]`` (``b``, ``c`` approximate left and right null
vectors of ``H_y``, renewed at every accepted point); ``g = 0`` exactly where ``H_y`` is
singular and ``v`` is then its null vector. The gradient of ``g`` is
``-w^T (d H_y / dz) v`` with ``w`` from the transposed bordered solve, evaluated as one
central difference of the Jacobian along ``v`` (two Jacobian evaluations, no second
derivatives written out). The unknowns ``(y, Kd, Kp)``, ``n + 2`` of them for ``n + 1``
equations, form a curve, continued by the pseudo-arclength driver of
`hlstab.nonlinear.cycles.continuation` (the same step control and rejections) with
``Kp`` as its parameter.

**The clamp: folds of clipping cycles are tracked, not augmented.** ``H`` is semismooth
where a cycle clips (the complementarity of the current clamp on the time grid): it is
smooth on each *piece*, a fixed set of grid points where the coil equation holds
(`HarmonicBalance.active_set`). The augmented system is used only where the fold's cycle
does not clip; a curve that starts there ends with ``"clamp_onset"`` where its cycle
starts to clip. On a clipping cycle the fold is not a smooth fold of any piece: the
piece's Jacobian keeps the switching instants on their grid points, while the turn comes
from their motion, so ``g`` keeps one sign across the turn and the branch turns at the
switches between pieces (at 1.3 c_cr, Kp = 20 kV/m, 12 harmonics: ``g`` from -5e-3 to
-3e-4 on the five pieces of 8 to 12 clipped grid points around the turn; docs/cycles.md).
There the fold is **tracked** as what it is, the turning point of the branch in ``Kd``:
at each ``Kp`` of a step-controlled sequence the branch through the secant prediction
is corrected (on the hyperplane orthogonal to the last fold's branch tangent), walked
towards the turn and the turn located by bisection on the sign of the tangent's ``Kd``
component, the rule `hlstab.nonlinear.cycles.continuation` uses for ``fold`` special
points. A step is rejected (and halved) when the corrector fails, no turn is found
within ``walk_points`` steps, or the fold's ``Kd`` or amplitude jumps away from the
prediction; below the smallest step the curve ends with ``"failed"`` and says where: it
never jumps. Every point reports its number of clipped grid points and its ``method``
(``"augmented"`` or ``"turning"``).

**The fold check.** At each point two neighbours on the one-parameter branch in ``Kd``
at its ``Kp`` (augmented: corrected a short arclength ``turn_step`` to both sides along
the null vector ``v``; turning: the walk's points that bracket the turn) lie on the same
side in ``Kd`` (``turns``) exactly when the branch turns there. A point that fails it
ends the curve before it (``"not_a_fold"``): a singular ``H_y`` of the smooth balance
right at the clamp onset, where the branch's neighbours clip and it does not turn, is
never reported as a fold. Pure physics on arrays: no config objects.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .continuation import Continuation, ContinuationOptions, CorrectorError
from .harmonic import HarmonicBalance
from .orbit import PeriodicOrbit

__all__ = ["FoldCurveOptions", "FoldPoint", "FoldSystem", "ContinuedFold", "GainPlaneSystem",
           "continue_fold",
           "clipped_points", "clips", "fold_start", "not_a_fold",
           "turn_offsets"]

Float = NDArray[np.float64]


@dataclass
class GainPlaneSystem:
    """What the two curves in the gain plane share (the fold system here, the onset system
    of `hlstab.nonlinear.cycles.onset_curve`): a `CycleProblem` in ``p = Kp`` (V/m) with
    unknowns ``x = (y, Kd / kd_scale)`` over a balance ``hb`` along ``"kd"`` whose ``kp``
    is set to the ``p`` of every call."""

    hb: HarmonicBalance

    @property
    def kd_scale(self) -> float:
        return self.hb.p_scale

    def split(self, x: Float) -> tuple[Float, float]:
        return x[:-1], float(x[-1]) * self.kd_scale

    def orbit(self, x: Float, p: float) -> PeriodicOrbit:
        """The cycle at the curve point (no multipliers: neither curve needs them)."""
        self.hb.kp = p
        y, kd = self.split(x)
        return self.hb.orbit(y, kd, multipliers=False)


@dataclass
class FoldSystem(GainPlaneSystem):
    """The minimally augmented fold system (module docstring) on `GainPlaneSystem`."""

    b: Float
    c: Float
    eps: float = 1e-7

    def __post_init__(self) -> None:
        if self.hb.parameter != "kd":
            raise ValueError(f"parameter: the fold system needs a balance along 'kd', got "
                             f"{self.hb.parameter!r}")

    def bordered(self, J: Float) -> tuple[float, Float, Float]:
        """``g`` and the right and left vectors ``v``, ``w`` of the bordered solves."""
        n = J.shape[0]
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n], M[n, :n] = J, self.b, self.c
        rhs = np.zeros(n + 1)
        rhs[n] = 1.0
        lu = sla.lu_factor(M, check_finite=False)
        sv = sla.lu_solve(lu, rhs, check_finite=False)
        sw = sla.lu_solve(lu, rhs, trans=1, check_finite=False)
        return float(sv[n]), sv[:n], sw[:n]

    def _pieces(self, y: Float, kd: float, active: NDArray[np.bool_]) -> tuple[Float, Float, Float]:
        J, dkd = self.hb.jacobian(y, kd, active)
        dkp = self.hb.gain_derivatives(y, kd, active)["kp"]
        return J, dkd, dkp

    def residual(self, x: Float, p: float) -> Float:
        self.hb.kp = p
        y, kd = self.split(x)
        J, _ = self.hb.jacobian(y, kd)
        return np.concatenate([self.hb.residual(y, kd), [self.bordered(J)[0]]])

    def jacobian(self, x: Float, p: float) -> tuple[Float, Float]:
        self.hb.kp = p
        y, kd = self.split(x)
        on = self.hb.active_set(y, kd)
        J, dkd, dkp = self._pieces(y, kd, on)
        _, v, w = self.bordered(J)
        e = self.eps / max(float(np.linalg.norm(v)), 1e-300)
        plus, minus = self._pieces(y + e * v, kd, on), self._pieces(y - e * v, kd, on)
        d = [-(a - b_).T @ w / (2 * e) if a.ndim == 2 else -(a - b_) @ w / (2 * e)
             for a, b_ in zip(plus, minus, strict=True)]
        A = np.zeros((y.size + 1, y.size + 1))
        A[:-1, :-1], A[:-1, -1] = J, dkd * self.kd_scale
        A[-1, :-1], A[-1, -1] = d[0], float(d[1]) * self.kd_scale
        return A, np.concatenate([dkp, [float(d[2])]])

    def renew_borders(self, x: Float, p: float) -> None:
        """``b``, ``c`` from the bordered vectors at an accepted point (unit norm)."""
        self.hb.kp = p
        y, kd = self.split(x)
        J, _ = self.hb.jacobian(y, kd)
        _, v, w = self.bordered(J)
        self.c, self.b = v / np.linalg.norm(v), w / np.linalg.norm(w)

    def null_vector(self, x: Float, p: float) -> Float:
        """The unit right null vector ``v`` of ``H_y`` at a fold."""
        self.hb.kp = p
        y, kd = self.split(x)
        J, _ = self.hb.jacobian(y, kd)
        v = self.bordered(J)[1]
        return v / np.linalg.norm(v)


@dataclass(frozen=True)
class FoldCurveOptions:
    """Numerics of the fold curve. ``continuation``: the augmented system's pseudo-arclength
    (steps in the scaled norm of ``(y, Kd/kd_scale, Kp/Kp_min)``; ``p_min``/``p_max`` bound
    ``Kp`` in V/m for both methods; ``max_points`` per direction). The tracker of clipping
    folds: ``kp_step`` (first, largest and smallest step in ``Kp`` as shares of ``Kp_min``),
    the walk to the turn (``walk_step`` in the branch's scaled arclength, at most
    ``walk_points`` steps), ``bisections`` to locate it, and the largest accepted jump of the
    fold's ``Kd`` from the secant prediction and of its amplitude (shares of themselves).
    ``turn_step``: the augmented fold check's arclength (``check_turns``)."""

    continuation: ContinuationOptions = field(default_factory=lambda: ContinuationOptions(
        step=0.02, max_step=0.1, max_points=50, tol=1e-9, max_iter=10, max_turn=0.3,
        kink_step=1e-4))
    turn_step: float = 5e-3
    check_turns: bool = True
    kp_step: tuple[float, float, float] = (0.02, 0.1, 1e-4)
    walk_step: float = 2e-3
    walk_points: int = 40
    bisections: int = 12
    max_kd_jump: float = 0.01
    max_amplitude_jump: float = 0.1

    def __post_init__(self) -> None:
        first, largest, smallest = self.kp_step
        if not 0 < smallest <= first <= largest:
            raise ValueError(f"kp_step: need 0 < smallest <= first <= largest, got {self.kp_step}")
        if not (self.walk_step > 0 and self.walk_points >= 1 and self.bisections >= 1):
            raise ValueError("walk_step, walk_points, bisections: must be positive")


@dataclass(frozen=True)
class FoldPoint:
    """One fold of cycles: ``kp``, ``kd`` (SI), the cycle (amplitude, period), the
    unknowns ``x = (y, Kd/kd_scale)``, the continuation's unit tangent (augmented: of the
    fold curve in ``(x, Kp/Kp_min)``; turning: of the branch in ``Kd`` at the fold), the
    number of clipped grid points (``clipped``; 0: a smooth cycle), the fold check
    (``turn``: the ``Kd`` offsets of two neighbours on the branch, one each side; NaN if not
    checked), the final residual and the ``method`` (``"augmented"`` or ``"turning"``)."""

    kp: float
    kd: float
    x: Float
    tangent: Float
    orbit: PeriodicOrbit
    clipped: int
    turn: tuple[float, float]
    residual: float
    method: str = "augmented"

    @property
    def turns(self) -> bool:
        """The branch in ``Kd`` turns here (both neighbours on one side)."""
        a, b = self.turn
        return bool(np.isfinite(a) and np.isfinite(b) and a * b > 0)


@dataclass
class ContinuedFold:
    """A curve of folds and how it ended (``status``: ``"bounds"``, ``"max_points"``,
    ``"clamp_onset"``, ``"grazing"``, ``"not_a_fold"``, ``"failed"``; ``message`` says
    where and why)."""

    v: float
    points: list[FoldPoint] = field(default_factory=list)
    status: str = "running"
    message: str = ""

    @property
    def active_set_changes(self) -> int:
        """How often consecutive points lie on different pieces (clipped counts differ)."""
        c = [p.clipped for p in self.points]
        return int(sum(a != b for a, b in zip(c[:-1], c[1:], strict=False)))


def _fold_point(system: FoldSystem, x: Float, kp: float, tangent: Float,
                opts: FoldCurveOptions) -> FoldPoint:
    hb = system.hb
    hb.kp = kp
    y, kd = system.split(x)
    orbit = system.orbit(x, kp)
    res = float(np.linalg.norm(system.residual(x, kp), np.inf))
    clipped = clipped_points(hb, y, kd)
    turn = turn_offsets(system, x, kp, opts.turn_step) if opts.check_turns else (np.nan, np.nan)
    return FoldPoint(kp=kp, kd=kd, x=x, tangent=tangent, orbit=orbit, clipped=clipped, turn=turn,
                     residual=res)


def clipped_points(hb: HarmonicBalance, y: Float, kd: float) -> int:
    """The grid points where the clamp holds the current at 0 (0 on a smooth cycle)."""
    return int(np.count_nonzero(~hb.active_set(y, kd))) if hb.clamp else 0


def clips(hb: HarmonicBalance, point: FoldPoint) -> bool:
    """The fold's cycle clips (or touches the clamp: its smallest current is 0)."""
    return point.clipped > 0 or (hb.clamp and point.orbit.min_current <= 0)


def turn_offsets(system: FoldSystem, x: Float, kp: float, h: float) -> tuple[float, float]:
    """The fold check (module docstring): ``Kd`` of the one-parameter branch at ``Kp = kp``
    corrected at arclength ``-h`` and ``+h`` along the null vector, minus the fold's ``Kd``
    (NaN where a neighbour does not correct)."""
    hb = system.hb
    hb.kp = kp
    y, kd = system.split(x)
    v = system.null_vector(x, kp)
    t = np.concatenate([v, [0.0]])
    cont = Continuation(hb, hb.p_scale, ContinuationOptions(tol=1e-10, max_iter=12))
    out = []
    for sign in (-1.0, 1.0):
        z0 = np.concatenate([y, [kd / hb.p_scale]]) + sign * h * t
        try:
            z, _ = cont.correct(z0, t)
            out.append(float(z[-1]) * hb.p_scale - kd)
        except (CorrectorError, np.linalg.LinAlgError):
            out.append(np.nan)
    return out[0], out[1]


def fold_start(hb: HarmonicBalance, y: Float, kd: float,
               opts: FoldCurveOptions | None = None) -> tuple[FoldSystem, FoldPoint]:
    """The fold next to the branch point ``(y, kd)`` of ``hb`` (a balance along ``"kd"``
    at its ``kp``), corrected at fixed ``Kp`` (borders from the smallest singular vectors
    of ``H_y`` there); a `CorrectorError` if it does not converge."""
    opts = opts or FoldCurveOptions()
    J, _ = hb.jacobian(y, kd)
    U, _, Vt = np.linalg.svd(J)
    system = FoldSystem(hb, b=U[:, -1].copy(), c=Vt[-1].copy())
    kp = hb.kp
    ps = hb.suspension.Kp_min
    cont = Continuation(system, ps, replace(opts.continuation, max_iter=30, divergence=1e6))
    e_p = np.zeros(y.size + 2)
    e_p[-1] = 1.0
    z, _ = cont.correct(np.concatenate([y, [kd / hb.p_scale, kp / ps]]), e_p)
    x, kp = z[:-1], float(z[-1]) * ps
    system.renew_borders(x, kp)
    t = Continuation(system, ps, opts.continuation).tangent(np.concatenate([x, [kp / ps]]), e_p)
    return system, _fold_point(system, x, kp, t, opts)


def not_a_fold(curve: ContinuedFold, new: FoldPoint, opts: FoldCurveOptions) -> bool:
    """End ``curve`` (True, status ``"not_a_fold"``) before a point that fails the fold check:
    a singular ``H_y`` where the branch does not turn (next to the clamp onset its
    neighbours clip, for example) is never reported as a fold."""
    if not opts.check_turns or new.turns:
        return False
    curve.status = "not_a_fold"
    curve.message = (f"at Kp = {new.kp:.6g} V/m, Kd = {new.kd:.6g} V s/m the branch does not turn "
                     f"(its neighbours lie {new.turn[0]:.3g} and {new.turn[1]:.3g} V s/m off in Kd; "
                     f"{new.clipped} clipped grid points, smallest current "
                     f"{new.orbit.min_current:.3g} A)")
    return True


def continue_fold(system: FoldSystem, first: FoldPoint, direction: float,
                  opts: FoldCurveOptions | None = None,
                  progress: Callable[[int, FoldPoint], None] | None = None) -> ContinuedFold:
    """The curve of folds from ``first`` (`fold_start`) towards increasing (``direction >
    0``) or decreasing ``Kp`` (module docstring for how it ends)."""
    opts = opts or FoldCurveOptions()
    co = opts.continuation
    ps = system.hb.suspension.Kp_min
    cont = Continuation(system, ps, co)
    sign = 1.0 if direction * first.tangent[-1] >= 0 else -1.0
    first = replace(first, tangent=sign * first.tangent)
    curve = ContinuedFold(v=system.hb.v)
    if not_a_fold(curve, first, opts):
        return curve
    curve.points.append(first)
    smooth_start = not clips(system.hb, first)
    h = co.step
    while len(curve.points) < co.max_points:
        cur = curve.points[-1]
        zc = np.concatenate([cur.x, [cur.kp / ps]])
        try:
            z, its = cont.correct(zc + h * cur.tangent, cur.tangent)
            t = cont.tangent(z, cur.tangent)
            turn = float(np.arccos(np.clip(t @ cur.tangent, -1.0, 1.0)))
            if turn > co.max_turn and h > co.kink_step:
                raise CorrectorError(f"the tangent turns by {turn:.3g} rad")
            x, kp = z[:-1], float(z[-1]) * ps
            system.hb.kp = kp
            o = system.orbit(x, kp)
            da = abs(o.amplitude - cur.orbit.amplitude)
            if da > co.max_amplitude_change * cur.orbit.amplitude:
                raise CorrectorError(f"the amplitude changes by {da:.3g} m in one step")
        except (CorrectorError, np.linalg.LinAlgError) as exc:
            h *= 0.5
            if h < co.min_step:
                curve.status = "failed"
                curve.message = (f"step below {co.min_step:g} after Kp = {cur.kp:.6g} V/m, "
                                 f"Kd = {cur.kd:.6g} V s/m ({cur.clipped} clipped grid points): "
                                 f"{exc}")
                return curve
            continue
        new = _fold_point(system, x, kp, t, opts)
        if new.orbit.min_gap <= 0:
            curve.status, curve.message = "grazing", (
                f"the fold's cycle grazes (minimum gap 0) between Kp = {cur.kp:.6g} and "
                f"{kp:.6g} V/m")
            return curve
        if smooth_start and clips(system.hb, new):
            curve.status, curve.message = "clamp_onset", (
                f"the fold's cycle starts to clip between Kp = {cur.kp:.6g} and {kp:.6g} V/m "
                "(beyond, the fold is one of the semismooth clipping system)")
            return curve
        if not_a_fold(curve, new, opts):
            return curve
        curve.points.append(new)
        system.renew_borders(x, kp)
        if progress is not None:
            progress(len(curve.points) - 1, new)
        if not co.p_min <= kp <= co.p_max:
            curve.status = "bounds"
            curve.message = f"Kp = {kp:.6g} V/m left [{co.p_min:g}, {co.p_max:g}]"
            return curve
        if its <= 3:
            h = min(1.5 * h, co.max_step)
    curve.status, curve.message = "max_points", f"{co.max_points} points"
    return curve
