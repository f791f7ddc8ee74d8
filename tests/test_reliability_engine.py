"""The one run engine under every long command: the atlas runs on it (its workers under the
watchdog: a SIGKILL of ``hlstab atlas --jobs 2`` leaves no process behind), SIGTERM and
Ctrl-C end a run with exit 143 and 130 and the quoted command to resume, the resumed file
has the same bits as an uninterrupted one, a run without ``--resume`` says it discards an
interrupted run's parts, work that would not fit is refused before it starts, and the
run options are checked once, naming their flags.

References: the process table (``os.killpg``), the bits of an uninterrupted ``--jobs 1``
run, and the sizes the configs ask for (refused ones are orders of magnitude past any
machine)."""

from __future__ import annotations

import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from clihelp import assert_user_error, cli_invoke

#: an atlas of 4 speeds x 4 pieces of 256 points, slow enough (early stop off) to stop
#: between parts
SLOW_ATLAS = """
[atlas]
v_ratio = [0.6, 0.9, 1.2, 1.5]
Kp = {{ start = "10 kV/m", stop = "50 kV/m", num = 32 }}
Kd = {{ start = "10 kV*s/m", stop = "60 kV*s/m", num = {m} }}
duration = "3 s"
early_stop = false
"""


def _parts(out: Path) -> list[Path]:
    return sorted(out.with_name(out.name + ".parts").glob("part-*.npz"))


def _start(args: list[str]) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "hlstab", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_for_parts(out: Path, count: int, proc: subprocess.Popen[str], limit: float = 240) -> None:
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        if len(_parts(out)) >= count:
            return
        if proc.poll() is not None:
            raise AssertionError(f"the run ended before {count} parts: {proc.communicate()}")
        time.sleep(0.05)
    raise AssertionError("no parts in time")


def _group_gone(pgid: int, limit: float) -> bool:
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    os.killpg(pgid, signal.SIGKILL)
    return False


def _datasets(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.__setitem__(n, o[...]) if isinstance(o, h5py.Dataset)
                     else None)
    return out


