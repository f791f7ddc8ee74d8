"""`hlstab atlas`: the nonlinear outcome map over the [atlas] grids (docs/model.md section 12)."""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Annotated

import typer

from .app import ConfigArg, app, fail, load, user_errors
from .sweep import _raise_interrupt

__all__ = ["atlas"]


@app.command()
@user_errors
def atlas(  # noqa: PLR0913 - typer declares one parameter per command-line option
    config: ConfigArg = None,
    output: Annotated[Path, typer.Option("-o", "--output", help="Result file (HDF5, kind 'atlas').")]
    = Path("atlas.h5"),
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Parallel workers (-1: all cores).")] = -1,
    resume: Annotated[
        bool, typer.Option("--resume", help="Continue an interrupted atlas into the same file.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar or summary.")] = False,
    backend: Annotated[
        str, typer.Option("--backend",
                          help="'loky' (local processes) or 'dask' (a dask.distributed cluster).")
    ] = "loky",
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", help="Address of the dask scheduler (with --backend dask).",
                                 metavar="ADDRESS")
    ] = None,
) -> None:
    """Nonlinear outcome at every [atlas] grid point: decays, limit cycle, collision, lost.

    Runs the nonlinear model (current clamp, collision, optional voltage limit) from the
    perturbation at every (v/c_cr, Kp, Kd, offsets) point with the batched integrator, and
    stores per point the outcome, the limit cycle's amplitude, period, mean and minimum
    gap, maximum force and current-off share, the collision time and impact speed, plus
    the linear verdicts and boundaries on the same grid. With [atlas] continuation = "Kd"
    the axis runs as a chain up and down (hysteresis).
    """
    from ..runs.atlas import run_atlas
    from ..runs.store import parts_dir

    if jobs == 0 or jobs < -1:
        fail(f"--jobs: must be a positive number of workers or -1 (all cores), got {jobs}")
    cfg, _, source = load(config)
    start = time.perf_counter()
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        path = run_atlas(cfg, output, jobs=jobs, resume=resume, quiet=quiet, source=source,
                         backend=backend, scheduler=scheduler)
    except KeyboardInterrupt:
        again = " ".join(["hlstab atlas", *([str(config)] if config else []), "-o", str(output)])
        typer.echo(f"hlstab: interrupted; finished parts are kept in {parts_dir(output)}. "
                   f"Resume with: {again} --resume", err=True)
        raise typer.Exit(130) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    if not quiet:
        from ..results.atlas import AtlasResult

        res = AtlasResult.from_hdf5(path)
        typer.echo(f"wrote {path} in {time.perf_counter() - start:.1f} s; {res.summary()}")
