"""`hlstab sweep`: HDF5 layout, provenance, parallel and resumable runs, bad input."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest
from clihelp import cli_process as hlstab  # the one CLI helper

from hlstab.config.schema import Config, config_from_dict
from hlstab.model.bridge import build_model
from hlstab.runs.sweep import run_sweep

HERE = Path(__file__).resolve().parent


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# chart_set: the whole published chart set, computed once per session (tests/conftest.py)


#: gains per axis of the interrupted sweeps: about 0.3 s a speed, slow enough to interrupt
SLOW = 129

SMALL = """
[sweep]
v_ratio = {{ start = 0.2, stop = 1.8, num = {n} }}
Kp = {{ start = "0 kV/m", stop = "60 kV/m", num = {m} }}
Kd = {{ start = "0 kV*s/m", stop = "100 kV*s/m", num = {m} }}
"""


# --------------------------------------------------------------------------- the published chart set


@pytest.mark.slow
def test_chart_set_counts_and_eigenvalues_agree_everywhere(chart_set: Path) -> None:
    """No grid point reports n_unstable > 0 without as many located eigenvalues in Re s > 0,
    nor the reverse, over the whole published chart set."""
    with h5py.File(chart_set) as f:
        n = f["stability/n_unstable"][...]
        eig = f["stability/eigenvalues"][...]
        sa = f["stability/spectral_abscissa"][...]
    assert n.shape == (20, 201, 201) and eig.shape[:3] == n.shape
    assert (n >= 0).all(), "the published grid has no marginal points"
    located = np.sum(np.isfinite(eig) & (eig.real > 0), axis=-1)
    assert np.array_equal(located, n)
    assert np.array_equal(sa > 0, n > 0)


@pytest.mark.slow
def test_chart_set_findings(chart_set: Path) -> None:
    """docs/model.md section 10 on the chart set itself."""
    with h5py.File(chart_set) as f:
        n = f["stability/n_unstable"][...]
        kp = f["grid/kp"][...]
        kd = f["grid/kd"][...]
        v = f["grid/v_ratio"][...]
        kp_min = f.attrs["Kp_min"]
    assert (n[:, :, kp < kp_min] >= 1).all()  # the vertical line Kp = Kp_min
    stable = (n == 0).sum(axis=(1, 2))
    below = v < 1.1
    # the stable domain grows with speed to a maximum near 0.8 c_cr, then shrinks slightly
    peak = v[below][np.argmax(stable[below])]
    assert 0.6 <= peak <= 1.0
    assert stable[below][0] < stable[below].max()
    i20, i40, i20d = np.argmin(abs(kp - 2e4)), np.argmin(abs(kd - 4e4)), np.argmin(abs(kd - 2e4))
    assert n[0, i40, i20] == 0  # stable at low speed
    assert n[np.argmin(abs(v - 1.3)), i20d, i20] == 2  # the limit-cycle case is linearly unstable


@pytest.mark.slow
def test_file_layout_units_dims_and_provenance(chart_set: Path) -> None:
    with h5py.File(chart_set) as f:
        assert f.attrs["kind"] == "sweep"
        for key in ("hlstab_version", "created", "config", "numpy_version", "scipy_version",
                    "h5py_version", "c_cr", "R", "Kp_min"):
            assert key in f.attrs
        assert f.attrs["created"].endswith("Z")
        cfg = config_from_dict(tomllib.loads(f.attrs["config"]))
        assert cfg == Config()
        assert f.attrs["c_cr"] == pytest.approx(build_model(cfg).critical_speed)
        units = {"grid/v_ratio": "1", "grid/kp": "V/m", "grid/kd": "V*s/m",
                 "stability/n_unstable": "1", "stability/spectral_abscissa": "1/s",
                 "stability/eigenvalues": "1/s"}
        for name, unit in units.items():
            assert f[name].attrs["units"] == unit
        assert f["stability/n_unstable"].attrs["dims"] == "v_ratio,kd,kp"
        assert f["stability/eigenvalues"].attrs["dims"] == "v_ratio,kd,kp,mode"
        assert f["stability/n_unstable"].dtype == np.int8
        assert f["stability/eigenvalues"].dtype == np.complex128
        assert f["grid/kp"] == f["stability/kp"]  # the same dataset (hard link)
        assert f["grid/kp"].is_scale
        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                assert "units" in obj.attrs and "dims" in obj.attrs, name
        f.visititems(visit)
        for i in range(20):
            g = f[f"boundaries/{i}"]
            assert g["kp"].shape == g["kd"].shape == g["omega"].shape
            assert g["kp"].attrs["units"] == "V/m" and g["omega"].attrs["units"] == "rad/s"
            assert g.attrs["v_ratio"] == pytest.approx(f["grid/v_ratio"][i])


@pytest.mark.slow
def test_xarray_opens_the_stability_group_with_coordinates(chart_set: Path) -> None:
    import xarray as xr
    ds = xr.open_dataset(chart_set, group="stability", engine="h5netcdf")
    try:
        assert ds["n_unstable"].dims == ("v_ratio", "kd", "kp")
        assert np.allclose(ds["kp"].values, np.linspace(0, 6e4, 201))
        assert np.allclose(ds["v_ratio"].values, np.linspace(0.1, 2.0, 20))
        point = ds["n_unstable"].sel(v_ratio=1.3, kp=2e4, kd=2e4, method="nearest")
        assert int(point) == 2
    finally:
        ds.close()


@pytest.mark.slow
def test_verdicts_only_matches_the_full_run(chart_set: Path, tmp_path: Path) -> None:
    out = tmp_path / "verdicts.h5"
    run_sweep(Config(), out, jobs=2, verdicts_only=True)
    with h5py.File(out) as f, h5py.File(chart_set) as g:
        assert bool(f.attrs["verdicts_only"]) and "eigenvalues" not in f["stability"]
        assert np.array_equal(f["stability/n_unstable"][...], g["stability/n_unstable"][...])
        for i in range(20):
            assert np.array_equal(f[f"boundaries/{i}/kp"][...], g[f"boundaries/{i}/kp"][...],
                                  equal_nan=True)


@pytest.mark.slow
def test_speed_sweep_at_one_gain_pair(tmp_path: Path) -> None:
    cfg = write(tmp_path / "speed.toml", """
