"""The configuration schema: every input of hlstab, validated, in SI.

A config file is TOML (or YAML) with the sections below; every section and
every key is optional and the defaults are the published Hyperloop case
(MODEL.md section 3).  Values are plain numbers in SI or strings with units;
they are converted to SI floats at load time (:mod:`hlstab.units`).

Unknown keys are errors (a typo must never be silently ignored), and so is a
value of the wrong dimension.  :func:`load_config` turns any problem into a
:class:`ConfigError` whose message is one line naming the file, the field and
the problem.
"""

from __future__ import annotations

import functools
import math
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, Self

import numpy as np
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from ..errors import UserError
from .units import UnitError, to_si

if TYPE_CHECKING:  # pragma: no cover - typing only
    from ..linear.numerics import Numerics

__all__ = [
    "Config",
    "ConfigError",
    "ControlConfig",
    "GridAxis",
    "GuidewayConfig",
    "MagnetConfig",
    "NumericsConfig",
    "SimulationConfig",
    "SuspensionConfig",
    "SweepConfig",
    "VehicleConfig",
    "load_config",
    "read_config_file",
    "reference_table",
    "config_from_dict",
]


class ConfigError(UserError):
    """A config that cannot be used; ``str(error)`` is one line for the user."""


def _convert(value: object, unit: str) -> float:
    try:
        return to_si(value, unit)
    except UnitError as exc:
        raise ValueError(str(exc)) from None


def SI(unit: str) -> Any:
    """The annotated float type of a quantity stored in the SI unit ``unit``."""
    return Annotated[float, BeforeValidator(functools.partial(_convert, unit=unit))]


def quantity(default: float | None, unit: str, description: str, **constraints: Any) -> Any:
    """A pydantic field for a quantity in ``unit``, documented with its unit."""
    return Field(default, description=description, json_schema_extra={"unit": unit}, **constraints)


