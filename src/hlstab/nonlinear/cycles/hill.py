"""Floquet multipliers by Hill's method with the exact receptance (docs/model.md section 13).

The linearisation about a ``T``-periodic orbit (``omega = 2 pi / T``) has
solutions ``e^{lambda t} p(t)`` with ``p`` periodic; with the harmonics
``k = -N..N`` of the gap and ``q = I / Delta`` perturbations and
``s_k = lambda + i k omega``, the truncated Hill matrix is

    [ diag(M s_k^2)                          diag(H(s_k)) Conv(f_q)                          ]
    [ Conv(on) diag(-(Kp + Kd s_j)) + R Conv(on q)   Conv(on) diag(2C s_j) + R Conv(on Delta)
                                                      + s_q Conv(1 - on)                      ]

with ``H = 1 + M s^2 G0hat(s)`` (the mechanical rows multiplied by the guideway's
``denominator``, which clears the poles of a lumped guideway's ``G0hat``, so that the
determinant is analytic in the contour and its winding counts zeros only),
``f_q = dF/dq = 2 C max(q, 0)``, ``Conv(c)_{kj} = c_{k-j}`` (Fourier coefficients of
a periodic coefficient), ``on`` the grid points where the coil equation holds (the complementarity of
`hlstab.nonlinear.cycles.harmonic`: elsewhere the current is held at 0 and its
perturbation is 0). At zero amplitude it is block diagonal with the blocks
``D(s_k)`` of docs/model.md section 11 (``det = -2C chi``).

Floquet exponents are the zeros of ``det Hill(lambda)`` in the strip
``-omega/2 + delta < Im lambda <= omega/2 + delta`` (``delta = 0.0173 omega``
keeps exactly one representative of a multiplier ``-1`` off the edges), and the
multipliers ``exp(lambda T)``. They are **counted** by the argument principle
on the rectangle ``sigma_left <= Re lambda <= sigma_right`` of that strip (the
phase of the determinant followed along the contour with adaptive refinement
until every step turns by less than 0.5 rad), **located** by Newton on
``d log det / d lambda = tr(Hill^{-1} Hill')`` from a lattice of seeds over the
rectangle and from given seeds (the previous orbit's exponents on a branch),
all at once; the number of distinct zeros located must equal the winding
number, or the result says it is not certified (``Floquet.certified``).

``sigma_right = omega`` (multipliers up to ``e^{2 pi}``) and ``sigma_left``
half-way to the guideway's cut (``Re s = -c_d/(2 rho)`` for the beam: the
determinant is analytic in the rectangle) or ``-2/T``, whichever is nearer:
multipliers of smaller modulus than ``exp(sigma_left T)`` are not reported.
The trivial exponent (the phase shift) is the located one nearest 0; its
distance from 0 measures the truncation error.
Only the PD magnet's smooth part is exact: on a clipping orbit the switching
instants' saltation is not in this linearisation (shooting has it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ...model.guideway import Guideway
from ...model.suspension import MagnetSuspension

__all__ = ["Floquet", "HillCoefficients", "floquet", "hill_matrix"]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

STRIP_OFFSET = 0.0173


@dataclass(frozen=True)
class HillCoefficients:
    """The orbit's periodic coefficients on a uniform grid of the phase (SI)."""

    suspension: MagnetSuspension
    guideway: Guideway
    v: float
    kp: float
    kd: float
    omega: float
    N: int
    f_q: Float  # dF/dq
    on: Float  # 1 where the coil equation holds, 0 where the current is held at 0
    q: Float
    d: Float


def _conv(c: Float, N: int) -> Complex:
    """``Conv(c)_{kj} = c_{k-j}``, ``k, j = -N..N``, from grid values ``c``."""
    n = c.size
    ch = np.fft.fft(c) / n
    k = np.arange(-N, N + 1)
    diff = k[:, None] - k[None, :]
    return ch[diff % n]


@dataclass
class _Assembled:
    a_dd: Complex
    c_fq: Complex
    c_on: Complex
    e_dd: Complex
    e_dq: Complex
    k: Float
    scale: Float


def _assemble(c: HillCoefficients) -> _Assembled:
    sus = c.suspension
    N = c.N
    k = np.arange(-N, N + 1).astype(float)
    c_on = _conv(c.on, N)
    e_dd = sus.R * _conv(c.on * c.q, N)
    e_dq = sus.R * _conv(c.on * c.d, N) + sus.R * sus.gap * _conv(1.0 - c.on, N)
    den0 = np.abs(np.polyval(np.asarray(c.guideway.denominator, dtype=float), 1j * k * c.omega))
    scale = 1.0 / (sus.M * c.omega**2 * (1.0 + k * k) * np.maximum(den0, 1e-300))
    return _Assembled(a_dd=np.zeros(0, dtype=complex), c_fq=_conv(c.f_q, N), c_on=c_on,
                      e_dd=e_dd, e_dq=e_dq, k=k, scale=scale)


