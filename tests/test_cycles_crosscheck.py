"""The two periodic-orbit methods against each other (docs/model.md section 13, "Checks
that must hold"): shooting on the rational fit (time domain, saltation matrices) and
harmonic balance on the exact receptance (frequency domain, Hill's method).

Smooth cycles (near the sub-critical Hopf point at 1.3 c_cr, Kp = 20 kV/m): the fit's
relative error is 1e-5 (what ``hlstab simulate`` prints), which moves the Hopf point by
about 1e-2 V s/m (4e-7 of Kd); since A^2 ~ Kd - Kd_H that changes the amplitude by
dKd_H / (2 (Kd - Kd_H)), 2e-5 at 300 V s/m from the Hopf point and 6e-6 at 800 (the
tolerances below are twice that), while the period, the mean gap and the multipliers
differ at the fit's own level (measured: 2e-7, 1.4e-7, 1e-6).

Clipping cycles (the published 20 / 20 kV case): harmonic balance needs many
harmonics: its distance to shooting falls roughly like N^-2 (amplitude 5.4e-3, 2.5e-3,
7.3e-4 at N = 16, 32, 64; 128 harmonics do not converge), and the Richardson
extrapolation of N = 32 and 64 lands on the shooting orbit to 1.3e-4.
"""

from __future__ import annotations

import numpy as np
import pytest

from hlstab.config.schema import config_from_dict
from hlstab.linear.hopf import MagnetOnGuideway, hopf_on_line
from hlstab.model.bridge import build_model
from hlstab.nonlinear.cycles.continuation import ContinuationOptions
from hlstab.nonlinear.cycles.harmonic import HarmonicBalance
from hlstab.nonlinear.cycles.shooting import ShootingProblem
from hlstab.nonlinear.cycles.shooting_start import (
    branch_from_hopf,
    correct,
    guess_from_hopf,
    orbit_from_trajectory,
    shooting_options,
)
from hlstab.nonlinear.cycles.start import coefficients_from_samples
from hlstab.nonlinear.plant import InitialState, Plant
from hlstab.nonlinear.rational import state_space_guideway
from hlstab.nonlinear.solvers.fast import automatic_band, simulate_fast

V_RATIO, KP = 1.3, 2e4


@pytest.fixture(scope="module")
def setup():
    model = build_model(config_from_dict({}))
    m = MagnetOnGuideway.from_model(model, V_RATIO)
    plant = Plant.from_model(model, KP, 2e4, V_RATIO)
    fit = state_space_guideway(model.guideway, plant.v, automatic_band(model.guideway, plant.v, plant),
                               1e-4)
    assert fit.max_rel_error < 2e-5
    return model, m, plant, fit


def nontrivial(orbit, k: int):
    mu = np.delete(orbit.multipliers, orbit.trivial)
    return mu[np.argsort(-np.abs(mu))][:k]


@pytest.mark.parametrize(("dkd", "amp_tol"), [(300.0, 5e-5), (800.0, 1.5e-5)])
def test_methods_agree_on_smooth_cycles(setup, dkd, amp_tol) -> None:
    model, m, plant, fit = setup
    pts = hopf_on_line(m, kp=KP)
    kd_h, omega = float(pts.kd[0]), float(pts.omega[0])
    p = kd_h + dkd
    predicted = float(pts.amplitude(dkd=dkd)[0])
    shoot = ShootingProblem(plant, fit.model, "Kd")
    ys, _ = correct(shoot, guess_from_hopf(shoot, p, omega, predicted), p)
    o_s = shoot.orbit(ys, p)
    hb = HarmonicBalance(model.suspension, model.guideway, kp=KP, kd=p, v=m.v, parameter="kd",
                         harmonics=8, omega_ref=omega)
    yh, _ = correct(hb, hb.guess(predicted, omega, KP, p), p, tol=1e-12)
    o_h = hb.orbit(yh, p)
    assert o_s.current_off_fraction == o_h.current_off_fraction == 0.0  # smooth
    assert o_h.amplitude == pytest.approx(o_s.amplitude, rel=amp_tol)
    assert o_h.period == pytest.approx(o_s.period, rel=1e-6)
    assert o_h.mean_gap == pytest.approx(o_s.mean_gap, rel=1e-6)
    assert o_h.min_gap == pytest.approx(o_s.min_gap, rel=1e-6)
    # the two multipliers nearest the circle: the unstable radial one and the slow real mode
    mu_s, mu_h = nontrivial(o_s, 2), nontrivial(o_h, 2)
    assert np.abs(mu_s - mu_h).max() < 1e-5, (mu_s, mu_h)
    assert abs(mu_s[0]) > 1 and o_s.n_unstable == o_h.n_unstable == 1
    assert o_s.stability == o_h.stability == "unstable"


