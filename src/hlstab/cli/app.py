"""The `hlstab` command line (a thin layer: parse, call the library, report).

Every user error (bad config, bad path, bad option) ends with one line on
stderr naming the file, the field and the problem, and exit code 2.
"""

from __future__ import annotations

import functools
import json
import signal
import sys
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from .. import __version__
from ..config.schema import Config, load_config, read_config_file
from ..errors import UserError

F = TypeVar("F", bound=Callable[..., Any])

app = typer.Typer(
    name="hlstab",
    help=(
        "Stability of an electromagnetically suspended vehicle on a flexible guideway "
        "(infinite beam on a viscoelastic foundation, PD-controlled magnet).\n\n"
        "Start with `hlstab info` (the published case) or `hlstab init my.toml`, then "
        "`hlstab sweep my.toml` and `hlstab plot results.h5`. Every command works with no "
        "config: the published Hyperloop case is the built-in default."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


def fail(message: str) -> None:
    """Print one error line and exit with code 2."""
    typer.echo(f"hlstab: error: {message}", err=True)
    raise typer.Exit(2)


def user_errors(func: F) -> F:
    """Turn :class:`UserError` (and friends) into one line on stderr, exit code 2."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except UserError as exc:
            fail(str(exc))

    return wrapper  # type: ignore[return-value]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"hlstab {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = False,
) -> None:
    """Stability charts and time histories for maglev vehicles on flexible guideways."""


ConfigArg = Annotated[
    Path | None,
    typer.Argument(
        help="Config file (TOML or YAML). Omit it for the built-in published case.",
        show_default=False,
    ),
]


def load(path: Path | None) -> tuple[Config, dict[str, Any], str]:
    """The validated config, its raw mapping and a name for messages."""
    if path is None:
        return Config(), {}, "built-in default (the published Hyperloop case)"
    return load_config(path), read_config_file(path), str(path)


@app.command()
@user_errors
def info(
    config: ConfigArg = None,
    v_ratio: Annotated[
        float, typer.Option("--v-ratio", help="Speed v/c_cr for the steady state (default: at rest).")
    ] = 0.0,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object in SI units instead of text.")
    ] = False,
) -> None:
    """Show the parameters (as given and in SI) and the derived quantities.

    Derived: critical speed c_cr, steady current and voltage, Kp_min, coil time
    constant, steady deflections w0_ss and u_ss, and the rigid-guideway
    Routh-Hurwitz verdict for the configured gains.
    """
    from ..cli.info import derived, format_report, parameter_rows

    if v_ratio < 0:
        fail(f"--v-ratio: speeds must be >= 0, got {v_ratio:g}")
    cfg, raw, source = load(config)
    if as_json:
        out = derived(cfg, v_ratio)
        out["parameters"] = {f"{s}.{k}": v for s, k, _, v, _ in parameter_rows(cfg, raw)}
        out["source"] = source
        typer.echo(json.dumps(out, indent=2))
    else:
        typer.echo(format_report(cfg, raw, source, v_ratio))


@app.command()
@user_errors
def init(
    path: Annotated[Path, typer.Argument(help="Where to write the starter config.", show_default=False)],
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")] = False,
) -> None:
    """Write a commented starter config (the published case, every key spelled out)."""
    if path.exists() and not force:
        fail(f"{path}: file exists; use --force to overwrite it")
    if not path.parent.exists():
        fail(f"{path}: directory {path.parent} does not exist")
    text = resources.files("hlstab").joinpath("config/paper.toml").read_text(encoding="utf-8")
    path.write_text(text, encoding="utf-8")
    typer.echo(f"wrote {path}; next: hlstab info {path}")


@app.command()
@user_errors
def sweep(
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
        typer.Option("--backend", help="'loky' (local processes) or 'dask' (a dask.distributed cluster)."),
    ] = "loky",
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

    from ..runs.sweep import parts_dir, run_sweep

    if jobs == 0 or jobs < -1:
        fail(f"--jobs: must be a positive number of workers or -1 (all cores), got {jobs}")
    cfg, _, source = load(config)
    start = time.perf_counter()
    # SIGTERM (kill, a batch scheduler's time limit) ends the sweep like Ctrl-C: the
    # workers are shut down and the finished speeds stay resumable
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        path = run_sweep(cfg, output, jobs=jobs, verdicts_only=verdicts_only, resume=resume,
                         quiet=quiet, source=source, backend=backend, scheduler=scheduler)
    except KeyboardInterrupt:
        again = " ".join(["hlstab sweep", *([str(config)] if config else []), "-o", str(output)])
        typer.echo(
            f"hlstab: interrupted; finished speeds are kept in {parts_dir(output)}. "
            f"Resume with: {again} --resume",
            err=True,
        )
        raise typer.Exit(130) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    if not quiet:
        import h5py
        import numpy as np

        with h5py.File(path, "r") as f:
            ds = f["stability/n_unstable"]
            n = ds[...]
            dims = str(ds.attrs["dims"]).split(",")
            kind = "verdicts only" if verdicts_only else "verdicts and eigenvalues"
        shape = " x ".join(f"{size} {name}" for name, size in zip(dims, n.shape, strict=True))
        typer.echo(
            f"wrote {path}: {shape} ({kind}) in "
            f"{time.perf_counter() - start:.1f} s; unstable {np.mean(n > 0):.1%}, marginal "
            f"{np.mean(n < 0):.2%} of points; R = {cfg.magnet.R:g} ohm"
        )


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

    from ..results.io import check_output_path
    from ..runs.simulation import run_simulation

    if solver is not None and solver not in ("fast", "reference"):
        fail(f"--solver: must be 'fast' or 'reference', got {solver!r}")
    cfg, _, source = load(config)
    check_output_path(output)
    if csv is not None:
        check_output_path(csv)
        if csv.resolve() == output.resolve():
            fail(f"--csv: {csv} is also the HDF5 output file")
    if solver is not None:
        cfg = cfg.model_copy(update={"simulation": cfg.simulation.model_copy(update={"solver": solver})})
    start = time.perf_counter()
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


@app.command()
@user_errors
def plot(
    results: Annotated[
        Path,
        typer.Argument(help="An hlstab result file (sweep or simulation).", show_default=False,
                       metavar="RESULTS"),
    ],
    output: Annotated[
        Path | None,
        typer.Option(
            "-o", "--output",
            help="Chart file: .png, .pdf or .svg (default: RESULTS with suffix .png beside it).",
            show_default=False, metavar="OUT",
        ),
    ] = None,
    speeds: Annotated[
        list[str] | None,
        typer.Option(
            "--speeds",
            metavar="V[,V...]|A:B",
            help=(
                "Gain-plane sweeps: the speeds to chart, by v/c_cr (nearest grid speed): "
                "'0.5,1.3', a range '1.2:2' or repeated options. Default: all."
            ),
            show_default=False,
        ),
    ] = None,
    layout: Annotated[
        str | None,
        typer.Option(
            "--layout",
            metavar="panels|overlay",
            help=(
                "Gain-plane sweeps: 'panels' (one chart per speed, default) or 'overlay' "
                "(boundaries of many speeds on one axes, split at 1.1 c_cr). A sweep over "
                "guideway_model: 'overlay' (default) compares the models on one axes per speed."
            ),
            show_default=False,
        ),
    ] = None,
    field: Annotated[
        str | None,
        typer.Option(
            "--field",
            metavar="verdict|abscissa",
            help=(
                "Gain-plane panels: 'verdict' (grey = unstable, default) or 'abscissa' "
                "(spectral abscissa, diverging colours centred on zero)."
            ),
            show_default=False,
        ),
    ] = None,
    axes: Annotated[
        str | None,
        typer.Option(
            "--axes",
            metavar="X,Y",
            help=(
                "Sweeps: chart n_unstable over any two axes of the file, e.g. 'v_ratio,kd' or "
                "'v_ratio,guideway_model'; fix every other axis with --at."
            ),
            show_default=False,
        ),
    ] = None,
    at: Annotated[
        list[str] | None,
        typer.Option(
            "--at",
            metavar="NAME=VALUE",
            help=(
                "Fix an axis of a sweep at its nearest grid value (SI, as in the file: "
                "'kp=20e3', 'guideway_model=beam'); repeat for several. With --axes: every "
                "axis not charted that has several values."
            ),
            show_default=False,
        ),
    ] = None,
) -> None:
    """Chart a result file; the chart follows the file's kind.

    Gain-plane sweep: stability charts per speed (or overlaid boundaries).
    Sweep over guideway_model: the models compared, one axes per speed.
    Speed sweep at one gain pair: eigenvalues versus v/c_cr. Simulation: time
    histories and a phase portrait. --axes X,Y: n_unstable over any two axes.
    Plotting only reads the file.
    """
    from ..plot.choose import plot_file
    from ..plot.options import OptionError

    try:
        out = plot_file(results, output, speeds=speeds, layout=layout, field=field, axes=axes,
                        at=at)
    except OptionError as exc:  # the library names the parameter; the CLI names its flag
        raise UserError(exc.cli_message()) from None
    typer.echo(f"wrote {out}")


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def main() -> None:
    """Entry point of the `hlstab` console script."""
    try:
        app()
    except KeyboardInterrupt:  # pragma: no cover - interactive
        typer.echo("hlstab: interrupted", err=True)
        sys.exit(130)


from . import hopf as _hopf  # noqa: E402,F401  (registers `hlstab hopf`)
