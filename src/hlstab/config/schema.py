"""The configuration schema: every input of hlstab, validated, in SI.

A config file is TOML (or YAML) with the sections below; every section and
every key is optional and the defaults are the published Hyperloop case
(docs/model.md section 3).  Values are plain numbers in SI or strings with units;
they are converted to SI floats at load time (`hlstab.config.units`).

Every physical quantity is a row of the parameter table
(`hlstab.config.parameters`): its unit, default, description and valid
range come from there.  The section classes below only name their fields (so
that readers and type checkers see them); a check at import keeps the class
bodies and the table in step.

Unknown keys are errors (a typo must never be silently ignored), and so is a
value of the wrong dimension or outside its valid range.  `load_config`
turns any problem into a `ConfigError` whose message is one line
naming the file, the field and the problem.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, ClassVar, Literal, Self

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from ..errors import ConfigError
from .grids import GridAxis, convert, parse_grid
from .numerics import Numerics
from .parameters import PARAMETERS, SWEEPABLE, V_RATIO_RANGE, Parameter, parameter

__all__ = [
    "SWEEPABLE",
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
    "config_from_dict",
    "load_config",
    "parse_grid",
    "read_config_file",
    "reference_table",
]

_ROWS: dict[tuple[str, str], Parameter] = {(p.section, p.name): p for p in PARAMETERS}


def quantity(section: str, name: str) -> Any:
    """The pydantic field of the table row ``[section] name``: default, description, unit
    and the sign constraint of its valid range (the range itself is checked by
    `Section`)."""
    p = parameter(section, name)
    signed = p.valid.low > 0
    return Field(p.default, description=p.description, json_schema_extra={"unit": p.unit},
                 gt=0.0 if signed and not p.valid.zero else None,
                 ge=0.0 if signed and p.valid.zero else None)


class Section(BaseModel):
    """Base of every config section: frozen, unknown keys rejected with the valid list;
    table quantities converted to SI and checked against their valid range."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)

    #: the name of the section in a config file (its rows of the parameter table)
    section_name: ClassVar[str] = ""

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

    @field_validator("*", mode="before")
    @classmethod
    def _to_si(cls, value: Any, info: ValidationInfo) -> Any:
        row = _ROWS.get((cls.section_name, str(info.field_name)))
        if row is None or value is None:
            return value
        return convert(value, row.unit)

    @field_validator("*", mode="after")
    @classmethod
    def _in_range(cls, value: Any, info: ValidationInfo) -> Any:
        row = _ROWS.get((cls.section_name, str(info.field_name)))
        if row is not None and value is not None:
            problem = row.range_problem(value)
            if problem:
                raise ValueError(problem)
        return value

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
    (docs/model.md section 1), or a comparison model (``model = "rigid"`` or ``"lumped"``).

    ``c_cr`` is always that of the beam parameters, so speeds ``v/c_cr`` mean the
    same for every model.  The lumped model defaults to the single-degree-of-freedom
    equivalent of the beam: the same static receptance and cut-on frequency
    (``k_g = 2 k_d/lambda``, ``m_g = 2 rho/lambda``, ``c_g = 2 c_d/lambda``).
    """

    section_name = "guideway"
    model: Literal["beam", "rigid", "lumped"] = Field(
        default="beam", description="guideway model: 'beam' (docs/model.md), 'rigid' (G0hat = 0) or 'lumped'"
    )
    EI: float = quantity("guideway", "EI")
    rho: float = quantity("guideway", "rho")
    k_d: float = quantity("guideway", "k_d")
    c_d: float = quantity("guideway", "c_d")
    m_g: float | None = quantity("guideway", "m_g")
    k_g: float | None = quantity("guideway", "k_g")
    c_g: float | None = quantity("guideway", "c_g")


class SuspensionConfig(Section):
    """The interface between vehicle and guideway (docs/model.md section 6).

    ``"ems"``: the PD-controlled electromagnet of [magnet] and [control];
    ``"spring"``: a linear spring-dashpot ``k_c``, ``c_c`` (the moving oscillator,
    the wave-induced mechanism alone); ``"mass"``: a rigid contact, the moving mass
    (characteristic function ``1 + M s^2 G0hat = 0``).
    """

    section_name = "suspension"
    kind: Literal["ems", "spring", "mass"] = Field(
        default="ems",
        description="'ems' (PD-controlled magnet), 'spring' (k_c, c_c) or 'mass' (rigid contact)"
    )
    k_c: float = quantity("suspension", "k_c")
    c_c: float = quantity("suspension", "c_c")


class MagnetConfig(Section):
    """The electromagnet: F = C I^2 / Delta^2, coil inductance 2C/Delta, resistance R."""

    section_name = "magnet"
    C: float = quantity("magnet", "C")
    R: float = quantity("magnet", "R")
    gap: float = quantity("magnet", "gap")
    g: float = quantity("magnet", "g")


class ControlConfig(Section):
    """PD control of the magnet voltage: U = Kp (Delta - Delta_ss) + Kd dDelta/dt + U_ss."""

    section_name = "control"
    Kp: float = quantity("control", "Kp")
    Kd: float = quantity("control", "Kd")


# --------------------------------------------------------------------------- grids


def _axis_row(name: str) -> Parameter | None:
    """The table row a sweep grid ``name`` takes its unit and range from (``None``: v_ratio)."""
    if name in ("Kp", "Kd"):
        return parameter("control", name)
    if name in ("k_c", "c_c"):
        return parameter("suspension", name)
    if name in SWEEPABLE:
        return parameter(SWEEPABLE[name], name)
    return None


def grid_field(name: str, default: dict[str, Any] | None = None, description: str = "") -> Any:
    """The pydantic field of the sweep grid ``name`` (unit and meaning from the table)."""
    row = _axis_row(name)
    unit = row.unit if row is not None else "1"
    return Field(default, description=description or f"outer axis over {name}",
                 json_schema_extra={"unit": unit})


class ParameterAxes:
    """The parameter axes of a grid section (``[sweep]``, ``[atlas]``): one optional
    ``GridAxis`` field per sweepable parameter of the table."""

    def parameter_axes(self) -> list[tuple[str, GridAxis]]:
        """The outer axes besides ``v_ratio``: ``(parameter name, grid)`` in table order."""
        return [(name, getattr(self, name)) for name in SWEEPABLE if getattr(self, name) is not None]


def check_in_range(row: Parameter, axis: GridAxis) -> GridAxis:
    """``axis`` if all its values lie in ``row``'s valid range, else ``ValueError`` naming
    the first one outside."""
    values = axis.array
    ok = ((values >= row.valid.low) & (values <= row.valid.high)) | (row.valid.zero & (values == 0))
    if not ok.all():
        raise ValueError(f"values {row.range_problem(float(values[~ok][0]))}")
    return axis


class SweepConfig(ParameterAxes, Section):
    """Grids of the linear stability sweep (`hlstab sweep`).

    The default is the published chart set: 20 speeds from 0.1 to 2.0 c_cr,
    201 x 201 gains over 0-60 kV/m and 0-100 kV s/m.  Every parameter of
    `SWEEPABLE` may be a further outer axis.
    """

    section_name = "sweep"
    v_ratio: GridAxis = grid_field("v_ratio", {"start": 0.1, "stop": 2.0, "num": 20},
                                   "vehicle speed v / c_cr (dimensionless)")
    Kp: GridAxis = grid_field("Kp", {"start": 0.0, "stop": 6.0e4, "num": 201}, "proportional gains Kp")
    Kd: GridAxis = grid_field("Kd", {"start": 0.0, "stop": 1.0e5, "num": 201}, "derivative gains Kd")

    k_c: GridAxis = grid_field(
        "k_c", {"start": 1.0e6, "stop": 1.0e9, "num": 61, "spacing": "log"},
        "contact stiffness grid (the gain plane when [suspension] kind = 'spring')",
    )
    c_c: GridAxis = grid_field(
        "c_c", {"start": 0.0, "stop": 2.0e5, "num": 41},
        "contact damping grid (the gain plane when [suspension] kind = 'spring')",
    )
    guideway_model: tuple[Literal["beam", "rigid", "lumped"], ...] | None = Field(
        default=None, description="outer axis over guideway models, e.g. ['beam', 'lumped', 'rigid'] "
        "(compares them on the same speeds and gains)",
    )
    # further outer axes: any scalar physical parameter (none by default)
    EI: GridAxis | None = grid_field("EI")
    rho: GridAxis | None = grid_field("rho")
    k_d: GridAxis | None = grid_field("k_d")
    c_d: GridAxis | None = grid_field("c_d")
    M: GridAxis | None = grid_field("M")
    C: GridAxis | None = grid_field("C")
    R: GridAxis | None = grid_field("R")
    gap: GridAxis | None = grid_field("gap", description="outer axis over the gap")
    m_g: GridAxis | None = grid_field("m_g")
    k_g: GridAxis | None = grid_field("k_g")
    c_g: GridAxis | None = grid_field("c_g")

    @field_validator("*", mode="before")
    @classmethod
    def _parse_grid(cls, value: Any, info: ValidationInfo) -> Any:
        if info.field_name == "guideway_model" or value is None:
            return value
        row = _axis_row(str(info.field_name))
        return parse_grid(value, row.unit if row is not None else "")

    @field_validator("v_ratio")
    @classmethod
    def _speeds_non_negative(cls, axis: GridAxis) -> GridAxis:
        if min(axis.values) < 0:
            raise ValueError(f"speeds must be >= 0, got v_ratio = {min(axis.values):g}")
        if max(axis.values) > V_RATIO_RANGE.high:
            raise ValueError(f"speeds must be {V_RATIO_RANGE.text('c_cr')}, got v_ratio = "
                             f"{max(axis.values):g}")
        return axis

    @field_validator("*", mode="after")
    @classmethod
    def _grid_in_range(cls, axis: Any, info: ValidationInfo) -> Any:
        row = _axis_row(str(info.field_name))
        if row is None or not isinstance(axis, GridAxis):
            return axis
        if row.sweepable and row.valid.low > 0:  # the outer axes' historical sign messages
            bound = ">= 0" if row.valid.zero else "> 0"
            if min(axis.values) < 0 or (not row.valid.zero and min(axis.values) <= 0):
                raise ValueError(f"values must be {bound}, got {min(axis.values):g}")
        return check_in_range(row, axis)

    @field_validator("guideway_model")
    @classmethod
    def _distinct_models(cls, models: tuple[str, ...] | None) -> tuple[str, ...] | None:
        if models is not None and (len(models) == 0 or len(set(models)) != len(models)):
            raise ValueError("give a non-empty list of distinct models")
        return models


    def table(self) -> dict[str, Any]:
        out = super().table()
        if self.guideway_model is not None:
            out["guideway_model"] = list(self.guideway_model)
        return out


# --------------------------------------------------------------------------- simulation


class SimulationConfig(Section):
    """One nonlinear time history (`hlstab simulate`), docs/model.md sections 2 and 8.

    The run starts from the steady state at ``v_ratio`` with the offsets below
    (gap larger by ``gap_offset``: the vehicle displaced downward; vehicle
    velocity ``velocity_offset``, up positive; current ``I_ss + current_offset``).
    """

    section_name = "simulation"
    v_ratio: float = Field(default=1.3, ge=0, le=V_RATIO_RANGE.high, description="vehicle speed v / c_cr",
                           json_schema_extra={"unit": "1"})
    duration: float = quantity("simulation", "duration")
    output_step: float = quantity("simulation", "output_step")
    gap_offset: float = quantity("simulation", "gap_offset")
    velocity_offset: float = quantity("simulation", "velocity_offset")
    current_offset: float = quantity("simulation", "current_offset")
    voltage_limit: float | None = quantity("simulation", "voltage_limit")
    solver: Literal["fast", "reference"] = Field(
        default="fast",
        description="'fast' (rational state-space guideway) or 'reference' (exact convolution)"
    )
    time_step: float = quantity("simulation", "time_step")
    rtol: float = Field(
        default=1e-8, ge=1e-12, lt=1, description="relative tolerance of the fast solver's ODE integrator"
    )
    atol: float = Field(
        default=1e-11, ge=1e-14, le=1e-3,
        description="absolute tolerance of the fast solver on displacements (m); velocities use "
        "100 1/s times it, the flux state b/Delta_ss times it",
    )
    fit_tolerance: float = Field(
        default=1e-4, gt=0, lt=1, description="bound on the relative error of the rational guideway fit"
    )
    fit_band: float | None = quantity("simulation", "fit_band")
    max_gap: float | None = quantity("simulation", "max_gap")
    settle_tolerance: float = Field(
        default=0.01, gt=0, lt=1,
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
    """Numerical controls of the stability engine (defaults are safe; change with care).

    The lower bounds keep the adaptive sampling finite: at most about 40 times the
    default number of frequency samples and curve points.
    """

    section_name = "numerics"
    max_phase_step: float = Field(
        default=math.pi / 8, ge=0.01, le=math.pi / 2,
        description="largest allowed change of arg between frequency samples (rad)",
    )
    curve_resolution: float = Field(
        default=0.25, ge=0.01, le=1,
        description="largest step of the D-decomposition curve inside the chart, in grid cells",
    )
    max_refinements: int = Field(
        default=40, ge=1, le=60, description="bisection depth limit of the frequency sampling"
    )
    marginal_rtol: float = Field(
        default=1e-9, ge=1e-15, lt=1e-2,
        description="relative gain distance to a boundary within which a point is marginal",
    )
    newton_tol: float = Field(
        default=1e-11, ge=1e-16, lt=1e-3,
        description="relative step tolerance of the eigenvalue Newton iteration"
    )
    newton_maxiter: int = Field(default=60, ge=5, le=500, description="Newton iteration limit")

    def to_numerics(self) -> Numerics:
        """The same settings as the linear engine's plain `Numerics`."""
        return Numerics(**self.model_dump())


