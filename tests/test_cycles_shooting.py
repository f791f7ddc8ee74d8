"""Periodic orbits by shooting (docs/model.md section 13, method 2) and their checks.

Independent references: the saltation matrices against their closed forms and
against central finite differences of the flow across a switching event (and
the monodromy without them, which must fail that check); the vectorised
Jacobians against `FastSystem.jac` and finite differences of the field; the
batched matrix exponential against scipy; the published limit cycle against
`simulate_fast`'s settled cycle (5.5 mm, 124 ms); the orbit near the
sub-critical Hopf point against the normal form of `hlstab.linear.hopf`
(exact receptance, no fit); the multipliers against the growth of a
perturbation in a direct integration; the unstable cycle as the basin edge.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from hlstab.config.schema import config_from_dict
from hlstab.linear.hopf import MagnetOnGuideway, hopf_on_line
from hlstab.model.bridge import build_model
from hlstab.nonlinear.classify import classify
from hlstab.nonlinear.cycles.magnus import expm_batch, ordered_product
from hlstab.nonlinear.cycles.saltation import TangentCrossingError, saltation_matrix
from hlstab.nonlinear.cycles.shooting import (
    ShootingError,
    ShootingOptions,
    ShootingProblem,
    ShootingSystem,
    state_scale,
)
from hlstab.nonlinear.cycles.shooting_start import correct, guess_from_hopf, orbit_from_trajectory
from hlstab.nonlinear.plant import InitialState, Plant
from hlstab.nonlinear.rational import state_space_guideway
from hlstab.nonlinear.solvers.fast import automatic_band, simulate_fast

V_RATIO = 1.3


@pytest.fixture(scope="module")
def model():
    return build_model(config_from_dict({}))


@pytest.fixture(scope="module")
def fit(model):
    plant = Plant.from_model(model, 2e4, 2e4, V_RATIO)
    return state_space_guideway(model.guideway, plant.v, automatic_band(model.guideway, plant.v, plant),
                                1e-4)


@pytest.fixture(scope="module")
def published(model):
    """The published limit cycle (1.3 c_cr, 20 kV/m, 20 kV s/m): ``hlstab.simulate`` over
    20 s (the fast solver), and the orbit Newton finds from its last period on the same fit."""
    import hlstab

    sim = hlstab.simulate(v_ratio=V_RATIO, Kp="20 kV/m", Kd="20 kV*s/m", duration="20 s",
                          gap_offset="1 mm", solver="fast")
    run = sim.trajectory
    assert sim.fit is not None and run.fit is sim.fit
    plant = Plant.from_model(model, 2e4, 2e4, V_RATIO)
    problem = ShootingProblem(plant, sim.fit.model, "Kd")
    orbit, y = orbit_from_trajectory(problem, run)
    return {"plant": plant, "run": run, "problem": problem, "y": y, "orbit": orbit}


def lsoda(system: ShootingSystem) -> ShootingSystem:
    """The same system with LSODA's flow at rtol 1e-12 (the direct runs: independent of
    shooting's grid flow, and the orbit periodic for it to 1e-10 rather than 1e-8)."""
    return ShootingSystem(system.plant, system.fast.guideway,
                          ShootingOptions(method="LSODA", rtol=1e-12, atol=1e-15))


def scaled_fd(system: ShootingSystem, x0, T, on, j):
    """Central difference of phi_T along state j (step 1e-4 x the state's scale)."""
    d = np.zeros(system.size)
    d[j] = 1e-4 * state_scale(system)[j]
    fp = system.flow(x0 + d, T, on, False).state
    fm = system.flow(x0 - d, T, on, False).state
    return (fp - fm) / (2 * d[j])


# ----------------------------------------------------------------- building blocks


def test_expm_batch_and_ordered_product() -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(5, 9, 9)) * np.array([0.01, 0.3, 1.0, 5.0, 40.0])[:, None, None]
    E = expm_batch(X)
    for k in range(5):
        ref = scipy.linalg.expm(X[k])
        assert np.abs(E[k] - ref).max() <= 1e-12 * np.abs(ref).max()
    P = ordered_product(E[:3] / np.abs(E[:3]).max(axis=(1, 2))[:, None, None])
    F = E[:3] / np.abs(E[:3]).max(axis=(1, 2))[:, None, None]
    assert np.allclose(P, F[2] @ F[1] @ F[0], rtol=1e-12, atol=1e-14)


