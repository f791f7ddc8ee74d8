"""Guideway receptance at the contact point, ``G0hat(s)`` (docs/model.md section 5).

The guideway is seen by the rest of hlstab only through its point receptance
in the frame moving with the vehicle: the Laplace transform of the beam
displacement under the vehicle due to a unit upward impulse.  Three models
share one interface (`Guideway`):

* `Beam` - the infinite Euler-Bernoulli beam on a viscoelastic
  foundation, evaluated exactly by residues of the quartic dispersion
  relation ``D(kappa, s) = 0``;
* `RigidGuideway` - ``G0hat = 0``;
* `LumpedGuideway` - one mass-spring-damper, ``1/(m_g s^2 + c_g s + k_g)``.

Every function takes complex arrays of any shape and is vectorised.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "MAX_BRANCH_POINTS",
    "Beam",
    "Guideway",
    "LumpedGuideway",
    "WaveModel",
    "RigidGuideway",
    "conjugate_pairs",
    "depressed_quartic_roots",
    "match_roots",
]

Complex = NDArray[np.complex128]


# --------------------------------------------------------------------------- quartic


#: the cube roots of unity (Ferrari's three candidate resolvent roots; the compiled
#: kernels use the same values)
ROTATIONS = np.exp(2j * np.pi / 3.0) ** np.arange(3)


def depressed_quartic_roots(p: ArrayLike, q: ArrayLike, r: ArrayLike, polish: int = 2) -> Complex:
    """All four roots of ``x^4 + p x^2 + q x + r = 0`` for complex arrays (Ferrari).

    Returns an array of shape ``broadcast(p, q, r).shape + (4,)``.  The
    resolvent cubic root is chosen to maximise ``|2y - p|`` (the stable
    branch), and the roots are polished by ``polish`` Newton steps on the
    quartic itself, which brings them to machine precision except at
    (near-)double roots, where the roots are ill-conditioned anyway.
    """
    p, q, r = np.broadcast_arrays(
        np.asarray(p, dtype=np.complex128),
        np.asarray(q, dtype=np.complex128),
        np.asarray(r, dtype=np.complex128),
    )
    # Resolvent: 8 y^3 - 4 p y^2 - 8 r y + (4 p r - q^2) = 0, monic and depressed (y = t + p/6)
    a2 = -0.5 * p
    a1 = -r
    a0 = (4.0 * p * r - q * q) / 8.0
    pc = a1 - a2 * a2 / 3.0
    qc = 2.0 * a2**3 / 27.0 - a2 * a1 / 3.0 + a0
    disc = np.sqrt(qc * qc / 4.0 + pc**3 / 27.0)
    u1 = -0.5 * qc + disc
    u2 = -0.5 * qc - disc
    u = np.where(np.abs(u1) >= np.abs(u2), u1, u2)
    c = u ** (1.0 / 3.0)
    ck = c[..., None] * ROTATIONS
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(ck == 0, 0.0, ck - pc[..., None] / (3.0 * ck))
        ys = t - a2[..., None] / 3.0
        alpha2 = 2.0 * ys - p[..., None]
        # the candidate of largest |alpha2|, picked by flat indices (as take_along_axis)
        flat = np.argmax(np.abs(alpha2), axis=-1).ravel() + 3 * np.arange(p.size)
        y = ys.reshape(-1)[flat].reshape(p.shape)
        alpha = np.sqrt(alpha2.reshape(-1)[flat].reshape(p.shape))
        h = np.where(alpha == 0, 0.0, q / (2.0 * alpha))
    # x^4 + p x^2 + q x + r = (x^2 - alpha x + y + h)(x^2 + alpha x + y - h)
    d1 = np.sqrt(alpha * alpha - 4.0 * (y + h))
    d2 = np.sqrt(alpha * alpha - 4.0 * (y - h))
    x = np.empty(p.shape + (4,), dtype=np.complex128)
    x[..., 0] = (alpha + d1) / 2
    x[..., 1] = (alpha - d1) / 2
    x[..., 2] = (-alpha + d2) / 2
    x[..., 3] = (-alpha - d2) / 2
    return _polish_quartic(x, p[..., None], q[..., None], r[..., None], polish)


def _polish_quartic(x: Complex, p: Complex, q: Complex, r: Complex, steps: int) -> Complex:
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(steps):
            f = ((x * x + p) * x + q) * x + r
            df = (4.0 * x * x + 2.0 * p) * x + q
            x = x - np.where(df != 0, f / df, 0.0)
    return x


#: the 24 permutations of four roots, in itertools order (`match_roots`; the compiled
#: kernels' matching tries them in the same order)
PERMUTATIONS = np.array(list(itertools.permutations(range(4))), dtype=np.intp)


def conjugate_pairs(roots: Complex) -> Complex:
    """The roots of a polynomial with real symmetry (the set is closed under conjugation) in
    a canonical order that no rounding can swap: each root of ``Im > 0`` followed by its
    conjugate, and the real roots, all by increasing real part.

    A conjugate pair's two computed members differ in the last digits (a double root's
    ``polyroots`` accuracy is about 1e-11 here), so sorting them by their real parts would
    order a pair by rounding, which differs between CPUs; here each pair is the mean of its
    two members (exactly conjugate). A set that is not conjugate-symmetric to ``1e-6`` is
    returned sorted by ``(real, imag)``.
    """
    roots = np.asarray(roots, dtype=np.complex128)
    tol = 1e-9 * max(float(np.abs(roots).max(initial=0.0)), 1.0)
    upper, lower = roots[roots.imag > tol], roots[roots.imag < -tol]
    real = np.sort(roots[np.abs(roots.imag) <= tol].real)
    if upper.size != lower.size:
        return roots[np.lexsort((roots.imag, roots.real))]
    partner = np.argmin(np.abs(upper[:, None] - lower.conj()[None, :]), axis=1)
    if np.unique(partner).size != partner.size or np.any(
            np.abs(upper - lower[partner].conj()) > 1e-6 * np.maximum(np.abs(upper), 1.0)):
        return roots[np.lexsort((roots.imag, roots.real))]
    pairs = 0.5 * (upper + lower[partner].conj())
    keys = np.concatenate([pairs.real, real])
    items: list[tuple[complex, ...]] = [(complex(z), complex(z.conjugate())) for z in pairs]
    items += [(complex(x),) for x in real]
    ordered = [z for k in np.argsort(keys, kind="stable") for z in items[int(k)]]
    return np.array(ordered, dtype=np.complex128)


def match_roots(new: Complex, previous: Complex) -> Complex:
    """Reorder each row of ``new`` (shape ``(..., 4)``) to follow ``previous`` continuously.

    Picks, per row, the permutation of the four roots with the least total
    distance to ``previous``; used to carry root labels along a path in ``s``.
    """
    cand = new[..., PERMUTATIONS]  # (..., 24, 4)
    cost = np.abs(cand - previous[..., None, :]).sum(axis=-1)
    best = np.argmin(cost, axis=-1)
    return np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]


# --------------------------------------------------------------------------- interface


class Guideway(Protocol):
    """What the stability engine and the simulation need of a guideway model."""

    def receptance(self, s: ArrayLike, v: float) -> Complex:
        """``G0hat(s)`` at speed ``v`` (m/s), on the physical sheet."""
        ...

    def receptance_and_derivative(self, s: ArrayLike, v: float) -> tuple[Complex, Complex]:
        """``G0hat(s)`` and ``dG0hat/ds``."""
        ...

    @property
    def denominator(self) -> NDArray[np.float64]:
        """Polynomial (highest power first) that clears the poles of ``G0hat``.

        Multiplying the characteristic function by it keeps the latter free of
        poles, so that the argument principle counts zeros only. ``[1.0]`` for
        models without poles.
        """
        ...

    @property
    def has_cuts(self) -> bool:
        """Whether ``G0hat`` has cuts (a continuous spectrum) on the physical sheet
        (docs/model.md section 5): zeros must then be checked against the sheet."""
        ...

    def branch_points(self, v: float) -> Complex:
        """Branch points of ``G0hat`` at speed ``v`` (empty for rational receptances; at most
        `MAX_BRANCH_POINTS`)."""
        ...

    def kernel_parameters(self, v: float) -> NDArray[np.float64] | None:
        """The parameter pack of the compiled Newton kernels at speed ``v`` (the beam's, see
        `Beam.kernel_parameters`), or ``None``: no compiled kernel for this model (the
        vectorised numpy iteration runs)."""
        ...

    def wave_model(self) -> WaveModel | None:
        """The travelling-wave form of ``G0hat`` (wavenumbers continued along a Newton path,
        docs/model.md section 5), or ``None`` for a receptance evaluated directly."""
        ...

    def feature_frequency(self, v: float) -> float:
        """The highest frequency (rad/s) at which ``G0hat(i omega)`` has structure."""
        ...

    def rational_receptance(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """``(numerator, denominator)`` polynomials (highest power first) when ``G0hat``
        is rational and speed-independent; ``None`` for the beam."""
        ...

    def moving_mass_asymptote(self, M: float) -> tuple[float, float]:
        """``(order, lead)`` with ``den_G (1 + M s^2 G0hat) ~ lead s^order`` as
        ``|s| -> infinity`` in ``Re s >= 0`` (the rigid contact of docs/model.md section 6)."""
        ...


#: the most branch points any guideway model has (the beam's dispersion quartic in the
#: moving frame has six double roots in s, docs/model.md section 5); the width of the
#: per-slice ``branch_points`` arrays, NaN-padded
MAX_BRANCH_POINTS = 6


class WaveModel(Protocol):
    """A receptance from the wavenumbers of a dispersion relation (the beam): what a Newton
    iteration needs to continue the wavenumbers from point to point."""

    @property
    def wavenumber_scale(self) -> float: ...

    def wavenumbers(self, s: ArrayLike, v: float) -> Complex: ...

    def polish_wavenumbers(self, kappa: Complex, s: ArrayLike, v: float,
                           steps: int = 3) -> Complex: ...

    def scaled_coefficients(self, s: Complex, v: float) -> tuple[Complex, Complex, Complex]: ...

    def receptance_from_wavenumbers(self, kappa: Complex, s: ArrayLike, v: float,
                                    derivative: bool = False,
                                    upper: NDArray[np.bool_] | None = None) -> Any: ...


# --------------------------------------------------------------------------- beam


@dataclass(frozen=True)
class Beam:
    """Infinite Euler-Bernoulli beam on a viscoelastic (Kelvin) foundation.

    Parameters are docs/model.md's ``EI`` (N m^2), ``rho`` (kg/m), ``k_d`` (N/m^2)
    and ``c_d`` (N s/m^2).
    """

    EI: float
    rho: float
    k_d: float
    c_d: float

    # ---- derived scales (docs/model.md section 4)
    @property
    def critical_speed(self) -> float:
        """``c_cr = (4 EI k_d / rho^2)^(1/4)``: the minimum phase speed of free waves (m/s)."""
        return float((4.0 * self.EI * self.k_d / self.rho**2) ** 0.25)

    @property
    def wavenumber_scale(self) -> float:
        """``lambda = (k_d / 4 EI)^(1/4)`` (1/m)."""
        return float((self.k_d / (4.0 * self.EI)) ** 0.25)

    @property
    def denominator(self) -> NDArray[np.float64]:
        return np.array([1.0])

    def static_receptance(self) -> float:
        """``G0hat(0)`` at rest: ``lambda / (2 k_d)`` (m/N)."""
        return self.wavenumber_scale / (2.0 * self.k_d)

    def moving_load_receptance(self, v: float) -> float:
        """Undamped quasi-static receptance below ``c_cr``: ``lambda/(2 k_d sqrt(1-(v/c_cr)^2))``."""
        alpha = v / self.critical_speed
        if not 0 <= alpha < 1:
            raise ValueError("the moving-load closed form holds for 0 <= v < c_cr")
        return self.static_receptance() / np.sqrt(1.0 - alpha * alpha)

    def high_frequency_receptance(self, s: ArrayLike) -> Complex:
        """Leading term for ``|s| -> infinity``: ``1 / (2 sqrt(2) EI^(1/4) (rho s^2)^(3/4))``."""
        s = np.asarray(s, dtype=np.complex128)
        return 1.0 / (2.0 * np.sqrt(2.0) * self.EI**0.25 * self.rho**0.75 * s**1.5)

    # ---- dispersion relation
    def scaled_coefficients(self, s: Complex, v: float) -> tuple[Complex, Complex, Complex]:
        """``D / (EI lambda^4) = x^4 + P x^2 + Q x + R`` with ``kappa = lambda x``."""
        lam = self.wavenumber_scale
        scale = self.EI * lam**4  # = k_d / 4
        P = np.full(s.shape, -self.rho * v * v * lam**2 / scale, dtype=np.complex128)
        Q = -1j * v * (2.0 * self.rho * s + self.c_d) * lam / scale
        R = (self.rho * s * s + self.c_d * s + self.k_d) / scale
        return P, Q, R

    def wavenumbers(self, s: ArrayLike, v: float) -> Complex:
        """The four roots ``kappa`` (1/m) of ``D(kappa, s) = 0``, shape ``s.shape + (4,)``.

        ``D = EI kappa^4 + rho (s - i kappa v)^2 + c_d (s - i kappa v) + k_d``.
        """
        s = np.asarray(s, dtype=np.complex128)
        P, Q, R = self.scaled_coefficients(s, v)
        return self.wavenumber_scale * depressed_quartic_roots(P, Q, R)

    def polish_wavenumbers(self, kappa: Complex, s: ArrayLike, v: float, steps: int = 3) -> Complex:
        """Newton-polish roots ``kappa`` known approximately (e.g. at a nearby ``s``)."""
        s = np.asarray(s, dtype=np.complex128)
        P, Q, R = self.scaled_coefficients(s, v)
        lam = self.wavenumber_scale
        x = _polish_quartic(kappa / lam, P[..., None], Q[..., None], R[..., None], steps)
        return lam * x

    def _dD_dkappa(self, kappa: Complex, s: Complex, v: float) -> Complex:
        return (
            4.0 * self.EI * kappa**3
            - 2.0 * self.rho * v * v * kappa
            - 1j * v * (2.0 * self.rho * s[..., None] + self.c_d)
        )

    def receptance_from_wavenumbers(
        self,
        kappa: Complex,
        s: ArrayLike,
        v: float,
        derivative: bool = False,
        upper: NDArray[np.bool_] | None = None,
    ) -> Complex | tuple[Complex, Complex]:
        """Residue sum ``G0hat = i sum_{Im kappa_j > 0} 1 / D_kappa(kappa_j)`` (and ``dG0hat/ds``).

        The rule "roots with ``Im kappa > 0``" is applied for every ``s``: this is
        the physical sheet of docs/model.md section 5, equal to the Fourier integral
        over real ``kappa`` wherever no root is real.  Passing ``upper`` (which
        roots to sum) instead evaluates an analytic continuation: the labels of
        roots tracked continuously from a point where they were the upper ones.
        """
        s = np.asarray(s, dtype=np.complex128)
        if upper is None:
            upper = kappa.imag > 0
        dD = self._dD_dkappa(kappa, s, v)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(upper, 1.0 / dD, 0.0)
        g = 1j * inv.sum(axis=-1)
        if not derivative:
            return g
        # d/ds of 1/D_k(kappa(s), s) = -(D_kk kappa' + D_ks) / D_k^2, kappa' = -D_s / D_k
        D_s = 2.0 * self.rho * (s[..., None] - 1j * kappa * v) + self.c_d
        D_kk = 12.0 * self.EI * kappa * kappa - 2.0 * self.rho * v * v
        D_ks = -2j * self.rho * v
        with np.errstate(divide="ignore", invalid="ignore"):
            term = np.where(upper, (D_kk * (-D_s / dD) + D_ks) * inv * inv, 0.0)
        dg = -1j * term.sum(axis=-1)
        return g, dg

    def receptance(self, s: ArrayLike, v: float) -> Complex:
        """``G0hat(s)`` (m/N) at speed ``v`` (m/s) on the physical sheet (docs/model.md section 5)."""
        s = np.asarray(s, dtype=np.complex128)
        return self.receptance_from_wavenumbers(self.wavenumbers(s, v), s, v)  # type: ignore[return-value]

    def receptance_and_derivative(self, s: ArrayLike, v: float) -> tuple[Complex, Complex]:
        """``G0hat(s)`` and its analytic derivative ``dG0hat/ds`` (m/(N s^-1))."""
        s = np.asarray(s, dtype=np.complex128)
        return self.receptance_from_wavenumbers(self.wavenumbers(s, v), s, v, derivative=True)  # type: ignore[return-value]

    # ---- singular set of the physical sheet
    def branch_points(self, v: float) -> Complex:
        """The ``s`` where ``D`` has a double root in ``kappa`` (discriminant zero), in
        conjugate pairs (`conjugate_pairs`).

        For ``v > 0`` there are six (the discriminant is a degree-6 polynomial
        in ``s``); at rest the three-fold roots of ``rho s^2 + c_d s + k_d``.
        """
        lam = self.wavenumber_scale
        scale = self.EI * lam**4
        P = np.array([-self.rho * v * v * lam**2 / scale + 0j])
        Q = np.array([-1j * v * self.c_d * lam / scale, -2j * v * self.rho * lam / scale])
        R = np.array([self.k_d, self.c_d, self.rho], dtype=np.complex128) / scale
        pm = np.polynomial.polynomial
        if v == 0:
            roots = pm.polyroots(R)
        else:
            R2, R3, Q2 = pm.polymul(R, R), pm.polymul(pm.polymul(R, R), R), pm.polymul(Q, Q)
            Q4: Complex = pm.polymul(Q2, Q2)
            disc = pm.polyadd(256 * R3, -128 * P[0] ** 2 * R2)
            disc = pm.polyadd(disc, 144 * P[0] * pm.polymul(Q2, R))
            disc = pm.polyadd(disc, -27 * Q4)
            disc = pm.polyadd(disc, 16 * P[0] ** 4 * R)
            disc = pm.polyadd(disc, -4 * P[0] ** 3 * Q2)
            roots = pm.polyroots(disc)
        return conjugate_pairs(roots)

    def cut(self, kappa: ArrayLike, v: float) -> Complex:
        """The continuous spectrum in the moving frame: ``s = i kappa v + sigma(kappa)``.

        ``rho sigma^2 + c_d sigma + EI kappa^4 + k_d = 0``; returns both branches,
        shape ``kappa.shape + (2,)``.  The receptance jumps across these curves.
        """
        kappa = np.asarray(kappa, dtype=float)
        disc = np.sqrt(self.c_d**2 - 4.0 * self.rho * (self.EI * kappa**4 + self.k_d) + 0j)
        sigma = np.stack([(-self.c_d + disc), (-self.c_d - disc)], -1) / (2.0 * self.rho)
        return 1j * kappa[..., None] * v + sigma

    # ---- the Guideway protocol
    @property
    def has_cuts(self) -> bool:
        return True

    def kernel_parameters(self, v: float) -> NDArray[np.float64]:
        """``prm = [EI, rho, k_d, c_d, v, lam, EI lam^4]`` (``lam`` the wavenumber scale) of
        the compiled kernels (`hlstab.linear.eigenvalues`), which evaluate the beam's formulas
        of this class from it."""
        lam = self.wavenumber_scale
        return np.array([self.EI, self.rho, self.k_d, self.c_d, v, lam, self.EI * lam**4])

    def wave_model(self) -> Beam:
        return self

    def feature_frequency(self, v: float) -> float:
        """The cut-on ``sqrt(k_d/rho)`` or the largest imaginary part of a branch point
        (where the receptance varies on the scale of the damping), whichever is larger."""
        bp = self.branch_points(v)
        return float(max(np.sqrt(self.k_d / self.rho), np.abs(bp.imag).max()))

    def rational_receptance(self) -> None:
        return None

    def moving_mass_asymptote(self, M: float) -> tuple[float, float]:
        """``1 + M s^2 G0hat ~ M s^2 / (2 sqrt(2) EI^(1/4) (rho s^2)^(3/4)) ~ s^(1/2)``."""
        return 0.5, float(M / (2.0 * np.sqrt(2.0) * self.EI**0.25 * self.rho**0.75))


# --------------------------------------------------------------------------- comparison models


@dataclass(frozen=True)
class RigidGuideway:
    """A guideway that does not move: ``G0hat = 0``."""

    @property
    def denominator(self) -> NDArray[np.float64]:
        return np.array([1.0])

    def receptance(self, s: ArrayLike, v: float = 0.0) -> Complex:
        return np.zeros(np.shape(s), dtype=np.complex128)

    def receptance_and_derivative(self, s: ArrayLike, v: float = 0.0) -> tuple[Complex, Complex]:
        z = np.zeros(np.shape(s), dtype=np.complex128)
        return z, z.copy()

    has_cuts = False

    def branch_points(self, v: float = 0.0) -> Complex:
        return np.zeros(0, dtype=np.complex128)

    def kernel_parameters(self, v: float = 0.0) -> None:
        return None

    def wave_model(self) -> None:
        return None

    def feature_frequency(self, v: float = 0.0) -> float:
        return 1.0

    def rational_receptance(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return np.array([0.0]), np.array([1.0])

    def moving_mass_asymptote(self, M: float) -> tuple[float, float]:
        """``chi = 1``: the vehicle cannot move against a rigid contact on a rigid guideway."""
        return 0.0, 1.0


@dataclass(frozen=True)
class LumpedGuideway:
    """One mass-spring-damper: ``G0hat = 1 / (m_g s^2 + c_g s + k_g)`` (speed-independent)."""

    m_g: float
    k_g: float
    c_g: float

    @property
    def denominator(self) -> NDArray[np.float64]:
        return np.array([self.m_g, self.c_g, self.k_g])

    def receptance(self, s: ArrayLike, v: float = 0.0) -> Complex:
        s = np.asarray(s, dtype=np.complex128)
        return 1.0 / (self.m_g * s * s + self.c_g * s + self.k_g)

    def receptance_and_derivative(self, s: ArrayLike, v: float = 0.0) -> tuple[Complex, Complex]:
        s = np.asarray(s, dtype=np.complex128)
        den = self.m_g * s * s + self.c_g * s + self.k_g
        return 1.0 / den, -(2.0 * self.m_g * s + self.c_g) / den**2

    has_cuts = False

    def branch_points(self, v: float = 0.0) -> Complex:
        return np.zeros(0, dtype=np.complex128)

    def kernel_parameters(self, v: float = 0.0) -> None:
        return None

    def wave_model(self) -> None:
        return None

    def feature_frequency(self, v: float = 0.0) -> float:
        """The undamped natural frequency ``sqrt(k_g / m_g)``."""
        return float(np.sqrt(self.k_g / self.m_g))

    def rational_receptance(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return np.array([1.0]), self.denominator

    def moving_mass_asymptote(self, M: float) -> tuple[float, float]:
        """``den_G + M s^2 ~ (m_g + M) s^2``."""
        return 2.0, float(self.m_g + M)
