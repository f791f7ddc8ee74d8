"""The parameter table: every physical quantity of a config, written down once.

Each `Parameter` row holds a quantity's config key and section, its
symbol (matplotlib mathtext, for chart labels), its SI unit (the unit of the
number stored in a `Config` and in result files), the
unit users read it in, its meaning, its default, whether it may be an outer
sweep axis, and its valid range.  Everything else is generated from this
table: the pydantic fields of `hlstab.config.schema` (unit conversion,
range check, description), the sweep axes (`SWEEPABLE`), the
parameter list of ``hlstab info``, the config reference in the README and
the docs, and (for the plot package, which may import this module: it is
pure data, no pydantic, no pint) the axis labels.

The valid ranges are wide enough for any real guideway and vehicle (several
decades around the published case, docs/model.md section 3) and narrow enough
that every command finishes: beyond them the adaptive frequency sampling or
the integrator would have to resolve features far finer than any real
system has (a resonance with no damping, a coil with no resistance), or the
arithmetic would overflow.

Order of the rows: the published case's parameters first (the order of
``hlstab info`` and of sweep axes in a file), then the comparison models'
(lumped guideway, contact spring), then the simulation's.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "MAX_MAGNETS", "PARAMETERS", "SWEEPABLE", "V_RATIO_RANGE", "Parameter", "ValidRange", "chart_labels",
    "find", "parameter", "section_parameters",
]


@dataclass(frozen=True)
class ValidRange:
    """``low <= x <= high`` (SI); with ``zero`` also ``x == 0`` (no damping, no offset)."""

    low: float
    high: float
    zero: bool = False

    def contains(self, value: float) -> bool:
         return (self.zero and value == 0.0) or self.low <= value <= self.high

    def text(self, unit: str) -> str:
         """The range as users read it: ``"between 1 and 1e+07 kg"`` (``"0 or between ..."``)."""
         unit = "" if unit in ("", "1") else f" {unit}"
         span = f"between {self.low:g} and {self.high:g}{unit}"
         return f"0 or {span}" if self.zero else span


@dataclass(frozen=True)
class Parameter:
    """One physical quantity of the config (one row of `PARAMETERS`).

    ``unit`` is the SI unit (a pint expression) of the stored value;
    ``user_unit`` the unit charts and examples show it in, with
    ``user_factor`` (SI value times factor = value in ``user_unit``).
    ``default`` ``None`` means "derived from other parameters" (see the
    description).  ``info``: listed by ``hlstab info``.  ``chart_unit``: charts show the
    ``user_unit`` (else the SI unit with an automatic prefix).
    """

    name: str
    section: str
    symbol: str
    unit: str
    description: str
    default: float | None
    valid: ValidRange
    sweepable: bool = False
    user_unit: str = ""
    user_factor: float = 1.0
    info: bool = False
    chart_unit: bool = False

    @property
    def shown_unit(self) -> str:
         """The unit charts show (``user_unit``, else the SI unit)."""
         return self.user_unit or self.unit

    def range_problem(self, value: float) -> str | None:
         """``None`` if ``value`` (SI) is valid, else the one-line problem naming the range."""
         if self.valid.contains(value):
             return None
         unit = "" if self.unit in ("", "1") else f" {self.unit}"
         return f"must be {self.valid.text(self.unit)}, got {value:g}{unit}"


#: every physical quantity of a config, in the order described in the module docstring
PARAMETERS: tuple[Parameter, ...] = (
    # --- the published case (docs/model.md section 3)
    Parameter("EI", "guideway", r"$EI$", "N*m^2", "bending stiffness EI", 2.5e10, ValidRange(1e5, 1e13),
        sweepable=True, user_unit="kN*m^2", user_factor=1e-3, info=True),
    Parameter("rho", "guideway", r"$\rho$", "kg/m", "beam mass per unit length rho", 1400.0,
        ValidRange(1.0, 1e6), sweepable=True, info=True),
    Parameter("k_d", "guideway", r"$k_d$", "N/m^2", "foundation stiffness per length k_d", 2.8e7,
        ValidRange(1e3, 1e11), sweepable=True, user_unit="kN/m^2", user_factor=1e-3, info=True),
    Parameter("c_d", "guideway", r"$c_d$", "N*s/m^2", "foundation damping per length c_d", 2.0e4,
        ValidRange(1.0, 1e8, zero=True), sweepable=True, user_unit="kN*s/m^2", user_factor=1e-3,
        info=True),
    Parameter("M", "vehicle", r"$M$", "kg", "vehicle mass M", 7650.0, ValidRange(1.0, 1e7), sweepable=True,
        info=True),
    Parameter("J", "vehicle", r"$J$", "kg*m^2",
        "pitch inertia J of a rigid body about its centre of mass (body = 'rigid' only; "
        "docs/model.md section 14)", None, ValidRange(1e-6, 1e13)),
    Parameter("C", "magnet", r"$C$", "N*m^2/A^2", "magnet constant C", 0.05, ValidRange(1e-6, 1e3),
        sweepable=True, info=True),
    Parameter("R", "magnet", r"$R$", "ohm", "coil resistance R (not in the published study)", 5.0,
        ValidRange(1e-4, 1e4), sweepable=True, info=True),
    Parameter("gap", "magnet", r"$\Delta_\mathrm{ss}$", "m", "nominal air gap Delta_ss", 0.015,
        ValidRange(1e-4, 1.0), sweepable=True, user_unit="mm", user_factor=1e3, info=True,
        chart_unit=True),
    Parameter("g", "magnet", r"$g$", "m/s^2", "gravitational acceleration g", 9.81, ValidRange(0.1, 100.0),
        info=True),
    Parameter("Kp", "control", r"$K_p$", "V/m", "proportional gain Kp (user unit kV/m)", 2.0e4,
        ValidRange(-1e10, 1e10), user_unit="kV/m", user_factor=1e-3, info=True,
        chart_unit=True),
    Parameter("Kd", "control", r"$K_d$", "V*s/m", "derivative gain Kd (user unit kV s/m)", 4.0e4,
        ValidRange(-1e10, 1e10), user_unit="kV*s/m", user_factor=1e-3, info=True,
        chart_unit=True),
    # --- comparison models: the lumped guideway and the contact spring (docs/model.md section 6)
    Parameter("m_g", "guideway", r"$m_g$", "kg", "lumped model: mass m_g (none: 2 rho/lambda)", None,
        ValidRange(1e-2, 1e9), sweepable=True),
    Parameter("k_g", "guideway", r"$k_g$", "N/m", "lumped model: stiffness k_g (none: 2 k_d/lambda)",
        None, ValidRange(1e2, 1e14), sweepable=True),
    Parameter("c_g", "guideway", r"$c_g$", "N*s/m", "lumped model: damping c_g (none: 2 c_d/lambda)",
        None, ValidRange(1e-2, 1e10, zero=True), sweepable=True),
    Parameter("k_c", "suspension", r"$k_c$", "N/m", "contact spring stiffness k_c (kind = 'spring')",
        1.0e7, ValidRange(1e2, 1e14)),
    Parameter("c_c", "suspension", r"$c_c$", "N*s/m", "contact dashpot c_c (kind = 'spring')", 0.0,
        ValidRange(1e-2, 1e10, zero=True)),
    # --- one nonlinear time history (docs/model.md sections 2 and 8)
    Parameter("duration", "simulation", r"$t_\mathrm{end}$", "s", "simulated time", 10.0,
        ValidRange(1e-6, 3600.0)),
    Parameter("output_step", "simulation", r"$\Delta t$", "s", "spacing of the written samples", 1e-3,
        ValidRange(1e-8, 1e3), user_unit="ms", user_factor=1e3),
    Parameter("gap_offset", "simulation", r"$\delta\Delta_0$", "m",
        "initial perturbation of the air gap (positive: larger gap)", 1e-3,
        ValidRange(-1.0, 10.0), user_unit="mm", user_factor=1e3),
    Parameter("velocity_offset", "simulation", r"$\dot u_0$", "m/s",
        "initial vehicle velocity (up positive)", 0.0, ValidRange(-100.0, 100.0)),
    Parameter("current_offset", "simulation", r"$\delta I_0$", "A",
        "initial perturbation of the magnet current", 0.0, ValidRange(-1e6, 1e6)),
    Parameter("voltage_limit", "simulation", r"$U_\mathrm{max}$", "V",
        "power-stage limit |U| <= U_max (none: unlimited)", None, ValidRange(1e-6, 1e9)),
    Parameter("time_step", "simulation", r"$h$", "s",
        "time step of the reference solver (rounded down to divide output_step)", 2e-4,
        ValidRange(1e-6, 1.0)),
    Parameter("fit_band", "simulation", r"$\omega_\mathrm{fit}$", "rad/s",
        "upper end of the band 0..fit_band where the fit error is bounded (none: 10 x the beam's "
        "highest feature frequency, at least 20 x the vehicle's and 1000 rad/s)", None,
        ValidRange(1e-2, 1e8)),
    Parameter("max_gap", "simulation", r"$\Delta_\mathrm{max}$", "m",
        "stop the run when the gap exceeds this (the vehicle is lost; none: 20 x gap)", None,
        ValidRange(1e-4, 20.0), user_unit="mm", user_factor=1e3),
)

_BY_KEY: dict[tuple[str, str], Parameter] = {(p.section, p.name): p for p in PARAMETERS}
assert len(_BY_KEY) == len(PARAMETERS), "a (section, name) appears twice in PARAMETERS"


def parameter(section: str, name: str) -> Parameter:
    """The row of ``[section] name`` (``KeyError`` if it is not a physical quantity)."""
    return _BY_KEY[(section, name)]


def section_parameters(section: str) -> tuple[Parameter, ...]:
    """The rows of one config section, in table order."""
    return tuple(p for p in PARAMETERS if p.section == section)


def find(name: str) -> Parameter | None:
    """The row of the physical parameter ``name`` outside [simulation] (sweep axes, chart
    labels; ``Kp``/``kp`` and ``Kd``/``kd`` both found), or ``None``."""
    lowered = {"kp": "Kp", "kd": "Kd"}.get(name, name)
    for p in PARAMETERS:
         if p.name == lowered and p.section != "simulation":
             return p
    return None


def chart_labels() -> dict[str, tuple[str, dict[str, tuple[str, float]]]]:
    """For the plot package: ``{axis name in a file: (symbol, {SI unit: (unit shown, factor)})}``
    of the gain-plane and outer-axis parameters (the gains are ``kp``, ``kd`` in files)."""
    out: dict[str, tuple[str, dict[str, tuple[str, float]]]] = {}
    for p in PARAMETERS:
        if p.section == "simulation" or not (p.sweepable or p.section in ("control", "suspension")):
            continue
        shown = {p.unit: (p.user_unit.replace("*", " "), p.user_factor)} if p.chart_unit else {}
        out[{"Kp": "kp", "Kd": "kd"}.get(p.name, p.name)] = (p.symbol, shown)
    return out


#: parameters that may be sweep axes, with the config section that holds them
SWEEPABLE: dict[str, str] = {p.name: p.section for p in PARAMETERS if p.sweepable}

#: the most magnets a vehicle may carry ([vehicle] magnets; docs/model.md section 14): the
#: count expands ``chi_N`` in ``2^N`` terms of the gains
MAX_MAGNETS = 10

#: valid speeds ``v / c_cr`` (sweep grids and [simulation] v_ratio): from rest to ten times
#: the critical speed (the published charts end at 2)
V_RATIO_RANGE = ValidRange(0.0, 10.0)
