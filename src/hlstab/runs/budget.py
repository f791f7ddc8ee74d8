"""Bounded work: estimate the memory, disk and time of a run before computing, and refuse
what would not fit (one line naming the config keys to change), for every command:
the sweep (`estimate_sweep`, checked by `hlstab.runs.sweep.check_budget`), the atlas
(`check_atlas`) and the simulation (`check_simulation`).  A run whose estimated wall time
exceeds `MAX_WALL_SECONDS` is refused too (split it); one over `NOTE_SECONDS` is announced.

The estimates are measured figures, not bounds: the working set of one gain plane
is about `BYTES_PER_POINT_EIG` per grid point with eigenvalues (the
Newton/continuation arrays of every mode, the count's samples) and
`BYTES_PER_POINT_VERDICTS` for verdicts only (measured on 201 x 201 ... 801
x 801 planes: 3.8-3.9 kB and 150-170 B), plus `WORKER_BASE` per worker
process (the interpreter and the libraries).
"""

from __future__ import annotations

import contextlib
import math
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["MAX_WALL_SECONDS", "Estimate", "available_memory", "check_atlas", "check_simulation",
           "check_time", "format_bytes", "format_seconds"]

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


def format_seconds(t: float) -> str:
    if t < 120:
        return f"{t:.0f} s"
    if t < 7200:
        return f"{t / 60:.0f} min"
    if t < 3 * 86400:
        return f"{t / 3600:.1f} h"
    return f"{t / 86400:.0f} days"


@dataclass(frozen=True)
class Estimate:
    """What a run needs: ``per_worker`` bytes in each worker, ``main`` bytes in the
    calling process, ``stored`` bytes of results (in memory, or on disk twice: parts and
    file), ``seconds`` of wall time on its workers (0: not estimated)."""

    per_worker: int
    workers: int
    main: int
    stored: int
    seconds: float = 0.0

    @property
    def memory(self) -> int:
        return self.per_worker * self.workers + self.main