class Section(BaseModel):
    """Base of every config section: frozen, unknown keys rejected with the valid list."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)

    @model_validator(mode="before")
    @classmethod
    def _reject_unknown_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            unknown = [k for k in data if k not in cls.model_fields]
            if unknown:
                valid = ", ".join(cls.model_fields)
                names = ", ".join(repr(k) for k in unknown)
                raise ValueError(f"unknown key {names}; valid keys: {valid}")
        return data

    def table(self) -> dict[str, Any]:
        """The section as plain values for TOML output (SI numbers)."""
        out: dict[str, Any] = {}
        for name in type(self).model_fields:
            value = getattr(self, name)
            if value is None:
                continue
            out[name] = value.table() if isinstance(value, Section | GridAxis) else value
        return out


# --------------------------------------------------------------------------- physics


class GuidewayConfig(Section):
    """The guideway: the infinite Euler-Bernoulli beam on a viscoelastic foundation
    (MODEL.md section 1), or a comparison model (``model = "rigid"`` or ``"lumped"``).

    ``c_cr`` is always that of the beam parameters, so speeds ``v/c_cr`` mean the
    same for every model.  The lumped model defaults to the single-degree-of-freedom
    equivalent of the beam: the same static receptance and cut-on frequency
    (``k_g = 2 k_d/lambda``, ``m_g = 2 rho/lambda``, ``c_g = 2 c_d/lambda``).
    """

    model: Literal["beam", "rigid", "lumped"] = Field(
        "beam", description="guideway model: 'beam' (MODEL.md), 'rigid' (G0hat = 0) or 'lumped'"
    )
    EI: SI("N*m^2") = quantity(2.5e10, "N*m^2", "bending stiffness EI", gt=0)
    rho: SI("kg/m") = quantity(1400.0, "kg/m", "beam mass per unit length rho", gt=0)
    k_d: SI("N/m^2") = quantity(2.8e7, "N/m^2", "foundation stiffness per length k_d", gt=0)
    c_d: SI("N*s/m^2") = quantity(2.0e4, "N*s/m^2", "foundation damping per length c_d", ge=0)
    m_g: SI("kg") | None = quantity(None, "kg", "lumped model: mass m_g (none: 2 rho/lambda)", gt=0)
    k_g: SI("N/m") | None = quantity(None, "N/m", "lumped model: stiffness k_g (none: 2 k_d/lambda)", gt=0)
    c_g: SI("N*s/m") | None = quantity(None, "N*s/m", "lumped model: damping c_g (none: 2 c_d/lambda)", ge=0)


class SuspensionConfig(Section):
    """The interface between vehicle and guideway (MODEL.md section 6).

    ``"ems"``: the PD-controlled electromagnet of [magnet] and [control];
    ``"spring"``: a linear spring-dashpot ``k_c``, ``c_c`` (the moving oscillator,
    the wave-induced mechanism alone); ``"mass"``: a rigid contact, the moving mass
    (characteristic function ``1 + M s^2 G0hat = 0``).
    """

    kind: Literal["ems", "spring", "mass"] = Field(
        "ems", description="'ems' (PD-controlled magnet), 'spring' (k_c, c_c) or 'mass' (rigid contact)"
    )
    k_c: SI("N/m") = quantity(1.0e7, "N/m", "contact spring stiffness k_c (kind = 'spring')", gt=0)
    c_c: SI("N*s/m") = quantity(0.0, "N*s/m", "contact dashpot c_c (kind = 'spring')", ge=0)


class VehicleConfig(Section):
    """The rigid vehicle mass."""

    M: SI("kg") = quantity(7650.0, "kg", "vehicle mass M", gt=0)


class MagnetConfig(Section):
    """The electromagnet: F = C I^2 / Delta^2, coil inductance 2C/Delta, resistance R."""

    C: SI("N*m^2/A^2") = quantity(0.05, "N*m^2/A^2", "magnet constant C", gt=0)
    R: SI("ohm") = quantity(5.0, "ohm", "coil resistance R (not in the published study)", gt=0)
    gap: SI("m") = quantity(0.015, "m", "nominal air gap Delta_ss", gt=0)
    g: SI("m/s^2") = quantity(9.81, "m/s^2", "gravitational acceleration g", gt=0)


class ControlConfig(Section):
    """PD control of the magnet voltage: U = Kp (Delta - Delta_ss) + Kd dDelta/dt + U_ss."""

    Kp: SI("V/m") = quantity(2.0e4, "V/m", "proportional gain Kp (user unit kV/m)")
    Kd: SI("V*s/m") = quantity(4.0e4, "V*s/m", "derivative gain Kd (user unit kV s/m)")


# --------------------------------------------------------------------------- grids


class GridAxis(BaseModel):
    """One sweep axis: ``{start, stop, num}`` (linear or log spacing), a list, or one value.

    ``values`` holds the resolved, strictly increasing SI values.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    values: tuple[float, ...]
    start: float | None = None
    stop: float | None = None
    num: int | None = None
    spacing: Literal["linear", "log"] = "linear"

    @property
    def array(self) -> np.ndarray:
        return np.asarray(self.values, dtype=float)

    def table(self) -> Any:
        if self.num is not None:
            out: dict[str, Any] = {"start": self.start, "stop": self.stop, "num": self.num}
            if self.spacing != "linear":
                out["spacing"] = self.spacing
            return out
        return list(self.values) if len(self.values) > 1 else self.values[0]


