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
tangent (with ``reuse_jacobian`` a chord method: the Jacobian of the last point
until the residual stops contracting by half, then a fresh one; a method whose
Jacobian is costly, shooting's variational equations, then pays for one
Jacobian a point), step control (grow after an easy corrector, halve after a failure or a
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
  with ``clamp_corner`` (shooting, whose orbits switch at events) the branch
  may have a **corner** there: the vector field is non-smooth from there on,
  the monodromy jumps (the current-off saltation does not tend to the identity)
  and the clipping half-branch can leave in any direction, back along the
  smooth one included (a non-smooth fold), where no hyperplane orthogonal to
  the old tangent meets it. When a step fails where the minimum current,
  extrapolated along the branch, reaches 0 within it (or a step below
  ``kink_step`` fails at an orbit whose minimum current is within 1e-4 of its
  peak), or a step crosses the onset, the driver locates the onset (secant
  steps on the minimum current), restarts from it along the clipping
  half-branch's own tangent (the problem's ``clipping_jacobian``: the limit
  from the clipping side), the orientation in which a short trial step clips
  more (never the smooth half it came from), and records a ``fold`` at the
  onset when the parameter turns back there;
* ``grazing``: the minimum gap reaches 0; the branch ends there (beyond it the
  vehicle collides). A method whose orbits cannot have a negative gap
  (shooting: the collision is a terminal event) raises a `CorrectorError` with
  ``collision = True`` for a step whose orbit would collide; when the minimum
  gap extrapolated along the branch reaches 0 within that step, the driver
  bisects on the step for the last orbit that does not collide, and ends the
  branch there as ``grazing`` once its minimum gap is below
  ``graze_gap`` of the mean gap (else the collision was a poor guess: the step
  is halved as for any failure);
