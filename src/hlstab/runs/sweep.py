"""Stability sweeps (`hlstab sweep`, ``hlstab.stability_map``) and their HDF5 files.

A sweep is a set of *slices*: one gain plane ``(Kd, Kp)`` at each point of the
outer axes (`.plan`).  Each slice is evaluated by `compute_slice`, a
pure function of the config, the slice index and (along a fixed chain of
speeds) the previous slice's eigenvalues, so a file's bits never depend on the
number of workers, the backend, or where a run was interrupted.

`run_sweep` writes a file through the generic resumable run
(`.engine`): the output is locked for the whole run, every finished slice is
saved at once as a checksummed part in ``OUT.parts/``, and the HDF5 file is
assembled (a `SweepResult`, written by its HDF5 writer)
into a temporary file and renamed only when complete.  `compute_sweep`
computes the same result in memory (no file, no parts).
Both estimate the memory first and refuse what would not fit (`.budget`).
"""

from __future__ import annotations

import contextlib
import hashlib
import threading
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypedDict, Unpack

import numpy as np
from numpy.typing import NDArray

from ..config.schema import Config
from ..errors import ConfigError, ParameterError, UserError
from ..linear.plane import SliceResult, evaluate_slice
from ..model.bridge import Model, build_model
from ..results.files import check_output_path, hdf5_image
from ..results.sweep import SliceStack, SweepResult, sweep_attributes
from ..results.sweepfile import write_sweep_file
from . import budget
from .backends import BACKENDS, Backend, check_jobs, dask_client, execute
from .engine import PartsRun, RunOptions, default_notify, run_with_parts, segments_to_do
from .pages import small_pages
from .plan import Axis, SweepPlan, plan_sweep
from .store import parts_dir

__all__ = ["Axis", "SweepOptions", "SweepPlan", "compute_slice", "compute_sweep", "parts_dir",
           "plan_sweep", "run_sweep", "sweep_result"]

PARTS_FORMAT = 2


# --------------------------------------------------------------------------- one slice


@dataclass(frozen=True)
class SliceJob:
    """The context of `compute_slice` (sent to every worker)."""

    config: Config
    verdicts_only: bool
    key: str  # config_digest: the workers' cache key


_CACHE: dict[str, tuple[SweepPlan, dict[tuple[tuple[str, Any], ...], Model]]] = {}
_CACHE_LOCK = threading.Lock()  # worker threads (backend "threads") share the cache


def compute_slice(job: SliceJob, i: int, previous: NDArray | None) -> tuple[dict[str, NDArray], Any]:
    """The arrays of slice ``i`` and the seed of the next slice of its chain (the
    eigenvalues where they are continued, else ``None``)."""
    with _CACHE_LOCK:
        if job.key not in _CACHE:
            _CACHE.clear()
            _CACHE[job.key] = (plan_sweep(job.config), {})
        plan, models = _CACHE[job.key]
        v_ratio, params = plan.point(i)
        key = tuple(sorted(params.items()))
        if key not in models:
            models[key] = build_model(job.config.with_parameters(params) if params else job.config,
                                      several_magnets=True)
        model = models[key]
    res = evaluate_slice(model, v_ratio, plan.plane, job.config.numerics.to_numerics(),
                         verdicts_only=job.verdicts_only, previous=previous)
    seed = res.eigenvalues if plan.continues(not job.verdicts_only) else None
    return res.arrays(), seed


def _seed_of(continues: bool) -> Callable[[dict[str, NDArray]], Any]:
    return (lambda a: a.get("eigenvalues")) if continues else (lambda a: None)


def config_digest(config: Config, verdicts_only: bool) -> str:
    text = config.to_toml() + f"\nverdicts_only={verdicts_only}\nformat={PARTS_FORMAT}\n"
    return hashlib.sha256(text.encode()).hexdigest()


# --------------------------------------------------------------------------- checks


#: local backends: "auto" picks threads or processes (`local_backend`)
LOCAL_BACKENDS = ("auto", "loky", "threads")


def _check_inputs(config: Config, source: str, backend: str) -> None:
    if backend not in ("auto", *BACKENDS):
        raise ParameterError("backend", f"must be one of auto, {', '.join(BACKENDS)}, got {backend!r}")
    try:
        config.check_sweep()
    except ConfigError as exc:
        raise exc.in_file(source) from None


