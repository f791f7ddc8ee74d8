"""`hlstab info`: the parameters (as given and in SI) and the derived quantities."""

from __future__ import annotations

import json
import math
from typing import Annotated, Any

import typer

from ..config.parameters import PARAMETERS as TABLE
from ..config.parameters import V_RATIO_RANGE
from ..config.schema import Config
from ..errors import ConfigError, UserError
from .app import ConfigArg, app, fail, load, user_errors

__all__ = ["array_derived", "derived", "format_report", "info", "magnet_lines", "parameter_rows",
           "strict_json"]

#: (section, key, SI unit) of every physical parameter shown by `hlstab info` (from the table)
PARAMETERS: list[tuple[str, str, str]] = [(p.section, p.name, p.unit) for p in TABLE if p.info]


#: what each guideway model is (docs/model.md sections 1, 5 and 6)
GUIDEWAY_MODELS = {
    "beam": "infinite Euler-Bernoulli beam on a viscoelastic foundation",
    "rigid": "rigid guideway (G0hat = 0)",
    "lumped": "lumped single-degree-of-freedom guideway (m_g, k_g, c_g)",
}


def derived(config: Config, v_ratio: float = 0.0) -> dict[str, Any]:
    """Derived quantities in SI (docs/model.md section 4) at ``v = v_ratio c_cr``.

    Keys: ``c_cr`` (m/s), ``v_ratio``, ``v`` (m/s), ``I_ss`` (A), ``U_ss`` (V),
    ``Kp_min`` (V/m), ``a`` (1/s), ``coil_time_constant`` (s), ``b`` (A/m),
    ``k_i`` (N/A), ``k_e`` (N/m), ``G0hat_0`` (m/N), ``w0_ss``, ``u_ss`` (m),
    ``Kp``, ``Kd``, ``R``, ``guideway_model``, and the rigid-guideway Routh-Hurwitz check
    ``rigid_stable`` with its bound ``rigid_Kd_min`` (V s/m).
    """
    from ..model.bridge import build_model

    model = build_model(config, several_magnets=True)
    if model.n_magnets > 1:
        return array_derived(config, v_ratio)
    sus = model.suspension
    ss = model.steady_state(v_ratio)
    Kp, Kd = config.control.Kp, config.control.Kd
    return {
        "c_cr": model.critical_speed,
        "v_ratio": float(v_ratio),
        "v": model.speed(v_ratio),
        "I_ss": sus.I_ss,
        "U_ss": sus.U_ss,
        "Kp_min": sus.Kp_min,
        "a": sus.a,
        "coil_time_constant": 1.0 / sus.a,
        "b": sus.b,
        "k_i": sus.k_i,
        "k_e": sus.k_e,
        "G0hat_0": -ss.w0_ss / ss.force,
        "w0_ss": ss.w0_ss,
        "u_ss": ss.u_ss,
        "Kp": Kp,
        "Kd": Kd,
        "R": sus.R,
        "guideway_model": config.guideway.model,
        "rigid_stable": bool(sus.rigid_stable(Kp, Kd)),
        "rigid_Kd_min": float(sus.rigid_kd_min(Kp)),
    }


def array_derived(config: Config, v_ratio: float = 0.0) -> dict[str, Any]:
    """`derived` for several magnets (docs/model.md section 14), SI: ``c_cr``, ``v_ratio``,
    ``v``, ``a``, ``coil_time_constant``, ``Kp``, ``Kd``, ``R``, ``guideway_model``, the
    layout (``n_magnets``, ``body``, ``J``) and ``magnets``: per magnet its ``position``
    (m), steady ``force`` (N), ``current`` ``I_ss,n`` (A), ``b`` (A/m), ``Kp_min`` (V/m),
    ``U_ss`` (V), the beam deflection ``w`` and the vehicle position ``u`` there (m); a rigid
    body's ``heave`` (m) and ``pitch`` (rad) at the steady state."""
    from ..model.bridge import build_model

    model = build_model(config, several_magnets=True)
    array = model.magnet_array()
    ss = model.array_steady_state(v_ratio)
    out: dict[str, Any] = {
        "c_cr": model.critical_speed, "v_ratio": float(v_ratio), "v": model.speed(v_ratio),
        "a": array.a, "coil_time_constant": 1.0 / array.a,
        "Kp": config.control.Kp, "Kd": config.control.Kd, "R": array.R,
        "guideway_model": config.guideway.model,
        "n_magnets": array.n, "body": array.body, "J": array.J,
        "magnets": [
            {"position": x, "force": float(ss.forces[n]), "current": float(ss.currents[n]),
             "b": float(ss.b[n]), "Kp_min": float(ss.Kp_min[n]),
             "U_ss": float(array.R * ss.currents[n]), "w": float(ss.w[n]), "u": float(ss.u[n])}
            for n, x in enumerate(array.positions)],
    }
    if array.body == "rigid":
        out["heave"], out["pitch"] = ss.z, ss.theta
    return out


