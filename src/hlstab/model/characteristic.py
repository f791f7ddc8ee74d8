"""The characteristic function in its affine form (docs/model.md section 6).

Every model variant has the characteristic equation ``1 + Gamma(s) K(s) = 0``
with ``Gamma = G0hat + 1/(M s^2)`` (guideway plus vehicle compliance) and
``K`` the interface impedance.  Cleared of poles it is

    chi(s) = A(s) + (p + d s) B(s)

with ``p``, ``d`` the two parameters of the gain plane.  For the PD-controlled
magnet (``K = b (Kp - Kp_min + Kd s) / (s + a)``):

    A(s) = den_G(s) M s^2 (s + a),   B(s) = b den_G(s) (1 + M s^2 G0hat(s)),
    p = Kp - Kp_min,                  d = Kd,

which for the beam (``den_G = 1``) is docs/model.md's
``chi = M s^2 (s + a) + b (Kd s + Kp - Kp_min)(1 + M s^2 G0hat)``.
``den_G`` is the polynomial that clears the guideway's poles (1 for the beam).

Because ``chi`` is affine in ``(p, d)``, a root crosses the imaginary axis at
``s = i omega`` exactly when ``p = Re Z(omega)`` and ``d = Im Z(omega)/omega``
with ``Z = -A/B`` at ``s = i omega`` (the D-decomposition of section 7).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.guideway import Guideway
from ..model.suspension import MagnetSuspension

__all__ = ["Characteristic"]

Complex = NDArray[np.complex128]


@dataclass(frozen=True)
class Characteristic:
    """``chi(s) = A(s) + (p + d s) B(s)`` of one model at one speed ``v`` (m/s).

    ``a_poly`` is the polynomial part of ``A`` (highest power first, before the
    factor ``den_G``); ``beta`` scales ``B``; the user's gains are
    ``(p + p_offset, d)``.  ``chi ~ lead * s**order`` for ``|s| -> infinity``
    in ``Re s >= 0``.
    """

    guideway: Guideway
    v: float
    M: float
    a_poly: NDArray[np.float64]
    beta: float
    p_offset: float
    order: float
    lead: float

    @classmethod
    def magnet(cls, suspension: MagnetSuspension, guideway: Guideway, v: float) -> Characteristic:
        """The PD-controlled electromagnet on ``guideway`` at speed ``v``; gains ``(Kp, Kd)``."""
        den = np.atleast_1d(np.asarray(guideway.denominator, dtype=float))
        M, a = suspension.M, suspension.a
        return cls(
            guideway=guideway,
            v=float(v),
            M=M,
            a_poly=np.array([M, M * a, 0.0, 0.0]),
            beta=suspension.b,
            p_offset=suspension.Kp_min,
            order=3.0 + (len(den) - 1),
            lead=M * float(den[0]),
        )

    @classmethod
    def spring(cls, M: float, guideway: Guideway, v: float) -> Characteristic:
        """A linear spring-dashpot contact ``K = k_c + c_c s`` (the moving oscillator); gains
        ``(k_c, c_c)``: ``chi = den_G [M s^2 + (k_c + c_c s)(1 + M s^2 G0hat)]``."""
        den = np.atleast_1d(np.asarray(guideway.denominator, dtype=float))
        return cls(guideway=guideway, v=float(v), M=M, a_poly=np.array([M, 0.0, 0.0]), beta=1.0,
                   p_offset=0.0, order=2.0 + (len(den) - 1), lead=M * float(den[0]))

    @classmethod
    def moving_mass(cls, M: float, guideway: Guideway, v: float) -> Characteristic:
        """A rigid contact (``K -> infinity``): ``chi = den_G (1 + M s^2 G0hat)``, evaluated at
        the fixed "gains" ``(p, d) = (1, 0)``.

        For the beam ``chi ~ M s^2 / (2 sqrt(2) EI^(1/4) (rho s^2)^(3/4)) ~ s^(1/2)``.
        """
        order, lead = guideway.moving_mass_asymptote(M)
        return cls(guideway=guideway, v=float(v), M=M, a_poly=np.array([0.0]), beta=1.0,
                   p_offset=0.0, order=order, lead=float(lead))

    # ---- evaluation
    def _den(self) -> NDArray[np.float64]:
        return np.atleast_1d(np.asarray(self.guideway.denominator, dtype=float))

    def parts(self, s: ArrayLike) -> tuple[Complex, Complex]:
        """``A(s)`` and ``B(s)`` (guideway receptance on the physical sheet)."""
        s = np.asarray(s, dtype=np.complex128)
        A, _, B, _ = self.assemble(s, self.guideway.receptance(s, self.v))
        return A, B

    def parts_and_derivatives(self, s: ArrayLike) -> tuple[Complex, Complex, Complex, Complex]:
        """``A, dA/ds, B, dB/ds`` at ``s`` with the analytic ``dG0hat/ds``."""
        s = np.asarray(s, dtype=np.complex128)
        G, dG = self.guideway.receptance_and_derivative(s, self.v)
        A, dA, B, dB = self.assemble(s, G, dG)
        assert dA is not None and dB is not None  # assemble returns them whenever dG is given
        return A, dA, B, dB

    def assemble(
        self, s: Complex, G: Complex, dG: Complex | None = None
    ) -> tuple[Complex, Complex | None, Complex, Complex | None]:
        """``A, dA/ds, B, dB/ds`` from the guideway receptance ``G`` (and ``dG/ds``) at ``s``."""
        den = self._den()
        dden = np.polyder(den) if len(den) > 1 else np.array([0.0])
        Dg = np.polyval(den, s)
        Ap = np.polyval(self.a_poly, s)
        M = self.M
        A: Complex = np.asarray(Dg * Ap, dtype=np.complex128)
        B: Complex = np.asarray(self.beta * (Dg + M * s * s * Dg * G), dtype=np.complex128)
        if dG is None:
            return A, None, B, None
        dDg = np.polyval(dden, s)
        dAp = np.polyval(np.polyder(self.a_poly), s)
        dA = dDg * Ap + Dg * dAp
        dB = self.beta * (dDg + M * (2.0 * s * Dg * G + s * s * (dDg * G + Dg * dG)))
        return A, np.asarray(dA, dtype=np.complex128), B, np.asarray(dB, dtype=np.complex128)

    def term_scale(self, s: ArrayLike, p_gain: ArrayLike, d_gain: ArrayLike) -> NDArray[np.float64]:
        """Sum of the magnitudes of the terms of ``chi`` that can cancel at a zero:
        ``|A| + (|Kp| + |p_offset| + |d s|) beta (|den_G| + M |s|^2 |den_G G0hat|)``.

        ``|chi| / term_scale`` is the relative (backward) residual used to accept zeros.
        """
        s = np.asarray(s, dtype=np.complex128)
        G = self.guideway.receptance(s, self.v)
        Dg = np.polyval(self._den(), s)
        A = Dg * np.polyval(self.a_poly, s)
        b_terms = self.beta * (np.abs(Dg) + self.M * np.abs(s) ** 2 * np.abs(Dg * G))
        gains = np.abs(np.asarray(p_gain)) + abs(self.p_offset) + np.abs(np.asarray(d_gain) * s)
        return np.abs(A) + gains * b_terms

    def __call__(self, s: ArrayLike, p_gain: ArrayLike, d_gain: ArrayLike) -> Complex:
        """``chi(s)`` at user gains (e.g. ``Kp`` in V/m, ``Kd`` in V s/m); broadcasts."""
        s = np.asarray(s, dtype=np.complex128)
        A, B = self.parts(s)
        return A + (np.asarray(p_gain) - self.p_offset + np.asarray(d_gain) * s) * B

    def boundary(self, omega: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """D-decomposition curve at ``s = i omega`` (omega > 0): the user gains on it.

        ``Kp = Kp_min + Re Z``, ``Kd = Im Z / omega`` with ``Z = -A/B`` (docs/model.md section 7).
        """
        omega = np.asarray(omega, dtype=float)
        A, B = self.parts(1j * omega)
        Z = -A / B
        return self.p_offset + Z.real, Z.imag / omega
