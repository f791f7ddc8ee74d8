"""Hopf points along a physical parameter line at fixed gains and speed ratio
(docs/model.md sections 7, 11 and 13).

The model is given as ``magnet_at(p)``: the PD magnet on its guideway at the value ``p``
of one physical parameter (``R``, ``M``, ``gap``, ``EI``, ``k_d`` ...; the speed there, for
example a fixed ``v / c_cr`` of the model at ``p``). On a grid of ``p`` over the range,

1. at each grid value the certified number of unstable roots at the gains ``(kp, kd)``
   (`hlstab.linear.counting.count_gain_plane` on the one-point plane, the count the
   sweep uses) and the frequencies ``omega_j`` where the D-decomposition curve crosses
   the row ``Kd = kd``, with ``g_j = Kp_b(omega_j) - kp`` there (`level_crossings`);
2. a crossing whose ``g`` changes sign between neighbouring grid values (matched as the
   mutually nearest in ``log omega``, within 0.2; not through a pole of ``Kp_b``) brackets
   a Hopf point, solved from ``chi(i omega; p) = 0`` (``Kp_b = kp``, ``Kd_b = kd``: two
   real equations) in ``(log p, log omega)`` to a relative residual below 1e-12 and
   checked to lie in its bracket (else a note);
3. at each point ``p0``: ``ell`` and the criticality of section 11 by
   `hlstab.linear.hopf.hopf_points` on the model at ``p0``, and ``dmu/dp`` as the central
   difference of the real part of the crossing eigenvalue, which Newton's method on
   ``chi(s)`` finds next to ``i omega0`` in the models rebuilt at ``p0 (1 +- h)``; hence
   the normal form's slope ``dp/d(A^2) = -ell / (dmu/dp)``;
4. the count changes are then explained: between neighbouring grid values the count
   must change by ``2 sign(dmu/dp)`` per Hopf point in between, plus one for each
   real root through 0 (``Kp_min(p)`` passing ``kp``: not a Hopf point, reported).
   Anything else (an unsettled count, a change the points do not explain, a bracket
   that does not solve) is a note of the result, never dropped.

A pair that crosses the axis and goes back between two grid values changes neither
the count nor the sign of ``g``: the grid (steps of at most 2 %) must resolve the
parameter's effect, as the speed grid of `hlstab.linear.hopf.speed_crossings` must.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np
from numpy.typing import NDArray

from ..model.characteristic import Characteristic
from .counting import MARGINAL, GainPlane, count_gain_plane
from .hopf import UNDETERMINED, HopfPoints, MagnetOnGuideway, hopf_points, level_crossings

__all__ = ["MAX_SCAN", "MIN_SCAN", "ParameterHopfPoints", "crossing_eigenvalue", "explain_counts",
           "hopf_along_parameter", "level_crossings", "scan_grid"]

Float = NDArray[np.float64]
MagnetAt = Callable[[float], MagnetOnGuideway]

#: grid values of the scan at least / at most; steps of at most 2 % in between
MIN_SCAN, MAX_SCAN, SCAN_RATIO = 33, 2001, 1.02
#: relative step of the central difference ``dmu/dp``
DP_STEP = 1e-5
#: a crossing moves by less than this in ``log omega`` between neighbouring grid values
MATCH_LOG_OMEGA = 0.2
#: a sign change of ``g = Kp_b - kp`` with ``|g|`` above this many gain scales on both sides
#: is a pole of ``Kp_b`` (through infinity), not a Hopf point
POLE = 1e3
#: the crossing solve's residual (relative to the gains) to accept it
SOLVE_TOL = 1e-12
_OMEGA = np.geomspace(1e-3, 1e7, 3001)


@dataclass(frozen=True)
class ParameterHopfPoints:
    """The Hopf points of the gains ``(kp, kd)`` along a parameter (module docstring).

    ``p`` (n,) the parameter values, ``points`` their coefficients (`HopfPoints` of the
    model at each ``p``: ``omega``, ``ell``, ``criticality``; ``kp``, ``kd`` the fixed
    gains, ``v`` the speed there), ``dmu_dp`` (1/s per unit of ``p``); the scan: ``grid``
    and ``counts`` (certified unstable roots at the gains, ``-1`` not settled);
    ``notes``: what the counts say that the points do not explain (one line each)."""

    p: Float
    points: HopfPoints
    dmu_dp: Float
    grid: Float
    counts: NDArray[np.int64]
    notes: tuple[str, ...] = field(default=())

    def __len__(self) -> int:
        return int(self.p.size)

    @property
    def slope(self) -> Float:
        """``dp/d(A^2) = -ell / (dmu/dp)`` (units of ``p`` per m^2; NaN where the criticality
        is undetermined or there is no transversality)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -self.points.ell / self.dmu_dp
        ok = (self.points.criticality != UNDETERMINED) & np.isfinite(s) & (self.dmu_dp != 0)
        return np.where(ok, s, np.nan)


