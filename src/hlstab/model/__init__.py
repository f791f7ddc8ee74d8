"""Pure physics (docs/model.md sections 1-6): guideway receptances, the magnet, the
characteristic function, and the one bridge from a validated config."""

from .bridge import GAIN_AXES, Model, build_model, lumped_equivalent
from .characteristic import Characteristic
from .guideway import Beam, Guideway, LumpedGuideway, RigidGuideway
from .interface import INTERFACES, ContactSpring, Interface, Magnet, RigidContact
from .suspension import MagnetSuspension, SteadyState

__all__ = [
    "GAIN_AXES",
    "INTERFACES",
    "ContactSpring",
    "Interface",
    "Magnet",
    "RigidContact",
    "Beam",
    "Characteristic",
    "Guideway",
    "LumpedGuideway",
    "MagnetSuspension",
    "Model",
    "RigidGuideway",
    "SteadyState",
    "build_model",
    "lumped_equivalent",
]