def check_budget(plan: SweepPlan, verdicts_only: bool, workers: int, source: str,
                 output: Path | None = None) -> budget.Estimate:
    """Refuse (one line, with the estimate and how to split the run) a sweep whose memory
    (or, writing ``output``, disk) would not fit in what the machine has available."""
    eig = not verdicts_only
    est = budget.estimate_sweep(plan.plane_points, plan.n_slices, eig, workers)
    avail = budget.available_memory()
    nkd, nkp = plan.plane.kd.size, plan.plane.kp.size
    fmt = budget.format_bytes
    or_verdicts = "" if verdicts_only else ", or compute verdicts only"
    if avail is not None and est.memory > avail:
        one = budget.estimate_sweep(plan.plane_points, 1, eig, 1)
        if one.memory > avail:
            fit = max(1, int(plan.plane_points * avail / max(one.memory, 1)))
            raise UserError(
                f"{source}: [sweep] Kp, Kd: one gain plane of {nkd} x {nkp} points needs about "
                f"{fmt(one.memory)} of memory, more than the {fmt(avail)} available; split the "
                f"Kp or Kd range over several sweeps of at most about {fit:,} points per plane"
                + or_verdicts)
        alone = budget.estimate_sweep(plan.plane_points, plan.n_slices, eig, 1)
        if alone.memory > avail:
            raise UserError(
                f"{source}: [sweep] v_ratio: {plan.n_slices} gain planes of {nkd} x {nkp} "
                f"points need about {fmt(alone.memory)} of memory to assemble, more than the "
                f"{fmt(avail)} available; split the speeds (and other swept axes) over several "
                "runs" + or_verdicts)
        fit_workers = max(1, int((avail - est.main) // max(est.per_worker, 1)))
        raise UserError(
            f"{source}: [sweep] {workers} workers on gain planes of {nkd} x {nkp} points need "
            f"about {fmt(est.memory)} of memory, more than the {fmt(avail)} available; use at "
            f"most {fit_workers} workers")
    free = budget.available_disk(output) if output is not None else None
    if free is not None and 2 * est.stored > free:
        raise UserError(
            f"{output}: the sweep's results need about {fmt(2 * est.stored)} of disk (parts and "
            f"file), more than the {fmt(free)} free there; split the speeds (and other swept "
            "axes) over several runs")
    return est


# --------------------------------------------------------------------------- in memory

#: CPU seconds per grid point of a slice, with eigenvalues and verdicts only (the published
#: chart set on one core of the project machine: 6.3 s, numba's start-up included, and
#: 0.5 s for 808,020 points)
CPU_PER_POINT = {True: 7.7e-6, False: 0.6e-6}
#: wall seconds until a loky worker process computes (interpreter, imports, the compiled
#: kernels from numba's cache: 0.85-1.3 s measured)
PROCESS_START = 1.0
#: fraction of a slice's CPU time that holds the interpreter lock, with eigenvalues and
#: verdicts only: two threads ran the chart set's eigenvalues 1.68x faster than one (the
#: compiled kernels release the lock), but its verdicts (numpy throughout) 1.9x slower
GIL_FRACTION = {True: 0.2, False: 1.0}


def local_backend(plan: SweepPlan, verdicts_only: bool, jobs: int, magnets: int = 1) -> tuple[str, int]:
    """``(kind, jobs)`` for ``--backend auto`` with up to ``jobs`` local workers: the
    fastest of one worker in this process, ``jobs`` threads and ``jobs`` processes.

    With the run's CPU time ``T`` (estimated from `CPU_PER_POINT`), one worker takes
    ``T``; processes ``PROCESS_START + T / jobs``; threads ``T (f + (1 - f) / jobs)``
    (Amdahl, ``f`` = `GIL_FRACTION`), and never for verdicts only.  The published
    chart set (about 6 s) runs on threads, its verdicts in this process, and a sweep of
    100 such planes on processes.  Several ``magnets`` (`ARRAY_CPU_PER_POINT`, numpy and
    Python throughout: the lock is held) run on processes or in this process."""
    eig = not verdicts_only
    per_point = CPU_PER_POINT[eig] if magnets == 1 else ARRAY_CPU_PER_POINT[eig] * 2.0 ** (magnets - 2)
    cpu = plan.n_slices * plan.plane_points * per_point
    f = GIL_FRACTION[eig] if magnets == 1 else 1.0
    inline = cpu
    processes = PROCESS_START + cpu / jobs
    threads = cpu * (f + (1.0 - f) / jobs) if f < 1.0 else np.inf
    if jobs <= 1 or plan.n_slices <= 1 or inline <= min(processes, threads):
        return "threads", 1  # one worker: in this process
    return ("threads", jobs) if threads <= processes else ("loky", jobs)


def _resolve_jobs(jobs: int) -> int:
    return check_jobs(jobs)


def slice_stack(plan: SweepPlan, verdicts_only: bool) -> SliceStack:
    """The empty `SliceStack` of ``plan``'s slices."""
    return SliceStack((plan.outer, plan.gain_p, plan.gain_d), verdicts_only)


def sweep_result(config: Config, plan: SweepPlan, stack: SliceStack, model: Model) -> SweepResult:
    """The `SweepResult` of the slices in ``stack`` (all of
    ``plan``'s)."""
    dims = (*(ax.name for ax in plan.outer), plan.gain_d.name, plan.gain_p.name)
    physics = {"c_cr": model.critical_speed, "R": model.suspension.R,
               "Kp_min": float(stack.kp_min[0])}
    return stack.result(sweep_attributes(config, dims, physics, stack.verdicts_only))


class SweepOptions(TypedDict, total=False):
    """Keyword options of `run_sweep` and `compute_sweep`.

    ``jobs``: local workers (``-1``: all cores; default 1); ``verdicts_only``: no
    eigenvalues; ``source``: the config's name in messages; ``backend``: ``"auto"``
    (default: threads or processes, whichever is faster for the run's size:
    `local_backend`), ``"threads"``, ``"loky"`` (worker processes) or ``"dask"``
    (with ``scheduler``: the dask scheduler's address); ``resume``,
    ``quiet`` (no progress bar) and ``notify`` (where one-line notes go) for
    `run_sweep` only; ``on_result`` receives the written `SweepResult` (so
    that a caller can report on it without reading the file back); ``inputs``
    (`run_sweep`): files the output must not be (``{"the config file": path}``)."""

    jobs: int
    verdicts_only: bool
    resume: bool
    quiet: bool
    source: str
    backend: str
    scheduler: str | None
    notify: Callable[[str], None]
    on_result: Callable[[SweepResult], None]
    inputs: Mapping[str, Path | str | None] | None


@contextlib.contextmanager
def _backend(options: SweepOptions, plan: SweepPlan, magnets: int = 1) -> Iterator[Backend]:
    """The `Backend` of ``options`` (connected to the dask scheduler if asked;
    ``"auto"``: `local_backend`)."""
    kind = options.get("backend", "auto")
    if kind == "dask":
        with dask_client(options.get("scheduler")) as (client, threads):
            yield Backend("dask", threads, client)
    else:
        jobs = _resolve_jobs(options.get("jobs", 1))
        if kind == "auto":
            kind, jobs = local_backend(plan, options.get("verdicts_only", False), jobs, magnets)
        yield Backend(kind, jobs)


#: CPU seconds per grid point of a slice of two magnets, with eigenvalues and verdicts only
#: (`hlstab.linear.array_plane`: the argument principle at every point, 0.8-1.5 ms, the
#: eigenvalues plane-wide and the Hopf criticality little besides: configs/two-modules.toml,
#: 1250 points, 3.4 s; 2-core project machine under load); ``N`` magnets cost about
#: ``2^(N - 2)`` times as much (the expansion of chi in the gains)
ARRAY_CPU_PER_POINT = {True: 3e-3, False: 1.5e-3}


def check_magnets(config: Config, plan: SweepPlan, options: SweepOptions, workers: int,
                  announce: bool) -> None:
    """A sweep of several magnets: refuse (one line, before any work) a layout that needs a
    magnet to push at one of the slices (speed and parameters), and a run whose estimated
    time on ``workers`` exceeds `hlstab.runs.budget.MAX_WALL_SECONDS` (``announce``: tell
    of a long one through ``options["notify"]``)."""
    source, verdicts_only = options.get("source", "<config>"), options.get("verdicts_only", False)
    notify = options.get("notify", default_notify) if announce else None
    n = config.vehicle.n_magnets
    if n == 1:
        return
    try:
        for i in range(plan.n_slices):
            v_ratio, params = plan.point(i)
            model = build_model(config.with_parameters(params) if params else config, several_magnets=True)
            model.array_steady_state(v_ratio)
    except ConfigError as exc:
        raise exc.in_file(source) from None
    cpu = plan.n_slices * plan.plane_points * ARRAY_CPU_PER_POINT[not verdicts_only] * 2.0 ** (n - 2)
    parallel = max(1, min(workers, plan.n_slices))
    est = budget.Estimate(0, 0, 0, 0, cpu / parallel)
    what = (f"{plan.n_slices} gain planes of {plan.plane_points:,} points with {n} magnets"
            + ("" if verdicts_only else " and eigenvalues"))
    fix = "use fewer or coarser grids" + ("" if verdicts_only else ", or compute verdicts only")
    budget.check_time(est, source, ("[sweep] Kp, Kd, v_ratio", what, fix), notify)


def _prepare(config: Config, options: SweepOptions, path: Path | None) -> tuple[SweepPlan, Model]:
    source, kind = options.get("source", "<config>"), options.get("backend", "auto")
    _check_inputs(config, source, kind)
    plan = plan_sweep(config)
    workers = _resolve_jobs(options.get("jobs", 1)) if kind in LOCAL_BACKENDS else 1
    check_budget(plan, options.get("verdicts_only", False), workers, source, path)
    check_magnets(config, plan, options, workers, announce=path is not None)
    return plan, build_model(config, several_magnets=True)


def compute_sweep(config: Config, **options: Unpack[SweepOptions]) -> SweepResult:
    """Compute ``config``'s sweep in memory (no file, nothing on disk): the
    `SweepResult` whose ``to_hdf5`` writes the file that
    `run_sweep` writes, bit for bit.  ``options``: `SweepOptions`."""
    plan, model = _prepare(config, options, None)
    verdicts_only = options.get("verdicts_only", False)
    job = SliceJob(config, verdicts_only, config_digest(config, verdicts_only))
    segments = segments_to_do(plan.chains(not verdicts_only), set(), lambda i: None)
    stack = slice_stack(plan, verdicts_only)
    with small_pages(), _backend(options, plan, config.vehicle.n_magnets) as backend:
        for i, arrays in execute(compute_slice, job, segments, backend):
            stack.add(i, SliceResult.from_arrays(arrays))
        return sweep_result(config, plan, stack, model)


# --------------------------------------------------------------------------- to a file


def run_sweep(config: Config, path: Path | str, **options: Unpack[SweepOptions]) -> Path:
    """Run the sweep of ``config`` and write the HDF5 file ``path``.

    ``options`` (`SweepOptions`): ``jobs`` parallel workers (local threads or
    processes, ``backend``; ``-1`` = all cores).  With ``backend="dask"`` the slices run on the
    dask.distributed cluster whose scheduler is at ``scheduler``; the file, resume and
    progress behaviour are the same.  Raises `UserError` for unusable input
    (and for an output another run is writing:
    `OutputLocked`); on ``KeyboardInterrupt`` or
    `WorkerLost` the finished slices stay in
    ``PATH.parts`` for ``resume=True``.  ``notify`` receives one-line notes (damaged
    parts recomputed on resume).
    """
    path = check_output_path(Path(path))
    plan, model = _prepare(config, options, path)
    verdicts_only = options.get("verdicts_only", False)
    digest = config_digest(config, verdicts_only)

    # each slice goes into the result as it arrives, while the workers compute the others
    stack = slice_stack(plan, verdicts_only)

    def collect(i: int, arrays: dict[str, NDArray]) -> None:
        stack.add(i, SliceResult.from_arrays(arrays))

    def assemble(tmp: Path, load: Callable[[int], dict[str, NDArray]]) -> None:
        for i in range(plan.n_slices):
            if i not in stack:  # finished by the run this one resumes
                stack.add(i, SliceResult.from_arrays(load(i)))
        # SweepResult.to_hdf5's writer, into the engine's temporary file
        result = sweep_result(config, plan, stack, model)
        hdf5_image(lambda target: write_sweep_file(result, target))(tmp)  # a full disk: one line
        if "on_result" in options:
            options["on_result"](result)

    run = PartsRun("sweep", digest, plan.chains(not verdicts_only), compute_slice,
                   SliceJob(config, verdicts_only, digest),
                   _seed_of(plan.continues(not verdicts_only)), assemble, "speed", collect)
    with small_pages(), _backend(options, plan, config.vehicle.n_magnets) as backend:
        return run_with_parts(run, path, RunOptions(
            backend, options.get("resume", False), options.get("quiet", True),
            options.get("source", "<config>"), options.get("notify", default_notify),
            options.get("inputs")))
