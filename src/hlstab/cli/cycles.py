"""`hlstab cycles`: branches of periodic orbits from the Hopf points of a line
(docs/model.md section 13)."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ..errors import UserError
from .app import ConfigArg, app, fail, load, refuse_same_file, user_errors

if TYPE_CHECKING:  # pragma: no cover - typing only
    from ..config.schema import Config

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
    v_ratio: Annotated[float | None, typer.Option(
        "--v-ratio", show_default=False,
        help="Speed v/c_cr (default: [cycles] v_ratio, else [simulation] v_ratio).")] = None,
    kp: Annotated[str | None, typer.Option("--kp", metavar="VALUE", show_default=False,
                                           help="Kp, e.g. '20 kV/m' (a number is V/m; default "
                                           "[control] Kp).")] = None,
    kd: Annotated[str | None, typer.Option("--kd", metavar="VALUE", show_default=False,
                                           help="Kd, e.g. '40 kV*s/m' (a number is V s/m; "
                                           "default [control] Kd).")] = None,
    along: Annotated[str | None, typer.Option("--along", metavar="Kd|Kp|v_ratio|AXIS", show_default=False,
                                              help="The continued parameter (default [cycles] "
                                              "along: Kd); or a [sweep] physical axis (R, M, C, "
                                              "gap, EI, ...) at both gains, by harmonic balance "
                                              "(--from hopf: the Hopf points between the "
                                              "config's value and --to).")] = None,
    start: Annotated[str | None, typer.Option(
        "--from", metavar="hopf|cycle", show_default=False,
        help="Start at the line's Hopf points, or at the cycle hlstab simulate settles on at "
        "the point (two branches, both ways). Default [cycles] start: hopf.")] = None,
    to: Annotated[str | None, typer.Option("--to", metavar="VALUE", show_default=False,
                                           help="End the branches on this value (the last point "
                                           "is the orbit there; units as for --kp/--kd, v/c_cr for v_ratio; "
                                           "along a physical axis its unit, e.g. '7 ohm': with "
                                           "--from hopf needed, the far end of the range "
                                           "scanned for Hopf points).")] = None,
    method: Annotated[str | None, typer.Option(
        "--method", metavar="auto|harmonic_balance|shooting", show_default=False,
        help="Periodic-orbit method: auto (harmonic balance while the cycle is smooth, shooting "
        "from the clamp onset on), harmonic_balance, or shooting (along Kp or Kd only). "
        "Default [cycles] method: auto.")] = None,
    harmonics: Annotated[int | None, typer.Option("--harmonics", show_default=False,
                                                  help="Harmonics of the balance (default "
                                                  "[cycles] harmonics: 12).")] = None,
    max_points: Annotated[int | None, typer.Option("--max-points", show_default=False,
                                                   help="Points per branch at most (default "
                                                   "[cycles] max_points: 200).")] = None,
    output: Annotated[Path | None, typer.Option("-o", "--output", show_default=False,
                                                help="Also write the result file (HDF5, kind "
                                                "'cycles').")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object in SI units.")] = False,
    # ---- the fold curve (its own block: --fold-curve, --fold-to, --fold-points) ----
    fold_curve: Annotated[bool, typer.Option(
        "--fold-curve", help="Along Kd: also follow the first fold of every branch in Kp (the "
        "fold curve in the gain plane, where the bistable band ends); stored in the file.")] = False,
    fold_to: Annotated[str | None, typer.Option(
        "--fold-to", metavar="VALUE", show_default=False,
        help="End the fold curve at this Kp (one direction; default: both, within "
        "[Kp_min, 4 Kp]).")] = None,
    fold_points: Annotated[int, typer.Option(
        "--fold-points", help="Fold-curve points a direction at most.")] = 50,
) -> None:
    """Periodic orbits, stable and unstable, continued from the Hopf points of a line.

    --along Kd at the speed and Kp (flags, else [cycles]/[simulation] v_ratio and
    [control] Kp), --along Kp at Kd, --along v_ratio at both gains, --along a
    physical [sweep] axis (R, M, gap, EI, ...) at both gains and the speed ratio
    (from the Hopf points between the config's value and --to, or --from cycle). --method auto
    (default): harmonic balance with the exact receptance (Floquet multipliers by Hill's
    method) while the cycle is smooth, shooting on the fast solver's ODE (saltation
    matrices at the clamp, multipliers from the monodromy) from the clamp onset on;
    each point records its method. Per point: the parameter, amplitude, period, minimum
    gap, share of the period with I = 0, stability and the largest multipliers; special
    points: hopf, fold, period_doubling, neimark_sacker, clamp_onset, grazing.
    """
    from ..results.files import output_lock, remove_stale_temporaries
    from ..results.io import check_output_path
    from ..runs.cycles import ALONG, CyclesQuery, compute_cycles

    _check_flags(along, start, method, v_ratio, harmonics, max_points)
    fold_to_si = _fold_options(fold_curve, fold_to, fold_points, along)
    kp_si, kd_si = _value("--kp", kp, "V/m"), _value("--kd", kd, "V*s/m")
    if output is not None:
        refuse_same_file("-o", output, [("config file", config)])
        check_output_path(output)
    cfg, _, source = load(config)
    along = along or cfg.cycles.along
    start = start or cfg.cycles.start
    method = method or cfg.cycles.method
    to_si = _axis_and_to(cfg, along, start, method, to)
    p = ALONG.get(along, along)
    if fold_curve and p != "kd":  # the fold-curve block: along Kd only ([cycles] along)
        fail(f"--fold-curve: needs --along Kd, got {along!r} from {source}")
    q = CyclesQuery.from_config(cfg, along=along, start=start, to=to_si, v_ratio=v_ratio,
                                kp=kp_si, kd=kd_si, harmonics=harmonics, max_points=max_points,
                                method=method)
    try:
        q.check(cfg)
    except UserError as exc:
        raise UserError(f"{source}: {exc}") from None
    with contextlib.ExitStack() as stack:
        if output is not None:
            stack.enter_context(output_lock(output, run=True))  # to_hdf5 below passes it
            remove_stale_temporaries(output)
        try:
            if start == "cycle":
                from ..api import settled_cycle

                q = settled_cycle(cfg, q)
            result = compute_cycles(cfg, q)
            if fold_curve:
                from ..runs.fold_curves import add_fold_curves

                result = add_fold_curves(cfg, result, fold_to_si, fold_points)
        except UserError as exc:
            raise UserError(f"{source}: {exc}") from None
        if output is not None:
            result.to_hdf5(output)
    typer.echo(result.to_json() if as_json else result.summary())
    if output is not None and not as_json:
        typer.echo(f"wrote {output}")


def _axis_and_to(cfg: Config, along: str, start: str, method: str, to: str | None) -> float | None:
    """The refusals that need the config (the method along an axis, ``--to`` along a
    physical one) and ``--to`` in SI."""
    from ..config.parameters import SWEEPABLE, parameter
    from ..runs.cycles import ALONG, AXES

    if along in AXES:
        if start == "hopf" and to is None and cfg.cycles.to is None:
            fail(f"--to: needed with --along {along} --from hopf: the far end of the range "
                 f"scanned for Hopf points (it starts at the config's {along}), e.g. --to "
                 f"'{_example_to(cfg, along)}'")
        if method == "shooting":
            fail(f"--method: shooting continues along Kp or Kd only: use --method auto or "
                 f"harmonic_balance with --along {along}")
    p = ALONG.get(along, along)
    if method == "shooting" and p == "v":
        fail("--method: shooting continues along Kp or Kd only (the rational fit changes with the "
             "speed): use --method auto or harmonic_balance with --along v_ratio")
    if along not in AXES:
        return None if to is None else _value("--to", to, {"kd": "V*s/m", "kp": "V/m", "v": ""}[p])
    row = parameter(SWEEPABLE[along], along)
    to_si = None if to is None else _value("--to", to, row.unit)
    problem = None if to_si is None else row.range_problem(to_si)
    if problem is not None:
        fail(f"--to: {problem}")
    return to_si


def _example_to(cfg: Config, along: str) -> str:
    """Twice the config's value of the axis ``along``, in its SI unit (a ``--to`` example)."""
    from ..config.parameters import SWEEPABLE, parameter

    row = parameter(SWEEPABLE[along], along)
    value = getattr(getattr(cfg, SWEEPABLE[along]), along, None)
    return f"{2 * value:g} {row.unit}" if isinstance(value, float) and value else f"VALUE {row.unit}"