def parse_grid(value: object, unit: str) -> GridAxis:
    """Read a grid given as a mapping, a list or a scalar, converting to SI."""
    if isinstance(value, GridAxis):
        return value
    if isinstance(value, dict):
        allowed = {"start", "stop", "num", "spacing"}
        unknown = set(value) - allowed
        if unknown:
            names = ", ".join(sorted(repr(k) for k in unknown))
            raise ValueError(f"unknown key {names}; valid keys: start, stop, num, spacing")
        missing = [k for k in ("start", "stop", "num") if k not in value]
        if missing:
            raise ValueError(f"a grid needs start, stop and num; missing {', '.join(missing)}")
        start = _convert(value["start"], unit)
        stop = _convert(value["stop"], unit)
        num = value["num"]
        if isinstance(num, bool) or not isinstance(num, int | float) or num != int(num):
            raise ValueError(f"num must be a whole number, got {num!r}")
        num = int(num)
        spacing = value.get("spacing", "linear")
        if spacing not in ("linear", "log"):
            raise ValueError(f"spacing must be 'linear' or 'log', got {spacing!r}")
        if num < 1:
            raise ValueError(f"num must be at least 1, got {num}")
        if num > 1 and not stop > start:
            what = "empty" if stop == start else "reversed"
            raise ValueError(f"{what} grid: stop ({stop:g} {unit}) must exceed start ({start:g})")
        if num == 1 and stop != start:
            raise ValueError("num = 1 needs start == stop (or give a single value)")
        if spacing == "log":
            if start <= 0:
                raise ValueError("a log-spaced grid needs start > 0")
            vals = np.geomspace(start, stop, num)
        else:
            vals = np.linspace(start, stop, num)
        return GridAxis(
            values=tuple(float(x) for x in vals), start=start, stop=stop, num=num, spacing=spacing
        )
    if isinstance(value, list | tuple):
        if len(value) == 0:
            raise ValueError("empty grid: the list has no values")
        vals = [_convert(x, unit) for x in value]
        if any(b <= a for a, b in zip(vals, vals[1:], strict=False)):
            raise ValueError("grid values must be strictly increasing")
        return GridAxis(values=tuple(vals))
    return GridAxis(values=(_convert(value, unit),))


def Grid(unit: str) -> Any:
    return Annotated[GridAxis, BeforeValidator(functools.partial(parse_grid, unit=unit))]


class SweepConfig(Section):
    """Grids of the linear stability sweep (`hlstab sweep`).

    The default is the published chart set: 20 speeds from 0.1 to 2.0 c_cr,
    201 x 201 gains over 0-60 kV/m and 0-100 kV s/m.
    """

    v_ratio: Grid("") = Field(
        {"start": 0.1, "stop": 2.0, "num": 20},
        description="vehicle speed v / c_cr (dimensionless)",
        json_schema_extra={"unit": "1"},
    )
    Kp: Grid("V/m") = Field(
        {"start": 0.0, "stop": 6.0e4, "num": 201},
        description="proportional gains Kp",
        json_schema_extra={"unit": "V/m"},
    )
    Kd: Grid("V*s/m") = Field(
        {"start": 0.0, "stop": 1.0e5, "num": 201},
        description="derivative gains Kd",
        json_schema_extra={"unit": "V*s/m"},
    )

    k_c: Grid("N/m") = Field(
        {"start": 1.0e6, "stop": 1.0e9, "num": 61, "spacing": "log"},
        description="contact stiffness grid (the gain plane when [suspension] kind = 'spring')",
        json_schema_extra={"unit": "N/m"},
    )
    c_c: Grid("N*s/m") = Field(
        {"start": 0.0, "stop": 2.0e5, "num": 41},
        description="contact damping grid (the gain plane when [suspension] kind = 'spring')",
        json_schema_extra={"unit": "N*s/m"},
    )
    guideway_model: tuple[Literal["beam", "rigid", "lumped"], ...] | None = Field(
        None, description="outer axis over guideway models, e.g. ['beam', 'lumped', 'rigid'] "
        "(compares them on the same speeds and gains)",
    )
    # further outer axes: any scalar physical parameter (none by default)
    EI: Grid("N*m^2") | None = Field(
        None, description="outer axis over EI", json_schema_extra={"unit": "N*m^2"}
    )
    rho: Grid("kg/m") | None = Field(
        None, description="outer axis over rho", json_schema_extra={"unit": "kg/m"}
    )
    k_d: Grid("N/m^2") | None = Field(
        None, description="outer axis over k_d", json_schema_extra={"unit": "N/m^2"}
    )
    c_d: Grid("N*s/m^2") | None = Field(
        None, description="outer axis over c_d", json_schema_extra={"unit": "N*s/m^2"}
    )
    M: Grid("kg") | None = Field(None, description="outer axis over M", json_schema_extra={"unit": "kg"})
    C: Grid("N*m^2/A^2") | None = Field(
        None, description="outer axis over C", json_schema_extra={"unit": "N*m^2/A^2"}
    )
    R: Grid("ohm") | None = Field(None, description="outer axis over R", json_schema_extra={"unit": "ohm"})
    gap: Grid("m") | None = Field(
        None, description="outer axis over the gap", json_schema_extra={"unit": "m"}
    )
    m_g: Grid("kg") | None = Field(None, description="outer axis over m_g", json_schema_extra={"unit": "kg"})
    k_g: Grid("N/m") | None = Field(
        None, description="outer axis over k_g", json_schema_extra={"unit": "N/m"}
    )
    c_g: Grid("N*s/m") | None = Field(
        None, description="outer axis over c_g", json_schema_extra={"unit": "N*s/m"}
    )

    @field_validator("v_ratio")
    @classmethod
    def _speeds_non_negative(cls, axis: GridAxis) -> GridAxis:
        if min(axis.values) < 0:
            raise ValueError(f"speeds must be >= 0, got v_ratio = {min(axis.values):g}")
        return axis

    @field_validator("EI", "rho", "k_d", "M", "C", "R", "gap", "m_g", "k_g")
    @classmethod
    def _positive(cls, axis: GridAxis | None) -> GridAxis | None:
        if axis is not None and min(axis.values) <= 0:
            raise ValueError(f"values must be > 0, got {min(axis.values):g}")
        return axis

    @field_validator("c_d", "c_g")
    @classmethod
    def _non_negative(cls, axis: GridAxis | None) -> GridAxis | None:
        if axis is not None and min(axis.values) < 0:
            raise ValueError(f"values must be >= 0, got {min(axis.values):g}")
        return axis

    @field_validator("guideway_model")
    @classmethod
    def _distinct_models(cls, models: tuple[str, ...] | None) -> tuple[str, ...] | None:
        if models is not None and (len(models) == 0 or len(set(models)) != len(models)):
            raise ValueError("give a non-empty list of distinct models")
        return models

    def parameter_axes(self) -> list[tuple[str, GridAxis]]:
        """The outer axes besides ``v_ratio``: ``(parameter name, grid)`` in schema order."""
        return [(name, getattr(self, name)) for name in SWEEPABLE if getattr(self, name) is not None]

    def table(self) -> dict[str, Any]:
        out = super().table()
        if self.guideway_model is not None:
            out["guideway_model"] = list(self.guideway_model)
        return out


