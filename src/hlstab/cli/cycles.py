"""`hlstab cycles`: branches of periodic orbits from the Hopf points of a line
(docs/model.md section 13)."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated

import typer

from ..errors import UserError
from .app import ConfigArg, app, fail, load, refuse_same_file, user_errors

__all__ = ["cycles"]


def _value(flag: str, text: str | None, unit: str) -> float | None:
    from ..config.units import UnitError, to_si

    if text is None:
        return None
    try:
        return float(to_si(float(text) if _is_number(text) else text, unit))
    except (UnitError, ValueError) as exc:
        fail(f"{flag}: {exc}")
    return None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@app.command()
@user_errors
def cycles(  # noqa: PLR0913 - typer declares one parameter per command-line option
    config: ConfigArg = None,
    v_ratio: Annotated[float | None, typer.Option("--v-ratio", help="Speed v/c_cr (fixed, unless "
                                                  "--along v_ratio).", show_default=False)] = None,
    kp: Annotated[str | None, typer.Option("--kp", metavar="VALUE", show_default=False,
                                           help="Kp, e.g. '20 kV/m' (a number is V/m).")] = None,
    kd: Annotated[str | None, typer.Option("--kd", metavar="VALUE", show_default=False,
                                           help="Kd, e.g. '40 kV*s/m' (a number is V s/m).")] = None,
    along: Annotated[str, typer.Option("--along", metavar="Kd|Kp|v_ratio",
                                       help="The continued parameter.")] = "Kd",
    start: Annotated[str, typer.Option("--from", metavar="hopf|cycle",
                                       help="Start at the line's Hopf points, or at the cycle "
                                       "hlstab simulate settles on at the point (needs --v-ratio, "
                                       "--kp and --kd; two branches, both ways).")] = "hopf",
    to: Annotated[str | None, typer.Option("--to", metavar="VALUE", show_default=False,
                                           help="End the branches where the parameter passes this "
                                           "value (units as for --kp/--kd, v/c_cr for v_ratio).")] = None,
    harmonics: Annotated[int, typer.Option("--harmonics", help="Harmonics of the balance.")] = 12,
    max_points: Annotated[int, typer.Option("--max-points", help="Points per branch at most.")] = 200,
    output: Annotated[Path | None, typer.Option("-o", "--output", show_default=False,
                                                help="Also write the result file (HDF5, kind "
                                                "'cycles').")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object in SI units.")] = False,
) -> None:
    """Periodic orbits, stable and unstable, continued from the Hopf points of a line.

    --along Kd with --v-ratio and --kp (or --along Kp with --kd; --along v_ratio with
    --kp and --kd). Harmonic balance with the exact receptance, the current clamp as a
    complementarity, Floquet multipliers by Hill's method. Per point: the parameter,
    amplitude, period, minimum gap, share of the period with I = 0, stability and the
    largest multipliers; special points: hopf, fold, period_doubling, neimark_sacker,
    clamp_onset, grazing.
    """
    from ..results.cyclesrun import ALONG, CyclesQuery, compute_cycles
    from ..results.files import output_lock, remove_stale_temporaries
    from ..results.io import check_output_path

    if along not in ALONG or along in ("kp", "kd"):
        fail(f"--along: must be 'Kd', 'Kp' or 'v_ratio', got {along!r}")
    if start not in ("hopf", "cycle"):
        fail(f"--from: must be 'hopf' or 'cycle', got {start!r}")
    p = ALONG[along]
    need: tuple[str, ...] = {"kd": ("--v-ratio", "--kp"), "kp": ("--v-ratio", "--kd"),
                             "v": ("--kp", "--kd")}[p]
    if start == "cycle":
        need = ("--v-ratio", "--kp", "--kd")
    given = {"--v-ratio": v_ratio, "--kp": kp, "--kd": kd}
    for flag in need:
        if given[flag] is None:
            fail(f"{flag}: needed with --along {along}")
    to_unit = {"kd": "V*s/m", "kp": "V/m", "v": ""}[p]
    q = CyclesQuery(along=along, v_ratio=v_ratio, kp=_value("--kp", kp, "V/m"),
                    kd=_value("--kd", kd, "V*s/m"), start=start,
                    to=(_value("--to", to, to_unit) if to_unit else _value("--to", to, "")),
                    harmonics=harmonics, max_points=max_points)
    try:
        q.check()
    except UserError as exc:
        name = str(exc).split(":")[0].replace("_", "-")
        fail(f"--{name}: {str(exc).split(':', 1)[1].strip()}")
    if output is not None:
        refuse_same_file("-o", output, [("config file", config)])
        check_output_path(output)
    cfg, _, source = load(config)
    with contextlib.ExitStack() as stack:
        if output is not None:
            stack.enter_context(output_lock(output))
            remove_stale_temporaries(output)
        try:
            if start == "cycle":
                from ..api import cycles as run_cycles

                result = run_cycles(cfg, along=along, v_ratio=v_ratio, kp=q.kp, kd=q.kd,
                                    start=start, to=q.to, harmonics=harmonics, max_points=max_points)
            else:
                result = compute_cycles(cfg, q)
        except UserError as exc:
            raise UserError(f"{source}: {exc}") from None
        if output is not None:
            result.to_hdf5(output)
    typer.echo(result.to_json() if as_json else result.summary())
    if output is not None and not as_json:
        typer.echo(f"wrote {output}")
