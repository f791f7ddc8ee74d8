"""`hlstab simulate`: one nonlinear time history of the [simulation] case; writes HDF5 (and CSV)."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated

import typer

from ..errors import UserError
from .app import ConfigArg, app, fail, load, refuse_same_file, user_errors

__all__ = ["simulate"]


@app.command()
@user_errors
def simulate(
    config: ConfigArg = None,
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Result file (HDF5, kind 'simulation').")
    ] = Path("run.h5"),
    csv: Annotated[
        Path | None,
        typer.Option("--csv", help="Also write the time series as a CSV table.", show_default=False,
                     metavar="FILE"),
    ] = None,
    solver: Annotated[
        str | None,
        typer.Option("--solver", metavar="fast|reference",
                     help="Override [simulation] solver.", show_default=False),
    ] = None,
) -> None:
    """Nonlinear time history of the [simulation] case; writes HDF5 (and CSV).

    Starts from the steady state at v_ratio with the configured gap, velocity
    and current offsets. The fast solver (default) integrates one ODE with a
    stable rational fit of the guideway; the reference solver the exact
    convolution. The current never reverses; a collision stops the run. Prints
    the outcome (decays, limit_cycle, grows, collision), the final cycle's
    amplitude and period, the fit error and R.
    """
    import time

    from ..results.files import check_output_path, interruptible, output_lock
    from ..runs.simulation import run_simulation

    if solver is not None and solver not in ("fast", "reference"):
        fail(f"--solver: must be 'fast' or 'reference', got {solver!r}")
    refuse_same_file("-o", output, [("config file", config)])
    if csv is not None:
        refuse_same_file("--csv", csv, [("config file", config), ("HDF5 output file (-o)", output)])
    cfg, _, source = load(config)
    check_output_path(output)
    if csv is not None:
        check_output_path(csv)
    if solver is not None:
        cfg = cfg.model_copy(update={"simulation": cfg.simulation.model_copy(update={"solver": solver})})
    start = time.perf_counter()
    # one run per output, as for sweeps (run=True: this run's writers then pass the lock);
    # SIGINT and SIGTERM end it with one line, exit 130 and 143, no temporary left
    with contextlib.ExitStack() as stack:
        stack.enter_context(interruptible())
        for path in (output, csv):
            if path is not None:
                stack.enter_context(output_lock(path, run=True))
        try:
            result = run_simulation(cfg)
        except UserError as exc:  # name the config in the one-line message
            raise UserError(f"{source}: {exc}") from None
        result.save(output, cfg)
        written = str(output)
        if csv is not None:
            result.to_csv(csv)
            written += f" and {csv}"
    typer.echo(f"wrote {written} in {time.perf_counter() - start:.1f} s; {result.summary_line()}")