# --------------------------------------------------------------------------- root


from .atlas import AtlasConfig  # noqa: E402  ([atlas], config/atlas.py; needs Section above)
from .basin import BasinConfig  # noqa: E402  ([basin], config/basin.py; basin helper)
from .cycles import CyclesConfig  # noqa: E402  ([cycles], config/cycles.py; issue 20)
from .vehicle import VehicleConfig  # noqa: E402  ([vehicle], config/vehicle.py; issue 22)


class Config(Section):
    """The whole hlstab configuration (every section optional; defaults: the published case)."""

    section_name = "(top level)"
    guideway: GuidewayConfig = Field(default_factory=lambda: GuidewayConfig())
    suspension: SuspensionConfig = Field(default_factory=lambda: SuspensionConfig())
    vehicle: VehicleConfig = Field(default_factory=lambda: VehicleConfig())
    magnet: MagnetConfig = Field(default_factory=lambda: MagnetConfig())
    control: ControlConfig = Field(default_factory=lambda: ControlConfig())
    sweep: SweepConfig = Field(default_factory=lambda: SweepConfig())
    simulation: SimulationConfig = Field(default_factory=lambda: SimulationConfig())
    numerics: NumericsConfig = Field(default_factory=lambda: NumericsConfig())
    atlas: AtlasConfig = Field(default_factory=lambda: AtlasConfig())
    cycles: CyclesConfig = Field(default_factory=lambda: CyclesConfig())
    basin: BasinConfig = Field(default_factory=lambda: BasinConfig())  # [basin]: basin helper

    @model_validator(mode="after")
    def _gaps_fit(self) -> Self:
        """The simulation's gaps against the magnet's: ``gap < max_gap`` and the initial gap
        ``gap + gap_offset`` below ``max_gap`` (a start beyond it would be lost at once)."""
        gap, sim = self.magnet.gap, self.simulation
        if sim.max_gap is not None and sim.max_gap <= gap:
            raise ValueError(
                f"[simulation] max_gap: must exceed the nominal gap ([magnet] gap = {gap:g} m), "
                f"got {sim.max_gap:g} m"
            )
        max_gap = 20.0 * gap if sim.max_gap is None else sim.max_gap
        if gap + sim.gap_offset >= max_gap:
            raise ValueError(
                f"[simulation] gap_offset: the initial gap gap + gap_offset = "
                f"{gap + sim.gap_offset:g} m is not below max_gap = {max_gap:g} m "
                f"(give gap_offset < {max_gap - gap:g} m)"
            )
        return self

    @model_validator(mode="after")
    def _magnets_need_ems(self) -> Self:
        """Several magnets are magnets: the layout of [vehicle] needs ``kind = "ems"``."""
        if self.vehicle.n_magnets > 1 and self.suspension.kind != "ems":
            raise ValueError(f"[vehicle] magnets: {self.vehicle.n_magnets} magnets need [suspension] "
                             f"kind = 'ems', not {self.suspension.kind!r} (one contact only)")
        return self

    def check_sweep(self) -> None:
        """Raise `ConfigError` if this config's sweep cannot be certified: a beam with
        zero foundation damping, however the beam enters the sweep ([guideway] model or a
        [sweep] guideway_model list) and whatever damping it gets ([guideway] c_d or a swept
        c_d).  With ``c_d = 0`` the beam's continuous spectrum lies on the imaginary axis
        and every point of the chart would be marginal."""
        models = self.sweep.guideway_model or (self.guideway.model,)
        if "beam" not in models:
            return
        swept = self.sweep.c_d
        damping = swept.values if swept is not None else (self.guideway.c_d,)
        if 0.0 in damping:
            via = "" if self.sweep.guideway_model is None else " (the beam of [sweep] guideway_model)"
            raise ConfigError(
                "the stability engine needs c_d > 0 for a beam" + via + " (with c_d = 0 the "
                "beam's continuous spectrum lies on the imaginary axis: every point is marginal)",
                section="sweep" if swept is not None else "guideway", field="c_d",
            )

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


