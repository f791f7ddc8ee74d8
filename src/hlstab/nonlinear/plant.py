"""The plant of the nonlinear simulation: vehicle, magnet and controller (docs/model.md sections 2, 4, 8).

The model (docs/model.md section 2), with ``Delta = w0 - u`` the air gap:

    M u''  = F - M g,                 F = C I^2 / Delta^2
    dI/dt  = (Delta / 2C) (U - R I + (2 C I / Delta^2) dDelta/dt)
    U      = Kp (Delta - Delta_ss) + Kd dDelta/dt + U_ss       (optionally |U| <= U_max)
    w0(t)  = w0_ss - int_0^t G0(t - tau) (F(tau) - M g) dtau   (docs/model.md section 8)

from the steady state of section 4 at the speed ``v``, perturbed by the
initial offsets (`InitialState`).  Both solvers
(`hlstab.nonlinear.solvers`) carry the current through the variable
``q = I / Delta`` (A/m): the current equation is Kirchhoff's law for the flux
linkage ``L I = 2 C q``, so ``2 C q' = U - R q Delta`` and ``F = C q^2``; the force
is a function of the state and stays finite as the gap closes.  Physical limits
(section 8): the power stage is unidirectional, ``I >= 0`` - when ``q`` reaches
0 while ``U < 0`` the current stays at zero (``F = 0``: free fall) until ``U``
turns positive; a gap reaching 0 is a collision, which stops the run and is
reported with its time and impact speed.  A solver returns a
`Trajectory`; `hlstab.nonlinear.classify.classify` gives its verdict.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import UserError
from ..model.suspension import MagnetSuspension

if TYPE_CHECKING:
    from ..model.bridge import Model
    from .rational import RationalFit

__all__ = [
    "Float",
    "InitialState",
    "Plant",
    "SimulationError",
    "Trajectory",
    "output_times",
    "require_finite",
    "resolve_max_gap",
]

Float = NDArray[np.float64]


class SimulationError(UserError, ValueError):
    """A simulation that cannot be run as given: one line naming the parameter and the problem.

    ``parameter`` names the input at fault (``"gap_offset"``, ``"atol"``, ...;
    ``None`` when no single input is): the caller that knows where it came
    from (a config section, a flag) adds that.
    """

    def __init__(self, message: str, parameter: str | None = None) -> None:
        super().__init__(message)
        self.parameter = parameter

    def __reduce__(self) -> tuple[Any, ...]:  # picklable across worker processes
        return (type(self), (str(self), self.parameter))


def require_finite(name: str, value: float, minimum: float | None = None) -> float:
    """``value`` as a float if finite (and ``>= minimum``), else a `SimulationError` naming it."""
    x = float(value)
    if not math.isfinite(x):
        raise SimulationError(f"{name} = {value!r}: must be a finite number", parameter=name)
    if minimum is not None and x < minimum:
        raise SimulationError(f"{name} = {value!r}: must be at least {minimum:g}", parameter=name)
    return x


@dataclass(frozen=True)
class Plant:
    """Vehicle, magnet and controller around the steady state (docs/model.md sections 2, 4), SI.

    ``w0_ss`` and ``u_ss`` are the steady beam deflection and vehicle position
    at the simulated speed ``v`` (m/s; the speed at which the solvers evaluate
    the guideway); ``U_max = inf`` means no voltage limit.
    """

    M: float
    C: float
    R: float
    gap: float
    g: float
    Kp: float
    Kd: float
    w0_ss: float
    u_ss: float
    U_max: float = math.inf
    v: float = 0.0

    @property
    def weight(self) -> float:
        """``M g`` (N)."""
        return self.M * self.g

    @functools.cached_property
    def suspension(self) -> MagnetSuspension:
        """The magnet's steady state and derived constants (one place for their formulas)."""
        return MagnetSuspension(M=self.M, C=self.C, R=self.R, gap=self.gap, g=self.g)

    @property
    def b(self) -> float:
        """``b = I_ss / Delta_ss = sqrt(M g / C)``: the steady value of ``q = I/Delta`` (A/m)."""
        return self.suspension.b

    @property
    def I_ss(self) -> float:
        return self.suspension.I_ss

    @property
    def U_ss(self) -> float:
        return self.suspension.U_ss

    def voltage(self, gap: Any, gap_rate: Any) -> Any:
        """``U = Kp (Delta - Delta_ss) + Kd dDelta/dt + U_ss``, clipped to ``|U| <= U_max`` (V)."""
        U = self.Kp * (np.asarray(gap) - self.gap) + self.Kd * np.asarray(gap_rate) + self.U_ss
        return np.clip(U, -self.U_max, self.U_max) if math.isfinite(self.U_max) else U

    @classmethod
    def from_model(cls, model: Model, Kp: float, Kd: float, v_ratio: float,
                   U_max: float | None = None) -> Plant:
        """The plant of ``model`` at ``v = v_ratio c_cr`` with the gains (SI); inputs checked finite."""
        v_ratio = require_finite("v_ratio", v_ratio, 0.0)
        Kp, Kd = require_finite("Kp", Kp), require_finite("Kd", Kd)
        if U_max is not None and not (float(U_max) > 0):  # inf: no limit
            raise SimulationError(f"voltage_limit = {U_max!r}: must be > 0", parameter="voltage_limit")
        sus = model.suspension
        ss = model.steady_state(v_ratio)
        return cls(M=sus.M, C=sus.C, R=sus.R, gap=sus.gap, g=sus.g, Kp=float(Kp), Kd=float(Kd),
                   w0_ss=ss.w0_ss, u_ss=ss.u_ss,
                   U_max=math.inf if U_max is None else float(U_max), v=float(model.speed(v_ratio)))


