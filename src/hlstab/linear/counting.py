"""Certified stability verdicts by counting (docs/model.md section 7).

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
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..model.characteristic import Characteristic
from .numerics import Numerics, illinois_log

__all__ = [
    "MARGINAL",
    "AxisSampling",
    "CountResult",
    "GainPlane",
    "count_direct",
    "count_gain_plane",
    "sample_axis",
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
    char: Characteristic, plane: GainPlane, numerics: Numerics | None = None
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
    num = numerics or Numerics()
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
        flag = _refine_flags(omega, B, (kp, kd), window, num)
        # extrema of Kd_b near the chart are located by a few parabolic passes
        extrema: Float | list[float] = (
            _extremum_candidates(omega, kd, window) if level < 12 else []
        )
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


#: the chart window of the sampling: ``(kp_lo, kp_hi, hp, kd_lo, kd_hi, hd, margin)``
Window = tuple[float, float, float, float, float, float, float]


def _refine_flags(
    omega: Float, B: Complex, curve: tuple[Float, Float], window: Window, num: Numerics,
) -> NDArray[np.bool_]:
    """Segments to bisect: phase step of ``B`` too large, curve ``(Kp_b, Kd_b)`` step too
    large in the chart."""
    kp, kd = curve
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


def _extremum_candidates(omega: Float, kd: Float, window: Window) -> Float:
    """Parabolic estimates of interior extrema of ``Kd_b`` near the chart not yet sampled."""
    _, _, _, kd_lo, kd_hi, hd, margin = window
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
    char: Characteristic, levels: Float, bracket: tuple[Float, Float],
    values: tuple[Float, Float],
) -> Float:
    """Solve ``Kd_b(omega) = level`` in each bracket ``(lo, hi)``, where ``Kd_b - level``
    takes the ``values`` ``(g_lo, g_hi)`` (Illinois, in log omega: `illinois_log`)."""
    def g(w: Float, which: NDArray[np.intp]) -> Float:
        return _evaluate_axis(char, w)[3] - levels[which]

    return illinois_log(g, bracket, values)


def _row_crossings(
    char: Characteristic, levels: Float, smp: AxisSampling, above: NDArray[np.bool_],
) -> tuple[NDArray[np.intp], NDArray[np.intp], Float, Float]:
    """The crossings of the grid rows ``Kd = levels`` by the D-decomposition curve: row and
    sample segment of each, refined frequency and ``Kp_b`` there."""
    omega, kdb = smp.omega, smp.kd
    rows, segs = np.nonzero(above[:, :-1] != above[:, 1:])
    if not rows.size:
        return rows, segs, np.empty(0), np.empty(0)
    w_star = _refine_crossings(
        char, levels[rows], (omega[segs], omega[segs + 1]),
        (kdb[segs] - levels[rows], kdb[segs + 1] - levels[rows]),
    )
    _, _, kp_star, _ = _evaluate_axis(char, w_star)
    return rows, segs, w_star, kp_star


def count_gain_plane(
    char: Characteristic,
    plane: GainPlane,
    numerics: Numerics | None = None,
    sampling: AxisSampling | None = None,
) -> CountResult:
    """Certified number of zeros of ``chi`` in ``Re s > 0`` at every grid point.

    See the module docstring for the method.  ``n_unstable[j, i]`` belongs to
    ``(kp[i], kd[j])``.
    """
    num = numerics or Numerics()
    smp = sampling or sample_axis(char, plane, num)
    kp = plane.kp[None, :]
    levels = plane.kd
    omega, kdb = smp.omega, smp.kd

    above = levels[:, None] > kdb[None, :]  # sign of Im q = omega (Kd - Kd_b)
    rows, segs, w_star, kp_star = _row_crossings(char, levels, smp, above)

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