def scan_grid(lo: float, hi: float) -> Float:
    """The scan's values over ``[lo, hi]``: log-spaced for a positive range (steps of at
    most 2 %, ``MIN_SCAN`` to ``MAX_SCAN`` values), else uniform (``MIN_SCAN``)."""
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ValueError(f"range: need lo < hi, got [{lo:g}, {hi:g}]")
    if lo <= 0:
        return np.linspace(lo, hi, MIN_SCAN)
    n = int(np.clip(np.ceil(np.log(hi / lo) / np.log(SCAN_RATIO)) + 1, MIN_SCAN, MAX_SCAN))
    return np.geomspace(lo, hi, n)


def crossing_eigenvalue(char: Characteristic, kp: float, kd: float, s0: complex,
                        iterations: int = 30) -> complex:
    """The root of ``chi(s)`` at the gains next to ``s0`` (Newton's method; NaN if it does
    not converge to a relative step of 1e-13)."""
    s = complex(s0)
    p = kp - char.p_offset
    for _ in range(iterations):
        A, dA, B, dB = char.parts_and_derivatives(np.array([s]))
        chi = A[0] + (p + kd * s) * B[0]
        dchi = dA[0] + kd * B[0] + (p + kd * s) * dB[0]
        step = chi / dchi
        s -= step
        if abs(step) <= 1e-13 * abs(s):
            return s
    return complex(np.nan, np.nan)


def _counts(magnets: list[MagnetOnGuideway], kp: float, kd: float) -> NDArray[np.int64]:
    plane = GainPlane(np.array([float(kp)]), np.array([float(kd)]))
    return np.array([int(count_gain_plane(m.characteristic(), plane).n_unstable[0, 0])
                     for m in magnets], dtype=np.int64)


def _solve(magnet_at: MagnetAt, gains: tuple[float, float], guess: tuple[float, float],
           bracket: tuple[float, float], log_p: bool) -> tuple[float, float] | None:
    """``(p, omega)`` with ``Kp_b = kp``, ``Kd_b = kd`` near ``guess = (p, omega)``; None
    unless the residual is below ``SOLVE_TOL`` and ``p`` in the bracket (the sign change of
    ``g`` is there: a root outside it is another crossing)."""
    from scipy.optimize import root as solve

    kp, kd = gains
    m0 = magnet_at(guess[0])
    sus = m0.suspension
    scale = (max(abs(kp), abs(sus.Kp_min)), max(abs(kd), abs(sus.Kp_min) / sus.a))

    def p_of(x: float) -> float:
        return float(np.exp(x)) if log_p else float(x)

    def residual(x: Float) -> Float:
        kpb, kdb = magnet_at(p_of(x[0])).characteristic().boundary(np.exp(x[1:2]))
        return np.array([(kpb[0] - kp) / scale[0], (kdb[0] - kd) / scale[1]])

    x0 = np.array([np.log(guess[0]) if log_p else guess[0], np.log(guess[1])])
    sol = solve(residual, x0, method="hybr", tol=1e-15)
    p, lo, hi = p_of(sol.x[0]), *bracket
    slack = 1e-9 * max(abs(lo), abs(hi))
    if not (np.all(np.isfinite(sol.x)) and np.all(np.abs(residual(sol.x)) < SOLVE_TOL)
            and lo - slack <= p <= hi + slack):
        return None
    return p, float(np.exp(sol.x[1]))


def _dmu_dp(magnet_at: MagnetAt, kp: float, kd: float, p0: float, omega0: float) -> float:
    """The central difference of ``Re lambda`` of the crossing root in ``p`` (module docstring)."""
    h = DP_STEP * max(abs(p0), 1e-300)
    lam = [crossing_eigenvalue(magnet_at(p0 + sgn * h).characteristic(), kp, kd, 1j * omega0)
           for sgn in (1.0, -1.0)]
    return float((lam[0].real - lam[1].real) / (2 * h))


def _brackets(grid: Float, crossings: list[tuple[Float, Float]],
              scale: float) -> list[tuple[int, float, float]]:
    """``(k, p guess, omega guess)`` for each sign change of ``g`` between grid ``k-1``, ``k``
    of one crossing: matched as mutually nearest in ``log omega``, within ``MATCH_LOG_OMEGA``
    (a pair of crossings that vanishes where ``Kd_b``'s extremum passes ``kd`` matches
    nothing), and not through infinity (``|g| > POLE * scale`` on both sides: the curve's
    ``Kp_b`` has a pole there, where ``B(i omega) = 0``). A genuine crossing missed so
    leaves its count change unexplained: a note."""
    out = []
    for k in range(1, grid.size):
        (w0, g0), (w1, g1) = crossings[k - 1], crossings[k]
        if not (w0.size and w1.size):
            continue
        for n, (wo, go) in enumerate(zip(w0, g0, strict=True)):
            i = int(np.argmin(np.abs(np.log(w1 / wo))))
            mutual = int(np.argmin(np.abs(np.log(w0 / w1[i])))) == n
            if (not mutual or abs(np.log(w1[i] / wo)) > MATCH_LOG_OMEGA
                    or np.sign(g1[i]) == np.sign(go) or min(abs(go), abs(g1[i])) > POLE * scale):
                continue
            t = go / (go - g1[i])
            out.append((k, float(grid[k - 1] + t * (grid[k] - grid[k - 1])),
                        float(np.exp(np.log(wo) + t * np.log(w1[i] / wo)))))
    return out


