"""The ``[atlas]`` section: grids and run settings of a nonlinear outcome map (`hlstab atlas`).

The grids use the sweep grammar (``{start, stop, num}``, a list or one value):
``v_ratio``, ``Kp``, ``Kd``, any parameter axis that ``[sweep]`` accepts, and the
initial perturbation ``gap_offset`` / ``velocity_offset`` as axes (docs/model.md section 12:
the outcome may depend on the perturbation).  The run settings default to
``[simulation]``'s (``None`` here).  ``continuation = "Kd"`` (or ``"Kp"``) runs that axis
as a chain in both directions, each run starting from the end state of the previous one.
"""

from __future__ import annotations

from typing import Any

from pydantic import Field, ValidationInfo, field_validator, model_validator

from .grids import GridAxis, convert, parse_grid
from .parameters import SWEEPABLE, V_RATIO_RANGE, Parameter, parameter
from .schema import ParameterAxes, Section, check_in_range, grid_field

__all__ = ["ATLAS_AXES", "CONTINUABLE", "AtlasConfig"]

#: the axes an atlas may continue along (the plant and the guideway fit stay the same)
CONTINUABLE = ("Kp", "Kd")
#: inner axes of an atlas besides the gains
OFFSET_UNITS = {"gap_offset": "m", "velocity_offset": "m/s"}
ATLAS_AXES = ("v_ratio", "Kp", "Kd", "gap_offset", "velocity_offset", *SWEEPABLE)
_RUN_UNITS = {"duration": "s", "output_step": "s", "voltage_limit": "V", "max_gap": "m",
              "block": "s", "fit_band": "rad/s"}
#: settings and offset grids checked against the valid range of their [simulation] row
SIMULATION_ROWS = ("duration", "output_step", "voltage_limit", "max_gap", "fit_band", "gap_offset",
                   "velocity_offset")
#: bounds of ``block`` (s): the kernel's time between returns to Python (it changes no outcome)
BLOCK_RANGE = (1e-3, 3600.0)


def axis_row(name: str) -> Parameter | None:
    """The table row a grid ``name`` of [atlas] takes its unit and range from (``None``:
    ``v_ratio`` and the offsets, checked separately)."""
    if name in ("Kp", "Kd"):
        return parameter("control", name)
    if name in SWEEPABLE:
        return parameter(SWEEPABLE[name], name)
    return None


def _setting(unit: str, description: str, gt: float | None = 0.0) -> Any:
    return Field(default=None, gt=gt, description=description, json_schema_extra={"unit": unit})


class AtlasConfig(ParameterAxes, Section):
    """Grids and run settings of `hlstab atlas` (docs/model.md section 12).

    Default: 1.3 c_cr, 41 x 41 gains over the published window (0-60 kV/m,
    0-100 kV s/m), one perturbation (``[simulation] gap_offset``), 30 s runs.
    """

    section_name = "atlas"
    v_ratio: GridAxis = grid_field("v_ratio", {"start": 1.3, "stop": 1.3, "num": 1},
                                   "vehicle speed v / c_cr (dimensionless)")
    Kp: GridAxis = grid_field("Kp", {"start": 0.0, "stop": 6.0e4, "num": 41}, "proportional gains Kp")
    Kd: GridAxis = grid_field("Kd", {"start": 0.0, "stop": 1.0e5, "num": 41}, "derivative gains Kd")
    gap_offset: GridAxis | None = Field(
        default=None, description="initial gap perturbations (m; none: [simulation] gap_offset)",
        json_schema_extra={"unit": "m"})
    velocity_offset: GridAxis | None = Field(
        default=None, description="initial vehicle velocities (m/s, up positive; none: "
        "[simulation] velocity_offset)", json_schema_extra={"unit": "m/s"})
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
    continuation: str | None = Field(
        default=None, description="continue along this axis ('Kp' or 'Kd'), up and down, each "
        "run from the previous run's end state (none: every point from the perturbation)")
    duration: float | None = _setting("s", "simulated time per point (none: [simulation]'s)")
    output_step: float | None = _setting("s", "sample spacing of the histories (none: [simulation]'s)")
    voltage_limit: float | None = _setting("V", "power-stage limit |U| <= U_max (none: [simulation]'s)")
    max_gap: float | None = _setting("m", "gap above which the vehicle is lost (none: [simulation]'s)")
    settle_tolerance: float | None = Field(
        default=None, gt=0, lt=1, description="relative amplitude change of a settled cycle "
        "(none: [simulation]'s)")
    fit_band: float | None = _setting("rad/s", "band of the guideway fit (none: the largest "
                                      "automatic band over the gains of the speed)")
    fit_tolerance: float | None = Field(
        default=None, gt=0, lt=1, description="fit error bound (none: [simulation]'s)")
    steps_per_output: int = Field(default=1, ge=1, le=100,
                                  description="integrator steps per output sample")
    block: float = Field(default=1.0, ge=BLOCK_RANGE[0], le=BLOCK_RANGE[1],
                         description="time the integrator runs between returns to Python (s; "
                         "the early stop decides on 1 s windows, so it changes no outcome)",
                         json_schema_extra={"unit": "s"})
    settle_blocks: int = Field(default=4, ge=1, le=1000,
                               description="consecutive settled 1 s windows that stop a cycle early")
    early_stop: bool = Field(default=True, description="stop a point once its outcome is certain")

    @field_validator("*", mode="before")
    @classmethod
    def _parse(cls, value: Any, info: ValidationInfo) -> Any:
        name = str(info.field_name)
        if value is None:
            return value
        if name in OFFSET_UNITS:
            return parse_grid(value, OFFSET_UNITS[name])
        if name in _RUN_UNITS:
            return convert(value, _RUN_UNITS[name])
        if name in ATLAS_AXES:
            row = axis_row(name)
            return parse_grid(value, row.unit if row is not None else "")
        return value

    @field_validator("v_ratio")
    @classmethod
    def _speeds(cls, axis: GridAxis) -> GridAxis:
        if min(axis.values) < 0 or max(axis.values) > V_RATIO_RANGE.high:
            raise ValueError(f"speeds must be {V_RATIO_RANGE.text('c_cr')}, got "
                             f"{min(axis.values):g} .. {max(axis.values):g}")
        return axis

    @field_validator("*", mode="after")
    @classmethod
    def _grid_in_range(cls, axis: Any, info: ValidationInfo) -> Any:
        name = str(info.field_name)
        if name in SIMULATION_ROWS and axis is not None:  # as [simulation] checks them
            sim = parameter("simulation", name)
            if isinstance(axis, GridAxis):
                return check_in_range(sim, axis)
            problem = sim.range_problem(float(axis))
            if problem:
                raise ValueError(problem)
            return axis
        row = axis_row(name) if name in ATLAS_AXES and name != "v_ratio" else None
        if row is None or not isinstance(axis, GridAxis):
            return axis
        return check_in_range(row, axis)

    @model_validator(mode="after")
    def _steps_fit(self) -> AtlasConfig:
        if (self.duration is not None and self.output_step is not None
                and self.output_step > self.duration):
            raise ValueError(f"output_step: must not exceed duration ({self.output_step:g} s > "
                             f"{self.duration:g} s)")
        return self

    @field_validator("continuation")
    @classmethod
    def _continuable(cls, name: str | None) -> str | None:
        if name is not None and name not in CONTINUABLE:
            known = "an atlas axis" if name in ATLAS_AXES else "not an atlas axis"
            raise ValueError(f"unknown continuation axis {name!r} ({known}); give one of "
                             f"{', '.join(repr(a) for a in CONTINUABLE)}")
        return name

