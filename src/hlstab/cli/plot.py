"""`hlstab plot`: chart a result file (the chart follows the file's kind)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..errors import UserError
from .app import app, fail, same_file, user_errors

__all__ = ["plot"]


@app.command()
@user_errors
def plot(  # noqa: PLR0913 - typer declares one parameter per command-line option
    results: Annotated[
        Path,
        typer.Argument(help="An hlstab result file of any kind (sweep, simulation, atlas, hopf, "
                       "cycles, basin, design).", show_default=False, metavar="RESULTS"),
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
                "axis not charted that has several values. Cycles files: branch=B, point=K "
                "(the orbit drawn)."
            ),
            show_default=False,
        ),
    ] = None,
    cycles: Annotated[
        Path | None,
        typer.Option(
            "--cycles",
            metavar="CYCLES.h5",
            help=("Gain-plane charts and basin maps: draw the folds of cycles of this "
                  "`hlstab cycles` file (where the bistable band ends) on the panels of their "
                  "speed; its fold curves (--fold-curve) whole, the band down to the Hopf "
                  "boundary hatched."),
            show_default=False,
        ),
    ] = None,
    atlas: Annotated[
        Path | None,
        typer.Option(
            "--atlas",
            metavar="ATLAS.h5",
            help=("Cycles files: draw the settled cycles of this `hlstab atlas` file on the "
                  "bifurcation diagram (its points on the branch's line: same speed and fixed "
                  "gain, every offset that ends in a limit cycle)."),
            show_default=False,
        ),
    ] = None,
) -> None:
    """Chart a result file; the chart follows the file's kind.

    Gain-plane sweep: stability charts per speed (or overlaid boundaries).
    Sweep over guideway_model: the models compared, one axes per speed.
    Speed sweep at one gain pair: eigenvalues versus v/c_cr. Simulation: time
    histories and a phase portrait. Cycles: the bifurcation diagram, the multipliers and
    one period of the orbit at --at branch=B --at point=K (default: the first branch's
    last point), with --atlas the settled cycles of an atlas on top. --axes X,Y: n_unstable over any two axes.
    Plotting only reads the file.
    """
    from ..plot.options import OptionError
    from ..results.charts import plot_file

    if results.is_dir():
        fail(f"{results}: is a directory, not a result file")
    if output is not None and same_file(output, results):
        fail(f"{output}: the output would overwrite the result file")
    for flag, given in (("--cycles", cycles), ("--atlas", atlas)):
        if given is not None and same_file(output or results.with_suffix(".png"), given):
            fail(f"{flag} {given}: the chart would overwrite this input")

    try:
        out = plot_file(results, output, speeds=speeds, layout=layout, field=field, axes=axes,
                        at=at, cycles=cycles, atlas=atlas)
    except OptionError as exc:  # the library names the parameter; the CLI names its flag
        raise UserError(exc.cli_message()) from None
    typer.echo(f"wrote {out}")