def test_vectorised_jacobians_match_the_fast_solver_and_finite_differences(model, fit) -> None:
    for U_max in (math.inf, 400.0):
        plant = Plant.from_model(model, 2e4, 2e4, V_RATIO, None if math.isinf(U_max) else U_max)
        sysm = ShootingSystem(plant, fit.model)
        rng = np.random.default_rng(3)
        X = np.zeros((sysm.size, 4))
        X[: sysm.fast.n] = rng.normal(0, 1e-4, (sysm.fast.n, 4))
        X[sysm.fast.iz], X[sysm.fast.iv], X[sysm.fast.iq] = 2e-4, 0.01, [30.0, -300.0, 100.0, 900.0]
        N = sysm.size
        for on in (True, False):
            Jb = sysm.jacobians(X, on)
            for k in range(4):
                J1, P1 = sysm.jacobian(X[:, k], on), sysm.parameter_field(X[:, k], on)
                assert np.allclose(Jb[k, :N, :N], J1, rtol=1e-12, atol=1e-12 * np.abs(J1).max())
                assert np.allclose(Jb[k, :N, N:], P1, rtol=1e-12, atol=1e-12 * np.abs(P1).max() + 1e-300)
                assert not Jb[k, N:].any()
                # df/dKp, df/dKd by central differences of the fast solver's field
                for col, name in ((N, "Kp"), (N + 1, "Kd")):
                    h = 1.0
                    hi = ShootingSystem(replace(plant, **{name: getattr(plant, name) + h}), fit.model)
                    lo = ShootingSystem(replace(plant, **{name: getattr(plant, name) - h}), fit.model)
                    fd = (hi.field(X[:, k], on) - lo.field(X[:, k], on)) / (2 * h)
                    assert np.allclose(Jb[k, :N, col], fd, rtol=1e-7, atol=1e-9)


def test_parameter_v_ratio_is_refused(model, fit) -> None:
    plant = Plant.from_model(model, 2e4, 2e4, V_RATIO)
    with pytest.raises(ShootingError, match="v_ratio") as err:
        ShootingProblem(plant, fit.model, "v_ratio")
    assert isinstance(err.value, ValueError) and err.value.parameter == "parameter"


# ----------------------------------------------------------------- saltation


def _event_state(published, kind: str):
    """The state just before a switch of ``kind`` on the published orbit, and its time."""
    problem, y = published["problem"], published["y"]
    fl = problem.flight(y, published["plant"].Kd)
    te = next(t for t, k in fl.switches if k == kind)
    return problem, fl, te


def test_saltation_closed_forms_on_the_published_orbit(published) -> None:
    problem, fl, _ = _event_state(published, "off")
    sysm = problem.system(published["plant"].Kd)
    fs, N = sysm.fast, sysm.size
    for (te, kind) in fl.switches[:2]:
        x = fl.sample(np.array([te]))[0][:, 0]
        x[fs.iq] = -sysm.plant.b
        on = kind == "off"  # the mode before the switch
        S = sysm.saltation(x, on)[:N, :N]
        expect = np.eye(N)
        expect[fs.iq, fs.iq] = 0.0  # S = I - e_q e_q^T at both switches
        assert np.abs(S - expect).max() < 1e-6
        f_minus, f_plus = sysm.field(x, on), sysm.field(x, not on)
        if on:  # current off: the general form without the reset gives the same matrix
            normal = np.zeros(N)
            normal[fs.iq] = 1.0
            assert np.abs(saltation_matrix(f_minus, f_plus, normal) - expect).max() < 1e-12
        else:  # current on: the field is continuous there, S = I without the reset
            assert np.abs(f_plus - f_minus).max() < 1e-9 * np.abs(f_minus).max()
            normal = sysm.voltage_gradient()
            assert np.abs(saltation_matrix(f_minus, f_plus, normal) - np.eye(N)).max() < 1e-6
            assert np.abs(sysm.saltation(x, on)[:N, N:]).max() < 1e-6
    with pytest.raises(TangentCrossingError):
        saltation_matrix(np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([0.0, 1.0]))