@pytest.mark.slow
def test_sigkill_of_a_parallel_atlas_leaves_no_process(tmp_path: Path) -> None:
    cfg = tmp_path / "a.toml"
    cfg.write_text(SLOW_ATLAS.format(m=32))
    out = tmp_path / "a.h5"
    proc = _start(["atlas", str(cfg), "-o", str(out), "--jobs", "2", "--quiet"])
    _wait_for_parts(out, 2, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # workers and loky's resource tracker share the run's process group
    assert _group_gone(proc.pid, limit=10), "processes of the atlas outlived its SIGKILL"


@pytest.mark.slow
def test_sigterm_of_an_atlas_is_143_with_a_quoted_resume_and_the_same_bits(tmp_path: Path) -> None:
    cfg = tmp_path / "my atlas.toml"  # a space: the resume command must be quoted
    cfg.write_text(SLOW_ATLAS.format(m=32))
    whole = tmp_path / "whole.h5"
    ref = subprocess.run([sys.executable, "-m", "hlstab", "atlas", str(cfg), "-o", str(whole),
                          "--jobs", "1", "--quiet"], capture_output=True, text=True, timeout=900)
    assert ref.returncode == 0, ref.stderr
    out = tmp_path / "r.h5"
    proc = _start(["atlas", str(cfg), "-o", str(out), "--jobs", "2", "--quiet"])
    _wait_for_parts(out, 3, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    command = shlex.split(lines[0].split("Resume with: ", 1)[1])
    assert command[:3] == ["hlstab", "atlas", str(cfg)] and command[-1] == "--resume"
    assert _group_gone(proc.pid, limit=10)
    assert not out.exists() and _parts(out)
    res = subprocess.run([sys.executable, "-m", "hlstab", *command[1:], "--jobs", "2", "--quiet"],
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr
    a, b = _datasets(whole), _datasets(out)
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.mark.slow
def test_sigint_of_an_atlas_is_130_and_a_fresh_run_says_it_discards_the_parts(
        tmp_path: Path) -> None:
    cfg = tmp_path / "a.toml"
    cfg.write_text(SLOW_ATLAS.format(m=8))
    out = tmp_path / "r.h5"
    proc = _start(["atlas", str(cfg), "-o", str(out), "--jobs", "1", "--quiet"])
    _wait_for_parts(out, 2, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Resume with: " in err, err
    n = len(_parts(out))
    again = subprocess.run([sys.executable, "-m", "hlstab", "atlas", str(cfg), "-o", str(out),
                            "--jobs", "1", "--quiet"], capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr
    notes = again.stderr.strip().splitlines()
    assert len(notes) == 1 and "discarding" in notes[0] and "pass --resume" in notes[0]
    assert f"{n} finished part" in notes[0]


# --------------------------------------------------------------------------- refused up front


ATLAS_HEAD = '[guideway]\nmodel = "lumped"\n[atlas]\nv_ratio = [1.3]\n'
GAINS = ('Kp = {{ start = "10 kV/m", stop = "50 kV/m", num = {n} }}\n'
         'Kd = {{ start = "10 kV*s/m", stop = "60 kV*s/m", num = {m} }}\n')


@pytest.mark.parametrize(("extra", "memory", "words"), [
    (GAINS.format(n=3, m=3) + 'duration = "1e6 s"\noutput_step = "1e-9 s"\n', 8e9, ("duration",)),
    (GAINS.format(n=1_000_000, m=3), 8e9, ("Kp", "memory")),
    (GAINS.format(n=2000, m=2000) + 'duration = "30 s"\n', 1e13, ("would take up to about",)),
])
def test_an_atlas_that_would_not_fit_is_refused_before_it_starts(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, extra: str, memory: float,
        words: tuple[str, ...]) -> None:
    """On a machine with ``memory`` bytes available (fixed, so that the test means the same
    everywhere)."""
    from hlstab.runs import budget

    monkeypatch.setattr(budget, "available_memory", lambda: int(memory))
    cfg = tmp_path / "big.toml"
    cfg.write_text(ATLAS_HEAD + extra)
    out = tmp_path / "big.h5"
    start = time.perf_counter()
    code, stdout, err = cli_invoke("atlas", cfg, "-o", out, "--jobs", "1")
    assert_user_error(code, stdout, err, "big.toml", "[atlas]", *words)
    assert time.perf_counter() - start < 30
    assert not out.exists() and not out.with_name("big.h5.parts").exists()


@pytest.mark.parametrize(("text", "word"), [
    ('solver = "reference"\nduration = "50 s"\ntime_step = "1e-6 s"\n', "time_step"),  # 175 GB
    ('duration = "1000 s"\noutput_step = "1e-9 s"\n', "output_step"),  # 1e12 samples
])
def test_a_simulation_that_would_not_fit_is_refused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, text: str, word: str) -> None:
    from hlstab.runs import budget

    monkeypatch.setattr(budget, "available_memory", lambda: int(64e9))
    cfg = tmp_path / "ref.toml"
    cfg.write_text("[simulation]\n" + text)
    start = time.perf_counter()
    code, stdout, err = cli_invoke("simulate", cfg, "-o", tmp_path / "r.h5")
    assert_user_error(code, stdout, err, "ref.toml", word)
    assert time.perf_counter() - start < 30 and not (tmp_path / "r.h5").exists()


def test_the_atlas_estimate_follows_its_measured_cost() -> None:
    """The estimate's CPU time is points x steps x the measured cost per point-step."""
    import hlstab
    from hlstab.runs import budget
    from hlstab.runs.atlas import PIECE_POINTS, plan_atlas

    cfg = hlstab.load_config({"atlas": {"v_ratio": [1.0, 1.2], "duration": 10.0,
                                        "Kp": {"start": 1e4, "stop": 5e4, "num": 20},
                                        "Kd": {"start": 1e4, "stop": 6e4, "num": 10}}})
    plan = plan_atlas(cfg)
    est = budget.estimate_atlas(plan, 1, PIECE_POINTS)
    steps = plan.settings.duration / plan.settings.output_step
    expected = 2 * 200 * steps * budget.ATLAS_CPU_PER_POINT_STEP + 2 * 200 * budget.LINEAR_CPU_PER_POINT
    assert est.seconds == pytest.approx(expected, rel=1e-9)
    assert budget.estimate_atlas(plan, 2, PIECE_POINTS).seconds == pytest.approx(expected / 2)


# --------------------------------------------------------------------------- run options


@pytest.mark.parametrize("command", ["sweep", "atlas"])
def test_scheduler_without_dask_backend_is_refused(tmp_path: Path, command: str) -> None:
    code, stdout, err = cli_invoke(command, "-o", tmp_path / "x.h5", "--scheduler", "tcp://h:1")
    assert_user_error(code, stdout, err, "--scheduler", "--backend dask")


@pytest.mark.parametrize("command", ["sweep", "atlas"])
def test_dask_backend_without_dask_installed_is_refused(tmp_path: Path, command: str,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "distributed" else real(name, *a))
    code, stdout, err = cli_invoke(command, "-o", tmp_path / "x.h5", "--backend", "dask",
                                   "--scheduler", "tcp://h:1")
    assert_user_error(code, stdout, err, "--backend dask", "not installed")


@pytest.mark.parametrize("command", ["sweep", "atlas"])
@pytest.mark.parametrize("jobs", ["0", "-2"])
def test_jobs_is_checked_once_naming_the_flag(tmp_path: Path, command: str, jobs: str) -> None:
    code, stdout, err = cli_invoke(command, "-o", tmp_path / "x.h5", "--jobs", jobs)
    assert_user_error(code, stdout, err, "--jobs")


def test_library_errors_name_parameters_not_flags() -> None:
    import hlstab
    from hlstab.errors import ParameterError
    from hlstab.runs.atlas import run_atlas
    from hlstab.runs.backends import check_jobs
    from hlstab.runs.sweep import run_sweep

    cfg = hlstab.load_config(None)
    for call in (lambda: run_sweep(cfg, "x.h5", backend="spark"),
                 lambda: run_atlas(cfg, "x.h5", backend="spark"),
                 lambda: run_atlas(cfg, "x.h5", jobs=0),
                 lambda: check_jobs(-3)):
        with pytest.raises(ParameterError) as err:
            call()
        assert err.value.parameter in ("backend", "jobs") and "--" not in str(err.value)
    assert not Path("x.h5").exists()


SLOW_SWEEP = """
[sweep]
v_ratio = { start = 0.2, stop = 1.8, num = 30 }
Kp = { start = "0 kV/m", stop = "60 kV/m", num = 129 }
Kd = { start = "0 kV*s/m", stop = "100 kV*s/m", num = 129 }
"""


@pytest.mark.slow
def test_sigterm_inside_compiled_code_is_still_143(tmp_path: Path) -> None:
    """With ``--jobs 1`` the signal lands in the main process, mostly inside a numba kernel
    (where it surfaces as a ``SystemError``): it must still say SIGTERM, not Ctrl-C."""
    cfg = tmp_path / "s.toml"
    cfg.write_text(SLOW_SWEEP)
    for k in range(3):  # a few landing points
        out = tmp_path / f"r{k}.h5"
        proc = _start(["sweep", str(cfg), "-o", str(out), "--jobs", "1", "--quiet"])
        _wait_for_parts(out, 1, proc)
        time.sleep(0.15 * k)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 143, err
        assert len(err.strip().splitlines()) == 1 and "Resume with: " in err
