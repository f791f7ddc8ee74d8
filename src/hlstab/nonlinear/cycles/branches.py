"""Branches of periodic orbits from the Hopf points of a line (docs/model.md sections 11, 13).

`hopf_branches` finds every Hopf point of the PD magnet on ``guideway`` along one
parameter (``"kd"`` at fixed ``kp`` and speed, ``"kp"`` at fixed ``kd``, ``"v"`` at
fixed gains) with `hlstab.linear.hopf`, and continues the branch of cycles born at
each (harmonic balance, `hlstab.nonlinear.cycles.harmonic`), into the side where the
normal form puts the cycle. Pure physics on arrays: no config objects.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ...linear.hopf import HopfPoints, MagnetOnGuideway, hopf_on_line, speed_crossings
from ...model.guideway import Guideway
from ...model.suspension import MagnetSuspension
from .continuation import Branch, ContinuationOptions
from .harmonic import HarmonicBalance
from .start import HopfStart, branch_from_hopf

__all__ = ["BranchQuery", "HopfBranch", "hopf_branches", "hopf_points_along"]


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


@dataclass
class HopfBranch:
    """One branch and the Hopf point it starts from (``index`` into ``hopf``)."""

    branch: Branch
    hopf: HopfPoints
    index: int
    problem: HarmonicBalance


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
        hb = HarmonicBalance(sus, guideway, kp=kp, kd=kd, v=v, parameter=q.parameter,
                             harmonics=q.harmonics, time_samples=q.time_samples,
                             omega_ref=float(pts.omega[j]))
        o = opts if q.to is None else replace(opts, p_min=min(p0, q.to), p_max=max(p0, q.to))
        start = HopfStart(p0, float(pts.omega[j]), _slope(pts, j, q.parameter), q.amplitude)
        try:
            br = branch_from_hopf(hb, start, o)
        except (RuntimeError, np.linalg.LinAlgError, ValueError) as exc:
            br = Branch(status="failed", message=f"no first cycle next to the Hopf point "
                        f"p = {p0:.6g}: {exc}")
        out.append(HopfBranch(branch=br, hopf=pts, index=j, problem=hb))
        if progress is not None:
            progress(j + 1, len(pts))
    return out
