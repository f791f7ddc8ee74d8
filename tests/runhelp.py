"""Helpers of the run-reliability tests: small sweeps as subprocesses, waiting for parts,
the process tree of a run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from clihelp import cli_process as hlstab  # noqa: F401  (re-exported: the one CLI helper)

#: a sweep whose planes are large enough for no continuation (129 x 129 > 4096 points) and
#: slow enough (about 0.3 s a speed on one core) to interrupt it between speeds
WIDE = """
[sweep]
v_ratio = {{ start = 0.2, stop = {stop}, num = {n} }}
Kp = {{ start = "0 kV/m", stop = "60 kV/m", num = 129 }}
Kd = {{ start = "0 kV*s/m", stop = "100 kV*s/m", num = 129 }}
"""

#: a sweep with eigenvalues continued along chains of speeds (64 x 64 = 4096 points)
CHAINED = """
[sweep]
v_ratio = {{ start = 0.2, stop = 1.8, num = {n} }}
Kp = {{ start = "0 kV/m", stop = "60 kV/m", num = 64 }}
Kd = {{ start = "0 kV*s/m", stop = "100 kV*s/m", num = 64 }}
"""


def wide(n: int) -> str:
    """`WIDE` with ``n`` speeds."""
    return WIDE.format(n=n, stop=1.8 if n > 1 else 0.2)


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hlstab", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def parts_of(out: Path) -> list[Path]:
    return sorted(out.with_name(out.name + ".parts").glob("part-*.npz"))


def wait_for_parts(out: Path, count: int, proc: subprocess.Popen, limit: float = 120) -> None:
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        if len(parts_of(out)) >= count:
            return
        if proc.poll() is not None:
            raise AssertionError(f"the run ended before {count} parts: {proc.communicate()}")
        time.sleep(0.05)
    raise AssertionError("no parts were saved in time")


def children(pid: int) -> list[int]:
    """PIDs of every live descendant of ``pid`` (from /proc)."""
    parent: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            parent[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out += kids
        frontier += kids
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_gone(pids: list[int], limit: float = 20) -> list[int]:
    """Wait until none of ``pids`` is alive; returns (and SIGKILLs) the survivors."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        left = [p for p in pids if alive(p)]
        if not left:
            return []
        time.sleep(0.1)
    for p in left:
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return left


def loky_workers(pid: int) -> list[int]:
    """The loky worker processes among the descendants of ``pid``."""
    out = []
    for c in children(pid):
        try:
            cmd = Path(f"/proc/{c}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        if b"popen_loky_posix" in cmd or b"LokyProcess" in cmd:
            out.append(c)
    return out