def _check_flags(along: str | None, start: str | None, method: str | None,  # noqa: PLR0913
                 v_ratio: float | None, harmonics: int | None, max_points: int | None) -> None:
    """The one-line refusals of the plain flags, before the config is read."""
    from ..runs.cycles import ALONG, AXES, METHODS

    if along is not None and (along not in ALONG or along in ("kp", "kd")) and along not in AXES:
        fail(f"--along: must be 'Kd', 'Kp', 'v_ratio' or a [sweep] axis ({', '.join(AXES)}), "
             f"got {along!r}")
    if start is not None and start not in ("hopf", "cycle"):
        fail(f"--from: must be 'hopf' or 'cycle', got {start!r}")
    if method is not None and method not in METHODS:
        fail(f"--method: must be one of {', '.join(METHODS)}, got {method!r}")
    if v_ratio is not None and not 0 <= v_ratio <= 5:
        fail(f"--v-ratio: must be in [0, 5], got {v_ratio:g}")
    for flag, value, hi in (("--harmonics", harmonics, 80), ("--max-points", max_points, 5000)):
        if value is not None and not 2 <= value <= hi:
            fail(f"{flag}: must be in [2, {hi}], got {value}")


def _fold_options(fold_curve: bool, fold_to: str | None, fold_points: int,
                  along: str | None) -> float | None:
    """The fold-curve block's checks (before any work); ``--fold-to`` in V/m."""
    from ..runs.fold_curves import MAX_FOLD_POINTS

    if not fold_curve:
        if fold_to is not None:
            fail("--fold-to: needs --fold-curve")
        return None
    if along is not None and along != "Kd":
        fail(f"--fold-curve: needs --along Kd, got {along!r}")
    if not 2 <= fold_points <= MAX_FOLD_POINTS:
        fail(f"--fold-points: must be in [2, {MAX_FOLD_POINTS}], got {fold_points}")
    return _value("--fold-to", fold_to, "V/m")
