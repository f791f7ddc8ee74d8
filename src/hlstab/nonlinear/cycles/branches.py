"""Branches of periodic orbits from the Hopf points of a line (docs/model.md sections 11, 13).

`hopf_branches` finds every Hopf point of the PD magnet on ``guideway`` along one
parameter (``"kd"`` at fixed ``kp`` and speed, ``"kp"`` at fixed ``kd``, ``"v"`` at
fixed gains) with `hlstab.linear.hopf`, and continues the branch of cycles born at
each, into the side where the normal form puts the cycle, by the query's ``method``:

* ``"harmonic_balance"`` (`hlstab.nonlinear.cycles.harmonic`, the exact receptance);
* ``"shooting"`` (`hlstab.nonlinear.cycles.shooting`, the fast solver's fit; ``kp`` and
  ``kd`` only);
* ``"auto"``: harmonic balance while the cycle is smooth, shooting from the last point
  before the clamp onset on (`hlstab.nonlinear.cycles.shooting_branch`); along the
  speed, where shooting does not continue, harmonic balance throughout (its clipping
  points then marginal, and the branch's message says so).

`parameter_hopf_branches` does the same along a physical parameter (a [sweep] axis) from
the Hopf points `hlstab.linear.parameter_hopf.hopf_along_parameter` located there, by
harmonic balance on `ParameterBalance` (its reference value the Hopf point's).

Pure physics on arrays: no config objects.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ...linear.hopf import HopfPoints, MagnetOnGuideway, hopf_on_line, speed_crossings
from ...linear.parameter_hopf import ParameterHopfPoints
from ...model.guideway import Guideway
from ...model.suspension import MagnetSuspension
from .continuation import Branch, ContinuationOptions
from .harmonic import HarmonicBalance
from .parameter import ModelAt, ParameterBalance
from .shooting import ShootingProblem
from .shooting_branch import hopf_branch_by_shooting, shooting_problem, switch_to_shooting
from .start import HopfStart, branch_from_hopf

__all__ = ["METHODS", "BranchQuery", "HopfBranch", "hopf_branches", "hopf_points_along",
           "parameter_hopf_branches"]

#: the periodic-orbit methods of a branch (module docstring)
METHODS = ("auto", "harmonic_balance", "shooting")


@dataclass(frozen=True)
class BranchQuery:
    """Which line: ``parameter`` (``"kp"``, ``"kd"`` or ``"v"``), the fixed ``kp``, ``kd``
    (V/m, V s/m; the continued one is ignored) and speed ``v`` (m/s); ``to`` (SI, None:
    unbounded) ends every branch where its parameter passes it (a branch that heads away
    from ``to`` first ends at once, and says so); the harmonics and the first cycle's
    amplitude (m)."""

    parameter: str
    kp: float
    kd: float
    v: float
    to: float | None = None
    harmonics: int = 12
    time_samples: int = 0
    amplitude: float = 1e-4
    speeds: tuple[float, float] = (0.0, 0.0)  # the speed range scanned for "v" (m/s)
    method: str = "harmonic_balance"  # METHODS
    fit_tolerance: float = 1e-4  # shooting: the rational fit's relative error bound
    fit_band: float | None = None  # shooting: its band (rad/s; None: automatic)


@dataclass
class HopfBranch:
    """One branch and the Hopf point it starts from (``index`` into ``hopf``)."""

    branch: Branch
    hopf: HopfPoints
    index: int
    problem: HarmonicBalance | ShootingProblem | ParameterBalance  # its ``gains(p)`` map the parameter


def hopf_points_along(sus: MagnetSuspension, guideway: Guideway, q: BranchQuery) -> HopfPoints:
    """Every Hopf point on the query's line (``omega > 0``)."""
    m = MagnetOnGuideway(sus, guideway, q.v)
    if q.parameter == "kd":
        pts = hopf_on_line(m, kp=q.kp)
    elif q.parameter == "kp":
        pts = hopf_on_line(m, kd=q.kd)
    else:
        lo, hi = q.speeds
        pts = speed_crossings(m, np.linspace(lo, hi, 161), q.kp, q.kd)
    return pts.take(pts.omega > 0)


def _slope(pts: HopfPoints, j: int, parameter: str) -> float | None:
    """``dp/d(A^2) = -ell / (dmu/dp)`` at point ``j`` (None along the speed: no ``dmu/dv``)."""
    if parameter == "v":
        return None
    dmu = float(pts.dmu_dkd[j] if parameter == "kd" else pts.dmu_dkp[j])
    ell = float(pts.ell[j])
    if not (np.isfinite(ell) and np.isfinite(dmu)) or dmu == 0 or pts.criticality[j] == 0:
        return None
    return -ell / dmu


