"""Certified stability verdicts, eigenvalues and exact boundaries (MODEL.md section 7).

Counting
--------
The number of zeros of ``chi`` in ``Re s > 0`` is the winding number of
``f = chi / (lead (s + s_ref)^order)`` along the imaginary axis,
``Z = -(1/pi) * (Delta_{omega=0..inf} arg chi(i omega) - order pi / 2)``.

Because ``chi = A + (p + d s) B`` is affine in the gains, on ``s = i omega``

    chi / B = q(omega) = (Kp - Kp_b(omega)) + i omega (Kd - Kd_b(omega)),

where ``(Kp_b, Kd_b)`` is the D-decomposition curve.  So
``Delta arg chi = Delta arg B + Delta arg q``: the first term does not depend on
the gains and is sampled once per speed (adaptively, every phase step below
``max_phase_step``); the second is obtained *exactly* from the ordered
crossings of ``q`` with the real axis, which happen where the curve crosses
the horizontal line ``Kd = const`` of a grid row, at ``Kp = Kp_b(omega*)``.
Each crossing is root-refined, so the labelling of every grid point follows
from comparing its ``Kp`` with a handful of numbers per row: counting once per
region of the D-decomposition, vectorised over the whole gain plane.  Points
within ``marginal_rtol`` of a boundary (or of ``Kp = Kp_min``), and points whose
count is not an integer to within 0.1, are reported as marginal (``-1``).

Eigenvalues
-----------
Zeros of ``chi`` on the physical sheet by vectorised Newton iteration with the
analytic derivative, seeded from the rigid-guideway cubic, then from grid
neighbours, and finally by a deflated search until the located right-half-plane
zeros agree with the count.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .characteristic import Characteristic
from .config import NumericsConfig
from .guideway import Beam, match_roots

__all__ = [
    "AxisSampling",
    "GainPlane",
    "count_direct",
    "count_gain_plane",
    "eigenvalues_gain_plane",
    "refine_roots",
    "sample_axis",
    "vehicle_eigenvalues",
]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]
MARGINAL = -1


# --------------------------------------------------------------------------- gain plane


@dataclass(frozen=True)
class GainPlane:
    """The grid of user gains: ``kp`` (first gain, e.g. Kp in V/m) and ``kd`` (V s/m)."""

    kp: Float
    kd: Float

    @staticmethod
    def _spacing(x: Float, scale: float) -> float:
        if x.size > 1:
            return float(np.min(np.diff(x)))
        return max(abs(float(x[0])), scale) * 1e-2

    def scales(self, p_offset: float) -> tuple[float, float]:
        """Cell sizes used to measure the resolution of the boundary curve."""
        hp = self._spacing(self.kp, max(abs(p_offset), 1.0))
        hd = self._spacing(self.kd, max(float(np.max(np.abs(self.kd))), 1.0))
        return hp, hd


# --------------------------------------------------------------------------- axis sampling


@dataclass
class AxisSampling:
    """``chi``'s parts along ``s = i omega``, adaptively sampled for one speed.

    ``kp``/``kd`` is the D-decomposition curve (user gains), ``arg_B`` the
    unwrapped phase of ``B``.  ``unresolved`` lists ``(kd_lo, kd_hi)`` ranges
    of segments that hit the refinement limit (rows there become marginal).
    """

    omega: Float
    A: Complex
    B: Complex
    kp: Float
    kd: Float
    arg_B: Float
    unresolved: list[tuple[float, float]] = field(default_factory=list)


def _evaluate_axis(char: Characteristic, omega: Float) -> tuple[Complex, Complex, Float, Float]:
    A, B = char.parts(1j * omega)
    Z = -A / B
    return A, B, char.p_offset + Z.real, Z.imag / omega


def _asymptotic(char: Characteristic, s_abs: float) -> complex:
    return char.lead * (1j * s_abs) ** char.order


def sample_axis(
    char: Characteristic, plane: GainPlane, numerics: NumericsConfig | None = None
) -> AxisSampling:
    """Sample ``A``, ``B`` and the D-decomposition curve on ``s = i omega`` adaptively.

    Refines (geometric bisection) until every step of ``arg B`` is below
    ``max_phase_step``, every step of the curve inside the (slightly enlarged)
    chart is below ``curve_resolution`` grid cells, and the upper end lies in
    the asymptotic regime (curve outside the chart and leaving it, ``chi``
    within ``pi/4`` of its leading term).  Local extrema of ``Kd_b`` are
    located by parabolic steps so that no pair of crossings of a grid row is
    missed between samples.
    """
    num = numerics or NumericsConfig()
    hp, hd = plane.scales(char.p_offset)
    kp_lo, kp_hi = float(plane.kp.min()), float(plane.kp.max())
    kd_lo, kd_hi = float(plane.kd.min()), float(plane.kd.max())
    margin = 2.0

    omega = np.geomspace(1e-4, 1e5, 181)
    # extend the upper end until the curve has left the chart for good
    while True:
        A, B, kp, kd = _evaluate_axis(char, omega)
        tail = np.geomspace(omega[-1], omega[-1] * 1e3, 13)[1:]
        _, _, kp_t, kd_t = _evaluate_axis(char, tail)
        outside = (kd_t > kd_hi + margin * hd) | (kd_t < kd_lo - margin * hd)
        moving_away = np.all(np.diff(np.abs(kd_t)) > 0) and np.abs(kd[-1]) < np.abs(kd_t[0])
        ok_tail = bool(np.all(outside) and moving_away and outside[0])
        end_ok = kd[-1] > kd_hi + margin * hd or kd[-1] < kd_lo - margin * hd
        if (ok_tail and end_ok) or omega[-1] > 1e12:
            break
        omega = np.concatenate([omega, np.geomspace(omega[-1], omega[-1] * 1e3, 61)[1:]])

    window = (kp_lo, kp_hi, hp, kd_lo, kd_hi, hd, margin)
    unresolved: list[tuple[float, float]] = []
    for level in range(num.max_refinements + 1):
        flag = _refine_flags(omega, B, kp, kd, window, num)
        # extrema of Kd_b near the chart are located by a few parabolic passes
        extrema = _extremum_candidates(omega, kd, hd, kd_lo, kd_hi, margin) if level < 12 else []
        if level == num.max_refinements:
            for j in np.nonzero(flag)[0]:
                unresolved.append((float(min(kd[j], kd[j + 1])), float(max(kd[j], kd[j + 1]))))
            break
        mids = np.sqrt(omega[:-1][flag] * omega[1:][flag])
        new = np.unique(np.concatenate([mids, extrema]))
        new = new[~np.isin(new, omega)]
        if new.size == 0:
            break
        A_n, B_n, kp_n, kd_n = _evaluate_axis(char, new)
        order = np.argsort(np.concatenate([omega, new]), kind="stable")
        omega = np.concatenate([omega, new])[order]
        A = np.concatenate([A, A_n])[order]
        B = np.concatenate([B, B_n])[order]
        kp = np.concatenate([kp, kp_n])[order]
        kd = np.concatenate([kd, kd_n])[order]
    argB = np.unwrap(np.angle(B))
    return AxisSampling(omega=omega, A=A, B=B, kp=kp, kd=kd, arg_B=argB, unresolved=unresolved)


def _refine_flags(
    omega: Float, B: Complex, kp: Float, kd: Float,
    window: tuple[float, float, float, float, float, float, float], num: NumericsConfig,
) -> NDArray[np.bool_]:
    """Segments to bisect: phase step of ``B`` too large, curve step too large in the chart."""
    kp_lo, kp_hi, hp, kd_lo, kd_hi, hd, margin = window
    argB = np.unwrap(np.angle(B))
    x = (kp - kp_lo) / hp
    y = (kd - kd_lo) / hd
    nx, ny = (kp_hi - kp_lo) / hp, (kd_hi - kd_lo) / hd
    with np.errstate(invalid="ignore"):
        inside = ~(
            (np.maximum(x[:-1], x[1:]) < -margin)
            | (np.minimum(x[:-1], x[1:]) > nx + margin)
            | (np.maximum(y[:-1], y[1:]) < -margin)
            | (np.minimum(y[:-1], y[1:]) > ny + margin)
        )
        step = np.maximum(np.abs(np.diff(x)), np.abs(np.diff(y)))
    flag = np.abs(np.diff(argB)) > num.max_phase_step
    flag |= inside & ((step > num.curve_resolution) | ~np.isfinite(step))
    flag |= omega[1:] / omega[:-1] > 1.25
    return flag


def _extremum_candidates(
    omega: Float, kd: Float, hd: float, kd_lo: float, kd_hi: float, margin: float
) -> Float:
    """Parabolic estimates of interior extrema of ``Kd_b`` near the chart not yet sampled."""
    d1 = np.diff(kd)
    turn = np.nonzero(d1[:-1] * d1[1:] < 0)[0] + 1  # sample j is a discrete extremum
    if turn.size == 0:
        return np.empty(0)
    near = (kd[turn] > kd_lo - margin * hd) & (kd[turn] < kd_hi + margin * hd)
    turn = turn[near]
    if turn.size == 0:
        return np.empty(0)
    u0, u1, u2 = np.log(omega[turn - 1]), np.log(omega[turn]), np.log(omega[turn + 1])
    f0, f1, f2 = kd[turn - 1], kd[turn], kd[turn + 1]
    den = (u1 - u0) * (f1 - f2) - (u1 - u2) * (f1 - f0)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = u1 - 0.5 * ((u1 - u0) ** 2 * (f1 - f2) - (u1 - u2) ** 2 * (f1 - f0)) / den
    ok = np.isfinite(u) & (u > u0) & (u < u2)
    # already resolved when the parabola's vertex is at a sample (to 1e-9 relative)
    ok &= np.abs(u - u1) > 1e-9
    # stop once the extremum value is known to a tiny fraction of a cell
    curv = np.abs(f0 - 2 * f1 + f2)
    ok &= curv > 1e-6 * hd
    return np.exp(u[ok])


# --------------------------------------------------------------------------- counting


@dataclass(frozen=True)
class CountResult:
    """Counts over a gain plane at one speed.

    ``n_unstable`` has shape ``(len(kd), len(kp))``, ``-1`` where marginal.
    ``crossing_omega``/``crossing_kp``/``crossing_row`` are the refined real-axis
    crossings of ``q`` (the curve meeting each row), ``residual`` the distance of
    the raw winding count from an integer (0 where exact).
    """

    n_unstable: NDArray[np.int8]
    sampling: AxisSampling
    crossing_row: NDArray[np.intp]
    crossing_omega: Float
    crossing_kp: Float
    residual: Float


def _refine_crossings(
    char: Characteristic, levels: Float, lo: Float, hi: Float, g_lo: Float, g_hi: Float
) -> Float:
    """Solve ``Kd_b(omega) = level`` in each bracket ``[lo, hi]`` (Illinois, in log omega)."""
    a, b = np.log(lo), np.log(hi)
    fa, fb = g_lo.copy(), g_hi.copy()
    side = np.zeros(a.shape, dtype=int)
    for _ in range(60):
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(fb != fa, b - fb * (b - a) / (fb - fa), 0.5 * (a + b))
        c = np.where((c <= np.minimum(a, b)) | (c >= np.maximum(a, b)) | ~np.isfinite(c), 0.5 * (a + b), c)
        _, _, _, kd_c = _evaluate_axis(char, np.exp(c))
        fc = kd_c - levels
        same = np.sign(fc) == np.sign(fb)
        # Illinois: halve the stale end's value when the same side is kept twice
        a = np.where(same, a, b)
        fa = np.where(same, np.where(side == 1, fa / 2, fa), fb)
        side = np.where(same, 1, -1)
        b, fb = c, fc
        if np.all(np.abs(b - a) < 1e-14 * np.maximum(1.0, np.abs(b))):
            break
    return np.exp(b)


def count_gain_plane(
    char: Characteristic,
    plane: GainPlane,
    numerics: NumericsConfig | None = None,
    sampling: AxisSampling | None = None,
) -> CountResult:
    """Certified number of zeros of ``chi`` in ``Re s > 0`` at every grid point.

    See the module docstring for the method.  ``n_unstable[j, i]`` belongs to
    ``(kp[i], kd[j])``.
    """
    num = numerics or NumericsConfig()
    smp = sampling or sample_axis(char, plane, num)
    kp = plane.kp[None, :]
    levels = plane.kd
    omega, kdb = smp.omega, smp.kd

    above = levels[:, None] > kdb[None, :]  # sign of Im q = omega (Kd - Kd_b)
    rows, segs = np.nonzero(above[:, :-1] != above[:, 1:])
    if rows.size:
        w_star = _refine_crossings(
            char, levels[rows], omega[segs], omega[segs + 1],
            kdb[segs] - levels[rows], kdb[segs + 1] - levels[rows],
        )
        _, _, kp_star, _ = _evaluate_axis(char, w_star)
    else:
        w_star = np.empty(0)
        kp_star = np.empty(0)

    nrow = levels.size
    counts = np.bincount(rows, minlength=nrow)
    max_c = int(counts.max()) if rows.size else 0
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    tol = num.marginal_rtol * (np.abs(kp) + abs(char.p_offset) + GainPlane._spacing(plane.kp, 1.0))

    # state: arg q sits at n*pi at the last real-axis point, sigma = sign(Im q) now
    n = np.where(kp > smp.kp[0], 0, 1) * np.ones((nrow, 1), dtype=int)
    n0 = n.copy()
    marginal = np.abs(kp - char.p_offset) <= tol
    marginal = np.broadcast_to(marginal, n.shape).copy()
    sigma = np.where(above[:, 0], 1, -1)[:, None] * np.ones_like(n)
    for k in range(max_c):
        has = counts > k
        idx = np.where(has, start + k, 0)
        pk = np.where(has, kp_star[idx] if rows.size else 0.0, np.nan)[:, None]
        sig_after = np.where(above[np.arange(nrow), np.minimum(segs[idx] + 1, omega.size - 1)], 1, -1)
        r_pos = kp > pk
        even = n % 2 == 0
        match = even == r_pos
        upd = np.where(match, n, np.where(even, n + sigma, n - sigma))
        h = has[:, None]
        n = np.where(h, upd, n)
        sigma = np.where(h, sig_after[:, None], sigma)
        marginal |= h & (np.abs(kp - pk) <= tol)

    # end of the sampled axis: exact arg of q there, then the asymptotic tail
    wm = omega[-1]
    q_end = (kp - smp.kp[-1]) + 1j * wm * (levels[:, None] - kdb[-1])
    theta = np.angle(q_end)
    odd = n % 2 == 1
    final = n * np.pi + theta + np.where(odd, np.where(sigma > 0, -np.pi, np.pi), 0.0)
    dq = final - n0 * np.pi
    chi_end = smp.A[-1] + ((kp - char.p_offset) + 1j * wm * levels[:, None]) * smp.B[-1]
    phi = np.angle(chi_end / _asymptotic(char, wm))
    dB = smp.arg_B[-1] - 0.0  # arg B(0) = 0: B(0) is real and positive
    z = -(dB + dq - phi - char.order * np.pi / 2) / np.pi
    zr = np.rint(z)
    residual = np.abs(z - zr)
    marginal |= residual > 0.1
    marginal |= np.abs(phi) > np.pi / 4
    for lo, hi in smp.unresolved:
        marginal |= ((levels >= lo) & (levels <= hi))[:, None]
    out = np.where(marginal, MARGINAL, zr).astype(np.int8)
    return CountResult(
        n_unstable=out, sampling=smp, crossing_row=rows, crossing_omega=w_star,
        crossing_kp=kp_star, residual=residual,
    )


def count_direct(
    char: Characteristic, Kp: float, Kd: float, max_phase_step: float = np.pi / 16,
    max_points: int = 2_000_000,
) -> tuple[int, float]:
    """Brute-force argument principle at one gain pair (an independent check).

    Samples ``chi(i omega)`` itself, bisecting until every phase step is below
    ``max_phase_step``, and returns ``(Z, distance of Z from an integer)``.
    """
    p = Kp - char.p_offset
    omega = np.geomspace(1e-4, 1e8, 4001)
    for _ in range(60):
        s = 1j * omega
        A, B = char.parts(s)
        chi = A + (p + Kd * s) * B
        ph = np.unwrap(np.angle(chi))
        bad = np.abs(np.diff(ph)) > max_phase_step
        if not bad.any() or omega.size > max_points:
            break
        omega = np.sort(np.concatenate([omega, np.sqrt(omega[:-1][bad] * omega[1:][bad])]))
    f_end = chi[-1] / _asymptotic(char, omega[-1])
    d_arg = ph[-1] - ph[0] + np.angle(chi[0]) - (0.0 if p > 0 else np.pi)
    z = -(d_arg - np.angle(f_end) - char.order * np.pi / 2) / np.pi
    return int(np.rint(z)), float(abs(z - np.rint(z)))


# --------------------------------------------------------------------------- eigenvalues

#: relative residual |chi| / sum|terms| below which a point is a zero of chi
ZERO_RESIDUAL = 1e-9
#: extra eigenvalue slots (beyond the vehicle modes) for further zeros of the sheet
EXTRA_SLOTS = 2


def sheet_residual(char: Characteristic, s: Complex, Kp: ArrayLike, Kd: ArrayLike) -> Float:
    """``|chi(s)| / term_scale`` on the physical sheet (0 at a zero; see
    :meth:`Characteristic.term_scale`)."""
    s = np.asarray(s, dtype=np.complex128)
    return np.abs(char(s, Kp, Kd)) / char.term_scale(s, Kp, Kd)


def refine_roots(
    char: Characteristic,
    s0: ArrayLike,
    Kp: ArrayLike,
    Kd: ArrayLike,
    tol: float = 1e-11,
    maxiter: int = 60,
    known: Complex | None = None,
) -> tuple[Complex, NDArray[np.bool_]]:
    """Newton iteration on ``chi`` from ``s0`` (vectorised), with the analytic derivative.

    For the beam the iteration runs on the *analytic continuation* of ``chi``
    from the seed: the wavenumbers are carried continuously from one iterate
    to the next and the residue sum keeps the roots that were in the upper
    half plane at the seed.  This is smooth across the cuts, where the
    physical-sheet function jumps.  A converged point is accepted only if it
    is a zero of ``chi`` on the physical sheet (relative residual below
    ``ZERO_RESIDUAL`` with freshly solved wavenumbers); a zero of another
    sheet is rejected, so that the caller re-seeds and never silently
    converges onto another root.

    ``known`` (shape ``s0.shape + (m,)``, NaN-padded) holds roots already found:
    they are deflated while fewer than ``char.order`` are known (so that the
    deflated function still grows at infinity) and converging onto one of them
    is rejected.  Returns the roots and the mask of accepted ones.
    """
    s = np.array(s0, dtype=np.complex128, copy=True)
    shape = s.shape
    s = s.ravel()
    p = np.broadcast_to(np.asarray(Kp, dtype=float) - char.p_offset, shape).ravel()
    d = np.broadcast_to(np.asarray(Kd, dtype=float), shape).ravel()
    kn = None if known is None else np.asarray(known).reshape(s.size, -1)
    gw = char.guideway
    beam = isinstance(gw, Beam)
    alive = np.isfinite(s)
    done = ~alive
    kappa = upper = None
    if beam:
        kappa = np.full((s.size, 4), np.nan + 0j)
        upper = np.zeros((s.size, 4), dtype=bool)
        ia = np.nonzero(alive)[0]
        kappa[ia] = gw.wavenumbers(s[ia], char.v)
        upper[ia] = kappa[ia].imag > 0
    for _ in range(maxiter):
        idx = np.nonzero(~done)[0]
        if idx.size == 0:
            break
        sa = s[idx]
        if beam:
            k_new = _track_wavenumbers(gw, kappa[idx], sa, char.v)
            kappa[idx] = k_new
            G, dG = gw.receptance_from_wavenumbers(k_new, sa, char.v, derivative=True,
                                                   upper=upper[idx])
        else:
            G, dG = gw.receptance_and_derivative(sa, char.v)
        A, dA, B, dB = char.assemble(sa, G, dG)
        pa, da = p[idx], d[idx]
        chi = A + (pa + da * sa) * B
        dchi = dA + da * B + (pa + da * sa) * dB
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = dchi / chi
            if kn is not None:
                # deflate the known roots, but only while the deflated function still grows
                # at infinity (fewer known roots than the order of chi): otherwise Newton
                # runs off to infinity, and known roots are only rejected as duplicates
                r = kn[idx]
                use = (np.isfinite(r).sum(axis=-1) < char.order)[:, None]
                ratio = ratio - np.nansum(np.where(use, 1.0 / (sa[:, None] - r), np.nan), axis=-1)
            step = 1.0 / ratio
        step = np.where(np.isfinite(step), step, 0.0)
        limit = 0.3 * (np.abs(sa) + 10.0)
        big = np.abs(step) > limit
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(big, step * limit / np.abs(step), step)
        s[idx] = sa - step
        small = np.abs(step) <= tol * np.maximum(np.abs(sa), 1e-3)
        done[idx[small | ~np.isfinite(s[idx]) | (chi == 0)]] = True
    ok = np.isfinite(s) & alive & done
    if ok.any():
        io = np.nonzero(ok)[0]
        good = sheet_residual(char, s[io], p[io] + char.p_offset, d[io]) <= ZERO_RESIDUAL
        if kn is not None:
            with np.errstate(invalid="ignore"):
                dist = np.abs(s[io][:, None] - kn[io]) / (np.abs(s[io][:, None]) + 1e-9)
            near = np.min(np.where(np.isfinite(dist), dist, np.inf), axis=-1)
            good &= ~(near < 1e-7)
        ok[io[~good]] = False
    s = np.where(ok, s, np.nan + 0j)
    return s.reshape(shape), ok.reshape(shape)


def _track_wavenumbers(beam: Beam, previous: Complex, s: Complex, v: float) -> Complex:
    """The four wavenumbers at ``s``, continued from ``previous`` (roots at a nearby point).

    Newton-polishes the previous roots (cheap, and continuous by construction);
    where that does not give four distinct accurate roots, solves afresh and
    matches the new roots to the previous ones.
    """
    k = beam.polish_wavenumbers(previous, s, v, steps=4)
    lam = beam.wavenumber_scale
    x = k / lam
    P, Q, R = beam._scaled_coefficients(s, v)
    res = np.abs(((x * x + P[:, None]) * x + Q[:, None]) * x + R[:, None])
    size = np.abs(x) ** 4 + np.abs(P[:, None] * x * x) + np.abs(Q[:, None] * x) + np.abs(R[:, None])
    gap = np.min(np.abs(x[:, :, None] - x[:, None, :]) + 10.0 * np.eye(4), axis=(1, 2))
    moved = np.max(np.abs(k - previous), axis=1) / lam
    bad = ~((res <= 1e-12 * size).all(axis=1) & (gap > 1e-3) & (moved < 0.5 * gap))
    if bad.any():
        fresh = beam.wavenumbers(s[bad], v)
        k[bad] = match_roots(fresh, previous[bad])
    return k


def _branch_seeds(char: Characteristic, reach: float) -> Complex:
    """Seeds beside the branch points in ``Im s > 0`` with ``|s| < reach``.

    Zeros near the start of a cut are hard to reach by Newton from far away,
    because the continued function has a square-root branch point there.
    """
    if not isinstance(char.guideway, Beam) or char.v == 0:
        return np.empty(0, dtype=np.complex128)
    bp = char.guideway.branch_points(char.v)
    bp = bp[(bp.imag > 0) & (np.abs(bp) < reach)]
    offsets = np.array([d * np.exp(1j * th) for d in (1.5, 4.0)
                        for th in (0.0, -np.pi / 4, -np.pi / 2, np.pi / 4)])
    return (bp[:, None] + offsets[None, :]).ravel()


def _rigid_seeds(char: Characteristic, Kp: Float, Kd: Float) -> Complex:
    """Roots of ``chi`` with ``G0hat = 0`` (the rigid-guideway cubic), or exact ones (lumped)."""
    den = np.atleast_1d(np.asarray(char.guideway.denominator, dtype=float))
    if len(den) > 1:  # lumped: A and B are polynomials; the roots are exact
        return _polynomial_roots(char, Kp, Kd)
    if not np.any(char.a_poly):  # rigid contact: no vehicle polynomial
        if isinstance(char.guideway, Beam):
            # the mass on the beam's static stiffness: 1 + M s^2 G0hat(0) = 0
            g0 = complex(char.guideway.receptance(0.0, char.v)).real
            w = 1.0 / np.sqrt(char.M * g0)
            return np.tile(np.array([-0.01 * w - 1j * w, -0.01 * w + 1j * w]), (Kp.size, 1))
        return np.empty((Kp.size, 0), dtype=np.complex128)
    p = Kp - char.p_offset
    coeffs = np.zeros((p.size, len(char.a_poly)))
    coeffs[:] = char.a_poly  # M s^3 + M a s^2 (+ 0 s + 0)
    coeffs[:, -2] += char.beta * Kd
    coeffs[:, -1] += char.beta * p
    return _batched_roots(coeffs)


def _batched_roots(coeffs: Float) -> Complex:
    """Roots of many polynomials (rows of ``coeffs``, highest power first), sorted."""
    deg = coeffs.shape[1] - 1
    comp = np.zeros((coeffs.shape[0], deg, deg), dtype=np.complex128)
    comp[:, 0, :] = -coeffs[:, 1:] / coeffs[:, :1]
    if deg > 1:
        comp[:, np.arange(1, deg), np.arange(deg - 1)] = 1.0
    return _sort_modes(np.linalg.eigvals(comp))


def _polynomial_roots(char: Characteristic, Kp: Float, Kd: Float) -> Complex:
    """Exact zeros when ``G0hat`` is rational (lumped guideway): ``chi`` is a polynomial."""
    den = np.atleast_1d(np.asarray(char.guideway.denominator, dtype=float))
    A = np.polymul(den, char.a_poly)
    Bp = char.beta * np.polyadd(den, char.M * np.array([1.0, 0.0, 0.0]))
    p = np.atleast_1d(Kp - char.p_offset)
    d = np.atleast_1d(Kd)
    n = max(len(A), len(Bp) + 1)
    coeffs = np.zeros((p.size, n))
    coeffs[:, n - len(A) :] += A
    coeffs[:, n - len(Bp) - 1 : n - 1] += d[:, None] * Bp
    coeffs[:, n - len(Bp) :] += p[:, None] * Bp
    while coeffs.shape[1] > 1 and not np.any(coeffs[:, 0]):  # degree lower than the padding
        coeffs = coeffs[:, 1:]
    if coeffs.shape[1] < 2:
        return np.empty((p.size, 0), dtype=np.complex128)
    return _batched_roots(coeffs)


def _sort_modes(roots: Complex) -> Complex:
    """Sort the modes of each row by imaginary part (then real part), NaN last."""
    fin = np.isfinite(roots)
    key_im = np.where(fin, np.round(roots.imag, 9), np.inf)
    key_re = np.where(fin, roots.real, np.inf)
    order = np.lexsort((key_re, key_im), axis=-1)
    return np.take_along_axis(roots, order, axis=-1)


def vehicle_eigenvalues(char: Characteristic, Kp: float, Kd: float) -> Complex:
    """The vehicle eigenvalues (1/s) at one gain pair, sorted by imaginary part.

    Zeros of ``chi`` on the physical sheet continued from the rigid-guideway
    seeds (three for the magnet on a beam, five on a lumped guideway, two for a
    contact spring). A zero that could not be located is NaN.
    """
    plane = GainPlane(np.array([float(Kp)]), np.array([float(Kd)]))
    eig, _ = eigenvalues_gain_plane(char, plane)
    m = _rigid_seeds(char, plane.kp, plane.kd).shape[1]  # the vehicle modes: one per seed
    return eig[0, 0, :m]


def _merge_distinct(found: Complex, new: Complex, slots: slice | None = None) -> Complex:
    """Fill NaN slots of ``found`` (rows; only those in ``slots``) with new distinct roots."""
    out = found.copy()
    sl = slots or slice(None)
    for j in range(new.shape[1]):
        cand = new[:, j]
        fin = np.isfinite(cand)
        if not fin.any():
            continue
        with np.errstate(invalid="ignore"):
            dist = np.abs(out - cand[:, None]) / (np.abs(cand[:, None]) + 1e-6)
        dup = np.min(np.where(np.isfinite(dist), dist, np.inf), axis=1) < 1e-7
        free = ~np.isfinite(out[:, sl])
        take = fin & ~dup & free.any(axis=1)
        if not take.any():
            continue
        r = np.nonzero(take)[0]
        cols = np.arange(out.shape[1])[sl][np.argmax(free[r], axis=1)]
        out[r, cols] = cand[r]
    return out


def eigenvalues_gain_plane(
    char: Characteristic,
    plane: GainPlane,
    numerics: NumericsConfig | None = None,
    n_unstable: NDArray[np.int8] | None = None,
    previous: Complex | None = None,
    count: CountResult | None = None,
) -> tuple[Complex, NDArray[np.bool_]]:
    """Eigenvalues at every grid point, shape ``(len(kd), len(kp), n_modes)``, NaN-padded.

    Modes ``0 .. m-1`` are the vehicle eigenvalues (``m = 3`` for the beam and
    the rigid guideway, 5 for the lumped one), sorted by imaginary part: the
    zeros reached from the rigid-guideway seeds, else by continuation from
    grid neighbours.  For the beam, ``EXTRA_SLOTS`` further modes hold other
    zeros of the physical sheet found by continuation from ``previous`` (the
    eigenvalues at the previous speed, same shape) or by the completeness
    search, which runs where ``n_unstable`` reports more zeros in ``Re s > 0``
    than were located.  Also returns the mask of grid points whose located
    right-half-plane zeros agree with ``n_unstable`` (all True without it).
    """
    num = numerics or NumericsConfig()
    KP, KD = np.meshgrid(plane.kp, plane.kd)
    kp_f, kd_f = KP.ravel(), KD.ravel()
    seeds = _rigid_seeds(char, kp_f, kd_f)
    m = seeds.shape[1]
    if not isinstance(char.guideway, Beam):
        roots = seeds  # rigid: the cubic; lumped: the exact polynomial roots
    elif min(plane.kp.size, plane.kd.size) > 4 * COARSE_STEP:
        roots = _coarse_to_fine(char, plane, seeds, num, previous)
    else:
        roots = _newton_modes(char, seeds, kp_f, kd_f, num, previous, plane)
    roots = np.concatenate([_sort_modes(roots[:, :m]), _sort_modes(roots[:, m:])], axis=1)
    eig = roots.reshape(KP.shape + (roots.shape[1],))
    agree = np.ones(KP.shape, dtype=bool)
    if n_unstable is not None:
        eig, agree = _complete_rhp(char, eig, KP, KD, n_unstable, num, count, m)
    return eig, agree


#: stride of the coarse grid on which the robust (expensive) root search runs
COARSE_STEP = 4


def _coarse_indices(n: int) -> NDArray[np.intp]:
    idx = np.arange(0, n, COARSE_STEP)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def _coarse_to_fine(
    char: Characteristic, plane: GainPlane, seeds: Complex, num: NumericsConfig,
    previous: Complex | None,
) -> Complex:
    """Robust search on every ``COARSE_STEP``-th grid line, then Newton on the full grid
    from the nearest coarse node's roots; leftovers fall back to the robust search."""
    nkd, nkp = plane.kd.size, plane.kp.size
    m = seeds.shape[1]
    ci, cj = _coarse_indices(nkp), _coarse_indices(nkd)
    coarse = GainPlane(plane.kp[ci], plane.kd[cj])
    ckp, ckd = np.meshgrid(coarse.kp, coarse.kd)
    cseeds = seeds.reshape(nkd, nkp, m)[np.ix_(cj, ci)].reshape(-1, m)
    cprev = None
    if previous is not None:
        cprev = previous[np.ix_(cj, ci)].reshape(cj.size * ci.size, -1)
    croots = _newton_modes(char, cseeds, ckp.ravel(), ckd.ravel(), num, cprev, coarse)
    total = croots.shape[1]
    croots = croots.reshape(cj.size, ci.size, total)
    # nearest coarse node of every fine index
    near_i = np.abs(np.arange(nkp)[:, None] - ci[None, :]).argmin(axis=1)
    near_j = np.abs(np.arange(nkd)[:, None] - cj[None, :]).argmin(axis=1)
    start = croots[near_j[:, None], near_i[None, :]].reshape(nkd * nkp, total)
    KP, KD = np.meshgrid(plane.kp, plane.kd)
    kp_f, kd_f = KP.ravel(), KD.ravel()
    s, ok = refine_roots(char, start, kp_f[:, None], kd_f[:, None], tol=num.newton_tol,
                         maxiter=num.newton_maxiter)
    s = np.where(ok, s, np.nan)
    found = np.full_like(start, np.nan)
    found = _merge_distinct(found, s[:, :m], slice(0, m))
    found = _merge_distinct(found, s[:, m:], slice(m, total))
    found = _merge_distinct(found, s[:, m:], slice(0, m))
    # fine points short of a vehicle mode that their coarse node has: robust search there
    short = np.isfinite(start[:, :m]).sum(axis=1) > np.isfinite(found[:, :m]).sum(axis=1)
    rows = np.nonzero(short)[0]
    if rows.size:
        sub = GainPlane(kp_f[rows], np.zeros(0))  # no grid structure: no neighbour step
        again = _newton_modes(char, seeds[rows], kp_f[rows], kd_f[rows], num, found[rows], sub)
        found[rows] = _merge_distinct(found[rows], again[:, :m], slice(0, m))
    return found