@pytest.mark.parametrize("method", ["LSODA", "ETD4"])
@pytest.mark.parametrize("kind", ["off", "on"])
def test_monodromy_across_a_switch_matches_finite_differences(published, kind, method,
                                                              monkeypatch) -> None:
    """Over 10 ms around a switch, d phi / d x0 from the variational equations with the
    saltation matrix equals central differences of the flow; without the saltation matrix
    it does not (for the current-off switch, where S != I).  Both flows: LSODA with Magnus
    steps, and the compiled grid flow (its derivative against differences of its own map:
    the saltation applied at the event located inside a step)."""
    problem, fl, te = _event_state(published, kind)
    p = published["plant"].Kd
    options = ShootingOptions(rtol=1e-12, atol=1e-15, steps_per_period=2000, method=method)
    sysm = ShootingSystem(problem.system(p).plant, problem.guideway, options)
    X, on = fl.sample(np.array([te - 5e-3]))
    x0, mode = X[:, 0], bool(on[0])
    short = sysm.flow(x0, 1e-2, mode, True)
    assert [k for _, k in short.switches] == [kind]
    s = problem.state_scale
    M = short.monodromy * (s[None, :] / s[:, None])
    fs = sysm.fast
    cols = [0, 7, fs.n - 1, fs.iz, fs.iv, fs.iq]
    fd = np.column_stack([scaled_fd(sysm, x0, 1e-2, mode, j) for j in cols]) * (s[None, cols] / s[:, None])
    err = np.abs(M[:, cols] - fd).max() / np.abs(fd).max()
    assert err < 1e-6, err
    if kind == "off":
        # the same variational integration without the saltation matrix misses the jump
        monkeypatch.setattr(sysm, "saltation", lambda x, on: np.eye(sysm.size + 2))
        wrong = sysm.variational(short)[0] * (s[None, :] / s[:, None])
        assert np.abs(wrong[:, cols] - fd).max() / np.abs(fd).max() > 1e-2


def test_newton_jacobian_matches_finite_differences_of_the_residual(published) -> None:
    problem, y = published["problem"], published["y"]
    p = published["plant"].Kd
    y1 = y * (1 + 1e-3)  # off the orbit: the period, the phase and the switches all move
    J, dp = problem.jacobian(y1, p)
    cols = [0, 10, problem.size - 4, problem.size - 3, problem.size - 2, problem.size - 1]
    for j in cols:
        e = np.zeros(problem.size)
        e[j] = 1e-4
        fd = (problem.residual(y1 + e, p) - problem.residual(y1 - e, p)) / 2e-4
        assert np.abs(J[:, j] - fd).max() <= 1e-4 * np.abs(fd).max() + 1e-7, j
    h = 1.0
    fd = (problem.residual(y1, p + h) - problem.residual(y1, p - h)) / (2 * h)
    assert np.abs(dp - fd).max() <= 1e-4 * np.abs(fd).max()


# ----------------------------------------------------------------- the published cycle


def test_published_cycle_equals_the_settled_simulation(published) -> None:
    orbit, run = published["orbit"], published["run"]
    settled = classify(run.time, run.gap, 0.015)
    assert settled.outcome == "limit_cycle"
    assert orbit.method == "shooting"
    assert orbit.amplitude == pytest.approx(5.5e-3, abs=0.05e-3)
    assert orbit.period == pytest.approx(0.124, abs=0.5e-3)
    # the simulation's own measure of the settled cycle (1 ms samples, 20 s): within 0.5 %
    assert orbit.amplitude == pytest.approx(settled.amplitude, rel=5e-3)
    assert orbit.period == pytest.approx(settled.period, rel=5e-3)
    assert orbit.mean_gap == pytest.approx(settled.mean_gap, rel=5e-3)
    # a clipping cycle: the current sits at zero for part of each period (free fall)
    assert 0.05 < orbit.current_off_fraction < 0.2 and orbit.min_current == 0.0
    # the share of the period with I = 0 from the switch times, as the simulation's last intervals
    off = run.current_off[np.isfinite(run.current_off[:, 1])][-10:]
    assert orbit.current_off_fraction == pytest.approx(np.mean(off[:, 1] - off[:, 0]) / settled.period,
                                                       rel=1e-4)
    assert orbit.force.min() == 0.0
    # the trivial multiplier is 1 to the integration accuracy; the cycle is stable
    assert abs(orbit.multipliers[orbit.trivial] - 1) < 1e-5
    assert orbit.stable and orbit.n_unstable == 0
    assert orbit.residual < 1e-8
    # what counts as marginal is the orbit's own accuracy; the shape without multipliers is the same
    assert orbit.unit_circle_tol == max(1e-6, 10 * abs(orbit.multipliers[orbit.trivial] - 1))
    shape = published["problem"].orbit_shape(published["y"], published["plant"].Kd)
    assert np.array_equal(shape.gap, orbit.gap) and shape.multipliers.size == 0
    assert shape.current_off_fraction == orbit.current_off_fraction