@pytest.fixture(scope="module")
def clipping(setup):
    model, m, plant, fit = setup
    run = simulate_fast(plant, fit.model, InitialState(gap_offset=1e-3), 20.0)
    orbit, _ = orbit_from_trajectory(ShootingProblem(plant, fit.model, "Kd"), run)
    return orbit


def _hb_clipping(setup, orbit, harmonics: int):
    model, m, plant, _ = setup
    hb = HarmonicBalance(model.suspension, model.guideway, kp=KP, kd=plant.Kd, v=m.v,
                         parameter="kd", harmonics=harmonics, omega_ref=2 * np.pi / orbit.period)
    y0 = coefficients_from_samples(hb, orbit.gap, orbit.current, orbit.period)
    y, _ = correct(hb, y0, plant.Kd, tol=1e-10, max_iter=40)
    return hb.orbit(y, plant.Kd)


def _distances(o_h, o_s) -> tuple[float, float, float]:
    """Relative amplitude and period distances, and the distance from shooting's largest
    non-trivial multiplier to the nearest one of harmonic balance (whichever Hill's method
    labels trivial: on clipping cycles its trivial multiplier is off by up to 3e-2)."""
    mu = nontrivial(o_s, 1)[0]
    return (o_h.amplitude / o_s.amplitude - 1, o_h.period / o_s.period - 1,
            float(np.min(np.abs(o_h.multipliers - mu))))


def test_harmonic_balance_approaches_shooting_on_the_clipping_cycle(setup, clipping) -> None:
    """16 and 32 harmonics: the distance halves at least; at 32 it is below 3e-3
    (amplitude), 1e-3 (period) and 1e-3 (the largest non-trivial multiplier, 0.933)."""
    assert clipping.current_off_fraction > 0.05
    d16 = _distances(_hb_clipping(setup, clipping, 16), clipping)
    d32 = _distances(_hb_clipping(setup, clipping, 32), clipping)
    assert abs(d32[0]) < 0.6 * abs(d16[0]) and abs(d32[1]) < 0.6 * abs(d16[1])
    assert abs(d32[0]) < 3e-3 and abs(d32[1]) < 1e-3 and d32[2] < 1e-3, d32


@pytest.mark.slow
def test_richardson_limit_of_harmonic_balance_is_the_shooting_orbit(setup, clipping) -> None:
    """The N^-2 extrapolation of 32 and 64 harmonics matches shooting to 3e-4 (measured:
    1.3e-4 amplitude, 3.4e-5 period, 2.4e-5 mean gap), and 64 harmonics have a multiplier
    within 5e-4 of shooting's 0.9332 (measured 2.9e-4)."""
    o32, o64 = _hb_clipping(setup, clipping, 32), _hb_clipping(setup, clipping, 64)
    for name in ("amplitude", "period", "mean_gap"):
        limit = (4 * getattr(o64, name) - getattr(o32, name)) / 3
        assert limit == pytest.approx(getattr(clipping, name), rel=3e-4), name
    assert _distances(o64, clipping)[2] < 5e-4


