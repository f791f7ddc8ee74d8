"""The fold of cycles followed in Kp (docs/model.md section 13,
`hlstab.nonlinear.cycles.fold_curve`, `.fold_track`) against independent references: a
one-parameter branch in Kd at a curve point's Kp turns at the curve's Kd (its fold located
by the continuation's own detector), the sampled folds of `folds.fold_curve` (a whole
branch from the Hopf point per Kp), and the smallest singular value of H_y at a smooth
fold (independent of the bordering)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from hlstab.nonlinear.cycles.branches import BranchQuery, hopf_points_along
from hlstab.nonlinear.cycles.continuation import Continuation, ContinuationOptions
from hlstab.nonlinear.cycles.fold_curve import FoldCurveOptions
from hlstab.nonlinear.cycles.fold_track import fold_curves
from hlstab.nonlinear.cycles.harmonic import HarmonicBalance
from hlstab.nonlinear.cycles.start import HopfStart, hopf_prediction

KP = 2e4


@pytest.fixture(scope="module")
def model() -> Any:
    from hlstab.api import load_config
    from hlstab.model import build_model

    return build_model(load_config(None))


def _opts(n: int, step: float = 0.02) -> FoldCurveOptions:
    o = FoldCurveOptions()
    return replace(o, continuation=replace(o.continuation, max_points=n, p_min=1e4, p_max=3.5e4,
                                           step=step, max_step=max(step, 0.1)))


class _Shapes:
    """A balance whose orbits come without multipliers (the folds are located by the
    tangent; Hill's method would only cost time here)."""

    def __init__(self, hb: HarmonicBalance) -> None:
        self.hb = hb

    def residual(self, y: Any, p: float) -> Any:
        return self.hb.residual(y, p)

    def jacobian(self, y: Any, p: float) -> Any:
        return self.hb.jacobian(y, p)

    def orbit(self, y: Any, p: float) -> Any:
        return self.hb.orbit(y, p, multipliers=False)


def _branch_turn(hb: HarmonicBalance, point: Any, side: float) -> float:
    """Kd of the fold a one-parameter branch in Kd at the point's Kp locates, started a
    short way from the curve point along the branch (the continuation's own detector)."""
    hb = replace(hb, kp=point.kp)
    ps = hb.p_scale
    cont = Continuation(_Shapes(hb), ps, ContinuationOptions(step=0.01, max_step=0.05, max_points=12))
    z = point.x.copy()
    e = np.zeros(z.size)
    e[-1] = 1.0
    t = side * cont.tangent(z, e)  # the branch's direction at the fold (Kd component ~ 0)
    z0, _ = cont.correct(z - 0.03 * t, t)
    first = cont.point(z0, t)
    br = cont.run(first)
    folds = [s for s in br.special if s.kind == "fold"]
    assert folds, (br.status, br.message)
    return folds[0].p


def _to_fold(model: Any, where: tuple[float, float], harmonics: int, clamp: bool,
             opts: ContinuationOptions) -> tuple[HarmonicBalance, Any, Any]:
    """The branch from the Hopf point of Kp = 20 kV/m nearest ``near`` (multipliers left
    out: the continuation locates folds by its tangent), its first fold and the point before;
    ``where``: the speed (v / c_cr) and the Hopf point's Kd to start from."""
    v_ratio, near = where
    v = model.speed(v_ratio)
    pts = hopf_points_along(model.suspension, model.guideway,
                            BranchQuery(parameter="kd", kp=KP, kd=0.0, v=v))
    j = int(np.argmin(np.abs(pts.kd - near)))
    hb = HarmonicBalance(model.suspension, model.guideway, kp=KP, kd=float(pts.kd[j]), v=v,
                         parameter="kd", harmonics=harmonics, omega_ref=float(pts.omega[j]),
                         clamp=clamp)
    slope = -float(pts.ell[j]) / float(pts.dmu_dkd[j])
    cont = Continuation(_Shapes(hb), hb.p_scale, opts)
    z0, z1 = hopf_prediction(hb, HopfStart(float(pts.kd[j]), float(pts.omega[j]), slope, 1e-4))
    br = cont.run(cont.start(z0, z1))
    fold = next(s for s in br.special if s.kind == "fold")
    return hb, fold, br.points[fold.index]


@pytest.fixture(scope="module")
def clipping(model: Any) -> Any:
    """1.3 c_cr, Kp = 20 kV/m, 8 harmonics: the fold of clipping cycles, tracked 5 points
    each way."""
    hb, fold, bp = _to_fold(model, (1.3, 36.41e3), 8, True,
                            ContinuationOptions(max_points=40, step=0.05, max_step=0.2, p_max=6e4))
    curves = fold_curves(hb, (bp.y, bp.p), 1.0, opts=_opts(5))
    return hb, fold, curves


def test_clipping_fold_is_tracked_where_the_branch_turns(model: Any, clipping: Any) -> None:
    from hlstab.nonlinear.cycles.folds import fold_curve

    _, fold, curves = clipping
    assert len(curves) == 2
    up, down = curves
    assert up.status == down.status == "max_points", (up.message, down.message)
    first = up.points[0]
    # the start is the branch's own located fold
    assert abs(first.kd - fold.p) < 0.5 and first.kp == KP
    for c in curves:
        kp = np.array([p.kp for p in c.points])
        kd = np.array([p.kd for p in c.points])
        assert np.all(np.diff(kp) > 0) if c is up else np.all(np.diff(kp) < 0)
        # the fold moves up in Kd with Kp (docs: 41.7 at 12, 42.8 at 32 kV/m), smoothly
        assert np.all(np.diff(kd) * np.sign(np.diff(kp)) > 0)
        for p in c.points:
            assert p.method == "turning" and p.clipped > 0
            assert p.turns and max(p.turn) < 0  # both neighbours below: a maximum of Kd
            assert p.residual < 1e-10
    # independent: the sampled fold (a whole branch from the Hopf point at that Kp)
    last = up.points[-1]
    fc = fold_curve(model.suspension, model.guideway, model.speed(1.3), np.array([last.kp]),
                    (ContinuationOptions(max_points=40, step=0.05, max_step=0.2), 8, 6e4))
    j = int(np.argmin(np.abs(fc.kd_hopf - 36.5e3)))
    assert fc.status[j] == "fold"
    assert abs(fc.kd[j] - last.kd) < 0.05, (fc.kd[j], last.kd)  # measured 2e-4 V s/m
    assert abs(fc.amplitude[j] / last.orbit.amplitude - 1) < 1e-3


def test_smooth_fold_is_continued_by_the_augmented_system(model: Any) -> None:
    """Without the clamp (a bipolar power stage) the unstable cycle of 1.3 c_cr folds as a
    smooth cycle at about 55 kV s/m: the minimally augmented system continues it."""
    hb, fold, bp = _to_fold(model, (1.3, 36.41e3), 4, False,
                            ContinuationOptions(max_points=45, step=0.2, max_step=1.0, p_max=6e4))
    up, down = fold_curves(hb, (bp.y, bp.p), 1.0, opts=_opts(4, 0.1))
    for c in (up, down):
        assert c.status == "max_points", c.message
        for p in c.points:
            assert p.method == "augmented" and p.clipped == 0 and p.turns
            # independent of the borders: H_y is singular at a fold
            hbk = replace(hb, kp=p.kp)
            s = np.linalg.svd(hbk.jacobian(p.x[:-1], p.kd)[0], compute_uv=False)
            assert s[-1] < 1e-12 * s[0] and s[-2] > 1e-6 * s[0], (s[-1], s[-2])  # 1e-18, 4e-5
    assert abs(up.points[0].kd - fold.p) < 1.0
    # independent: the one-parameter branch in Kd at the curve's far point turns there
    for c in (up, down):
        far = c.points[-1]
        assert abs(far.kp - KP) > 1e3
        kd_branch = _branch_turn(hb, far, 1.0)
        assert abs(kd_branch - far.kd) < 0.01, (kd_branch, far.kd)  # measured 1e-6 V s/m


def test_a_singular_point_where_the_branch_does_not_turn_ends_the_curve(model: Any) -> None:
    """0.5 c_cr, Kp = 20 kV/m: the super-critical branch's fold lies at the clamp onset
    (docs/cycles.md); the smooth balance's fold, continued in Kp, soon sits where the branch's
    neighbours clip and it does not turn: the curve ends there ("not_a_fold") and every point
    it reports is a checked turn."""
    hb, _, bp = _to_fold(model, (0.5, 15.02e3), 8, True,
                         ContinuationOptions(max_points=60, step=0.05, max_step=0.2, p_min=0.0))
    curves = fold_curves(hb, (bp.y, bp.p), -1.0, opts=_opts(30, 0.05))
    assert {c.status for c in curves} <= {"not_a_fold", "clamp_onset"}, [c.message for c in curves]
    assert any(c.status == "not_a_fold" for c in curves)
    for c in curves:
        assert all(p.turns and min(p.turn) > 0 for p in c.points)  # a minimum of Kd
        assert all(p.orbit.min_current > 0 for p in c.points)
