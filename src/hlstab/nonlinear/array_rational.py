"""One state-space guideway for ``N`` magnets: the matrix ``G(x_n - x_m, s)`` fitted with
common poles (docs/model.md sections 8 and 14).

The fast solver of several magnets needs the guideway seen by all of them as one linear
system with ``N`` inputs (the forces on the beam, down positive) and ``N`` outputs (the beam
displacement at each magnet):

    x' = A x + B f,    w = w_ss + C x,    w' = C A x + C B f,
    C (sI - A)^-1 B = sum_j R_j / (s - p_j)  ~  G(x_n - x_m, s),

every pole ``p_j`` shared by every entry (`StateSpaceArray`).  The offsets are fixed in the
moving frame, so the fit belongs to one speed, like the single magnet's.

The fit (`fit_receptance_matrix`) is vector fitting of several responses with one set of
poles (Gustavsen & Semlyen; the relaxed form of `hlstab.nonlinear.rational`): the distinct
offsets ``x_n - x_m`` are the responses; each relocation stacks, per response, the rows of
its QR factor that belong to the common denominator ``sigma`` (the "fast" vector fitting)
and solves them together; the residues are then fitted response by response with
``sum_j r_j = 0`` (relative degree 2, every impulse response starts at 0).  Every entry is
weighted by ``1 / |G0hat(i omega)|``, the point receptance: the error reported is
``max |G_fit,nm - G_nm| / |G0hat|`` over the validation grid of ``[0, omega_max]`` and every
entry, since a cross receptance decays like ``exp(-|x| sqrt(omega / 2a))`` and its own
relative error means nothing where it is negligible.  The realisation is one copy of the
pole blocks per input column (Gilbert's), ``n_poles x N`` states.

One magnet is the 1x1 case: `fit_receptance_matrix` then returns the single fit of
`hlstab.nonlinear.rational.fit_receptance` itself (the same arithmetic, bit for bit); a
guideway that is one point (lumped, rigid: `hlstab.model.cross.SharedMass`) is realised
exactly by its own states driven by the sum of the forces.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .rational import (
    FitError,
    FitSettings,
    RationalFit,
    StateSpaceGuideway,
    clean_poles,
    fit_grids,
    fit_residues,
    pair_basis,
    realify,
    scaled_lstsq,
    sigma_zeros,
    state_space_guideway,
)

if TYPE_CHECKING:
    from ..model.cross import CrossReceptance

__all__ = ["FitRequest", "MatrixFit", "StateSpaceArray", "array_guideway", "fit_receptance_matrix"]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

#: the matrix fit's search: up to 24 complex pairs (cross terms oscillate in omega)
MATRIX_SETTINGS = FitSettings(fit_factor=4.0, max_pairs=24, iterations=20)


@dataclass(frozen=True, eq=False)
class StateSpaceArray:
    """A rational guideway seen by ``N`` magnets: ``G(s) = C (sI - A)^-1 B`` (m/N), ``N x N``.

    ``A`` (``n x n``) real block-diagonal, ``B`` (``n x N``), ``C`` (``N x n``); ``poles``
    (every pole, both members of a pair) and ``residues`` (``len(poles) x N x N``) give the
    same transfer matrix in partial fractions.  ``CA = C A`` and ``CB = C B`` (the jump of
    the impulse responses at 0: zero for relative degree 2) for the solvers.
    """

    A: Float
    B: Float
    C: Float
    poles: Complex
    residues: Complex
    CA: Float = field(init=False, repr=False)
    CB: Float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "CA", self.C @ self.A if self.A.size else
                           np.zeros((self.C.shape[0], 0)))
        object.__setattr__(self, "CB", self.C @ self.B if self.A.size else
                           np.zeros((self.C.shape[0], self.C.shape[0])))

    @property
    def n_states(self) -> int:
        return int(self.A.shape[0])

    @property
    def n_magnets(self) -> int:
        return int(self.C.shape[0])

    def receptance(self, s: ArrayLike) -> Complex:
        """``sum_j R_j / (s - p_j)``, shape ``s.shape + (N, N)`` (m/N)."""
        s = np.asarray(s, dtype=np.complex128)
        N = self.n_magnets
        if not self.poles.size:
            return np.zeros(s.shape + (N, N), dtype=np.complex128)
        d = 1.0 / (s[..., None] - self.poles)
        return np.einsum("...j,jnm->...nm", d, self.residues)

    def impulse_response(self, t: ArrayLike) -> Float:
        """``G_nm(t) = sum_j R_j,nm exp(p_j t)`` for ``t >= 0``, shape ``t.shape + (N, N)``."""
        t = np.asarray(t, dtype=float)
        N = self.n_magnets
        if not self.poles.size:
            return np.zeros(t.shape + (N, N))
        e = np.exp(t[..., None] * self.poles)
        return np.real(np.einsum("...j,jnm->...nm", e, self.residues))

    def static_receptance(self) -> Float:
        """``G(0)`` (m/N), ``N x N``."""
        return np.real(self.receptance(0.0))

    @classmethod
    def shared(cls, point: StateSpaceGuideway, n: int) -> StateSpaceArray:
        """Every magnet on one point (`hlstab.model.cross.SharedMass`): the point's states
        driven by the sum of the forces, its displacement seen by every magnet (exact)."""
        ones = np.ones(n)
        B = point.B[:, None] * ones[None, :]
        C = ones[:, None] * point.C[None, :]
        res = point.residues[:, None, None] * np.ones((1, n, n))
        return cls(A=point.A.copy(), B=B, C=C, poles=point.poles.copy(), residues=res)

    @classmethod
    def from_columns(cls, poles_once: Complex, residues_once: Complex) -> StateSpaceArray:
        """The realisation with one copy of the pole blocks per input column.

        ``poles_once`` lists each real pole and one member (``Im > 0``) of each pair;
        ``residues_once`` (``len(poles_once) x N x N``) their residue matrices.  Block
        ``[[Re p, Im p], [-Im p, Re p]]`` per pair as in `StateSpaceGuideway.from_poles`,
        the states of column ``m`` scaled by the largest ``|r_nm|`` of the block.
        """
        poles_once = np.asarray(poles_once, dtype=np.complex128)
        R = np.asarray(residues_once, dtype=np.complex128)
        N = R.shape[1]
        size = sum(1 if p.imag == 0 else 2 for p in poles_once)
        n = size * N
        A = np.zeros((n, n))
        B = np.zeros((n, N))
        C = np.zeros((N, n))
        k = 0
        for m in range(N):
            for j, p in enumerate(poles_once):
                r = R[j, :, m]
                scale = float(np.abs(r).max()) or 1.0
                if p.imag == 0:
                    A[k, k] = p.real
                    B[k, m] = scale
                    C[:, k] = r.real / scale
                    k += 1
                else:
                    A[k:k + 2, k:k + 2] = [[p.real, p.imag], [-p.imag, p.real]]
                    B[k, m] = 2.0 * scale
                    C[:, k], C[:, k + 1] = r.real / scale, r.imag / scale
                    k += 2
        cplx = poles_once.imag != 0
        P = np.concatenate([poles_once, np.conj(poles_once[cplx])])
        Rall = np.concatenate([R, np.conj(R[cplx])])
        return cls(A=A, B=B, C=C, poles=P, residues=Rall)

    @classmethod
    def empty(cls, n: int) -> StateSpaceArray:
        """The rigid guideway: no states, ``G = 0``."""
        return cls(A=np.zeros((0, 0)), B=np.zeros((0, n)), C=np.zeros((n, 0)),
                   poles=np.zeros(0, complex), residues=np.zeros((0, n, n), complex))


@dataclass(frozen=True)
class FitRequest:
    """What a matrix fit must meet: the band ``[0, omega_max]`` (rad/s) and the error bound
    ``tolerance`` (of ``|G0hat|``); ``feature`` the guideway's feature frequency (rad/s,
    `hlstab.model.guideway.Guideway.feature_frequency`; needed for the beam); ``settings``
    the search (default `MATRIX_SETTINGS`)."""

    omega_max: float
    tolerance: float = 1e-4
    feature: float | None = None
    settings: FitSettings | None = None


@dataclass(frozen=True)
class MatrixFit:
    """A validated common-pole fit of ``G(x_n - x_m, i omega)`` at one speed.

    ``max_rel_error`` is the largest ``|G_fit,nm - G_nm| / |G0hat|`` over ``n_validation``
    frequencies of ``[0, omega_max]`` (rad/s) and every entry, reached at ``omega_worst``
    for the offset ``offset_worst`` (m); ``offsets`` the distinct offsets fitted; ``exact``:
    a rational guideway realised exactly; ``single``: the one-magnet fit it came from (N = 1).
    """

    model: StateSpaceArray
    omega_max: float
    omega_fit: float
    max_rel_error: float
    omega_worst: float
    offset_worst: float
    n_validation: int
    tolerance: float
    offsets: Float
    exact: bool = False
    single: RationalFit | None = None

    @property
    def n_states(self) -> int:
        return self.model.n_states


def _project_out(P: Float, Y: Float) -> Float:
    """``Q^T Y`` without its first ``n`` rows, ``Q`` the Householder factor of ``P`` (``m x n``):
    ``Y`` projected onto the complement of ``range(P)``, in an orthonormal basis.

    Householder reflections written with ``einsum`` as `hlstab.nonlinear.rational.scaled_lstsq`
    (multithreaded LAPACK QR is up to 30 times slower on the loaded machine)."""
    R = P / np.maximum(np.linalg.norm(P, axis=0), 1e-300)
    Y = np.array(Y, dtype=float)
    m, n = R.shape
    for k in range(n):
        x = R[k:, k]
        norm = float(np.sqrt(np.einsum("i,i->", x, x)))
        if norm == 0.0:
            continue
        v = x.copy()
        v[0] += np.copysign(norm, x[0])
        vv = float(np.einsum("i,i->", v, v))
        R[k:, k:] -= v[:, None] * (np.einsum("i,ij->j", v, R[k:, k:]) * (2.0 / vv))[None, :]
        Y[k:] -= v[:, None] * (np.einsum("i,ij->j", v, Y[k:]) * (2.0 / vv))[None, :]
    return Y[n:]


def _relocate_matrix(s: Complex, F: Complex, w: Float, poles: Complex,
                     min_damping: float) -> Complex:
    """One relaxed vector-fitting step for the responses ``F`` (``len(s) x K``) with one
    ``sigma``: every response's numerator is eliminated by projecting onto the complement of
    the (common) weighted basis, the projected rows of all responses solved together for
    ``sigma`` (fast vector fitting)."""
    Phi = pair_basis(s, poles)
    n = Phi.shape[1]
    m, K = F.shape
    basis = np.concatenate([np.ones((m, 1)), Phi], 1)
    P = realify((Phi * w[:, None]).astype(np.complex128, copy=False))
    D = -(w[:, None, None] * F[:, :, None]) * basis[:, None, :]  # m x K x (n + 1)
    Dr = realify(D.reshape(m, K * (n + 1)).astype(np.complex128, copy=False))
    proj = _project_out(P, Dr)
    rows = [proj[:, k * (n + 1):(k + 1) * (n + 1)] for k in range(K)]
    scale = float(np.linalg.norm(w[:, None] * F))
    relax = np.concatenate([[m], np.real(Phi.sum(axis=0))]) * scale / m
    Ar = np.vstack([*rows, relax[None, :]])
    br = np.zeros(Ar.shape[0])
    br[-1] = scale
    x = scaled_lstsq(Ar, br)
    return sigma_zeros(poles, cast(float, x[0]), x[1:], min_damping)


def fit_receptance_matrix(cross: CrossReceptance, offsets: ArrayLike, v: float,
                          request: FitRequest) -> MatrixFit:
    """Fit ``cross.matrix(offsets, i omega, v)`` with common poles (module docstring).

    ``offsets`` is the ``N x N`` matrix ``x_n - x_m`` (m), ``request`` the band, the bound
    and the feature frequency.  Raises `FitError` (naming ``fit_tolerance``) when no order
    up to ``settings.max_pairs`` pairs meets it.
    """
    X = np.asarray(offsets, dtype=float)
    omega_max, tolerance, feature = request.omega_max, request.tolerance, request.feature
    settings = request.settings
    if not omega_max > 0:
        raise ValueError("omega_max must be positive")
    if feature is None or not feature > 0:
        raise ValueError("feature: the guideway's feature frequency (rad/s) is needed")
    cfg = settings or MATRIX_SETTINGS
    xs, inverse = np.unique(X, return_inverse=True)
    inverse = inverse.reshape(X.shape)
    i0 = int(np.searchsorted(xs, 0.0))
    if i0 >= xs.size or xs[i0] != 0.0:
        raise ValueError("offsets: the diagonal (offset 0) must be among the offsets")
    omega_fit = cfg.fit_factor * omega_max
    w_fit = fit_grids(feature, 1e-3 * feature, omega_fit, 601, 500)
    s_fit = cast(Complex, 1j * w_fit)
    F_fit = np.asarray(cross.matrix(xs, s_fit, v))
    g0 = F_fit[:, i0]
    if np.any(~np.isfinite(F_fit)) or np.any(g0 == 0):
        raise FitError("the guideway receptance is zero or not finite on the imaginary axis")
    wt = 1.0 / np.abs(g0)
    w_val = fit_grids(feature, 1e-4 * feature, omega_max, 30001, 20000)
    F_val = np.asarray(cross.matrix(xs, 1j * w_val, v))
    best: MatrixFit | None = None
    for n_pairs in range(8, cfg.max_pairs + 1, 2):
        n_real = n_pairs + 2
        im = np.linspace(0.0, 2.0 * feature, n_pairs + 1)[1:]
        poles = np.concatenate([
            -(0.03 * feature + 0.05 * im) + 1j * im,
            -np.geomspace(1e-2 * feature, 5.0 * omega_fit, n_real) + 0j,
        ])
        for _ in range(cfg.iterations):
            new = _relocate_matrix(s_fit, F_fit, wt, poles, 1e-3)
            moved = len(new) != len(poles) or np.max(
                np.abs(np.sort_complex(new) - np.sort_complex(poles)) / np.abs(np.sort_complex(new))
            ) > 1e-7
            poles = new
            if not moved:
                break
        poles = clean_poles(poles, 1e-3)
        res_once = np.zeros((len(poles), xs.size), dtype=np.complex128)
        for k in range(xs.size):
            res_once[:, k] = _once(poles, fit_residues(s_fit, F_fit[:, k], wt, poles))
        model = StateSpaceArray.from_columns(poles, res_once[:, inverse])
        fit = _validated(model, _Validation(cross, xs, inverse, v, w_val, F_val, i0),
                         request, omega_fit)
        if best is None or fit.max_rel_error < best.max_rel_error:
            best = fit
        if fit.max_rel_error <= tolerance:
            return fit
    assert best is not None
    raise FitError(
        f"rational fit of the guideway's {X.shape[0]} x {X.shape[0]} receptance matrix: best "
        f"error {best.max_rel_error:.2e} of |G0hat| (at {best.omega_worst:.4g} rad/s, offset "
        f"{best.offset_worst:g} m, {best.n_states} states) exceeds fit_tolerance "
        f"{tolerance:.2e} over 0-{omega_max:.4g} rad/s; raise fit_tolerance or lower fit_band",
        parameter="fit_tolerance",
    )


def _once(poles: Complex, x: Float) -> Complex:
    """The residue at each of ``poles`` (one per pair) from the real coefficients ``x`` of
    `hlstab.nonlinear.rational.fit_residues` (``c1 + i c2`` for a pair, as `expand_pairs`)."""
    out = np.zeros(len(poles), dtype=np.complex128)
    k = 0
    for j, p in enumerate(poles):
        if p.imag == 0:
            out[j] = x[k]
            k += 1
        else:
            out[j] = complex(x[k], x[k + 1])
            k += 2
    return out


@dataclass(frozen=True)
class _Validation:
    """The validation grid of a matrix fit: the exact entries ``F_val`` (``len(w_val) x K``)
    of the distinct offsets ``xs``, ``inverse`` mapping each ``(n, m)`` to its offset, ``i0``
    the offset 0."""

    cross: Any
    xs: Float
    inverse: Any
    v: float
    w_val: Float
    F_val: Complex
    i0: int


def _validated(model: StateSpaceArray, val: _Validation, request: FitRequest,
               omega_fit: float) -> MatrixFit:
    """The fit's error on the validation grid plus the frequency of every pole in the band."""
    cross, xs, inverse, v, w_val, F_val, i0 = (val.cross, val.xs, val.inverse, val.v, val.w_val,
                                               val.F_val, val.i0)
    omega_max, tolerance = request.omega_max, request.tolerance
    w_poles = np.abs(model.poles.imag)
    w_poles = np.unique(w_poles[w_poles <= omega_max])
    w_all = np.concatenate([w_val, w_poles])
    F_all = np.concatenate([F_val, np.asarray(cross.matrix(xs, 1j * w_poles, v))])
    # the fitted entry of each distinct offset: the first (n, m) that has it
    flat = np.asarray(inverse).ravel()
    first = np.array([int(np.argmax(flat == k)) for k in range(xs.size)])
    N = model.n_magnets
    G = model.receptance(1j * w_all).reshape(w_all.size, N * N)[:, first]
    err = np.abs(G - F_all) / np.abs(F_all[:, [i0]])
    j, k = np.unravel_index(int(np.argmax(err)), err.shape)
    return MatrixFit(model=model, omega_max=float(omega_max), omega_fit=float(omega_fit),
                     max_rel_error=float(err[j, k]), omega_worst=float(w_all[j]),
                     offset_worst=float(xs[k]), n_validation=int(w_all.size),
                     tolerance=float(tolerance), offsets=xs)


