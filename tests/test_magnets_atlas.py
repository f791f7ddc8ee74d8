"""``hlstab atlas`` with several magnets (docs/magnets-simulation.md "Atlas with several
magnets"; docs/model.md sections 12 and 14).

References: every point of a small two-magnet atlas against ``hlstab simulate`` at the same
point (its own run through `hlstab.runs.simulation.run_simulation`: outcome, the magnet
that collided, the figures); the linear part against the certified count of
`hlstab.linear.magnets.magnet_array_gain_plane`; a run interrupted after its first piece and
resumed against the uninterrupted file (bit for bit), ``--jobs 2`` likewise; the budget's
refusal of a grid of hours before any work; the reader's refusals of a tampered magnet
dataset.  A rigid body with its magnets at -8 m and 4 m carries unequal forces, so the
magnets have different ``Kp_min,n`` and between them one magnet (the one nearer the centre
of mass) is statically unstable and collides: the atlas must name it.

Small grids on the lumped guideway (exact state space: no fit to wait for) and short runs;
one beam case checks the shared matrix fit (kept as a driver part) against the simulation's
own fit at the same band.
"""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest
from clihelp import cli_user_error

import hlstab
from hlstab.config import load_config
from hlstab.config.schema import config_from_dict
from hlstab.nonlinear.batch import single_outcome
from hlstab.nonlinear.outcomes import FIGURES, OUTCOME_CODES
from hlstab.results.atlas import AtlasResult
from hlstab.runs.atlas import plan_atlas, run_atlas
from hlstab.runs.simulation import run_simulation

RIGID = """
[guideway]
model = "lumped"

[vehicle]
magnets = ["-8 m", "4 m"]
body = "rigid"
J = "91800 kg*m^2"

[simulation]
v_ratio = 0.5
duration = "0.5 s"
"""

ATLAS = RIGID + """
[atlas]
v_ratio = 0.5
Kp = [3000.0, 6000.0, 40000.0]
Kd = [1000.0, 30000.0]
gap_offset = ["-2 mm", "2 mm"]
duration = "0.5 s"
"""


def loads(text: str):
    return config_from_dict(tomllib.loads(text))


def _files(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[...])
                     if isinstance(obj, h5py.Dataset) else None)
        out.update({f"@{k}": np.asarray(v) for k, v in f.attrs.items() if k != "created"})
    return out


def assert_same_bits(a: Path, b: Path) -> None:
    da, db = _files(a), _files(b)
    assert da.keys() == db.keys()
    for key in da:
        nan = da[key].dtype.kind in "fc"
        assert np.array_equal(da[key], db[key], equal_nan=nan), key


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("pair")
    cfg = d / "pair.toml"
    cfg.write_text(ATLAS, encoding="utf-8")
    out = run_atlas(load_config(cfg), d / "pair.h5", jobs=1)
    return cfg, out


def test_every_point_says_what_hlstab_simulate_says(pair: tuple[Path, Path]) -> None:
    cfg, out = pair
    res = AtlasResult.from_hdf5(out)
    assert res.n_magnets == 2 and list(res.magnet_positions) == [-8.0, 4.0]
    assert res.attrs["body"] == "rigid"
    assert not res.attrs["early_stop"] and np.isnan(res.attrs["time_step"]) and res.attrs["rtol"] > 0
    assert res.magnet is not None and res.failed is not None and not res.failed.any()
    kp, kd, g0 = res.axes["kp"], res.axes["kd"], res.axes["gap_offset"]
    seen = set()
    for a, gap in enumerate(g0):
        for b, d in enumerate(kd):
            for c, p in enumerate(kp):
                text = RIGID + f"\n[control]\nKp = {p}\nKd = {d}\n"
                sim_cfg = loads(text.replace('duration = "0.5 s"',
                                                   f'duration = "0.5 s"\ngap_offset = {gap}'))
                sim = run_simulation(sim_cfg)
                traj = sim.trajectory
                name = single_outcome(sim.cycle.outcome, traj.stop)
                at = (0, a, 0, b, c)
                assert res.outcome[at] == OUTCOME_CODES[name], (gap, d, p)
                event = -1 if traj.stop_magnet is None else int(traj.stop_magnet)
                assert res.magnet[at] == event, (gap, d, p)
                assert res.figures["stop_time"][at] == pytest.approx(float(traj.time[-1]), rel=1e-12)
                k = int(sim.info["verdict_magnet"])
                if name == "collision":
                    assert res.figures["collision_time"][at] == pytest.approx(traj.stop_time, rel=1e-12)
                    assert res.figures["impact_speed"][at] == pytest.approx(traj.impact_speed, rel=1e-12)
                elif name != "limit_cycle":
                    assert res.figures["min_gap"][at] == pytest.approx(traj.gap[:, k].min(), rel=1e-12)
                seen.add(name)
    # the grid holds a collision (named magnet 2, at 4 m: it carries the larger force), an
    # unstable point still growing and decays
    assert {"collision", "decays", "unsettled"} <= seen
    assert set(res.magnet[res.outcome == OUTCOME_CODES["collision"]].ravel()) == {1}


