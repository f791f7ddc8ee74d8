"""Several magnets on one guideway (docs/model.md section 14): the cross receptance, the
steady state of a vehicle carried by ``N`` magnets, the compliance matrix and ``chi_N(s)``.

A vehicle carries ``N`` magnets at positions ``x_n`` (moving frame, ``x > 0`` ahead), each
with the coil of section 2 and its own PD loop on its own gap, same gains for all.  The
guideway couples them through the **cross receptance** ``G(x, s)`` (the beam's displacement
at offset ``x`` from a unit impulse, `cross_receptance`), the vehicle through the body:

* ``modules``: ``N`` independent masses ``M / N``, ``S = I / (M/N)``;
* ``rigid``: one body of mass ``M`` and pitch inertia ``J`` about its centre of mass (the
  origin of ``x``), ``S = B diag(1/M, 1/J) B^T`` with rows ``B_n = (1, x_n)``.

With ``k_n = b_n (Kp - Kp_min,n + Kd s)`` and ``G_nm = G(x_n - x_m, s)`` the characteristic
function is ``chi_N = det(s^2 (s + a) I + (s^2 G + S) diag(k_n))`` (`ArrayCharacteristic`).

A rigid body with ``N > 2`` magnets has ``rank S = 2``: ``chi_N`` then carries the factor
``s^(2(N-2))`` (the self-equilibrated force patterns move no mass, so their rows need no
``s^2``), a zero at ``s = 0`` that is no eigenvalue.  `ArrayCharacteristic` removes it
exactly: the rows of the null space of ``B^T`` are divided by ``s^2`` analytically, and
``chi`` is the reduced function of order ``N + 2 rank S`` (``3N`` for modules and for a
rigid pair).

The guideway kinds share one protocol (`CrossReceptance`, in `hlstab.model.cross`, re-exported
here): the beam (`BeamCross`, exact by residues) and every guideway seen as one point
(`SharedMass`: every magnet on the same mass, ``G_nm = G0hat(s)`` for all pairs; ``G = 0``
for the rigid guideway).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config.parameters import MAX_MAGNETS
from ..errors import ParameterError
from .cross import (
    BeamCross,
    Continuation,
    CrossReceptance,
    SharedMass,
    cross_receptance,
    cross_receptance_and_derivative,
    dispersion_derivative,
    track_wavenumbers,
)

__all__ = [
    "BODIES",
    "MAX_MAGNETS",
    "SINGLE",
    "ArrayCharacteristic",
    "ArraySteadyState",
    "BeamCross",
    "Continuation",
    "CrossReceptance",
    "Layout",
    "MagnetArray",
    "SharedMass",
    "combine",
    "cross_receptance",
    "cross_receptance_and_derivative",
    "dispersion_derivative",
    "track_wavenumbers",
]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

#: the vehicle bodies of docs/model.md section 14
BODIES = ("modules", "rigid")

# --------------------------------------------------------------------------- steady state


@dataclass(frozen=True)
class Layout:
    """Where the magnets sit and what carries them: ``positions`` (m, ahead positive, from
    the centre of mass), ``body`` ``"modules"`` or ``"rigid"``, ``J`` the rigid body's pitch
    inertia (kg m^2).  Data only: `MagnetArray` checks it."""

    positions: tuple[float, ...]
    body: str = "modules"
    J: float | None = None

    @property
    def n(self) -> int:
        """The number of magnets ``N``."""
        return len(self.positions)


#: one magnet at the centre of mass: the single magnet of docs/model.md sections 2-13
SINGLE = Layout((0.0,))


@dataclass(frozen=True)
class ArraySteadyState:
    """The equilibrium of docs/model.md section 14 at speed ``v``, SI, one entry per magnet.

    ``forces`` (N), ``currents`` ``I_ss,n`` (A), ``b`` (A/m), ``Kp_min`` (V/m), ``w`` the
    beam deflection at each magnet (m, up positive), ``u`` the vehicle displacement there
    (m); ``z``, ``theta`` the body's heave (m) and pitch (rad) (NaN for modules).
    """

    v: float
    forces: Float
    currents: Float
    b: Float
    Kp_min: Float
    w: Float
    u: Float
    z: float
    theta: float


@dataclass(frozen=True)
class MagnetArray:
    """``N`` magnets at ``positions`` (m, moving frame, ahead positive) under a vehicle of
    mass ``M`` (kg): ``body`` is ``"modules"`` (``N`` masses ``M/N``) or ``"rigid"`` (one body,
    pitch inertia ``J`` in kg m^2 about the centre of mass at ``x = 0``).  The coil: ``C``
    (N m^2/A^2), ``R`` (ohm), nominal gap ``gap`` (m), gravity ``g``.

    Bad layouts raise `hlstab.errors.ParameterError` (a ``ValueError``) naming the input:
    no magnet, non-finite positions, an unknown body, ``J <= 0`` or missing for a rigid
    body, a rigid body with one magnet or two at one position.
    """

    guideway: CrossReceptance
    positions: tuple[float, ...]
    body: str
    M: float
    C: float
    R: float
    gap: float
    g: float = 9.81
    J: float | None = None
    offsets: Float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        x = np.asarray(self.positions, dtype=float)
        if x.ndim != 1 or x.size == 0:
            raise ParameterError("positions", "give at least one magnet position")
        if x.size > MAX_MAGNETS:
            raise ParameterError("positions", f"at most {MAX_MAGNETS} magnets (chi's expansion "
                                 f"in the gains has 2^N terms), not {x.size}")
        if not np.all(np.isfinite(x)):
            raise ParameterError("positions", "must be finite numbers (m)")
        if self.body not in BODIES:
            raise ParameterError("body", f"must be one of {', '.join(BODIES)}, not {self.body!r}")
        for name in ("M", "C", "R", "gap", "g"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ParameterError(name, f"must be positive, not {value!r}")
        if self.body == "rigid":
            if x.size < 2:
                raise ParameterError("positions", "a rigid body needs at least two magnets "
                                     "(one magnet cannot hold its pitch)")
            if np.unique(x).size != x.size:
                raise ParameterError("positions", "two magnets of a rigid body at one position")
            if self.J is None or not (np.isfinite(self.J) and self.J > 0):
                raise ParameterError("J", f"a rigid body needs a positive pitch inertia, "
                                     f"not {self.J!r}")
        object.__setattr__(self, "positions", tuple(float(p) for p in x))
        object.__setattr__(self, "offsets", x[:, None] - x[None, :])

    @property
    def n(self) -> int:
        """The number of magnets ``N``."""
        return len(self.positions)

    @property
    def a(self) -> float:
        """Inverse coil time constant ``a = Delta_ss R / (2 C)`` (1/s), the same for all."""
        return self.gap * self.R / (2.0 * self.C)

    def inverse_masses(self) -> Float:
        """``S`` (1/kg): ``I / (M/N)`` (modules) or ``B diag(1/M, 1/J) B^T`` (rigid)."""
        B, W = self.body_coordinates()
        return (B * W) @ B.T

    def body_coordinates(self) -> tuple[Float, Float]:
        """``(B, w)`` with the magnets' displacements ``u = B q`` in the body's coordinates
        ``q`` and ``q'' = diag(w) B^T F``: ``(I, N/M)`` (modules), ``((1, x_n), (1/M, 1/J))``
        (rigid)."""
        if self.body == "modules":
            return np.eye(self.n), np.full(self.n, self.n / self.M)
        assert self.J is not None
        B = np.stack([np.ones(self.n), np.asarray(self.positions)], axis=1)
        return B, np.array([1.0 / self.M, 1.0 / self.J])

    def steady_state(self, v: float) -> ArraySteadyState:
        """All gaps at ``Delta_ss`` (docs/model.md section 14): ``F_n = M g / N`` (modules), or
        the ``N + 2`` linear equations ``-sum_m G(x_n - x_m, 0) F_m - z - x_n theta =
        Delta_ss``, ``sum F_n = M g``, ``sum x_n F_n = 0`` (rigid).  A layout that needs a
        magnet to push (``F_n <= 0``) is refused (``positions``)."""
        n, x = self.n, np.asarray(self.positions)
        G0 = self.guideway.matrix(self.offsets, 0.0, v).real
        Mg = self.M * self.g
        if self.body == "modules":
            F = np.full(n, Mg / n)
            z = theta = float("nan")
        else:
            A = np.zeros((n + 2, n + 2))
            A[:n, :n] = -G0
            A[:n, n] = -1.0
            A[:n, n + 1] = -x
            A[n, :n] = 1.0
            A[n + 1, :n] = x
            rhs = np.concatenate([np.full(n, self.gap), [Mg, 0.0]])
            if np.linalg.cond(A) > 1e12:
                raise ParameterError("body", f"the forces of {n} magnets on a rigid body are "
                                     "not determined by this guideway (statically indeterminate)")
            sol = np.linalg.solve(A, rhs)
            F, z, theta = sol[:n], float(sol[n]), float(sol[n + 1])
        if np.any(F <= 0):
            bad = int(np.argmin(F))
            raise ParameterError("positions", f"the magnet at {x[bad]:g} m would have to push "
                                 f"(steady force {F[bad]:.4g} N): the centre of mass must lie "
                                 "between the magnets")
        I_ss = self.gap * np.sqrt(F / self.C)
        b = I_ss / self.gap
        w = -G0 @ F
        return ArraySteadyState(v=float(v), forces=F, currents=I_ss, b=b, Kp_min=self.R * b,
                                w=w, u=w - self.gap, z=z, theta=theta)

    def characteristic(self, v: float) -> ArrayCharacteristic:
        """``chi_N`` at speed ``v`` (m/s), with this speed's steady state."""
        return ArrayCharacteristic(self, self.steady_state(v))