def array_guideway(cross: CrossReceptance, offsets: ArrayLike, v: float, request: FitRequest,
                   point: Any) -> MatrixFit:
    """The state-space guideway of ``N`` magnets for the fast solver.

    ``point`` is the model guideway (`hlstab.model.guideway`) the cross receptance belongs
    to.  One magnet: the single fit (`hlstab.nonlinear.rational.state_space_guideway`, bit
    for bit the one-magnet arithmetic); every magnet on one point with a rational receptance
    (lumped, rigid): exact (`StateSpaceArray.shared`); the beam: `fit_receptance_matrix`
    with the feature frequency of ``point``.
    """
    X = np.asarray(offsets, dtype=float)
    N = X.shape[0]
    rational = getattr(cross, "rational", None)
    if N == 1 or rational is not None:
        single = state_space_guideway(point, v, request.omega_max, request.tolerance)
        ss = single.model
        if N == 1:
            model = StateSpaceArray(A=ss.A, B=ss.B[:, None], C=ss.C[None, :], poles=ss.poles,
                                    residues=ss.residues[:, None, None])
        else:
            model = StateSpaceArray.shared(ss, N)
        return MatrixFit(model=model, omega_max=single.omega_max, omega_fit=single.omega_fit,
                         max_rel_error=single.max_rel_error, omega_worst=single.omega_worst,
                         offset_worst=0.0, n_validation=single.n_validation,
                         tolerance=single.tolerance, offsets=np.unique(X), exact=single.exact,
                         single=single)
    feature = request.feature or float(point.feature_frequency(v))
    return fit_receptance_matrix(cross, X, v, FitRequest(request.omega_max, request.tolerance,
                                                         feature, request.settings))