def test_multiplier_predicts_the_growth_of_a_perturbation(published) -> None:
    """From the orbit plus 1e-4 (scaled) along the eigenvector of the largest non-trivial
    multiplier, the deviation after k periods of a direct integration is |mu|^k of the
    initial one (the other multipliers are below 0.41, so after 8 periods they are
    1e-3 of it)."""
    problem, y, orbit = published["problem"], published["y"], published["orbit"]
    p = published["plant"].Kd
    x0, T = problem.split(y)
    k = 1 if orbit.trivial == 0 else 0
    mu = orbit.multipliers[k]
    assert abs(mu.imag) < 1e-12 and 0.5 < mu.real < 0.99
    s = problem.state_scale
    fl = problem.flight(y, p)
    lam, vec = np.linalg.eig(fl.monodromy * (s[None, :] / s[:, None]))
    v = np.real(vec[:, np.argmin(np.abs(lam - mu))])
    x_start = x0 + 1e-4 * v / np.linalg.norm(v) * s
    sysm = lsoda(problem.system(p))  # the direct integration independent of the grid flow
    x = x_start
    dev = [np.linalg.norm((x - x0) / s)]
    for _ in range(8):
        x = sysm.flow(x, T, True, False).state
        dev.append(np.linalg.norm((x - x0) / s))
    growth = (dev[-1] / dev[2]) ** (1 / 6)
    assert growth == pytest.approx(abs(mu), rel=2e-3)


# ----------------------------------------------------------------- near the sub-critical Hopf point


@pytest.fixture(scope="module")
def hopf(model, fit):
    pts = hopf_on_line(MagnetOnGuideway.from_model(model, V_RATIO), kp=2e4)
    assert len(pts) == 1 and pts.criticality[0] == 1  # sub-critical
    kd_h = float(pts.kd[0])
    assert 36.0e3 < kd_h < 37.0e3
    plant = Plant.from_model(model, 2e4, kd_h, V_RATIO)
    return pts, ShootingProblem(plant, fit.model, "Kd")


def test_small_unstable_cycle_matches_the_normal_form(hopf) -> None:
    """At 0.2 mm (dKd = +20 V s/m, the stable side) the amplitude is sqrt(-mu/ell) within
    1 % and the period 2 pi / omega within 0.1 %; one multiplier outside the circle, at
    exp(2 |mu| T) (the radial rate of the normal form, 2 mu + 4 ell A^2 ... = -2 mu)."""
    pts, problem = hopf
    dkd = 20.0
    p = float(pts.kd[0]) + dkd
    predicted = float(pts.amplitude(dkd=dkd)[0])
    assert 1.5e-4 < predicted < 2.5e-4
    y, _ = correct(problem, guess_from_hopf(problem, p, float(pts.omega[0]), predicted), p)
    orbit = problem.orbit(y, p)
    assert orbit.amplitude == pytest.approx(predicted, rel=1e-2)
    assert orbit.period == pytest.approx(2 * math.pi / float(pts.omega[0]), rel=1e-3)
    assert orbit.n_unstable == 1 and not orbit.stable
    mu_lin = float(pts.dmu_dkd[0]) * dkd
    assert abs(orbit.multipliers[0]) == pytest.approx(math.exp(-2 * mu_lin * orbit.period), rel=1e-4)
    assert abs(orbit.multipliers[orbit.trivial] - 1) < 1e-5
    assert orbit.current_off_fraction == 0.0  # a smooth cycle