# --------------------------------------------------------------------------- chi_N


def _reduction(array: MagnetArray) -> tuple[Float, int, float]:
    """``(Q, r, det Q)``: an orthogonal basis whose first ``r = rank S`` columns span the
    range of ``S`` (the identity where ``S`` is regular)."""
    n = array.n
    if array.body == "modules" or n == 2:
        return np.eye(n), n, 1.0
    B = np.stack([np.ones(n), np.asarray(array.positions)], axis=1)
    Q, _ = np.linalg.qr(B, mode="complete")
    return Q, 2, float(np.linalg.det(Q))


@dataclass(frozen=True)
class ArrayCharacteristic:
    """``chi(s; Kp, Kd)`` of ``N`` magnets at one speed (docs/model.md section 14).

    ``chi = det(Q) det(P(s) + R(s) diag(k_n))`` with ``k_n = b_n (Kp - Kp_min,n + Kd s)``,
    ``P = diag(s^2 (s + a)) Q^T`` and ``R = Q^T (s^2 G + S)`` on the ``r`` rows of the range of
    ``S``, ``P = (s + a) Q^T``, ``R = Q^T G`` on the ``N - r`` rows of its null space: equal to
    ``chi_N / s^(2(N - r))`` (`chi_full`), entire apart from the cuts of ``G``, ``~ s^order``
    with ``order = N + 2 r`` and leading coefficient 1.  ``N = 1`` is ``chi / M`` of
    section 6.
    """

    array: MagnetArray
    steady: ArraySteadyState
    Q: Float = field(init=False, repr=False)
    rank: int = field(init=False)
    det_Q: float = field(init=False)
    S: Float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        Q, r, dq = _reduction(self.array)
        object.__setattr__(self, "Q", Q)
        object.__setattr__(self, "rank", r)
        object.__setattr__(self, "det_Q", dq)
        object.__setattr__(self, "S", self.array.inverse_masses())

    # ---- scalars
    @property
    def v(self) -> float:
        return self.steady.v

    @property
    def n(self) -> int:
        return self.array.n

    @property
    def order(self) -> int:
        """``chi ~ s^order`` for ``|s| -> infinity`` in ``Re s >= 0``."""
        return self.n + 2 * self.rank

    @property
    def uniform(self) -> bool:
        """Every magnet has the same ``b`` and ``Kp_min`` (to 1e-12): ``chi`` then factors."""
        b = self.steady.b
        return bool(np.ptp(b) <= 1e-12 * b.max())

    # ---- the matrices
    def receptance(self, s: ArrayLike) -> Complex:
        """``G_nm(s) = G(x_n - x_m, s)`` on the physical sheet, shape ``s.shape + (N, N)``."""
        return self.array.guideway.matrix(self.array.offsets, s, self.v)

    def compliance(self, s: ArrayLike) -> Complex:
        """``Gamma(s) = G(s) + S / s^2`` (m/N), shape ``s.shape + (N, N)``."""
        s = np.asarray(s, dtype=np.complex128)
        return self.receptance(s) + self.S / (s * s)[..., None, None]

    def _pieces(self, s: Complex, G: Complex) -> tuple[Complex, Complex]:
        """``P(s)`` and ``R(s)`` from ``G`` (shape ``s.shape + (N, N)``)."""
        r, Qt = self.rank, self.Q.T
        s2 = (s * s)[..., None, None]
        P = np.empty(G.shape, dtype=np.complex128)
        R = np.empty(G.shape, dtype=np.complex128)
        P[..., :r, :] = (s2 * (s[..., None, None] + self.array.a)) * Qt[:r]
        R[..., :r, :] = Qt[:r] @ (s2 * G + self.S)
        if r < self.n:
            P[..., r:, :] = (s[..., None, None] + self.array.a) * Qt[r:]
            R[..., r:, :] = Qt[r:] @ G
        return P, R

    def _piece_derivatives(self, s: Complex, G: Complex, dG: Complex) -> tuple[Complex, Complex]:
        r, Qt = self.rank, self.Q.T
        sc = s[..., None, None]
        dP = np.empty(G.shape, dtype=np.complex128)
        dR = np.empty(G.shape, dtype=np.complex128)
        dP[..., :r, :] = (3.0 * sc * sc + 2.0 * self.array.a * sc) * Qt[:r]
        dR[..., :r, :] = Qt[:r] @ (2.0 * sc * G + sc * sc * dG)
        if r < self.n:
            dP[..., r:, :] = np.ones_like(sc) * Qt[r:]
            dR[..., r:, :] = Qt[r:] @ dG
        return dP, dR

    def gains(self, s: ArrayLike, Kp: ArrayLike, Kd: ArrayLike) -> Complex:
        """``k_n = b_n (Kp - Kp_min,n + Kd s)`` (A V/m^2), shape ``broadcast + (N,)``."""
        s = np.asarray(s, dtype=np.complex128)
        Kp = np.asarray(Kp, dtype=float)
        Kd = np.asarray(Kd, dtype=float)
        b, kpm = self.steady.b, self.steady.Kp_min
        return b * ((Kp[..., None] - kpm) + Kd[..., None] * s[..., None])

    def matrix(
        self, s: ArrayLike, Kp: ArrayLike, Kd: ArrayLike, *, derivative: bool = False,
        continuation: Continuation | None = None,
    ) -> tuple[Complex, Complex | None]:
        """The reduced matrix ``P + R diag(k)`` (and its ``s``-derivative), shape
        ``broadcast(s, Kp, Kd) + (N, N)``; ``continuation`` as in `cross_receptance`."""
        s, Kp, Kd = np.broadcast_arrays(np.asarray(s, dtype=np.complex128),
                                        np.asarray(Kp, dtype=float), np.asarray(Kd, dtype=float))
        k = self.gains(s, Kp, Kd)
        if not derivative:
            G = self.receptance(s)
            P, R = self._pieces(s, G)
            return P + R * k[..., None, :], None
        G, dG = self.array.guideway.matrix_and_derivative(self.array.offsets, s, self.v,
                                                          continuation)
        P, R = self._pieces(s, G)
        dP, dR = self._piece_derivatives(s, G, dG)
        dk = self.steady.b * Kd[..., None]
        A = P + R * k[..., None, :]
        dA = dP + dR * k[..., None, :] + R * dk[..., None, :]
        return A, dA

    def __call__(self, s: ArrayLike, Kp: ArrayLike, Kd: ArrayLike) -> Complex:
        """``chi(s)`` (reduced, see the class docstring) at the gains; broadcasts."""
        A, _ = self.matrix(s, Kp, Kd)
        return self.det_Q * np.linalg.det(A)

    def chi_full(self, s: ArrayLike, Kp: ArrayLike, Kd: ArrayLike) -> Complex:
        """docs/model.md's ``chi_N = det(s^2 diag(s + a) + (s^2 G + S) diag(k))`` itself."""
        s = np.asarray(s, dtype=np.complex128)
        G = self.receptance(s)
        k = self.gains(s, Kp, Kd)
        s2 = (s * s)[..., None, None]
        eye = np.eye(self.n)
        A = s2 * (s[..., None, None] + self.array.a) * eye + (s2 * G + self.S) * k[..., None, :]
        return np.linalg.det(A)

    def log_derivative(
        self, s: ArrayLike, Kp: ArrayLike, Kd: ArrayLike,
        continuation: Continuation | None = None,
    ) -> tuple[Complex, Complex]:
        """``chi`` and ``chi' / chi = tr(A^-1 dA/ds)`` (for Newton), analytic."""
        A, dA = self.matrix(s, Kp, Kd, derivative=True, continuation=continuation)
        assert dA is not None
        chi = self.det_Q * np.linalg.det(A)
        with np.errstate(all="ignore"):
            try:
                X = np.linalg.solve(A, dA)
            except np.linalg.LinAlgError:  # an exact zero (a seed that is one): step 0 there
                X = _solve_or_infinite(A, dA)
            ratio = np.trace(X, axis1=-2, axis2=-1)
        return chi, ratio

    def relative_residual(self, s: ArrayLike, Kp: ArrayLike, Kd: ArrayLike) -> Float:
        """``|chi| / sum_T |c_T| prod |k_n|`` on the physical sheet (0 at a zero): the size of
        ``chi`` against the terms of its expansion in the gains (`coefficients`), with
        ``|k_n| -> b_n (|Kp| + Kp_min,n + |Kd s|)``."""
        s = np.asarray(s, dtype=np.complex128)
        c = self.coefficients(s)
        k = self.gains(s, Kp, Kd)
        kabs = self.steady.b * (np.abs(np.asarray(Kp, dtype=float))[..., None] + self.steady.Kp_min
                                + np.abs(np.asarray(Kd, dtype=float)[..., None] * s[..., None]))
        chi = combine(c, k, self.n)
        scale = combine(np.abs(c), kabs, self.n, magnitude=True)
        return np.abs(chi) / scale

    # ---- the expansion in the gains (batched gain planes)
    def coefficients(self, s: ArrayLike) -> Complex:
        """``c_T(s)`` with ``chi = sum_T c_T prod_{n in T} k_n`` over the ``2^N`` subsets ``T``
        (bit ``n`` of the index: ``n in T``): ``det`` with the columns ``n in T`` from ``R`` and
        the others from ``P`` (``det`` is linear in each column).  Gain-independent, shape
        ``s.shape + (2^N,)``."""
        s = np.asarray(s, dtype=np.complex128)
        P, R = self._pieces(s, self.receptance(s))
        n = self.n
        out = np.empty(s.shape + (2**n,), dtype=np.complex128)
        for t in range(2**n):
            cols = np.array([(t >> j) & 1 for j in range(n)], dtype=bool)
            out[..., t] = self.det_Q * np.linalg.det(np.where(cols, R, P))
        return out

    def factors(self, s: ArrayLike) -> Complex:
        """``lambda_j(s)``, the eigenvalues of ``s^2 G(s) + S`` (1/kg), shape ``s.shape +
        (N,)``; where every magnet has the same ``b`` (`uniform`) ``chi_N = prod_j (s^2 (s +
        a) + k(s) lambda_j(s))`` (docs/model.md section 14).  Unordered: `hlstab.linear.
        magnets` labels them along a path."""
        s = np.asarray(s, dtype=np.complex128)
        Y = (s * s)[..., None, None] * self.receptance(s) + self.S
        return np.linalg.eigvals(Y)


