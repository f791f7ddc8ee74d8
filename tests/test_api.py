"""The Python API (hlstab.load_config, stability_map, eigenvalues, simulate, open_result) and
the result model: what a computation returns is what a file is read back into; round trips
through HDF5 are exact; the summary is the line the CLI prints; overrides take units;
errors are ValueErrors naming the parameter."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from h5digest import digests
from matplotlib.figure import Figure

import hlstab

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"sweep": {"v_ratio": [0.5, 1.3],
                   "Kp": {"start": "0 kV/m", "stop": "60 kV/m", "num": 9},
                   "Kd": {"start": "0 kV*s/m", "stop": "100 kV*s/m", "num": 7}}}


def _differences(a: dict[str, str], b: dict[str, str]) -> list[str]:
    return [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


@pytest.fixture(scope="module")
def small_map() -> hlstab.SweepResult:
    return hlstab.stability_map(hlstab.load_config(SMALL))


@pytest.fixture(scope="module")
def small_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same sweep written by the engine of `hlstab sweep`."""
    from hlstab.runs.sweep import run_sweep

    path = tmp_path_factory.mktemp("api") / "small.h5"
    return run_sweep(hlstab.load_config(SMALL), path, jobs=1, quiet=True)


# --------------------------------------------------------------------------- sweeps


def test_stability_map_in_memory_equals_the_sweep_file(small_map: hlstab.SweepResult,
                                                       small_file: Path, tmp_path: Path) -> None:
    """The in-memory sweep written with to_hdf5 is bit-identical to `hlstab sweep`'s file."""
    out = small_map.to_hdf5(tmp_path / "mem.h5")
    assert _differences(digests(small_file), digests(out)) == []


def test_sweep_round_trip_is_exact(small_file: Path, tmp_path: Path) -> None:
    res = hlstab.open_result(small_file)
    assert isinstance(res, hlstab.SweepResult) and res.complete
    again = hlstab.open_result(res.to_hdf5(tmp_path / "again.h5"))
    assert _differences(digests(small_file), digests(tmp_path / "again.h5")) == []
    np.testing.assert_array_equal(again.n_unstable, res.n_unstable)
    np.testing.assert_array_equal(again.eigenvalues, res.eigenvalues)
    assert again.attrs == res.attrs
    for i, b in res.boundaries.items():
        np.testing.assert_array_equal(again.boundaries[i].kp, b.kp)


def test_partial_reads_are_not_written(small_file: Path, tmp_path: Path) -> None:
    part = hlstab.SweepResult.from_hdf5(small_file, eigenvalues=False)
    assert not part.complete
    with pytest.raises(ValueError, match="read in part"):
        part.to_hdf5(tmp_path / "x.h5")
    assert not (tmp_path / "x.h5").exists()


def test_to_xarray_has_coordinates_and_units(small_map: hlstab.SweepResult) -> None:
    ds = hlstab.stability_map(hlstab.load_config(SMALL), v_ratio=[1.3]).to_xarray()
    assert ds["n_unstable"].dims == ("v_ratio", "kd", "kp")
    assert ds["v_ratio"].values.tolist() == [1.3]
    assert ds["kp"].attrs["units"] == "V/m" and ds["kd"].attrs["units"] == "V*s/m"
    assert ds["eigenvalues"].attrs["units"] == "1/s"
    assert all("units" in ds[name].attrs for name in ds.variables)
    np.testing.assert_array_equal(ds["kp"].values, np.linspace(0, 60e3, 9))
    full = small_map.to_xarray()
    np.testing.assert_array_equal(full["n_unstable"].sel(v_ratio=1.3).values,
                                  ds["n_unstable"].isel(v_ratio=0).values)


@pytest.mark.slow
def test_summary_is_what_the_cli_prints(small_map: hlstab.SweepResult, tmp_path: Path) -> None:
    cfg_path = tmp_path / "small.toml"
    cfg_path.write_text(hlstab.load_config(SMALL).to_toml())
    out = tmp_path / "cli.h5"
    run = subprocess.run([sys.executable, "-m", "hlstab", "sweep", str(cfg_path), "-o", str(out),
                          "-j", "1"], capture_output=True, text=True, check=True)
    line = run.stdout.strip()
    head, _, rest = line.partition(" in ")
    seconds = float(rest.split(" s;")[0])
    assert line == f"wrote {out}: {hlstab.open_result(out).summary(seconds)}"
    assert head == f"wrote {out}: {small_map.summary().split(';')[0]}"