@pytest.mark.slow
def test_unstable_cycle_is_the_basin_edge(hopf) -> None:
    """At Kd = 37 kV s/m (linearly stable, 0.6 kV s/m past the sub-critical Hopf point) runs
    from the equilibrium displaced towards a point of the unstable cycle by 0.95 and 1.05 of
    its distance shrink and grow away from it."""
    pts, problem = hopf
    p = 37.0e3
    y = guess_from_hopf(problem, p, float(pts.omega[0]), float(pts.amplitude(dkd=p - pts.kd[0])[0]))
    y, _ = correct(problem, y, p)
    orbit = problem.orbit(y, p)
    assert orbit.n_unstable == 1 and 1.01 < abs(orbit.multipliers[0]) < 1.05
    x_c, T = problem.split(y)
    # the direct runs by LSODA, independent of the grid flow (the 90-period runs at shooting's
    # old rtol 1e-10: they need the sign of the deviation's growth only)
    sysm = ShootingSystem(problem.system(p).plant, problem.guideway, ShootingOptions(method="LSODA"))
    assert np.all(np.linalg.eigvals(sysm.fast.linearisation()).real < 0)  # equilibrium stable
    duration = 90 * T
    times = np.linspace(duration - 2 * T, duration, 400)
    final = {}
    for factor in (0.95, 1.05):
        fl = sysm.flow(factor * x_c, duration, True, False)
        X, on = fl.sample(times)
        final[factor] = 0.5 * np.ptp(sysm.fast.outputs(X, on)["gap"]) / orbit.amplitude
    # |mu|^88 >= 2.4: the 5 % deviation has grown at least to 12 % either way
    assert final[0.95] < 0.88 and final[1.05] > 1.12, final
    # and the unstable multiplier is the growth per period along its eigenvector
    s = problem.state_scale
    lam, vec = np.linalg.eig(problem.flight(y, p).monodromy * (s[None, :] / s[:, None]))
    k = int(np.argmax(np.abs(lam)))
    v = np.real(vec[:, k])
    x = x_c + 1e-4 * v / np.linalg.norm(v) * s
    dev = [np.linalg.norm((x - x_c) / s)]
    sysm = lsoda(sysm)
    for _ in range(8):
        x = sysm.flow(x, T, True, False).state
        dev.append(np.linalg.norm((x - x_c) / s))
    assert (dev[-1] / dev[2]) ** (1 / 6) == pytest.approx(abs(lam[k]), rel=2e-4)


def test_direct_integration_from_a_state_is_simulate_fast(model, fit) -> None:
    """The direct runs of the multiplier and basin checks (`ShootingSystem.flow` without the
    variational equations, from a general state) are `simulate_fast`'s integration: from
    its own initial state over 6 s (the oscillation grows into clipping: over 40 switches
    of the current) the gaps agree to 1e-4 of the oscillation (measured 1.9e-5: its
    tolerances are rtol 1e-8, ours 1e-10, and the growing oscillation amplifies the
    difference) and the switch times to 1e-6 s."""
    plant = Plant.from_model(model, 2e4, 2e4, V_RATIO)
    initial = InitialState(gap_offset=1e-3)
    run = simulate_fast(plant, fit.model, initial, 6.0)
    sysm = ShootingSystem(plant, fit.model, ShootingOptions(method="LSODA"))
    x0, on = sysm.fast.initial_state(initial)
    fl = sysm.flow(x0, 6.0, on, False)
    X, modes = fl.sample(run.time)
    gap = sysm.fast.outputs(X, modes)["gap"]
    theirs = run.current_off.ravel()
    theirs = theirs[np.isfinite(theirs)]
    ours = np.array([t for t, _ in fl.switches])
    assert ours.size == theirs.size > 40
    assert np.abs(ours - theirs).max() < 1e-6
    assert np.abs(gap - run.gap).max() < 1e-4 * np.ptp(run.gap)


def test_voltage_limited_cycle(model, monkeypatch) -> None:
    """With the voltage limit at 300 V (it acts on every period of the settled cycle) the
    orbit equals the settled simulation and the trivial multiplier is 1 to 1e-5 (measured
    1.3e-7) because the Magnus steps are split where the limit starts and stops acting;
    without the split it is off by more than 1e-3 (measured 5.6e-3)."""
    plant = Plant.from_model(model, 2e4, 2e4, V_RATIO, 300.0)
    fit = state_space_guideway(model.guideway, plant.v, automatic_band(model.guideway, plant.v, plant),
                               1e-4)
    run = simulate_fast(plant, fit.model, InitialState(gap_offset=1e-3), 20.0)
    late = run.time > 15.0
    assert np.abs(run.voltage[late]).max() == pytest.approx(300.0)
    settled = classify(run.time, run.gap, plant.gap)
    assert settled.outcome == "limit_cycle"
    problem = ShootingProblem(plant, fit.model, "Kd")
    orbit, y = orbit_from_trajectory(problem, run)
    assert orbit.amplitude == pytest.approx(settled.amplitude, rel=1e-3)
    assert orbit.period == pytest.approx(settled.period, rel=1e-3)
    assert abs(orbit.multipliers[orbit.trivial] - 1) < 1e-5
    assert orbit.stable
    sysm = problem.system(plant.Kd)
    assert sysm.limit_kinks(problem.flight(y, plant.Kd).segments[0][3],
                            np.linspace(0.0, orbit.period, 50)).size >= 2
    monkeypatch.setattr(ShootingSystem, "limit_kinks", lambda self, sol, edges: np.zeros(0))
    x0, T = problem.split(y)
    M = sysm.flow(x0, T, True, True).monodromy
    assert np.min(np.abs(np.linalg.eigvals(M) - 1)) > 1e-3