def hill_matrix(c: HillCoefficients, lam: Complex, derivative: bool = False,
                assembled: _Assembled | None = None) -> tuple[Complex, Complex | None]:
    """The Hill matrices at exponents ``lam`` (shape ``(L,)``): ``(L, 2m, 2m)``, ``m = 2N+1``,
    and with ``derivative`` their ``d/dlambda``."""
    sus = c.suspension
    a = assembled or _assemble(c)
    m = a.k.size
    lam = np.atleast_1d(np.asarray(lam, dtype=np.complex128))
    s = lam[:, None] + 1j * a.k[None, :] * c.omega  # (L, m)
    if derivative:
        g, dg = c.guideway.receptance_and_derivative(s, c.v)
    else:
        g, dg = c.guideway.receptance(s, c.v), None
    M = sus.M
    den_c = np.asarray(c.guideway.denominator, dtype=float)
    den = np.polyval(den_c, s)  # clears the poles of G0hat (lumped guideway)
    H = den + M * s * s * g * den
    sc = a.scale
    out = np.zeros((lam.size, 2 * m, 2 * m), dtype=np.complex128)
    idx = np.arange(m)
    out[:, idx, idx] = M * s * s * den * sc
    out[:, :m, m:] = (H * sc)[:, :, None] * a.c_fq[None]
    out[:, m:, :m] = a.c_on[None] * (-(c.kp + c.kd * s))[:, None, :] + a.e_dd[None]
    out[:, m:, m:] = a.c_on[None] * (2 * sus.C * s)[:, None, :] + a.e_dq[None]
    if not derivative:
        return out, None
    assert dg is not None
    dden = np.polyval(np.polyder(den_c), s) if den_c.size > 1 else np.zeros_like(s)
    dH = dden * (1.0 + M * s * s * g) + den * (2 * M * s * g + M * s * s * dg)
    d = np.zeros_like(out)
    d[:, idx, idx] = (2 * M * s * den + M * s * s * dden) * sc
    d[:, :m, m:] = (dH * sc)[:, :, None] * a.c_fq[None]
    d[:, m:, :m] = -c.kd * a.c_on[None]
    d[:, m:, m:] = 2 * sus.C * a.c_on[None]
    return out, d


def _logdet(c: HillCoefficients, lam: Complex, a: _Assembled) -> Complex:
    mat, _ = hill_matrix(c, lam, assembled=a)
    sign, logabs = np.linalg.slogdet(mat)
    return np.log(sign) + logabs


@dataclass(frozen=True)
class Floquet:
    """Floquet exponents (1/s) and multipliers of one orbit, by decreasing modulus."""

    exponents: Complex
    multipliers: Complex
    trivial: int
    winding: int  # zeros of the Hill determinant inside the contour
    certified: bool  # located count == winding, contour resolved
    sigma_left: float
    sigma_right: float

    @property
    def trivial_error(self) -> float:
        """``|lambda_trivial|`` (1/s): the truncation error on the phase-shift exponent."""
        if self.trivial < 0:
            return float("inf")
        return float(abs(self.exponents[self.trivial]))


def _left_edge(c: HillCoefficients) -> float:
    T = 2 * np.pi / c.omega
    left = -2.0 / T
    if c.guideway.has_cuts and hasattr(c.guideway, "cut"):
        kappa = np.geomspace(1e-6, 1e2, 400) * 1.0
        re_cut = float(np.max(np.real(c.guideway.cut(kappa, c.v))))
        if re_cut < 0:
            left = max(left, 0.5 * re_cut)
    return left


def _contour(c: HillCoefficients, a: _Assembled, sl: float, sr: float,
             levels: int = 14) -> tuple[Complex, Complex, bool]:
    """Closed rectangle samples and the unwrapped ``log det`` along them."""
    w = c.omega
    lo, hi = -0.5 * w + STRIP_OFFSET * w, 0.5 * w + STRIP_OFFSET * w
    corners = np.array([sl + 1j * lo, sr + 1j * lo, sr + 1j * hi, sl + 1j * hi, sl + 1j * lo])
    t = np.linspace(0, 1, 33)[:-1]
    pts = np.concatenate([corners[i] + (corners[i + 1] - corners[i]) * t for i in range(4)]
                         + [corners[:1]])
    vals = _logdet(c, pts, a)
    ok = False
    for _ in range(levels):
        dphi = np.angle(np.exp(1j * np.diff(vals.imag)))
        bad = np.nonzero(np.abs(dphi) > 0.5)[0]
        if bad.size == 0:
            ok = True
            break
        mid = 0.5 * (pts[bad] + pts[bad + 1])
        mv = _logdet(c, mid, a)
        pts = np.insert(pts, bad + 1, mid)
        vals = np.insert(vals, bad + 1, mv)
    dphi = np.angle(np.exp(1j * np.diff(vals.imag)))
    unwrapped = vals.real + 1j * (vals.imag[0] + np.concatenate([[0.0], np.cumsum(dphi)]))
    return pts, unwrapped, ok


