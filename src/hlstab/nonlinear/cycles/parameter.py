"""Harmonic balance continued in a physical parameter (docs/model.md section 13).

`ParameterBalance` is a `CycleProblem` whose parameter ``p`` is any quantity the model is
built from (a [sweep] axis: ``R``, ``M``, ``C``, ``gap``, ``EI``, ``k_d`` ...): at each
``p`` it asks ``model_at(p)`` for the suspension, the guideway and the speed there and
solves the ordinary `HarmonicBalance` of that model at the fixed gains. The unknowns are
scaled by the **reference** point's steady state (its gap and ``q_ss = b``), fixed along
the branch, so that ``y`` means the same orbit at every ``p`` (a model's own scaling moves
with ``gap``, ``C``, ``M`` ...); the residual is that model's (its equations scaled by its
own steady state: the same zero set). ``dR/dp`` is a central difference (the model is
rebuilt at ``p +- h``).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ...model.guideway import Guideway
from ...model.suspension import MagnetSuspension
from .harmonic import HarmonicBalance
from .hill import HillCoefficients
from .orbit import PeriodicOrbit

__all__ = ["ModelAt", "ParameterBalance"]

Float = NDArray[np.float64]
#: ``p -> (suspension, guideway, speed v in m/s)`` of the model at parameter value ``p``
ModelAt = Callable[[float], tuple[MagnetSuspension, Guideway, float]]
_CACHE = 16
_STEP = 1e-5  # relative step of the central difference in p


@dataclass
class ParameterBalance:
    """The harmonic balance at gains ``kp``, ``kd`` along a physical parameter (module
    docstring). ``p0`` is the reference value (the scaling's steady state and ``p_scale =
    |p0|``)."""

    model_at: ModelAt
    p0: float
    kp: float
    kd: float
    harmonics: int = 12
    omega_ref: float = 50.0
    _cache: OrderedDict[float, HarmonicBalance] = field(default_factory=OrderedDict, repr=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.p0) and self.p0 != 0.0):
            raise ValueError(f"p0: a physical parameter is continued from a nonzero value, got {self.p0:g}")
        self.reference = self.at(self.p0)
        self.basis = self.reference.basis
        self.n = self.reference.n
        self.last_exponents: NDArray[np.complex128] | None = None

    # ---- the model at p
    def at(self, p: float) -> HarmonicBalance:
        """The ordinary harmonic balance of the model at ``p`` (parameter ``kd``, fixed)."""
        p = float(p)
        hb = self._cache.get(p)
        if hb is None:
            sus, gw, v = self.model_at(p)
            n_t = self.reference.basis.n_time if hasattr(self, "reference") else 0
            hb = HarmonicBalance(sus, gw, kp=self.kp, kd=self.kd, v=v, parameter="kd",
                                 harmonics=self.harmonics, time_samples=n_t,
                                 omega_ref=self.omega_ref)
            self._cache[p] = hb
            if len(self._cache) > _CACHE:
                self._cache.popitem(last=False)
        return hb

    def scales(self, p: float) -> Float:
        """``d y_p / d y``: the model's own unknowns per reference-scaled unknown (diagonal)."""
        ref, sus = self.reference.suspension, self.at(p).suspension
        m = self.basis.size
        return np.concatenate([np.full(m, ref.gap / sus.gap), np.full(m, ref.b / sus.b), [1.0]])

    def local(self, y: Float, p: float) -> Float:
        """The unknowns of the model at ``p`` for the reference-scaled ``y``."""
        return np.asarray(y, dtype=float) * self.scales(p)

    # ---- bookkeeping (as `HarmonicBalance`)
    def gains(self, p: float) -> tuple[float, float, float]:
        """``(kp, kd, v)`` at ``p`` (the speed of the model there)."""
        return self.kp, self.kd, self.at(p).v

    @property
    def p_scale(self) -> float:
        return abs(self.p0)

    def split(self, y: Float) -> tuple[Float, Float, float]:
        return self.reference.split(y)

    def pack(self, gap: Float, q: Float, omega: float) -> Float:
        return self.reference.pack(gap, q, omega)

    def guess(self, amplitude: float, omega: float, kp: float, kd: float) -> Float:
        """The linear Hopf mode of gap amplitude ``amplitude`` about the **reference**
        model's equilibrium (reference-scaled; `HarmonicBalance.guess`): at a branch from a
        Hopf point the reference is the Hopf point's model, so this is its mode."""
        return self.reference.guess(amplitude, omega, kp, kd)

    # ---- CycleProblem
    def active_set(self, y: Float, p: float) -> NDArray[np.bool_]:
        return self.at(p).active_set(self.local(y, p), self.kd)

    def residual(self, y: Float, p: float, active: NDArray[np.bool_] | None = None) -> Float:
        return self.at(p).residual(self.local(y, p), self.kd, active)

    def jacobian(self, y: Float, p: float, active: NDArray[np.bool_] | None = None) -> tuple[Float, Float]:
        J, _ = self.at(p).jacobian(self.local(y, p), self.kd, active)
        h = _STEP * abs(self.p0)
        dp = (self.residual(y, p + h, active) - self.residual(y, p - h, active)) / (2 * h)
        return J * self.scales(p)[None, :], dp

    def hill_coefficients(self, y: Float, p: float) -> HillCoefficients:
        return self.at(p).hill_coefficients(self.local(y, p), self.kd)

    def orbit_shape(self, y: Float, p: float) -> PeriodicOrbit:
        return self.orbit(y, p, multipliers=False)

    def orbit(self, y: Float, p: float, multipliers: bool = True, n_time: int = 0) -> PeriodicOrbit:
        hb = self.at(p)
        hb.last_exponents = self.last_exponents  # the branch's seeds, whichever model solves
        o = hb.orbit(self.local(y, p), self.kd, multipliers=multipliers, n_time=n_time)
        if multipliers:
            self.last_exponents = hb.last_exponents
        return o
