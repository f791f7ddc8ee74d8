"""`hlstab design`: PD gains with a linear decay margin and a critical-disturbance margin over
the [sweep] speeds (docs/model.md section 13)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer

from .app import ConfigArg, app, fail, load, long_run, refuse_same_file, user_errors

__all__ = ["design"]


@app.command()
@user_errors
def design(  # noqa: PLR0913 - typer declares one parameter per command-line option
    config: ConfigArg = None,
    disturbance: Annotated[str, typer.Option(
        "--disturbance", help="Required critical offset (gap closing and opening), e.g. '3 mm'.",
        show_default=False)] = "",
    decay_margin: Annotated[str, typer.Option(
        "--decay-margin", help="Required linear decay rate at every speed (1/s): spectral abscissa "
        "below minus this.")] = "0.5",
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON (SI).")] = False,
    output: Annotated[Path, typer.Option(
        "-o", "--output", help="Result file (HDF5, kind 'design'; chart it with hlstab plot), or "
        "a chart only (.png, .pdf, .svg).")] = Path("design.h5"),
    chart: Annotated[Path | None, typer.Option(
        "--chart", help="Also write the chart of the region (.png, .pdf, .svg).", metavar="FILE",
        show_default=False)] = None,
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Parallel workers (-1: all cores).")] = -1,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Continue an interrupted design into the same output (same config, "
        "disturbance and margin).")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")] = False,
) -> None:
    """Gains linearly stable with a decay margin at every [sweep] speed whose smaller critical
    offset is at least the disturbance at every speed; the recommended pair (largest
    worst-case critical offset, ties to the larger worst-case decay rate) and its binding
    speed. Critical offsets are computed only where the linear test passes ([basin] run
    settings and search). Finished speeds are kept in OUT.parts/ while it runs (--resume
    after Ctrl-C, a kill or a full disk). Exit 1 when no pair qualifies (the failing
    requirement is named; the file is still written).
    """
    from ..config.units import UnitError, to_si
    from ..results.files import check_output_path
    from ..runs.design import CHART_SUFFIXES, RESULT_SUFFIXES, run_design

    if not disturbance:
        fail("--disturbance: required, e.g. --disturbance '3 mm'")
    try:
        dist = to_si(disturbance, "m")
    except (UnitError, ValueError) as exc:
        fail(f"--disturbance: {exc}")
    try:
        margin = float(to_si(decay_margin, "1/s"))
    except (UnitError, ValueError) as exc:
        fail(f"--decay-margin: {exc}")
    if jobs == 0 or jobs < -1:
        fail(f"--jobs: must be a positive number of workers or -1 (all cores), got {jobs}")
    refuse_same_file("-o", output, [("config", config)])
    if output.suffix.lower() not in RESULT_SUFFIXES + CHART_SUFFIXES:
        fail(f"-o {output}: must be a result file (.h5) or a chart (.png, .pdf, .svg)")
    if chart is not None:
        if chart.suffix.lower() not in CHART_SUFFIXES:
            fail(f"--chart {chart}: the chart must be .png, .pdf or .svg")
        refuse_same_file("--chart", chart, [("output (-o)", output), ("config", config)])
    check_output_path(output)
    cfg, _, source = load(config)
    command: list[str | Path] = ["hlstab", "design", *([config] if config else []),
                                 "--disturbance", disturbance, "--decay-margin", decay_margin,
                                 "-o", output]
    if chart is not None:
        command += ["--chart", chart]
    with long_run(command, output):
        res = run_design(cfg, float(dist), margin, output, jobs=jobs, quiet=quiet or as_json,
                         source=source, resume=resume,
                         inputs={"the config file": config} if config else {}, chart=chart)
    if as_json:
        typer.echo(json.dumps(_finite(res.to_dict()), indent=2, allow_nan=False))
    else:
        typer.echo(res.summary())
        typer.echo(f"wrote {output}" + (f" and {chart}" if chart else ""))
    if res.recommended is None:
        raise typer.Exit(1)


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` (strict JSON)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
