"""`hlstab simulate`: the shipped configs, the files written, the summary line, and one-line
errors with exit code 2 (nothing written on error)."""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from clihelp import cli_invoke, cli_user_error

from hlstab.config.schema import load_config

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def invoke(*args: str | Path) -> tuple[int, str, str]:
    return cli_invoke("simulate", *args)


def assert_user_error(args: tuple[str | Path, ...], *words: str) -> None:
    cli_user_error("simulate", args, *words)


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


SHORT = """
[control]
Kp = "20 kV/m"
Kd = "20 kV*s/m"
[simulation]
duration = "1.5 s"
output_step = "2 ms"
"""


def test_shipped_configs_are_the_published_cases() -> None:
    lc = load_config(CONFIGS / "limit-cycle.toml")
    assert (lc.simulation.v_ratio, lc.control.Kp, lc.control.Kd) == (1.3, 2e4, 2e4)
    assert lc.simulation.gap_offset == pytest.approx(1e-3) and lc.simulation.duration >= 15
    col = load_config(CONFIGS / "collision.toml")
    assert (col.simulation.v_ratio, col.control.Kp, col.control.Kd) == (1.3, 6e5, 2e4)


@pytest.mark.slow
def test_limit_cycle_config_end_to_end(tmp_path: Path) -> None:
    out, csv = tmp_path / "lc.h5", tmp_path / "lc.csv"
    code, stdout, err = invoke(CONFIGS / "limit-cycle.toml", "-o", out, "--csv", csv)
    assert code == 0, err
    assert stdout.count("\n") == 1
    for word in ("outcome: limit_cycle", "amplitude", "period", "fit error", "R = 5 ohm", str(out)):
        assert word in stdout, (word, stdout)
    with h5py.File(out, "r") as f:
        assert f.attrs["kind"] == "simulation" and f.attrs["outcome"] == "limit_cycle"
        assert f.attrs["solver"] == "fast" and f.attrs["fit_max_rel_error"] < 1e-4
        assert 1e-3 < f.attrs["amplitude"] < 0.015 and 0.05 < f.attrs["period"] < 0.5
        assert f.attrs["mean_gap"] < 0.01
        assert "[simulation]" in f.attrs["config"]
        for name in ("time", "gap", "u", "w0", "current", "voltage", "force"):
            assert f[name].attrs["units"] and f[name].attrs["dims"] == "time"
        assert f["time"][-1] == pytest.approx(20.0)
    rows = csv.read_text().splitlines()
    assert rows[0].split(",")[:2] == ["time (s)", "gap (m)"] and len(rows) == 20002
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lc.csv", "lc.h5"]


def test_collision_config_reports_time_and_impact_speed(tmp_path: Path) -> None:
    out = tmp_path / "col.h5"
    code, stdout, err = invoke(CONFIGS / "collision.toml", "-o", out)
    assert code == 0, err
    assert "outcome: collision" in stdout and "impact speed" in stdout and "m/s" in stdout
    with h5py.File(out, "r") as f:
        assert f.attrs["outcome"] == "collision"
        t_c, speed = float(f.attrs["collision_time"]), float(f.attrs["impact_speed"])
        assert 0 < t_c < 0.5 and 0 < speed < 10
        assert f["time"][-1] == pytest.approx(t_c) and f["gap"][-1] == pytest.approx(0, abs=1e-12)
        assert math.isnan(f.attrs["amplitude"])
        for name in ("gap", "force", "current", "voltage"):
            assert np.all(np.isfinite(f[name][()]))


def test_solver_override_and_reference_provenance(tmp_path: Path) -> None:
    cfg = write(tmp_path, SHORT)
    out = tmp_path / "ref.h5"
    code, stdout, err = invoke(cfg, "-o", out, "--solver", "reference")
    assert code == 0, err
    assert "reference solver" in stdout
    with h5py.File(out, "r") as f:
        assert f.attrs["solver"] == "reference"
        assert 'solver = "reference"' in f.attrs["config"]
        assert f.attrs["time_step"] == pytest.approx(2e-4)


@pytest.mark.parametrize(
    "text,words",
    [
        ("[simulation]\nsolver = 'exact'\n", ("[simulation] solver",)),
        ("[simulation]\ndurration = '1 s'\n", ("[simulation]", "unknown key")),
        ("[simulation]\nduration = '1 m'\n", ("[simulation] duration", "s")),
        ("[simulation]\ngap_offset = '-20 mm'\nduration = '0.1 s'\n", ("gap_offset", "closes the gap")),
        ("[simulation]\ncurrent_offset = '-30 A'\nduration = '0.1 s'\n", ("current_offset", "reverse")),
        ("[simulation]\nfit_tolerance = 1e-13\nduration = '0.1 s'\n", ("fit_tolerance", "exceeds")),
        ("[suspension]\nkind = 'spring'\n", ("electromagnet",)),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path: Path, text: str, words: tuple[str, ...]) -> None:
    cfg = write(tmp_path, text)
    out = tmp_path / "run.h5"
    assert_user_error((cfg, "-o", out), *words)
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case.toml"]


def test_bad_paths_and_options(tmp_path: Path) -> None:
    cfg = write(tmp_path, SHORT)
    assert_user_error((tmp_path / "missing.toml",), "does not exist")
    assert_user_error((cfg, "-o", tmp_path / "no" / "run.h5"), "does not exist")
    assert_user_error((cfg, "-o", tmp_path / "run.h5", "--csv", tmp_path / "no" / "run.csv"),
                      "does not exist")
    assert_user_error((cfg, "-o", tmp_path / "run.h5", "--csv", tmp_path / "run.h5"), "--csv")
    assert_user_error((cfg, "--solver", "rk4"), "--solver")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case.toml"]


@pytest.mark.slow
def test_sigterm_during_the_csv_write_leaves_no_temporary(tmp_path: Path) -> None:
    """SIGTERM while the CSV table is written (issue 11): the hidden temporary file is removed
    and no CSV appears (the HDF5 file, written before, is complete)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    conf = write(tmp_path, '[guideway]\nmodel = "rigid"\n[control]\nKp = "20 kV/m"\nKd = "40 kV*s/m"\n'
                 '[simulation]\nduration = "40 s"\noutput_step = "0.1 ms"\n')
    out, csv = tmp_path / "run.h5", tmp_path / "run.csv"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, "-m", "hlstab", "simulate", str(conf), "-o", str(out),
                             "--csv", str(csv)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    deadline = time.monotonic() + 240
    try:
        while not list(tmp_path.glob(".run.csv.*.tmp")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.005)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0
    assert not list(tmp_path.glob(".*tmp")), sorted(p.name for p in tmp_path.iterdir())
    assert not csv.exists() and out.exists()