def test_the_linear_part_is_the_certified_count(pair: tuple[Path, Path]) -> None:
    from hlstab.linear.magnets import magnet_array_gain_plane
    from hlstab.model.bridge import build_model

    cfg, out = pair
    res = AtlasResult.from_hdf5(out)
    model = build_model(load_config(cfg), several_magnets=True)
    counts = magnet_array_gain_plane(model, model.layout, 0.5, res.axes["kp"], res.axes["kd"])
    assert np.array_equal(res.n_unstable[0], counts)
    steady = model.array_steady_state(0.5)
    assert res.kp_min[0] == pytest.approx(float(np.max(steady.Kp_min)), rel=1e-12)
    assert np.isnan(res.spectral_abscissa).all()  # not located with several magnets
    # the boundary: two curves (NaN row between), every finite sample with chi(i w) ~ 0 is
    # where the count changes: at least it starts at Kp_min of a magnet for w -> 0
    b = res.boundaries[0]
    assert b.shape[1] == 3 and np.isnan(b[:, 0]).sum() >= 1
    first = b[0, 0], b[np.nonzero(np.isnan(b[:, 0]))[0][0] + 1, 0]
    assert sorted(first) == pytest.approx(sorted(steady.Kp_min), rel=1e-3)


def test_the_boundary_carries_the_hopf_criticality_of_the_sweep(pair: tuple[Path, Path]) -> None:
    """The atlas keeps the N-magnet boundary's criticality and ``ell`` (it used to compute
    them and drop them): equal to the array Hopf code on the stored boundary rows."""
    from hlstab.linear.array_hopf import array_boundary_criticality
    from hlstab.model.bridge import build_model
    from hlstab.model.magnets import ArrayCharacteristic

    cfg, out = pair
    res = AtlasResult.from_hdf5(out)
    assert res.criticality[0] is not None and res.ell[0] is not None
    b = res.boundaries[0]
    assert res.criticality[0].shape == (b.shape[0],)
    model = build_model(load_config(cfg), several_magnets=True)
    char = ArrayCharacteristic(model.magnet_array(), model.array_steady_state(0.5))
    ell, crit, _ = array_boundary_criticality(char.array, char.v, b)
    assert np.array_equal(res.criticality[0], crit)
    fin = np.isfinite(ell)
    assert fin.any() and np.array_equal(fin, np.isfinite(res.ell[0]))
    assert np.allclose(res.ell[0][fin], ell[fin], rtol=1e-12)


def test_jobs_2_gives_the_same_bits(pair: tuple[Path, Path], tmp_path: Path) -> None:
    cfg, out = pair
    two = run_atlas(load_config(cfg), tmp_path / "two.h5", jobs=2)
    assert_same_bits(out, two)


