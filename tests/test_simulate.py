"""Nonlinear time-domain simulation (docs/model.md sections 2, 8, 9; issue 5 item 6).

(a) the fast (rational state-space) and the reference (exact convolution)
solvers agree on the published limit-cycle case; (b) small perturbations grow
or decay at the rightmost linear eigenvalue (hlstab.stability, an independent
computation on the exact receptance); (c) the reference scheme converges at
second order; (d) the published limit cycle and collision.  Plus the physical
limits (unidirectional current, free fall, voltage limit) and the results file.
"""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest

from hlstab.config.schema import config_from_dict
from hlstab.errors import UserError
from hlstab.linear.eigenvalues import vehicle_eigenvalues
from hlstab.model.bridge import build_model
from hlstab.model.guideway import LumpedGuideway, RigidGuideway
from hlstab.nonlinear.classify import OUTCOMES, classify
from hlstab.nonlinear.kernel import kernel_weights
from hlstab.nonlinear.plant import InitialState, Plant, SimulationError
from hlstab.nonlinear.rational import StateSpaceGuideway, state_space_of_lumped
from hlstab.nonlinear.solvers.fast import FastOptions, FastSystem, simulate_fast
from hlstab.nonlinear.solvers.reference import ReferenceOptions, _admissible_gap, simulate_reference
from hlstab.runs.simulation import run_simulation

GAP = 0.015


def config(**sim):
    control = {"Kp": sim.pop("Kp", 2e4), "Kd": sim.pop("Kd", 2e4)}
    return config_from_dict({"control": control, "simulation": sim})


def cycles(t: np.ndarray, y: np.ndarray, level: float) -> list[tuple[int, int]]:
    """Index ranges between consecutive upward crossings of ``level``."""
    s = y - level
    up = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    return list(zip(up[:-1], up[1:], strict=True))