def estimate_sweep(plane_points: int, n_slices: int, eigenvalues: bool, workers: int) -> Estimate:
    """The `Estimate` of a sweep of ``n_slices`` gain planes of ``plane_points``.

    The calling process assembles the whole result in memory (the slices, then the
    stacked arrays of the `SweepResult`, then the file's image): three times the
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
    # results in flight (two per worker), the slices and their stacked arrays, and the
    # file's image in memory while it is written (`hlstab.results.files.hdf5_image`)
    main += 2 * max(1, workers) * slice_stored + 3 * stored
    return Estimate(per_worker, n_workers, main, stored)


#: estimated wall time above which a run is refused (split its grids over several runs, each
#: resumable), and above which it is announced; the atlas's estimate is an upper bound
#: (no early stop), so a refused run would have taken at least a good part of it
MAX_WALL_SECONDS = 6 * 3600.0
NOTE_SECONDS = 600.0
#: CPU seconds per point and integration step of the atlas's batched integrator, for points
#: that run the whole duration (256 points, early stop off, none colliding: 0.89e-6 on the
#: beam's 26-state fit, 0.68e-6 on the lumped guideway; measured on the 2-core project
#: machine under load, so an upper figure; points that collide or stop early cost less)
ATLAS_CPU_PER_POINT_STEP = 1.0e-6
#: bytes per point and history sample of a batch (gap float64 and force float32)
ATLAS_BYTES_PER_SAMPLE = 12
#: bytes of the atlas file per point (nine float64 figures, the int8 outcome)
ATLAS_STORED_PER_POINT = 80
#: CPU seconds per grid point of a linear part (the sweep's figure, with eigenvalues)
LINEAR_CPU_PER_POINT = 7.7e-6


def _where(source: str) -> str:
    return f"{source}: " if source else ""


def _refuse_memory(est: Estimate, source: str, words: tuple[str, str, str]) -> None:
    """Refuse ``est`` if its memory exceeds what is available; ``words`` = (config keys,
    what needs it, how to fix it)."""
    keys, why, fix = words
    avail = available_memory()
    if avail is not None and est.memory > avail:
        from ..errors import UserError

        raise UserError(f"{_where(source)}{keys}: {why} need about {format_bytes(est.memory)} of memory, "
                        f"more than the {format_bytes(avail)} available; {fix}")


def _refuse_time(est: Estimate, source: str, words: tuple[str, str, str],
                 notify: Callable[[str], None] | None) -> None:
    from ..errors import UserError

    keys, why, fix = words
    if est.seconds > MAX_WALL_SECONDS:
        raise UserError(f"{_where(source)}{keys}: {why} would take up to about "
                        f"{format_seconds(est.seconds)} (hlstab starts runs of at most "
                        f"{format_seconds(MAX_WALL_SECONDS)}); {fix}")
    if notify is not None and est.seconds > NOTE_SECONDS:
        notify(f"{why}: up to about {format_seconds(est.seconds)} (estimate)")


def check_time(est: Estimate, source: str, words: tuple[str, str, str],
               notify: Callable[[str], None] | None = None) -> None:
    """Refuse (one line) ``est`` if its wall time exceeds `MAX_WALL_SECONDS`, announce it
    through ``notify`` above `NOTE_SECONDS`; ``words`` = (config keys, what, how to fix)."""
    _refuse_time(est, source, words, notify)


def estimate_atlas(plan: Any, workers: int, piece: int) -> Estimate:
    """The `Estimate` of the atlas ``plan`` (`hlstab.runs.atlas.AtlasPlan`) on ``workers``
    local workers with pieces of ``piece`` points."""
    st = plan.settings
    samples = int(st.duration / st.output_step)
    steps = samples * st.steps_per_output
    gains = plan.axis("Kp").values.size * plan.axis("Kd").values.size
    chain = plan.axis(plan.continuation).values.size if plan.continuation else None
    n_inner, n_slices = plan.n_inner, plan.n_slices
    runs = 2 if chain else 1  # continuation: up and down
    batch = 2 * max(1, n_inner // chain) if chain else min(piece, n_inner)
    part = batch * (samples + 1) * ATLAS_BYTES_PER_SAMPLE + 64 * n_inner
    work = max(part, gains * BYTES_PER_POINT_EIG) + WORKER_BASE
    stored = n_slices * n_inner * runs * ATLAS_STORED_PER_POINT
    cpu = (n_slices * n_inner * runs * steps * ATLAS_CPU_PER_POINT_STEP
           + n_slices * gains * LINEAR_CPU_PER_POINT)
    parallel = max(1, min(workers, n_slices * plan.parts_per_slice))
    main = WORKER_BASE + 2 * stored  # the file's arrays and its image in memory
    if workers <= 1:
        return Estimate(0, 0, main + work, stored, cpu)
    return Estimate(work, workers, main, stored, cpu / parallel)


def check_atlas(plan: Any, workers: int, source: str = "<config>",
                notify: Callable[[str], None] | None = None) -> Estimate:
    """Refuse (one line) an atlas (`hlstab.runs.atlas.AtlasPlan`) whose memory or time would
    not fit, before it starts; announce a long one through ``notify``."""
    st = plan.settings
    samples = st.duration / st.output_step
    if not math.isfinite(samples) or samples > 1e12:
        from ..errors import UserError

        raise UserError(f"{source}: [atlas] duration, output_step: {samples:.3g} samples per "
                        "point is beyond any memory; shorten duration or raise output_step")
    from .atlas import PIECE_POINTS

    magnets = getattr(plan, "n_magnets", 1)
    est = (estimate_atlas(plan, workers, PIECE_POINTS) if magnets == 1
           else estimate_array_atlas(plan, workers))
    what = f"{plan.n_slices * plan.n_inner:,} points of {int(samples):,} samples"
    if magnets > 1:
        what += f" with {magnets} magnets"
    _refuse_memory(est, source, ("[atlas] duration, output_step, Kp, Kd",
                                 f"{what} on {max(1, workers)} worker(s)",
                                 "shorten duration, raise output_step, use fewer workers or "
                                 "fewer gains"))
    _refuse_time(est, source, ("[atlas] Kp, Kd, duration", f"the atlas of {what}",
                               "split the grids over several atlases, or shorten duration"), notify)
    return est


#: the reference solver's memory per step (kernel weights and histories: 2.9-3.5 kB per step
#: measured at 1e5 and 4e5 steps) and its wall time, 24 s at 1e5 steps growing as
#: steps^1.5 (180 s at 4e5; measured on the 2-core project machine under load)
REFERENCE_BYTES_PER_STEP = 3500
REFERENCE_SECONDS_1E5 = 24.0
#: the fast solver's memory per output sample (the series and the solver's dense output)
FAST_BYTES_PER_SAMPLE = 400


def check_simulation(solver: str, duration: float, output_step: float, time_step: float,  # noqa: PLR0913
                     source: str = "<config>", magnets: int = 1) -> Estimate:
    """Refuse (one line) a simulation whose memory or time would not fit; ``magnets``
    several magnets: memory per magnet, the reference solver's time per pair."""
    if not (duration > 0 and output_step > 0 and time_step > 0):
        return Estimate(0, 0, 0, 0)  # the solvers name the bad value
    if solver == "reference":
        steps = duration / min(time_step, output_step)
        est = Estimate(0, 0, WORKER_BASE + int(min(steps, 1e15) * REFERENCE_BYTES_PER_STEP
                                               * magnets * magnets), 0,
                       REFERENCE_SECONDS_1E5 * (steps / 1e5) ** 1.5 * magnets * magnets)
        what = f"the reference solver's {steps:.3g} steps"
        keys = "[simulation] time_step, duration"
        fix = "raise time_step, shorten duration, or use solver = 'fast'"
    else:
        samples = duration / output_step
        est = Estimate(0, 0, WORKER_BASE + int(min(samples, 1e15) * FAST_BYTES_PER_SAMPLE
                                               * magnets), 0)
        what = f"{samples:.3g} output samples"
        keys = "[simulation] output_step, duration"
        fix = "raise output_step or shorten duration"
    _refuse_memory(est, source, (keys, what, fix))
    _refuse_time(est, source, (keys, what, fix), None)
    return est


