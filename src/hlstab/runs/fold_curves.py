"""The fold curves of a cycles result (docs/model.md section 13): `add_fold_curves`, behind
``hlstab cycles --fold-curve`` and ``hlstab.cycles(..., fold_curve=True)``.

Where a branch of a result along ``Kd`` turns at its clamp onset (a non-smooth fold, the
case of the sub-critical boundaries: docs/cycles.md) the fold curve is the clamp-onset
curve (`hlstab.nonlinear.cycles.onset_curve`: exact up to spectral convergence, each
point's turn checked); where the branch's first fold comes before its onset (a smooth
fold) or after it (the branch goes through the onset) the fold itself is followed in ``Kp``
(`hlstab.nonlinear.cycles.fold_track`). Either way to both sides, or towards ``to`` only.
The start is the branch point just before the onset or the fold, rebuilt from the file's
one period of the gap and the current (so any method's branch can start a curve) and
corrected by harmonic balance at its ``Kd``. Budgets are checked before any work (at most
`MAX_FOLD_POINTS` points a direction).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import UserError

if TYPE_CHECKING:  # pragma: no cover - typing only
    from ..config.schema import Config
    from ..nonlinear.cycles.fold_curve import ContinuedFold
    from ..results.cycles import CyclesResult
    from ..results.fold_curves import FoldCurveData

__all__ = ["MAX_FOLD_POINTS", "add_fold_curves", "fold_curve_data", "hopf_below"]

MAX_FOLD_POINTS = 2000


def hopf_below(m: Any, kp: np.ndarray, kd: np.ndarray, s_fold: float) -> np.ndarray:
    """Per fold ``(kp, kd)``: the ``Kd`` of the nearest Hopf point (``omega > 0``) on the
    line ``Kp = kp`` on the branch's side of the fold (below a maximum of ``Kd``, above a
    minimum); NaN where there is none."""
    from ..linear.hopf import hopf_on_line

    out = np.full(kp.shape, np.nan)
    for i, (p, d) in enumerate(zip(kp, kd, strict=True)):
        pts = hopf_on_line(m, kp=float(p))
        h = pts.kd[(pts.omega > 0) & (s_fold * (d - pts.kd) > 0)]
        if h.size:
            out[i] = float(h[np.argmin(np.abs(h - d))])
    return out


def fold_curve_data(curve: ContinuedFold, c_cr: float, branch: int, direction: int,
                    m: Any = None) -> FoldCurveData:
    """The arrays of one followed fold curve (`hlstab.results.fold_curves.FoldCurveData`);
    ``m`` (a `hlstab.linear.hopf.MagnetOnGuideway`) for the Hopf point under each fold."""
    from ..results.fold_curves import FOLD_FIELDS, FoldCurveData

    pts = curve.points
    values: dict[str, list[float]] = {name: [] for name, _, _ in FOLD_FIELDS}
    for p in pts:
        o = p.orbit
        for name, value in (("v_ratio", curve.v / c_cr), ("kp", p.kp), ("kd", p.kd), ("kd_hopf", np.nan),
                            ("amplitude", o.amplitude), ("period", o.period), ("min_gap", o.min_gap),
                            ("clipped", p.clipped), ("turn_before", p.turn[0]),
                            ("turn_after", p.turn[1]), ("residual", p.residual)):
            values[name].append(float(value))
    cols = {name: np.asarray(v, dtype=float) for name, v in values.items()}
    if m is not None and pts:
        s_fold = -float(np.sign(pts[0].turn[0])) if np.isfinite(pts[0].turn[0]) else 1.0
        cols["kd_hopf"] = hopf_below(m, cols["kp"], cols["kd"], s_fold)
    return FoldCurveData(columns=cols, method=[p.method for p in pts], status=curve.status,
                         message=curve.message, branch=branch, direction=direction)


def _start(model: Any, result: CyclesResult, b: Any, fold: dict[str, Any],
           clamp: bool = True) -> tuple[Any, Any, float]:
    """The balance along Kd (``clamp``: with the current clamp) and the corrected branch
    point just before the special point ``fold``."""
    from ..nonlinear.cycles.continuation import Continuation, ContinuationOptions
    from ..nonlinear.cycles.harmonic import HarmonicBalance
    from ..nonlinear.cycles.start import coefficients_from_samples

    j = int(np.clip(fold["index"], 0, len(b) - 1))
    kd, period = float(b.columns["kd"][j]), float(b.columns["period"][j])
    hb = HarmonicBalance(model.suspension, model.guideway, kp=float(b.columns["kp"][j]), kd=kd,
                         v=float(b.columns["v_ratio"][j]) * result.c_cr, parameter="kd",
                         harmonics=result.harmonics if result.harmonics >= 2 else 12,
                         omega_ref=2 * np.pi / period, clamp=clamp)
    y = coefficients_from_samples(hb, b.orbit_gap[j], b.orbit_current[j], period)
    ps = hb.p_scale
    e_p = np.zeros(y.size + 1)
    e_p[-1] = 1.0
    cont = Continuation(hb, ps, ContinuationOptions(max_iter=60, divergence=1e6, tol=1e-10))
    z, _ = cont.correct(np.concatenate([y, [kd / ps]]), e_p)
    return hb, z[:-1], float(z[-1]) * ps


def _onset_curves(model: Any, result: CyclesResult, start: tuple[Any, dict[str, Any]],
                  directions: tuple[float, ...], opts: Any) -> list[ContinuedFold] | None:
    """The onset curves from the branch's clamp onset (`hlstab.nonlinear.cycles.onset_curve`)
    where the branch turns there; None where it goes through (or the onset does not
    correct): the fold, if any, is then followed from the branch's own ``fold``."""
    from ..nonlinear.cycles.continuation import CorrectorError
    from ..nonlinear.cycles.onset_curve import continue_onset, onset_start

    try:
        hb, y, kd = _start(model, result, *start, clamp=False)
        system, first, _ = onset_start(hb, y, kd, opts)
    except (CorrectorError, np.linalg.LinAlgError, ValueError):
        return None
    if not first.turns:
        return None
    return [continue_onset(system, first, d, opts) for d in directions]