def test_shooting_branch_on_the_shared_driver_matches_harmonic_balance(setup) -> None:
    """From the sub-critical Hopf point, shooting on the shared continuation: the branch heads
    into the stable side with growing amplitude, and at each point harmonic balance at the
    same Kd gives the same cycle (amplitude to 1e-4, period to 1e-6)."""
    model, m, plant, fit = setup
    pts = hopf_on_line(m, kp=KP)
    problem = ShootingProblem(plant, fit.model, "Kd")
    br = branch_from_hopf(problem, pts, 0, distance=200.0,
                          opts=ContinuationOptions(tol=1e-8, step=0.05, max_points=4))
    assert br.status == "max_points", br.message
    assert br.special[0].kind == "hopf" and br.special[0].p == pytest.approx(float(pts.kd[0]))
    p = np.array([b.p for b in br.points])
    amp = np.array([b.orbit.amplitude for b in br.points])
    assert p[0] == pytest.approx(float(pts.kd[0]) + 200.0) and np.all(np.diff(p) > 0)
    assert np.all(np.diff(amp) > 0) and all(b.orbit.n_unstable == 1 for b in br.points)
    omega = float(pts.omega[0])
    for b in br.points[1:]:
        hb = HarmonicBalance(model.suspension, model.guideway, kp=KP, kd=b.p, v=m.v,
                             parameter="kd", harmonics=8, omega_ref=omega)
        yh, _ = correct(hb, hb.guess(b.orbit.amplitude, omega, KP, b.p), b.p, tol=1e-12)
        o_h = hb.orbit(yh, b.p)
        assert o_h.amplitude == pytest.approx(b.orbit.amplitude, rel=1e-4)
        assert o_h.period == pytest.approx(b.orbit.period, rel=1e-6)


@pytest.mark.slow
def test_clamp_onset_of_the_unstable_branch_agrees(setup) -> None:
    """Continued by shooting from the sub-critical Hopf point, the unstable branch reaches the
    clamp onset where harmonic balance (16 harmonics) puts it: Kd within 1 V s/m (measured
    0.04, 1e-6 of Kd) and the amplitude within 1e-4 (measured 1e-6); past it harmonic
    balance finds the fold 37 V s/m further (16 harmonics; 121 at 8: it approaches the
    onset as the harmonics grow), where shooting's branch has a corner: it turns back there
    (the fold at the onset) onto stable clipping cycles (docs)."""
    import hlstab

    model, m, plant, fit = setup
    pts = hopf_on_line(m, kp=KP)
    problem = ShootingProblem(plant, fit.model, "Kd")
    br = branch_from_hopf(problem, pts, 0, distance=100.0,
                          opts=shooting_options(ContinuationOptions(step=0.1, max_step=0.5,
                                                                    max_points=34, p_max=4.3e4)))
    onset = next(s for s in br.special if s.kind == "clamp_onset")
    # the corner: the branch turns back there (a non-smooth fold), the clipping cycles stable
    assert any(s.kind == "fold" and s.p == onset.p for s in br.special)
    clipping = [bp for bp in br.points if bp.orbit.current_off_fraction > 0]
    assert clipping and all(bp.p < onset.p and bp.orbit.stability == "stable" for bp in clipping)
    res = hlstab.cycles(v_ratio=V_RATIO, kp=KP, along="Kd", to=6e4, harmonics=16, max_points=80,
                        method="harmonic_balance")
    b = res.branches[int(np.argmin([abs(x.hopf["kd"] - float(pts.kd[0])) for x in res.branches]))]
    hb_onset = next(s for s in b.special if s["kind"] == "clamp_onset")
    assert onset.p == pytest.approx(float(hb_onset["kd"]), abs=1.0)
    assert onset.amplitude == pytest.approx(float(hb_onset["amplitude"]), rel=1e-4)
    assert all(bp.orbit.n_unstable == 1 for bp in br.points if bp.orbit.current_off_fraction == 0)
