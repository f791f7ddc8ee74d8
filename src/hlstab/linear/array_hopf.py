"""Hopf criticality of ``N`` magnets on one guideway (docs/model.md sections 11 and 14).

The single-magnet recipe of section 11 (`hlstab.linear.hopf`) with matrix null vectors.  With
``q_n = I_n / Delta_n`` (``F_n = C q_n^2``), ``delta_n = Delta_n - Delta_ss``, ``eta_n = q_n -
b_n`` and ``p_n = Kp - Kp_min,n`` every magnet obeys, exactly (only quadratic terms),

    2C (d/dt + a) eta_n - (p_n + Kd d/dt) delta_n = -R eta_n delta_n
    s^2 delta + Y(d/dt) [2 C b eta]              = -Y(d/dt) [C eta^2]      (vectors over n)

with ``Y(s) = s^2 G(s) + S`` (``G_nm = G(x_n - x_m, s)``, ``S`` the inverse masses of the
body), i.e. ``D(d/dt) z = N(z)`` for ``z = (delta, eta)`` with the ``2N x 2N`` matrix

    D(s) = [[ -(diag(p) + Kd s),  2C (s + a) I      ],
            [  E(s),              Y_r(s) diag(2C b) ]]

where the mechanical rows are those of `hlstab.model.magnets.ArrayCharacteristic` (the
rows of the range of ``S`` as they are, ``E = s^2 Q_r^T``, ``Y_r = Q_r^T Y``; the rows of its
null space divided by ``s^2``, ``E = Q_n^T``, ``Y_r = Q_n^T G``: a rigid body of ``N > 2``
magnets), so that ``D(0)`` is regular.  Eliminating ``eta`` gives the ``N x N`` matrix
``A(s) = (s + a) E(s) + Y_r(s) diag(k)``, ``k_n = b_n (p_n + Kd s)``, whose determinant is
``chi``: at a boundary point ``s0 = i omega`` its right and left null vectors ``r_delta``,
``l_m`` give those of ``D``: ``r = (r_delta, (p + Kd s0) r_delta / (2C (s0 + a)))`` and
``l = (-b (Y_r^T l_m) / (s0 + a), l_m)``.  The second-order terms are solved with ``D(2 s0)``
and ``D(0)`` (the exact cross receptance at ``2 i omega`` and 0), and

    c1 = l^T N3 / (l^T D'(s0) r),    ell = Re(c1) / 4,

with ``h20``, ``h11`` and ``N3`` the formulas of section 11 magnet by magnet (products
elementwise, ``H`` replaced by the matrix ``Y_r``).  ``r_delta`` is normalised to a largest
component of 1: ``A`` in ``dA/dt = mu A + ell A^3`` is the largest of the ``N`` gap amplitudes
(``N = 1``: the gap amplitude of section 11).  ``dlambda/dKp = l_c . r_delta / (l^T D' r)``,
``dlambda/dKd = s0 dlambda/dKp``.

Undetermined (criticality 0), besides the single magnet's tests (`hlstab.linear.hopf.
criticality`: ``ell`` not finite, ``Re c1`` at rounding level, the zero-Hopf test on the real
eigenvalue nearest 0, here the first-order roots of ``A(0) + s A'(0)``): where the null
vector is ill-conditioned, i.e. the point is not a zero of ``chi`` to ``ZERO_TOL`` (the
smallest singular value of the row-equilibrated ``A``) or a second singular value is within
``SEPARATION_TOL`` of zero (a nearly double crossing: identical magnets that do not couple,
two curves crossing).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.magnets import ArrayCharacteristic, MagnetArray
from .array_count import count_array
from .hopf import OTHER_STEP, UNDETERMINED, ZERO_HOPF_TOL, HopfPoints, criticality
from .magnets import boundary_curves
from .numerics import illinois_log

__all__ = [
    "LINE_TOL",
    "SEPARATION_TOL",
    "ZERO_TOL",
    "ArrayHopf",
    "array_bautin_points",
    "array_boundary_criticality",
    "array_hopf_on_line",
    "array_hopf_points",
    "array_other_unstable",
    "array_speed_crossings",
]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

#: smallest singular value of the row-equilibrated ``A(i omega)`` above this: not a zero of chi
ZERO_TOL = 1e-7
#: second smallest singular value below this: the null space is nearly double (undetermined)
SEPARATION_TOL = 1e-7
#: a refined line point farther than this (relative) from its line is dropped (the roots of the
#: boundary polynomial are accurate to about sqrt(rounding) where two curves nearly coincide)
LINE_TOL = 1e-7


@dataclass(frozen=True)
class ArrayHopf:
    """Hopf coefficients of ``N`` magnets at ``n`` boundary points.

    ``points``: the `hlstab.linear.hopf.HopfPoints` (``ell`` for the largest gap amplitude);
    ``shape`` ``(n, N)``: the gap null vector ``r_delta`` (largest component 1, the gap of
    magnet ``j`` oscillates as ``2 Re(w shape_j e^{i omega t})``); ``residual`` and
    ``separation`` ``(n,)``: the smallest and second smallest singular values of the
    row-equilibrated ``A(i omega)`` (module docstring; ``separation`` is inf for ``N = 1``).
    """

    points: HopfPoints
    shape: Complex
    residual: Float
    separation: Float

    def __len__(self) -> int:
        return len(self.points)

    def take(self, index: ArrayLike) -> ArrayHopf:
        """A subset (index array or boolean mask)."""
        i = np.asarray(index)
        return ArrayHopf(points=self.points.take(i), shape=self.shape[i],
                         residual=self.residual[i], separation=self.separation[i])

    @classmethod
    def concatenate(cls, parts: list[ArrayHopf], n_magnets: int) -> ArrayHopf:
        """The points of ``parts`` in order (``n_magnets`` for an empty list)."""
        if not parts:
            return cls(points=HopfPoints.empty(), shape=np.zeros((0, n_magnets), np.complex128),
                       residual=np.zeros(0), separation=np.zeros(0))
        return cls(points=HopfPoints.concatenate([p.points for p in parts]),
                   shape=np.concatenate([p.shape for p in parts]),
                   residual=np.concatenate([p.residual for p in parts]),
                   separation=np.concatenate([p.separation for p in parts]))


# --------------------------------------------------------------------------- the matrices


def _rows(char: ArrayCharacteristic, s: Complex, G: Complex) -> tuple[Complex, Complex]:
    """``E(s)`` and ``Y_r(s)`` (module docstring), shape ``s.shape + (N, N)``."""
    r, Qt = char.rank, char.Q.T
    sc = s[..., None, None]
    E = np.empty(G.shape, dtype=np.complex128)
    Y = np.empty(G.shape, dtype=np.complex128)
    E[..., :r, :] = (sc * sc) * Qt[:r]
    Y[..., :r, :] = Qt[:r] @ (sc * sc * G + char.S)
    if r < char.n:
        E[..., r:, :] = np.ones_like(sc) * Qt[r:]
        Y[..., r:, :] = Qt[r:] @ G
    return E, Y


def _row_derivatives(char: ArrayCharacteristic, s: Complex, G: Complex,
                     dG: Complex) -> tuple[Complex, Complex]:
    """``E'(s)`` and ``Y_r'(s)``."""
    r, Qt = char.rank, char.Q.T
    sc = s[..., None, None]
    dE = np.zeros(G.shape, dtype=np.complex128)
    dY = np.empty(G.shape, dtype=np.complex128)
    dE[..., :r, :] = (2.0 * sc) * Qt[:r]
    dY[..., :r, :] = Qt[:r] @ (2.0 * sc * G + sc * sc * dG)
    if r < char.n:
        dY[..., r:, :] = Qt[r:] @ dG
    return dE, dY


def _full(char: ArrayCharacteristic, s: Complex, gains: tuple[Float, Float],
          rows: tuple[Complex, Complex]) -> Complex:
    """``D(s)`` (module docstring), shape ``(n, 2N, 2N)``; ``gains = (p, Kd)`` with ``p`` of
    shape ``(n, N)``, ``rows = (E, Y_r)``."""
    (p, kd), (E, Y) = gains, rows
    n, N = s.shape[0], char.n
    C, a, b = char.array.C, char.array.a, char.steady.b
    eye = np.eye(N)
    D = np.empty((n, 2 * N, 2 * N), dtype=np.complex128)
    D[:, :N, :N] = -(p[:, :, None] * eye + (kd * s)[:, None, None] * eye)
    D[:, :N, N:] = (2.0 * C * (s + a))[:, None, None] * eye
    D[:, N:, :N] = E
    D[:, N:, N:] = Y * (2.0 * C * b)[None, None, :]
    return D


def _solve(A: Complex, rhs: Complex) -> Complex:
    """``A^-1 rhs`` per point (NaN where ``A`` is exactly singular)."""
    return _solve_matrices(A, rhs[..., None])[..., 0]


def _solve_matrices(A: Complex, B: Complex) -> Complex:
    """``A^-1 B`` per matrix of the stack (NaN where ``A`` is exactly singular)."""
    try:
        return np.asarray(np.linalg.solve(A, B), dtype=np.complex128)
    except np.linalg.LinAlgError:
        out = np.full(B.shape, np.nan + 0j)
        for i in range(A.shape[0]):  # only when a matrix of the stack is singular
            try:
                out[i] = np.linalg.solve(A[i], B[i])
            except np.linalg.LinAlgError:
                pass
        return out


def _real_eigenvalue(char: ArrayCharacteristic, kp: Float, kd: Float) -> Float:
    """The first-order estimate of the eigenvalue nearest 0 (1/s): the roots of ``A(0) + s
    A'(0)`` (``-chi(0)/chi'(0)`` for ``N = 1``), the one of least modulus (real part)."""
    A0, dA0 = char.matrix(np.zeros(kp.shape), kp, kd, derivative=True)
    assert dA0 is not None
    with np.errstate(all="ignore"):
        X = -_solve_matrices(dA0, A0)
    bad = np.asarray(~np.isfinite(X).all(axis=(-2, -1)))  # A'(0) singular: undetermined
    lam = np.linalg.eigvals(np.where(bad[..., None, None], 0.0, X))
    k = np.argmin(np.abs(lam), axis=-1)
    out = np.take_along_axis(lam, k[..., None], axis=-1)[..., 0].real
    return np.asarray(np.where(bad, np.nan, out), dtype=float)


# --------------------------------------------------------------------------- the coefficient


def array_hopf_points(char: ArrayCharacteristic, kp: ArrayLike, kd: ArrayLike, omega: ArrayLike,
                      zero_hopf_tol: float = ZERO_HOPF_TOL) -> ArrayHopf:
    """Hopf coefficients of ``char``'s magnets at boundary points ``(kp, kd, omega)``
    (``chi(i omega) = 0``; V/m, V s/m, rad/s, broadcast and flattened): module docstring.
    Points with ``omega <= 0`` or NaN get NaN coefficients and criticality 0."""
    kp, kd, omega = (np.ravel(x).astype(float) for x in np.broadcast_arrays(kp, kd, omega))
    n, N = omega.size, char.n
    ok = np.isfinite(kp) & np.isfinite(kd) & np.isfinite(omega) & (omega > 0)
    c1 = np.full(n, np.nan + 0j)
    dlp = np.full(n, np.nan + 0j)
    shape = np.full((n, N), np.nan + 0j)
    residual = np.full(n, np.nan)
    separation = np.full(n, np.nan)
    lam_r = np.full(n, np.nan)
    if ok.any():
        got = _coefficients(char, kp[ok], kd[ok], omega[ok])
        c1[ok], dlp[ok], shape[ok], residual[ok], separation[ok] = got
        lam_r[ok] = _real_eigenvalue(char, kp[ok], kd[ok])
    ell = c1.real / 4.0
    crit = criticality(ell, c1, lam_r, char.array.a, zero_hopf_tol)
    with np.errstate(invalid="ignore"):
        crit[~((residual <= ZERO_TOL) & (separation >= SEPARATION_TOL))] = UNDETERMINED
    pts = HopfPoints(kp=kp, kd=kd, omega=omega, v=np.full(n, char.v), c1=c1, ell=ell,
                     dlam_dkp=dlp, dlam_dkd=1j * omega * dlp, lambda_real=lam_r,
                     criticality=crit)
    return ArrayHopf(points=pts, shape=shape, residual=residual, separation=separation)


def _coefficients(char: ArrayCharacteristic, kp: Float, kd: Float,
                  omega: Float) -> tuple[Complex, Complex, Complex, Float, Float]:
    """``(c1, dlambda/dKp, r_delta, residual, separation)`` at finite points, ``omega > 0``."""
    arr, st = char.array, char.steady
    C, Rc, a, b = arr.C, arr.R, arr.a, st.b
    N = char.n
    p = kp[:, None] - st.Kp_min[None, :]  # (n, N)
    s0 = np.asarray(1j * omega, dtype=np.complex128)
    s2 = np.asarray(2.0 * s0, dtype=np.complex128)
    z0 = np.zeros(omega.shape, dtype=np.complex128)
    G1, dG1 = arr.guideway.matrix_and_derivative(arr.offsets, s0, char.v)
    G2 = arr.guideway.matrix(arr.offsets, s2, char.v)
    G0 = np.broadcast_to(arr.guideway.matrix(arr.offsets, 0.0, char.v), G1.shape)
    E1, Y1 = _rows(char, s0, G1)
    dE1, dY1 = _row_derivatives(char, s0, G1, dG1)
    E2, Y2 = _rows(char, s2, G2)
    E0, Y0 = _rows(char, z0, np.asarray(G0, dtype=np.complex128))
    # null vectors of A(s0) = (s0 + a) E + Y diag(k), rows equilibrated by their terms' size
    k = b * (p + (kd * s0)[:, None])
    P = (s0 + a)[:, None, None] * E1
    Yk = Y1 * k[:, None, :]
    scale = (np.abs(P) + np.abs(Yk)).sum(axis=-1)
    with np.errstate(all="ignore"):
        A = (P + Yk) / scale[..., None]
    broken = ~np.isfinite(A).all(axis=(-2, -1))  # not a number anywhere: NaN results
    U, sv, Vh = np.linalg.svd(np.where(broken[:, None, None], np.eye(N), A))
    sv[broken] = np.nan
    rd = np.conj(Vh[:, -1, :])
    lm = np.conj(U[:, :, -1]) / scale  # l^T A = 0 for the unscaled A
    big = np.argmax(np.abs(rd), axis=-1)
    rd = rd / np.take_along_axis(rd, big[:, None], axis=-1)
    residual = sv[:, -1]
    separation = sv[:, -2] if N > 1 else np.full(omega.shape, np.inf)
    re = (p + (kd * s0)[:, None]) * rd / (2.0 * C * (s0 + a))[:, None]
    lc = -b * np.einsum("imn,im->in", Y1, lm) / (s0 + a)[:, None]
    l = np.concatenate([lc, lm], axis=-1)
    # second order: D(2 s0) h20, D(0) h11
    f20 = np.concatenate([-Rc * re * rd, -C * np.einsum("imn,in->im", Y2, re * re)], axis=-1)
    h20 = _solve(_full(char, s2, (p, kd), (E2, Y2)), f20)
    f11 = np.concatenate([-2.0 * Rc * (re * np.conj(rd)).real,
                          -2.0 * C * np.einsum("imn,in->im", Y0, np.abs(re) ** 2)], axis=-1)
    h11 = _solve(_full(char, z0, (p, kd), (E0, Y0)), f11)
    h20d, h20e, h11d, h11e = h20[:, :N], h20[:, N:], h11[:, :N], h11[:, N:]
    n3 = np.concatenate([
        -Rc * (re * h11d + h11e * rd + np.conj(re) * h20d + h20e * np.conj(rd)),
        -2.0 * C * np.einsum("imn,in->im", Y1, re * h11e + np.conj(re) * h20e)], axis=-1)
    # D'(s0): [[-Kd I, 2C I], [E', Y' diag(2C b)]]
    dr = np.concatenate([-kd[:, None] * rd + 2.0 * C * re,
                         np.einsum("imn,in->im", dE1, rd)
                         + np.einsum("imn,in->im", dY1, 2.0 * C * b * re)], axis=-1)
    den = (l * dr).sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        c1 = (l * n3).sum(axis=-1) / den
        dlp = (lc * rd).sum(axis=-1) / den
    c1[broken] = dlp[broken] = np.nan
    rd[broken] = np.nan
    return c1, dlp, rd, residual, separation


def array_bautin_points(char: ArrayCharacteristic, points: HopfPoints) -> HopfPoints:
    """Bautin points of ``N`` magnets: where ``ell`` changes sign between consecutive points
    of one boundary piece (NaN rows separate pieces), both ends determined and ``chi(0)`` of
    one sign (a sign change through infinity at a zero-Hopf point is not a Bautin point).

    Each bracket is refined in ``omega`` along its curve: at a trial frequency the root of
    the degree-``N`` boundary polynomial (`hlstab.linear.magnets.boundary_curves`) nearest
    to the chord of the bracket is the curve's point; a bracket whose nearest root strays
    from the chord by more than the chord's length (another curve) is dropped.  The points
    have ``ell`` ~ 0 and criticality 0."""
    c = points.criticality
    fin = np.isfinite(points.kp) & np.isfinite(points.kd)
    chi0 = np.full(len(points), np.nan)
    chi0[fin] = char(np.zeros(int(fin.sum())), points.kp[fin], points.kd[fin]).real
    j = np.nonzero((c[:-1] != UNDETERMINED) & (c[1:] != UNDETERMINED) & (c[:-1] != c[1:])
                   & (np.sign(chi0[:-1]) == np.sign(chi0[1:])))[0]
    if j.size == 0:
        return HopfPoints.empty()
    def ell(kp: Float, kd: Float, w: Float) -> Float:
        return array_hopf_points(char, kp, kd, w).points.ell

    lo, hi, f_lo, f_hi = _zoom(char, points.take(j), points.take(j + 1), ell)
    live = np.isfinite(f_lo) & np.isfinite(f_hi)
    if not live.any():
        return HopfPoints.empty()
    ends = (lo.take(live), hi.take(live))

    def ell_at(w: Float, which: NDArray[np.intp]) -> Float:
        kp, kd = _on_chord(char, w, ends[0].take(which), ends[1].take(which))
        return ell(kp, kd, w)

    root = illinois_log(ell_at, (ends[0].omega, ends[1].omega), (f_lo[live], f_hi[live]))
    kp, kd = _on_chord(char, root, ends[0], ends[1])
    out = array_hopf_points(char, kp, kd, root).points
    keep = np.isfinite(out.kp)
    out = out.take(keep)
    return HopfPoints(**{**{f.name: getattr(out, f.name) for f in fields(out)},
                         "criticality": np.zeros(len(out), dtype=np.int8)})


#: levels and samples of `_zoom` (each level narrows a bracket 32-fold in log omega)
ZOOM_LEVELS, ZOOM_SAMPLES = 2, 33

Value = Callable[[Float, Float, Float], Float]


def _zoom(char: ArrayCharacteristic, lo: HopfPoints, hi: HopfPoints,
          value: Value) -> tuple[HopfPoints, HopfPoints, Float, Float]:
    """Narrowed brackets of a sign change of ``value(kp, kd, omega)`` along one curve each.

    ``lo``, ``hi``: the curve's samples at the ends of each bracket.  In each bracket the
    curves are sampled at ``ZOOM_SAMPLES`` frequencies and labelled continuously
    (`hlstab.linear.magnets.boundary_curves`) from the root nearest ``lo``; the first sign
    change of ``value`` on that label is the next bracket, ``ZOOM_LEVELS`` times, so that the
    chord of the last bracket lies closer to its curve than to any other (two curves can
    be much closer than a sample step apart: modules far apart).  A bracket without a sign
    change on its label (lost) gets NaN.  Returns the new ends and ``value`` there."""
    m = len(lo)
    new_lo = {f.name: getattr(lo, f.name).copy() for f in fields(lo)}
    new_hi = {f.name: getattr(hi, f.name).copy() for f in fields(hi)}
    v_lo, v_hi = np.full(m, np.nan), np.full(m, np.nan)
    kpm = float(np.max(char.steady.Kp_min))
    for i in range(m):  # one bracket at a time (a handful per slice): labels follow omega
        a = (lo.kp[i], lo.kd[i], lo.omega[i])
        b = hi.omega[i]
        ok = True
        for _ in range(ZOOM_LEVELS):
            ws = np.geomspace(a[2], b, ZOOM_SAMPLES)
            kp, kd = boundary_curves(char, ws)
            d = np.hypot(kp[0] - a[0], (kd[0] - a[1]) * char.array.a)
            if not np.isfinite(d).any():
                ok = False
                break
            j = int(np.nanargmin(d))
            f = value(kp[:, j], kd[:, j], ws)
            k = np.nonzero(np.isfinite(f[:-1]) & np.isfinite(f[1:])
                           & (np.sign(f[:-1]) != np.sign(f[1:])))[0]
            if k.size == 0 or d[j] > 1e-6 * max(float(np.hypot(a[0], a[1] * char.array.a)), kpm):
                ok = False
                break
            k0 = int(k[0])
            a, b = (kp[k0, j], kd[k0, j], ws[k0]), ws[k0 + 1]
            end = (kp[k0 + 1, j], kd[k0 + 1, j])
            fa, fb = f[k0], f[k0 + 1]
        if not ok:
            for d_ in (new_lo, new_hi):
                d_["kp"][i] = d_["kd"][i] = d_["omega"][i] = np.nan
            continue
        new_lo["kp"][i], new_lo["kd"][i], new_lo["omega"][i] = a
        new_hi["kp"][i], new_hi["kd"][i], new_hi["omega"][i] = end[0], end[1], b
        v_lo[i], v_hi[i] = fa, fb
    return HopfPoints(**new_lo), HopfPoints(**new_hi), v_lo, v_hi


def _on_chord(char: ArrayCharacteristic, w: Float, lo: HopfPoints,
              hi: HopfPoints) -> tuple[Float, Float]:
    """The boundary point at ``w`` of the curve through ``lo`` and ``hi`` (per bracket): the
    root nearest to the chord's point at ``w`` (in ``log omega``), gains scaled by
    ``Kp_min`` and ``Kp_min / a``; NaN where it is farther than the chord is long."""
    kpm = float(np.max(char.steady.Kp_min))
    sk, sd = kpm, kpm / char.array.a
    w = np.atleast_1d(np.asarray(w, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.log(w / lo.omega) / np.log(hi.omega / lo.omega)
    t = np.where(np.isfinite(t), t, 0.5)
    kp_c = lo.kp + t * (hi.kp - lo.kp)
    kd_c = lo.kd + t * (hi.kd - lo.kd)
    kp, kd = boundary_curves(char, w)  # (m, N)
    dist = np.hypot((kp - kp_c[:, None]) / sk, (kd - kd_c[:, None]) / sd)
    dist = np.where(np.isfinite(dist), dist, np.inf)
    i = np.argmin(dist, axis=-1)
    pick_kp = np.take_along_axis(kp, i[:, None], axis=-1)[:, 0]
    pick_kd = np.take_along_axis(kd, i[:, None], axis=-1)[:, 0]
    chord = np.hypot((hi.kp - lo.kp) / sk, (hi.kd - lo.kd) / sd)
    far = np.take_along_axis(dist, i[:, None], axis=-1)[:, 0] > np.maximum(chord, 1e-9)
    return np.where(far, np.nan, pick_kp), np.where(far, np.nan, pick_kd)


def array_boundary_criticality(
    array: MagnetArray, v: float, boundary: ArrayLike,
) -> tuple[Float, NDArray[np.int8], Float]:
    """``ell``, criticality and Bautin points of ``N`` magnets along a slice's boundary at
    speed ``v`` (m/s): the same shapes as `hlstab.linear.hopf.boundary_criticality`.

    ``boundary`` is the ``(n, 3)`` array ``(Kp, Kd, omega)`` of D-decomposition samples of
    the ``N`` curves (NaN rows separate pieces; consecutive rows of a piece on one curve).
    Returns ``ell`` ``(n,)`` (1/(s m^2), for the largest gap amplitude; NaN where ``omega <=
    0`` or undefined), criticality ``(n,)`` int8 (-1 super, +1 sub, 0 undetermined) and the
    Bautin points ``(m, 3)`` ``(Kp, Kd, omega)``.  A row that is not a zero of ``chi`` to
    ``ZERO_TOL`` (a piece's end interpolated to the chart's edge) is evaluated at the root of
    the boundary polynomial nearest to it at its ``omega``."""
    b = np.asarray(boundary, dtype=float).reshape(-1, 3)
    char = array.characteristic(v)
    got = array_hopf_points(char, b[:, 0], b[:, 1], b[:, 2])
    off = np.isfinite(b).all(axis=1) & (b[:, 2] > 0) & ~(got.residual <= ZERO_TOL)
    if off.any():  # rows interpolated to the chart's edges: evaluated on the curve at omega
        snapped = _snap(char, b[off])
        again = array_hopf_points(char, snapped[:, 0], snapped[:, 1], snapped[:, 2])
        fix = np.nonzero(off)[0]
        better = again.residual <= ZERO_TOL
        got = _replace(got, fix[better], again.take(better))
    pts = got.points
    bp = array_bautin_points(char, pts)
    return pts.ell, pts.criticality, np.column_stack([bp.kp, bp.kd, bp.omega]).reshape(-1, 3)


def _snap(char: ArrayCharacteristic, rows: Float) -> Float:
    """Each row ``(Kp, Kd, omega)`` moved to the nearest boundary root at its ``omega``."""
    kp, kd = boundary_curves(char, rows[:, 2])
    d = np.hypot(kp - rows[:, :1], (kd - rows[:, 1:2]) * char.array.a)
    j = np.argmin(np.where(np.isfinite(d), d, np.inf), axis=-1)[:, None]
    return np.column_stack([np.take_along_axis(kp, j, -1)[:, 0],
                            np.take_along_axis(kd, j, -1)[:, 0], rows[:, 2]])


def _replace(got: ArrayHopf, where: NDArray[np.intp], new: ArrayHopf) -> ArrayHopf:
    """``got`` with the points ``where`` taken from ``new`` (the rows keep their gains)."""
    if where.size == 0:
        return got
    fields_ = {f.name: getattr(got.points, f.name).copy() for f in fields(got.points)}
    for name in ("c1", "ell", "dlam_dkp", "dlam_dkd", "lambda_real", "criticality"):
        fields_[name][where] = getattr(new.points, name)
    shape, residual, separation = got.shape.copy(), got.residual.copy(), got.separation.copy()
    shape[where], residual[where], separation[where] = new.shape, new.residual, new.separation
    return ArrayHopf(points=HopfPoints(**fields_), shape=shape, residual=residual,
                     separation=separation)


# --------------------------------------------------------------------------- lines


def _omega_grid(n: int = 6001) -> Float:
    return np.geomspace(1e-3, 1e7, n)


def array_hopf_on_line(char: ArrayCharacteristic, kp: float | None = None,
                       kd: float | None = None, samples: int = 6001) -> ArrayHopf:
    """Every Hopf point (``omega > 0``) of ``char``'s ``N`` curves on the line ``Kp = kp`` or
    ``Kd = kd``, in increasing ``omega``.

    The curves (`hlstab.linear.magnets.boundary_curves`, labelled along ``omega``) are
    sampled on ``samples`` log-spaced frequencies over 1e-3..1e7 rad/s; every sign change of a
    curve's ``Kp - kp`` (or ``Kd - kd``) is root-refined along that curve (the root nearest
    its chord, as in `array_bautin_points`), and a refined point that is not on the line to
    ``LINE_TOL`` (relative) is dropped."""
    if (kp is None) == (kd is None):
        raise ValueError("give exactly one of kp (a line of fixed Kp) and kd (fixed Kd)")
    level = float(kp if kp is not None else kd)  # type: ignore[arg-type]
    index = 0 if kp is not None else 1
    w = _omega_grid(samples)
    curves = boundary_curves(char, w)  # two arrays (m, N)
    f = curves[index] - level
    fin = np.isfinite(f[:-1]) & np.isfinite(f[1:])
    i, j = np.nonzero(fin & (np.sign(f[:-1]) != np.sign(f[1:])))
    if i.size == 0:
        return array_hopf_points(char, np.zeros(0), np.zeros(0), np.zeros(0))
    nan = np.full(i.size, np.nan)

    def ends(row: NDArray[np.intp]) -> HopfPoints:
        return HopfPoints(kp=curves[0][row, j], kd=curves[1][row, j], omega=w[row],
                          v=nan, c1=nan + 0j, ell=nan, dlam_dkp=nan + 0j,
                          dlam_dkd=nan + 0j, lambda_real=nan,
                          criticality=np.zeros(i.size, dtype=np.int8))

    def off(kp_: Float, kd_: Float, _w: Float) -> Float:
        return (kp_, kd_)[index] - level

    lo, hi, f_lo, f_hi = _zoom(char, ends(i), ends(i + 1), off)
    live = np.isfinite(f_lo) & np.isfinite(f_hi)
    lo, hi = lo.take(live), hi.take(live)

    def g(x: Float, which: NDArray[np.intp]) -> Float:
        got = _on_chord(char, x, lo.take(which), hi.take(which))
        return got[index] - level

    root = illinois_log(g, (lo.omega, hi.omega), (f_lo[live], f_hi[live]))
    kpr, kdr = _on_chord(char, root, lo, hi)
    got = (kpr, kdr)[index]
    scale = max(abs(level), float(np.max(char.steady.Kp_min)))
    keep = np.isfinite(got) & (np.abs(got - level) <= LINE_TOL * scale)
    order = np.argsort(root[keep])
    kpr, kdr, root = kpr[keep][order], kdr[keep][order], root[keep][order]
    if kp is not None:
        kpr = np.full(root.size, level)
    else:
        kdr = np.full(root.size, level)
    return array_hopf_points(char, kpr, kdr, root)



# --------------------------------------------------------------------------- along speed

#: frequency samples of the crossings at each speed of `array_speed_crossings`
SPEED_SAMPLES = 3001


def array_speed_crossings(array: MagnetArray, speeds: ArrayLike, kp: float,
                          kd: float) -> ArrayHopf:
    """Every Hopf crossing of the gains ``(kp, kd)`` along speed over the grid ``speeds`` (m/s),
    as `hlstab.linear.hopf.speed_crossings` for one magnet: at each speed the crossings
    ``omega_j`` of the ``N`` curves with the row ``Kd = kd`` (`array_hopf_on_line`); one whose
    ``Kp_b(omega_j) - kp`` changes sign between neighbouring speeds (matched by nearest ``log
    omega``) brackets a Hopf speed, solved from ``chi(i omega; v) = 0`` in ``(v, log omega)``
    and kept where the relative residual is below 1e-9 and ``v`` near its bracket.  The grid
    must resolve the speed dependence."""
    speeds = np.asarray(speeds, dtype=float)
    found: list[ArrayHopf] = []
    prev: tuple[Float, Float] | None = None
    for k, v in enumerate(speeds):  # one speed at a time: each has its own steady state
        line = array_hopf_on_line(array.characteristic(float(v)), kd=kd, samples=SPEED_SAMPLES)
        cur = (line.points.omega, line.points.kp - kp)
        if prev is not None and prev[0].size and cur[0].size:
            for wo, go in zip(*prev, strict=True):
                i = int(np.argmin(np.abs(np.log(cur[0] / wo))))
                if abs(np.log(cur[0][i] / wo)) > 0.5 or np.sign(cur[1][i]) == np.sign(go):
                    continue
                frac = go / (go - cur[1][i])
                guess = (speeds[k - 1] + frac * (v - speeds[k - 1]),
                         float(np.log(wo) + frac * np.log(cur[0][i] / wo)))
                vs, ws = _solve_crossing(array, (kp, kd), guess, (speeds[k - 1], float(v)))
                if np.isfinite(vs):
                    found.append(array_hopf_points(array.characteristic(vs), kp, kd, ws))
        prev = cur
    return ArrayHopf.concatenate(found, array.n)


def _solve_crossing(array: MagnetArray, gains: tuple[float, float], guess: tuple[float, float],
                    bracket: tuple[float, float]) -> tuple[float, float]:
    """``(v, omega)`` with ``chi(i omega; v, kp, kd) = 0`` near ``guess = (v, log omega)``."""
    from scipy.optimize import root as solve

    kp, kd = gains
    s0 = 1j * np.exp(guess[1])
    char0 = array.characteristic(guess[0])
    chi0 = complex(char0(s0, kp, kd))
    scale = abs(chi0) / float(char0.relative_residual(np.array([s0]), kp, kd)[0])

    def residual(x: Float) -> Float:
        chi = complex(array.characteristic(float(x[0]))(1j * np.exp(x[1]), kp, kd)) / scale
        return np.array([chi.real, chi.imag])

    sol = solve(residual, np.array(guess), method="hybr", tol=1e-14)
    v, lw = float(sol.x[0]), float(sol.x[1])
    span = bracket[1] - bracket[0]
    if not (np.isfinite(v) and bracket[0] - 0.5 * span <= v <= bracket[1] + 0.5 * span):
        return float("nan"), float("nan")
    rr = array.characteristic(v).relative_residual(np.array([1j * np.exp(lw)]), kp, kd)[0]
    if not rr < 1e-9:
        return float("nan"), float("nan")
    return v, float(np.exp(lw))


# --------------------------------------------------------------------------- the other modes


def array_other_unstable(char: ArrayCharacteristic, points: HopfPoints, gain: str = "kd",
                         rel_step: float = OTHER_STEP) -> NDArray[np.int8]:
    """The number of zeros of ``chi`` in ``Re s > 0`` at each Hopf point besides the crossing
    pair, as `hlstab.linear.hopf.other_unstable` for one magnet: the certified count
    (`hlstab.linear.array_count.count_array`, one batch) at the gains moved by ``rel_step``
    (relative) along ``gain`` to the side where the crossing pair is stable; ``-1`` where the
    count is marginal or there is no transversality (reported as such, never guessed)."""
    if gain not in ("kp", "kd"):
        raise ValueError(f"gain: must be 'kp' or 'kd', got {gain!r}")
    out = np.full(len(points), -1, dtype=np.int8)
    dmu = points.dmu_dkp if gain == "kp" else points.dmu_dkd
    ok = np.isfinite(dmu) & (dmu != 0) & np.isfinite(points.omega)
    if not ok.any():
        return out
    base = points.kp if gain == "kp" else points.kd
    step = -np.sign(dmu[ok]) * rel_step * np.maximum(np.abs(base[ok]), 1.0)
    kp = points.kp[ok] + (step if gain == "kp" else 0.0)
    kd = points.kd[ok] + (step if gain == "kd" else 0.0)
    count = count_array(char, kp, kd)
    out[ok] = np.where(count.marginal, -1, count.n_unstable).astype(np.int8)
    return out
