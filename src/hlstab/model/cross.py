"""The cross receptance of the beam between two points (docs/model.md section 14).

``G(x, s)``, the beam's displacement at offset ``x`` from a unit impulse in the moving frame,
by residues of the quartic dispersion relation of section 5, with its analytic ``s``
derivative, vectorised over ``s`` and over arrays of offsets; and the guideway kinds of
the several-magnet model on one protocol (`CrossReceptance`): the beam (`BeamCross`) and
every guideway seen as one point (`SharedMass`: ``G_nm = G0hat`` for all pairs).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .guideway import Beam, Guideway, match_roots

__all__ = [
    "BeamCross",
    "Continuation",
    "CrossReceptance",
    "SharedMass",
    "cross_receptance",
    "cross_receptance_and_derivative",
    "dispersion_derivative",
    "track_wavenumbers",
]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

#: wavenumbers ``kappa`` (shape ``s.shape + (4,)``) and the labels of the roots summed for
#: ``x >= 0`` (the others for ``x < 0``): the beam's sheet, carried along a Newton path
Continuation = tuple[Complex, NDArray[np.bool_]]


# --------------------------------------------------------------------------- cross receptance


def dispersion_derivative(beam: Beam, kappa: Complex, s: Complex, v: float) -> Complex:
    """``dD/dkappa = 4 EI kappa^3 - 2 rho v^2 kappa - i v (2 rho s + c_d)`` (docs/model.md
    section 5); ``kappa`` of shape ``s.shape + (4,)``."""
    return (4.0 * beam.EI * kappa**3 - 2.0 * beam.rho * v * v * kappa
            - 1j * v * (2.0 * beam.rho * s[..., None] + beam.c_d))


def cross_receptance(
    beam: Beam, x: ArrayLike, s: ArrayLike, v: float, continuation: Continuation | None = None,
) -> Complex:
    """``G(x, s)`` (m/N) of docs/model.md section 14 by residues, shape ``s.shape + x.shape``.

    ``x >= 0``: ``i sum_{Im kappa_j > 0} exp(i kappa_j x) / D_kappa(kappa_j)``;
    ``x < 0``: ``-i sum_{Im kappa_j < 0} ...``.  The rule is applied at every ``s`` (the
    physical sheet of section 5); ``continuation = (kappa, upper)`` evaluates instead the
    analytic continuation along a path on which the roots ``upper`` were the upper ones.
    """
    return _residues(beam, x, (np.asarray(s, dtype=np.complex128), v), continuation, False)[0]


def cross_receptance_and_derivative(
    beam: Beam, x: ArrayLike, s: ArrayLike, v: float, continuation: Continuation | None = None,
) -> tuple[Complex, Complex]:
    """`cross_receptance` and ``dG/ds``, analytic: with ``kappa' = -D_s / D_kappa``,
    ``d/ds [e^{i kappa x} / D_kappa] = e^{i kappa x} [(i x / D_kappa - D_kk / D_kappa^2)
    kappa' - D_ks / D_kappa^2]``."""
    g, dg = _residues(beam, x, (np.asarray(s, dtype=np.complex128), v), continuation, True)
    assert dg is not None
    return g, dg


def _residues(
    beam: Beam, x: ArrayLike, at: tuple[Complex, float], continuation: Continuation | None,
    derivative: bool,
) -> tuple[Complex, Complex | None]:
    s, v = at
    x = np.asarray(x, dtype=float)
    if continuation is None:
        kappa = beam.wavenumbers(s, v)
        upper = kappa.imag > 0
    else:
        kappa, upper = continuation
    # broadcast: s.shape + x.shape + (4,)
    idx = (Ellipsis, *(None,) * x.ndim, slice(None))
    k = kappa[idx]
    up = upper[idx]
    dD = dispersion_derivative(beam, kappa, s, v)[idx]
    xx = x[..., None]
    ahead = xx >= 0
    use = np.where(ahead, up, ~up)
    sign = np.where(ahead, 1j, -1j)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv = np.where(use, 1.0 / dD, 0.0)
        ex = np.where(use, np.exp(1j * k * xx), 0.0)
        g = (sign * (ex * inv)).sum(axis=-1)
    if not derivative:
        return g, None
    D_s = (2.0 * beam.rho * (s[..., None] - 1j * kappa * v) + beam.c_d)[idx]
    D_kk = 12.0 * beam.EI * k * k - 2.0 * beam.rho * v * v
    D_ks = -2j * beam.rho * v
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        dk = -D_s * inv
        term = ex * ((1j * xx * inv - D_kk * inv * inv) * dk - D_ks * inv * inv)
        dg = (sign * np.where(use, term, 0.0)).sum(axis=-1)
    return g, dg


def track_wavenumbers(beam: Beam, previous: Complex, s: Complex, v: float) -> Complex:
    """The four wavenumbers at ``s`` continued from ``previous`` (the roots at a nearby
    point): Newton-polished, and where that does not give four distinct accurate roots
    solved afresh and matched to ``previous`` (`hlstab.model.guideway.match_roots`)."""
    k = beam.polish_wavenumbers(previous, s, v, steps=4)
    lam = beam.wavenumber_scale
    z = s[..., None] - 1j * k * v
    terms = (np.abs(beam.EI * k**4) + np.abs(beam.rho * z * z) + np.abs(beam.c_d * z) + beam.k_d)
    res = np.abs(beam.EI * k**4 + beam.rho * z * z + beam.c_d * z + beam.k_d) / terms
    gap = np.min(np.abs(k[..., :, None] - k[..., None, :]) / lam + 10.0 * np.eye(4), axis=(-2, -1))
    moved = np.max(np.abs(k - previous), axis=-1) / lam
    bad = ~((res <= 1e-12).all(axis=-1) & (gap > 1e-3) & (moved < 0.5 * gap))
    if np.any(bad):
        fresh = beam.wavenumbers(s[bad], v)
        k[bad] = match_roots(fresh, previous[bad])
    return k


class CrossReceptance(Protocol):
    """What the several-magnet model needs of a guideway: the matrix ``G(x_n - x_m, s)``."""

    @property
    def has_cuts(self) -> bool:
        """Whether ``G`` has cuts on the physical sheet (docs/model.md section 5)."""
        ...

    @property
    def poles_stable(self) -> bool:
        """Whether every pole of ``G`` lies in ``Re s < 0`` (the count needs it)."""
        ...

    @property
    def rational(self) -> tuple[Float, Float] | None:
        """Where ``G_nm = G0hat`` is rational: ``(numerator, denominator)`` of ``G0hat``
        (highest power first); None for the beam."""
        ...

    def matrix(self, offsets: Float, s: ArrayLike, v: float) -> Complex:
        """``G(offsets, s)`` on the physical sheet, shape ``s.shape + offsets.shape``."""
        ...

    def matrix_and_derivative(
        self, offsets: Float, s: ArrayLike, v: float, continuation: Continuation | None = None,
    ) -> tuple[Complex, Complex]:
        """``G`` and ``dG/ds`` (on the sheet carried by ``continuation`` if given)."""
        ...

    def start(self, s: Complex, v: float) -> Continuation | None:
        """The sheet labels at ``s`` for a Newton path (None: the guideway has no sheets)."""
        ...

    def follow(self, state: Continuation | None, s: Complex, v: float) -> Continuation | None:
        """The labels carried from ``state`` to the nearby points ``s``."""
        ...


@dataclass(frozen=True)
class BeamCross:
    """The infinite beam's cross receptance, exact by residues (`cross_receptance`)."""

    beam: Beam
    has_cuts: bool = True
    poles_stable: bool = True
    rational: None = None

    def matrix(self, offsets: Float, s: ArrayLike, v: float) -> Complex:
        return cross_receptance(self.beam, offsets, s, v)

    def matrix_and_derivative(
        self, offsets: Float, s: ArrayLike, v: float, continuation: Continuation | None = None,
    ) -> tuple[Complex, Complex]:
        return cross_receptance_and_derivative(self.beam, offsets, s, v, continuation)

    def start(self, s: Complex, v: float) -> Continuation:
        kappa = self.beam.wavenumbers(s, v)
        return kappa, kappa.imag > 0

    def follow(self, state: Continuation | None, s: Complex, v: float) -> Continuation:
        if state is None:
            return self.start(s, v)
        return track_wavenumbers(self.beam, state[0], s, v), state[1]


@dataclass(frozen=True)
class SharedMass:
    """Every magnet on the same guideway point: ``G_nm = G0hat(s)`` for all pairs (the lumped
    guideway; ``G = 0`` for the rigid one)."""

    guideway: Guideway

    @property
    def has_cuts(self) -> bool:
        return bool(self.guideway.has_cuts)

    @property
    def poles_stable(self) -> bool:
        den = np.atleast_1d(np.asarray(self.guideway.denominator, dtype=float))
        return bool(len(den) < 2 or np.all(np.roots(den).real < 0))

    @property
    def rational(self) -> tuple[Float, Float] | None:
        pair = self.guideway.rational_receptance()
        if pair is None:
            return None
        return (np.atleast_1d(np.asarray(pair[0], dtype=float)),
                np.atleast_1d(np.asarray(pair[1], dtype=float)))

    def matrix(self, offsets: Float, s: ArrayLike, v: float) -> Complex:
        g = np.asarray(self.guideway.receptance(s, v), dtype=np.complex128)
        return np.broadcast_to(g[(..., *(None,) * np.ndim(offsets))],
                               g.shape + np.shape(offsets)).copy()

    def matrix_and_derivative(
        self, offsets: Float, s: ArrayLike, v: float, continuation: Continuation | None = None,
    ) -> tuple[Complex, Complex]:
        g, dg = self.guideway.receptance_and_derivative(s, v)
        shape = np.shape(g) + np.shape(offsets)
        idx = (..., *(None,) * np.ndim(offsets))
        return (np.broadcast_to(np.asarray(g)[idx], shape).astype(np.complex128),
                np.broadcast_to(np.asarray(dg)[idx], shape).astype(np.complex128))

    def start(self, s: Complex, v: float) -> None:
        return None

    def follow(self, state: Continuation | None, s: Complex, v: float) -> None:
        return None
