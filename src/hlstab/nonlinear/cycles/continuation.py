"""Pseudo-arclength continuation of periodic orbits (docs/model.md section 13).

Contract for adding a method: a periodic-orbit method is a class satisfying
`CycleProblem` (re-exported here from `.protocol`): ``residual(y, p)`` returns
n equations (phase condition included) in n unknowns ``y`` (period included) at
the continuation parameter ``p`` (SI); ``jacobian(y, p)`` returns ``dR/dy``
(n x n) and ``dR/dp`` (n,); ``orbit(y, p)`` returns the `PeriodicOrbit` with
its multipliers. Optionally ``orbit_shape(y, p)``: the same orbit without its
multipliers (cheaper; used while locating a special point that does not depend on
them). The driver uses nothing else (``y`` should be scaled to order one; ``p`` is
scaled by the ``p_scale`` argument), so harmonic balance and shooting share it, as
``solve_ivp``'s methods share its driver.

The driver: Euler predictor along the unit tangent of ``z = (y, p / p_scale)``,
Newton corrector on the hyperplane through the prediction orthogonal to the
tangent, step control (grow after an easy corrector, halve after a failure or a
rejection). A step is **rejected** when the corrector needs more than
``max_iter`` iterations or does not contract, when the new tangent turns by more
than ``max_turn`` radians or when the orbit's amplitude changes by more than
``max_amplitude_change`` of itself: the branch never jumps silently. A turn is
accepted only once the step is below ``kink_step``: a semismooth problem (the
clamp's complementarity on a time grid) has kinks where a grid point changes
its active set, and a step that short cannot reach another branch. Below
``min_step`` the branch ends with a status that says where and why.

Special points between two accepted points are detected by a test function's
change and **located** by bisection on the step from the earlier point:

* ``fold``: the tangent's parameter component changes sign (the branch turns;
  a real multiplier passes +1);
* ``period_doubling`` / ``neimark_sacker`` / ``branch_point``: the number of
  multipliers outside the unit circle changes through a real negative, a complex
  pair, or a real positive multiplier without a turn (only where both orbits'
  multipliers are resolved to ``TRUSTED_TOL``: not on clipping orbits, whose
  multipliers Hill's method leaves marginal);
* ``clamp_onset``: the minimum current reaches 0 (the cycle starts to clip);
* ``grazing``: the minimum gap reaches 0; the branch ends there (beyond it the
  vehicle collides);
* ``hopf``: recorded by the caller at a start from a Hopf point, and by the driver
  when the amplitude falls back to zero (another Hopf point: the branch ends).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hlstab.nonlinear.cycles.orbit import PeriodicOrbit
from hlstab.nonlinear.cycles.protocol import CycleProblem

__all__ = [
    "SPECIAL_KINDS",
    "Branch",
    "BranchPoint",
    "ContinuationOptions",
    "CycleProblem",
    "PeriodicOrbit",
    "SpecialPoint",
    "Continuation",
    "CorrectorError",
]

Float = NDArray[np.float64]

#: multiplier crossings are detected only between orbits whose multipliers are this well
#: resolved (``PeriodicOrbit.unit_circle_tol``): a growing tolerance must not fake one
TRUSTED_TOL = 1e-3

SPECIAL_KINDS = ("hopf", "fold", "period_doubling", "neimark_sacker", "branch_point",
                 "clamp_onset", "grazing")


@dataclass(frozen=True)
class ContinuationOptions:
    """Numerics of the continuation (steps in the scaled norm of ``(y, p / p_scale)``)."""

    step: float = 0.02
    min_step: float = 1e-6
    max_step: float = 0.1
    max_points: int = 200
    tol: float = 1e-10
    max_iter: int = 8
    max_turn: float = 0.3
    max_amplitude_change: float = 0.3
    p_min: float = -np.inf
    p_max: float = np.inf
    locate_iterations: int = 10
    kink_step: float = 2e-3
    divergence: float = 2.0  # a corrector step that multiplies the residual by this fails

    def __post_init__(self) -> None:
        for name in ("step", "min_step", "max_step", "tol"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be positive, got {getattr(self, name)}")
        if self.max_points < 2:
            raise ValueError(f"max_points: need at least 2, got {self.max_points}")


@dataclass(frozen=True)
class BranchPoint:
    """One corrected orbit: parameter ``p`` (SI), unknowns ``y``, unit tangent."""

    p: float
    y: Float
    tangent: Float
    orbit: PeriodicOrbit


@dataclass(frozen=True)
class SpecialPoint:
    """A located special point after branch point ``index`` (docs/model.md section 13)."""

    kind: str
    p: float
    amplitude: float
    period: float
    index: int
    orbit: PeriodicOrbit | None = None


@dataclass
class Branch:
    """A branch of periodic orbits and how it ended (``status``, ``message``)."""

    points: list[BranchPoint] = field(default_factory=list)
    special: list[SpecialPoint] = field(default_factory=list)
    status: str = "running"
    message: str = ""


class CorrectorError(RuntimeError):
    """The corrector did not converge (the message says why)."""


def _z(y: Float, p: float, ps: float) -> Float:
    return np.concatenate([y, [p / ps]])


@dataclass
class Continuation:
    """The driver (module docstring) for one problem, parameter scale and options."""

    problem: CycleProblem
    p_scale: float
    opts: ContinuationOptions = field(default_factory=ContinuationOptions)

    def _extended(self, z: Float) -> tuple[Float, Float]:
        J, dp = self.problem.jacobian(z[:-1], float(z[-1]) * self.p_scale)
        return J, dp * self.p_scale

    def point(self, z: Float, previous: Float, multipliers: bool = True) -> BranchPoint:
        """The branch point at the corrected ``z``, tangent oriented along ``previous``
        (without ``multipliers`` through the problem's ``orbit_shape`` if it has one)."""
        p = float(z[-1]) * self.p_scale
        shape = getattr(self.problem, "orbit_shape", None)
        orbit = self.problem.orbit(z[:-1], p) if multipliers or shape is None else shape(z[:-1], p)
        return BranchPoint(p=p, y=z[:-1], tangent=self.tangent(z, previous), orbit=orbit)

    def tangent(self, z: Float, previous: Float) -> Float:
        """Unit tangent of the branch at ``z``, oriented along ``previous``."""
        J, dp = self._extended(z)
        A = np.vstack([np.hstack([J, dp[:, None]]), previous[None, :]])
        rhs = np.zeros(z.size)
        rhs[-1] = 1.0
        t = np.linalg.solve(A, rhs)
        t /= np.linalg.norm(t)
        return t if t @ previous >= 0 else -t

    def correct(self, z_pred: Float, t: Float) -> tuple[Float, int]:
        """Newton on ``R(z) = 0``, ``t . (z - z_pred) = 0``; ``z`` and the iterations."""
        opts, ps, problem = self.opts, self.p_scale, self.problem
        z = z_pred.copy()
        prev = np.inf
        for it in range(1, opts.max_iter + 1):
            r = problem.residual(z[:-1], float(z[-1]) * ps)
            g = np.concatenate([r, [t @ (z - z_pred)]])
            norm = float(np.linalg.norm(g, np.inf))
            if not np.isfinite(norm):
                raise CorrectorError("the residual is not finite")
            if norm > opts.divergence * prev and it > 2:
                raise CorrectorError(f"the corrector diverges (residual {norm:.3g})")
            prev = norm
            J, dp = self._extended(z)
            A = np.vstack([np.hstack([J, dp[:, None]]), t[None, :]])
            try:
                dz = np.linalg.solve(A, -g)
            except np.linalg.LinAlgError as exc:
                raise CorrectorError("singular corrector matrix") from exc
            z = z + dz
            if float(np.linalg.norm(dz, np.inf)) < opts.tol and norm < 1e3 * opts.tol:
                return z, it
        res = float(np.linalg.norm(problem.residual(z[:-1], float(z[-1]) * ps), np.inf))
        if res < opts.tol:
            return z, opts.max_iter
        raise CorrectorError(f"no convergence in {opts.max_iter} iterations (residual {res:.3g})")

    def start(self, z0: Float, z1: Float) -> BranchPoint:
        """The first branch point: ``z1`` (a prediction) corrected on the hyperplane through
        it orthogonal to the chord from ``z0`` (for example the Hopf point, amplitude 0)."""
        t = (z1 - z0) / np.linalg.norm(z1 - z0)
        z, _ = self.correct(z1, t)
        return self.point(z, t)

    def run(self, first: BranchPoint, special: list[SpecialPoint] | None = None,
            progress: Callable[[int, BranchPoint], None] | None = None) -> Branch:
        """Continue from ``first`` (with its tangent) for at most ``max_points`` points."""
        opts, ps = self.opts, self.p_scale
        br = Branch(points=[first], special=list(special or []))
        h = opts.step
        a_start = first.orbit.amplitude
        while len(br.points) < opts.max_points:
            cur = br.points[-1]
            try:
                z, its = self.correct(_z(cur.y, cur.p, ps) + h * cur.tangent, cur.tangent)
                new = self.point(z, cur.tangent)
                turn = float(np.arccos(np.clip(new.tangent @ cur.tangent, -1.0, 1.0)))
                if turn > opts.max_turn and h > opts.kink_step:
                    raise CorrectorError(f"the tangent turns by {turn:.3g} rad")
                da = abs(new.orbit.amplitude - cur.orbit.amplitude)
                if da > opts.max_amplitude_change * max(cur.orbit.amplitude, a_start):
                    raise CorrectorError(f"the amplitude changes by {da:.3g} m in one step")
            except (CorrectorError, np.linalg.LinAlgError) as exc:
                h *= 0.5
                if h < opts.min_step:
                    br.status = "failed"
                    br.message = (f"step below {opts.min_step:g} after point {len(br.points) - 1} "
                                  f"(p = {cur.p:.6g}): {exc}")
                    return br
                continue
            try:
                ended = self._detect(br, cur, new, h)
            except (CorrectorError, np.linalg.LinAlgError) as exc:
                br.points.append(new)
                br.status = "failed"
                br.message = (f"locating a special point between p = {cur.p:.6g} and {new.p:.6g} "
                              f"failed: {exc}")
                return br
            if ended:
                return br
            br.points.append(new)
            if progress is not None:
                progress(len(br.points) - 1, new)
            p, o = new.p, new.orbit
            if not (opts.p_min <= p <= opts.p_max):
                br.status = "bounds"
                br.message = f"parameter {p:.6g} left [{opts.p_min:g}, {opts.p_max:g}]"
                return br
            if o.amplitude < 0.5 * a_start and o.amplitude < cur.orbit.amplitude:
                br.special.append(SpecialPoint("hopf", p, 0.0, o.period, len(br.points) - 1, None))
                br.status, br.message = "hopf", f"the amplitude falls back to 0 near p = {p:.6g}"
                return br
            if its <= 3:
                h = min(1.5 * h, opts.max_step)
        br.status, br.message = "max_points", f"{opts.max_points} points"
        return br

    def locate(self, pair: tuple[BranchPoint, BranchPoint], h: float,
               same_as_start: Callable[[BranchPoint], bool], multipliers: bool = False) -> BranchPoint:
        """Bisection on the step ``h`` from ``cur`` to ``end`` (``pair``, both accepted) for
        where ``same_as_start`` stops holding (the test needs the ``multipliers`` or only the
        orbit's shape and tangent)."""
        cur, end = pair
        lo, hi = 0.0, h
        best: BranchPoint | None = None
        zc = _z(cur.y, cur.p, self.p_scale)
        for _ in range(self.opts.locate_iterations):
            mid = 0.5 * (lo + hi)
            try:
                z, _ = self.correct(zc + mid * cur.tangent, cur.tangent)
            except CorrectorError:
                break
            bp = self.point(z, cur.tangent, multipliers)
            if same_as_start(bp):
                lo = mid
            else:
                hi, best = mid, bp
        if best is None:  # never past the change before the step's end: the accepted point
            return end
        if not multipliers:  # the located point is reported with its multipliers
            zb = _z(best.y, best.p, self.p_scale)
            best = self.point(zb, best.tangent)
        return best

    def _detect(self, br: Branch, cur: BranchPoint, new: BranchPoint, h: float) -> bool:
        """Record the special points between ``cur`` and ``new``; True if the branch ends."""
        index = len(br.points) - 1
        found: list[SpecialPoint] = []

        def add(kind: str, bp: BranchPoint) -> None:
            found.append(SpecialPoint(kind, bp.p, bp.orbit.amplitude, bp.orbit.period, index,
                                      bp.orbit))

        if np.sign(new.tangent[-1]) != np.sign(cur.tangent[-1]) and cur.tangent[-1] != 0:
            s0 = np.sign(cur.tangent[-1])
            add("fold", self.locate((cur, new), h, lambda b: bool(np.sign(b.tangent[-1]) == s0)))
        n0 = cur.orbit.n_unstable
        trusted = max(cur.orbit.unit_circle_tol, new.orbit.unit_circle_tol) <= TRUSTED_TOL
        if trusted and new.orbit.n_unstable != n0:
            bp = self.locate((cur, new), h, lambda b: b.orbit.n_unstable == n0, multipliers=True)
            kind = _crossing_kind(bp.orbit)
            if not (kind == "branch_point" and found and found[0].kind == "fold"):
                add(kind, bp)
        eps = 1e-9 * max(float(np.max(cur.orbit.current)), 1.0)
        if cur.orbit.min_current > eps >= new.orbit.min_current:
            add("clamp_onset", self.locate((cur, new), h, lambda b: b.orbit.min_current > eps))
        ended = False
        if cur.orbit.min_gap > 0 >= new.orbit.min_gap:
            add("grazing", self.locate((cur, new), h, lambda b: b.orbit.min_gap > 0))
            ended = True
        found.sort(key=lambda s: abs(s.p - cur.p))
        br.special.extend(found)
        if ended:
            br.status = "grazing"
            br.message = "the minimum gap reaches 0: the vehicle collides beyond"
        return ended


def _crossing_kind(o: PeriodicOrbit) -> str:
    """The kind of the non-trivial multiplier nearest the unit circle."""
    mult = np.delete(o.multipliers, o.trivial) if o.trivial >= 0 else o.multipliers
    if mult.size == 0:
        return "branch_point"
    mu = mult[int(np.argmin(np.abs(np.abs(mult) - 1.0)))]
    if abs(mu.imag) > 1e-6 * max(abs(mu), 1.0) and 1e-3 < abs(np.angle(mu)) < np.pi - 1e-3:
        return "neimark_sacker"
    return "period_doubling" if mu.real < 0 else "branch_point"