#: parameters that may be sweep axes, with the config section that holds them
SWEEPABLE: dict[str, str] = {
    "EI": "guideway", "rho": "guideway", "k_d": "guideway", "c_d": "guideway",
    "M": "vehicle", "C": "magnet", "R": "magnet", "gap": "magnet",
    "m_g": "guideway", "k_g": "guideway", "c_g": "guideway",
}


# --------------------------------------------------------------------------- simulation


class SimulationConfig(Section):
    """One nonlinear time history (`hlstab simulate`), MODEL.md sections 2 and 8.

    The run starts from the steady state at ``v_ratio`` with the offsets below
    (gap larger by ``gap_offset``: the vehicle displaced downward; vehicle
    velocity ``velocity_offset``, up positive; current ``I_ss + current_offset``).
    """

    v_ratio: float = Field(1.3, ge=0, description="vehicle speed v / c_cr", json_schema_extra={"unit": "1"})
    duration: SI("s") = quantity(10.0, "s", "simulated time", gt=0)
    output_step: SI("s") = quantity(1e-3, "s", "spacing of the written samples", gt=0)
    gap_offset: SI("m") = quantity(1e-3, "m", "initial perturbation of the air gap (positive: larger gap)")
    velocity_offset: SI("m/s") = quantity(0.0, "m/s", "initial vehicle velocity (up positive)")
    current_offset: SI("A") = quantity(0.0, "A", "initial perturbation of the magnet current")
    voltage_limit: SI("V") | None = quantity(
        None, "V", "power-stage limit |U| <= U_max (none: unlimited)", gt=0
    )
    solver: Literal["fast", "reference"] = Field(
        "fast", description="'fast' (rational state-space guideway) or 'reference' (exact convolution)"
    )
    time_step: SI("s") = quantity(
        2e-4, "s", "time step of the reference solver (rounded down to divide output_step)", gt=0
    )
    rtol: float = Field(
        1e-8, gt=0, lt=1, description="relative tolerance of the fast solver's ODE integrator"
    )
    atol: float = Field(
        1e-11, gt=0,
        description="absolute tolerance of the fast solver on displacements (m); velocities use "
        "100 1/s times it, the flux state b/Delta_ss times it",
    )
    fit_tolerance: float = Field(
        1e-4, gt=0, lt=1, description="bound on the relative error of the rational guideway fit"
    )
    fit_band: SI("rad/s") | None = quantity(
        None, "rad/s",
        "upper end of the band 0..fit_band where the fit error is bounded (none: 10 x the beam's "
        "highest feature frequency, at least 20 x the vehicle's and 1000 rad/s)", gt=0,
    )
    max_gap: SI("m") | None = quantity(
        None, "m", "stop the run when the gap exceeds this (the vehicle is lost; none: 20 x gap)", gt=0
    )
    settle_tolerance: float = Field(
        0.01, gt=0, lt=1,
        description="relative change of the cycle amplitude over the end of the run below which "
        "an oscillation counts as a settled limit cycle",
    )

    @model_validator(mode="after")
    def _steps_fit(self) -> Self:
        if self.output_step > self.duration:
            raise ValueError("output_step must not exceed duration")
        if self.duration / self.output_step > 5e7:
            raise ValueError("more than 5e7 output samples: increase output_step")
        if self.solver == "reference" and self.duration / min(self.time_step, self.output_step) > 5e7:
            raise ValueError("more than 5e7 reference steps: increase time_step")
        return self