def test_plot_of_a_computed_sweep(small_map: hlstab.SweepResult) -> None:
    fig = small_map.plot(speeds=[1.3])
    assert isinstance(fig, Figure)
    assert [a.get_label() for a in fig.axes if a.get_label().startswith("v_ratio=")] == [
        "v_ratio=1.3"]


def test_overrides_with_units_equal_si(small_map: hlstab.SweepResult) -> None:
    a = hlstab.stability_map(hlstab.load_config(SMALL), v_ratio=[1.3], R="5000 mohm",
                             Kp=["20 kV/m", "40 kV/m"], Kd=[20e3, 40e3])
    b = hlstab.stability_map(hlstab.load_config(SMALL), v_ratio=[1.3], R=5.0,
                             Kp=[20e3, 40e3], Kd=["20 kV*s/m", "40 kV*s/m"])
    np.testing.assert_array_equal(a.kp, [20e3, 40e3])
    np.testing.assert_array_equal(a.n_unstable, b.n_unstable)
    np.testing.assert_array_equal(a.eigenvalues, b.eigenvalues)


def test_eigenvalues_are_the_sweeps(small_map: hlstab.SweepResult) -> None:
    """hlstab.eigenvalues at a grid point equals the sweep's located eigenvalues there, and
    its vehicle modes are linear/eigenvalues.vehicle_eigenvalues (an independent call)."""
    from hlstab.linear.eigenvalues import sheet_residual, vehicle_eigenvalues
    from hlstab.model.bridge import build_model

    cfg = hlstab.load_config(SMALL)
    j, k = 3, 4
    ev = hlstab.eigenvalues(cfg, v_ratio=1.3, Kp=small_map.kp[k], Kd=f"{small_map.kd[j]} V*s/m")
    stored = small_map.eigenvalues[small_map.slice_index(v_ratio=1), j, k]
    np.testing.assert_allclose(ev, stored[np.isfinite(stored)], rtol=1e-9)
    char = build_model(cfg).characteristic(1.3)
    veh = vehicle_eigenvalues(char, small_map.kp[k], small_map.kd[j])
    np.testing.assert_allclose(ev[: veh.size], veh, rtol=1e-8)
    # a pole of the closed loop: chi(s) = 0 (docs/model.md section 5)
    assert np.all(sheet_residual(char, ev, small_map.kp[k], small_map.kd[j]) < 1e-8)


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: hlstab.stability_map(None, Kd="20 kV/m"), ("Kd", "V*s/m")),
        (lambda: hlstab.stability_map(None, v_ratio=[-1.0]), ("v_ratio", ">= 0")),
        (lambda: hlstab.stability_map(None, colour=3), ("colour", "not a parameter")),
        (lambda: hlstab.stability_map(None, v_ratio=[1.3], jobs=0), ("jobs",)),
        (lambda: hlstab.eigenvalues(None, v_ratio=[1.3], Kp=1.0, Kd=1.0), ("v_ratio", "one value")),
        (lambda: hlstab.simulate(None, Kp="3 m"), ("Kp", "V/m")),
        (lambda: hlstab.simulate(None, solver="rk4"), ("solver", "fast")),
        (lambda: hlstab.load_config({"magnet": {"R": "2 kg"}}), ("R", "ohm")),
        (lambda: hlstab.load_config(ROOT / "no-such.toml"), ("no-such.toml", "does not exist")),
    ],
)
def test_errors_are_value_errors_naming_the_parameter(call: object, words: tuple[str, ...]) -> None:
    with pytest.raises(ValueError) as info:
        call()  # type: ignore[operator]
    for word in words:
        assert word in str(info.value), (word, str(info.value))
    assert "--" not in str(info.value)


def test_import_hlstab_is_light() -> None:
    code = ("import sys, hlstab\n"
            "heavy = [m for m in ('matplotlib', 'h5py', 'scipy', 'pydantic', 'hlstab.api', "
            "'hlstab.model.bridge') if m in sys.modules]\n"
            "assert not heavy, heavy\n"
            "assert callable(hlstab.simulate) and 'stability_map' in dir(hlstab)\n"
            "assert hlstab.Config.__name__ == 'Config'\n")
    subprocess.run([sys.executable, "-c", code], check=True)


# --------------------------------------------------------------------------- simulations

LIMIT_CYCLE = ROOT / "configs" / "limit-cycle.toml"


@pytest.fixture(scope="module")
def short_run() -> hlstab.SimulationResult:
    return hlstab.simulate(hlstab.load_config(LIMIT_CYCLE), duration="1.5 s")


