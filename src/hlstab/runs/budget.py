"""Bounded work: estimate the memory (and disk) of a run before computing, and refuse
what would not fit.

The estimates are measured figures, not bounds: the working set of one gain plane
is about `BYTES_PER_POINT_EIG` per grid point with eigenvalues (the
Newton/continuation arrays of every mode, the count's samples) and
`BYTES_PER_POINT_VERDICTS` for verdicts only (measured on 201 x 201 ... 801
x 801 planes: 3.8-3.9 kB and 150-170 B), plus `WORKER_BASE` per worker
process (the interpreter and the libraries).
"""

from __future__ import annotations

import contextlib
import shutil
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Estimate", "available_memory", "format_bytes"]

BYTES_PER_POINT_EIG = 4096
BYTES_PER_POINT_VERDICTS = 256
WORKER_BASE = 150 * 2**20
#: eigenvalue slots per grid point assumed by the estimate (5 vehicle modes + 2 extra + 1)
MODES_ESTIMATE = 8
#: bytes stored per grid point besides the eigenvalues: n_unstable, n_located (int8),
#: spectral abscissa (float64)
STORED_PER_POINT = 10


def available_memory() -> int | None:
    """``MemAvailable`` of ``/proc/meminfo`` in bytes (None where it cannot be read)."""
    with contextlib.suppress(OSError, ValueError, IndexError):
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    return None


def available_disk(path: Path) -> int | None:
    """Free bytes on the file system of ``path``'s directory."""
    with contextlib.suppress(OSError):
        return shutil.disk_usage(Path(path).parent).free
    return None


def format_bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    raise AssertionError  # pragma: no cover


@dataclass(frozen=True)
class Estimate:
    """What a sweep needs: ``per_worker`` bytes in each worker, ``main`` bytes in the
    calling process, ``stored`` bytes of results (in memory, or on disk twice: parts and
    file)."""

    per_worker: int
    workers: int
    main: int
    stored: int

    @property
    def memory(self) -> int:
        return self.per_worker * self.workers + self.main


def estimate_sweep(plane_points: int, n_slices: int, eigenvalues: bool, workers: int) -> Estimate:
    """The `Estimate` of a sweep of ``n_slices`` gain planes of ``plane_points``.

    The calling process assembles the whole result in memory (the slices, then the
    stacked arrays of the `SweepResult`): twice the
    stored size."""
    per_point = BYTES_PER_POINT_EIG if eigenvalues else BYTES_PER_POINT_VERDICTS
    slice_work = plane_points * per_point
    stored_point = STORED_PER_POINT + (16 * MODES_ESTIMATE if eigenvalues else 0)
    stored = n_slices * plane_points * stored_point
    slice_stored = plane_points * stored_point
    if workers <= 1:  # computed in the calling process
        per_worker, n_workers, main = 0, 0, WORKER_BASE + slice_work
    else:
        per_worker, n_workers, main = WORKER_BASE + slice_work, workers, WORKER_BASE
    # results in flight (two per worker) and the slice being assembled
    main += 2 * max(1, workers) * slice_stored + 2 * stored
    return Estimate(per_worker, n_workers, main, stored)
