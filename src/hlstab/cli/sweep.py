"""`hlstab sweep`: certified stability over the [sweep] grids; writes HDF5."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ..errors import ConfigError
from .app import ConfigArg, app, check_backend, load, long_run, refuse_same_file, user_errors

if TYPE_CHECKING:  # pragma: no cover - typing only
    from ..results.sweep import SweepResult

__all__ = ["sweep"]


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

    from ..runs.backends import BACKENDS
    from ..runs.sweep import run_sweep

    check_backend(backend, scheduler, jobs, ("auto", *BACKENDS))
    refuse_same_file("-o", output, [("config file", config)])
    cfg, _, source = load(config)
    try:
        cfg.check_sweep()
    except ConfigError as exc:
        raise exc.in_file(source) from None
    start = time.perf_counter()
    written: list[SweepResult] = []
    command: list[str | Path] = ["hlstab", "sweep", *([config] if config else []), "-o", output,
               *(["--verdicts-only"] if verdicts_only else [])]
    with long_run(command, output):
        path = run_sweep(cfg, output, jobs=jobs, verdicts_only=verdicts_only, resume=resume,
                         quiet=quiet, source=source, backend=backend, scheduler=scheduler,
                         on_result=written.append,
                         inputs={"the config file": config} if config else None)
    if not quiet:  # from the result the sweep wrote, without reading the file back
        typer.echo(f"wrote {path}: {written[-1].summary(time.perf_counter() - start)}")