@dataclass(frozen=True)
class InitialState:
    """Offsets from the steady state at ``t = 0``; the beam starts at its steady state.

    ``gap_offset`` (m): the vehicle starts ``gap_offset`` lower (larger gap);
    ``velocity_offset`` (m/s): vehicle velocity, up positive; ``current_offset`` (A).
    """

    gap_offset: float = 0.0
    velocity_offset: float = 0.0
    current_offset: float = 0.0

    def check(self, plant: Plant, max_gap: float | None = None) -> None:
        """Refuse offsets that are not finite, close the gap, start the vehicle lost (the gap at or
        above ``max_gap``, default `resolve_max_gap`) or reverse the current."""
        for name in ("gap_offset", "velocity_offset", "current_offset"):
            require_finite(name, getattr(self, name))
        gap0 = plant.gap + self.gap_offset
        if gap0 <= 0:
            raise SimulationError(
                f"gap_offset = {self.gap_offset:g} m closes the gap "
                f"(nominal {plant.gap:g} m) before the run starts", parameter="gap_offset"
            )
        gmax = resolve_max_gap(plant, max_gap)
        if gap0 >= gmax:
            raise SimulationError(
                f"gap_offset = {self.gap_offset:g} m starts the gap at {gap0:g} m, at or above the "
                f"gap at which the vehicle counts as lost (max_gap = {gmax:g} m)", parameter="gap_offset"
            )
        if plant.I_ss + self.current_offset < 0:
            raise SimulationError(
                f"current_offset = {self.current_offset:g} A would reverse the current "
                f"(I_ss = {plant.I_ss:.6g} A); the power stage is unidirectional",
                parameter="current_offset",
            )


@dataclass
class Trajectory:
    """Raw output of a solver, SI: samples plus how and when the run stopped.

    ``stop`` is ``None`` (ran to the end), ``"collision"`` (gap reached 0 at
    ``stop_time`` with closing speed ``impact_speed`` > 0) or ``"lost"`` (gap
    above ``max_gap``).  When the run stopped early the last sample is the
    stop event itself.  ``current_off`` lists the ``[start, end]`` intervals
    with the current at zero (end ``nan`` if it never came back).
    """

    time: Float
    gap: Float
    gap_rate: Float
    u: Float
    w0: Float
    current: Float
    voltage: Float
    force: Float
    stop: str | None = None
    stop_time: float = math.nan
    impact_speed: float = math.nan
    current_off: Float = field(default_factory=lambda: np.zeros((0, 2)))
    stats: dict[str, Any] = field(default_factory=dict)
    fit: RationalFit | None = None
    """The validated rational guideway the fast solver integrated (``None``: reference solver,
    or a state-space guideway given directly)."""


def output_times(duration: float, step: float) -> Float:
    """The sample times ``0, step, 2 step, ... <= duration`` shared by both solvers; a last
    sample rounded past ``duration`` (``1400 x 1e-3 = 1.4000000000000001``) is ``duration``
    (the integrators refuse output times beyond their span; nothing else changes)."""
    n = int(math.floor(duration / step * (1 + 1e-12)))
    return np.minimum(step * np.arange(n + 1, dtype=np.float64), duration)


def resolve_max_gap(plant: Plant, max_gap: float | None) -> float:
    """The gap (m) above which the vehicle counts as lost: ``max_gap``, default ``20 Delta_ss``."""
    return 20.0 * plant.gap if max_gap is None else float(max_gap)