@pytest.mark.slow
def test_notebook_lines() -> None:
    """The two lines of the issue, as a new user types them in a notebook."""
    fig = hlstab.simulate(hlstab.load_config("configs/limit-cycle.toml")).plot()
    assert isinstance(fig, Figure)
    assert any(a.get_ylabel().startswith("air gap") for a in fig.axes)
    cfg = hlstab.load_config("configs/limit-cycle.toml")
    ds = hlstab.stability_map(cfg, v_ratio=[1.3], Kp={"start": 0, "stop": "60 kV/m", "num": 5},
                              Kd={"start": 0, "stop": "100 kV*s/m", "num": 5}).to_xarray()
    assert ds["n_unstable"].shape == (1, 5, 5) and ds["v_ratio"].attrs["units"] == "1"


@pytest.mark.slow
def test_simulation_round_trip_and_cli_file(short_run: hlstab.SimulationResult,
                                            tmp_path: Path) -> None:
    """to_hdf5 of the computed run equals the file of `hlstab simulate` (but for the wall
    time); reading it back and writing it again changes no bit."""
    cfg_path = tmp_path / "short.toml"
    cfg_path.write_text(hlstab.load_config(LIMIT_CYCLE).to_toml().replace(
        "duration = 20.0", "duration = 1.5"))
    cli = tmp_path / "cli.h5"
    run = subprocess.run([sys.executable, "-m", "hlstab", "simulate", str(cfg_path), "-o",
                          str(cli)], capture_output=True, text=True, check=True)
    mine = short_run.to_hdf5(tmp_path / "api.h5")
    # the API run records its override (duration = 1.5 s); the CLI ran a config file
    assert _differences(digests(cli), digests(mine)) == ["/@overrides"]
    with h5py.File(mine) as f:
        assert json.loads(f.attrs["overrides"]) == {"duration": "1.5 s"}
    back = hlstab.open_result(mine)
    assert isinstance(back, hlstab.SimulationResult)
    again = back.to_hdf5(tmp_path / "again.h5")
    assert _differences(digests(mine), digests(again)) == []
    np.testing.assert_array_equal(back.gap, short_run.gap)
    # the summary is the line the CLI prints (after "wrote FILE in T s; ")
    printed = run.stdout.strip().split(" s; ", 1)[1]
    assert printed == hlstab.open_result(cli).summary()
    assert short_run.summary() == printed + "; overrides duration = 1.5 s"


def test_simulation_xarray(short_run: hlstab.SimulationResult) -> None:
    ds = short_run.to_xarray()
    assert ds["gap"].dims == ("time",) and ds["gap"].attrs["units"] == "m"
    assert ds["time"].attrs["units"] == "s"
    np.testing.assert_array_equal(ds["current"].values, short_run.current)
    assert ds.attrs["outcome"] == short_run.outcome


@pytest.mark.slow
def test_simulation_overrides_with_units(short_run: hlstab.SimulationResult) -> None:
    a = hlstab.simulate(hlstab.load_config(LIMIT_CYCLE), v_ratio=1.3, Kd="20 kV*s/m",
                        duration=1.5)
    np.testing.assert_array_equal(a.gap, short_run.gap)
    b = hlstab.simulate(LIMIT_CYCLE, Kd="30 kV*s/m", duration="1.5 s")
    assert b.info["Kd"] == 30e3 and not np.array_equal(b.gap, short_run.gap)


def test_simulation_plot_rejects_sweep_options(short_run: hlstab.SimulationResult) -> None:
    with pytest.raises(ValueError, match="layout applies to gain-plane sweeps"):
        short_run.plot(layout="overlay")


def test_stability_map_refuses_an_undamped_beam_however_it_enters() -> None:
    """The one c_d > 0 rule (Config.check_sweep) also guards the Python API, including a beam
    that enters through a [sweep] guideway_model list."""
    from hlstab.errors import ConfigError

    for data in ({"guideway": {"c_d": 0.0}},
                 {"guideway": {"model": "lumped", "c_d": 0.0},
                  "sweep": {"guideway_model": ["beam", "lumped"]}}):
        cfg = hlstab.load_config(data)
        with pytest.raises(ConfigError, match="c_d > 0"):
            hlstab.stability_map(cfg, v_ratio=[0.5], Kp={"start": 1e4, "stop": 2e4, "num": 3},
                                 Kd={"start": 1e4, "stop": 2e4, "num": 3}, verdicts_only=True)