def _polish(c: HillCoefficients, lam: Complex, a: _Assembled,
            tol_step: tuple[float, float]) -> tuple[Complex, NDArray[np.bool_]]:
    """Newton on ``log det`` from every seed at once (step ``<= max_step``, done below
    ``tol``); ``converged`` per seed."""
    tol, max_step = tol_step
    iterations = 40
    lam = np.array(lam, dtype=np.complex128)
    done = np.zeros(lam.shape, dtype=bool)
    for _ in range(iterations):
        act = np.nonzero(~done)[0]
        if act.size == 0:
            break
        mat, dmat = hill_matrix(c, lam[act], derivative=True, assembled=a)
        assert dmat is not None
        with np.errstate(all="ignore"):
            try:
                ratio = np.trace(np.linalg.solve(mat, dmat), axis1=1, axis2=2)
            except np.linalg.LinAlgError:
                ratio = np.full(act.size, np.inf, dtype=complex)
            step = np.where(np.isfinite(ratio) & (ratio != 0), 1.0 / ratio, 0.0)
        big = np.abs(step) > max_step
        step[big] *= max_step / np.abs(step[big])
        lam[act] -= step
        done[act[np.abs(step) < tol]] = True
        done[act[~np.isfinite(lam[act])]] = True
    return lam, done & np.isfinite(lam)


def floquet(c: HillCoefficients, sigma_left: float | None = None,
            sigma_right: float | None = None, seeds: Complex | None = None) -> Floquet:
    """Count, locate and polish the Floquet exponents in the contour (module docstring).

    ``seeds``: extra starting guesses (for example the previous orbit's exponents on a
    branch) besides a lattice over the rectangle.
    """
    a = _assemble(c)
    w = c.omega
    T = 2 * np.pi / w
    sl = _left_edge(c) if sigma_left is None else float(sigma_left)
    sr = w if sigma_right is None else float(sigma_right)
    pts, logf, ok = _contour(c, a, sl, sr)
    if not ok:  # a zero sits on the contour: move the vertical edges a little
        sl, sr = sl * 0.93, sr * 1.07
        pts, logf, ok = _contour(c, a, sl, sr)
    total = (logf[-1] - logf[0]).imag / (2 * np.pi)
    winding = int(round(total))
    ok = ok and abs(total - winding) < 1e-3
    lo, hi = -0.5 * w + STRIP_OFFSET * w, 0.5 * w + STRIP_OFFSET * w
    extra = np.zeros(0) if seeds is None else np.asarray(seeds, dtype=complex).ravel()
    extra = extra.real + 1j * (lo + np.mod(extra.imag - lo, w))  # into the strip
    roots: list[complex] = []
    near0 = np.array([0.0, 0.01 * w, -0.01 * w], dtype=np.complex128)
    first: Complex = extra.astype(np.complex128) if extra.size else near0
    stages: list[Complex] = [first, near0,
              (np.linspace(sl, sr, 8)[:, None] + 1j * np.linspace(lo, hi, 6)[None, :]).ravel()]
    for start in stages:
        if start.size == 0:
            continue
        lam, conv = _polish(c, start, a, (1e-12 * w, 0.25 * (sr - sl)))
        lam = lam[conv]
        lam = lam[(lam.real >= sl) & (lam.real <= sr) & (lam.imag > lo) & (lam.imag <= hi)]
        for z in lam:
            if all(abs(z - r) > 1e-7 * w for r in roots):
                roots.append(complex(z))
        if len(roots) >= winding:
            break
    ex = np.array(roots, dtype=np.complex128)
    certified = bool(ok and ex.size == winding)
    mult = np.exp(ex * T)
    order = np.argsort(-np.abs(mult), kind="stable")
    ex, mult = ex[order], mult[order]
    trivial = int(np.argmin(np.abs(ex))) if ex.size else -1
    return Floquet(exponents=ex, multipliers=mult, trivial=trivial, winding=winding,
                   certified=certified, sigma_left=sl, sigma_right=sr)