def add_fold_curves(cfg: Config, result: CyclesResult, to: float | None = None,
                    max_points: int = 50) -> CyclesResult:
    """``result`` (along ``Kd``) with the fold curves of its branches' first folds (module
    docstring); ``to`` (V/m) the far end in ``Kp``, else both sides within
    ``[Kp_min, 4 Kp]``. A `UserError` names what cannot run."""
    from ..linear.hopf import MagnetOnGuideway
    from ..model.bridge import build_model
    from ..nonlinear.cycles.continuation import CorrectorError
    from ..nonlinear.cycles.fold_curve import ContinuedFold, FoldCurveOptions
    from ..nonlinear.cycles.fold_track import fold_curves
    from ..nonlinear.cycles.onset_curve import OnsetCurveOptions

    if result.parameter != "kd":
        raise UserError(f"fold_curve: needs branches along Kd (got along {result.dim})")
    if not 2 <= max_points <= MAX_FOLD_POINTS:
        raise UserError(f"fold_points: must be in [2, {MAX_FOLD_POINTS}], got {max_points}")
    kp = float(result.fixed.get("kp", np.nan))
    if to is not None and not (np.isfinite(to) and to > 0 and to != kp):
        raise UserError(f"fold_to: must be a positive Kp other than the branch's {kp:g} V/m, got {to:g}")
    model = build_model(cfg)
    lo, hi = (min(kp, to), max(kp, to)) if to is not None else (model.suspension.Kp_min, 4 * kp)
    directions = (float(np.sign(to - kp)),) if to is not None else (1.0, -1.0)
    base = FoldCurveOptions()
    opts = replace(base, continuation=replace(base.continuation, max_points=max_points,
                                              p_min=lo, p_max=hi))
    onset_opts = OnsetCurveOptions(continuation=replace(
        OnsetCurveOptions().continuation, max_points=max_points, p_min=lo, p_max=hi))
    out = []
    for i, b in enumerate(result.branches):
        first = next((s for s in b.special if s["kind"] in ("fold", "clamp_onset")), None)
        if first is None or len(b) == 0:
            continue
        curves = None
        if first["kind"] == "clamp_onset":  # a fold at the onset: the onset curve
            curves = _onset_curves(model, result, (b, first), directions, onset_opts)
        folds = [s for s in b.special if s["kind"] == "fold"]
        if curves is None and folds:  # a smooth fold, or one of clipping cycles past the onset
            fold = folds[0]
            j = int(np.clip(fold["index"], 0, len(b) - 1))
            s_fold = 1.0 if fold["kd"] >= b.columns["kd"][j] else -1.0
            try:
                hb, y, kd = _start(model, result, b, fold)
                curves = fold_curves(hb, (y, kd), s_fold, directions, opts)
            except (CorrectorError, np.linalg.LinAlgError, ValueError) as exc:
                curves = [ContinuedFold(v=float(b.columns["v_ratio"][0]) * result.c_cr,
                                        status="failed", message=f"no fold next to the branch's "
                                        f"fold at Kd = {fold['kd']:.6g} V s/m: {exc}")
                          for _ in directions]
        if curves is None:
            continue
        m = MagnetOnGuideway(model.suspension, model.guideway, float(b.columns["v_ratio"][0]) * result.c_cr)
        out += [fold_curve_data(c, result.c_cr, i, int(d), m)
                for c, d in zip(curves, directions, strict=True)]
    result.fold_curves = out
    return result