# --------------------------------------------------------------------------- numerics


class NumericsConfig(Section):
    """Numerical controls of the stability engine (defaults are safe; change with care)."""

    max_phase_step: float = Field(
        math.pi / 8, gt=0, le=math.pi / 2,
        description="largest allowed change of arg between frequency samples (rad)",
    )
    curve_resolution: float = Field(
        0.25, gt=0, le=1,
        description="largest step of the D-decomposition curve inside the chart, in grid cells",
    )
    max_refinements: int = Field(
        40, ge=1, le=60, description="bisection depth limit of the frequency sampling"
    )
    marginal_rtol: float = Field(
        1e-9, gt=0, lt=1e-2,
        description="relative gain distance to a boundary within which a point is marginal",
    )
    newton_tol: float = Field(
        1e-11, gt=0, lt=1e-3, description="relative step tolerance of the eigenvalue Newton iteration"
    )
    newton_maxiter: int = Field(60, ge=5, le=500, description="Newton iteration limit")

    def to_numerics(self) -> Numerics:
        """The same settings as the linear engine's plain :class:`~hlstab.linear.Numerics`."""
        from ..linear.numerics import Numerics

        return Numerics(**self.model_dump())


# --------------------------------------------------------------------------- root


class Config(Section):
    """The whole hlstab configuration (every section optional; defaults: the published case)."""

    guideway: GuidewayConfig = Field(default_factory=GuidewayConfig)
    suspension: SuspensionConfig = Field(default_factory=SuspensionConfig)
    vehicle: VehicleConfig = Field(default_factory=VehicleConfig)
    magnet: MagnetConfig = Field(default_factory=MagnetConfig)
    control: ControlConfig = Field(default_factory=ControlConfig)
    sweep: SweepConfig = Field(default_factory=SweepConfig)
    simulation: SimulationConfig = Field(default_factory=SimulationConfig)
    numerics: NumericsConfig = Field(default_factory=NumericsConfig)

    def with_parameters(self, values: dict[str, float | str]) -> Config:
        """A copy with parameters replaced (``{"k_d": 3e7, "R": 6.0}`` in SI, or
        ``{"guideway_model": "lumped"}``)."""
        sections: dict[str, dict[str, float | str]] = {}
        for name, value in values.items():
            if name == "guideway_model":
                sections.setdefault("guideway", {})["model"] = str(value)
            else:
                sections.setdefault(SWEEPABLE[name], {})[name] = float(value)
        update = {sec: getattr(self, sec).model_copy(update=vals) for sec, vals in sections.items()}
        return self.model_copy(update=update)

    def to_toml(self) -> str:
        """The fully resolved config as TOML text (SI numbers), loadable again."""
        from .tomlwriter import dumps

        return dumps(self.table())


