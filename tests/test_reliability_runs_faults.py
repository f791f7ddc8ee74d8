"""Faults during long runs (issue 11): damaged parts and manifests, SIGKILL of the main
process and of one worker, and bit-identical files whatever the chunking."""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import signal
import time
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest
from h5digest import digests
from runhelp import (
    CHAINED,
    children,
    hlstab,
    loky_workers,
    parts_of,
    start,
    wait_for_parts,
    wait_gone,
    wide,
    write,
)

from hlstab.config.schema import config_from_dict
from hlstab.runs import store as store_module
from hlstab.runs.plan import plan_sweep
from hlstab.runs.sweep import compute_sweep, run_sweep


def one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def same_content(a: Path, b: Path) -> None:
    da, db = digests(a), digests(b)
    assert da.keys() == db.keys()
    assert [k for k in da if da[k] != db[k]] == []


# --------------------------------------------------------------------------- bit identity


@pytest.fixture(scope="module")
def chained(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A sweep whose eigenvalues are continued in speed (16 speeds, 64 x 64), run with
    one worker: ``(config file, result)``."""
    tmp = tmp_path_factory.mktemp("chained")
    cfg = write(tmp / "c.toml", CHAINED.format(n=16))
    plan = plan_sweep(config_from_dict(tomllib.loads(cfg.read_text())))
    assert plan.continues(True) and max(len(c) for c in plan.chains()) > 1
    res = hlstab("sweep", str(cfg), "-o", str(tmp / "jobs1.h5"), "--jobs", "1", "--quiet")
    assert res.returncode == 0, res.stderr
    return cfg, tmp / "jobs1.h5"


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["auto", "threads", "loky"])
def test_jobs_1_and_2_give_bit_identical_files(chained: tuple[Path, Path], tmp_path: Path,
                                               backend: str) -> None:
    cfg, ref = chained
    out = tmp_path / "jobs2.h5"
    res = hlstab("sweep", str(cfg), "-o", str(out), "--jobs", "2", "--backend", backend,
                 "--quiet")
    assert res.returncode == 0, res.stderr
    same_content(ref, out)


@pytest.mark.slow
def test_sigkill_and_resume_give_a_bit_identical_file(chained: tuple[Path, Path],
                                                      tmp_path: Path) -> None:
    cfg, ref = chained
    out = tmp_path / "r.h5"
    proc = start("sweep", str(cfg), "-o", str(out), "--jobs", "1", "--quiet")
    wait_for_parts(out, 3, proc)  # mid-chain: the chains hold 8 speeds
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = len(parts_of(out))
    assert 3 <= done < 16 and not out.exists()
    res = hlstab("sweep", str(cfg), "-o", str(out), "--resume", "--jobs", "2", "--quiet")
    assert res.returncode == 0, res.stderr
    same_content(ref, out)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["threads", "loky"])
def test_the_in_memory_result_writes_the_same_file(chained: tuple[Path, Path],
                                                   tmp_path: Path, backend: str) -> None:
    cfg, ref = chained
    result = compute_sweep(config_from_dict(tomllib.loads(cfg.read_text())), jobs=2,
                           backend=backend)
    result.to_hdf5(tmp_path / "mem.h5")
    same_content(ref, tmp_path / "mem.h5")


# --------------------------------------------------------------------------- damaged parts


@pytest.fixture
def finished_parts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[dict, Path, Path]:
    """A finished run whose parts directory was kept (as if killed while assembling):
    ``(config, output, reference file)``."""
    data = tomllib.loads(wide(4))
    cfg = config_from_dict(data)
    ref = run_sweep(cfg, tmp_path / "ref.h5", verdicts_only=True)
    monkeypatch.setattr(store_module.PartsStore, "remove", lambda self: None)
    out = run_sweep(cfg, tmp_path / "r.h5", verdicts_only=True)
    monkeypatch.undo()
    out.unlink()
    assert len(parts_of(out)) == 4
    return data, out, ref


def test_damaged_parts_are_recomputed_and_named(finished_parts: tuple[dict, Path, Path]) -> None:
    data, out, ref = finished_parts
    parts = parts_of(out)
    parts[0].write_bytes(b"")  # zero-byte
    parts[1].write_bytes(parts[1].read_bytes()[:100])  # truncated
    parts[2].write_bytes(b"garbage" * 50)  # garbage
    notes: list[str] = []
    run_sweep(config_from_dict(data), out, verdicts_only=True, resume=True, notify=notes.append)
    assert len(notes) == 1, notes
    assert "3 damaged parts" in notes[0]
    for p in parts[:3]:
        assert p.name in notes[0]
    assert parts[3].name not in notes[0]
    same_content(ref, out)


def test_a_valid_part_that_was_swapped_fails_its_checksum(
        finished_parts: tuple[dict, Path, Path]) -> None:
    data, out, ref = finished_parts
    parts = parts_of(out)
    parts[0].write_bytes(parts[1].read_bytes())  # loads fine, but is another slice
    notes: list[str] = []
    run_sweep(config_from_dict(data), out, verdicts_only=True, resume=True, notify=notes.append)
    assert notes and "checksum mismatch" in notes[0] and parts[0].name in notes[0]
    same_content(ref, out)


def test_a_part_without_a_checksum_line_is_not_trusted(
        finished_parts: tuple[dict, Path, Path]) -> None:
    data, out, ref = finished_parts
    sums = out.with_name("r.h5.parts") / "checksums.txt"
    lines = sums.read_text().splitlines()
    sums.write_text("\n".join(lines[1:]) + "\n" + lines[0][:20])  # one line cut (killed mid-write)
    notes: list[str] = []
    run_sweep(config_from_dict(data), out, verdicts_only=True, resume=True, notify=notes.append)
    assert notes and "no checksum recorded" in notes[0]
    same_content(ref, out)


@pytest.mark.parametrize("manifest", ["not json {", "[1, 2, 3]", "", "\"a string\""])
def test_a_damaged_manifest_is_never_trusted(finished_parts: tuple[dict, Path, Path],
                                             manifest: str) -> None:
    data, out, ref = finished_parts
    parts_dir = out.with_name("r.h5.parts")
    (parts_dir / "manifest.json").write_text(manifest)
    notes: list[str] = []
    run_sweep(config_from_dict(data), out, verdicts_only=True, resume=True, notify=notes.append)
    assert len(notes) == 1 and "cannot be trusted" in notes[0] and "manifest" in notes[0]
    same_content(ref, out)
    assert not parts_dir.exists()


@pytest.mark.slow
def test_damaged_parts_through_the_cli_are_one_line_notes(tmp_path: Path) -> None:
    cfg = write(tmp_path / "c.toml", wide(4))
    out = tmp_path / "r.h5"
    proc = start("sweep", str(cfg), "-o", str(out), "--jobs", "1", "--quiet")
    wait_for_parts(out, 2, proc)
    proc.kill()
    proc.wait()
    parts_of(out)[0].write_bytes(b"\0" * 10)
    res = hlstab("sweep", str(cfg), "-o", str(out), "--resume", "--quiet")
    assert res.returncode == 0
    line = one_line(res.stderr)
    assert "damaged part" in line and "part-0000000.npz" in line
    with h5py.File(out) as f:
        assert f["stability/n_unstable"].shape == (4, 129, 129)


@pytest.mark.slow
def test_parts_are_saved_one_per_speed_with_their_checksums(tmp_path: Path) -> None:
    cfg = write(tmp_path / "c.toml", wide(8))
    out = tmp_path / "r.h5"
    proc = start("sweep", str(cfg), "-o", str(out), "--jobs", "2", "--quiet")
    seen: set[int] = set()
    deadline = time.monotonic() + 180
    while proc.poll() is None and time.monotonic() < deadline and max(seen, default=0) < 5:
        seen.add(len(parts_of(out)))
        time.sleep(0.02)
    proc.kill()
    proc.wait()
    # parts appeared speed by speed, not a chunk at a time
    assert len(seen - {0}) >= 3, seen
    parts_dir = out.with_name("r.h5.parts")
    sums = dict(line.split() for line in (parts_dir / "checksums.txt").read_text().splitlines())
    for p in parts_of(out):
        i = str(int(p.stem.split("-")[1]))
        assert hashlib.sha256(p.read_bytes()).hexdigest() == sums[i]
    manifest = json.loads((parts_dir / "manifest.json").read_text())
    assert manifest["tool"] == "hlstab" and manifest["output"] == "r.h5"


# --------------------------------------------------------------------------- dead processes


def _start_with_workers(tmp_path: Path, name: str = "c.toml") -> tuple:
    cfg = write(tmp_path / name, wide(24))
    out = tmp_path / "r.h5"
    proc = start("sweep", str(cfg), "-o", str(out), "--jobs", "2", "--backend", "loky", "--quiet")
    wait_for_parts(out, 1, proc)
    deadline = time.monotonic() + 30
    while len(loky_workers(proc.pid)) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    return cfg, out, proc


@pytest.mark.slow
def test_sigkill_of_the_main_process_leaves_no_worker_alive(tmp_path: Path) -> None:
    cfg, out, proc = _start_with_workers(tmp_path)
    kids = children(proc.pid)
    assert len(loky_workers(proc.pid)) == 2, kids
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert wait_gone(kids, limit=15) == [], "worker processes outlived the killed sweep"
    res = hlstab("sweep", str(cfg), "-o", str(out), "--resume", "--jobs", "1", "--quiet")
    assert res.returncode == 0, res.stderr


@pytest.mark.slow
def test_a_dead_worker_ends_the_run_with_one_line_and_the_resume_command(tmp_path: Path) -> None:
    cfg, out, proc = _start_with_workers(tmp_path, name="my config.toml")
    kids = children(proc.pid)
    os.kill(loky_workers(proc.pid)[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1
    line = one_line(err)
    assert "worker" in line and "Resume with: " in line
    command = shlex.split(line.split("Resume with: ", 1)[1])
    assert command[:3] == ["hlstab", "sweep", str(cfg)] and command[-1] == "--resume"
    assert wait_gone(kids, limit=15) == []
    assert parts_of(out), "the finished speeds are kept"
    res = hlstab(*command[1:], "--quiet")
    assert res.returncode == 0, res.stderr
    with h5py.File(out) as f:
        assert np.all(f["stability/n_unstable"][...] >= 0)


class _Broken(RuntimeError):
    """What a process pool raises once one of its workers died."""


class _BreaksAtSubmit:
    """A thread pool that raises ``_Broken`` from its ``n``-th submission, as loky's does when
    a worker died between one slice's result and the next submission."""

    def __init__(self, n: int) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self.pool, self.n, self.calls = ThreadPoolExecutor(max_workers=1), n, 0

    def submit(self, *args: object) -> object:
        self.calls += 1
        if self.calls >= self.n:
            raise _Broken("A worker process managed by the executor was unexpectedly terminated. "
                          "The exit codes of the workers are {SIGKILL(-9)}")
        return self.pool.submit(*args)  # type: ignore[arg-type]

    def shutdown(self, **options: object) -> None:
        self.pool.shutdown(wait=True)


@pytest.mark.parametrize("n", [2, 3])  # while starting, and after a slice's result
def test_a_pool_broken_at_submission_is_a_lost_worker_not_a_traceback(n: int) -> None:
    from hlstab.runs.backends import WorkerLost, drive_executor

    def compute(context: object, i: int, seed: object) -> tuple[dict[str, np.ndarray], None]:
        return {"i": np.array(i)}, None

    segments = [([i], None) for i in range(4)]
    with pytest.raises(WorkerLost, match=r"a worker process died \(SIGKILL\(-9\)\)"):
        list(drive_executor(_BreaksAtSubmit(n), (compute, None), segments, 1, (_Broken,)))


def test_a_pool_broken_after_an_interrupt_is_the_interrupt() -> None:
    """A Ctrl-C in a terminal reaches the workers too: a pool that breaks once this process
    has received the signal ends the run as interrupted (130, the resume line), not as a
    lost worker (exit 1)."""
    import signal

    from hlstab.results.files import Interrupted, interrupt_received, interruptible
    from hlstab.runs.backends import drive_executor

    def compute(context: object, i: int, seed: object) -> tuple[dict[str, np.ndarray], None]:
        return {"i": np.array(i)}, None

    class _SignalThenBreak(_BreaksAtSubmit):
        def submit(self, *args: object) -> object:
            if self.calls + 1 >= self.n:  # the signal lands (and is handled) just before
                try:
                    signal.raise_signal(signal.SIGTERM)
                except Interrupted:
                    pass  # swallowed inside the pool's own code, as a lock or queue could
            return super().submit(*args)

    segments = [([i], None) for i in range(4)]
    with interruptible():
        with pytest.raises(Interrupted) as info:
            list(drive_executor(_SignalThenBreak(3), (compute, None), segments, 1, (_Broken,)))
        assert info.value.signum == signal.SIGTERM and interrupt_received() == signal.SIGTERM
    assert interrupt_received() is None  # outside the block: nothing pending
