"""Critical disturbances (docs/model.md section 13): the search against direct runs of the
batched integrator, the issue's atlas measurements, the trend at sub- and super-critical
Hopf boundaries (criticality from the normal form, section 11), the file, the CLI, resume
and ``--jobs``.

The references are independent of the search: every reported value is checked by running
`simulate_batch` itself at 0.97 and 1.03 of it; the bracket figures come from single
`hlstab atlas` runs at fixed offsets (issue 21's table)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from clihelp import assert_user_error, cli_invoke, cli_process

from hlstab.config.schema import config_from_dict
from hlstab.nonlinear.basin import NOT_COMPUTED, critical_offsets, scan_ladder
from hlstab.nonlinear.batch import OUTCOME_CODES, BatchPoints, BatchSettings, simulate_batch

DECAYS = OUTCOME_CODES["decays"]
GAP = 0.015  # the published nominal gap (m)


def _system(v_ratio: float, kp: np.ndarray, kd: np.ndarray) -> tuple[Any, Any, np.ndarray]:
    """The plant, the guideway fit of the speed (as `hlstab basin` fits it) and the linear
    verdict of every point (``n_unstable``) at ``v_ratio`` over the grid ``kd x kp``."""
    from hlstab.nonlinear.plant import Plant
    from hlstab.nonlinear.rational import StateSpaceGuideway
    from hlstab.runs.basin import plan_basin, prepare_slices

    cfg = config_from_dict({"basin": {"v_ratio": [v_ratio], "Kp": list(kp), "Kd": list(kd)}})
    plan = plan_basin(cfg)
    prep = prepare_slices(cfg, plan)[0]
    from hlstab.model.bridge import build_model

    plant = Plant.from_model(build_model(cfg), 0.0, 0.0, v_ratio, None)
    return plant, StateSpaceGuideway.from_poles(prep.poles, prep.residues), prep.linear["n_unstable"]


def _outcomes(system: tuple[Any, Any], kp: np.ndarray, kd: np.ndarray, offset: np.ndarray) -> np.ndarray:
    res = simulate_batch(system[0], system[1], BatchPoints(kp, kd, offset, 0.0), BatchSettings(),
                         threads=1)
    return res.outcome


@pytest.fixture(scope="module")
def published() -> dict[str, Any]:
    """Critical offsets at the issue's points: Kp = 20 kV/m, 1.3 c_cr (Kd 36.6, 38, 40, 60
    kV s/m; the sub-critical side) and 0.5 c_cr (Kd 15.2, 25; super-critical)."""
    out: dict[str, Any] = {}
    for v, kds in ((1.3, [36.6e3, 38e3, 40e3, 60e3]), (0.5, [15.2e3, 25e3])):
        kd = np.array(kds)
        kp = np.full(kd.size, 20e3)
        plant, gw, n_unstable = _system(v, np.array([20e3]), kd)
        assert np.all(n_unstable == 0), "every point of the issue's table is linearly stable"
        ladder = scan_ladder(0.9 * GAP, 6)
        res = {name: critical_offsets((plant, gw), (kp, kd), sign, (ladder, 2e-5))
               for name, sign in (("closing", -1.0), ("opening", 1.0))}
        out[v] = {"system": (plant, gw), "kp": kp, "kd": kd, **res}
    return out


@pytest.mark.parametrize("v", [1.3, 0.5])
@pytest.mark.parametrize("name", ["closing", "opening"])
def test_direct_runs_return_below_and_fail_above(published: dict[str, Any], v: float, name: str) -> None:
    case = published[v]
    res = case[name]
    sign = -1.0 if name == "closing" else 1.0
    finite = np.isfinite(res.value)
    assert np.all((res.value > res.lower) & (res.value - res.lower <= 2e-5 + 1e-15)
                  | ~finite)
    kp, kd = case["kp"][finite], case["kd"][finite]
    if finite.any():
        below = _outcomes(case["system"], kp, kd, sign * 0.97 * res.value[finite])
        above = _outcomes(case["system"], kp, kd, sign * 1.03 * res.value[finite])
        assert np.all(below == DECAYS), (name, v, res.value)
        assert np.all(above != DECAYS), (name, v, res.value)
        # the stored outcome is that of the run from the value itself
        at = _outcomes(case["system"], kp, kd, sign * res.value[finite])
        np.testing.assert_array_equal(at, res.outcome[finite])
    if (~finite).any():  # beyond max_offset: the run from max_offset returns
        top = _outcomes(case["system"], case["kp"][~finite], case["kd"][~finite],
                        np.full((~finite).sum(), sign * 0.9 * GAP))
        assert np.all(top == DECAYS)
        assert np.all(res.outcome[~finite] == DECAYS)


def test_issue_table_brackets(published: dict[str, Any]) -> None:
    """Issue 21's atlas runs: at 1.3 c_cr closing by 2 mm decays and 3 mm collides at Kd =
    36.6; 3 decays, 5 collides at 38; 5 decays at 40; at 0.5 c_cr (Kd 15.2) 5 mm decays
    and 6 mm collides; opening by 5 mm decays everywhere."""
    c13, c05 = published[1.3]["closing"].value, published[0.5]["closing"].value
    assert 2e-3 < c13[0] <= 3e-3
    assert 3e-3 < c13[1] <= 5e-3
    assert c13[2] > 5e-3
    assert 5e-3 < c05[0] <= 6e-3
    for v in (1.3, 0.5):
        assert np.all(published[v]["opening"].value > 5e-3)


def test_subcritical_margin_collapses_supercritical_does_not() -> None:
    """Approaching the upper (sub-critical) boundary at 1.3 c_cr the critical closing offset
    falls towards zero; approaching the super-critical boundary at 0.5 c_cr it stays
    finite.  The criticality of each boundary comes from the normal form (``ell``)."""
    from hlstab.runs.basin import linear_slice, plan_basin

    found = {}
    for v, lo, hi in ((1.3, 33e3, 40e3), (0.5, 10e3, 17e3)):
        kd_fine = np.linspace(lo, hi, 141)
        cfg = config_from_dict({"basin": {"v_ratio": [v], "Kp": [20e3], "Kd": list(kd_fine)}})
        plan = plan_basin(cfg)
        lin = linear_slice(cfg, plan, 0)
        stable = lin["n_unstable"][:, 0] == 0
        # the boundary: the first stable Kd above an unstable one
        k = int(np.nonzero(stable[1:] & ~stable[:-1])[0][0]) + 1
        kd_b = kd_fine[k]
        # criticality of the boundary sample nearest (20 kV/m, kd_b)
        b, crit = lin["boundary"], lin["boundary_criticality"]
        near = int(np.nanargmin(np.hypot(b[:, 0] - 20e3, b[:, 1] - kd_b)))
        found[v] = (kd_b, int(crit[near]))
    assert found[1.3][1] == 1 and found[0.5][1] == -1  # sub-critical, super-critical
    values = {}
    for v in (1.3, 0.5):
        kd_b = found[v][0]
        kd = kd_b + np.array([0.0, 0.2e3, 0.5e3, 1e3, 3e3])
        kp = np.full(kd.size, 20e3)
        plant, gw, n_unstable = _system(v, np.array([20e3]), kd)
        assert np.all(n_unstable == 0)
        res = critical_offsets((plant, gw), (kp, kd), -1.0, (scan_ladder(0.9 * GAP, 6), 2e-5))
        values[v] = res.value
        if v == 0.5:
            # the super-critical boundary's first stable grid row lies within 50 V s/m of it,
            # inside the shift of the boundary that the guideway fit's error makes: there the
            # integrated model settles on a tiny cycle (or is still unsettled) from the
            # smallest offset, and the file says so by its outcome; it is left out here
            assert res.outcome[0] in (OUTCOME_CODES["limit_cycle"], OUTCOME_CODES["unsettled"])
            values[v] = res.value[1:]
    sub, sup = values[1.3], values[0.5]
    assert np.all(np.diff(sub) > 0), sub  # grows away from the sub-critical boundary
    assert sub[0] < 0.25 * sub[-1] and sub[0] < 1.5e-3, sub  # ~1.1 mm at 50 V s/m from it
    assert np.all(sup > 4e-3), sup  # a finite margin next to the super-critical boundary
    assert sup[0] > 2 * sub[1] and sup[0] > 0.8 * sup[-1]  # both 0.2 kV s/m from the boundary


def test_ladder_and_bad_arguments() -> None:
    np.testing.assert_allclose(scan_ladder(8.0, 4), [1.0, 2.0, 4.0, 8.0])
    with pytest.raises(ValueError):
        scan_ladder(0.0, 3)
    plant_gw = (None, None)
    with pytest.raises(ValueError, match="ladder"):
        critical_offsets(plant_gw, (np.ones(1), np.ones(1)), -1, (np.array([2.0, 1.0]), 0.1))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="tolerance"):
        critical_offsets(plant_gw, (np.ones(1), np.ones(1)), -1, (np.array([1.0]), 0.0))  # type: ignore[arg-type]


# --------------------------------------------------------------------------- files, CLI, resume

SMALL = """
[basin]
v_ratio = [1.3]
Kp = {{start = "10 kV/m", stop = "50 kV/m", num = {n}}}
Kd = {{start = "20 kV*s/m", stop = "80 kV*s/m", num = {m}}}
duration = "{duration} s"
tolerance = "0.2 mm"
"""


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def datasets(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[...]
        f.visititems(visit)
    return out


def assert_same_bits(a: Path, b: Path) -> None:
    da, db = datasets(a), datasets(b)
    assert da.keys() == db.keys()
    for name in da:
        np.testing.assert_array_equal(da[name], db[name], err_msg=name)


@pytest.fixture(scope="module")
def small_basin(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("basin")
    cfg = write(tmp / "b.toml", SMALL.format(n=4, m=5, duration=6))
    out = tmp / "b.h5"
    code, stdout, err = cli_invoke("basin", cfg, "-o", out, "--jobs", "1")
    assert code == 0, err
    assert "wrote" in stdout
    return out


def test_file_layout_and_reader(small_basin: Path) -> None:
    import xarray as xr

    import hlstab
    from hlstab.results.basin import BASIN_ARRAYS, BasinResult

    res = hlstab.open_result(small_basin)
    assert isinstance(res, BasinResult) and res.dims == ("v_ratio", "kd", "kp")
    ds = xr.open_dataset(small_basin, group="basin", engine="h5netcdf")
    for name, (units, _) in BASIN_ARRAYS.items():
        assert ds[name].dims == ("v_ratio", "kd", "kp") and ds[name].attrs["units"] == units
    unstable = res.n_unstable > 0
    assert unstable.any() and (~unstable).any()
    for d in ("closing", "opening"):
        crit, out = res.arrays[f"critical_{d}"], res.arrays[f"outcome_{d}"]
        assert np.all(crit[unstable] == 0) and np.all(out[unstable] == NOT_COMPUTED)
        stable = res.n_unstable == 0
        assert np.all(crit[stable] > 0) and np.all(out[stable] >= 0)
        fin = stable & np.isfinite(crit)
        assert np.all(res.arrays[f"returns_{d}"][fin] < crit[fin])
    with h5py.File(small_basin) as f:
        assert f.attrs["kind"] == "basin" and "[basin]" in f.attrs["config"]
        assert "criticality" in f["boundaries/0"]
        assert f["stability/spectral_abscissa"].shape == res.n_unstable.shape
    assert "basin 1 v_ratio x 5 kd x 4 kp" in res.summary()
    again = small_basin.with_name("again.h5")
    res.to_hdf5(again)
    assert_same_bits(again, small_basin)
    xr_ds = res.to_xarray()
    assert float(xr_ds["critical_closing"].sel(kp=10e3, kd=80e3, v_ratio=1.3)) > 0


def test_reader_refuses_other_files(tmp_path: Path, small_basin: Path) -> None:
    from hlstab.errors import UserError
    from hlstab.results.basin import BasinResult

    broken = tmp_path / "broken.h5"
    broken.write_bytes(small_basin.read_bytes())
    with h5py.File(broken, "a") as f:
        del f["basin/critical_opening"]
    with pytest.raises(UserError, match="missing basin/critical_opening"):
        BasinResult.from_hdf5(broken)
    with h5py.File(broken, "a") as f:
        f.attrs["kind"] = "atlas"
    with pytest.raises(UserError, match="not a basin file"):
        BasinResult.from_hdf5(broken)


def test_plot_draws_maps_and_lines(small_basin: Path, tmp_path: Path) -> None:
    from hlstab.results.basin import BasinResult

    code, stdout, err = cli_invoke("plot", small_basin, "-o", tmp_path / "m.png")
    assert code == 0 and (tmp_path / "m.png").stat().st_size > 10_000, err
    code, stdout, err = cli_invoke("plot", small_basin, "-o", tmp_path / "l.png", "--axes", "kd",
                                   "--at", "kp=30e3")
    assert code == 0 and (tmp_path / "l.png").stat().st_size > 5_000, err
    code, _, err = cli_invoke("plot", small_basin, "--axes", "gap")
    assert code == 2 and "--axes" in err
    res = BasinResult.from_hdf5(small_basin)
    fig = res.plot(fold=np.array([[10e3, 40e3], [50e3, 45e3]]))
    assert any(line.get_label() == "fold of cycles" for ax in fig.axes for line in ax.get_lines())


def test_jobs_2_is_bit_identical(small_basin: Path, tmp_path: Path) -> None:
    cfg = write(tmp_path / "b.toml", SMALL.format(n=4, m=5, duration=6))
    out = tmp_path / "j2.h5"
    res = cli_process("basin", cfg, "-o", out, "--jobs", "2", "--quiet", timeout=600)
    assert res.returncode == 0, res.stderr
    assert_same_bits(out, small_basin)


def test_python_api(small_basin: Path) -> None:
    import hlstab

    res = hlstab.basin(None, v_ratio=[1.3], Kp={"start": "10 kV/m", "stop": "50 kV/m", "num": 4},
                       Kd={"start": "20 kV*s/m", "stop": "80 kV*s/m", "num": 5}, duration="6 s",
                       tolerance="0.2 mm")
    for name, arr in datasets(small_basin).items():
        if name.startswith("basin/critical") or name.startswith("basin/outcome"):
            np.testing.assert_array_equal(res.arrays[name.split("/")[1]], arr)
    with pytest.raises(ValueError, match="tolerance"):
        hlstab.basin(None, tolerance="-1 mm")


def _wait_for_parts(parts: Path, n: int, proc: subprocess.Popen[bytes]) -> None:
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if len(list(parts.glob("part-*.npz"))) >= n:
            return
        if proc.poll() is not None:
            raise AssertionError("the basin finished before it could be killed")
        time.sleep(0.02)
    proc.kill()
    raise AssertionError("no parts appeared")


@pytest.mark.slow
def test_resume_after_sigkill_is_bit_identical(tmp_path: Path) -> None:
    # 21 x 21 points, about 300 stable: 3 parts of 128
    cfg = write(tmp_path / "b.toml", SMALL.format(n=21, m=21, duration=4))
    out = tmp_path / "r.h5"
    proc = subprocess.Popen([sys.executable, "-m", "hlstab", "basin", str(cfg), "-o", str(out),
                             "--jobs", "1", "--quiet"])
    _wait_for_parts(out.with_name(out.name + ".parts"), 1, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    res = cli_process("basin", cfg, "-o", out, "--resume", "--jobs", "2", "--quiet", timeout=900)
    assert res.returncode == 0, res.stderr
    assert not (tmp_path / "r.h5.parts").exists()
    fresh = tmp_path / "fresh.h5"
    assert cli_process("basin", cfg, "-o", fresh, "--jobs", "1", "--quiet",
                       timeout=900).returncode == 0
    assert_same_bits(out, fresh)


@pytest.mark.parametrize(("basin", "words"), [
    ("Kp = []", ("[basin] Kp", "empty grid")),
    ('gap_offset = "1 mm"', ("[basin]", "gap_offset", "not a [basin] key")),
    ('max_offset = "20 mm"', ("[basin] max_offset", "closes the gap")),
    ('tolerance = "-1 mm"', ("[basin] tolerance",)),
    ('tolerance = "14 mm"', ("[basin] tolerance", "below max_offset")),
    ("scan_steps = 0", ("[basin] scan_steps",)),
    ('colour = "red"', ("[basin]", "unknown key")),
    ('Kp = {start = 0, stop = 6e4, num = 201}\nKd = {start = 0, stop = 1e5, num = 201}\n'
     'duration = "3000 s"', ("[basin]", "core-hours")),
])
def test_bad_inputs_one_line_exit_2(tmp_path: Path, basin: str, words: tuple[str, ...]) -> None:
    cfg = write(tmp_path / "bad.toml", f"[basin]\n{basin}\n")
    out = tmp_path / "x.h5"
    out.write_bytes(b"keep")
    code, stdout, err = cli_invoke("basin", cfg, "-o", out)
    assert_user_error(code, stdout, err, "bad.toml", *words)
    assert out.read_bytes() == b"keep"


def test_line_chart_against_speed() -> None:
    import hlstab

    res = hlstab.basin(None, v_ratio=[0.5, 1.3], Kp=[20e3], Kd=[40e3], duration="5 s",
                       tolerance="0.5 mm")
    assert res.dims == ("v_ratio", "kd", "kp") and res.n_unstable.shape == (2, 1, 1)
    fig = res.plot()
    ax = fig.axes[0]
    assert ax.get_xlabel() == "v / c_cr"
    closing = next(line for line in ax.get_lines() if line.get_label() == "critical closing")
    np.testing.assert_allclose(closing.get_xdata(), [0.5, 1.3])
    np.testing.assert_allclose(closing.get_ydata(), res.critical_closing[:, 0, 0] * 1e3)