# --------------------------------------------------------------------------- reference


def _format_default(value: Any) -> str:
    if value is None:
        return "none"
    if isinstance(value, GridAxis):
        tab = value.table()
        if isinstance(tab, dict):
            inner = ", ".join(f"{k} = {_format_default(v)}" for k, v in tab.items())
            return "{ " + inner + " }"
        return str(tab)
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, str):
        return f'"{value}"'
    return str(value)


def reference_table() -> str:
    """The config reference as a Markdown table (every key, SI unit, default, meaning)."""
    rows = ["| key | unit (SI) | default | meaning |", "| --- | --- | --- | --- |"]
    defaults = Config()
    for section in Config.model_fields:
        model = getattr(defaults, section)
        for name, info in type(model).model_fields.items():
            extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
            unit = str(extra.get("unit", "")) or "-"
            desc = (info.description or "").replace("|", "\\|")
            rows.append(
                f"| `[{section}] {name}` | {unit} | `{_format_default(getattr(model, name))}` | {desc} |"
            )
    return "\n".join(rows)


# --------------------------------------------------------------------------- loading


def _format_location(loc: tuple[Any, ...]) -> str:
    parts = [str(p) for p in loc if not (isinstance(p, str) and p.startswith("function-"))]
    parts = [p for p in parts if p not in ("GridAxis",)]
    if not parts:
        return "(top level)"
    if len(parts) == 1:
        return f"[{parts[0]}]" if parts[0] in Config.model_fields else parts[0]
    return f"[{parts[0]}] {'.'.join(parts[1:])}"


def _format_validation_error(exc: ValidationError) -> str:
    err = exc.errors()[0]
    msg = err["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        if msg.startswith(prefix):
            msg = msg[len(prefix) :]
    loc = _format_location(tuple(err["loc"]))
    if err["type"] == "extra_forbidden":
        section = err["loc"][:-1]
        model: type[BaseModel] = Config
        for part in section:
            model = model.model_fields[str(part)].annotation  # type: ignore[assignment]
        msg = f"unknown key; valid keys: {', '.join(model.model_fields)}"
    bounds = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<",
              "less_than_equal": "<="}
    if err["type"] in bounds:
        limit = next(iter(err.get("ctx", {}).values()), "?")
        msg = f"must be {bounds[err['type']]} {limit}, got {err.get('input')!r}"
    more = len(exc.errors()) - 1
    suffix = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
    return f"{loc}: {msg}{suffix}"


def config_from_dict(data: dict[str, Any], source: str = "<config>") -> Config:
    """Validate a nested mapping into a :class:`Config`; errors name ``source``."""
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{source}: {_format_validation_error(exc)}") from None


def read_config_file(path: str | Path) -> dict[str, Any]:
    """The raw mapping of a TOML (``.toml``) or YAML (``.yaml``/``.yml``) file, unvalidated."""
    path = Path(path)
    if not path.is_file():
        what = "is a directory" if path.is_dir() else "does not exist"
        raise ConfigError(f"{path}: config file {what}")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read config file ({exc})") from None
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
            if data is None:
                data = {}
        else:
            data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: malformed TOML: {exc}") from None
    except Exception as exc:  # yaml.YAMLError and its subclasses
        first = " ".join(str(exc).split())
        raise ConfigError(f"{path}: malformed YAML: {first}") from None
    if not isinstance(data, dict):
        raise ConfigError(
            f"{path}: the config must be a mapping of sections, got {type(data).__name__}"
        )
    return data


def load_config(path: str | Path | None) -> Config:
    """Read and validate a TOML or YAML config; ``None`` gives the built-in default."""
    if path is None:
        return Config()
    return config_from_dict(read_config_file(path), source=str(path))
