"""The plant of ``N`` magnets under one vehicle (docs/model.md sections 2, 8 and 14).

Each magnet ``n`` at ``x_n`` has the coil and PD loop of section 2 on its own gap
``Delta_n = w_n - u_n`` (the beam under it minus the vehicle there), the same gains for all
and its own feed-forward ``U_ss,n = R I_ss,n``; the body is ``modules`` (``N`` masses
``M/N``) or ``rigid`` (heave ``z`` and pitch ``theta``, ``u_n = z + x_n theta``).  In the
body's coordinates ``q`` (`hlstab.model.magnets.MagnetArray.body_coordinates`):

    u - u_ss = B q,     q'' = diag(w) B^T (F - F_ss)

(the steady forces carry the weight, so gravity drops out of the deviations).  The solvers
carry each current through ``q_n = I_n / Delta_n`` as the single magnet's do
(`hlstab.nonlinear.plant`); the clamp ``I_n >= 0`` and the collision act per magnet, and a
collision at any magnet ends the run, naming it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .plant import Float, InitialState, SimulationError, require_finite

if TYPE_CHECKING:
    from ..model.magnets import ArraySteadyState, MagnetArray

__all__ = ["ArrayInitialState", "ArrayPlant", "ArrayTrajectory", "body_offsets", "offsets_of"]


@dataclass(frozen=True)
class ArrayInitialState(InitialState):
    """`hlstab.nonlinear.plant.InitialState` with, optionally, each magnet's own gap offset
    (m, ``gap_offsets``, in the order of the layout) instead of ``gap_offset`` for all: a
    rigid body takes them as a heave and a pitch (`body_offsets`)."""

    gap_offsets: tuple[float, ...] | None = None

    def offsets(self, n: int) -> Float:
        """The gap offset of each of ``n`` magnets (m)."""
        if self.gap_offsets is None:
            return np.full(n, float(self.gap_offset))
        d = np.asarray(self.gap_offsets, dtype=float)
        if d.shape != (n,):
            raise SimulationError(f"gap_offsets: {d.size} offsets for {n} magnets",
                                  parameter="gap_offset")
        return d


def offsets_of(initial: InitialState, n: int) -> Float:
    """Each magnet's gap offset (m): `ArrayInitialState.offsets`, else ``gap_offset`` for all."""
    offsets = getattr(initial, "offsets", None)
    return offsets(n) if callable(offsets) else np.full(n, float(initial.gap_offset))


@dataclass(frozen=True, eq=False)
class ArrayPlant:
    """``N`` magnets, the body and the controller around the steady state, SI.

    ``positions`` (m), ``forces`` ``F_ss,n`` (N), ``w_ss``, ``u_ss`` (m, per magnet) from
    `hlstab.model.magnets.MagnetArray.steady_state` at the speed ``v``; ``body_B``
    (``N x nb``) and ``body_w`` (``nb``) the body's coordinates; ``U_max = inf``: no limit.
    """

    positions: Float
    body: str
    M: float
    C: float
    R: float
    gap: float
    g: float
    Kp: float
    Kd: float
    forces: Float
    w_ss: Float
    u_ss: Float
    body_B: Float
    body_w: Float
    J: float | None = None
    U_max: float = math.inf
    v: float = 0.0
    b: Float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "b", np.sqrt(self.forces / self.C))

    @property
    def n(self) -> int:
        return int(self.positions.size)

    @property
    def I_ss(self) -> Float:
        """Steady currents ``I_ss,n = Delta_ss b_n`` (A)."""
        return self.gap * self.b

    @property
    def U_ss(self) -> Float:
        """Steady voltages ``R I_ss,n`` (V)."""
        return self.R * self.I_ss

    @property
    def Kp_min(self) -> Float:
        return self.R * self.b

    def voltage(self, gap: Any, gap_rate: Any) -> Any:
        """``U_n = Kp (Delta_n - Delta_ss) + Kd Delta_n' + U_ss,n``, clipped to ``U_max`` (V);
        the magnet is the last axis."""
        U = self.Kp * (np.asarray(gap) - self.gap) + self.Kd * np.asarray(gap_rate) + self.U_ss
        return np.clip(U, -self.U_max, self.U_max) if math.isfinite(self.U_max) else U

    @classmethod
    def from_array(cls, array: MagnetArray, steady: ArraySteadyState, Kp: float, Kd: float,
                   U_max: float | None = None) -> ArrayPlant:
        """The plant of ``array`` at its ``steady`` state (speed ``steady.v``) and the gains."""
        Kp, Kd = require_finite("Kp", Kp), require_finite("Kd", Kd)
        if U_max is not None and not (float(U_max) > 0):
            raise SimulationError(f"voltage_limit = {U_max!r}: must be > 0", parameter="voltage_limit")
        B, w = array.body_coordinates()
        return cls(positions=np.asarray(array.positions, dtype=float), body=array.body,
                   M=array.M, C=array.C, R=array.R, gap=array.gap, g=array.g, Kp=float(Kp),
                   Kd=float(Kd), forces=np.asarray(steady.forces, dtype=float),
                   w_ss=np.asarray(steady.w, dtype=float), u_ss=np.asarray(steady.u, dtype=float),
                   body_B=np.asarray(B, dtype=float), body_w=np.asarray(w, dtype=float),
                   J=array.J, U_max=math.inf if U_max is None else float(U_max),
                   v=float(steady.v))

    def magnet_name(self, k: int) -> str:
        """``magnet 2 (x = 6 m)``: magnets counted from 1 in the order of the layout."""
        return f"magnet {k + 1} (x = {self.positions[k]:g} m)"

    def check(self, initial: InitialState, max_gap: float) -> None:
        """The single magnet's refusals (`hlstab.nonlinear.plant.InitialState.check`) for
        every magnet's starting gap and current."""
        for name in ("gap_offset", "velocity_offset", "current_offset"):
            require_finite(name, getattr(initial, name))
        d = offsets_of(initial, self.n)
        if not np.all(np.isfinite(d)):
            raise SimulationError("gap_offsets: must be finite numbers (m)", parameter="gap_offset")
        gap0 = self.gap + d
        if np.any(gap0 <= 0):
            k = int(np.argmin(gap0))
            raise SimulationError(f"gap_offset = {d[k]:g} m closes the gap of "
                                  f"{self.magnet_name(k)} before the run starts",
                                  parameter="gap_offset")
        if np.any(gap0 >= max_gap):
            k = int(np.argmax(gap0))
            raise SimulationError(f"gap_offset = {d[k]:g} m starts the gap of "
                                  f"{self.magnet_name(k)} at {gap0[k]:g} m, at or above the gap "
                                  f"at which the vehicle counts as lost (max_gap = {max_gap:g} m)",
                                  parameter="gap_offset")
        if np.any(self.I_ss + initial.current_offset < 0):
            raise SimulationError(f"current_offset = {initial.current_offset:g} A would reverse "
                                  "a magnet's current; the power stage is unidirectional",
                                  parameter="current_offset")