def magnet_lines(d: dict[str, Any]) -> list[str]:
    """The per-magnet block of the `hlstab info` text (`array_derived`)."""
    n = d["n_magnets"]
    at = ", ".join(f"{m['position']:g} m" for m in d["magnets"])
    body = (f"{n} on a rigid body (heave and pitch, J = {d['J']:.6g} kg m^2)" if d["body"] == "rigid"
            else f"{n} modules of M/{n} each")
    speed = "at rest" if d["v_ratio"] == 0 else f"v = {d['v_ratio']:g} c_cr = {d['v']:.2f} m/s"
    lines = ["", f"Magnets: {body}, at {at}", f"Steady state per magnet ({speed})",
             "  position (m)   force (N)    I_ss (A)    b (A/m)   Kp_min (kV/m)  w (mm)     u (mm)"]
    for m in d["magnets"]:
        lines.append(f"  {m['position']:>12.6g} {m['force']:>11.6g} {m['current']:>11.6g} "
                     f"{m['b']:>10.6g} {m['Kp_min'] / 1e3:>14.6g} {m['w'] * 1e3:>10.5f} "
                     f"{m['u'] * 1e3:>10.5f}")
    if d["body"] == "rigid":
        lines.append(f"  body: heave z = {d['heave'] * 1e3:.5f} mm, pitch theta = "
                     f"{d['pitch'] * 1e3:.6g} mrad")
    return lines


def parameter_rows(config: Config, raw: dict[str, Any]) -> list[tuple[str, str, str, float, str]]:
    """``(section, key, as given, SI value, SI unit)`` for every physical parameter."""
    rows = []
    for section, key, unit in PARAMETERS:
        given = raw.get(section, {}).get(key) if isinstance(raw.get(section), dict) else None
        shown = "(default)" if given is None else str(given)
        rows.append((section, key, shown, float(getattr(getattr(config, section), key)), unit))
    return rows


def format_report(config: Config, raw: dict[str, Any], source: str, v_ratio: float) -> str:
    """The human-readable `hlstab info` text."""
    from ..config.units import registry

    d = derived(config, v_ratio)
    ureg = registry()
    model = d["guideway_model"]
    lines = [f"hlstab configuration: {source}",
             f"Guideway model: {model} ({GUIDEWAY_MODELS.get(model, model)})", "",
             "Parameters (as given -> SI)"]
    for section, key, given, value, unit in parameter_rows(config, raw):
        lines.append(f"  [{section}] {key:<4} {given:>18}  ->  {value:<12.6g} {unit}")
    kmh = ureg.Quantity(d["c_cr"], "m/s").to("km/h").magnitude
    speed = "at rest" if d["v_ratio"] == 0 else f"v = {d['v_ratio']:g} c_cr = {d['v']:.2f} m/s"
    if "magnets" in d:  # several magnets (docs/model.md section 14)
        lines += ["", f"Derived quantities ({speed})",
                  f"  critical speed c_cr      {d['c_cr']:.2f} m/s  ({kmh:.0f} km/h)",
                  f"  coil time constant 1/a   {d['coil_time_constant']:.4f} s   (a = {d['a']:.4f} 1/s)",
                  *magnet_lines(d),
                  f"  coil resistance R = {d['R']:g} ohm (not given in the published study; configurable)"]
        return "\n".join(lines)
    lines += [
        "",
        f"Derived quantities ({speed})",
        f"  critical speed c_cr      {d['c_cr']:.2f} m/s  ({kmh:.0f} km/h)",
        f"  steady current I_ss      {d['I_ss']:.4f} A",
        f"  steady voltage U_ss      {d['U_ss']:.4f} V",
        f"  Kp_min = R I_ss/gap      {d['Kp_min'] / 1e3:.4f} kV/m",
        f"  coil time constant 1/a   {d['coil_time_constant']:.4f} s   (a = {d['a']:.4f} 1/s)",
        f"  static receptance G0(0)  {d['G0hat_0']:.6g} m/N",
        f"  beam deflection w0_ss    {d['w0_ss'] * 1e3:.5f} mm",
        f"  vehicle position u_ss    {d['u_ss'] * 1e3:.5f} mm",
        "",
        f"Rigid guideway, Kp = {d['Kp'] / 1e3:g} kV/m, Kd = {d['Kd'] / 1e3:g} kV s/m: "
        + ("STABLE" if d["rigid_stable"] else "UNSTABLE"),
        f"  Routh-Hurwitz: Kp > Kp_min = {d['Kp_min'] / 1e3:.4f} kV/m and "
        f"Kd > (Kp - Kp_min)/a = {d['rigid_Kd_min'] / 1e3:.4f} kV s/m",
        f"  coil resistance R = {d['R']:g} ohm (not given in the published study; configurable)",
    ]
    return "\n".join(lines)


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_or_none(v) for v in value]
    return value


def strict_json(data: dict[str, Any]) -> str:
    """``data`` as strict JSON: a value that is not a finite number becomes ``null`` (never
    ``NaN`` or ``Infinity``, which JSON does not have)."""
    return json.dumps(_finite_or_none(data), indent=2, allow_nan=False)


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
    if not math.isfinite(v_ratio):
        fail(f"--v-ratio: must be a finite number, got {v_ratio:g}")
    if v_ratio < 0:
        fail(f"--v-ratio: speeds must be >= 0, got {v_ratio:g}")
    if v_ratio > V_RATIO_RANGE.high:
        fail(f"--v-ratio: speeds must be {V_RATIO_RANGE.text('c_cr')}, got {v_ratio:g}")
    cfg, raw, source = load(config)
    try:
        if as_json:
            out = derived(cfg, v_ratio)
            out["parameters"] = {f"{s}.{k}": v for s, k, _, v, _ in parameter_rows(cfg, raw)}
            out["source"] = source
            text = strict_json(out)
        else:
            text = format_report(cfg, raw, source, v_ratio)
    except ConfigError as exc:  # a layout that needs a magnet to push at this speed
        raise exc.in_file(source) from None
    except UserError:
        raise
    except (ArithmeticError, ValueError) as exc:  # a combination the model cannot evaluate
        fail(f"{source}: cannot evaluate the derived quantities of this config ({exc})")
    typer.echo(text)