def hopf_branches(sus: MagnetSuspension, guideway: Guideway, q: BranchQuery,
                  opts: ContinuationOptions | None = None,
                  progress: Callable[[int, int], None] | None = None) -> list[HopfBranch]:
    """One branch of cycles from each Hopf point of the line (module docstring)."""
    opts = opts or ContinuationOptions()
    pts = hopf_points_along(sus, guideway, q)
    out: list[HopfBranch] = []
    for j in range(len(pts)):
        v = float(pts.v[j]) if q.parameter == "v" else q.v
        kp = float(pts.kp[j])
        kd = float(pts.kd[j])
        p0 = {"kd": kd, "kp": kp, "v": v}[q.parameter]
        o = opts if q.to is None else replace(opts, p_min=min(p0, q.to), p_max=max(p0, q.to))
        try:
            problem, br = _one_branch(sus, guideway, q, pts, j, (kp, kd, v, p0), o)
        except (RuntimeError, np.linalg.LinAlgError, ValueError) as exc:
            problem = HarmonicBalance(sus, guideway, kp=kp, kd=kd, v=v, parameter=q.parameter)
            br = Branch(status="failed", message=f"no first cycle next to the Hopf point "
                        f"p = {p0:.6g}: {exc}")
        out.append(HopfBranch(branch=br, hopf=pts, index=j, problem=problem))
        if progress is not None:
            progress(j + 1, len(pts))
    return out


def _one_branch(sus: MagnetSuspension, guideway: Guideway, q: BranchQuery,  # noqa: PLR0913
                pts: HopfPoints, j: int, point: tuple[float, float, float, float],
                opts: ContinuationOptions) -> tuple[HarmonicBalance | ShootingProblem, Branch]:
    """The branch from Hopf point ``j`` (``point = (kp, kd, v, p0)``) by the query's method."""
    kp, kd, v, p0 = point

    def shooting() -> ShootingProblem:
        return shooting_problem(sus, guideway, kp, kd, v, q.parameter, q.fit_tolerance,
                                q.fit_band)

    if q.method == "shooting":
        sp = shooting()
        return sp, hopf_branch_by_shooting(sp, pts, j, q.amplitude, opts)
    hb = HarmonicBalance(sus, guideway, kp=kp, kd=kd, v=v, parameter=q.parameter,
                         harmonics=q.harmonics, time_samples=q.time_samples,
                         omega_ref=float(pts.omega[j]))
    auto = q.method == "auto" and q.parameter != "v"
    start = HopfStart(p0, float(pts.omega[j]), _slope(pts, j, q.parameter), q.amplitude)
    br = branch_from_hopf(hb, start, replace(opts, switch_at_clamp_onset=auto))
    if auto and br.status == "switch":
        try:
            sp = shooting()
        except (RuntimeError, ValueError) as exc:
            br.status = "failed"
            br.message += f"; no shooting corrector to go on with: {exc}"
        else:
            br = switch_to_shooting(br, sp, opts)
    elif q.method == "auto" and any(bp.orbit.current_off_fraction > 0 for bp in br.points):
        br.message += ("; its clipping points by harmonic balance (shooting does not continue "
                       "in speed): their multipliers are not certified")
    return hb, br


def parameter_hopf_branches(model_at: ModelAt, found: ParameterHopfPoints, kp: float,  # noqa: PLR0913
                            kd: float, harmonics: int = 12, amplitude: float = 1e-4,
                            opts: ContinuationOptions | None = None,
                            progress: Callable[[int, int], None] | None = None) -> list[HopfBranch]:
    """One branch of cycles from each Hopf point ``found`` along a physical parameter
    (``model_at(p) -> (suspension, guideway, v)``; the gains ``kp``, ``kd`` fixed), by
    harmonic balance on `ParameterBalance` with the reference at the Hopf point, started
    into the side of the normal form's slope ``dp/d(A^2) = -ell / (dmu/dp)``."""
    opts = opts or ContinuationOptions()
    out: list[HopfBranch] = []
    slopes = found.slope
    for j in range(len(found)):
        p0, omega0 = float(found.p[j]), float(found.points.omega[j])
        slope = float(slopes[j]) if np.isfinite(slopes[j]) else None
        try:
            pb = ParameterBalance(model_at, p0, kp, kd, harmonics=harmonics, omega_ref=omega0)
            br = branch_from_hopf(pb, HopfStart(p0, omega0, slope, amplitude), opts)
        except (RuntimeError, np.linalg.LinAlgError, ValueError) as exc:
            pb = ParameterBalance(model_at, p0, kp, kd, harmonics=harmonics, omega_ref=omega0)
            br = Branch(status="failed", message=f"no first cycle next to the Hopf point "
                        f"p = {p0:.6g}: {exc}")
        out.append(HopfBranch(branch=br, hopf=found.points, index=j, problem=pb))
        if progress is not None:
            progress(j + 1, len(found))
    return out