#: wall seconds per simulated second of one point of an atlas of ``N`` magnets, over ``N^2``:
#: the ``N``-magnet fast solver on two magnets (64 fit states) took 0.23-0.62 s per simulated
#: second at 0.5 c_cr, and a 12 x 12 atlas of 2 s runs at 1.3 c_cr 0.64 s per point and
#: simulated second (measured on the 2-core project machine under load); its work grows
#: with the fit's states (about 32 per magnet) and the Jacobian's size
ARRAY_SECONDS_PER_SIM_SECOND = 0.18
#: wall seconds of one slice's matrix fit per magnet (1.4-5.3 s measured for 2-3 magnets)
ARRAY_FIT_SECONDS = 3.0
#: wall seconds per gain pair of the ``N``-magnet certified count (about 1 ms)
ARRAY_LINEAR_PER_POINT = 1e-3


def estimate_array_atlas(plan: Any, workers: int) -> Estimate:
    """The `Estimate` of the atlas ``plan`` of ``plan.n_magnets > 1`` magnets
    (`hlstab.runs.atlas_array`: one whole fast-solver run per point, no early stop)."""
    st = plan.settings
    n = int(plan.n_magnets)
    samples = int(st.duration / st.output_step)
    gains = plan.axis("Kp").values.size * plan.axis("Kd").values.size
    points = plan.n_slices * plan.n_inner
    work = WORKER_BASE + (samples + 1) * n * FAST_BYTES_PER_SAMPLE + gains * BYTES_PER_POINT_EIG
    stored = points * (ATLAS_STORED_PER_POINT + 2)
    seconds = (points * st.duration * ARRAY_SECONDS_PER_SIM_SECOND * n * n
               + plan.n_slices * (ARRAY_FIT_SECONDS * n + gains * ARRAY_LINEAR_PER_POINT))
    parallel = max(1, min(workers, plan.n_slices * plan.parts_per_slice))
    main = WORKER_BASE + 2 * stored
    if workers <= 1:
        return Estimate(0, 0, main + work, stored, seconds)
    return Estimate(work, workers, main, stored, seconds / parallel)
