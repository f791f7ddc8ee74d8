"""The physical model assembled from a validated config (the only bridge between
:mod:`hlstab.config` and the pure physics modules)."""

from __future__ import annotations

from dataclasses import dataclass

from .characteristic import Characteristic
from .config import Config
from .guideway import Beam, Guideway
from .suspension import MagnetSuspension, SteadyState

__all__ = ["Model", "build_model"]


@dataclass(frozen=True)
class Model:
    """Guideway, suspension and the beam used to define ``c_cr`` (speeds are ``v/c_cr``)."""

    guideway: Guideway
    suspension: MagnetSuspension
    beam: Beam

    @property
    def critical_speed(self) -> float:
        """``c_cr`` of the configured beam (m/s)."""
        return self.beam.critical_speed

    def speed(self, v_ratio: float) -> float:
        """Speed in m/s for ``v / c_cr``."""
        return float(v_ratio) * self.critical_speed

    def characteristic(self, v_ratio: float) -> Characteristic:
        """``chi`` of this model at ``v = v_ratio * c_cr``."""
        return Characteristic.magnet(self.suspension, self.guideway, self.speed(v_ratio))

    def steady_state(self, v_ratio: float = 0.0) -> SteadyState:
        v = self.speed(v_ratio)
        g0 = complex(self.guideway.receptance(0.0, v))
        return self.suspension.steady_state(g0.real, v)


def build_model(config: Config) -> Model:
    """Physics objects (SI) for ``config``."""
    gw = config.guideway
    beam = Beam(EI=gw.EI, rho=gw.rho, k_d=gw.k_d, c_d=gw.c_d)
    mg = config.magnet
    suspension = MagnetSuspension(M=config.vehicle.M, C=mg.C, R=mg.R, gap=mg.gap, g=mg.g)
    return Model(guideway=beam, suspension=suspension, beam=beam)
