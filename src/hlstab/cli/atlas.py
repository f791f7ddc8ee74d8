"""`hlstab atlas`: the nonlinear outcome map over the [atlas] grids (docs/model.md section 12)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from .app import ConfigArg, app, check_backend, load, long_run, refuse_same_file, user_errors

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
    the axis runs as a chain up and down (hysteresis). A [vehicle] of several magnets runs
    each point with the N-magnet fast solver (the worst magnet's outcome, and which magnet
    collided); no continuation then.
    """
    from ..runs.atlas import ATLAS_BACKENDS, run_atlas

    check_backend(backend, scheduler, jobs, ATLAS_BACKENDS)
    refuse_same_file("-o", output, [("config file", config)])
    cfg, _, source = load(config)
    start = time.perf_counter()
    with long_run(["hlstab", "atlas", *([config] if config else []), "-o", output], output):
        path = run_atlas(cfg, output, jobs=jobs, resume=resume, quiet=quiet, source=source,
                         backend=backend, scheduler=scheduler,
                         inputs={"the config file": config} if config else {})
    if not quiet:
        from ..results.atlas import AtlasResult

        res = AtlasResult.from_hdf5(path)
        typer.echo(f"wrote {path} in {time.perf_counter() - start:.1f} s; {res.summary()}")