def _solve_or_infinite(A: Complex, dA: Complex) -> Complex:
    """``A^-1 dA`` per matrix of the stack, infinite where ``A`` is exactly singular."""
    flatA, flatB = A.reshape(-1, *A.shape[-2:]), dA.reshape(-1, *dA.shape[-2:])
    out = np.empty_like(flatB)
    for i in range(flatA.shape[0]):  # only when a matrix of the stack is singular
        try:
            out[i] = np.linalg.solve(flatA[i], flatB[i])
        except np.linalg.LinAlgError:
            out[i] = np.inf
    return out.reshape(dA.shape)


def combine(c: NDArray[Any], k: NDArray[Any], n: int, magnitude: bool = False) -> NDArray[Any]:
    """``sum_T c_T prod_{n in T} k_n`` (`ArrayCharacteristic.coefficients`), broadcasting
    ``c`` (``... + (2^N,)``) against ``k`` (``... + (N,)``); ``magnitude`` takes ``|k|``.
    Real inputs give a real result (the sizes of the terms)."""
    kk = np.abs(k) if magnitude else k
    shape = np.broadcast_shapes(c.shape[:-1], kk.shape[:-1])
    total: NDArray[Any] = np.zeros(shape, dtype=np.result_type(c.dtype, kk.dtype))
    for t in range(2**n):
        term = c[..., t]
        for j in range(n):
            if (t >> j) & 1:
                term = term * kk[..., j]
        total = total + term
    return total
