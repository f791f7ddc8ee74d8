"""A stable, real rational fit of the guideway receptance: the state-space guideway (docs/model.md sec. 8).

The fast solver replaces the exact receptance ``G0hat(i omega)`` of the beam
(docs/model.md section 5) by a rational function

    G0hat(s) ~ G_fit(s) = sum_j r_j / (s - p_j) = C (s I - A)^(-1) B,

with every pole in ``Re s < 0``, poles and residues in conjugate pairs (a real
state-space model), no direct term and ``sum_j r_j = C B = 0`` (relative degree
2, so ``G_fit(s) ~ s^-2`` and the impulse response starts at 0, like the exact
``G0 ~ t^(1/2)``).  The guideway under the vehicle then obeys the linear ODE

    x' = A x + B f,    w0 = w0_ss + C x,    w0' = C A x + C B f,

driven by the force on the beam ``f = -(F - M g)``.

The fit is vector fitting (Gustavsen & Semlyen, relaxed form) with relative
weights ``1 / |G0hat|``: poles are relocated by solving the linearised
problem ``sigma(s) G0hat(s) = p(s)`` for the zeros of ``sigma``; unstable poles
are reflected into ``Re s < 0``; the residues are then fitted by linear least
squares with the poles fixed and ``sum r_j = 0`` imposed exactly.  The fit uses
``[0, fit_factor * omega_max]`` and is *validated* on a denser grid of
``[0, omega_max]`` (plus the frequency of every pole, where a spurious
resonance would show): the reported error is the maximum relative error
``|G_fit - G0hat| / |G0hat|`` there.  The order grows until that error is below
the tolerance; otherwise `FitError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.guideway import LumpedGuideway
from .plant import SimulationError

if TYPE_CHECKING:
    from ..model.guideway import Guideway

__all__ = [
    "FitError",
    "clean_poles",
    "expand_pairs",
    "fit_grids",
    "fit_residues",
    "pair_basis",
    "realify",
    "scaled_lstsq",
    "sigma_zeros",
    "FitSettings",
    "RationalFit",
    "StateSpaceGuideway",
    "feature_frequency",
    "fit_receptance",
    "state_space_guideway",
    "state_space_of_lumped",
]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]


class FitError(SimulationError):
    """The rational fit could not meet its error bound (one line naming ``fit_tolerance``)."""


@dataclass(frozen=True)
class FitSettings:
    """How `fit_receptance` searches: the fit band is ``fit_factor`` x the validated band;
    orders of 8 .. ``max_pairs`` complex pairs (plus as many real poles + 2); at most
    ``iterations`` pole relocations per order."""

    fit_factor: float = 4.0
    max_pairs: int = 16
    iterations: int = 20


# --------------------------------------------------------------------------- state space


@dataclass(frozen=True, eq=False)
class StateSpaceGuideway:
    """A rational guideway ``G0hat(s) = C (sI - A)^-1 B = sum_j r_j / (s - p_j)`` (m/N).

    ``A`` is real block-diagonal (a ``1x1`` block ``[p]`` per real pole, a
    ``2x2`` block ``[[Re p, Im p], [-Im p, Re p]]`` per conjugate pair); ``poles``
    and ``residues`` list every pole (both members of a pair).  The model is
    speed-independent (it was fitted at one speed): the ``v`` arguments exist
    for the `hlstab.guideway.Guideway` interface.
    """

    A: Float
    B: Float
    C: Float
    poles: Complex
    residues: Complex
    CA: Float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "CA", self.C @ self.A if self.A.size else np.zeros(0))

    @classmethod
    def from_poles(cls, poles: Complex, residues: Complex) -> StateSpaceGuideway:
        """Real realisation of ``sum r_j/(s - p_j)``; pairs must be closed under conjugation."""
        poles = np.asarray(poles, dtype=np.complex128)
        residues = np.asarray(residues, dtype=np.complex128)
        blocks_p: list[complex] = []
        blocks_r: list[complex] = []
        used = np.zeros(len(poles), dtype=bool)
        for i, p in enumerate(poles):
            if used[i]:
                continue
            used[i] = True
            if p.imag == 0.0:
                blocks_p.append(p)
                blocks_r.append(residues[i])
                continue
            j = int(np.argmin(np.abs(poles - np.conj(p)) + used * 1e300))
            if used[j] or abs(poles[j] - np.conj(p)) > 1e-9 * abs(p):
                raise ValueError("complex poles must come in conjugate pairs")
            used[j] = True
            q, r = (p, residues[i]) if p.imag > 0 else (poles[j], residues[j])
            blocks_p.append(q)
            blocks_r.append(r)
        n = sum(1 if p.imag == 0 else 2 for p in blocks_p)
        A = np.zeros((n, n))
        B = np.zeros(n)
        C = np.zeros(n)
        k = 0
        for p, r in zip(blocks_p, blocks_r, strict=True):
            # states scaled by |r| so that C is O(1) and every state is a displacement (m)
            scale = abs(r) if r != 0 else 1.0
            if p.imag == 0:
                A[k, k] = p.real
                B[k] = scale
                C[k] = r.real / scale
                k += 1
            else:
                # r/(s-p) + conj: with A = [[sg, w], [-w, sg]], B = [2, 0], C = [Re r, Im r]
                A[k : k + 2, k : k + 2] = [[p.real, p.imag], [-p.imag, p.real]]
                B[k] = 2.0 * scale
                C[k], C[k + 1] = r.real / scale, r.imag / scale
                k += 2
        return cls(A=A, B=B, C=C, poles=poles, residues=residues)

    @classmethod
    def empty(cls) -> StateSpaceGuideway:
        """The rigid guideway: no states, ``G0hat = 0``."""
        z = np.zeros(0)
        return cls(A=np.zeros((0, 0)), B=z, C=z.copy(), poles=np.zeros(0, complex),
                   residues=np.zeros(0, complex))

    @property
    def n_states(self) -> int:
        return int(self.A.shape[0])

    @property
    def direct_derivative(self) -> float:
        """``C B``: the jump of the impulse response at ``t = 0`` (0 for relative degree 2)."""
        return float(self.C @ self.B) if self.n_states else 0.0

    @property
    def denominator(self) -> Float:
        """Monic polynomial of the poles (ill-conditioned for many states; for the protocol)."""
        return np.real(np.poly(self.poles)) if self.n_states else np.array([1.0])

    def receptance(self, s: ArrayLike, v: float = 0.0) -> Complex:
        """``sum_j r_j / (s - p_j)`` (m/N)."""
        s = np.asarray(s, dtype=np.complex128)
        if not self.n_states:
            return np.zeros(s.shape, dtype=np.complex128)
        return (self.residues / (s[..., None] - self.poles)).sum(axis=-1)

    def receptance_and_derivative(self, s: ArrayLike, v: float = 0.0) -> tuple[Complex, Complex]:
        s = np.asarray(s, dtype=np.complex128)
        if not self.n_states:
            z = np.zeros(s.shape, dtype=np.complex128)
            return z, z.copy()
        d = s[..., None] - self.poles
        return (self.residues / d).sum(axis=-1), -(self.residues / (d * d)).sum(axis=-1)

    def impulse_response(self, t: ArrayLike) -> Float:
        """``G0(t) = sum_j r_j exp(p_j t)`` for ``t >= 0`` (m/(N s))."""
        t = np.asarray(t, dtype=float)
        if not self.n_states:
            return np.zeros(t.shape)
        return np.real((self.residues * np.exp(t[..., None] * self.poles)).sum(axis=-1))

    def static_receptance(self) -> float:
        return float(np.real(self.receptance(0.0)))


def state_space_of_rational(num: ArrayLike, den: ArrayLike) -> StateSpaceGuideway:
    """The exact state-space model of a strictly proper rational receptance
    ``num(s) / den(s)`` with simple poles (polynomials highest power first): poles
    ``p_j``, residues ``num(p_j) / (den_0 prod_{k != j} (p_j - p_k))``. A zero numerator
    gives the empty model (the rigid guideway)."""
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    if not np.any(num):
        return StateSpaceGuideway.empty()
    p = np.roots(den).astype(np.complex128)
    gaps = p[:, None] - p[None, :]
    off = ~np.eye(p.size, dtype=bool)
    scale = np.broadcast_to(np.maximum(np.abs(p), 1.0)[:, None], gaps.shape)
    if np.any(np.abs(gaps[off]) < 1e-12 * scale[off]):
        raise ValueError("critically damped lumped guideway: double pole not supported")
    np.fill_diagonal(gaps, 1.0)
    r = np.polyval(num, p) / (den[0] * np.prod(gaps, axis=1))
    if np.all(np.abs(p.imag) < 1e-14 * np.abs(p)):
        p, r = p.real.astype(np.complex128), r.real.astype(np.complex128)
    return StateSpaceGuideway.from_poles(p, r)


def state_space_of_lumped(g: LumpedGuideway) -> StateSpaceGuideway:
    """The exact two-state model of ``1 / (m_g s^2 + c_g s + k_g)``."""
    num, den = g.rational_receptance()
    return state_space_of_rational(num, den)


# --------------------------------------------------------------------------- vector fitting


def pair_basis(s: Complex, poles: Complex) -> Float:
    """Real-coefficient partial-fraction basis for poles listed once per pair (``Im p >= 0``).

    A real pole gives ``1/(s-p)``; a pair gives ``1/(s-p) + 1/(s-p*)`` and
    ``i/(s-p) - i/(s-p*)`` (coefficients ``c1, c2`` mean residue ``c1 + i c2`` at ``p``).
    """
    cols = []
    for p in poles:
        if p.imag == 0:
            cols.append(1.0 / (s - p))
        else:
            a, b = 1.0 / (s - p), 1.0 / (s - np.conj(p))
            cols.append(a + b)
            cols.append(1j * (a - b))
    return np.stack(cols, axis=-1)


def realify(M: Complex) -> Float:
    return np.concatenate([M.real, M.imag])


def scaled_lstsq(A: Float, b: Float) -> Float:
    """Column-scaled least squares by Householder QR.

    Written with ``einsum`` (numpy's own loops) instead of LAPACK: the problems
    are small (a few thousand rows, tens of columns) and multithreaded BLAS on
    a loaded machine made ``lstsq`` up to 50 times slower than this.
    """
    from scipy.linalg import solve_triangular

    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    R = A / scale
    y = np.array(b, dtype=float)
    m, n = R.shape
    for k in range(n):
        x = R[k:, k]
        norm = math.sqrt(float(np.einsum("i,i->", x, x)))
        if norm == 0.0:
            continue
        v = x.copy()
        v[0] += math.copysign(norm, x[0])
        vv = float(np.einsum("i,i->", v, v))
        w = np.einsum("i,ij->j", v, R[k:, k:]) * (2.0 / vv)
        R[k:, k:] -= v[:, None] * w[None, :]
        y[k:] -= v * (2.0 * float(np.einsum("i,i->", v, y[k:])) / vv)
    diag = np.abs(np.diag(R[:n, :n]))
    keep = diag > 1e-14 * diag.max()
    coef = np.zeros(n)
    idx = np.nonzero(keep)[0]
    coef[idx] = solve_triangular(np.triu(R[:n, :n])[np.ix_(idx, idx)], y[idx], check_finite=False)
    return coef / scale


def clean_poles(z: Complex, min_damping: float) -> Complex:
    """Poles once per pair (``Im >= 0``), reflected into and kept off the imaginary axis."""
    z = np.where(z.real > 0, -np.conj(z), z)
    mag = np.abs(z)
    z = np.where(-z.real < min_damping * mag, -min_damping * mag + 1j * z.imag, z)
    real = np.abs(z.imag) <= 1e-10 * mag
    out = np.concatenate([z[real].real.astype(np.complex128), z[(~real) & (z.imag > 0)]])
    return out


def _relocate(s: Complex, f: Complex, w: Float, poles: Complex, min_damping: float) -> Complex:
    """One relaxed vector-fitting step: the zeros of ``sigma`` become the new poles."""
    Phi = pair_basis(s, poles)
    n = Phi.shape[1]
    # unknowns: c (numerator p = Phi c), d (sigma = d0 + Phi d); relaxation row fixes the scale
    A = np.concatenate([Phi, -(f[:, None] * np.concatenate([np.ones((len(s), 1)), Phi], 1))], 1)
    A = A * w[:, None]
    Ar = realify(A.astype(np.complex128, copy=False))
    relax = np.zeros(Ar.shape[1])
    relax[n:] = np.concatenate([[len(s)], np.real(Phi.sum(axis=0))])
    relax *= np.linalg.norm(w * f) / len(s)
    Ar = np.vstack([Ar, relax])
    br = np.zeros(Ar.shape[0])
    br[-1] = np.linalg.norm(w * f)
    x = scaled_lstsq(Ar, br)
    return sigma_zeros(poles, cast(float, x[n]), x[n + 1 :], min_damping)


def sigma_zeros(poles: Complex, d0: float, d: Float, min_damping: float) -> Complex:
    """The zeros of ``sigma = d0 + pair_basis d`` (the relocated poles), cleaned by `clean_poles`."""
    n = len(d)
    if abs(d0) < 1e-8:
        d0 = 1e-8
    # zeros of sigma = d0 + sum: eig(A_s - B_s C_s / d0) of its real realisation
    k = 0
    As = np.zeros((n, n))
    Bs = np.zeros(n)
    for p in poles:
        if p.imag == 0:
            As[k, k] = p.real
            Bs[k] = 1.0
            k += 1
        else:
            As[k : k + 2, k : k + 2] = [[p.real, p.imag], [-p.imag, p.real]]
            Bs[k] = 2.0
            k += 2
    z = np.linalg.eigvals(As - np.outer(Bs, d) / d0)
    return clean_poles(cast(Complex, z), min_damping)


def fit_residues(s: Complex, f: Complex, w: Float, poles: Complex) -> Float:
    """Least-squares residues with ``sum of residues = 0`` imposed exactly (relative degree 2)."""
    Phi = pair_basis(s, poles)
    row = np.concatenate([[1.0] if p.imag == 0 else [2.0, 0.0] for p in poles])
    j = int(np.argmax(np.abs(row)))
    # x_j = -sum_{i != j} row_i x_i / row_j
    M = Phi - Phi[:, [j]] * (row / row[j])[None, :]
    keep = np.arange(Phi.shape[1]) != j
    y = scaled_lstsq(realify(M[:, keep] * w[:, None]), realify(f * w))
    x = np.zeros(Phi.shape[1])
    x[keep] = y
    x[j] = -(row[keep] @ y) / row[j]
    return x


def expand_pairs(poles: Complex, x: Float) -> tuple[Complex, Complex]:
    """Every pole and its residue (both members of each pair)."""
    P: list[complex] = []
    R: list[complex] = []
    k = 0
    for p in poles:
        if p.imag == 0:
            P.append(complex(p.real))
            R.append(complex(x[k]))
            k += 1
        else:
            r = complex(x[k], x[k + 1])
            P += [p, np.conj(p)]
            R += [r, np.conj(r)]
            k += 2
    return np.array(P), np.array(R)


@dataclass(frozen=True)
class RationalFit:
    """A validated rational fit of ``G0hat(i omega)`` at one speed.

    ``max_rel_error`` is the largest ``|G_fit - G0hat| / |G0hat|`` over
    ``n_validation`` frequencies in ``[0, omega_max]`` (rad/s), reached at
    ``omega_worst``; the fit itself used ``[0, omega_fit]``.
    """

    model: StateSpaceGuideway
    omega_max: float
    omega_fit: float
    max_rel_error: float
    omega_worst: float
    n_validation: int
    tolerance: float
    exact: bool = False

    @property
    def n_states(self) -> int:
        return self.model.n_states


def feature_frequency(guideway: Guideway | StateSpaceGuideway, v: float) -> float:
    """The highest frequency (rad/s) at which ``G0hat(i omega)`` has structure
    (`hlstab.model.guideway.Guideway.feature_frequency`; 1 rad/s for a given
    state-space model)."""
    if isinstance(guideway, StateSpaceGuideway):
        return 1.0
    return float(guideway.feature_frequency(v))


def fit_grids(omega_feat: float, omega_lo: float, omega_hi: float, n_lin: int, n_log: int) -> Float:
    lin = np.linspace(0.0, min(3.0 * omega_feat, omega_hi), n_lin)
    log = np.geomspace(max(omega_lo, 1e-6), omega_hi, n_log)
    return np.unique(np.concatenate([lin, log]))


def fit_receptance(
    guideway: Guideway,
    v: float,
    omega_max: float,
    tolerance: float = 1e-4,
    settings: FitSettings | None = None,
) -> RationalFit:
    """Fit ``guideway.receptance(i omega, v)`` by a stable real rational function (module docstring).

    ``omega_max`` (rad/s) is the band in which the relative error must stay
    below ``tolerance``.  Raises `FitError` when no order up to
    ``settings.max_pairs`` complex pairs (plus as many real poles) meets it.
    """
    if not omega_max > 0:
        raise ValueError("omega_max must be positive")
    cfg = settings or FitSettings()
    fit_factor, max_pairs, iterations = cfg.fit_factor, cfg.max_pairs, cfg.iterations
    omega_feat = feature_frequency(guideway, v)
    omega_fit = fit_factor * omega_max
    damping = 1e-3
    w_fit = fit_grids(omega_feat, 1e-3 * omega_feat, omega_fit, 601, 500)
    s_fit = cast(Complex, 1j * w_fit)
    f_fit = np.asarray(guideway.receptance(s_fit, v))
    if np.any(~np.isfinite(f_fit)) or np.any(f_fit == 0):
        raise FitError("the guideway receptance is zero or not finite on the imaginary axis")
    wt = 1.0 / np.abs(f_fit)
    w_val = fit_grids(omega_feat, 1e-4 * omega_feat, omega_max, 30001, 20000)
    f_val = np.asarray(guideway.receptance(1j * w_val, v))
    best: RationalFit | None = None
    for n_pairs in range(8, max_pairs + 1, 2):
        n_real = n_pairs + 2
        im = np.linspace(0.0, 2.0 * omega_feat, n_pairs + 1)[1:]
        poles = np.concatenate([
            -(0.03 * omega_feat + 0.05 * im) + 1j * im,
            -np.geomspace(1e-2 * omega_feat, 5.0 * omega_fit, n_real) + 0j,
        ])
        for _ in range(iterations):
            new = _relocate(s_fit, f_fit, wt, poles, damping)
            moved = len(new) != len(poles) or np.max(
                np.abs(np.sort_complex(new) - np.sort_complex(poles)) / np.abs(np.sort_complex(new))
            ) > 1e-7
            poles = new
            if not moved:
                break
        x = fit_residues(s_fit, f_fit, wt, poles)
        P, R = expand_pairs(poles, x)
        model = StateSpaceGuideway.from_poles(P, R)
        # validation: dense grid plus the frequency of every pole inside the band
        w_poles = np.abs(P.imag)
        w_poles = w_poles[w_poles <= omega_max]
        w_all = np.concatenate([w_val, w_poles])
        f_all = np.concatenate([f_val, np.asarray(guideway.receptance(1j * w_poles, v))])
        err = np.abs(model.receptance(1j * w_all) - f_all) / np.abs(f_all)
        k = int(np.argmax(err))
        fit = RationalFit(model=model, omega_max=float(omega_max), omega_fit=float(omega_fit),
                          max_rel_error=float(err[k]), omega_worst=float(w_all[k]),
                          n_validation=int(len(w_all)), tolerance=float(tolerance))
        if best is None or fit.max_rel_error < best.max_rel_error:
            best = fit
        if fit.max_rel_error <= tolerance:
            return fit
    assert best is not None
    raise FitError(
        f"rational fit of the guideway receptance: best relative error {best.max_rel_error:.2e} "
        f"(at {best.omega_worst:.4g} rad/s, {best.n_states} states) exceeds fit_tolerance "
        f"{tolerance:.2e} over 0-{omega_max:.4g} rad/s; raise fit_tolerance or lower fit_band",
        parameter="fit_tolerance",
    )


def state_space_guideway(
    guideway: Guideway, v: float, omega_max: float, tolerance: float = 1e-4
) -> RationalFit:
    """The state-space guideway for the fast solver: exact for a rational receptance
    (`rational_receptance`), fitted otherwise (the beam)."""
    if isinstance(guideway, StateSpaceGuideway):
        model: StateSpaceGuideway | None = guideway
    else:
        rational = guideway.rational_receptance()
        model = None if rational is None else state_space_of_rational(*rational)
    if model is not None:
        return RationalFit(model=model, omega_max=float(omega_max), omega_fit=float(omega_max),
                           max_rel_error=0.0, omega_worst=0.0, n_validation=0,
                           tolerance=float(tolerance), exact=True)
    return fit_receptance(guideway, v, omega_max, tolerance)
