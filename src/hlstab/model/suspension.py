"""The PD-controlled electromagnetic suspension (docs/model.md sections 2, 4 and 6).

`MagnetSuspension` holds the vehicle and magnet parameters and gives the
steady state, the linearised magnet impedance ``K(s)``, the published 3x3
matrix and the rigid-guideway Routh-Hurwitz condition.  Gains ``Kp`` (V/m) and
``Kd`` (V s/m) are arguments, not fields, because sweeps vary them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["MagnetSuspension", "SteadyState"]


@dataclass(frozen=True)
class SteadyState:
    """Equilibrium of the vehicle at speed ``v`` (docs/model.md section 4), SI units."""

    v: float  #: speed (m/s)
    I_ss: float  #: steady current (A)
    U_ss: float  #: steady voltage (V)
    force: float  #: magnet force M g (N)
    w0_ss: float  #: steady beam deflection under the vehicle (m, up positive)
    u_ss: float  #: steady vehicle displacement (m)


@dataclass(frozen=True)
class MagnetSuspension:
    """Vehicle mass ``M`` held by a magnet ``F = C I^2/Delta^2`` with coil resistance ``R``.

    ``gap`` is the nominal air gap ``Delta_ss``; ``g`` gravity.
    """

    M: float
    C: float
    R: float
    gap: float
    g: float = 9.81

    # ---- derived quantities (docs/model.md section 4)
    @property
    def b(self) -> float:
        """``b = I_ss / Delta_ss = sqrt(M g / C)`` (A/m)."""
        return float(np.sqrt(self.M * self.g / self.C))

    @property
    def I_ss(self) -> float:
        """Steady current ``Delta_ss sqrt(M g / C)`` (A)."""
        return self.gap * self.b

    @property
    def U_ss(self) -> float:
        """Steady voltage ``R I_ss`` (V)."""
        return self.R * self.I_ss

    @property
    def a(self) -> float:
        """Inverse coil time constant ``a = Delta_ss R / (2 C)`` (1/s)."""
        return self.gap * self.R / (2.0 * self.C)

    @property
    def Kp_min(self) -> float:
        """``Kp_min = R I_ss / Delta_ss`` (V/m): below it every speed is unstable."""
        return self.R * self.b

    @property
    def k_i(self) -> float:
        """Force-current gain ``2 C I_ss / Delta_ss^2`` (N/A)."""
        return 2.0 * self.C * self.I_ss / self.gap**2

    @property
    def k_e(self) -> float:
        """Negative magnetic stiffness ``2 C I_ss^2 / Delta_ss^3`` (N/m)."""
        return 2.0 * self.C * self.I_ss**2 / self.gap**3

    def steady_state(self, static_receptance: float, v: float = 0.0) -> SteadyState:
        """Equilibrium given ``G0hat(0)`` of the guideway at speed ``v``.

        ``w0_ss = -M g G0hat(0)``; ``u_ss = w0_ss - Delta_ss``.
        """
        force = self.M * self.g
        w0 = -force * float(np.real(static_receptance))
        return SteadyState(v=v, I_ss=self.I_ss, U_ss=self.U_ss, force=force, w0_ss=w0,
                           u_ss=w0 - self.gap)

    # ---- linear model (docs/model.md section 6)
    def impedance(self, s: ArrayLike, Kp: ArrayLike, Kd: ArrayLike) -> NDArray[np.complex128]:
        """Magnet impedance ``K(s) = b (Kp - Kp_min + Kd s) / (s + a)`` (N/m)."""
        s = np.asarray(s, dtype=np.complex128)
        return self.b * (np.asarray(Kp) - self.Kp_min + np.asarray(Kd) * s) / (s + self.a)

    def matrix(
        self, s: ArrayLike, Kp: ArrayLike, Kd: ArrayLike, receptance: ArrayLike
    ) -> NDArray[np.complex128]:
        """The published 3x3 matrix in ``(w0_tr, u_tr, I_tr)``, shape ``(..., 3, 3)``.

        Rows (docs/model.md section 6), with ``d = w0 - u`` and ``F_tr = k_i i - k_e d``:

        * beam convolution: ``w0 + G0hat F_tr = 0``;
        * vehicle: ``u - F_tr / (M s^2) = 0``;
        * current: ``(s + a) i - (a/R) (Kp + (Kd + k_i) s) d = 0``, which carries
          ``Kp``, not ``Kp - Kp_min``.

        Its determinant is ``chi(s) / (M s^2)`` (tested against
        `hlstab.characteristic.Characteristic`).
        """
        s, Kp, Kd, G = np.broadcast_arrays(
            np.asarray(s, dtype=np.complex128),
            np.asarray(Kp, dtype=np.complex128),
            np.asarray(Kd, dtype=np.complex128),
            np.asarray(receptance, dtype=np.complex128),
        )
        ki, ke = self.k_i, self.k_e
        Ms2 = self.M * s * s
        m = np.empty(s.shape + (3, 3), dtype=np.complex128)
        m[..., 0, 0] = 1.0 - G * ke
        m[..., 0, 1] = G * ke
        m[..., 0, 2] = G * ki
        m[..., 1, 0] = ke / Ms2
        m[..., 1, 1] = 1.0 - ke / Ms2
        m[..., 1, 2] = -ki / Ms2
        ctrl = (self.a / self.R) * (Kp + (Kd + ki) * s)
        m[..., 2, 0] = -ctrl
        m[..., 2, 1] = ctrl
        m[..., 2, 2] = s + self.a
        return m

    def rigid_polynomial(self, Kp: float, Kd: float) -> NDArray[np.float64]:
        """Rigid-guideway characteristic cubic ``M s^3 + M a s^2 + b Kd s + b (Kp - Kp_min)``."""
        return np.array([self.M, self.M * self.a, self.b * Kd, self.b * (Kp - self.Kp_min)])

    def rigid_stable(self, Kp: ArrayLike, Kd: ArrayLike) -> NDArray[np.bool_]:
        """Routh-Hurwitz on a rigid guideway: ``Kp > Kp_min`` and ``Kd > (Kp - Kp_min)/a``."""
        Kp = np.asarray(Kp, dtype=float)
        Kd = np.asarray(Kd, dtype=float)
        return (Kp > self.Kp_min) & (Kd > (Kp - self.Kp_min) / self.a)

    def rigid_kd_min(self, Kp: ArrayLike) -> NDArray[np.float64]:
        """The Routh-Hurwitz boundary ``Kd = (Kp - Kp_min)/a`` (V s/m)."""
        return (np.asarray(Kp, dtype=float) - self.Kp_min) / self.a
