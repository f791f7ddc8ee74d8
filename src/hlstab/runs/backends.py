"""Execution backends: run a pure per-slice function over chains of slices, in-process,
on local worker threads, on local loky worker processes, or on a dask.distributed
cluster.

Contract (the sweep uses it; the atlas reuses it unchanged):

* ``compute(context, index, seed) -> (arrays, next_seed)`` is a top-level
  (picklable) pure function: ``arrays`` (a ``dict`` of numpy arrays, the part of
  slice ``index``) depends only on ``context``, ``index`` and ``seed``.
* The work is a list of *segments* ``(indices, seed)``: within a segment the
  slices run in order, each receiving the ``next_seed`` of the one before (the
  first receives ``seed``); segments are independent.  Use one-slice segments
  and ``seed=None`` for work without continuation.
* `execute` yields ``(index, arrays)`` for every slice as soon as it is
  finished (not per segment), so the caller saves each part at once.
* With ``kind = "threads"`` ``compute`` must also be thread-safe (the sweep's is: its
  compiled kernels release the GIL and share nothing).

Workers never outlive the run: each loky worker runs a watchdog thread that ends
it when its parent process is gone, however the parent died (SIGKILL included).
On ``KeyboardInterrupt`` (Ctrl-C, or SIGTERM turned into one by
`sigterm_as_interrupt`) the workers are killed and
the exception propagates; a worker that dies (killed, out of memory) ends the run
with `WorkerLost`.  Either way the parts already yielded are safe.  Worker
threads cannot be killed: on an interrupt the queued slices are dropped and the
running ones finish (the process exits when they have).
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from numpy.typing import NDArray

from ..errors import ParameterError, UserError
from .pages import worker_env

__all__ = ["BACKENDS", "Backend", "Compute", "Deferred", "Segment", "WorkerLost", "check_jobs",
           "dask_client", "drive_executor", "execute", "progress_bar"]

BACKENDS = ("loky", "threads", "dask")
Arrays = dict[str, NDArray]
Compute = Callable[[Any, int, Any], tuple[Arrays, Any]]
Segment = tuple[Sequence[int], Any]

#: seconds between a worker's checks that its parent is alive
WATCHDOG_PERIOD = 0.25


class Deferred:
    """A segment's seed computed in the driver only when the segment starts
    (``func(arg)``): e.g. a fit the slices of one speed share, made as they are reached."""

    def __init__(self, func: Callable[[Any], Any], arg: Any) -> None:
        self.func, self.arg = func, arg

    def __call__(self) -> Any:
        return self.func(self.arg)


def resolve(seed: Any) -> Any:
    """The seed itself, or the value of a `Deferred` one."""
    return seed() if isinstance(seed, Deferred) else seed


class WorkerLost(RuntimeError):
    """A worker process died during the run (the finished parts are kept)."""


@dataclass(frozen=True)
class Backend:
    """Where slices run: ``kind`` ``"loky"`` (worker processes) or ``"threads"`` (worker
    threads of this process) with ``jobs`` local workers (1: in this process, inline), or
    ``"dask"`` on the connected ``client`` (``jobs``: its worker threads)."""

    kind: str = "loky"
    jobs: int = 1
    client: Any = None


def check_jobs(jobs: Any) -> int:
    """The number of local workers ``jobs`` asks for (``-1``: every core), or
    `ParameterError` naming ``jobs`` (the CLI maps it to ``--jobs``)."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ParameterError("jobs", f"must be a positive number of workers or -1 (all cores), "
                             f"got {jobs!r}")
    return (os.cpu_count() or 1) if jobs == -1 else jobs


# --------------------------------------------------------------------------- worker side


def _watch_parent(parent: int) -> None:
    while True:
        time.sleep(WATCHDOG_PERIOD)
        if os.getppid() != parent:
            os._exit(1)


def _start_watchdog(parent: int) -> None:
    """Worker initializer: end this process as soon as ``parent`` is gone."""
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True,
                     name="hlstab-parent-watchdog").start()


# --------------------------------------------------------------------------- driver


class _Chains:
    """The segments still to run, with the next index of each running one."""

    def __init__(self, segments: Sequence[Segment]) -> None:
        self.pending = [(list(idx), seed) for idx, seed in segments if len(idx)]
        self.pending.reverse()  # pop() from the end keeps the given order

    def start(self) -> tuple[list[int], Any] | None:
        if not self.pending:
            return None
        indices, seed = self.pending.pop()
        return indices, resolve(seed)


def _run_inline(compute: Compute, context: Any, segments: Sequence[Segment]) -> Iterator[tuple[int, Arrays]]:
    for indices, deferred in segments:
        seed = resolve(deferred)
        for i in indices:
            arrays, seed = compute(context, i, seed)
            yield i, arrays


def execute(compute: Compute, context: Any, segments: Sequence[Segment],
            backend: Backend = Backend()) -> Iterator[tuple[int, Arrays]]:
    """Run ``segments`` (see the module docstring) on ``backend``; yields ``(index,
    arrays)`` as slices finish."""
    if backend.kind not in BACKENDS:
        raise ParameterError("backend", f"must be one of {', '.join(BACKENDS)}, got {backend.kind!r}")
    if backend.kind == "dask":
        yield from _run_dask(compute, context, segments, backend.jobs, backend.client)
    elif backend.jobs <= 1 or (len(segments) <= 1):
        yield from _run_inline(compute, context, segments)
    elif backend.kind == "threads":
        yield from _run_threads(compute, context, segments, backend.jobs)
    else:
        yield from _run_loky(compute, context, segments, backend.jobs)


