"""`hlstab simulate` owns its outputs like a sweep: a second run on a locked output (the
HDF5 file or the CSV) stops at once with one line naming the other run's PID and leaves
the file alone; stale temporary files of killed runs are removed by the next run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from hlstab.results.files import output_lock

SHORT = '[simulation]\nduration = "0.05 s"\nv_ratio = 0.5\n'


def _simulate(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    cfg = tmp_path / "short.toml"
    cfg.write_text(SHORT)
    return subprocess.run([sys.executable, "-m", "hlstab", "simulate", str(cfg), *args],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)


def test_locked_output_is_refused_with_the_holders_pid(tmp_path: Path) -> None:
    out = tmp_path / "run.h5"
    out.write_bytes(b"previous result")
    with output_lock(out):
        proc = _simulate(tmp_path, "-o", str(out))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and f"PID {os.getpid()}" in lines[0] and "run.h5" in lines[0]
    assert out.read_bytes() == b"previous result"


def test_locked_csv_is_refused(tmp_path: Path) -> None:
    out, csv = tmp_path / "run.h5", tmp_path / "run.csv"
    with output_lock(csv):
        proc = _simulate(tmp_path, "-o", str(out), "--csv", str(csv))
    assert proc.returncode == 2 and f"PID {os.getpid()}" in proc.stderr
    assert not out.exists() and not csv.exists()


def test_stale_temporaries_are_removed_and_lock_released(tmp_path: Path) -> None:
    out = tmp_path / "run.h5"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    stale = tmp_path / f".run.h5.{int(dead.stdout)}.tmp"
    stale.write_bytes(b"half a file")
    proc = _simulate(tmp_path, "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    assert out.exists() and not stale.exists()
    assert not (tmp_path / ".run.h5.lock").exists()