def reference_table() -> str:
    """The config reference as a Markdown table (`hlstab.config.reference.reference_table`)."""
    from .reference import reference_table as table

    return table()


# --------------------------------------------------------------------------- loading


def _location(loc: tuple[Any, ...]) -> tuple[str | None, str | None]:
    """``(section, field)`` of a pydantic error location (either may be ``None``)."""
    parts = [str(p) for p in loc if not (isinstance(p, str) and p.startswith("function-"))]
    parts = [p for p in parts if p not in ("GridAxis",)]
    if not parts:
        return None, None
    if len(parts) == 1:
        return (parts[0], None) if parts[0] in Config.model_fields else (None, parts[0])
    return parts[0], ".".join(parts[1:])


def _field_info(loc: tuple[Any, ...]) -> Any:
    model: Any = Config
    info = None
    for part in loc:
        fields = getattr(model, "model_fields", None)
        if not isinstance(fields, dict) or str(part) not in fields:
            return None
        info = fields[str(part)]
        model = info.annotation
    return info


_BOUNDS = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}


def _bounds_problem(err: Any) -> str:
    """``must be >= 0.01 and <= 1.5708, got 1e-12``: the violated bound and the field's other."""
    limit = next(iter(err.get("ctx", {}).values()), "?")
    text = f"{_BOUNDS[err['type']]} {limit:g}" if isinstance(limit, float) else \
        f"{_BOUNDS[err['type']]} {limit}"
    loc = tuple(err["loc"])
    row = _ROWS.get((str(loc[0]), str(loc[-1]))) if len(loc) >= 2 else None
    if row is not None:  # a sign constraint of a table row: say the whole range
        unit = "" if row.unit in ("", "1") else f" {row.unit}"
        return f"must be {text} (valid: {row.valid.text(row.unit)}), got {err.get('input')!r}{unit}"
    info = _field_info(loc)
    if info is not None:
        others = []
        for item in info.metadata:
            for attr, sign in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
                value = getattr(item, attr, None)
                if value is not None and f"{sign} {value}" != text and sign[0] != text[0]:
                    others.append(f"{sign} {value:g}" if isinstance(value, float) else f"{sign} {value}")
        text = " and ".join([text, *others])
    return f"must be {text}, got {err.get('input')!r}"


