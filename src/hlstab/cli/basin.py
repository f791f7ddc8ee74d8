"""`hlstab basin`: critical-disturbance maps over the [basin] grids (docs/model.md section 13)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import typer

from .app import ConfigArg, app, fail, load, refuse_same_file, user_errors

__all__ = ["basin"]


@app.command()
@user_errors
def basin(  # noqa: PLR0913 - typer declares one parameter per command-line option
    config: ConfigArg = None,
    output: Annotated[Path, typer.Option("-o", "--output", help="Result file (HDF5, kind 'basin').")]
    = Path("basin.h5"),
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Parallel workers (-1: all cores).")] = -1,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue an interrupted basin into the same file.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar or summary.")] = False,
    backend: Annotated[
        str, typer.Option("--backend", help="'loky' (local processes), 'threads' or 'dask'.")
    ] = "loky",
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Address of the dask scheduler (with --backend dask).",
                                 metavar="ADDRESS")
    ] = None,
) -> None:
    """Critical gap offsets (closing and opening) at every linearly stable [basin] grid point.

    Per point the smallest initial gap offset from which the nonlinear run does not return
    to the equilibrium (collision, loss, a cycle, or still unsettled), by a bracketing scan
    up to max_offset and a batched bisection to the tolerance; what the run just past it
    ends in; the linear verdicts and boundaries (with criticality) on the same grid.
    """
    from ..runs.store import parts_dir

    if jobs == 0 or jobs < -1:
        fail(f"--jobs: must be a positive number of workers or -1 (all cores), got {jobs}")
    if backend not in ("loky", "threads", "dask"):
        fail(f"--backend: must be 'loky', 'threads' or 'dask', got {backend!r}")
    refuse_same_file("-o", output, [("config", config)])
    cfg, _, source = load(config)
    from ..results.files import sigterm_as_interrupt

    start = time.perf_counter()
    try:
        with sigterm_as_interrupt():
            path = _run(cfg, output, (jobs, backend, scheduler), resume=resume, quiet=quiet,
                        source=source)
    except KeyboardInterrupt:
        again = " ".join(["hlstab basin", *([str(config)] if config else []), "-o", str(output)])
        typer.echo(f"hlstab: interrupted; finished parts are kept in {parts_dir(output)}. "
                   f"Resume with: {again} --resume", err=True)
        raise typer.Exit(130) from None
    if not quiet:
        from ..results.basin import BasinResult

        res = BasinResult.from_hdf5(path)
        typer.echo(f"wrote {path} in {time.perf_counter() - start:.1f} s; {res.summary()}")


def _run(cfg: Any, output: Path, workers: tuple[int, str, str | None], **options: Any) -> Path:
    """`hlstab.runs.basin.run_basin` on the backend ``workers = (jobs, backend, scheduler)``
    with ``options`` (``resume``, ``quiet``, ``source``)."""
    from ..runs.backends import dask_client
    from ..runs.basin import run_basin

    jobs, backend, scheduler = workers
    if backend == "dask":
        with dask_client(scheduler) as (client, n):
            return run_basin(cfg, output, jobs=n, backend="dask", client=client, **options)
    return run_basin(cfg, output, jobs=jobs, backend=backend, **options)
