"""`hlstab sweep`: certified stability over the [sweep] grids; writes HDF5."""

from __future__ import annotations

import shlex
import signal
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ..errors import ConfigError
from .app import ConfigArg, app, fail, load, refuse_same_file, user_errors

if TYPE_CHECKING:  # pragma: no cover - typing only
    from ..results.sweep import SweepResult

__all__ = ["sweep"]


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


@app.command()
@user_errors
def sweep(  # noqa: PLR0913 - typer declares one parameter per command-line option
    config: ConfigArg = None,
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Result file (HDF5).")
    ] = Path("results.h5"),
    jobs: Annotated[
        int, typer.Option("--jobs", "-j", help="Parallel workers (-1: all cores).")
    ] = -1,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue an interrupted sweep into the same file.")
    ] = False,
    verdicts_only: Annotated[
        bool,
        typer.Option("--verdicts-only", help="Only n_unstable and the boundaries (no eigenvalues)."),
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar or summary.")] = False,
    backend: Annotated[
        str,
        typer.Option("--backend", help="'auto' (local threads for short runs, processes for long "
                     "ones), 'threads', 'loky' (local processes) or 'dask' (a dask.distributed "
                     "cluster)."),
    ] = "auto",
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="Address of the dask scheduler (with --backend dask).",
                     metavar="ADDRESS"),
    ] = None,
) -> None:
    """Certified stability over the [sweep] grids of v/c_cr, Kp and Kd; writes HDF5.

    For each speed: the number of unstable eigenvalues at every (Kp, Kd) by the
    argument principle (-1 = marginal), the eigenvalues and spectral abscissa,
    the exact D-decomposition boundary curves and the branch points. With no
    CONFIG the published chart set runs (20 speeds x 201 x 201 gains).
    """
    import time

    from ..runs.backends import BACKENDS, WorkerLost
    from ..runs.sweep import parts_dir, run_sweep

    if jobs == 0 or jobs < -1:
        fail(f"--jobs: must be a positive number of workers or -1 (all cores), got {jobs}")
    if backend not in ("auto", *BACKENDS):
        fail(f"--backend: must be one of auto, {', '.join(BACKENDS)}, got {backend!r}")
    if scheduler is not None and backend != "dask":
        fail(f"--scheduler {scheduler}: applies only with --backend dask (the backend is {backend})")
    refuse_same_file("-o", output, [("config file", config)])
    cfg, _, source = load(config)
    try:
        cfg.check_sweep()
    except ConfigError as exc:
        raise exc.in_file(source) from None
    start = time.perf_counter()
    # SIGTERM (kill, a batch scheduler's time limit) ends the sweep like Ctrl-C: the
    # workers are shut down and the finished speeds stay resumable
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    written: list[SweepResult] = []
    try:
        path = run_sweep(cfg, output, jobs=jobs, verdicts_only=verdicts_only, resume=resume,
                         quiet=quiet, source=source, backend=backend, scheduler=scheduler,
                         on_result=written.append)
    except (KeyboardInterrupt, WorkerLost) as exc:
        again = shlex.join(["hlstab", "sweep", *([str(config)] if config else []), "-o", str(output)])
        what = "interrupted" if isinstance(exc, KeyboardInterrupt) else f"error: {exc}"
        typer.echo(
            f"hlstab: {what}; finished speeds are kept in {parts_dir(output)}. "
            f"Resume with: {again} --resume",
            err=True,
        )
        raise typer.Exit(130 if isinstance(exc, KeyboardInterrupt) else 1) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    if not quiet:  # from the result the sweep wrote, without reading the file back
        typer.echo(f"wrote {path}: {written[-1].summary(time.perf_counter() - start)}")
