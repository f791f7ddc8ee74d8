"""The config-level entry of periodic-orbit branches (docs/model.md section 13):
`compute_cycles` (behind ``hlstab.cycles`` and ``hlstab cycles``) and the conversion of
the continuation's branches into `hlstab.results.cycles.BranchData`.

The method (``[cycles] method``, ``--method``): ``auto`` (the default: harmonic balance
while the cycle is smooth, shooting from the clamp onset on, where Hill's multipliers are
not reliable; docs/cycles-methods.md says why), ``harmonic_balance`` or ``shooting``
(``Kp`` and ``Kd`` only: refused along ``v_ratio``, where the rational fit, and with it the
state dimension, changes with the speed). Each branch point records the method that made
it.

Along a physical [sweep] axis (``R``, ``M``, ``gap``, ``EI`` ...: harmonic balance on
`hlstab.nonlinear.cycles.parameter.ParameterBalance`, the speed ratio held) a branch
starts from a settled cycle (``start = "cycle"``, both ways) or from every Hopf point of
the gains between the config's value and ``to`` (``start = "hopf"``: ``to`` needed,
`hlstab.linear.parameter_hopf`; the branches stay in that range, and no Hopf point there is
a `UserError` naming ``to``). ``auto`` is harmonic balance throughout there, its clipping
points flagged as not certified.

Budgets are checked before any work: the harmonics (``2 <= N <= MAX_HARMONICS``: the
Hill matrices are ``2(2N+1)`` square, batched over the contour) and the points per
branch (``<= MAX_POINTS``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config.parameters import SWEEPABLE, parameter
from ..errors import UserError

if TYPE_CHECKING:  # pragma: no cover - typing only
    from ..config.schema import Config
    from ..nonlinear.cycles.branches import HopfBranch
    from ..results.cycles import BranchData, CyclesResult

__all__ = ["ALONG", "AXES", "MAX_HARMONICS", "MAX_POINTS", "METHODS", "CyclesQuery", "axis_start",
           "branch_data", "compute_cycles"]

#: the continuation parameter by its user name
ALONG = {"Kd": "kd", "Kp": "kp", "v_ratio": "v", "kd": "kd", "kp": "kp"}
#: the physical parameters a branch may be continued in (the [sweep] axes; `ParameterBalance`)
AXES = tuple(SWEEPABLE)
#: the lumped guideway's parameters (continued only with [guideway] model = "lumped")
LUMPED = ("m_g", "k_g", "c_g")
#: the periodic-orbit methods (`hlstab.nonlinear.cycles.branches.METHODS`)
METHODS = ("auto", "harmonic_balance", "shooting")
MAX_HARMONICS = 80
MAX_POINTS = 5000
N_PHASE = 128


@dataclass(frozen=True)
class CyclesQuery:
    """What to continue (SI): ``along`` (``"Kd"``, ``"Kp"``, ``"v_ratio"`` or a [sweep] axis), the fixed
    ``v_ratio``/``kp``/``kd`` (the continued one may be None), ``start`` (``"hopf"``),
    the far end ``to`` (None: no bound) and the numerics. ``start = "cycle"`` needs
    ``samples``: one settled period of a simulation at the query's point, ``(gap,
    current, period)`` uniform in time (`hlstab.cycles` runs that simulation)."""

    along: str
    v_ratio: float | None
    kp: float | None
    kd: float | None
    start: str = "hopf"
    to: float | None = None
    harmonics: int = 12
    max_points: int = 200
    step: float = 0.05
    max_step: float = 0.2
    amplitude: float = 1e-4
    samples: tuple[np.ndarray, np.ndarray, float] | None = None
    method: str = "auto"

    @classmethod
    def from_config(cls, cfg: Config, *, along: str | None = None, start: str | None = None,  # noqa: PLR0913
                    to: float | None = None, v_ratio: float | None = None, kp: float | None = None,
                    kd: float | None = None, harmonics: int | None = None,
                    max_points: int | None = None, method: str | None = None) -> CyclesQuery:
        """The query of ``hlstab cycles`` and ``hlstab.cycles`` (values SI): what is not
        given comes from ``[cycles]``, the speed from ``[cycles]`` or ``[simulation]``
        ``v_ratio``, the gains from ``[control]``."""
        cc = cfg.cycles
        return cls(
            along=along or cc.along, start=start or cc.start, to=cc.to if to is None else to,
            v_ratio=v_ratio if v_ratio is not None else (cc.v_ratio if cc.v_ratio is not None
                                                         else cfg.simulation.v_ratio),
            kp=kp if kp is not None else cfg.control.Kp,
            kd=kd if kd is not None else cfg.control.Kd,
            harmonics=harmonics or cc.harmonics, max_points=max_points or cc.max_points,
            step=cc.step, max_step=cc.max_step, amplitude=cc.amplitude,
            method=method or cc.method)

    def check(self, cfg: Config | None = None) -> None:
        """`UserError` naming the parameter for a query that cannot run (with ``cfg`` also
        whether a physical axis can be continued from its value there: `axis_start`)."""
        if self.along not in ALONG and self.along not in AXES:
            raise UserError(f"along: must be 'Kd', 'Kp', 'v_ratio' or a [sweep] axis "
                            f"({', '.join(AXES)}), got {self.along!r}")
        if self.start not in ("hopf", "cycle"):
            raise UserError(f"from: must be 'hopf' or 'cycle', got {self.start!r}")
        if self.method not in METHODS:
            raise UserError(f"method: must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.along in AXES:
            self.check_axis(cfg)
        p = ALONG.get(self.along, "physical")
        if self.method == "shooting" and p == "v":
            raise UserError("method: shooting continues in Kp or Kd only (the rational fit changes "
                            "with the speed): use method 'auto' or 'harmonic_balance' along v_ratio")
        need: tuple[str, ...] = {"kd": ("v_ratio", "kp"), "kp": ("v_ratio", "kd"),
                                 "v": ("kp", "kd")}.get(p, ())
        if self.start == "cycle":
            need = ("v_ratio", "kp", "kd")
        for name in need:
            if getattr(self, name) is None:
                raise UserError(f"{name}: needed to continue along {self.along}")
        if self.v_ratio is not None and not 0 <= self.v_ratio <= 5:
            raise UserError(f"v_ratio: must be in [0, 5], got {self.v_ratio:g}")
        if not 2 <= self.harmonics <= MAX_HARMONICS:
            raise UserError(f"harmonics: must be in [2, {MAX_HARMONICS}], got {self.harmonics}")
        if not 2 <= self.max_points <= MAX_POINTS:
            raise UserError(f"max_points: must be in [2, {MAX_POINTS}], got {self.max_points}")
        if not (self.amplitude > 0 and self.step > 0 and self.max_step >= self.step):
            raise UserError("step: need amplitude > 0 and 0 < step <= max_step")

    def check_axis(self, cfg: Config | None) -> None:
        """The refusals along a physical axis (harmonic balance only; from a Hopf point the
        far end ``to`` of the scanned range is needed; with ``cfg`` also the start's value
        and ``to`` in the parameter's valid range)."""
        if self.method == "shooting":
            raise UserError(f"method: shooting continues in Kp or Kd only: use method 'auto' "
                            f"or 'harmonic_balance' along {self.along}")
        if self.start == "hopf" and self.to is None:
            raise UserError(f"to: needed along {self.along} from a Hopf point: the far end of "
                            f"the range scanned for Hopf points (it starts at the config's "
                            f"{self.along})")
        if cfg is None:
            return
        p0 = axis_start(cfg, self.along)
        if self.to is not None:
            row = parameter(SWEEPABLE[self.along], self.along)
            problem = row.range_problem(self.to)
            if problem is not None:
                raise UserError(f"to: {problem}")
            if self.start == "hopf" and self.to == p0:
                raise UserError(f"to: must differ from the config's {self.along} = {p0:g} "
                                f"{row.unit} (the range scanned for Hopf points is between them)")


def branch_data(hb: HopfBranch, c_cr: float, origin: str = "hopf", axis: str | None = None,  # noqa: PLR0913
                v_ratio: float | None = None, hopf_extra: dict[str, float] | None = None) -> BranchData:
    """The arrays of one continued branch (`hlstab.results.cycles.BranchData`); along a
    physical ``axis`` (held speed ratio ``v_ratio``) also the column ``axis``; ``hopf_extra``
    adds entries to the branch's ``hopf`` record (``dmu_dp``, ``slope`` along an axis)."""
    from ..results.cycles import BranchData

    br, hb_pts, j = hb.branch, hb.hopf, hb.index
    pts = br.points
    n = len(pts)
    prob = hb.problem
    cols: dict[str, np.ndarray] = {k: np.zeros(n) for k in (
        "v_ratio", "kp", "kd", "amplitude", "period", "mean_gap", "min_gap", "max_force",
        "min_current", "current_off_fraction")}
    k_mult = max([p.orbit.multipliers.size for p in pts] + [1])
    mult = np.full((n, k_mult), np.nan + 1j * np.nan)
    stab = np.zeros(n, np.int8)
    nun = np.zeros(n, np.int16)
    res = np.zeros(n)
    og, oc, of = (np.zeros((n, N_PHASE)) for _ in range(3))
    methods = [bp.orbit.method for bp in pts]
    for i, bp in enumerate(pts):
        o = bp.orbit
        kp, kd, v = prob.gains(bp.p)
        cols["v_ratio"][i], cols["kp"][i], cols["kd"][i] = v / c_cr, kp, kd
        for name in ("amplitude", "period", "mean_gap", "min_gap", "max_force", "min_current",
                     "current_off_fraction"):
            cols[name][i] = getattr(o, name)
        mult[i, :o.multipliers.size] = o.multipliers
        stab[i] = {"stable": 1, "unstable": 0, "marginal": -1}[o.stability]
        nun[i] = o.n_unstable
        res[i] = o.residual
        idx = (np.arange(N_PHASE) * o.time.size) // N_PHASE
        og[i], oc[i], of[i] = o.gap[idx], o.current[idx], o.force[idx]
    special = []
    for s in br.special:
        kp, kd, v = prob.gains(s.p)
        special.append({"kind": s.kind, "index": s.index, "v_ratio": v / c_cr, "kp": kp, "kd": kd,
                        "amplitude": s.amplitude, "period": s.period})
    hopf = {"v_ratio": float(hb_pts.v[j]) / c_cr, "kp": float(hb_pts.kp[j]),
            "kd": float(hb_pts.kd[j]), "omega": float(hb_pts.omega[j]), "ell": float(hb_pts.ell[j])}
    if axis is not None and v_ratio is not None:  # the speed ratio is held, c_cr moves with p
        cols[axis] = np.array([bp.p for bp in pts], dtype=float)
        cols["v_ratio"][:] = v_ratio
        for rec, s in zip(special, br.special, strict=True):
            rec[axis], rec["v_ratio"] = float(s.p), v_ratio
        hopf[axis], hopf["v_ratio"] = float(getattr(prob, "p0", np.nan)), v_ratio
    hopf.update(hopf_extra or {})
    return BranchData(columns=cols, stability=stab, n_unstable=nun, residual=res, multipliers=mult,
                      orbit_gap=og, orbit_current=oc, orbit_force=of, special=special,
                      status=br.status, message=br.message, hopf=hopf, origin=origin,
                      methods=methods)


def _from_cycle(model: Any, q: CyclesQuery, bq: Any, opts: Any) -> list[HopfBranch]:
    """Both branches through the settled simulation cycle of ``q.samples``."""
    from dataclasses import replace

    from ..linear.hopf import HopfPoints
    from ..nonlinear.cycles.branches import HopfBranch
    from ..nonlinear.cycles.continuation import Branch, CorrectorError
    from ..nonlinear.cycles.harmonic import HarmonicBalance
    from ..nonlinear.cycles.shooting_branch import (
        branches_from_samples,
        shooting_problem,
        switch_to_shooting,
    )
    from ..nonlinear.cycles.start import branches_from_cycle, coefficients_from_samples

    if q.samples is None:
        raise UserError("from: 'cycle' needs a settled simulation cycle")
    gap, current, period = q.samples
    assert q.kp is not None and q.kd is not None and q.v_ratio is not None  # q.check()
    p = ALONG[q.along]
    v = model.speed(q.v_ratio)
    p0 = {"kd": q.kd, "kp": q.kp, "v": v}[p]
    hb = HarmonicBalance(model.suspension, model.guideway, kp=float(q.kp), kd=float(q.kd), v=v,
                         parameter=p, harmonics=q.harmonics, omega_ref=2 * np.pi / period)
    if bq.to is not None:
        opts = replace(opts, p_min=min(p0, bq.to), p_max=max(p0, bq.to))
    clips = bool(np.min(current) <= 0)
    shoot = q.method == "shooting" or (q.method == "auto" and clips and p != "v")
    problem: Any = hb
    try:
        if shoot:
            problem = shooting_problem(model.suspension, model.guideway, float(q.kp), float(q.kd),
                                       v, p, bq.fit_tolerance, bq.fit_band)
            brs = branches_from_samples(problem, float(p0), (gap, current, period), opts)
        else:
            auto = q.method == "auto" and p != "v"
            brs = branches_from_cycle(hb, float(p0), coefficients_from_samples(hb, gap, current, period),
                                      replace(opts, switch_at_clamp_onset=auto))
            if auto:
                sp = shooting_problem(model.suspension, model.guideway, float(q.kp), float(q.kd), v,
                                      p, bq.fit_tolerance, bq.fit_band)
                brs = [switch_to_shooting(b, sp, opts) for b in brs]
    except (CorrectorError, np.linalg.LinAlgError, ValueError) as exc:
        brs = [Branch(status="failed", message=f"the simulated cycle does not correct: {exc}")]
    z, zc = np.zeros(1), np.zeros(1, dtype=np.complex128)
    start = HopfPoints(kp=np.array([float(q.kp)]), kd=np.array([float(q.kd)]),
                       omega=np.array([2 * np.pi / period]), v=np.array([v]), c1=zc,
                       ell=np.full(1, np.nan), dlam_dkp=zc, dlam_dkd=zc, lambda_real=z,
                       criticality=np.zeros(1, np.int8))
    return [HopfBranch(branch=b, hopf=start, index=0, problem=problem) for b in brs]


def axis_start(cfg: Config, name: str) -> float:
    """The value (SI) a branch along the physical axis ``name`` starts from; a `UserError`
    where it cannot be continued (a lumped-guideway parameter of another guideway model, or
    a value that is unset or 0: the continuation's scale is the start's value)."""
    p0 = getattr(getattr(cfg, SWEEPABLE[name]), name)
    if name in LUMPED and cfg.guideway.model != "lumped":
        raise UserError(f"along: {name} acts only with [guideway] model = 'lumped', got "
                        f"{cfg.guideway.model!r}")
    if p0 is None or p0 == 0:
        raise UserError(f"along: {name} must be set and nonzero at the start to be continued, "
                        f"got {p0}")
    return float(p0)


def _along_axis(cfg: Config, q: CyclesQuery, opts: Any) -> list[HopfBranch]:
    """Both branches through the settled cycle of ``q.samples``, continued in the physical
    parameter ``q.along`` by harmonic balance (`ParameterBalance`)."""
    from dataclasses import replace

    from ..linear.hopf import HopfPoints
    from ..nonlinear.cycles.branches import HopfBranch
    from ..nonlinear.cycles.continuation import Branch, CorrectorError
    from ..nonlinear.cycles.parameter import ParameterBalance
    from ..nonlinear.cycles.start import branches_from_cycle, coefficients_from_samples

    name = q.along
    row = parameter(SWEEPABLE[name], name)
    p0 = axis_start(cfg, name)
    if q.samples is None:
        raise UserError("from: 'cycle' needs a settled simulation cycle")
    assert q.kp is not None and q.kd is not None and q.v_ratio is not None  # q.check()
    v_ratio = float(q.v_ratio)

    model_at = axis_model(cfg, name, v_ratio)
    gap, current, period = q.samples
    lo, hi = row.valid.low, row.valid.high
    if q.to is not None:
        lo, hi = max(lo, min(p0, q.to)), min(hi, max(p0, q.to))
    opts = replace(opts, p_min=lo, p_max=hi)
    pb = ParameterBalance(model_at, float(p0), float(q.kp), float(q.kd), harmonics=q.harmonics,
                          omega_ref=2 * np.pi / period)
    try:
        brs = branches_from_cycle(pb, float(p0), coefficients_from_samples(pb, gap, current, period),
                                  opts)
    except (CorrectorError, np.linalg.LinAlgError, ValueError) as exc:
        brs = [Branch(status="failed", message=f"the simulated cycle does not correct: {exc}")]
    if q.method == "auto":
        _note_clipping(brs, name)
    z, zc = np.zeros(1), np.zeros(1, dtype=np.complex128)
    v = model_at(float(p0))[2]
    start = HopfPoints(kp=np.array([float(q.kp)]), kd=np.array([float(q.kd)]),
                       omega=np.array([2 * np.pi / period]), v=np.array([v]), c1=zc,
                       ell=np.full(1, np.nan), dlam_dkp=zc, dlam_dkd=zc, lambda_real=z,
                       criticality=np.zeros(1, np.int8))
    return [HopfBranch(branch=b, hopf=start, index=0, problem=pb) for b in brs]


def axis_model(cfg: Config, name: str, v_ratio: float) -> Callable[[float], Any]:
    """``p -> (suspension, guideway, v)``: the config's model with the physical parameter
    ``name`` at ``p`` (SI), at the speed ``v_ratio`` times that model's critical speed."""
    from ..model.bridge import build_model

    def model_at(p: float) -> Any:
        m = build_model(cfg.with_parameters({name: p}))
        return m.suspension, m.guideway, m.speed(v_ratio)

    return model_at


def _note_clipping(brs: list[Any], name: str) -> None:
    for b in brs:
        if any(bp.orbit.current_off_fraction > 0 for bp in b.points):
            b.message += (f"; its clipping points by harmonic balance (shooting does not "
                          f"continue in {name}): their multipliers are not certified")


def _hopf_along_axis(cfg: Config, q: CyclesQuery, opts: Any, c_cr: float,
                     progress: Callable[[int, int], None] | None = None) -> list[BranchData]:
    """A branch from every Hopf point of the gains along the physical parameter ``q.along``
    between the config's value and ``q.to`` (`hlstab.linear.parameter_hopf`), by harmonic
    balance on `ParameterBalance`; the branches stay in that range. A `UserError` naming
    ``to`` where the range holds no Hopf point."""
    from dataclasses import replace

    from ..linear.hopf import MagnetOnGuideway
    from ..linear.parameter_hopf import hopf_along_parameter
    from ..nonlinear.cycles.branches import parameter_hopf_branches

    name = q.along
    row = parameter(SWEEPABLE[name], name)
    p_cfg = axis_start(cfg, name)
    if q.to is None or q.kp is None or q.kd is None or q.v_ratio is None:
        raise UserError(f"to: needed along {name} from a Hopf point")  # q.check_axis() says so
    kp, kd, v_ratio = float(q.kp), float(q.kd), float(q.v_ratio)
    lo, hi = min(p_cfg, q.to), max(p_cfg, q.to)
    model_at = axis_model(cfg, name, v_ratio)

    def magnet_at(p: float) -> MagnetOnGuideway:
        return MagnetOnGuideway(*model_at(p))

    found = hopf_along_parameter(magnet_at, kp, kd, lo, hi, name=name, unit=row.unit)
    notes = "".join(f"; {n}" for n in found.notes)
    if len(found) == 0:
        c = found.counts
        counted = (f"is {c[0]} all along" if np.all(c == c[0]) else
                   f"goes {' -> '.join(str(int(x)) for x in c[np.r_[True, c[1:] != c[:-1]]])}")
        raise UserError(f"to: no Hopf point along {name} between {lo:g} and {hi:g} {row.unit} "
                        f"at Kp = {kp * 1e-3:g} kV/m, Kd = {kd * 1e-3:g} kV s/m, v/c_cr = "
                        f"{v_ratio:g} (the unstable count {counted} over {c.size} values{notes})")
    brs = parameter_hopf_branches(model_at, found, kp, kd, harmonics=q.harmonics,
                                  amplitude=q.amplitude, opts=replace(opts, p_min=lo, p_max=hi),
                                  progress=progress)
    if q.method == "auto":
        _note_clipping([b.branch for b in brs], name)
    out = []
    for j, b in enumerate(brs):
        b.branch.message += notes
        extra = {"dmu_dp": float(found.dmu_dp[j]), "slope": float(found.slope[j])}
        out.append(branch_data(b, c_cr, "hopf", name, v_ratio, extra))
    return out


def compute_cycles(cfg: Config, q: CyclesQuery,
                   progress: Callable[[int, int], None] | None = None) -> CyclesResult:
    """Every branch of cycles from the Hopf points of the query's line (module docstring)."""
    from ..linear.hopf import require_magnet
    from ..model.bridge import build_model
    from ..nonlinear.cycles.branches import BranchQuery, hopf_branches
    from ..nonlinear.cycles.continuation import ContinuationOptions
    from ..results.cycles import CyclesResult
    from ..results.io import provenance

    q.check(cfg)
    model = build_model(cfg)
    try:
        require_magnet(model.interface)
    except ValueError as exc:
        raise UserError(f"suspension kind: {exc}") from None
    c_cr = model.critical_speed
    opts = ContinuationOptions(max_points=q.max_points, step=q.step, max_step=q.max_step)
    if q.along in AXES:
        data = (_hopf_along_axis(cfg, q, opts, c_cr, progress) if q.start == "hopf" else
                [branch_data(b, c_cr, "cycle", q.along, q.v_ratio) for b in _along_axis(cfg, q, opts)])
        fixed = {"v_ratio": float(q.v_ratio or 0.0), "kp": float(q.kp or 0.0), "kd": float(q.kd or 0.0)}
        return CyclesResult(
            parameter=q.along, branches=data,
            c_cr=c_cr, R=model.suspension.R, kp_min=model.suspension.Kp_min, method=q.method,
            harmonics=q.harmonics, fixed=fixed, provenance=provenance(cfg, "cycles"))
    p = ALONG[q.along]
    to = None if q.to is None else (q.to * c_cr if p == "v" else q.to)
    bq = BranchQuery(parameter=p, kp=q.kp or 0.0, kd=q.kd or 0.0, v=model.speed(q.v_ratio or 0.0),
                     to=to, harmonics=q.harmonics, amplitude=q.amplitude,
                     speeds=(model.speed(0.05), model.speed(2.0)), method=q.method,
                     fit_tolerance=cfg.simulation.fit_tolerance, fit_band=cfg.simulation.fit_band)
    if q.start == "cycle":
        found = _from_cycle(model, q, bq, opts)
    else:
        found = hopf_branches(model.suspension, model.guideway, bq, opts, progress)
    fixed = {k: float(val) for k, val in (("v_ratio", q.v_ratio), ("kp", q.kp), ("kd", q.kd))
             if val is not None and {"v_ratio": "v"}.get(k, k) != p}
    return CyclesResult(parameter=p, branches=[branch_data(b, c_cr, q.start) for b in found], c_cr=c_cr,
                        R=model.suspension.R, kp_min=model.suspension.Kp_min, method=q.method,
                        harmonics=q.harmonics, fixed=fixed, provenance=provenance(cfg, "cycles"))
