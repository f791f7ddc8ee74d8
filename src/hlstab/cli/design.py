"""`hlstab design`: PD gains with a linear decay margin and a critical-disturbance margin over
the [sweep] speeds (docs/model.md section 13)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer

from .app import ConfigArg, app, fail, load, refuse_same_file, user_errors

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
    output: Annotated[Path, typer.Option("-o", "--output", help="Chart of the region (.png, .pdf, .svg).")]
    = Path("design.png"),
    jobs: Annotated[int, typer.Option("--jobs", "-j", help="Parallel workers (-1: all cores).")] = -1,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")] = False,
) -> None:
    """Gains linearly stable with a decay margin at every [sweep] speed whose smaller critical
    offset is at least the disturbance at every speed; the recommended pair (largest
    worst-case critical offset, ties to the larger worst-case decay rate) and its binding
    speed. Critical offsets are computed only where the linear test passes ([basin] run
    settings and search). Exit 1 when no pair qualifies (the failing requirement is named).
    """
    from ..config.units import UnitError, to_si
    from ..results.files import check_output_path, sigterm_as_interrupt
    from ..runs.design import run_design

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
    if output.suffix.lower().lstrip(".") not in ("png", "pdf", "svg"):
        fail(f"-o {output}: the chart must be .png, .pdf or .svg")
    refuse_same_file("-o", output, [("config", config)])
    check_output_path(output)
    cfg, _, source = load(config)
    try:
        with sigterm_as_interrupt():
            res = run_design(cfg, float(dist), margin, jobs=jobs, quiet=quiet or as_json,
                             source=source)
    except KeyboardInterrupt:
        typer.echo("hlstab: interrupted", err=True)
        raise typer.Exit(130) from None
    from ..results.files import atomic_output

    fig = res.plot()
    with atomic_output(output) as tmp:
        fig.savefig(tmp, format=output.suffix.lower().lstrip("."))
    if as_json:
        typer.echo(json.dumps(_finite(res.to_dict()), indent=2, allow_nan=False))
    else:
        typer.echo(res.summary())
        typer.echo(f"wrote {output}")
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