def matrix_pencil(t: np.ndarray, y: np.ndarray, order: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Exponents s_k and amplitudes of y(t) ~ sum a_k exp(s_k t) (Hua & Sarkar), uniform t."""
    dt = t[1] - t[0]
    Y = np.lib.stride_tricks.sliding_window_view(y, len(y) // 3 + 1)
    V = np.linalg.svd(Y, full_matrices=False)[2][:order].conj().T
    z = np.linalg.eigvals(np.linalg.pinv(V[:-1]) @ V[1:])
    a = np.linalg.lstsq(z[None, :] ** np.arange(len(y))[:, None], y.astype(complex), rcond=None)[0]
    return np.log(z.astype(complex)) / dt, a


# ----------------------------------------------------------------- (a) solvers agree


@pytest.fixture(scope="module")
def published() -> dict:
    """The published limit-cycle case v = 1.3 c_cr, Kp = 20 kV/m, Kd = 20 kV s/m, 1 mm, 20 s."""
    return {s: run_simulation(config(duration=20.0, solver=s, time_step=2e-4)) for s in
            ("fast", "reference")}


@pytest.mark.slow
def test_solvers_agree_on_published_limit_cycle(published) -> None:
    fast, ref = published["fast"], published["reference"]
    assert np.array_equal(fast.time, ref.time)
    first = fast.time <= 2.0
    p2p = np.ptp(ref.gap[first])
    assert p2p > 1e-3  # the gap really oscillates
    assert np.abs(fast.gap[first] - ref.gap[first]).max() < 0.01 * p2p
    assert fast.outcome == ref.outcome == "limit_cycle"
    assert fast.cycle.amplitude == pytest.approx(ref.cycle.amplitude, rel=0.01)
    assert fast.cycle.period == pytest.approx(ref.cycle.period, rel=0.01)
    # the fast solver reports its fit within the bound over the band it used
    assert fast.fit is not None and fast.fit.max_rel_error < 1e-4
    assert fast.attributes()["fit_band_max"] > 1000


# ----------------------------------------------------------------- (d) limit cycle, collision


@pytest.mark.slow
def test_published_case_settles_on_a_limit_cycle_with_free_fall(published) -> None:
    run = published["fast"]
    t, gap, force = run.time, run.gap, run.trajectory.force
    assert run.outcome == "limit_cycle"
    amp, period = run.cycle.amplitude, run.cycle.period
    assert 1e-3 < amp < GAP and 0.05 < period < 0.5
    # the mean gap sits well below the nominal gap
    assert run.cycle.mean_gap < 0.6 * GAP
    # every cycle after 15 s has the final amplitude within 1 %
    late = t >= 15.0
    level = float(gap[late].mean())
    spans = [(a, b) for a, b in cycles(t, gap, level) if t[a] >= 15.0]
    assert len(spans) > 30
    amps = np.array([0.5 * np.ptp(gap[a : b + 1]) for a, b in spans])
    assert np.abs(amps / amp - 1).max() < 0.01
    # the force drops to zero on every cycle (free fall), from the first settled one on
    settled = [(a, b) for a, b in cycles(t, gap, level) if t[a] >= 5.0]
    assert all(force[a : b + 1].min() == 0.0 for a, b in settled)
    assert len(run.trajectory.current_off) >= len(settled)
    # the verdict does not need the whole 20 s: the cycle amplitude has settled after a few
    for end in (5.0, 10.0):
        early = t <= end
        c = classify(t[early], gap[early], GAP)
        assert c.outcome == "limit_cycle" and c.amplitude == pytest.approx(amp, rel=0.01)
    # while the oscillation is still building up, it grows
    assert classify(t[t <= 2.5], gap[t <= 2.5], GAP).outcome == "grows"


def test_large_gain_collides_well_under_a_second() -> None:
    runs = {s: run_simulation(config(Kp=6e5, duration=3.0, solver=s)) for s in ("fast", "reference")}
    for run in runs.values():
        tr = run.trajectory
        assert run.outcome == "collision" and tr.stop == "collision"
        assert 0.0 < tr.stop_time < 0.5
        assert 0.0 < tr.impact_speed < 10.0
        assert tr.time[-1] == pytest.approx(tr.stop_time) and tr.gap[-1] == pytest.approx(0.0, abs=1e-12)
        for name in ("gap", "gap_rate", "u", "w0", "current", "voltage", "force"):
            assert np.all(np.isfinite(getattr(tr, name))), name
        assert np.all(tr.gap[:-1] > 0)
        s = run.attributes()
        assert s["collision_time"] == tr.stop_time and math.isnan(s["amplitude"])
    tf, tref = runs["fast"].trajectory, runs["reference"].trajectory
    assert tf.stop_time == pytest.approx(tref.stop_time, abs=1e-4)
    assert tf.impact_speed == pytest.approx(tref.impact_speed, rel=0.02)


# ----------------------------------------------------------------- (b) linear rates


RATE_CASES = [
    # v/c_cr, Kp, Kd, gap offset, window: stable and unstable, sub- and super-critical
    (0.5, 4e4, 3e4, 1e-5, (2.0, 8.0)),
    (0.5, 4e4, 2e4, 1e-6, (1.5, 8.0)),
    (1.3, 4e4, 4e4, 1e-5, (2.0, 8.0)),
    (1.3, 2e4, 2e4, 1e-6, (1.5, 4.5)),
]


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["fast", "reference"])
@pytest.mark.parametrize("case", RATE_CASES, ids=["sub-stable", "sub-unstable", "super-stable", "super-unstable"])
def test_small_perturbation_follows_rightmost_eigenvalue(case, solver: str) -> None:
    v_ratio, Kp, Kd, offset, (t1, t2) = case
    cfg = config(v_ratio=v_ratio, Kp=Kp, Kd=Kd, duration=t2, gap_offset=offset, output_step=2e-3,
                 rtol=1e-10, atol=1e-14, solver=solver, time_step=2e-4)
    run = run_simulation(cfg)
    lam = vehicle_eigenvalues(build_model(cfg).characteristic(v_ratio), Kp, Kd)
    lam = lam[np.argmax(lam.real)]
    assert abs(lam.imag) > 1 and (lam.real > 0) == (Kd < 3e4)  # the cases are what they claim
    sel = (run.time >= t1) & (run.time <= t2)
    t, dev = run.time[sel][::2], run.gap[sel][::2] - GAP
    assert np.abs(dev).max() < 5e-3 * GAP  # still linear
    s, a = matrix_pencil(t, dev)
    weight = np.abs(a) * np.exp(s.real * (t[-1] - t[0]))
    k = int(np.argmax(np.where(s.imag > 1.0, weight, 0.0)))
    assert s[k].real == pytest.approx(lam.real, rel=0.02)
    assert s[k].imag == pytest.approx(abs(lam.imag), rel=0.02)


@pytest.mark.slow
def test_linearisation_of_the_fast_model_has_the_exact_eigenvalues() -> None:
    """The eigenvalues of the fast ODE's Jacobian at equilibrium include the three vehicle modes."""
    for v_ratio, Kp, Kd in [(0.5, 4e4, 3e4), (1.3, 2e4, 2e4), (2.0, 3e4, 4e4)]:
        cfg = config(v_ratio=v_ratio, Kp=Kp, Kd=Kd)
        model = build_model(cfg)
        plant = Plant.from_model(model, Kp, Kd, v_ratio)
        from hlstab.nonlinear.rational import fit_receptance

        fit = fit_receptance(model.guideway, model.speed(v_ratio), 2500.0, 1e-4)
        eig = np.linalg.eigvals(FastSystem(plant, fit.model).linearisation())
        for lam in vehicle_eigenvalues(model.characteristic(v_ratio), Kp, Kd):
            assert np.min(np.abs(eig - lam)) < 1e-3 * abs(lam) + 1e-3


def test_jacobian_matches_finite_differences() -> None:
    cfg = config(voltage_limit=400.0)
    model = build_model(cfg)
    from hlstab.nonlinear.rational import fit_receptance

    fit = fit_receptance(model.guideway, model.speed(1.3), 2500.0, 1e-4)
    for U_max in (math.inf, 400.0):
        plant = Plant.from_model(model, 2e4, 2e4, 1.3, None if math.isinf(U_max) else U_max)
        fs = FastSystem(plant, fit.model)
        rng = np.random.default_rng(3)
        y = np.zeros(fs.size)
        y[: fs.n] = rng.normal(0, 1e-4, fs.n)
        y[fs.iz], y[fs.iv], y[fs.iq] = 2e-4, 0.01, 30.0
        for on in (True, False):
            J = fs.jac(0.0, y, on)
            num = np.empty_like(J)
            for j in range(fs.size):
                e = np.zeros(fs.size)
                e[j] = 1e-7 * max(abs(y[j]), 1e-3)
                num[:, j] = (fs.rhs(0.0, y + e, on) - fs.rhs(0.0, y - e, on)) / (2 * e[j])
            assert np.allclose(J, num, rtol=1e-5, atol=1e-6 * np.abs(J).max())


@pytest.mark.slow
def test_rigid_guideway_rates_match_the_cubic() -> None:
    """Rigid guideway (no guideway states, zero kernel): the rate is the rightmost root of
    M s^3 + M a s^2 + b Kd s + b (Kp - Kp_min), in both solvers."""
    model = build_model(config())
    sus = model.suspension
    Kp, Kd = 4e4, 2e4
    lam = np.roots(sus.rigid_polynomial(Kp, Kd))
    lam = lam[np.argmax(lam.real)]
    plant = Plant(M=sus.M, C=sus.C, R=sus.R, gap=sus.gap, g=sus.g, Kp=Kp, Kd=Kd, w0_ss=0.0,
                  u_ss=-sus.gap)
    init = InitialState(gap_offset=1e-6)
    runs = [simulate_fast(plant, StateSpaceGuideway.empty(), init, 6.0,
                          FastOptions(output_step=2e-3, rtol=1e-10, atol=1e-14)),
            simulate_reference(plant, kernel_weights(RigidGuideway(), 0.0, 2e-4, 10), init, 6.0,
                               ReferenceOptions(output_step=2e-3))]
    for tr in runs:
        sel = tr.time >= 1.0
        s, a = matrix_pencil(tr.time[sel][::2], tr.gap[sel][::2] - GAP)
        k = int(np.argmax(np.where(s.imag > 1.0, np.abs(a), 0.0)))
        assert s[k].real == pytest.approx(lam.real, rel=0.02)
        assert s[k].imag == pytest.approx(abs(lam.imag), rel=0.02)
        assert np.all(tr.w0 == 0.0)


@pytest.mark.slow
def test_lumped_guideway_solvers_agree() -> None:
    """Lumped guideway: exact 2-state ODE versus exact hat weights in the reference scheme."""
    model = build_model(config())
    sus = model.suspension
    g = LumpedGuideway(m_g=3000.0, k_g=3e7, c_g=3e4)
    w0_ss = -sus.M * sus.g / g.k_g
    plant = Plant(M=sus.M, C=sus.C, R=sus.R, gap=sus.gap, g=sus.g, Kp=2e4, Kd=2e4, w0_ss=w0_ss,
                  u_ss=w0_ss - sus.gap)
    init = InitialState(gap_offset=1e-3)
    fast = simulate_fast(plant, state_space_of_lumped(g), init, 3.0)
    ref = simulate_reference(plant, kernel_weights(g, 0.0, 1e-4, 30002), init, 3.0)
    assert np.abs(fast.gap - ref.gap).max() < 2e-3 * np.ptp(ref.gap)
    assert np.abs(fast.w0 - ref.w0).max() < 2e-3 * np.ptp(ref.w0)


# ----------------------------------------------------------------- (c) convergence order


@pytest.mark.slow
@pytest.mark.parametrize("duration", [1.0, 4.0], ids=["smooth", "with-current-switching"])
def test_reference_converges_at_second_order(duration: float) -> None:
    gaps, offs = [], []
    for h in (8e-4, 4e-4, 2e-4):
        run = run_simulation(config(duration=duration, solver="reference", time_step=h,
                                    output_step=1.6e-3))
        gaps.append(run.gap)
        offs.append(len(run.trajectory.current_off))
    assert (offs[-1] > 0) == (duration > 2)  # the second case really switches the current off
    e1 = np.abs(gaps[0] - gaps[1]).max()
    e2 = np.abs(gaps[1] - gaps[2]).max()
    order = math.log2(e1 / e2)
    assert 1.8 < order < 2.2


# ----------------------------------------------------------------- physical limits


@pytest.mark.slow
def test_current_never_reverses_and_free_fall_while_off(published) -> None:
    for run in published.values():
        tr = run.trajectory
        assert np.all(tr.current >= 0) and np.all(tr.force >= 0)
        assert np.all(tr.force[tr.current == 0] == 0)
        assert np.all(tr.current[tr.force == 0] == 0)
    # during a long enough interval with zero current the vehicle falls freely: u'' = -g
    tr = published["fast"].trajectory
    closed = tr.current_off[np.isfinite(tr.current_off[:, 1])]
    off = closed[np.argmax(closed[:, 1] - closed[:, 0])]
    assert off[1] - off[0] > 0.01
    sel = (tr.time > off[0]) & (tr.time < off[1])
    assert sel.sum() > 8
    c = np.polyfit(tr.time[sel] - tr.time[sel].mean(), tr.u[sel], 2)
    assert 2 * c[0] == pytest.approx(-9.81, rel=1e-4)
    assert np.all(tr.force[sel] == 0)


@pytest.mark.slow
def test_voltage_limit_is_honoured_and_solvers_agree() -> None:
    U_max = 300.0
    runs = {s: run_simulation(config(duration=2.0, voltage_limit=U_max, solver=s, time_step=1e-4))
            for s in ("fast", "reference")}
    unlimited = run_simulation(config(duration=2.0))
    assert np.abs(unlimited.trajectory.voltage).max() > 2 * U_max  # the limit does bite
    for run in runs.values():
        assert np.abs(run.trajectory.voltage).max() <= U_max * (1 + 1e-12)
        assert np.isclose(np.abs(run.trajectory.voltage).max(), U_max)
        assert run.attributes()["voltage_limit"] == U_max
    f, r = runs["fast"].gap, runs["reference"].gap
    assert np.abs(f - r).max() < 0.01 * np.ptp(r)
    assert np.abs(f - unlimited.gap).max() > 0.05 * np.ptp(r)


def test_weak_voltage_limit_loses_the_vehicle() -> None:
    """A power stage too weak to hold the vehicle: the gap runs away, the run stops as 'grows'."""
    run = run_simulation(config(duration=5.0, voltage_limit=95.0, gap_offset=3e-3, max_gap=0.05))
    tr = run.trajectory
    assert run.outcome == "grows" and tr.stop == "lost"
    assert tr.gap[-1] == pytest.approx(0.05) and tr.time[-1] == tr.stop_time < 5.0
    assert np.all(np.diff(tr.gap[tr.time > 0.05]) > 0)  # falling away, not oscillating


@pytest.mark.parametrize("model", ["rigid", "lumped"])
def test_comparison_guideways_from_the_config(model: str) -> None:
    """[guideway] model = rigid | lumped run through the receptance interface in both solvers."""
    runs = {}
    for solver in ("fast", "reference"):
        cfg = config_from_dict({"guideway": {"model": model},
                                "control": {"Kp": 2e4, "Kd": 4e4},
                                "simulation": {"duration": 2.0, "solver": solver, "time_step": 1e-4}})
        runs[solver] = run_simulation(cfg)
    f, r = runs["fast"], runs["reference"]
    assert f.fit is not None and f.fit.exact and f.attributes()["guideway_model"] == model
    assert np.abs(f.gap - r.gap).max() < 2e-3 * np.ptp(r.gap)
    if model == "rigid":
        assert np.all(f.trajectory.w0 == 0) and np.all(r.trajectory.w0 == 0)
    else:
        assert np.ptp(f.trajectory.w0) > 0


def test_other_interfaces_are_refused() -> None:
    cfg = config_from_dict({"suspension": {"kind": "spring"}})
    with pytest.raises(SimulationError, match="electromagnet"):
        run_simulation(cfg)


def test_initial_offsets_are_applied_in_both_solvers() -> None:
    model = build_model(config())
    ss = model.steady_state(1.3)
    for solver in ("fast", "reference"):
        run = run_simulation(config(duration=0.05, gap_offset=2e-3, velocity_offset=0.05,
                                    current_offset=1.5, solver=solver))
        tr = run.trajectory
        assert tr.gap[0] == pytest.approx(GAP + 2e-3)
        assert tr.u[0] == pytest.approx(ss.u_ss - 2e-3) and tr.w0[0] == pytest.approx(ss.w0_ss)
        assert tr.gap_rate[0] == pytest.approx(-0.05)  # the vehicle moves up, the beam is at rest
        assert tr.current[0] == pytest.approx(ss.I_ss + 1.5)
        assert tr.force[0] == pytest.approx(0.05 * (ss.I_ss + 1.5) ** 2 / (GAP + 2e-3) ** 2)


def test_bad_initial_states_are_user_errors() -> None:
    with pytest.raises(SimulationError, match="closes the gap"):
        run_simulation(config(gap_offset=-0.02))
    with pytest.raises(UserError, match="reverse the current"):
        run_simulation(config(current_offset=-30.0))


def test_admissible_root_of_the_gap_cubic() -> None:
    """The reference scheme's gap: the largest real root of D^3 - alpha D^2 + eps (np.roots)."""
    rng = np.random.default_rng(11)
    for _ in range(200):
        alpha = rng.uniform(1e-4, 0.03)
        eps = rng.uniform(0, 4 * alpha**3 / 27) * rng.choice([1e-9, 1e-3, 0.5, 0.999])
        roots = np.roots([1.0, -alpha, 0.0, eps])
        real = roots[np.abs(roots.imag) < 1e-9 * alpha].real
        assert _admissible_gap(alpha, eps) == pytest.approx(real.max(), rel=1e-6)
    assert math.isnan(_admissible_gap(0.01, 1.01 * 4 * 0.01**3 / 27))  # snaps shut: no root
    assert math.isnan(_admissible_gap(-1e-4, 0.0))
    assert _admissible_gap(0.01, 0.0) == 0.01


# ----------------------------------------------------------------- outcome classification


def test_classify_synthetic_histories() -> None:
    t = np.linspace(0.0, 10.0, 20001)
    w = 2 * np.pi / 0.1
    lc = GAP - 4e-3 + 3e-3 * np.sin(w * t) ** 3 + 1e-3 * np.sin(w * t)  # non-sinusoidal cycle
    c = classify(t, lc, GAP)
    assert c.outcome == "limit_cycle"
    assert c.period == pytest.approx(0.1, rel=1e-4)
    assert c.amplitude == pytest.approx(4e-3, rel=1e-4)
    assert c.mean_gap == pytest.approx(GAP - 4e-3, rel=1e-3)
    assert classify(t, GAP + 1e-3 * np.exp(-0.3 * t) * np.sin(w * t), GAP).outcome == "decays"
    assert classify(t, GAP + 1e-6 * np.exp(0.3 * t) * np.sin(w * t), GAP).outcome == "grows"
    assert classify(t, GAP + 1e-3 * np.exp(-t), GAP).outcome == "decays"  # no oscillation
    assert classify(t, GAP + 0 * t, GAP).outcome == "decays"
    # a limit cycle whose mean is still drifting (the slow real mode) is still a limit cycle
    drift = lc - 3e-3 * np.exp(-0.7 * t)
    c = classify(t, drift, GAP)
    assert c.outcome == "limit_cycle" and c.amplitude == pytest.approx(4e-3, rel=2e-3)
    col = classify(t, lc, GAP, stop="collision")
    assert col.outcome == "collision" and math.isnan(col.amplitude)
    assert classify(t, lc, GAP, stop="lost").outcome == "grows"


# ----------------------------------------------------------------- results file


@pytest.mark.slow
def test_save_and_csv(published, tmp_path) -> None:
    run = published["fast"]
    cfg = config(duration=20.0, time_step=2e-4)
    path = run.save(tmp_path / "run.h5", cfg)
    with h5py.File(path, "r") as f:
        assert f.attrs["kind"] == "simulation" and "config" in f.attrs
        assert f.attrs["outcome"] == "limit_cycle"
        for key in ("amplitude", "period", "mean_gap", "fit_max_rel_error", "fit_band_max", "R",
                    "Kp", "Kd", "v_ratio", "solver"):
            assert key in f.attrs, key
        assert f.attrs["amplitude"] == pytest.approx(run.cycle.amplitude)
        units = {"time": "s", "gap": "m", "u": "m", "w0": "m", "current": "A", "voltage": "V",
                 "force": "N", "gap_rate": "m/s"}
        for name, unit in units.items():
            ds = f[name]
            assert ds.attrs["units"] == unit and ds.attrs["dims"] == "time"
            assert ds.shape == run.time.shape
        assert f["current_off"].attrs["dims"] == "interval,bound"
        assert np.array_equal(f["gap"][()], run.gap)
    assert not list(tmp_path.glob(".*tmp"))
    csv_path = run.to_csv(tmp_path / "run.csv")
    data = np.loadtxt(csv_path, delimiter=",", skiprows=1)
    header = csv_path.read_text().splitlines()[0]
    assert header.startswith("time (s),gap (m)")
    assert data.shape == (run.time.size, 8)
    assert np.allclose(data[:, 1], run.gap, rtol=1e-9)
    line = run.summary_line()
    assert "limit_cycle" in line and "R = 5 ohm" in line and "fit error" in line and "\n" not in line


# ----------------------------------------------------------------- robustness (issue 11 item 0)


def _assert_complete(run, duration: float) -> None:
    """A run that ended with an outcome: finite series, increasing time, to the end or a stop."""
    tr = run.trajectory
    assert run.outcome in OUTCOMES
    assert np.all(np.diff(tr.time) > 0)
    for name in ("gap", "gap_rate", "u", "w0", "current", "voltage", "force"):
        assert np.all(np.isfinite(getattr(tr, name))), name
    if tr.stop is None:
        assert tr.time[-1] == pytest.approx(duration)
    else:
        assert tr.time[-1] == tr.stop_time <= duration


@pytest.mark.slow
def test_issue11_case_runs_to_an_outcome() -> None:
    """[control] Kp = 30 kV/m, Kd = 15 kV s/m, [simulation] v_ratio = 0.5, duration = 30 s
    (default 1 mm offset) crashed in the fast solver: a segment between two current
    switches held no output sample, and solve_ivp returned its samples as plain lists."""
    cfg = config_from_dict({"control": {"Kp": "30 kV/m", "Kd": "15 kV*s/m"},
                            "simulation": {"v_ratio": 0.5, "duration": "30 s"}})
    run = run_simulation(cfg)
    _assert_complete(run, 30.0)
    assert len(run.trajectory.current_off) > 10  # the current really switches
    assert run.time.size == 30001  # every output sample, none twice


@pytest.mark.parametrize("solver", ["fast", "reference"])
def test_issue11_velocity_offset_collides(solver: str) -> None:
    cfg = config_from_dict({"control": {"Kp": "30 kV/m", "Kd": "15 kV*s/m"},
                            "simulation": {"v_ratio": 0.5, "duration": "30 s", "solver": solver,
                                           "velocity_offset": "100 m/s"}})
    run = run_simulation(cfg)
    _assert_complete(run, 30.0)
    # 100 m/s upward closes the 16 mm gap in about 0.16 ms: a collision at nearly that speed
    assert run.outcome == "collision"
    assert run.trajectory.stop_time == pytest.approx(0.016 / 100.0, rel=0.05)
    assert run.trajectory.impact_speed == pytest.approx(100.0, rel=0.01)


@pytest.mark.slow
def test_segments_without_output_samples_are_kept_exact() -> None:
    """Coarse output steps leave switching segments without samples: the samples that remain
    are those of the fine run at the same times (the integrator's steps do not depend on them)."""
    runs = {step: run_simulation(config(Kp=2e4, Kd=2e4, duration=3.0, gap_offset=3e-3,
                                        output_step=step)) for step in (1e-3, 0.02)}
    fine, coarse = runs[1e-3].trajectory, runs[0.02].trajectory
    assert len(coarse.current_off) == len(fine.current_off) > 5
    assert np.array_equal(coarse.current_off, fine.current_off)
    assert coarse.time.size == 151
    assert np.abs(coarse.gap - np.interp(coarse.time, fine.time, fine.gap)).max() < 1e-9


@pytest.fixture(scope="module")
def scan_model():
    return build_model(config())


SCAN_SPEEDS = (0.1, 0.7, 1.3, 2.0)
SCAN_GAINS = [(Kp, Kd) for Kp in (1e4, 3e4, 5e4) for Kd in (5e3, 3e4, 6e4)]


@pytest.mark.slow
@pytest.mark.parametrize("v_ratio", SCAN_SPEEDS)
def test_scan_every_run_ends_with_an_outcome(scan_model, v_ratio: float) -> None:
    """Speeds 0.1-2 c_cr x gains over the published window (Kp 10-50 kV/m, Kd 5-60 kV s/m),
    0.6 s from a 4 mm offset with 5 ms samples (switching segments without samples): both
    solvers end every run with an outcome, never an exception, and agree on most verdicts."""
    from hlstab.nonlinear.rational import state_space_guideway
    from hlstab.nonlinear.solvers.fast import automatic_band

    model, duration, step = scan_model, 0.6, 5e-3
    v = model.speed(v_ratio)
    widest = Plant.from_model(model, 5e4, 6e4, v_ratio)  # the band for the largest gains
    fit = state_space_guideway(model.guideway, v, automatic_band(model.guideway, v, widest), 1e-4)
    weights = kernel_weights(model.guideway, v, 2.5e-4, int(duration / 2.5e-4) + 3)
    init = InitialState(gap_offset=4e-3)
    agree = 0
    for Kp, Kd in SCAN_GAINS:
        plant = Plant.from_model(model, Kp, Kd, v_ratio)
        fast = simulate_fast(plant, fit.model, init, duration, FastOptions(output_step=step))
        ref = simulate_reference(plant, weights, init, duration, ReferenceOptions(output_step=step))
        outcomes = []
        for tr in (fast, ref):
            c = classify(tr.time, tr.gap, plant.gap, tr.stop)
            assert c.outcome in OUTCOMES
            assert np.all(np.isfinite(tr.gap)) and np.all(np.diff(tr.time) > 0)
            assert tr.time[-1] == (tr.stop_time if tr.stop else pytest.approx(duration))
            outcomes.append(c.outcome)
        agree += outcomes[0] == outcomes[1]
    assert agree >= len(SCAN_GAINS) - 1


@pytest.mark.parametrize("solver", ["fast", "reference"])
@pytest.mark.parametrize(("sim", "parameter", "words"), [
    ({"v_ratio": math.inf}, "v_ratio", "finite"),
    ({"gap_offset": 1.0}, "gap_offset", "lost"),
    ({"gap_offset": 0.01, "max_gap": 0.02}, "gap_offset", "max_gap = 0.02 m"),
])
def test_bad_cases_are_refused_naming_the_parameter(solver: str, sim: dict, parameter: str,
                                                    words: str) -> None:
    """v_ratio = inf (was a LinAlgError) and a start at or beyond the lost gap (was a
    'limit_cycle' with amplitude NaN) are ValueErrors naming the parameter and its section.
    The config's ranges refuse them first; the simulation refuses them too (values set past
    the config's validation)."""
    cfg = config(solver=solver, duration=0.5)
    cfg = cfg.model_copy(update={"simulation": cfg.simulation.model_copy(update=sim)})
    with pytest.raises(SimulationError, match=words) as exc:
        run_simulation(cfg)
    assert isinstance(exc.value, ValueError) and exc.value.parameter == parameter
    assert str(exc.value).startswith(f"[simulation] {parameter} = ")


def test_library_errors_name_the_parameter_without_config_wording(scan_model) -> None:
    from hlstab.nonlinear.solvers import SolverOptionError, solve

    plant = Plant.from_model(scan_model, 2e4, 2e4, 1.3)
    for method in ("fast", "reference"):
        with pytest.raises(SimulationError) as exc:
            solve(plant, RigidGuideway(), InitialState(gap_offset=1.0), 1.0, method=method)
        assert exc.value.parameter == "gap_offset" and str(exc.value).startswith("gap_offset = 1 m")
        with pytest.raises(SimulationError, match="duration"):
            solve(plant, RigidGuideway(), InitialState(), math.nan, method=method)
    with pytest.raises(SolverOptionError, match="'time_step' is not an option of the 'fast'"):
        solve(plant, RigidGuideway(), InitialState(), 1.0, method="fast", time_step=1e-4)
    with pytest.raises(SolverOptionError, match="method must be one of"):
        solve(plant, RigidGuideway(), InitialState(), 1.0, method="rk4")
    with pytest.raises(SimulationError, match="v_ratio"):
        Plant.from_model(scan_model, 2e4, 2e4, math.inf)
    with pytest.raises(SimulationError, match="Kp"):
        Plant.from_model(scan_model, math.nan, 2e4, 1.3)


def test_fast_solver_work_is_bounded() -> None:
    """atol = 1e-300 ran without end (the integrator's step underflows at t = 0); now the
    work budget ends it at once with an error naming atol.  An explicit small budget too."""
    import time

    cfg = config(duration=30.0)  # the config's range refuses atol = 1e-300; past it:
    cfg = cfg.model_copy(update={"simulation": cfg.simulation.model_copy(update={"atol": 1e-300})})
    start = time.perf_counter()
    with pytest.raises(SimulationError, match=r"^\[simulation\] atol = 1e-300") as exc:
        run_simulation(cfg)
    assert exc.value.parameter == "atol"
    assert time.perf_counter() - start < 30.0
    model = build_model(config())
    plant = Plant.from_model(model, 2e4, 2e4, 1.3)
    with pytest.raises(SimulationError, match="budget of 500 evaluations"):
        simulate_fast(plant, state_space_of_lumped(LumpedGuideway(m_g=3000.0, k_g=3e7, c_g=3e4)),
                      InitialState(gap_offset=1e-3), 5.0, FastOptions(max_evaluations=500))


def test_reference_work_is_bounded() -> None:
    model = build_model(config())
    plant = Plant.from_model(model, 2e4, 2e4, 1.3)
    from hlstab.nonlinear.solvers import solve

    with pytest.raises(SimulationError, match="time_step") as exc:
        solve(plant, RigidGuideway(), InitialState(), 1e6, method="reference", time_step=1e-5)
    assert exc.value.parameter == "time_step"


def test_classify_drift_without_a_cycle_is_not_a_limit_cycle() -> None:
    """A steady drift has equal spreads in the two end windows but no cycle: not a limit cycle."""
    t = np.linspace(0.0, 10.0, 10001)
    away = classify(t, GAP + 1e-3 * t, GAP)
    assert away.outcome == "grows" and math.isnan(away.amplitude)
    back = classify(t, GAP + 1e-3 * (10.5 - t), GAP)
    assert back.outcome == "decays"


# ----------------------------------------------------------------- determinism


def _misaligned(a: np.ndarray, offset: int) -> np.ndarray:
    buf = np.empty(a.size + 8)
    view = buf[offset : offset + a.size].reshape(a.shape)
    view[...] = a
    return view


def test_fast_equations_do_not_depend_on_memory_alignment() -> None:
    """rhs, Jacobian and gap of the fast system give the same bits for a state at any offset."""
    from hlstab.nonlinear.rational import fit_receptance

    model = build_model(config())
    fit = fit_receptance(model.guideway, model.speed(1.3), 2500.0, 1e-4)
    fs = FastSystem(Plant.from_model(model, 2e4, 2e4, 1.3), fit.model)
    y = np.random.default_rng(5).normal(0.0, 1e-4, fs.size)
    y[fs.iq] = 20.0
    for on in (True, False):
        ref = (fs.rhs(0.0, y, on), fs.jac(0.0, y, on), fs.gap(y), fs.gap_rate(y, on))
        for offset in range(1, 8):
            ya = _misaligned(y, offset)
            got = (fs.rhs(0.0, ya, on), fs.jac(0.0, ya, on), fs.gap(ya), fs.gap_rate(ya, on))
            for r, g in zip(ref, got, strict=True):
                assert np.array_equal(r, g)


@pytest.mark.slow
def test_fast_run_does_not_depend_on_blas_threads(tmp_path) -> None:
    """The same short run with OPENBLAS_NUM_THREADS = 1 and 2 stores the same bits."""
    import os
    import subprocess
    import sys

    code = ("import sys, numpy as np\n"
            "from hlstab.config.schema import config_from_dict\n"
            "from hlstab.runs.simulation import run_simulation\n"
            "r = run_simulation(config_from_dict({'control': {'Kp': 2e4, 'Kd': 2e4},"
            " 'simulation': {'duration': 1.5, 'gap_offset': 3e-3}}))\n"
            "np.save(sys.argv[1], np.vstack([r.time, r.gap, r.current, r.w0]))\n")
    out = {}
    for threads in ("1", "2"):
        env = {**os.environ, "OPENBLAS_NUM_THREADS": threads, "OMP_NUM_THREADS": threads}
        path = tmp_path / f"run{threads}.npy"
        subprocess.run([sys.executable, "-c", code, str(path)], check=True, env=env, timeout=300)
        out[threads] = np.load(path)
    assert np.array_equal(out["1"], out["2"])