def validation_error(exc: ValidationError, source: str | None = None) -> ConfigError:
    """The `ConfigError` of the first problem of ``exc`` (with how many more)."""
    err = exc.errors()[0]
    msg = err["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        if msg.startswith(prefix):
            msg = msg[len(prefix) :]
    section, field = _location(tuple(err["loc"]))
    if err["type"] == "extra_forbidden":
        model: type[BaseModel] = Config
        for part in err["loc"][:-1]:
            model = model.model_fields[str(part)].annotation  # type: ignore[assignment]
        msg = f"unknown key; valid keys: {', '.join(model.model_fields)}"
    if err["type"] in _BOUNDS:
        msg = _bounds_problem(err)
    if section is None and field is None and msg.startswith("["):
        # a check across sections names its own "[section] field: problem"
        where, _, msg = msg.partition(": ")
        section, _, field = where[1:].partition("] ")
    elif section is None and field is None:
        field = "(top level)"
    more = len(exc.errors()) - 1
    suffix = f" (and {more} more problem{'s' if more > 1 else ''})" if more else ""
    return ConfigError(f"{msg}{suffix}", source=source, section=section, field=field or None)


def config_from_dict(data: dict[str, Any], source: str = "<config>") -> Config:
    """Validate a nested mapping into a `Config`; errors name ``source``."""
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise validation_error(exc, source) from None


def _load_yaml(text: str) -> Any:
    """``yaml.safe_load`` that refuses a key given twice in one mapping (YAML would keep the
    last silently; TOML already refuses it)."""
    import yaml  # type: ignore[import-untyped]

    class Loader(yaml.SafeLoader):
        pass

    def mapping(loader: Any, node: Any, deep: bool = False) -> Any:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
                seen.add(key)
            except TypeError:  # an unhashable key: yaml reports it itself
                continue
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark)
        return loader.construct_mapping(node, deep=deep)

    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    return yaml.load(text, Loader=Loader)  # a SafeLoader subclass (no arbitrary objects)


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
            data = _load_yaml(text)
            if data is None:
                data = {}
        else:
            data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: malformed TOML: {exc}") from None
    except Exception as exc:  # yaml.YAMLError and its subclasses
        mark, problem = getattr(exc, "problem_mark", None), getattr(exc, "problem", None)
        if mark is not None and problem:
            first = f"{problem} (line {mark.line + 1}, column {mark.column + 1})"
        else:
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
