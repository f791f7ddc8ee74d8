"""The physical model assembled from a validated config (the only bridge between
`hlstab.config` and the pure physics modules).

The model carries the vehicle's layout of magnets ([vehicle] magnets, body, J:
docs/model.md section 14): `Model.n_magnets`, `Model.magnet_array` (the
`hlstab.model.magnets.MagnetArray` on this guideway) and `Model.array_steady_state` (the
per-magnet equilibrium, a layout that needs a magnet to push refused as a `ConfigError`
naming ``[vehicle] magnets``).  The single-magnet accessors (`Model.characteristic`,
`Model.steady_state`) refuse a model of several magnets instead of answering for one.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from ..config.schema import Config
from ..errors import ConfigError, ParameterError
from ..model.characteristic import Characteristic
from ..model.guideway import Beam, Guideway, LumpedGuideway, RigidGuideway
from ..model.suspension import MagnetSuspension, SteadyState
from .interface import INTERFACES, Interface, Magnet
from .magnets import SINGLE, ArraySteadyState, BeamCross, CrossReceptance, Layout, MagnetArray, SharedMass

__all__ = ["Model", "build_model", "check_layout", "layout_of", "magnet_array"]

#: the [vehicle] key each `MagnetArray` input is read from
LAYOUT_FIELDS = {"positions": "magnets", "body": "body", "J": "J", "M": "M"}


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
    layout: Layout = SINGLE

    @property
    def n_magnets(self) -> int:
        """The number of magnets ``N`` of the layout (1: the single magnet)."""
        return self.layout.n

    def magnet_array(self) -> MagnetArray:
        """The layout's `hlstab.model.magnets.MagnetArray` on this guideway (`magnet_array`);
        a layout it refuses raises `ConfigError` naming its [vehicle] key."""
        try:
            return magnet_array(self, self.layout)
        except ParameterError as exc:
            raise layout_error(exc) from None

    def array_steady_state(self, v_ratio: float = 0.0) -> ArraySteadyState:
        """The per-magnet equilibrium at ``v = v_ratio c_cr`` (docs/model.md section 14); a
        layout that needs a magnet to push there raises `ConfigError` (``[vehicle] magnets``)."""
        array = self.magnet_array()
        try:
            return array.steady_state(self.speed(v_ratio))
        except ParameterError as exc:
            at = "at rest" if v_ratio == 0 else f"at v = {float(v_ratio):g} c_cr"
            raise layout_error(exc, f" ({at})") from None

    def single(self, what: str) -> None:
        """Refuse (`ConfigError`, ``[vehicle] magnets``) a single-magnet computation ``what`` on
        a model of several magnets."""
        if self.n_magnets > 1:
            raise ConfigError(f"{what} handles one magnet; this vehicle has {self.n_magnets}",
                              section="vehicle", field="magnets")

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
        """``chi`` of this model at ``v = v_ratio * c_cr`` (one magnet: `single`)."""
        self.single("the single-magnet characteristic function")
        return self.coupling.characteristic(self.guideway, self.speed(v_ratio))

    def steady_state(self, v_ratio: float = 0.0) -> SteadyState:
        """The single magnet's equilibrium (several magnets: `array_steady_state`)."""
        self.single("the single-magnet steady state")
        v = self.speed(v_ratio)
        g0 = complex(self.guideway.receptance(0.0, v))
        return self.suspension.steady_state(g0.real, v)


#: what `build_model` says to a caller that handles one magnet about a vehicle of several
ONE_MAGNET_ONLY = ("this computation handles one magnet; the vehicle has {n} (docs/magnets.md "
                   "lists the commands that take several)")


def build_model(config: Config, several_magnets: bool = False) -> Model:
    """Physics objects (SI) for ``config``.  A vehicle of several magnets ([vehicle]
    magnets) is built only for a caller that handles them (``several_magnets=True``), and
    its layout is checked at rest (a magnet that would push: `ConfigError`); any other
    caller gets a `ConfigError` naming ``[vehicle] magnets`` instead of one magnet's
    answer."""
    if config.vehicle.n_magnets > 1 and not several_magnets:
        raise ConfigError(ONE_MAGNET_ONLY.format(n=config.vehicle.n_magnets), section="vehicle",
                          field="magnets")
    gw = config.guideway
    beam = Beam(EI=gw.EI, rho=gw.rho, k_d=gw.k_d, c_d=gw.c_d)
    guideway: Guideway = beam
    if gw.model == "rigid":
        guideway = RigidGuideway()
    elif gw.model == "lumped":
        guideway = lumped_equivalent(beam, gw.m_g, gw.k_g, gw.c_g)
    mg = config.magnet
    suspension = MagnetSuspension(M=config.vehicle.M, C=mg.C, R=mg.R, gap=mg.gap, g=mg.g)
    model = Model(guideway=guideway, suspension=suspension, beam=beam,
                  interface=config.suspension.kind, layout=layout_of(config))
    if model.n_magnets > 1:
        model.array_steady_state(0.0)  # a layout that needs a magnet to push: refused here
    return model


def layout_of(config: Config) -> Layout:
    """The `Layout` of ``config``'s [vehicle] section."""
    vehicle = config.vehicle
    return Layout(tuple(vehicle.magnets), vehicle.body, vehicle.J)


def check_layout(config: Config, v_ratios: Iterable[float] = (0.0,)) -> None:
    """Refuse (`ConfigError` naming ``[vehicle] magnets``) a layout whose steady state needs a
    magnet to push at one of the speeds ``v_ratios`` (for a rigid body of three or more
    magnets the forces depend on the guideway, hence on the speed); nothing for one magnet."""
    if config.vehicle.n_magnets == 1:
        return
    model = build_model(config, several_magnets=True)
    for v_ratio in v_ratios:
        model.array_steady_state(v_ratio)


def layout_error(exc: ParameterError, where: str = "") -> ConfigError:
    """The `ConfigError` of a `MagnetArray` refusal, naming the [vehicle] key it came from."""
    return ConfigError(f"{exc.problem}{where}", section="vehicle",
                       field=LAYOUT_FIELDS.get(exc.parameter, exc.parameter))


def magnet_array(model: Model, layout: Layout | None = None) -> MagnetArray:
    """The `hlstab.model.magnets.MagnetArray` of ``model`` (its guideway, vehicle mass and
    magnet) with the magnets of ``layout`` (default: the model's own): the beam's cross
    receptance on a beam, every magnet on the same point otherwise (lumped, rigid).  Bad
    layouts raise `hlstab.errors.ParameterError` (`MagnetArray`)."""
    layout = model.layout if layout is None else layout
    gw: CrossReceptance = (BeamCross(model.beam) if model.guideway.has_cuts
                           else SharedMass(model.guideway))
    sus = model.suspension
    return MagnetArray(guideway=gw, positions=tuple(float(x) for x in layout.positions),
                       body=layout.body, M=sus.M, C=sus.C, R=sus.R, gap=sus.gap, g=sus.g,
                       J=layout.J)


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