def drive_executor(executor: Any, work: tuple[Compute, Any], segments: Sequence[Segment],
                   jobs: int, lost: tuple[type[BaseException], ...] = ()) -> Iterator[tuple[int, Arrays]]:
    """Run the chains of ``work = (compute, context)`` on a ``concurrent.futures`` executor of
    ``jobs`` workers (two slices in flight per worker); ``lost`` are the executor's
    dead-worker exceptions, turned into `WorkerLost` wherever the executor raises them: from
    a slice's result, or from the next submission once a worker died in between."""
    from concurrent.futures import FIRST_COMPLETED, wait

    compute, context = work
    chains = _Chains(segments)
    running: dict[Any, tuple[int, list[int]]] = {}
    clean = False
    try:
        def submit(i: int, rest: list[int], seed: Any) -> None:
            try:  # a worker that died since the last result breaks the executor at submit
                fut = executor.submit(compute, context, i, seed)
            except lost as exc:
                raise _lost_or_interrupted(exc) from None
            running[fut] = (i, rest)

        while len(running) < 2 * jobs and (seg := chains.start()) is not None:
            submit(seg[0][0], seg[0][1:], seg[1])
        while running:
            finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for fut in finished:
                i, rest = running.pop(fut)
                try:
                    arrays, seed = fut.result()
                except lost as exc:
                    raise _lost_or_interrupted(exc) from None
                yield i, arrays
                if rest:
                    submit(rest[0], rest[1:], seed)
                elif (seg := chains.start()) is not None:
                    submit(seg[0][0], seg[0][1:], seg[1])
        clean = True
    finally:
        for fut in running:
            fut.cancel()
        if lost:  # loky: kill the workers unless the run ended cleanly
            executor.shutdown(wait=clean, kill_workers=not clean)
        else:  # threads cannot be killed: a running slice finishes, queued ones are dropped
            executor.shutdown(wait=clean, cancel_futures=True)


def _lost_or_interrupted(exc: BaseException) -> BaseException:
    """`WorkerLost` for a dead worker, or the interruption if a signal came first (the
    workers of a Ctrl-C'd terminal die with this process's run: `interrupt_received`)."""
    from ..results.files import Interrupted, interrupt_received

    signum = interrupt_received()
    return Interrupted(signum) if signum is not None else WorkerLost(_worker_lost_reason(exc))


def _run_loky(compute: Compute, context: Any, segments: Sequence[Segment],
              jobs: int) -> Iterator[tuple[int, Arrays]]:
    from joblib.externals.loky import ProcessPoolExecutor
    from joblib.externals.loky.process_executor import BrokenProcessPool, TerminatedWorkerError

    # one BLAS thread per worker, as joblib does: the workers share the cores
    env = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    env.update(worker_env())  # no transparent-hugepage advice (.pages)
    executor = ProcessPoolExecutor(max_workers=jobs, initializer=_start_watchdog,
                                   initargs=(os.getpid(),), env=env)
    yield from drive_executor(executor, (compute, context), segments, jobs,
                      (TerminatedWorkerError, BrokenProcessPool))


def _run_threads(compute: Compute, context: Any, segments: Sequence[Segment],
                 jobs: int) -> Iterator[tuple[int, Arrays]]:
    from concurrent.futures import ThreadPoolExecutor

    executor = ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="hlstab-worker")
    yield from drive_executor(executor, (compute, context), segments, jobs)


def _worker_lost_reason(exc: BaseException) -> str:
    """One line from loky's many: which signal or exit code ended the worker."""
    found = re.search(r"exit codes of the workers are \{([^}]*)\}", str(exc))
    how = f" ({found.group(1).strip()})" if found else ""
    return f"a worker process died{how}, killed or out of memory"


def _run_dask(compute: Compute, context: Any, segments: Sequence[Segment], jobs: int,
              client: Any) -> Iterator[tuple[int, Arrays]]:
    from distributed import as_completed

    if client is None:
        raise UserError("backend dask: no connected dask client")
    chains = _Chains(segments)
    running: dict[Any, tuple[int, list[int]]] = {}
    pool = as_completed()

    def submit(i: int, rest: list[int], seed: Any) -> None:
        fut = client.submit(compute, context, i, seed, pure=False)
        running[fut] = (i, rest)
        pool.add(fut)

    try:
        while len(running) < 2 * max(1, jobs) and (seg := chains.start()) is not None:
            submit(seg[0][0], seg[0][1:], seg[1])
        for fut in pool:
            i, rest = running.pop(fut)
            arrays, seed = fut.result()
            yield i, arrays
            if rest:
                submit(rest[0], rest[1:], seed)
            elif (seg := chains.start()) is not None:
                submit(seg[0][0], seg[0][1:], seg[1])
    finally:
        for fut in running:
            fut.cancel()


@contextlib.contextmanager
def dask_client(scheduler: str | None) -> Iterator[tuple[Any, int]]:
    """Connect to the dask scheduler at ``scheduler``; yields ``(client, worker threads)``."""
    if not scheduler:
        raise ParameterError("scheduler", "backend 'dask' needs the scheduler's address "
                             "(e.g. tcp://host:8786)")
    try:
        from distributed import Client
    except ImportError:
        raise ParameterError("backend", "'dask' needs dask.distributed: "
                             "pip install 'hlstab[dask]'") from None
    try:
        client = Client(scheduler, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ParameterError("scheduler", f"{scheduler}: cannot connect to a dask scheduler "
                             f"({exc})") from None
    try:
        workers = client.scheduler_info().get("workers", {})
        yield client, max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))
    finally:
        client.close()


# --------------------------------------------------------------------------- progress


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(total: int, initial: int, quiet: bool, unit: str = "speed",
                 desc: str = "sweep") -> Any:
    """A tqdm bar on stderr when it is a terminal and not ``quiet``; else a no-op."""
    if quiet or not sys.stderr.isatty():
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit=unit, desc=desc, file=sys.stderr)
