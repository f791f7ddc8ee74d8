"""The physical model assembled from a validated config (the only bridge between
`hlstab.config` and the pure physics modules)."""

from __future__ import annotations

from dataclasses import dataclass

from ..config.schema import Config
from ..model.characteristic import Characteristic
from ..model.guideway import Beam, Guideway, LumpedGuideway, RigidGuideway
from ..model.suspension import MagnetSuspension, SteadyState
from .interface import INTERFACES, Interface, Magnet

__all__ = ["Model", "build_model"]


#: names and SI units of the two gain-plane parameters of each interface kind
GAIN_AXES: dict[str, tuple[tuple[str, str], tuple[str, str]]] = {
    name: cls.gain_axes for name, cls in INTERFACES.items()
}


@dataclass(frozen=True)
class Model:
    """Guideway, suspension and the beam used to define ``c_cr`` (speeds are ``v/c_cr``).

    ``interface`` names the interface kind (`hlstab.model.interface.INTERFACES`):
    ``"ems"`` (the magnet, gains ``Kp``, ``Kd``), ``"spring"`` (gains ``k_c``, ``c_c``)
    or ``"mass"`` (rigid contact, no gains); `coupling` is that kind as an object.
    """

    guideway: Guideway
    suspension: MagnetSuspension
    beam: Beam
    interface: str = "ems"

    @property
    def critical_speed(self) -> float:
        """``c_cr`` of the configured beam (m/s)."""
        return self.beam.critical_speed

    def speed(self, v_ratio: float) -> float:
        """Speed in m/s for ``v / c_cr``."""
        return float(v_ratio) * self.critical_speed

    @property
    def coupling(self) -> Interface:
        """The interface kind named by `interface`, as an object."""
        if self.interface == Magnet.name:
            return Magnet(self.suspension)
        return INTERFACES[self.interface](self.suspension.M)  # type: ignore[arg-type]

    def characteristic(self, v_ratio: float) -> Characteristic:
        """``chi`` of this model at ``v = v_ratio * c_cr``."""
        return self.coupling.characteristic(self.guideway, self.speed(v_ratio))

    def steady_state(self, v_ratio: float = 0.0) -> SteadyState:
        v = self.speed(v_ratio)
        g0 = complex(self.guideway.receptance(0.0, v))
        return self.suspension.steady_state(g0.real, v)


def build_model(config: Config) -> Model:
    """Physics objects (SI) for ``config``."""
    gw = config.guideway
    beam = Beam(EI=gw.EI, rho=gw.rho, k_d=gw.k_d, c_d=gw.c_d)
    guideway: Guideway = beam
    if gw.model == "rigid":
        guideway = RigidGuideway()
    elif gw.model == "lumped":
        guideway = lumped_equivalent(beam, gw.m_g, gw.k_g, gw.c_g)
    mg = config.magnet
    suspension = MagnetSuspension(M=config.vehicle.M, C=mg.C, R=mg.R, gap=mg.gap, g=mg.g)
    return Model(guideway=guideway, suspension=suspension, beam=beam,
                 interface=config.suspension.kind)


def lumped_equivalent(
    beam: Beam, m_g: float | None = None, k_g: float | None = None, c_g: float | None = None
) -> LumpedGuideway:
    """The one-degree-of-freedom guideway; unset values default to the beam's equivalent with
    the same static receptance (``k_g = 2 k_d / lambda = 1/G0hat(0)``) and the same cut-on
    frequency and damping ratio (``m_g = 2 rho / lambda``, ``c_g = 2 c_d / lambda``)."""
    length = 2.0 / beam.wavenumber_scale
    return LumpedGuideway(
        m_g=beam.rho * length if m_g is None else m_g,
        k_g=beam.k_d * length if k_g is None else k_g,
        c_g=beam.c_d * length if c_g is None else c_g,
    )
