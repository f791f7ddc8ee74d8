"""Shooting as a method of the branch commands, and the switch from harmonic balance to
shooting where the cycle starts to clip (docs/model.md section 13).

`shooting_problem` builds the shooting corrector of the PD magnet on a guideway (the
fast solver's rational fit at the branch's speed); `hopf_branch_by_shooting` continues
a branch from a Hopf point by shooting alone; `switch_to_shooting` takes a
harmonic-balance branch that ended before a clamp onset (status ``switch``) and goes on
by shooting from its last point, after checking that shooting's corrector converges to
the same cycle there (`SWITCH_TOLERANCE`): else the branch ends there, ``failed``, with
the two orbits in the message (it never continues on another cycle).

Why the switch (docs/cycles-methods.md): harmonic balance is spectral on smooth cycles
(exact receptance, a few tens of milliseconds an orbit, the multipliers by Hill's
method to 1e-6), while on a clipping cycle its series converges like ``N^-2`` and Hill's
multipliers are unreliable (no saltation in the frequency domain); shooting's events
and saltation matrices make the clipping orbit and its multipliers exact to the
integration's accuracy, at about ten times the cost an orbit.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ...linear.hopf import HopfPoints
from ...model.guideway import Guideway
from ...model.suspension import MagnetSuspension
from ..plant import Plant
from .continuation import Branch, ContinuationOptions, SpecialPoint
from .shooting import ShootingError, ShootingProblem
from .shooting_start import (
    branch_from_hopf,
    correct,
    guess_from_samples,
    shooting_continuation,
    shooting_options,
)

__all__ = ["STEP_SCALE", "SWITCH_TOLERANCE", "branches_from_samples", "hopf_branch_by_shooting", "plant_of",
           "shooting_problem", "switch_to_shooting"]

#: relative distance in amplitude, period and mean gap within which the shooting orbit is
#: "the same cycle" as the harmonic-balance one it starts from (measured on smooth cycles:
#: 2e-5, 2e-7, 1.4e-7 near the Hopf point, less further out: the fit's 1e-5 moves the Hopf
#: point by 4e-7 of Kd; docs/cycles-methods.md)
SWITCH_TOLERANCE = 1e-3
#: shooting's largest step is this times the configured ``max_step``: its unknowns (the fast
#: solver's states in mm, 0.1 m/s, ...) move less along a branch per unit of scaled
#: arclength than harmonic balance's; measured on the clipping branch at 1.3 c_cr, 20 kV/m:
#: 30 points instead of 66 between the clamp onset and grazing, the special points the same
#: to 0.6 V s/m, the predictor's residual still below 1e-4
STEP_SCALE = 3.0


def plant_of(sus: MagnetSuspension, guideway: Guideway, kp: float, kd: float, v: float) -> Plant:
    """The fast solver's plant of the magnet on ``guideway`` at speed ``v`` (m/s) and the gains
    (SI), its steady state from the guideway's static receptance; no voltage limit (the
    model of ``hlstab cycles``: the clamp ``I >= 0`` only, as harmonic balance)."""
    ss = sus.steady_state(float(complex(guideway.receptance(0.0, v)).real), v)
    return Plant(M=sus.M, C=sus.C, R=sus.R, gap=sus.gap, g=sus.g, Kp=float(kp), Kd=float(kd),
                 w0_ss=ss.w0_ss, u_ss=ss.u_ss, v=float(v))


def shooting_problem(sus: MagnetSuspension, guideway: Guideway, kp: float, kd: float,  # noqa: PLR0913
                     v: float, parameter: str, fit_tolerance: float = 1e-4,
                     fit_band: float | None = None) -> ShootingProblem:
    """The shooting corrector in ``parameter`` (``"kp"`` or ``"kd"``; ``"v"`` refused: the fit
    changes with the speed) on the rational fit of ``guideway`` at ``v`` (band
    `hlstab.nonlinear.solvers.fast.automatic_band` at these gains unless given)."""
    from ..rational import state_space_guideway
    from ..solvers.fast import automatic_band

    names = {"kp": "Kp", "kd": "Kd"}
    if parameter not in names:
        raise ShootingError(f"parameter = {parameter!r}: shooting continues in Kp or Kd only (the "
                            "rational fit changes with the speed, and with it the state "
                            "dimension): use harmonic balance along v_ratio", parameter="method")
    plant = plant_of(sus, guideway, kp, kd, v)
    band = fit_band if fit_band is not None else automatic_band(guideway, v, plant)
    fit = state_space_guideway(guideway, v, band, fit_tolerance)
    return ShootingProblem(plant, fit.model, names[parameter])


def hopf_branch_by_shooting(problem: ShootingProblem, hopf: HopfPoints, index: int,
                            amplitude: float, opts: ContinuationOptions) -> Branch:
    """The branch born at Hopf point ``index`` of ``hopf`` (`hlstab.linear.hopf.HopfPoints`)
    by shooting: the first cycle where the normal form puts the gap amplitude ``amplitude``
    (m), then the shared continuation with `shooting_options`."""
    gain = problem.parameter.lower()
    dmu = float((hopf.dmu_dkd if gain == "kd" else hopf.dmu_dkp)[index])
    ell = float(hopf.ell[index])
    distance = abs(ell / dmu) * amplitude**2 if dmu != 0 and math.isfinite(ell / dmu) else 100.0
    return branch_from_hopf(problem, hopf, index, distance=max(distance, 1e-3),
                            opts=shooting_options(opts, STEP_SCALE))


def switch_to_shooting(branch: Branch, problem: ShootingProblem,
                       opts: ContinuationOptions) -> Branch:
    """``branch`` (harmonic balance, ended with status ``switch`` before a clamp onset)
    continued by shooting from its last point (module docstring): one branch, its points by
    both methods (each orbit says which), the special points of both."""
    if branch.status != "switch" or not branch.points:
        return branch
    last = branch.points[-1]
    o = last.orbit
    try:
        y0 = guess_from_samples(problem, last.p, o.gap, o.current, o.period)
        y, _ = correct(problem, y0, last.p, problem.options.tol, problem.options.max_iter)
        shot = problem.orbit(y, last.p)
    except (ShootingError, np.linalg.LinAlgError) as exc:
        return replace(branch, status="failed", message=f"{branch.message}; the switch to shooting "
                       f"at p = {last.p:.6g} failed: {exc}")
    dist = {name: abs(getattr(shot, name) / getattr(o, name) - 1.0)
            for name in ("amplitude", "period", "mean_gap")}
    if max(dist.values()) > SWITCH_TOLERANCE:
        far = ", ".join(f"{k} {v:.2g}" for k, v in dist.items())
        return replace(branch, status="failed", message=(
            f"{branch.message}; at p = {last.p:.6g} shooting converged to another cycle than "
            f"harmonic balance (relative distances {far} > {SWITCH_TOLERANCE:g}): the branch "
            "stops here"))
    cont = shooting_continuation(problem, shooting_options(
        replace(opts, max_points=max(2, opts.max_points - len(branch.points) + 1)), STEP_SCALE))
    t0 = np.zeros(y.size + 1)
    t0[-1] = 1.0 if last.tangent[-1] >= 0 else -1.0
    first = cont.point(np.concatenate([y, [last.p / cont.p_scale]]), t0)
    rest = cont.run(first)
    offset = len(branch.points) - 1
    special = list(branch.special) + [
        SpecialPoint(s.kind, s.p, s.amplitude, s.period, s.index + offset, s.orbit)
        for s in rest.special]
    return Branch(points=branch.points[:-1] + rest.points, special=special, status=rest.status,
                  message=(f"harmonic balance to p = {last.p:.6g} ({branch.message}), shooting "
                           f"from there: {rest.message}"))


def branches_from_samples(problem: ShootingProblem, p: float,
                          samples: tuple[np.ndarray, np.ndarray, float],
                          opts: ContinuationOptions) -> list[Branch]:
    """The cycle of one period of samples ``(gap, current, period)`` (a settled simulation)
    corrected by shooting at ``p`` and continued both ways (two branches)."""
    gap, current, period = samples
    y, _ = correct(problem, guess_from_samples(problem, p, gap, current, period), p,
                   problem.options.tol, problem.options.max_iter)
    cont = shooting_continuation(problem, shooting_options(opts, STEP_SCALE))
    z = np.concatenate([y, [p / cont.p_scale]])
    out = []
    for sign in (1.0, -1.0):
        t0 = np.zeros(z.size)
        t0[-1] = sign
        out.append(cont.run(cont.point(z, t0)))
    return out