def _newton_modes(
    char: Characteristic, seeds: Complex, kp: Float, kd: Float, num: NumericsConfig,
    previous: Complex | None, plane: GainPlane,
) -> Complex:
    npt, m = seeds.shape
    total = m + EXTRA_SLOTS
    P = np.repeat(kp[:, None], m, axis=1)
    D = np.repeat(kd[:, None], m, axis=1)
    found = np.full((npt, total), np.nan + 0j)
    vehicle = slice(0, m)

    def newton(rows: NDArray[np.intp], s0: Complex, maxiter: int) -> Complex:
        k = s0.shape[1]
        known = np.repeat(found[rows][:, None, :], k, axis=1)
        s, ok = refine_roots(char, s0, kp[rows, None] * np.ones(k), kd[rows, None] * np.ones(k),
                             tol=num.newton_tol, maxiter=maxiter, known=known)
        return np.where(ok, s, np.nan)

    s, ok = refine_roots(char, seeds, P, D, tol=num.newton_tol, maxiter=num.newton_maxiter)
    found = _merge_distinct(found, np.where(ok, s, np.nan), vehicle)
    if previous is not None:
        prev = np.asarray(previous).reshape(npt, -1)
        rows = np.nonzero(np.isfinite(prev).any(axis=1))[0]
        if rows.size:
            new = newton(rows, prev[rows], num.newton_maxiter)
            sub = _merge_distinct(found[rows], new, vehicle)
            found[rows] = _merge_distinct(sub, new, slice(m, total))
    # continuation in the gain plane: seed missing vehicle modes from grid neighbours
    nkd, nkp = plane.kd.size, plane.kp.size
    for _ in range(3 if nkd * nkp == npt else 0):
        missing = ~np.isfinite(found[:, vehicle]).all(axis=1)
        if not missing.any():
            break
        grid = found[:, vehicle].reshape(nkd, nkp, m)
        before = np.isfinite(found).sum()
        for axis, shift in ((0, 1), (0, -1), (1, 1), (1, -1)):
            nb = np.roll(grid, shift, axis=axis)
            edge = [slice(None)] * 3
            edge[axis] = 0 if shift == 1 else -1  # type: ignore[call-overload]
            nb[tuple(edge)] = np.nan
            rows = np.nonzero(~np.isfinite(found[:, vehicle]).all(axis=1))[0]
            cand = nb.reshape(npt, m)[rows]
            keep = np.isfinite(cand).any(axis=1)
            rows, cand = rows[keep], cand[keep]
            if rows.size:
                found[rows] = _merge_distinct(found[rows], newton(rows, cand, 30), vehicle)
        if np.isfinite(found).sum() == before:
            break
    # last resort for points still short of vehicle modes: seeds beside the branch
    # points, then propagate whatever is found through the plane again
    reach = 4.0 * float(np.nanmax(np.abs(seeds))) + 10.0
    for seed in _branch_seeds(char, reach):
        rows = np.nonzero(~np.isfinite(found[:, vehicle]).all(axis=1))[0]
        if rows.size == 0:
            break
        s0 = np.full((rows.size, 1), seed)
        got = newton(rows, s0, 30)
        conj = np.where(np.abs(got.imag) > 0, np.conj(got), np.nan)
        found[rows] = _merge_distinct(found[rows], np.concatenate([got, conj], axis=1), vehicle)
    return found


