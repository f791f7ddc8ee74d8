"""Interface kinds: what sits between the vehicle mass and the guideway (docs/model.md section 6).

Every variant shares ``1 + Gamma(s) K(s) = 0`` with the compliance
``Gamma = G0hat + 1/(M s^2)`` and the interface impedance ``K(s)``:

* `Magnet` - the PD-controlled electromagnet, ``K = b (Kp - Kp_min + Kd s) / (s + a)``;
* `ContactSpring` - a mechanical spring-dashpot, ``K = k_c + c_c s`` (the moving oscillator);
* `RigidContact` - ``K -> infinity`` (the moving mass), ``1 + M s^2 G0hat = 0``.

Each names its two gain-plane parameters (``gain_axes``: HDF5 name and SI unit) and builds
the characteristic function on any `Guideway`. Only the magnet
has a nonlinearity (``F = C I^2 / Delta^2``); the other two are linear models.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

from .characteristic import Characteristic
from .guideway import Guideway
from .suspension import MagnetSuspension

__all__ = ["INTERFACES", "ContactSpring", "Interface", "Magnet", "RigidContact"]

GainAxes = tuple[tuple[str, str], tuple[str, str]]


class Interface(Protocol):
    """An interface kind: its name in files and configs, its gain axes, its ``chi``."""

    name: ClassVar[str]
    gain_axes: ClassVar[GainAxes]
    #: whether the interface force is nonlinear in the gap (Hopf criticality, simulation)
    nonlinear: ClassVar[bool]

    def characteristic(self, guideway: Guideway, v: float) -> Characteristic:
        """``chi`` on ``guideway`` at speed ``v`` (m/s)."""
        ...


@dataclass(frozen=True)
class Magnet:
    """The PD-controlled electromagnet (gains ``Kp`` in V/m, ``Kd`` in V s/m)."""

    suspension: MagnetSuspension
    name: ClassVar[str] = "ems"
    gain_axes: ClassVar[GainAxes] = (("kp", "V/m"), ("kd", "V*s/m"))
    nonlinear: ClassVar[bool] = True

    def characteristic(self, guideway: Guideway, v: float) -> Characteristic:
        return Characteristic.magnet(self.suspension, guideway, v)


@dataclass(frozen=True)
class ContactSpring:
    """A linear spring-dashpot contact (gains ``k_c`` in N/m, ``c_c`` in N s/m)."""

    M: float
    name: ClassVar[str] = "spring"
    gain_axes: ClassVar[GainAxes] = (("k_c", "N/m"), ("c_c", "N*s/m"))
    nonlinear: ClassVar[bool] = False

    def characteristic(self, guideway: Guideway, v: float) -> Characteristic:
        return Characteristic.spring(self.M, guideway, v)


@dataclass(frozen=True)
class RigidContact:
    """A rigid contact, the moving mass (no gains; the gain axes are kept for the layout)."""

    M: float
    name: ClassVar[str] = "mass"
    gain_axes: ClassVar[GainAxes] = (("k_c", "N/m"), ("c_c", "N*s/m"))
    nonlinear: ClassVar[bool] = False

    def characteristic(self, guideway: Guideway, v: float) -> Characteristic:
        return Characteristic.moving_mass(self.M, guideway, v)


#: the interface kinds by their name in configs and files
INTERFACES: dict[str, type[Magnet] | type[ContactSpring] | type[RigidContact]] = {
    cls.name: cls for cls in (Magnet, ContactSpring, RigidContact)
}
