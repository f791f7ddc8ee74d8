"""The fold curve at the clamp onset (`hlstab.nonlinear.cycles.onset_curve`, docs/model.md
section 13) against independent references: the smallest current of each curve point by a
scalar minimiser of the series (not the module's Newton), the clamped balance's own
residual, the onset against the harmonics (spectral convergence), shooting's corner (the
clipping-side monodromy turns the branch back at the onset where the margin says it does,
and goes through where it says not), and the harmonic-balance clipping-fold tracker (above
the onset by its truncation's gap)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from hlstab.nonlinear.cycles.continuation import Continuation, ContinuationOptions
from hlstab.nonlinear.cycles.onset_curve import OnsetCurveOptions, continue_onset, onset_start

KP = 2e4


@pytest.fixture(scope="module")
def setup() -> Any:
    import hlstab
    from hlstab.api import load_config
    from hlstab.model.bridge import build_model
    from hlstab.runs.fold_curves import _start

    res = hlstab.cycles(v_ratio=1.3, kp="20 kV/m", along="Kd", harmonics=8, max_points=30,
                        method="harmonic_balance", to="43 kV*s/m")
    model = build_model(load_config(None))
    b = res.branches[0]
    onset = next(s for s in b.special if s["kind"] == "clamp_onset")
    hb, y, kd = _start(model, res, b, onset, clamp=False)
    system, first, margin = onset_start(hb, y, kd)
    o = OnsetCurveOptions()
    opts = replace(o, continuation=replace(o.continuation, max_points=12, p_min=6e3, p_max=3e4))
    curves = [continue_onset(system, first, d, opts) for d in (1.0, -1.0)]
    return {"model": model, "res": res, "branch": b, "onset": onset, "system": system,
            "first": first, "margin": margin, "curves": curves}


def _min_current(hb: Any, y: Any) -> float:
    """The smallest current ``q Delta`` of the series, by a bounded scalar minimiser around
    the 4096-point grid minimum (independent of the module's Newton on ``q'``)."""
    gap_c, q_c, _ = hb.split(y)
    N = hb.basis.N
    k = np.arange(1, N + 1)

    def series(c: Any, th: float) -> float:
        return float(c[0] + 2 * np.sum(c[1:N + 1] * np.cos(k * th) - c[N + 1:] * np.sin(k * th)))

    n = 4096
    cur = hb.basis.evaluate(q_c, n) * hb.basis.evaluate(gap_c, n)
    t0 = 2 * np.pi * int(np.argmin(cur)) / n
    r = minimize_scalar(lambda th: series(q_c, th) * series(gap_c, th),
                        bounds=(t0 - 2 * np.pi / n, t0 + 2 * np.pi / n), method="bounded",
                        options={"xatol": 1e-13})
    return float(r.fun)


def test_curve_points_are_onsets_and_clamped_solutions(setup: Any) -> None:
    up, down = setup["curves"]
    assert up.status == "bounds", up.message
    assert down.status == "not_a_fold" and "stops turning" in down.message, down.message
    system = setup["system"]
    for c in (up, down):
        kp = np.array([p.kp for p in c.points])
        assert np.all(np.diff(kp) > 0) if c is up else np.all(np.diff(kp) < 0)
        for p in c.points:
            hb = replace(system.hb, kp=p.kp)
            y, kd = system.split(p.x)
            assert abs(_min_current(hb, y)) < 1e-9  # measured ~1e-13 A
            clamped = replace(hb, clamp=True)
            assert np.linalg.norm(clamped.residual(y, kd), np.inf) < 1e-10
            assert clamped.active_set(y, kd).all()  # it does not clip
            assert p.method == "onset" and p.turns and max(p.turn) < 0  # a maximum of Kd
    # the onset moves up in Kd with Kp (41.64 at 9.3 kV/m ... 42.78 at 33 kV/m)
    kd = np.array([p.kd for p in up.points])
    assert np.all(np.diff(kd) > 0)
    first = setup["first"]
    assert first.kp == KP and abs(first.kd - 42041.95) < 0.05  # docs/cycles.md: 42.04 kV s/m
    # it ends where the margin is 0, between its last point and 8.7 kV/m
    assert 8.0e3 < down.points[-1].kp < 10.5e3


def test_onset_converges_spectrally(setup: Any) -> None:
    """The onset's cycle does not clip: 8 and 16 harmonics agree to 1e-3 V s/m (measured 3e-6)."""
    system, first = setup["system"], setup["first"]
    y8, kd8 = system.split(first.x)
    hb16 = replace(system.hb, kp=KP, harmonics=16, clamp=True)
    gap_c, q_c, omega = system.hb.split(y8)
    m8, m16 = system.hb.basis.size, hb16.basis.size
    pad = np.zeros(m16 - m8)

    def widen(c: Any) -> Any:
        N8 = system.hb.basis.N
        return np.concatenate([c[:N8 + 1], pad[:(m16 - m8) // 2], c[N8 + 1:], pad[:(m16 - m8) // 2]])

    y16 = hb16.pack(widen(gap_c), widen(q_c), omega)
    _, p16, margin16 = onset_start(hb16, y16, kd8)
    assert abs(p16.kd - kd8) < 1e-3, (p16.kd, kd8)
    assert abs(margin16 / setup["margin"] - 1) < 1e-3


def _shooting_through(setup: Any, kp: float) -> tuple[Any, float, float]:
    """Shooting's branch in Kd at ``kp`` from a smooth cycle 30 V s/m below the onset, through
    it (the corner logic of the shared continuation), and the onset and margin of harmonic
    balance there."""
    from hlstab.nonlinear.cycles.shooting_branch import STEP_SCALE, shooting_problem
    from hlstab.nonlinear.cycles.shooting_start import (
        correct,
        guess_from_samples,
        shooting_continuation,
        shooting_options,
    )

    system, first, model = setup["system"], setup["first"], setup["model"]
    s2, p2, margin = onset_start(replace(system.hb, kp=kp, clamp=True), first.x[:-1], first.kd)
    hb = s2.hb
    y, kd_on = s2.split(p2.x)
    kd0 = kd_on - 30.0
    cont = Continuation(hb, hb.p_scale, ContinuationOptions(tol=1e-10, max_iter=20))
    e = np.zeros(y.size + 1)
    e[-1] = 1.0
    z, _ = cont.correct(np.concatenate([y, [kd0 / hb.p_scale]]), e)
    o = hb.orbit(z[:-1], kd0, multipliers=False)
    assert o.min_current > 0
    sp = shooting_problem(model.suspension, model.guideway, kp, kd0, hb.v, "kd")
    ys, _ = correct(sp, guess_from_samples(sp, kd0, o.gap, o.current, o.period), kd0, 1e-8, 20)
    sc = shooting_continuation(sp, shooting_options(
        ContinuationOptions(max_points=5, step=0.02, max_step=0.05), STEP_SCALE))
    t0 = np.zeros(ys.size + 1)
    t0[-1] = 1.0
    br = sc.run(sc.point(np.concatenate([ys, [kd0 / sc.p_scale]]), t0, multipliers=False))
    return br, kd_on, margin


def test_shooting_turns_at_the_curve_where_the_margin_says_so(setup: Any) -> None:
    br, kd_on, margin = _shooting_through(setup, KP)
    assert margin < 0
    kinds = {s.kind: s.p for s in br.special}
    assert "clamp_onset" in kinds and "fold" in kinds, br.special
    assert abs(kinds["fold"] - kd_on) < 0.2, (kinds["fold"], kd_on)  # measured 3e-4 V s/m
    kd = np.array([p.p for p in br.points])
    top = int(np.argmax(kd))
    assert 0 < top < kd.size - 1 and np.all(np.diff(kd[top:]) < 0)  # back down past it


def test_shooting_goes_through_where_the_curve_has_ended(setup: Any) -> None:
    """At 8 kV/m (below the curve's end at 9.3) the margin is positive: shooting's branch goes
    on up in Kd past the onset, with no fold there."""
    br, kd_on, margin = _shooting_through(setup, 8e3)
    assert margin > 0
    kinds = [s.kind for s in br.special]
    assert "clamp_onset" in kinds and "fold" not in kinds, br.special
    kd = np.array([p.p for p in br.points])
    assert np.all(np.diff(kd) > 0) and kd[-1] > kd_on


def test_the_harmonic_balance_clipping_fold_lies_above_by_its_truncation_gap(setup: Any) -> None:
    """The tracker of the clamped balance's fold (8 harmonics) at Kp = 20 kV/m lies 0.12 kV s/m
    above the onset (docs/cycles.md: the gap shrinks with the harmonics)."""
    from hlstab.nonlinear.cycles.fold_curve import FoldCurveOptions
    from hlstab.nonlinear.cycles.fold_track import fold_curves
    from hlstab.runs.fold_curves import _start

    b = setup["branch"]
    fold = next(s for s in b.special if s["kind"] == "fold")
    hb, y, kd = _start(setup["model"], setup["res"], b, fold)
    o = FoldCurveOptions()
    track, = fold_curves(hb, (y, kd), 1.0, (1.0,), replace(
        o, continuation=replace(o.continuation, max_points=2, p_max=3e4)))
    gap = track.points[0].kd - setup["first"].kd
    assert 50.0 < gap < 200.0, gap  # measured 121 V s/m


def test_where_the_smooth_fold_meets_the_onset_both_curves_end(setup: Any) -> None:
    """0.5 c_cr, Kp = 20 kV/m: the super-critical branch folds smoothly (a minimum of Kd) 2 V
    s/m before its clamp onset and turns again at the onset (a maximum). Continued in Kp, the
    onset curve ends where its margin has a pole (det J = 0: the smooth fold reaches the onset)
    at the Kp where the smooth fold's own curve (the minimally augmented system of the balance
    without the clamp, an independent method) has its smallest current cross 0."""
    import hlstab
    from hlstab.nonlinear.cycles.fold_curve import FoldCurveOptions
    from hlstab.nonlinear.cycles.fold_track import fold_curves
    from hlstab.runs.fold_curves import _start

    res = hlstab.cycles(v_ratio=0.5, kp="20 kV/m", along="Kd", harmonics=8, max_points=60,
                        method="harmonic_balance", to="12 kV*s/m")
    b = res.branches[0]
    kinds = [s["kind"] for s in b.special]
    assert kinds[:3] == ["hopf", "fold", "clamp_onset"], kinds
    onset, fold = b.special[2], b.special[1]
    assert 0 < onset["kd"] - fold["kd"] < 10.0  # measured 1.9 V s/m
    model = setup["model"]
    hb, y, kd = _start(model, res, b, onset, clamp=False)
    system, first, margin = onset_start(hb, y, kd)
    assert margin < 0 and first.turns and max(first.turn) < 0
    o = OnsetCurveOptions()
    o = replace(o, continuation=replace(o.continuation, p_min=1.5e4, p_max=3e4, max_points=30))
    hbf, yf, kdf = _start(model, res, b, fold, clamp=False)
    fo = FoldCurveOptions()
    smooth = fold_curves(hbf, (yf, kdf), -1.0, opts=replace(
        fo, continuation=replace(fo.continuation, max_points=12, p_min=1.5e4, p_max=3e4)))
    for d, sc in zip((1.0, -1.0), smooth, strict=True):
        c = continue_onset(system, first, d, o)
        assert c.status == "not_a_fold" and "passes through the onset" in c.message, c.message
        end = float(c.message.split("at Kp = ")[1].split(" V/m")[0])
        kp = np.array([p.kp for p in sc.points])
        cur = np.array([p.orbit.min_current for p in sc.points])
        j = int(np.argmax(cur < 0))
        assert j > 0 and all(p.method == "augmented" for p in sc.points)
        cross = kp[j - 1] + (kp[j] - kp[j - 1]) * cur[j - 1] / (cur[j - 1] - cur[j])
        assert abs(cross - end) < 30.0, (cross, end)  # measured 3 V/m (24272 vs 24275 V/m)