* with ``switch_at_clamp_onset`` the branch ends (status ``switch``) at the last point
  before a clamp onset, for a method that handles clipping cycles to go on from there
  (`hlstab.nonlinear.cycles.branches`: harmonic balance, then shooting);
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
    reuse_jacobian: bool = False  # chord corrector from the last point's Jacobian
    easy_iterations: int = 3  # a corrector this quick lets the step grow
    clamp_corner: bool = False  # restart along the clipping half-branch at a clamp onset
    switch_at_clamp_onset: bool = False  # end the branch (status "switch") before a clamp onset
    graze_gap: float = 2e-3  # grazing: min gap below this share of the mean gap (collision steps)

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
    #: ``[dR/dy, dR/dp * p_scale]`` at the point (kept only for ``reuse_jacobian``)
    jacobian: Float | None = field(default=None, repr=False, compare=False)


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
    """The corrector did not converge (the message says why). ``collision``: the orbit
    of the step would close the gap (module docstring, ``grazing``)."""

    collision: bool = False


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

    def point(self, z: Float, previous: Float, multipliers: bool = True,
              tangent: bool = True) -> BranchPoint:
        """The branch point at the corrected ``z``, tangent oriented along ``previous``
        (without ``multipliers`` through the problem's ``orbit_shape`` if it has one; without
        ``tangent`` the point carries ``previous`` and no Jacobian: no variational equations
        for shooting, while a special point is located by a test that needs neither)."""
        p = float(z[-1]) * self.p_scale
        shape = getattr(self.problem, "orbit_shape", None)
        if not tangent:
            orbit = shape(z[:-1], p) if shape is not None and not multipliers else \
                self.problem.orbit(z[:-1], p)
            return BranchPoint(p=p, y=z[:-1], tangent=np.array(previous, dtype=float), orbit=orbit)
        J, dp = self._extended(z)
        Jz = np.hstack([J, dp[:, None]])
        t = self.tangent(z, previous, Jz)
        orbit = self.problem.orbit(z[:-1], p) if multipliers or shape is None else shape(z[:-1], p)
        return BranchPoint(p=p, y=z[:-1], tangent=t, orbit=orbit,
                           jacobian=Jz if self.opts.reuse_jacobian else None)

    def tangent(self, z: Float, previous: Float, jacobian: Float | None = None) -> Float:
        """Unit tangent of the branch at ``z``, oriented along ``previous`` (``jacobian``:
        ``[dR/dy, dR/dp * p_scale]`` at ``z`` if known)."""
        if jacobian is None:
            J, dp = self._extended(z)
            jacobian = np.hstack([J, dp[:, None]])
        A = np.vstack([jacobian, previous[None, :]])
        rhs = np.zeros(z.size)
        rhs[-1] = 1.0
        t = np.linalg.solve(A, rhs)
        t /= np.linalg.norm(t)
        return t if t @ previous >= 0 else -t

    def correct(self, z_pred: Float, t: Float, jacobian: Float | None = None) -> tuple[Float, int]:
        """Newton on ``R(z) = 0``, ``t . (z - z_pred) = 0``; ``z`` and the iterations. With
        ``jacobian`` (``[dR/dy, dR/dp * p_scale]`` near ``z_pred``) a quasi-Newton method:
        that matrix with Broyden's rank-one updates while the residual at least halves each
        iteration (or is within 10 ``tol`` of converged: a residual whose floor is an
        integration's accuracy does not halve there), then fresh Jacobians; converged as soon
        as the residual is below ``tol`` where it was evaluated."""
        opts, ps, problem = self.opts, self.p_scale, self.problem
        z = z_pred.copy()
        prev = np.inf
        chord = None if jacobian is None else np.array(jacobian, dtype=float)
        max_iter = opts.max_iter if chord is None else 2 * opts.max_iter
        r_prev: Float | None = None
        dz = np.zeros(z.size)
        for it in range(1, max_iter + 1):
            r = problem.residual(z[:-1], float(z[-1]) * ps)
            g = np.concatenate([r, [t @ (z - z_pred)]])
            norm = float(np.linalg.norm(g, np.inf))
            if not np.isfinite(norm):
                raise CorrectorError("the residual is not finite")
            if jacobian is not None and it > 1 and norm < opts.tol:
                return z, it - 1  # converged where the residual was evaluated (its flight kept)
            if chord is not None and it > 1 and norm > max(0.5 * prev, 10 * opts.tol):
                chord = None  # not contracting fast enough: Newton from here
                prev = np.inf
            if chord is not None and r_prev is not None:  # Broyden: the secant condition
                chord += np.outer((r - r_prev) - chord @ dz, dz) / float(dz @ dz)
            r_prev = r
            if norm > opts.divergence * prev and it > 2 and norm > 10 * opts.tol:
                raise CorrectorError(f"the corrector diverges (residual {norm:.3g})")
            prev = norm
            if chord is not None:
                Jz = chord
            else:
                J, dp = self._extended(z)
                Jz = np.hstack([J, dp[:, None]])
            A = np.vstack([Jz, t[None, :]])
            try:
                dz = np.linalg.solve(A, -g)
            except np.linalg.LinAlgError as exc:
                raise CorrectorError("singular corrector matrix") from exc
            z = z + dz
            if float(np.linalg.norm(dz, np.inf)) < opts.tol and norm < 1e3 * opts.tol:
                return z, it
        res = float(np.linalg.norm(problem.residual(z[:-1], float(z[-1]) * ps), np.inf))
        if res < opts.tol:
            return z, max_iter
        raise CorrectorError(f"no convergence in {max_iter} iterations (residual {res:.3g})")

    def start(self, z0: Float, z1: Float) -> BranchPoint:
        """The first branch point: ``z1`` (a prediction) corrected on the hyperplane through
        it orthogonal to the chord from ``z0`` (for example the Hopf point, amplitude 0)."""
        t = (z1 - z0) / np.linalg.norm(z1 - z0)
        z, _ = self.correct(z1, t)
        return self.point(z, t)

    def run(self, first: BranchPoint, special: list[SpecialPoint] | None = None,
            progress: Callable[[int, BranchPoint], None] | None = None) -> Branch:
        """Continue from ``first`` (with its tangent) for at most ``max_points`` points."""
        opts = self.opts
        br = Branch(points=[first], special=list(special or []))
        h = opts.step
        a_start = first.orbit.amplitude
        tried = {"corner": -1, "grazing": -1}  # the points from which these were last looked for
        if not (opts.p_min <= first.p <= opts.p_max):  # the first cycle already lies past a bound
            self.end_at_bound(br, 0)
            return br
        while len(br.points) < opts.max_points:
            cur = br.points[-1]
            try:
                new, its = self._step(cur, h, a_start)
            except (CorrectorError, np.linalg.LinAlgError) as exc:
                outcome = self._after_failure(br, cur, h, exc, tried, progress)
                if outcome == "ended":
                    return br
                if outcome == "restarted":
                    h = opts.step
                    continue
                h *= 0.5
                if h < opts.min_step:
                    br.status = "failed"
                    br.message = (f"step below {opts.min_step:g} after point {len(br.points) - 1} "
                                  f"(p = {cur.p:.6g}): {exc}")
                    return br
                continue
            try:
                added = self._detect(br, cur, new, h)
            except (CorrectorError, np.linalg.LinAlgError) as exc:
                br.points.append(new)
                br.status = "failed"
                br.message = (f"locating a special point between p = {cur.p:.6g} and {new.p:.6g} "
                              f"failed: {exc}")
                return br
            if added is None:
                return br
            for bp in added:
                br.points.append(bp)
                if progress is not None:
                    progress(len(br.points) - 1, bp)
            last = added[-1]
            p, o = last.p, last.orbit
            if not (opts.p_min <= p <= opts.p_max):
                self.end_at_bound(br, len(br.points) - len(added))  # >= 1
                return br
            if o.amplitude < 0.5 * a_start and o.amplitude < cur.orbit.amplitude:
                br.special.append(SpecialPoint("hopf", p, 0.0, o.period, len(br.points) - 1, None))
                br.status, br.message = "hopf", f"the amplitude falls back to 0 near p = {p:.6g}"
                return br
            if len(added) > 1:
                h = opts.step  # restarted at a corner
            elif its <= opts.easy_iterations:
                h = min(1.5 * h, opts.max_step)
        br.status, br.message = "max_points", f"{opts.max_points} points"
        return br

    def end_at_bound(self, br: Branch, first_new: int) -> None:
        """End ``br``, whose points from ``first_new`` on were just added and whose last one
        lies outside ``[p_min, p_max]``, on the bound it crossed: the points (and special
        points) past the bound are dropped and the orbit at the bound itself is corrected
        with the parameter held there (the corrector's hyperplane ``p = bound``), from the
        chord between the last point inside and the first outside (``first_new = 0``: the
        first point itself lies outside, and is the prediction with ``p`` moved to the
        bound). Status ``bounds``; if that correction fails the first point outside is
        kept and the message says so."""
        opts, ps = self.opts, self.p_scale
        k = next(i for i in range(first_new, len(br.points))
                 if not (opts.p_min <= br.points[i].p <= opts.p_max))
        outside = br.points[k]
        bound = opts.p_max if outside.p > opts.p_max else opts.p_min
        br.status = "bounds"
        z1 = _z(outside.y, outside.p, ps)
        if k == 0:
            pred, previous = z1.copy(), outside.tangent
            pred[-1] = bound / ps
        else:
            inside = br.points[k - 1]
            z0 = _z(inside.y, inside.p, ps)
            pred = z0 + (bound - inside.p) / (outside.p - inside.p) * (z1 - z0)
            previous = inside.tangent
        e_p = np.zeros(z1.size)
        e_p[-1] = 1.0
        try:
            z, _ = self.correct(pred, e_p)
            end = self.point(z, previous)
        except (CorrectorError, np.linalg.LinAlgError) as exc:
            del br.points[k + 1:]
            br.message = (f"parameter {outside.p:.6g} left [{opts.p_min:g}, {opts.p_max:g}]; "
                          f"the orbit at the bound {bound:.6g} did not correct: {exc}")
            return
        del br.points[k:]
        br.special = [sp for sp in br.special if sp.index < k - 1 or
                      (sp.index <= max(k - 1, 0) and opts.p_min <= sp.p <= opts.p_max)]
        br.points.append(end)
        br.message = f"reached the end of [{opts.p_min:g}, {opts.p_max:g}] at {bound:.6g}"

    def _step(self, cur: BranchPoint, h: float, a_start: float) -> tuple[BranchPoint, int]:
        """One predictor-corrector step of length ``h`` from ``cur`` and its iterations; a
        `CorrectorError` if it fails or is rejected (module docstring)."""
        opts = self.opts
        z, its = self.correct(_z(cur.y, cur.p, self.p_scale) + h * cur.tangent, cur.tangent,
                              cur.jacobian)
        new = self.point(z, cur.tangent)
        turn = float(np.arccos(np.clip(new.tangent @ cur.tangent, -1.0, 1.0)))
        if turn > opts.max_turn and h > opts.kink_step:
            raise CorrectorError(f"the tangent turns by {turn:.3g} rad")
        da = abs(new.orbit.amplitude - cur.orbit.amplitude)
        if da > opts.max_amplitude_change * max(cur.orbit.amplitude, a_start):
            raise CorrectorError(f"the amplitude changes by {da:.3g} m in one step")
        return new, its

    def _after_failure(self, br: Branch, cur: BranchPoint, h: float,  # noqa: PLR0913
                       exc: Exception, tried: dict[str, int],
                       progress: Callable[[int, BranchPoint], None] | None) -> str:
        """After a failed step from ``cur``: ``"restarted"`` (a corner at a clamp onset turned,
        its points appended), ``"ended"`` (grazing) or ``"halve"`` (module docstring)."""
        opts, n = self.opts, len(br.points)
        at_onset = self._ahead(br, h, "min_current") or (h < opts.kink_step and _near_onset(cur))
        if opts.clamp_corner and tried["corner"] != n and at_onset and cur.orbit.min_current > 0:
            tried["corner"] = n  # the steps fail at the onset: a corner?
            try:
                added = self._corner(br, cur, self._onset_ahead(br, cur), None, _current_eps(cur))
            except (CorrectorError, np.linalg.LinAlgError):
                added = []
            for bp in added:
                br.points.append(bp)
                if progress is not None:
                    progress(len(br.points) - 1, bp)
            if added:
                return "restarted"
        if getattr(exc, "collision", False) and tried["grazing"] != n and self._ahead(br, h, "min_gap"):
            tried["grazing"] = n
            if self._graze(br, cur, h):
                return "ended"
        return "halve"

    def locate(self, pair: tuple[BranchPoint, BranchPoint], h: float,
               same_as_start: Callable[[BranchPoint], bool], multipliers: bool = False,
               tangent: bool = True) -> BranchPoint:
        """Bisection on the step ``h`` from ``cur`` to ``end`` (``pair``, both accepted) for
        where ``same_as_start`` stops holding (the test needs the ``multipliers``, the
        ``tangent`` or only the orbit's shape); the point found is returned complete."""
        cur, end = pair
        lo, hi = 0.0, h
        best: BranchPoint | None = None
        zc = _z(cur.y, cur.p, self.p_scale)
        for _ in range(self.opts.locate_iterations):
            mid = 0.5 * (lo + hi)
            try:
                z, _ = self.correct(zc + mid * cur.tangent, cur.tangent, cur.jacobian)
            except CorrectorError:
                break
            bp = self.point(z, cur.tangent, multipliers, tangent)
            if same_as_start(bp):
                lo = mid
            else:
                hi, best = mid, bp
        if best is None:  # never past the change before the step's end: the accepted point
            return end
        if not multipliers:  # the located point is reported with its multipliers and tangent
            zb = _z(best.y, best.p, self.p_scale)
            best = self.point(zb, best.tangent)
        return best

    def _ahead(self, br: Branch, h: float, name: str) -> bool:
        """The orbit's ``name`` (``min_gap``, ``min_current``), extrapolated along the last two
        points, reaches 0 within the step ``h`` (grazing, a clamp onset ahead)."""
        if len(br.points) < 2:
            return False
        a, b = br.points[-2], br.points[-1]
        ds = float(np.linalg.norm(_z(b.y, b.p, self.p_scale) - _z(a.y, a.p, self.p_scale)))
        if ds == 0:
            return False
        va, vb = getattr(a.orbit, name), getattr(b.orbit, name)
        return bool(vb > 0 and vb + h * (vb - va) / ds <= 0)

    def _graze(self, br: Branch, cur: BranchPoint, h: float) -> bool:
        """Bisection on the step from ``cur`` (whose step ``h`` collides) for the last orbit
        that does not collide; True (the branch ends, ``grazing``) when its minimum gap is
        below ``graze_gap`` of its mean gap."""
        opts = self.opts
        lo, hi = 0.0, h
        best: BranchPoint | None = None
        zc = _z(cur.y, cur.p, self.p_scale)
        for _ in range(3 * opts.locate_iterations):
            mid = 0.5 * (lo + hi)
            try:
                z, _ = self.correct(zc + mid * cur.tangent, cur.tangent, cur.jacobian)
                bp = self.point(z, cur.tangent, multipliers=False, tangent=False)
            except (CorrectorError, np.linalg.LinAlgError):
                hi = mid  # collides (or no orbit: past the edge of the orbits that exist)
                continue
            if bp.orbit.min_gap <= 0:
                hi = mid
                continue
            lo, best = mid, bp
            if bp.orbit.min_gap <= opts.graze_gap * bp.orbit.mean_gap:
                break
        if best is None or best.orbit.min_gap > opts.graze_gap * best.orbit.mean_gap:
            return False
        best = self.point(_z(best.y, best.p, self.p_scale), cur.tangent)
        br.points.append(best)
        o = best.orbit
        br.special.append(SpecialPoint("grazing", best.p, o.amplitude, o.period,
                                       len(br.points) - 1, o))
        br.status = "grazing"
        br.message = (f"the minimum gap reaches 0 (the last orbit that does not collide: minimum "
                      f"gap {o.min_gap:.3g} m at p = {best.p:.6g}): the vehicle collides beyond")
        return True

    def _onset_ahead(self, br: Branch, cur: BranchPoint) -> BranchPoint:
        """The smooth orbit where the minimum current reaches 0: secant steps in arclength from
        the last two points (at most 6, each corrected a little short of the predicted
        zero), until the minimum current is below 1e-7 of the peak; ``cur`` if none is found."""
        if len(br.points) < 2:
            return cur
        a, b = br.points[-2], cur
        for _ in range(6):
            zb = _z(b.y, b.p, self.p_scale)
            ds = float(np.linalg.norm(zb - _z(a.y, a.p, self.p_scale)))
            drop = a.orbit.min_current - b.orbit.min_current
            if not (ds > 0 and drop > 0):
                break
            h = b.orbit.min_current * ds / drop
            found = None
            for share in (0.999, 0.9, 0.5):
                try:
                    z, _ = self.correct(zb + share * h * b.tangent, b.tangent, b.jacobian)
                    bp = self.point(z, b.tangent)
                except (CorrectorError, np.linalg.LinAlgError):
                    continue
                o = bp.orbit
                if o.current_off_fraction == 0 and 0 < o.min_current < b.orbit.min_current:
                    found = bp
                    break
            if found is None:
                break
            a, b = b, found
            if b.orbit.min_current <= 1e-7 * float(np.max(b.orbit.current)):
                break
        return b

    def _corner(self, br: Branch, cur: BranchPoint, onset: BranchPoint,
                new: BranchPoint | None, eps: float) -> list[BranchPoint]:
        """The clipping half-branch from the clamp ``onset`` (module docstring), its special
        points recorded: the clipping orbit nearest the onset (the onset or ``new`` if one
        clips, else the onset with the problem's ``clipping_jacobian``, the limit from the
        clipping side) and from it one step each way along its tangent; the way whose orbit
        clips more continues the branch.  Returns the points to append after ``cur``."""
        def clips(b: BranchPoint) -> bool:
            return b.orbit.min_current <= eps and b.orbit.current_off_fraction > 0

        ps = self.p_scale
        base = next((b for b in (onset, new) if b is not None and clips(b)), None)
        clipping_jacobian = getattr(self.problem, "clipping_jacobian", None)
        if base is not None:
            zb, t_c, jac = _z(base.y, base.p, ps), base.tangent, base.jacobian
        elif clipping_jacobian is not None:
            base = onset
            zb = _z(onset.y, onset.p, ps)
            J, dp = clipping_jacobian(onset.y, onset.p)
            jac = np.hstack([J, dp[:, None] * ps])
            t_c = self.tangent(zb, cur.tangent, jac)
        else:
            raise CorrectorError(f"past the clamp onset at p = {onset.p:.6g} no clipping orbit")
        off0 = base.orbit.current_off_fraction
        found: list[tuple[float, BranchPoint]] = []
        errors: list[str] = []
        for h in (self.opts.step, 0.2 * self.opts.step):
            for sign in (1.0, -1.0):
                try:
                    z, _ = self.correct(zb + h * sign * t_c, sign * t_c, jac)
                    bp = self.point(z, sign * t_c)
                except (CorrectorError, np.linalg.LinAlgError) as exc:
                    errors.append(str(exc))
                    continue
                if clips(bp) and bp.orbit.current_off_fraction > off0:
                    found.append((bp.orbit.current_off_fraction, bp))
            if found:
                break
        if not found:
            raise CorrectorError(f"past the clamp onset at p = {onset.p:.6g} no clipping orbit "
                                 f"continues the branch ({'; '.join(errors) or 'none clips more'})")
        _, first = max(found, key=lambda f: f[0])
        index = len(br.points) - 1
        o = onset.orbit

        def add(kind: str) -> None:
            br.special.append(SpecialPoint(kind, onset.p, o.amplitude, o.period, index, o))

        add("clamp_onset")
        if (first.p - onset.p) * (onset.p - cur.p if onset is not cur else cur.tangent[-1]) < 0:
            add("fold")  # the branch turns back at the corner: a non-smooth fold
        elif first.orbit.n_unstable != cur.orbit.n_unstable:
            add("branch_point")  # the stability changes at the corner without a turn
        out: list[BranchPoint] = []
        for b in (onset, base, first):
            if b is not cur and all(b is not o for o in out):
                out.append(b)
        return out

    def _detect(self, br: Branch, cur: BranchPoint, new: BranchPoint,
                h: float) -> list[BranchPoint] | None:
        """Record the special points between ``cur`` and ``new``; the points to append (``new``,
        or at a corner the onset and the first clipping point), None if the branch ends."""
        index = len(br.points) - 1
        found: list[SpecialPoint] = []

        def add(kind: str, bp: BranchPoint, at: int = index) -> None:
            found.append(SpecialPoint(kind, bp.p, bp.orbit.amplitude, bp.orbit.period, at,
                                      bp.orbit))

        eps = _current_eps(cur)
        onset_crossed = cur.orbit.min_current > eps >= new.orbit.min_current
        if onset_crossed and self.opts.switch_at_clamp_onset:  # another method goes on from cur
            br.status = "switch"
            br.message = f"the cycle starts to clip between p = {cur.p:.6g} and {new.p:.6g}"
            return None
        if onset_crossed and self.opts.clamp_corner:
            onset = self.locate((cur, new), h, lambda b: b.orbit.min_current > eps, tangent=False)
            return self._corner(br, cur, onset, new, eps)
        if np.sign(new.tangent[-1]) != np.sign(cur.tangent[-1]) and cur.tangent[-1] != 0:
            s0 = np.sign(cur.tangent[-1])
            add("fold", self.locate((cur, new), h, lambda b: bool(np.sign(b.tangent[-1]) == s0)))
        n0 = cur.orbit.n_unstable
        trusted = max(cur.orbit.unit_circle_tol, new.orbit.unit_circle_tol) <= TRUSTED_TOL
        if trusted and new.orbit.n_unstable != n0:
            bp = self.locate((cur, new), h, lambda b: b.orbit.n_unstable == n0, multipliers=True,
                             tangent=False)
            kind = _crossing_kind(bp.orbit)
            if not (kind == "branch_point" and found and found[0].kind == "fold"):
                add(kind, bp)
        if onset_crossed:
            add("clamp_onset", self.locate((cur, new), h, lambda b: b.orbit.min_current > eps,
                                           tangent=False))
        ended = False
        if cur.orbit.min_gap > 0 >= new.orbit.min_gap:
            add("grazing", self.locate((cur, new), h, lambda b: b.orbit.min_gap > 0, tangent=False))
            ended = True
        found.sort(key=lambda s: abs(s.p - cur.p))
        br.special.extend(found)
        if ended:
            br.status = "grazing"
            br.message = "the minimum gap reaches 0: the vehicle collides beyond"
            return None
        return [new]


def _current_eps(bp: BranchPoint) -> float:
    """The current below which an orbit counts as clipping (A)."""
    return 1e-9 * max(float(np.max(bp.orbit.current)), 1.0)


def _near_onset(bp: BranchPoint) -> bool:
    """The orbit's smallest current is within 1e-4 of its largest above 0: at a clamp onset."""
    o = bp.orbit
    return 0 < o.min_current <= 1e-4 * float(np.max(o.current))


def _crossing_kind(o: PeriodicOrbit) -> str:
    """The kind of the non-trivial multiplier nearest the unit circle."""
    mult = np.delete(o.multipliers, o.trivial) if o.trivial >= 0 else o.multipliers
    if mult.size == 0:
        return "branch_point"
    mu = mult[int(np.argmin(np.abs(np.abs(mult) - 1.0)))]
    if abs(mu.imag) > 1e-6 * max(abs(mu), 1.0) and 1e-3 < abs(np.angle(mu)) < np.pi - 1e-3:
        return "neimark_sacker"
    return "period_doubling" if mu.real < 0 else "branch_point"
