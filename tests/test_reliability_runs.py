"""Output safety of long runs (issue 11): one run per output (the lock), parts directories
hlstab did not make, stale temporary files, and memory refused before computing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import h5py
import pytest
from runhelp import hlstab, parts_of, start, wait_for_parts, wide, write

from hlstab.config.schema import config_from_dict
from hlstab.errors import UserError
from hlstab.results.files import (
    OutputLocked,
    atomic_output,
    check_not_input,
    lock_path,
    output_lock,
    remove_stale_temporaries,
)
from hlstab.runs import budget
from hlstab.runs.sweep import compute_sweep, run_sweep

R5 = wide(30) + '\n[magnet]\nR = "5 ohm"\n'
R8 = wide(30) + '\n[magnet]\nR = "8 ohm"\n'


def one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


# --------------------------------------------------------------------------- one run per output


@pytest.mark.slow
@pytest.mark.parametrize(("first", "second"), [(R5, R8), (R8, R5), (R5, R5)],
                         ids=["5-then-8", "8-then-5", "same-config"])
def test_a_second_run_on_a_locked_output_stops_at_once(tmp_path: Path, first: str,
                                                       second: str) -> None:
    a, b = write(tmp_path / "a.toml", first), write(tmp_path / "b.toml", second)
    out = tmp_path / "r.h5"
    proc = start("sweep", str(a), "-o", str(out), "--jobs", "1", "--quiet")
    wait_for_parts(out, 1, proc)
    t0 = time.monotonic()
    for extra in ((), ("--resume",)):
        res = hlstab("sweep", str(b), "-o", str(out), "--jobs", "1", "--quiet", *extra)
        assert res.returncode == 2
        line = one_line(res.stderr)
        assert f"PID {proc.pid}" in line and str(out) in line
        assert proc.poll() is None  # the first run is still going
    assert time.monotonic() - t0 < 30  # refused at once, not after computing
    assert proc.wait(timeout=300) == 0, proc.communicate()
    with h5py.File(out) as f:  # the file is the first run's, whole
        assert tomllib.loads(f.attrs["config"]) == tomllib.loads(
            config_from_dict(tomllib.loads(first)).to_toml())
        assert f["stability/n_unstable"].shape == (30, 129, 129)
    assert not out.with_name("r.h5.parts").exists() and not lock_path(out).exists()


def test_the_lock_is_shared_by_every_spelling_of_the_output(tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "sub").mkdir()
    monkeypatch.chdir(tmp_path / "sub")
    # another process holds it under one spelling; this one is refused under another
    code = ("import sys; from hlstab.results.files import output_lock\n"
            f"with output_lock({str(tmp_path / 'x.h5')!r}):\n"
            "    print('held', flush=True); sys.stdin.read()\n")
    holder = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
    try:
        with pytest.raises(OutputLocked) as err:
            with output_lock(Path("../x.h5")):
                pass
        assert err.value.pid == holder.pid and f"PID {holder.pid}" in str(err.value)
    finally:
        assert holder.stdin is not None
        holder.stdin.close()
        holder.wait(timeout=30)
    # within one process too, unless the holder is a run writing its own output
    with output_lock(tmp_path / "x.h5"):
        with pytest.raises(OutputLocked) as err:
            with output_lock(Path("../x.h5")):
                pass
        assert err.value.pid == os.getpid()
    with output_lock(tmp_path / "x.h5", run=True), output_lock(Path("../x.h5")):
        pass
    with output_lock(Path("../x.h5")):  # released: free again
        pass
    assert not lock_path(tmp_path / "x.h5").exists()


def test_a_lock_left_by_a_killed_run_does_not_block(tmp_path: Path) -> None:
    out = tmp_path / "r.h5"
    lock_path(out).write_text("99999999\n")  # a lock file nobody holds
    cfg = config_from_dict(tomllib.loads(wide(1)))
    run_sweep(cfg, out, verdicts_only=True)
    assert out.exists() and not lock_path(out).exists()


def test_output_equal_to_an_input_is_refused() -> None:
    cfg = Path(__file__)
    with pytest.raises(UserError, match="is the config"):
        check_not_input(cfg.parent / ".." / cfg.parent.name / cfg.name, {"the config file": cfg})
    check_not_input(cfg.with_suffix(".h5"), {"the config file": cfg, "the CSV file": None})


# --------------------------------------------------------------------------- parts directories


def _cfg_text(tmp_path: Path) -> Path:
    return write(tmp_path / "c.toml", wide(4))


@pytest.mark.slow
def test_a_foreign_parts_directory_is_never_deleted(tmp_path: Path) -> None:
    mine = tmp_path / "mine.h5.parts"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    for extra in ((), ("--resume",)):
        res = hlstab("sweep", str(_cfg_text(tmp_path)), "-o", str(tmp_path / "mine.h5"), *extra)
        assert res.returncode == 2
        line = one_line(res.stderr)
        assert str(mine) in line and "not a parts directory hlstab made" in line
    assert (mine / "thesis.tex").read_text() == "precious"
    assert not (tmp_path / "mine.h5").exists()


def test_a_parts_directory_of_another_output_is_not_taken(tmp_path: Path) -> None:
    other = tmp_path / "r.h5.parts"
    other.mkdir()
    (other / "manifest.json").write_text(json.dumps(
        {"tool": "hlstab", "kind": "sweep", "output": "elsewhere.h5", "digest": "x", "format": 2}))
    res = hlstab("sweep", str(_cfg_text(tmp_path)), "-o", str(tmp_path / "r.h5"))
    assert res.returncode == 2 and "another output" in one_line(res.stderr)
    assert (other / "manifest.json").exists()


@pytest.mark.parametrize("kind", ["file", "symlink-to-dir", "dangling-symlink"])
def test_parts_path_that_is_not_a_directory_is_refused(tmp_path: Path, kind: str) -> None:
    parts = tmp_path / "r.h5.parts"
    target = tmp_path / "target"
    if kind == "file":
        parts.write_text("my notes")  # e.g. an input that happens to carry this name
    else:
        if kind == "symlink-to-dir":
            target.mkdir()
            (target / "keep").write_text("x")
        parts.symlink_to(target)
    res = hlstab("sweep", str(_cfg_text(tmp_path)), "-o", str(tmp_path / "r.h5"))
    assert res.returncode == 2
    assert str(parts) in one_line(res.stderr)
    assert parts.is_symlink() or parts.read_text() == "my notes"
    if kind == "symlink-to-dir":
        assert (target / "keep").read_text() == "x"


def test_an_old_parts_directory_of_hlstab_is_replaced(tmp_path: Path) -> None:
    parts = tmp_path / "r.h5.parts"
    parts.mkdir()
    (parts / "manifest.json").write_text(json.dumps({"digest": "old", "hlstab_version": "0.1"}))
    (parts / "slice-000000.npz").write_bytes(b"old")
    cfg = config_from_dict(tomllib.loads(wide(1)))
    run_sweep(cfg, tmp_path / "r.h5", verdicts_only=True)
    assert (tmp_path / "r.h5").exists() and not parts.exists()


# --------------------------------------------------------------------------- stale temporaries


def test_stale_temporary_files_of_killed_runs_are_removed(tmp_path: Path) -> None:
    out = tmp_path / "r.h5"
    dead = 99999999
    stale = tmp_path / f".r.h5.{dead}.tmp"
    stale.write_bytes(b"half an HDF5 file")
    live = tmp_path / ".r.h5.1.tmp"  # PID 1 is alive: not ours to remove
    live.write_bytes(b"x")
    other = tmp_path / f".other.h5.{dead}.tmp"  # another output's
    other.write_bytes(b"x")
    cfg = config_from_dict(tomllib.loads(wide(1)))
    run_sweep(cfg, out, verdicts_only=True)
    assert not stale.exists() and live.exists() and other.exists()
    assert remove_stale_temporaries(tmp_path / "other.h5") == [other]


@pytest.mark.slow
def test_stale_part_temporaries_are_removed_on_resume(tmp_path: Path) -> None:
    cfg = _cfg_text(tmp_path)
    out = tmp_path / "r.h5"
    proc = start("sweep", str(cfg), "-o", str(out), "--jobs", "1", "--quiet")
    wait_for_parts(out, 1, proc)
    proc.kill()
    proc.wait()
    stale = out.with_name("r.h5.parts") / ".part-0000001.99999999.tmp"
    stale.write_bytes(b"half a part")
    res = hlstab("sweep", str(cfg), "-o", str(out), "--resume", "--quiet")
    assert res.returncode == 0, res.stderr
    assert not stale.exists() and not out.with_name("r.h5.parts").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_an_interrupted_atomic_write_leaves_nothing(tmp_path: Path) -> None:
    out = tmp_path / "x.h5"
    out.write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt), atomic_output(out) as tmp:
        tmp.write_bytes(b"new, half")
        raise KeyboardInterrupt
    assert out.read_bytes() == b"old" and list(tmp_path.iterdir()) == [out]


# --------------------------------------------------------------------------- bounded work


@pytest.mark.parametrize(("grids", "names"), [
    ('Kp = { start = 0, stop = 6e4, num = 1000000 }', "Kp, Kd"),
    ('Kp = { start = 0, stop = 6e4, num = 1000000 }\nKd = { start = 0, stop = 1e5, num = 1000000 }',
     "Kp, Kd"),
])
def test_a_sweep_that_cannot_fit_in_memory_is_refused_at_once(tmp_path: Path, grids: str,
                                                              names: str) -> None:
    cfg = write(tmp_path / "big.toml", f"[sweep]\n{grids}\n")
    t0 = time.monotonic()
    res = hlstab("sweep", str(cfg), "-o", str(tmp_path / "big.h5"))
    assert time.monotonic() - t0 < 30
    assert res.returncode == 2
    line = one_line(res.stderr)
    assert str(cfg) in line and f"[sweep] {names}" in line and "split" in line
    assert "GB" in line or "TB" in line or "PB" in line
    assert not (tmp_path / "big.h5").exists() and not (tmp_path / "big.h5.parts").exists()


def test_memory_estimate_limits_workers_and_in_memory_sweeps(monkeypatch: pytest.MonkeyPatch,
                                                             tmp_path: Path) -> None:
    cfg = config_from_dict(tomllib.loads(wide(4)))
    # 129 x 129 points: about 68 MB per worker with eigenvalues, plus the interpreter
    monkeypatch.setattr(budget, "available_memory", lambda: 700 * 2**20)
    with pytest.raises(UserError, match="use at most 2 workers"):
        run_sweep(cfg, tmp_path / "x.h5", jobs=8)
    monkeypatch.setattr(budget, "available_memory", lambda: 300 * 2**20)
    big = config_from_dict(tomllib.loads(wide(400)))
    with pytest.raises(UserError, match=r"\[sweep\] v_ratio: 400 gain planes.*split the speeds"):
        compute_sweep(big)
    assert not (tmp_path / "x.h5").exists() and parts_of(tmp_path / "x.h5") == []