[sweep]
v_ratio = { start = 0.05, stop = 2.0, num = 40 }
Kp = "20 kV/m"
Kd = "40 kV*s/m"
""")
    res = hlstab("sweep", str(cfg), "-o", str(tmp_path / "speed.h5"), "--jobs", "2", "--quiet")
    assert res.returncode == 0, res.stderr
    with h5py.File(tmp_path / "speed.h5") as f:
        n = f["stability/n_unstable"][:, 0, 0]
        v = f["grid/v_ratio"][...]
        eig = f["stability/eigenvalues"][:, 0, 0, :3]
    assert np.all(n[v < 1.25] == 0) and np.all(n[(v > 1.4) & (v < 1.6)] == 2) and n[-1] == 0
    assert np.isfinite(eig[:, 1]).all() and np.all(np.abs(eig[:, 1].imag) < 1e-9)


# --------------------------------------------------------------------------- resume and interrupts


def _wait_for_parts(parts: Path, count: int, proc: subprocess.Popen, limit: float = 120) -> None:
    start = time.monotonic()
    while time.monotonic() - start < limit:
        if parts.is_dir() and len(list(parts.glob("part-*.npz"))) >= count:
            return
        if proc.poll() is not None:
            raise AssertionError("the sweep finished before it could be interrupted")
        time.sleep(0.05)
    raise AssertionError("no slices were saved in time")


def _kill_midway(cfg: Path, out: Path, slices: int) -> None:
    """Start a sweep and SIGKILL it once ``slices`` speeds have been saved."""
    proc = subprocess.Popen([sys.executable, "-m", "hlstab", "sweep", str(cfg), "-o", str(out),
                             "--jobs", "1", "--quiet"])
    _wait_for_parts(out.with_name(out.name + ".parts"), slices, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()


@pytest.mark.slow
def test_resume_after_sigkill_gives_the_uninterrupted_result(tmp_path: Path) -> None:
    cfg = write(tmp_path / "c.toml", SMALL.format(n=12, m=SLOW))
    out = tmp_path / "r.h5"
    _kill_midway(cfg, out, 3)
    assert not out.exists()
    saved = len(list((tmp_path / "r.h5.parts").glob("part-*.npz")))
    assert 3 <= saved < 12
    res = hlstab("sweep", str(cfg), "-o", str(out), "--resume", "--jobs", "2", "--quiet")
    assert res.returncode == 0, res.stderr
    assert not (tmp_path / "r.h5.parts").exists()
    ref = tmp_path / "ref.h5"
    assert hlstab("sweep", str(cfg), "-o", str(ref), "--quiet").returncode == 0
    with h5py.File(out) as f, h5py.File(ref) as g:
        for name in ("n_unstable", "eigenvalues", "spectral_abscissa", "branch_points"):
            assert np.array_equal(f[f"stability/{name}"][...], g[f"stability/{name}"][...],
                                  equal_nan=True), name


@pytest.mark.slow
@pytest.mark.parametrize("jobs", [["--jobs", "1"], ["--jobs", "2", "--backend", "threads"],
                                  ["--jobs", "2", "--backend", "loky"]])
def test_ctrl_c_leaves_a_resumable_sweep_and_says_how(tmp_path: Path, jobs: list[str]) -> None:
    # enough speeds that the interrupt lands mid-run however fast the slices are
    cfg = write(tmp_path / "c.toml", SMALL.format(n=40, m=SLOW))
    out = tmp_path / "r.h5"
    proc = subprocess.Popen([sys.executable, "-m", "hlstab", "sweep", str(cfg), "-o", str(out),
                             *jobs, "--quiet"], stderr=subprocess.PIPE, text=True)
    _wait_for_parts(tmp_path / "r.h5.parts", 2, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err and "Traceback" not in err, err
    assert not out.exists() and (tmp_path / "r.h5.parts").is_dir()
    res = hlstab("sweep", str(cfg), "-o", str(out), "--resume", "--quiet")
    assert res.returncode == 0 and out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["threads", "loky"])
def test_sigterm_shuts_the_workers_down_and_leaves_a_resumable_sweep(tmp_path: Path,
                                                                      backend: str) -> None:
    cfg = write(tmp_path / "c.toml", SMALL.format(n=40, m=SLOW))
    out = tmp_path / "r.h5"
    proc = subprocess.Popen([sys.executable, "-m", "hlstab", "sweep", str(cfg), "-o", str(out),
                             "--jobs", "2", "--backend", backend, "--quiet"],
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    _wait_for_parts(tmp_path / "r.h5.parts", 1, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and "--resume" in err and "Traceback" not in err, err
    # no worker of the sweep's process group survives it
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.2)
    else:
        os.killpg(proc.pid, signal.SIGKILL)
        raise AssertionError("worker processes outlived the sweep")
    assert hlstab("sweep", str(cfg), "-o", str(out), "--resume", "--quiet").returncode == 0


@pytest.mark.slow
def test_resume_refuses_a_different_config(tmp_path: Path) -> None:
    cfg = write(tmp_path / "c.toml", SMALL.format(n=12, m=SLOW))
    out = tmp_path / "r.h5"
    _kill_midway(cfg, out, 1)
    before = sorted(p.name for p in (tmp_path / "r.h5.parts").iterdir())
    other = write(tmp_path / "other.toml", SMALL.format(n=12, m=SLOW) + "\n[magnet]\nR = \"6 ohm\"\n")
    res = hlstab("sweep", str(other), "-o", str(out), "--resume")
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and "different config" in res.stderr
    assert sorted(p.name for p in (tmp_path / "r.h5.parts").iterdir()) == before


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("[sweep]\nKp = []\n", "Kp"),
        ("[sweep]\nKd = { start = 10, stop = 0, num = 5 }\n", "Kd"),
        ("[sweep]\nKp = { start = 0, stop = 10, num = 0 }\n", "Kp"),
        ("[sweep]\nv_ratio = -0.5\n", "v_ratio"),
        ("[sweep]\nv_ratio = [0.5, 0.4]\n", "v_ratio"),
        ("[sweep]\nKp = { start = \"0 kV\", stop = \"10 kV/m\", num = 3 }\n", "Kp"),
    ],
)
def test_bad_grids_fail_with_one_line(tmp_path: Path, text: str, field: str) -> None:
    cfg = write(tmp_path / "bad.toml", text)
    res = hlstab("sweep", str(cfg), "-o", str(tmp_path / "x.h5"))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert str(cfg) in lines[0] and field in lines[0]
    assert not (tmp_path / "x.h5").exists()


def test_missing_output_directory_fails_cleanly(tmp_path: Path) -> None:
    res = hlstab("sweep", "-o", str(tmp_path / "nope" / "x.h5"))
    assert res.returncode == 2 and "does not exist" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_a_failed_sweep_never_overwrites_an_existing_result(tmp_path: Path) -> None:
    out = tmp_path / "keep.h5"
    out.write_bytes(b"precious")
    cfg = write(tmp_path / "bad.toml", "[sweep]\nKp = []\n")
    assert hlstab("sweep", str(cfg), "-o", str(out)).returncode == 2
    res = hlstab("sweep", "-o", str(out), "--resume")
    assert res.returncode == 2 and "no interrupted sweep" in res.stderr
    assert out.read_bytes() == b"precious"


def test_bad_jobs_option(tmp_path: Path) -> None:
    res = hlstab("sweep", "-o", str(tmp_path / "x.h5"), "--jobs", "0")
    assert res.returncode == 2 and "--jobs" in res.stderr


@pytest.mark.slow
def test_sweep_progress_is_quiet_off_a_terminal(tmp_path: Path) -> None:
    cfg = write(tmp_path / "c.toml", SMALL.format(n=2, m=11))
    res = hlstab("sweep", str(cfg), "-o", str(tmp_path / "x.h5"), "--jobs", "1")
    assert res.returncode == 0
    assert res.stderr == ""  # no progress bar when stderr is not a terminal
    assert "wrote" in res.stdout and "R = 5 ohm" in res.stdout
    assert os.path.getsize(tmp_path / "x.h5") > 0


def test_auto_backend_takes_the_fastest_of_inline_threads_and_processes() -> None:
    """--backend auto (runs.sweep.local_backend): the published chart set's eigenvalues (about
    6 s of CPU) on threads, its verdicts (numpy, which threads slow down) in the calling
    process; 100 such planes on processes, and their eigenvalues on 8 workers too."""
    from hlstab.config.schema import Config, config_from_dict
    from hlstab.runs.plan import plan_sweep
    from hlstab.runs.sweep import local_backend

    chart_set = plan_sweep(Config())
    assert local_backend(chart_set, verdicts_only=False, jobs=2) == ("threads", 2)
    assert local_backend(chart_set, verdicts_only=True, jobs=2) == ("threads", 1)
    assert local_backend(chart_set, verdicts_only=False, jobs=1) == ("threads", 1)
    long = plan_sweep(config_from_dict({"sweep": {"v_ratio": {"start": 0.1, "stop": 2.0,
                                                                "num": 100}}}))
    assert local_backend(long, verdicts_only=False, jobs=2) == ("loky", 2)
    assert local_backend(long, verdicts_only=False, jobs=8) == ("loky", 8)
    assert local_backend(long, verdicts_only=True, jobs=2) == ("loky", 2)
    one_speed = plan_sweep(config_from_dict({"sweep": {"v_ratio": 1.3}}))
    assert local_backend(one_speed, verdicts_only=False, jobs=2) == ("threads", 1)


@pytest.mark.parametrize("backend", ["threads", "loky"])
def test_the_python_api_runs_on_each_local_backend(backend: str) -> None:
    from hlstab.config.schema import config_from_dict
    from hlstab.runs.sweep import compute_sweep

    cfg = config_from_dict({"sweep": {"v_ratio": {"start": 0.5, "stop": 1.5, "num": 3},
                                      "Kp": {"start": "0 kV/m", "stop": "60 kV/m", "num": 9},
                                      "Kd": {"start": "0 kV*s/m", "stop": "100 kV*s/m",
                                             "num": 9}}})
    one = compute_sweep(cfg, jobs=1)
    two = compute_sweep(cfg, jobs=2, backend=backend)
    assert np.array_equal(one.n_unstable, two.n_unstable)
    assert one.eigenvalues is not None and two.eigenvalues is not None
    assert np.array_equal(one.eigenvalues, two.eigenvalues, equal_nan=True)
