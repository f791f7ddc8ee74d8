"""The batched integrator (hlstab.nonlinear.batch) against single runs of the fast solver.

Live single runs at random points of the published gain window, the early stop (never
changes an outcome), thread independence and the kernel's coefficients.  The 882-point
comparison with the stored single runs is in test_atlas_reference.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from hlstab.config.schema import Config
from hlstab.model.bridge import build_model
from hlstab.nonlinear.batch import (
    OUTCOME_CODES,
    BatchPoints,
    BatchSettings,
    GuidewayModes,
    cycle_figures,
    shared_band,
    simulate_batch,
    single_outcome,
)
from hlstab.nonlinear.batch_kernel import coefficients
from hlstab.nonlinear.early_stop import decay_allowed, linear_abscissa
from hlstab.nonlinear.plant import Plant
from hlstab.nonlinear.rational import state_space_guideway
from hlstab.runs.simulation import run_simulation


@pytest.fixture(scope="module")
def speed_13():  # type: ignore[no-untyped-def]
    model = build_model(Config())
    plant = Plant.from_model(model, 0.0, 0.0, 1.3)
    KP, KD = np.meshgrid(np.linspace(0, 6e4, 21), np.linspace(0, 1e5, 21), indexing="ij")
    band = shared_band(model.guideway, plant, KP, KD)
    fit = state_space_guideway(model.guideway, plant.v, band, 1e-4)
    return plant, fit.model


def _single(v_ratio: float, Kp: float, Kd: float, duration: float, offset: float = 1e-3):  # type: ignore[no-untyped-def]
    base = Config()
    cfg = base.model_copy(update={
        "simulation": base.simulation.model_copy(
            update={"v_ratio": v_ratio, "duration": duration, "gap_offset": offset}),
        "control": base.control.model_copy(update={"Kp": Kp, "Kd": Kd}),
    })
    return run_simulation(cfg, solver="fast")


def test_coefficients_limits() -> None:
    """ETDRK4 coefficients: RK4 weights as p h -> 0, exact exponentials, series = closed form."""
    h = 1e-3
    p = np.array([-1e-9 + 0j, -400.0 + 0j, -600.0 + 0j, -5.0 + 300j, -1e5 + 0j])
    a = np.ones(p.size, complex)
    cf, _ = coefficients(p, a, a * p, h)
    E = cf[0] + 1j * cf[1]
    np.testing.assert_allclose(E, np.exp(p * h), rtol=1e-14)
    f1, f2, f3 = cf[10] + 1j * cf[11], cf[12] + 1j * cf[13], cf[14] + 1j * cf[15]
    np.testing.assert_allclose([f1[0], f2[0], f3[0]], [h / 6] * 3, rtol=1e-8)
    # the two evaluations meet at |p h| = 0.5 (series below, closed form above): continuous
    np.testing.assert_allclose(f1[1], f1[2], rtol=0.3)
    z = p[2] * h
    closed = h * (-4 - z + np.exp(z) * (4 - 3 * z + z * z)) / z**3
    np.testing.assert_allclose(f1[2], closed, rtol=1e-12)
    # exact integration of a constant force: f1 + 4 f2 + f3 = (e^{ph} - 1)/p
    np.testing.assert_allclose(f1 + 4 * f2 + f3, np.expm1(p * h) / p, rtol=1e-9)


def test_single_outcome_names() -> None:
    assert single_outcome("grows", "lost") == "lost"
    assert single_outcome("grows", None) == "unsettled"
    assert single_outcome("collision", "collision") == "collision"
    assert single_outcome("limit_cycle", None) == "limit_cycle"


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_batch_matches_live_single_runs(speed_13, seed: int) -> None:  # type: ignore[no-untyped-def]
    """Random gain pairs (and offsets) of the published window: same outcome, figures within 1 %."""
    plant, ss = speed_13
    rng = np.random.default_rng(seed)
    Kp = rng.uniform(1e4, 6e4, 2)
    Kd = rng.uniform(0.0, 1e5, 2)
    offset = rng.uniform(0.5e-3, 2e-3, 2)
    res = simulate_batch(plant, ss, BatchPoints(Kp, Kd, offset, 0.0), BatchSettings(duration=8.0))
    for i in range(2):
        single = _single(1.3, float(Kp[i]), float(Kd[i]), 8.0, float(offset[i]))
        want = single_outcome(single.cycle.outcome, single.trajectory.stop)
        assert res.outcome_names[i] == want, (Kp[i], Kd[i], offset[i])
        tr = single.trajectory
        if want == "collision":
            assert res.collision_time[i] == pytest.approx(tr.stop_time, rel=1e-2)
        if want == "limit_cycle":
            assert res.amplitude[i] == pytest.approx(single.cycle.amplitude, rel=1e-2)
            assert res.period[i] == pytest.approx(single.cycle.period, rel=1e-2)


@pytest.mark.slow
def test_published_limit_cycle_and_collision(speed_13) -> None:  # type: ignore[no-untyped-def]
    """The published limit-cycle point (20 kV/m, 20 kV s/m) and a large-Kp collision, 30 s."""
    plant, ss = speed_13
    res = simulate_batch(plant, ss, BatchPoints(np.array([2e4, 5e4]), np.array([2e4, 1e4]), 1e-3, 0.0),
                         BatchSettings(duration=30.0))
    assert res.outcome_names == ["limit_cycle", "collision"]
    lc = _single(1.3, 2e4, 2e4, 30.0)
    assert res.amplitude[0] == pytest.approx(lc.cycle.amplitude, rel=1e-3)
    assert res.period[0] == pytest.approx(lc.cycle.period, rel=1e-3)
    assert res.mean_gap[0] == pytest.approx(lc.cycle.mean_gap, rel=1e-3)
    fig = cycle_figures(lc.trajectory.time, lc.trajectory.gap, lc.trajectory.force, "limit_cycle")
    assert res.min_gap[0] == pytest.approx(fig["min_gap"], rel=1e-2)
    assert res.max_force[0] == pytest.approx(fig["max_force"], rel=1e-2)
    # the published description: the force drops to zero during part of the cycle
    assert 0.0 < res.current_off_fraction[0] < 0.5
    assert res.stop_time[0] < 30.0  # settled before the end: stopped early
    col = _single(1.3, 5e4, 1e4, 30.0)
    assert res.collision_time[1] == pytest.approx(col.trajectory.stop_time, rel=1e-3)
    assert res.impact_speed[1] == pytest.approx(col.trajectory.impact_speed, rel=1e-2)


def test_early_stop_never_changes_the_outcome(speed_13) -> None:  # type: ignore[no-untyped-def]
    """A 6 x 6 grid over the window, 30 s: early stop on and off give the same outcomes, the
    same cycles, the same collisions; stopped points stop before the end."""
    plant, ss = speed_13
    KP, KD = np.meshgrid(np.linspace(6e3, 6e4, 6), np.linspace(0, 1e5, 6), indexing="ij")
    args = (plant, ss, BatchPoints(KP.ravel(), KD.ravel(), 1e-3, 0.0))
    early = simulate_batch(*args, BatchSettings(duration=30.0, early_stop=True))
    full = simulate_batch(*args, BatchSettings(duration=30.0, early_stop=False))
    np.testing.assert_array_equal(early.outcome, full.outcome)
    lc = early.outcome == OUTCOME_CODES["limit_cycle"]
    np.testing.assert_allclose(early.amplitude[lc], full.amplitude[lc], rtol=2e-3)
    np.testing.assert_allclose(early.period[lc], full.period[lc], rtol=2e-3)
    np.testing.assert_array_equal(early.collision_time, full.collision_time)
    assert np.all(full.stop_time[~np.isnan(full.collision_time)] < 30.0)
    assert np.any(early.stop_time < full.stop_time)  # it did stop points early
    assert set(np.unique(early.outcome)) >= {OUTCOME_CODES["decays"], OUTCOME_CODES["collision"]}


#: 16 x 16 grids (Kp from, to; Kd from, to) at 1.3 c_cr: with the per-block rules of before,
#: ``block = 0.001 s`` called 1 (first grid) and 2 (second) linearly unstable points
#: ``decays`` (a limit cycle; a collision and an unsettled run), measured
EARLY_STOP_GRIDS = [
    pytest.param((2e3, 2e4, 1e3, 3e4), id="oval"),
    pytest.param((5e3, 6e4, 5e3, 4e4), id="cycle-band", marks=pytest.mark.slow),
    pytest.param((0.0, 6e4, 0.0, 1e5), id="window", marks=pytest.mark.slow),
]


@pytest.mark.parametrize("grid", EARLY_STOP_GRIDS)
def test_early_stop_is_the_same_at_every_block(speed_13, grid) -> None:  # type: ignore[no-untyped-def]
    """Early stop at blocks of 1 ms, the default 1 s and 7 s against the full run (no early
    stop) on grids that hold linearly unstable points next to the boundaries: the same
    outcome at every point; the blocks stop the same points at the same times (decisions are
    taken on 1 s windows, whatever the block) with the same figures (within 1e-9: an event's
    time is summed from the block's start, so its last bits depend on the block; 1e-12
    absolute for the relative settle change of a cycle)."""
    plant, ss = speed_13
    KP, KD = np.meshgrid(np.linspace(*grid[:2], 16), np.linspace(*grid[2:], 16), indexing="ij")
    args = (plant, ss, BatchPoints(KP.ravel(), KD.ravel(), 1e-3, 0.0))
    full = simulate_batch(*args, BatchSettings(duration=30.0, early_stop=False))
    sigma = linear_abscissa(plant, GuidewayModes.from_state_space(ss),
                            np.column_stack([KP.ravel(), KD.ravel()]))
    unstable = sigma > 0
    assert unstable.sum() >= 10 and (~unstable).sum() >= 10  # both sides of the boundaries
    runs = {block: simulate_batch(*args, BatchSettings(duration=30.0, block=block))
            for block in (1e-3, 1.0, 7.0)}
    for block, run in runs.items():
        bad = np.nonzero(run.outcome != full.outcome)[0]
        assert bad.size == 0, (block, [(KP.ravel()[i], KD.ravel()[i], full.outcome_names[i],
                                        run.outcome_names[i]) for i in bad])
        for name, val in run.figures.items():
            np.testing.assert_allclose(val, runs[1.0].figures[name], rtol=1e-9, atol=1e-12,
                                       err_msg=f"{name} at block {block}")
    assert np.any(runs[1.0].stop_time < 30.0)  # it does stop early
    # no linearly unstable point is stopped as decayed
    stopped_decay = (runs[1.0].stop_time < 30.0) & (runs[1.0].outcome == OUTCOME_CODES["decays"])
    assert not np.any(stopped_decay & unstable)


def test_linear_abscissa_is_the_linear_verdict(speed_13) -> None:  # type: ignore[no-untyped-def]
    """The spectral abscissa of the linearised integrated equations (state-space guideway)
    against the eigenvalues of the exact characteristic function (hlstab.linear), both sides
    of the boundaries and of Kp_min: within 1e-4 1/s (the fit's error is 1e-4; measured 1e-5)."""
    from hlstab.linear.counting import GainPlane
    from hlstab.linear.plane import evaluate_slice

    plant, ss = speed_13
    cfg = Config()
    kp, kd = np.linspace(2e3, 6e4, 7), np.linspace(0.0, 1e5, 6)
    KP, KD = np.meshgrid(kp, kd, indexing="ij")
    sigma = linear_abscissa(plant, GuidewayModes.from_state_space(ss),
                            np.column_stack([KP.ravel(), KD.ravel()])).reshape(KP.shape)
    res = evaluate_slice(build_model(cfg), 1.3, GainPlane(kp, kd), cfg.numerics.to_numerics(),
                         verdicts_only=False, previous=None)
    e = res.eigenvalues
    assert e is not None
    exact = np.where(np.isfinite(e), e.real, -np.inf).max(axis=-1).T  # (Kp, Kd)
    assert np.all(np.isfinite(exact)) and (exact > 0).any() and (exact < 0).any()
    np.testing.assert_allclose(sigma, exact, atol=1e-4, rtol=0)


def test_decay_allowed_needs_a_stable_margin() -> None:
    s = BatchSettings(duration=30.0, settle_tolerance=0.01)
    limit = np.log(0.98) / 3.0  # 0.1 duration apart, twice the tolerance
    got = decay_allowed(np.array([0.5, 0.0, -1e-4, limit * 0.99, limit * 1.01, -3.0, np.nan]), s)
    assert got.tolist() == [False, False, False, False, True, True, False]


def test_threads_do_not_change_bits(speed_13) -> None:  # type: ignore[no-untyped-def]
    plant, ss = speed_13
    Kp, Kd = np.array([2e4, 3e4, 5e4, 1.5e4]), np.array([2e4, 6e4, 1e4, 3e4])
    one = simulate_batch(plant, ss, BatchPoints(Kp, Kd, 1e-3, 0.0), BatchSettings(duration=3.0), threads=1)
    two = simulate_batch(plant, ss, BatchPoints(Kp, Kd, 1e-3, 0.0), BatchSettings(duration=3.0, max_points=3),
                         threads=2)
    np.testing.assert_array_equal(one.outcome, two.outcome)
    for name, val in one.figures.items():
        np.testing.assert_array_equal(val, two.figures[name], err_msg=name)
    np.testing.assert_array_equal(one.end.xi, two.end.xi)


def test_continuation_start_state(speed_13) -> None:  # type: ignore[no-untyped-def]
    """Starting from the end state of a run continues it: 4 s + 4 s ends where 8 s ends."""
    plant, ss = speed_13
    Kp, Kd = np.array([2e4]), np.array([2e4])
    whole = simulate_batch(plant, ss, BatchPoints(Kp, Kd, 1e-3, 0.0), BatchSettings(duration=8.0, early_stop=False))
    half = simulate_batch(plant, ss, BatchPoints(Kp, Kd, 1e-3, 0.0), BatchSettings(duration=4.0, early_stop=False))
    rest = simulate_batch(plant, ss, BatchPoints(Kp, Kd), start=half.end,
                          settings=BatchSettings(duration=4.0, early_stop=False))
    # not bit-equal (the steps restart at t = 0 and events split them differently), but close
    assert rest.end.z[0] == pytest.approx(whole.end.z[0], abs=2e-6)
    assert rest.end.vz[0] == pytest.approx(whole.end.vz[0], abs=2e-4)


def test_offset_closing_the_gap_is_refused(speed_13) -> None:  # type: ignore[no-untyped-def]
    plant, ss = speed_13
    with pytest.raises(ValueError, match="gap_offset"):
        simulate_batch(plant, ss, BatchPoints(np.array([2e4]), np.array([2e4]), -0.02))