def test_a_resumed_run_gives_the_same_bits(pair: tuple[Path, Path], tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    import hlstab.nonlinear.batch_array as ba

    cfg, out = pair
    config = load_config(cfg)
    target = tmp_path / "r.h5"
    real = ba.simulate_array_batch
    calls = []

    def once(*args, **kwargs):  # the second piece is interrupted
        calls.append(1)
        if len(calls) > 1:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(ba, "simulate_array_batch", once)
    with pytest.raises(KeyboardInterrupt):
        run_atlas(config, target, jobs=1)
    monkeypatch.setattr(ba, "simulate_array_batch", real)
    parts = tmp_path / "r.h5.parts"
    assert not target.exists() and len(list(parts.glob("part-*.npz"))) >= 2
    run_atlas(config, target, jobs=1, resume=True)
    assert not parts.exists()
    assert_same_bits(out, target)


def test_a_grid_of_hours_is_refused_in_one_line_before_any_work(tmp_path: Path) -> None:
    cfg = tmp_path / "big.toml"
    cfg.write_text(RIGID + """
[atlas]
Kp = {start = "5 kV/m", stop = "60 kV/m", num = 61}
Kd = {start = "5 kV*s/m", stop = "100 kV*s/m", num = 61}
duration = "30 s"
""", encoding="utf-8")
    cli_user_error("atlas", (cfg, "-o", tmp_path / "big.h5", "--jobs", "2"), "[atlas] Kp, Kd, duration",
                   "with 2 magnets", "would take up to about")
    assert not (tmp_path / "big.h5").exists() and not (tmp_path / "big.h5.parts").exists()


def test_settings_of_the_batched_integrator_are_refused_for_several_magnets(tmp_path: Path) -> None:
    cfg = tmp_path / "s.toml"
    cfg.write_text(ATLAS + "steps_per_output = 4\n", encoding="utf-8")
    cli_user_error("atlas", (cfg, "-o", tmp_path / "s.h5"), "[atlas] steps_per_output",
                   "rtol and atol")
    assert not (tmp_path / "s.h5").exists()


def test_one_magnet_files_have_no_magnet_datasets(tmp_path: Path) -> None:
    cfg = tmp_path / "one.toml"
    cfg.write_text('[guideway]\nmodel = "lumped"\n[atlas]\nv_ratio = 0.5\nKp = [20000.0]\n'
                   'Kd = [20000.0]\nduration = "0.2 s"\n', encoding="utf-8")
    config = load_config(cfg)
    assert plan_atlas(config).n_magnets == 1 and plan_atlas(config).piece == 256
    out = run_atlas(config, tmp_path / "one.h5")
    with h5py.File(out, "r") as f:
        assert "magnet" not in f["atlas"] and "failed" not in f["atlas"]
        assert "n_magnets" not in f.attrs and "body" not in f.attrs
    res = AtlasResult.from_hdf5(out)
    assert res.magnet is None and res.n_magnets == 1


@pytest.mark.parametrize(("case", "words"), [
    ("magnet_range", "outside -1..1"),
    ("magnet_without_event", "exactly where a run collided"),
    ("failed_decays", "not 'unsettled'"),
    ("positions", "magnet_positions"),
    ("no_layout", "without the attribute 'n_magnets'"),
])
def test_the_reader_checks_the_magnets(pair: tuple[Path, Path], tmp_path: Path, case: str,
                                       words: str) -> None:
    _, out = pair
    bad = tmp_path / "bad.h5"
    shutil.copy(out, bad)
    with h5py.File(bad, "r+") as f:
        m, o = f["atlas/magnet"], f["atlas/outcome"][...]
        if case == "magnet_range":
            m[(0,) * m.ndim] = 2
        elif case == "magnet_without_event":
            m[np.unravel_index(int(np.argmax(o.ravel() == OUTCOME_CODES["decays"])), o.shape)] = 0
        elif case == "failed_decays":
            f["atlas/failed"][np.unravel_index(int(np.argmax(o.ravel() == OUTCOME_CODES["decays"])),
                                               o.shape)] = 1
        elif case == "positions":
            f.attrs["magnet_positions"] = np.array([1.0, 2.0, 3.0])
        else:
            del f.attrs["n_magnets"]
    with pytest.raises(hlstab.errors.UserError, match="not a valid atlas file") as exc:
        AtlasResult.from_hdf5(bad)
    assert words in str(exc.value)


def test_summary_xarray_and_chart_name_the_magnets(pair: tuple[Path, Path], tmp_path: Path) -> None:
    _, out = pair
    res = AtlasResult.from_hdf5(out)
    assert "2 magnets (rigid) at -8, 4 m" in res.summary()
    ds = res.to_xarray()
    assert ds["magnet"].shape == res.outcome.shape and int(ds.attrs["n_magnets"]) == 2
    fig = res.plot(tmp_path / "chart.png")
    text = " ".join(t.get_text() for ax in fig.axes for t in [ax.title, *ax.texts])
    assert "2 magnets" in text
    assert (tmp_path / "chart.png").stat().st_size > 0
    assert {name for name, _, _ in FIGURES} <= set(ds.data_vars)


def test_the_beam_fit_is_shared_and_kept(tmp_path: Path) -> None:
    """On the beam at 1.3 c_cr, two modules 12.5 m apart: the slice's matrix fit (a driver
    part, rebuilt from its realisation) gives the simulation's own run at the same band, to
    rounding: the front magnet (2, at 6.25 m) collides at the same time."""
    base = """
[vehicle]
magnets = ["-6.25 m", "6.25 m"]

[simulation]
v_ratio = 1.3
duration = "1.4 s"
gap_offset = "1 mm"
fit_band = "3000 rad/s"
"""
    cfg = loads(base + "\n[atlas]\nv_ratio = 1.3\nKp = [30000.0]\nKd = [5000.0]\n")
    res = AtlasResult.from_hdf5(run_atlas(cfg, tmp_path / "beam.h5"))
    sim = run_simulation(loads(base + '\n[control]\nKp = "30 kV/m"\nKd = "5 kV*s/m"\n'))
    assert res.fits["fit_states"][0] == sim.fit.n_states
    assert res.fits["fit_max_rel_error"][0] == pytest.approx(sim.fit.max_rel_error, rel=1e-9)
    assert sim.trajectory.stop == "collision" and sim.trajectory.stop_magnet == 1
    assert res.outcome.ravel()[0] == OUTCOME_CODES["collision"]
    assert res.magnet is not None and res.magnet.ravel()[0] == 1
    assert res.figures["collision_time"].ravel()[0] == pytest.approx(sim.trajectory.stop_time, rel=1e-9)


def test_a_duration_whose_last_sample_rounds_past_it_runs() -> None:
    """1.4 s at 1 ms: 1400 x 1e-3 = 1.4000000000000001 > 1.4 made the fast solvers' output
    times leave their span (scipy refused them); one magnet and two."""
    from hlstab.nonlinear.plant import output_times

    t = output_times(1.4, 1e-3)
    assert t.size == 1401 and t[-1] == 1.4 and np.all(np.diff(t) > 0)
    assert np.array_equal(output_times(2.0, 1e-3), 1e-3 * np.arange(2001))  # unchanged
    for layout in ("", '[vehicle]\nmagnets = ["-6 m", "6 m"]\n'):
        res = run_simulation(loads(layout + '[guideway]\nmodel = "lumped"\n[simulation]\n'
                                   'duration = "1.4 s"\ngap_offset = "1 mm"\n'))
        assert res.trajectory.time[-1] == 1.4


@pytest.mark.slow
def test_a_dask_cluster_gives_the_same_bits(pair: tuple[Path, Path], tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    cfg, out = pair
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        d = run_atlas(load_config(cfg), tmp_path / "d.h5", backend="dask",
                      scheduler=cluster.scheduler_address)
    assert_same_bits(out, d)


def test_a_failed_integration_is_reported_not_guessed(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """A point whose solver fails (here: made to fail at Kp = 40 kV/m) is ``failed`` with the
    outcome ``unsettled`` and NaN figures; the other points are what they were."""
    import hlstab.nonlinear.solvers.array_fast as af
    from hlstab.nonlinear.plant import SimulationError

    real = af.simulate_array_fast

    def failing(plant, *args, **kwargs):
        if plant.Kp == 40000.0:
            raise SimulationError("the integrator stalled", parameter="atol")
        return real(plant, *args, **kwargs)

    monkeypatch.setattr(af, "simulate_array_fast", failing)
    cfg = loads(RIGID + '\n[atlas]\nv_ratio = 0.5\nKp = [6000.0, 40000.0]\nKd = [30000.0]\n'
                'duration = "0.3 s"\n')
    res = AtlasResult.from_hdf5(run_atlas(cfg, tmp_path / "f.h5"))
    assert res.failed is not None and res.failed.ravel().tolist() == [0, 1]
    assert res.outcome.ravel()[1] == OUTCOME_CODES["unsettled"]
    assert np.isnan(res.figures["stop_time"].ravel()[1]) and np.isfinite(res.figures["stop_time"].ravel()[0])
    assert "1 run failed (unsettled)" in res.summary()