def _complete_rhp(
    char: Characteristic, eig: Complex, KP: Float, KD: Float, n_unstable: NDArray[np.int8],
    num: NumericsConfig, count: CountResult | None, m: int,
) -> tuple[Complex, NDArray[np.bool_]]:
    """Locate right-half-plane zeros that the count reports but continuation missed.

    Deflated Newton from seeds just right of the axis at the crossing
    frequencies of the D-decomposition and from a spread in ``Re s > 0``.
    """

    def rhp(e: Complex) -> NDArray[np.intp]:
        return np.sum(np.isfinite(e) & (e.real > 0), axis=-1)

    target = n_unstable.astype(int)
    missing = (target > rhp(eig)) & (target >= 0)
    if missing.any():
        need = int(np.max(target[missing] - rhp(eig)[missing]))
        free = np.sum(~np.isfinite(eig[..., m:]), axis=-1)
        grow = max(0, need - int(free[missing].min()))
        if grow:
            pad = np.full(eig.shape[:-1] + (grow,), np.nan + 0j)
            eig = np.concatenate([eig, pad], axis=-1)
        jj, ii = np.nonzero(missing)
        freqs = np.geomspace(1.0, 3e3, 12)
        if count is not None and count.crossing_omega.size:
            freqs = np.unique(np.concatenate([freqs, np.round(count.crossing_omega, 6)]))
        seeds = np.concatenate([sig + 1j * freqs for sig in (0.05, 1.0, 10.0)]
                               + [np.array([0.5, 5.0, 50.0])])
        for seed in seeds:
            still = rhp(eig[jj, ii]) < target[jj, ii]
            if not still.any():
                break
            rj, ri = jj[still], ii[still]
            known = eig[rj, ri]
            known = np.concatenate([known, np.conj(known)], axis=-1)
            s, ok = refine_roots(char, np.full(rj.shape, seed), KP[rj, ri], KD[rj, ri],
                                 tol=num.newton_tol, maxiter=num.newton_maxiter, known=known)
            ok &= s.real > 0
            if not ok.any():
                continue
            rows = eig[rj[ok], ri[ok]]
            new = s[ok][:, None]
            pair = np.where(np.abs(new.imag) > 1e-9 * np.abs(new), np.conj(new), np.nan)
            rows = _merge_distinct(rows, new, slice(m, None))
            rows = _merge_distinct(rows, pair, slice(m, None))
            eig[rj[ok], ri[ok]] = rows
    located = rhp(eig)
    return eig, (target < 0) | (located == target)