def hopf_along_parameter(magnet_at: MagnetAt, kp: float, kd: float, lo: float,  # noqa: PLR0913
                         hi: float, *, name: str = "p", unit: str = "") -> ParameterHopfPoints:
    """Every Hopf point (``omega > 0``) of the gains ``(kp, kd)`` (V/m, V s/m) along the
    parameter of ``magnet_at`` over ``[lo, hi]`` (module docstring). ``name`` and ``unit``
    word the notes."""
    grid = scan_grid(lo, hi)
    log_p = bool(grid[0] > 0)
    magnets = [magnet_at(float(p)) for p in grid]  # one model per grid value
    crossings = [level_crossings(m.characteristic(), kp, kd, _OMEGA) for m in magnets]
    counts = _counts(magnets, kp, kd)
    notes: list[str] = []

    def at(p: float) -> str:
        return f"{name} = {p:.6g}{' ' + unit if unit else ''}"

    found: list[tuple[int, float, float]] = []
    scale = max(abs(kp), max(abs(m.suspension.Kp_min) for m in magnets))
    for k, pg, wg in _brackets(grid, crossings, scale):
        sol = _solve(magnet_at, (kp, kd), (pg, wg), (float(grid[k - 1]), float(grid[k])), log_p)
        if sol is None:
            notes.append(f"a Hopf crossing between {at(grid[k - 1])} and {at(grid[k])} "
                         f"(omega ~ {wg:.4g} rad/s) did not solve to the tolerance")
        elif not any(abs(sol[0] - q) <= 1e-9 * abs(q) and abs(sol[1] - w) <= 1e-9 * w
                     for _, q, w in found):
            found.append((k, *sol))
    found.sort(key=lambda x: x[1])
    parts, dmu = [], []
    for _, p0, w0 in found:
        parts.append(hopf_points(magnet_at(p0), kp, kd, w0))
        dmu.append(_dmu_dp(magnet_at, kp, kd, p0, w0))
    points = HopfPoints.concatenate(parts)
    if parts:  # pin the fixed gains (the solve is exact on the curve)
        points = HopfPoints(**{**{f.name: getattr(points, f.name) for f in fields(points)},
                               "kp": np.full(len(parts), float(kp)),
                               "kd": np.full(len(parts), float(kd))})
    p = np.array([x[1] for x in found], dtype=float)
    dmu_dp = np.array(dmu, dtype=float)
    kp_min = [m.characteristic().p_offset for m in magnets]
    notes += explain_counts(grid, counts, p, dmu_dp, kp_min, kp, at)
    return ParameterHopfPoints(p=p, points=points, dmu_dp=dmu_dp, grid=grid, counts=counts,
                               notes=tuple(notes))


def explain_counts(grid: Float, counts: NDArray[np.int64], p: Float, dmu_dp: Float,  # noqa: PLR0913
                   kp_min: list[float], kp: float, at: Callable[[float], str]) -> list[str]:
    """The notes on the count changes along ``grid`` (``counts``, ``-1`` unsettled) that the
    Hopf points ``p`` (their ``dmu_dp``) and the real roots through 0 (``Kp_min`` at the grid
    values passing ``kp``) do not explain; ``at(p)`` words a parameter value."""
    notes = []
    bad = np.nonzero(counts == MARGINAL)[0]
    if bad.size:
        notes.append(f"the unstable count is not settled at {bad.size} scan value(s), first at "
                     f"{at(grid[bad[0]])}: the gains lie on a stability boundary there")
    for k in range(1, grid.size):
        inside = (p > grid[k - 1]) & (p <= grid[k])
        expect = int(np.sum(2 * np.sign(dmu_dp[inside])))
        real = np.sign(kp - kp_min[k - 1]) != np.sign(kp - kp_min[k])
        if real:
            expect += 1 if kp < kp_min[k] else -1
            notes.append(f"a real root crosses 0 between {at(grid[k - 1])} and {at(grid[k])} "
                         f"(Kp_min passes Kp): not a Hopf point")
        c0, c1 = counts[k - 1], counts[k]
        if c0 == MARGINAL or c1 == MARGINAL or c1 - c0 == expect:
            continue
        notes.append(f"the unstable count goes from {c0} to {c1} between {at(grid[k - 1])} and "
                     f"{at(grid[k])}, which the Hopf points found there do not explain"
                     + (" (an odd change: a real root, not a Hopf point)" if (c1 - c0 - expect) % 2
                        else " (a pair not resolved by the scan)"))
    return notes