def body_offsets(plant: ArrayPlant, gap_offsets: Float) -> Float:
    """Body coordinates ``q`` with ``B q = -gap_offsets`` (each magnet's gap larger by its
    offset); refused when the body cannot take them (a rigid body of more than 2 magnets
    with offsets that are not a heave and a pitch)."""
    B = plant.body_B
    q, *_ = np.linalg.lstsq(B, -gap_offsets, rcond=None)
    if np.abs(B @ q + gap_offsets).max() > 1e-12 * max(1.0, float(np.abs(gap_offsets).max())):
        raise SimulationError("gap_offset: these per-magnet offsets are not a motion of the "
                              "rigid body (a heave and a pitch)", parameter="gap_offset")
    return np.asarray(q, dtype=float)


@dataclass
class ArrayTrajectory:
    """Raw output of an ``N``-magnet solver, SI: ``time`` (``T``) and per-magnet series
    ``T x N`` (the magnet the last axis), the stop and the magnet that stopped it.

    ``stop`` is ``None``, ``"collision"`` (gap ``stop_magnet`` reached 0 at ``stop_time``,
    closing speed ``impact_speed``) or ``"lost"`` (gap ``stop_magnet`` beyond ``max_gap``);
    ``current_off`` the ``[start, end]`` intervals with a current at zero and
    ``current_off_magnet`` whose (index from 0).
    """

    time: Float
    gap: Float
    gap_rate: Float
    u: Float
    w0: Float
    current: Float
    voltage: Float
    force: Float
    positions: Float
    stop: str | None = None
    stop_time: float = math.nan
    impact_speed: float = math.nan
    stop_magnet: int | None = None
    current_off: Float = field(default_factory=lambda: np.zeros((0, 2)))
    current_off_magnet: NDArray[np.int64] = field(
        default_factory=lambda: np.zeros(0, dtype=np.int64))
    stats: dict[str, Any] = field(default_factory=dict)
    fit: Any = None
    """The validated `hlstab.nonlinear.array_rational.MatrixFit` the fast solver integrated."""

    @property
    def n_magnets(self) -> int:
        return int(self.positions.size)

    def stop_message(self) -> str:
        """``collision at magnet 2 (x = 6 m) at t = 0.123 s`` (empty when it ran to the end)."""
        if self.stop is None or self.stop_magnet is None:
            return ""
        k = self.stop_magnet
        where = f"magnet {k + 1} (x = {self.positions[k]:g} m)"
        return f"{self.stop} at {where} at t = {self.stop_time:.6g} s"
