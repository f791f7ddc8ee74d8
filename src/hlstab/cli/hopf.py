"""`hlstab hopf`: the Hopf points of a line of the gain plane, or of one gain pair along speed,
with their criticality (docs/model.md section 11; several magnets: section 14)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..errors import UserError
from .app import ConfigArg, app, fail, load, refuse_same_file, user_errors

__all__ = ["hopf"]


def _gain(flag: str, text: str, unit: str) -> float:
    from ..config.units import UnitError, to_si

    try:
        value = to_si(float(text) if _is_number(text) else text, unit)
    except UnitError as exc:
        fail(f"{flag}: {exc}")
    return value


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@app.command()
@user_errors
def hopf(  # noqa: PLR0913 - typer declares one parameter per command-line option
    config: ConfigArg = None,
    v_ratio: Annotated[
        float | None,
        typer.Option("--v-ratio", help="Speed v/c_cr of the line (with --kp or --kd).",
                     show_default=False),
    ] = None,
    kp: Annotated[
        str | None,
        typer.Option("--kp", help="Kp of the line, e.g. '20 kV/m' (a number is V/m).",
                     show_default=False, metavar="VALUE"),
    ] = None,
    kd: Annotated[
        str | None,
        typer.Option("--kd", help="Kd of the line, e.g. '40 kV*s/m' (a number is V s/m).",
                     show_default=False, metavar="VALUE"),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object in SI units instead of text.")
    ] = False,
    output: Annotated[
        Path | None,
        typer.Option("-o", "--output", help="Also write the result file (HDF5, kind 'hopf').",
                     show_default=False),
    ] = None,
) -> None:
    """Hopf points and their criticality (super- or sub-critical).

    With --v-ratio and one of --kp/--kd: every Hopf point on that line of the gain
    plane at that speed. With --kp and --kd (no --v-ratio): every Hopf crossing of
    that gain pair along speed over the range of [sweep] v_ratio. Per point: the
    gains, omega, ell (the cubic coefficient of dA/dt = mu A + ell A^3), super/sub,
    d(Re lambda)/dKp and /dKd, and the predicted gap amplitude 1 kV/m or 1 kV s/m
    into the side where the cycle exists; a crossing where the equilibrium has other
    unstable eigenvalues says so (its cycle is not stable). A vehicle of several
    magnets ([vehicle] magnets): the points of all its curves, ell for the largest
    gap amplitude, and each magnet's gap amplitude relative to it.
    """
    from ..api import ParameterError, hopf_points
    from ..config.parameters import V_RATIO_RANGE

    if v_ratio is not None and not v_ratio >= 0:
        fail(f"--v-ratio: speeds must be >= 0, got {v_ratio:g}")
    if v_ratio is not None and not v_ratio <= V_RATIO_RANGE.high:
        fail(f"--v-ratio: speeds must be <= {V_RATIO_RANGE.high:g} c_cr, got {v_ratio:g}")
    if v_ratio is not None and (kp is None) == (kd is None):
        fail("--kp/--kd: with --v-ratio give exactly one of them (the line of fixed Kp or Kd)")
    if v_ratio is None and (kp is None or kd is None):
        fail("--v-ratio: give --v-ratio with --kp or --kd (a line), or both --kp and --kd "
             "without --v-ratio (along speed)")
    kp_si = None if kp is None else _gain("--kp", kp, "V/m")
    kd_si = None if kd is None else _gain("--kd", kd, "V*s/m")
    if output is not None:
        refuse_same_file("-o", output, [("config file", config)])
    cfg, _, source = load(config)
    if output is not None:
        from ..results.io import check_output_path

        check_output_path(output)
    try:
        result = hopf_points(cfg, v_ratio=v_ratio, Kp=kp_si, Kd=kd_si)
    except ParameterError as exc:  # the library names parameters; here they are flags
        text = str(exc)
        for name, flag in (("Kp", "--kp"), ("Kd", "--kd"), ("v_ratio", "--v-ratio")):
            if text.startswith(f"{name}: "):
                fail(f"{flag}: {text.removeprefix(f'{name}: ')}")
        name = source if isinstance(config, Path) else "config"
        raise UserError(f"{name}: {text}") from None
    except UserError as exc:
        name = source if isinstance(config, Path) else "config"
        raise UserError(f"{name}: {exc}") from None
    if output is not None:
        from ..results.files import output_lock, remove_stale_temporaries

        with output_lock(output, run=True):  # this run writes it: to_hdf5 passes the lock
            remove_stale_temporaries(output)
            result.to_hdf5(output)
    typer.echo(result.to_json() if as_json else result.summary())
    if output is not None and not as_json:
        typer.echo(f"wrote {output}")
