"""The ``N`` D-decomposition curves of several magnets, sampled for counting a gain plane
(docs/model.md sections 7 and 14).

On ``s = i omega`` the gains enter ``chi`` only through ``zeta = Kp + i omega Kd``:
``chi(i omega) = P_omega(zeta) = L(omega) prod_r (zeta - zeta_r(omega))``, a polynomial of
degree ``N`` (`zeta_polynomial`).  Each root ``zeta_r`` is a boundary curve ``Kp_r = Re
zeta_r``, ``Kd_r = Im zeta_r / omega``; at a grid point ``zeta - zeta_r = (Kp - Kp_r) + i
omega (Kd - Kd_r)`` is the single magnet's ``q`` of `hlstab.linear.counting`, so the phase
of ``chi`` along the axis is ``arg L`` (no gains) plus one such ``q`` per curve.

`sample_curves` samples the roots adaptively and labels them continuously in ``omega``
(`label_tracks`).  A segment between samples is refined until the labelling is certain
(every root moved less than a third of its distance to any other root that is not equal
to it), every step of ``arg L`` is below ``max_phase_step``, every step of a curve inside
the (enlarged) chart is below ``curve_resolution`` grid cells, and local extrema of each
``Kd_r`` near the chart are located by parabolic steps (no pair of crossings of a grid row
missed between samples).  Roots equal to ``1e-7`` (relative) are made exactly equal (their
mean): identical magnets give exact multiple roots, which an eigenvalue solver scatters by
``sqrt(eps)``; ``spread`` keeps how far apart they were.  Segments still not resolved at
the refinement limit are listed (``unresolved``): the rows they touch are counted point by
point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..model.magnets import ArrayCharacteristic
from .numerics import Numerics

__all__ = ["CurveSampling", "label_tracks", "sample_curves", "zeta_polynomial", "zeta_roots"]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

#: relative distance below which two roots of P_omega are one multiple root
CLUSTER_RTOL = 1e-7
#: the chart enlarged by this many cells on every side for the curve resolution
MARGIN = 2.0
#: roots closer than this (grid cells) may be confused by the labelling
FUZZ_CELLS = 1e-3


def zeta_polynomial(char: ArrayCharacteristic, omega: Float) -> Complex:
    """Coefficients of ``P_omega(zeta) = chi(i omega)`` in ascending powers of ``zeta``,
    shape ``(len(omega), N + 1)``: ``sum_T c_T prod_{n in T} b_n (zeta - Kp_min,n)``."""
    n = char.n
    polys = np.zeros((2**n, n + 1), dtype=np.complex128)
    for t in range(2**n):
        poly = np.array([1.0 + 0j])
        for j in range(n):
            if (t >> j) & 1:
                b, m = char.steady.b[j], char.steady.Kp_min[j]
                poly = np.polynomial.polynomial.polymul(poly, [-b * m, b])
        polys[t, : poly.size] = poly
    return np.asarray(char.coefficients(1j * np.asarray(omega, dtype=float)) @ polys)


def zeta_roots(char: ArrayCharacteristic, omega: Float) -> tuple[Complex, Complex, Float]:
    """The roots ``zeta_r`` (unordered, shape ``(len(omega), N)``, NaN where the degree
    drops), the leading coefficient ``L`` and each root's ``spread`` (the largest distance
    to a root it was merged with, 0 for a simple root)."""
    coef = zeta_polynomial(char, omega)
    n = char.n
    lead = coef[:, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        monic = coef[:, :-1] / lead[:, None]
    ok = np.isfinite(monic).all(axis=1) & (lead != 0)
    roots = np.full((omega.size, n), np.nan + 0j)
    if n == 1:
        roots[ok, 0] = -monic[ok, 0]
    elif n == 2:  # the stable quadratic formula
        p, q = monic[ok, 1], monic[ok, 0]
        disc = np.sqrt(p * p - 4.0 * q)
        sign = np.where((np.conj(p) * disc).real >= 0, 1.0, -1.0)
        big = -0.5 * (p + sign * disc)
        with np.errstate(divide="ignore", invalid="ignore"):
            small = np.where(big != 0, q / big, 0.0)
        roots[ok] = np.stack([big, small], axis=1)
    elif ok.any():
        companion = np.zeros((int(ok.sum()), n, n), dtype=np.complex128)
        companion[:, 1:, :-1] = np.eye(n - 1)
        companion[:, :, -1] = -monic[ok]
        roots[ok] = np.linalg.eigvals(companion)
    merged, spread = _merge_clusters(roots)
    return merged, lead, spread


def _merge_clusters(roots: Complex) -> tuple[Complex, Float]:
    """Roots within ``CLUSTER_RTOL`` of each other replaced by their mean; the spread."""
    n = roots.shape[1]
    if n == 1:
        return roots, np.zeros(roots.shape)
    dist = np.abs(roots[:, :, None] - roots[:, None, :])
    scale = np.abs(roots).max(axis=1)[:, None, None] + 1.0
    with np.errstate(invalid="ignore"):
        mate = dist <= CLUSTER_RTOL * scale  # includes the root itself
    size = mate.sum(axis=2)
    with np.errstate(invalid="ignore"):
        mean = np.where(mate, roots[:, None, :], 0.0).sum(axis=2) / np.maximum(size, 1)
        spread = np.where(mate, dist, 0.0).max(axis=2)
    out = np.where(size > 1, mean, roots)
    return out, spread


def label_tracks(
    roots: Complex,
) -> tuple[Complex, tuple[NDArray[np.bool_], Float], NDArray[np.intp]]:
    """``roots`` (rows: frequency samples) reordered into continuous tracks, per segment
    whether the labelling is certain and, per root of the segment's first sample, the
    distance within which it may have been confused with another (``fuzz``, 0 where
    certain), and the permutations (``labelled =
    roots[sigma]`` row by row) (each root moved less than a third of its
    distance to every root unequal to it, at both ends).

    Each root goes to the nearest root of the next sample, both taken about the mean of
    their sample's roots (the motion they share does not count); several equal roots (a
    multiple root) share their targets in index order.  The permutations are composed by a prefix
    scan (``log2`` of the samples passes)."""
    m, n = roots.shape
    if n == 1 or m < 2:
        fin: NDArray[np.bool_] = np.asarray(np.isfinite(roots[1:]).all(axis=1)
                                            & np.isfinite(roots[:-1]).all(axis=1))
        fuzz = np.where(fin, 0.0, np.inf)[:, None] * np.ones((1, n))
        return roots.copy(), (fin, fuzz), np.zeros(roots.shape, dtype=np.intp)
    # matched about the mean of the roots (label-free): close curves that move together
    # (identical magnets far apart) are told apart by their relative motion only
    with np.errstate(invalid="ignore"):
        centred = roots - np.nanmean(np.where(np.isfinite(roots), roots, np.nan), axis=1)[:, None]
    a, b = centred[:-1], centred[1:]  # (m-1, n)
    dist = np.abs(b[:, None, :] - a[:, :, None])  # [i, j, k]: root j at i to root k at i+1
    dist = np.where(np.isfinite(dist), dist, np.inf)
    target = np.argmin(dist, axis=2)  # (m-1, n)
    same_b = b[:, :, None] == b[:, None, :]  # clusters at i+1 (exactly equal after merging)
    rep_b = np.argmax(same_b, axis=2)  # first index of each root's cluster
    trep = np.take_along_axis(rep_b, target, axis=1)  # the target cluster of each j
    tie = trep[:, :, None] == trep[:, None, :]
    lower = np.tril(np.ones((n, n), dtype=bool), -1)
    rank_src = (tie & lower[None]).sum(axis=2)  # rank of j among the j' with its target
    count_src = tie.sum(axis=2)
    member = rep_b[:, None, :] == trep[:, :, None]  # [i, j, k]: k in j's target cluster
    rank_dst = (same_b & lower[None]).sum(axis=2)  # rank of k within its cluster
    mult = np.take_along_axis(same_b.sum(axis=2), trep, axis=1)
    pick = member & (rank_dst[:, None, :] == rank_src[:, :, None])
    perm = np.argmax(pick, axis=2)
    consistent = (count_src == mult).all(axis=1) & pick.any(axis=2).all(axis=1)
    perm = np.where(consistent[:, None], perm, np.arange(n)[None, :])
    # certainty: displacement below a third of the separation from unequal roots; where not,
    # the scale within which the roots may be confused (their motion and separation)
    moved = np.take_along_axis(np.abs(b[:, None, :] - a[:, :, None]), perm[:, :, None], axis=2)[..., 0]
    moved = np.where(consistent[:, None], moved, np.take_along_axis(dist, target[:, :, None], axis=2)[..., 0])
    sep_a = _separation(a)
    sep_b = np.take_along_axis(_separation(b), np.where(consistent[:, None], perm, target), axis=1)
    with np.errstate(invalid="ignore"):
        sure = (moved < sep_a / 3.0) & (moved < sep_b / 3.0)
        certain = consistent & sure.all(axis=1)
        # a root that is not sure may have gone to any root of the next sample within reach
        # (4 x its nearest distance), and been any root within reach (3 x) at this one: the
        # error of its track is at most the spread of those roots
        reach = np.take_along_axis(dist, target[:, :, None], axis=2)  # (m-1, n, 1)
        d_aa = np.abs(a[:, :, None] - a[:, None, :])
        d_bb = np.abs(b[:, None, :] - np.take_along_axis(b, target, axis=1)[:, :, None])
        spread_a = np.where(d_aa <= 3.0 * reach, d_aa, 0.0).max(axis=2)
        spread_b = np.where(dist <= 4.0 * reach, d_bb, 0.0).max(axis=2)
        fuzz = np.where(sure & consistent[:, None], 0.0, np.maximum(spread_a, spread_b))
    # compose: sigma_{i+1} = perm_i o sigma_i, as a Hillis-Steele scan
    comp = perm.copy()
    shift = 1
    while shift < comp.shape[0]:
        comp[shift:] = np.take_along_axis(comp[shift:], comp[:-shift], axis=1)
        shift *= 2
    sigma = np.concatenate([np.arange(n)[None, :], comp], axis=0)
    return np.take_along_axis(roots, sigma, axis=1), (certain, fuzz), sigma


def _separation(z: Complex) -> Float:
    """Distance of each root to the nearest root not equal to it (inf if none)."""
    d = np.abs(z[:, :, None] - z[:, None, :])
    d = np.where((d > 0) & np.isfinite(d), d, np.inf)
    return np.asarray(d.min(axis=2))


@dataclass
class CurveSampling:
    """The labelled curves on ``s = i omega`` for one speed and one chart.

    ``zeta`` (samples, N) the roots, ``kp``/``kd`` the curves (user gains), ``arg_L`` the
    unwrapped phase of the leading coefficient, ``spread`` (samples, N) the merge spread of
    each root, ``unresolved`` the ``(kd_lo, kd_hi)`` ranges of segments not resolved,
    ``fuzzy`` the boxes ``(kp_lo, kp_hi, kd_lo, kd_hi)`` about roots whose labels may
    have been confused with a root closer than ``FUZZ_CELLS`` cells."""

    omega: Float
    zeta: Complex
    kp: Float
    kd: Float
    lead: Complex
    arg_L: Float
    spread: Float
    unresolved: list[tuple[float, float]] = field(default_factory=list)
    fuzzy: Float = field(default_factory=lambda: np.zeros((0, 4)))


#: the chart window: ``(kp_lo, kp_hi, hp, kd_lo, kd_hi, hd)``
Window = tuple[float, float, float, float, float, float]


def _evaluate(char: ArrayCharacteristic, omega: Float) -> tuple[Complex, Complex, Float]:
    return zeta_roots(char, omega)


def sample_curves(
    char: ArrayCharacteristic, window: Window, numerics: Numerics | None = None,
) -> CurveSampling:
    """Sample and label the ``N`` curves adaptively (module docstring) for the chart
    ``window = (kp_lo, kp_hi, hp, kd_lo, kd_hi, hd)`` (bounds and cell sizes)."""
    num = numerics or Numerics()
    kp_lo, kp_hi, hp, kd_lo, kd_hi, hd = window
    omega = np.geomspace(1e-4, 1e5, 181)
    z, lead, spread = _evaluate(char, omega)
    while omega[-1] < 1e12:
        tail = np.geomspace(omega[-1], omega[-1] * 1e3, 13)[1:]
        zt, _, _ = _evaluate(char, tail)
        if _left_for_good(omega[-1], z[-1], tail, zt, window):
            break
        more = np.geomspace(omega[-1], omega[-1] * 1e3, 61)[1:]
        zm, lm, sm = _evaluate(char, more)
        omega = np.concatenate([omega, more])
        z, lead, spread = (np.concatenate([z, zm]), np.concatenate([lead, lm]),
                           np.concatenate([spread, sm]))
    unresolved: list[tuple[float, float]] = []
    for level in range(num.max_refinements + 1):
        zl, (certain, fuzz), _ = label_tracks(z)
        kp, kd = zl.real, zl.imag / omega[:, None]
        # confusion among roots closer than FUZZ_CELLS grid cells does not change a count
        # farther from them (those points are checked one by one: `fuzzy_boxes`)
        wmid = np.sqrt(omega[:-1] * omega[1:])
        fuzz_cells = fuzz.max(axis=1) * np.maximum(1.0 / hp, 1.0 / (wmid * hd))
        certain = certain | (fuzz_cells < FUZZ_CELLS)
        flag = _refine_flags(omega, (kp, kd, lead, certain), window, num)
        extrema = _extremum_candidates(omega, kd, window) if level < 12 else np.empty(0)
        if level == num.max_refinements:
            for j in np.nonzero(flag)[0]:
                ends = np.concatenate([kd[j], kd[j + 1]])
                ends = ends[np.isfinite(ends)]
                lo = float(ends.min()) if ends.size else -np.inf
                hi = float(ends.max()) if ends.size else np.inf
                if not certain[j]:  # the labels are uncertain: any row the curves span
                    lo, hi = min(lo, kd_lo), max(hi, kd_hi)
                unresolved.append((lo, hi))
            break
        mids = np.sqrt(omega[:-1][flag] * omega[1:][flag])
        new = np.unique(np.concatenate([mids, extrema]))
        new = new[~np.isin(new, omega)]
        if new.size == 0:
            break
        zn, ln, sn = _evaluate(char, new)
        order = np.argsort(np.concatenate([omega, new]), kind="stable")
        omega = np.concatenate([omega, new])[order]
        z = np.concatenate([z, zn])[order]
        lead = np.concatenate([lead, ln])[order]
        spread = np.concatenate([spread, sn])[order]
    zl, (_, fuzz), sigma = label_tracks(z)
    spread = np.take_along_axis(spread, sigma, axis=1)
    return CurveSampling(omega=omega, zeta=zl, kp=zl.real, kd=zl.imag / omega[:, None], lead=lead,
                         arg_L=np.unwrap(np.angle(lead)), spread=spread, unresolved=unresolved,
                         fuzzy=_fuzzy_boxes(omega, z, fuzz))


def _fuzzy_boxes(omega: Float, z: Complex, fuzz: Float) -> Float:
    """``(kp_lo, kp_hi, kd_lo, kd_hi)`` about each root of a segment whose label may have
    been confused with a nearby root's (within ``fuzz``): the grid points in them are
    counted one by one."""
    seg, j = np.nonzero((fuzz > 0) & np.isfinite(fuzz))
    if seg.size == 0:
        return np.zeros((0, 4))
    f = fuzz[seg, j]
    a, b = z[seg, j], z[seg + 1]
    near = np.argmin(np.abs(b - a[:, None]), axis=1)
    b = b[np.arange(seg.size), near]
    wa, wb = omega[seg], omega[seg + 1]
    kp = np.stack([a.real, b.real], axis=1)
    kd = np.stack([a.imag / wa, b.imag / wb], axis=1)
    df = f / wa
    return np.stack([kp.min(axis=1) - f, kp.max(axis=1) + f, kd.min(axis=1) - df,
                     kd.max(axis=1) + df], axis=1)


def _left_for_good(w_end: float, z_end: Complex, tail: Float, zt: Complex, window: Window) -> bool:
    """Every curve outside the enlarged chart at the end and over the tail, none nearer
    to it over the tail than at the end."""
    kp_lo, kp_hi, hp, kd_lo, kd_hi, hd = window
    kp = np.concatenate([z_end.real[None], zt.real])
    kd = np.concatenate([(z_end.imag / w_end)[None], zt.imag / tail[:, None]])
    with np.errstate(invalid="ignore"):
        out_d = (kd > kd_hi + MARGIN * hd) | (kd < kd_lo - MARGIN * hd)
        out_p = (kp > kp_hi + MARGIN * hp) | (kp < kp_lo - MARGIN * hp)
        cp, cd = 0.5 * (kp_lo + kp_hi), 0.5 * (kd_lo + kd_hi)
        # the roots are not labelled here (and wobble in the tail): the nearest one stays
        # farther than at the end over the three decades of the tail
        dist = np.maximum(np.abs(kp - cp) / hp, np.abs(kd - cd) / hd).min(axis=1)
        away = dist[1:] >= dist[0]
    return bool(np.all(out_d | out_p) and np.all(away))


def _refine_flags(
    omega: Float, state: tuple[Float, Float, Complex, NDArray[np.bool_]], window: Window,
    num: Numerics,
) -> NDArray[np.bool_]:
    """Segments to bisect: labels uncertain, a phase step of ``L`` too large, a curve step
    too large in the chart, or a frequency ratio above 1.25."""
    kp, kd, lead, certain = state
    kp_lo, kp_hi, hp, kd_lo, kd_hi, hd = window
    x = (kp - kp_lo) / hp
    y = (kd - kd_lo) / hd
    nx, ny = (kp_hi - kp_lo) / hp, (kd_hi - kd_lo) / hd
    with np.errstate(invalid="ignore"):
        inside = ~((np.maximum(x[:-1], x[1:]) < -MARGIN) | (np.minimum(x[:-1], x[1:]) > nx + MARGIN)
                   | (np.maximum(y[:-1], y[1:]) < -MARGIN) | (np.minimum(y[:-1], y[1:]) > ny + MARGIN))
        step = np.maximum(np.abs(np.diff(x, axis=0)), np.abs(np.diff(y, axis=0)))
    flag = (inside & ((step > num.curve_resolution) | ~np.isfinite(step))).any(axis=1)
    with np.errstate(invalid="ignore"):
        flag |= np.abs(np.angle(lead[1:] / lead[:-1])) > num.max_phase_step
    flag |= ~certain
    flag |= omega[1:] / omega[:-1] > 1.25
    return flag


def _extremum_candidates(omega: Float, kd: Float, window: Window) -> Float:
    """Parabolic estimates of interior extrema of each ``Kd_r`` near the chart not yet
    sampled (`hlstab.linear.counting`'s rule, per curve)."""
    _, _, _, kd_lo, kd_hi, hd = window
    out = []
    for r in range(kd.shape[1]):
        f = kd[:, r]
        d1 = np.diff(f)
        with np.errstate(invalid="ignore"):
            turn = np.nonzero(d1[:-1] * d1[1:] < 0)[0] + 1
        if turn.size == 0:
            continue
        near = (f[turn] > kd_lo - MARGIN * hd) & (f[turn] < kd_hi + MARGIN * hd)
        turn = turn[near]
        if turn.size == 0:
            continue
        u0, u1, u2 = np.log(omega[turn - 1]), np.log(omega[turn]), np.log(omega[turn + 1])
        f0, f1, f2 = f[turn - 1], f[turn], f[turn + 1]
        den = (u1 - u0) * (f1 - f2) - (u1 - u2) * (f1 - f0)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = u1 - 0.5 * ((u1 - u0) ** 2 * (f1 - f2) - (u1 - u2) ** 2 * (f1 - f0)) / den
        ok = np.isfinite(u) & (u > u0) & (u < u2) & (np.abs(u - u1) > 1e-9)
        ok &= np.abs(f0 - 2 * f1 + f2) > 1e-6 * hd
        out.append(np.exp(u[ok]))
    return np.concatenate(out) if out else np.empty(0)
