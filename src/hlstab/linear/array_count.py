"""The certified count of zeros of several magnets' ``chi`` in ``Re s > 0`` (docs/model.md
sections 7 and 14).

`count_array` counts the zeros of ``chi`` (`hlstab.model.magnets.ArrayCharacteristic`) in
``Re s > 0`` by the argument principle on ``chi / (s + s_ref)^order`` along the imaginary
axis, batched over any number of gain pairs.  ``chi`` is expanded in the gains once per
frequency (``chi = sum_T c_T(s) prod_{n in T} k_n``, `ArrayCharacteristic.coefficients`),
so the frequency samples and the gains are one array operation.

The samples (shared by a batch) start at 0 and 0.5 % apart between 0.1 and 3000 rad/s,
and are refined by bisection until every phase step of every gain pair is below
``max_phase_step`` and no step differs from its neighbours' mean by more than half that
(a kink: a cluster of zeros near the axis whose turns could add up to ``2 pi``).  The upper
end is extended until ``chi`` is within ``pi/8`` of its leading term ``s^order``.

A gain pair is marginal (``MARGINAL``) where a step stays unresolved at the refinement
limit; where the phase turns faster than ``1 / marginal_rtol`` per relative frequency (a
zero within about ``marginal_rtol`` of the axis); where ``|chi|`` is below ``1e-12`` of
the size of its terms (its phase is rounding noise); where ``chi(0)`` is within
``marginal_rtol`` of zero or ``Kp = Kp_min,n`` (a real zero at the origin); or where the
count is not an integer to 0.1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..model.magnets import ArrayCharacteristic, combine
from .array_curves import CurveSampling, sample_curves, zeta_roots
from .boundaries import boundary_pieces
from .counting import MARGINAL, GainPlane
from .numerics import Numerics, illinois_log

__all__ = ["MAX_FALLBACK", "ArrayCount", "ArrayPlaneCount", "count_array", "count_array_plane"]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

#: initial samples between 0.1 and 3000 rad/s (where the vehicle modes live): a step of 0.5 %
#: (two zeros near the axis closer than about one step could cancel in the phase)
BAND = 2001
#: relative |chi| below which its phase is rounding noise (the point is marginal)
ROUNDING = 1e-12
#: gain pairs x frequency samples evaluated at once by the count (memory bound)
CHUNK = 2_000_000


# --------------------------------------------------------------------------- counting


@dataclass(frozen=True)
class ArrayCount:
    """Counts at a batch of gain pairs (shape of the broadcast gains).

    ``n_unstable`` is ``MARGINAL`` (-1) where marginal; ``residual`` is the distance of the
    raw winding count from an integer, ``min_residual`` the smallest relative ``|chi|`` on
    the sampled axis, ``samples`` the largest number of frequency samples a chunk used.
    """

    n_unstable: NDArray[np.int8]
    marginal: NDArray[np.bool_]
    residual: Float
    min_residual: Float
    samples: int


def count_array(
    char: ArrayCharacteristic, Kp: ArrayLike, Kd: ArrayLike, numerics: Numerics | None = None,
    extra: ArrayLike | None = None,
) -> ArrayCount:
    """Certified number of zeros of ``chi`` in ``Re s > 0`` at every gain pair ``(Kp, Kd)``
    (V/m, V s/m; broadcast), see the module docstring; ``extra`` frequencies (rad/s) join
    the initial samples (e.g. beside zeros known to lie near the axis)."""
    if not char.array.guideway.poles_stable:
        raise ParameterError("guideway", "the count needs every pole of the guideway's "
                             "receptance in Re s < 0 (a damped lumped guideway)")
    num = numerics or Numerics()
    kp, kd = np.broadcast_arrays(np.asarray(Kp, dtype=float), np.asarray(Kd, dtype=float))
    shape = kp.shape
    kp, kd = kp.ravel(), kd.ravel()
    omega = _extend_tail(char, kp, kd)
    if extra is not None:
        more = np.abs(np.asarray(extra, dtype=float).ravel())
        omega = np.unique(np.concatenate([omega, more[np.isfinite(more) & (more < omega[-1])]]))
    chunk = max(1, CHUNK // (4 * omega.size))
    parts = [_count_chunk(char, kp[i:i + chunk], kd[i:i + chunk], (omega, num))
             for i in range(0, kp.size, chunk)]
    n = np.concatenate([p[0] for p in parts]).reshape(shape)
    marg = np.concatenate([p[1] for p in parts]).reshape(shape)
    res = np.concatenate([p[2] for p in parts]).reshape(shape)
    mres = np.concatenate([p[3] for p in parts]).reshape(shape)
    return ArrayCount(n_unstable=n, marginal=marg, residual=res, min_residual=mres,
                      samples=max(p[4] for p in parts))


def _asymptotic_phase(char: ArrayCharacteristic, omega: Float, kp: Float, kd: Float) -> Float:
    """``arg(chi / (i omega)^order)`` at the gains (rows) and frequencies (columns)."""
    s = 1j * omega
    c = char.coefficients(s)
    k = char.gains(s[None, :], kp[:, None], kd[:, None])
    chi = combine(c[None], k, char.n)
    return np.angle(chi / s[None, :] ** char.order)


def _extend_tail(char: ArrayCharacteristic, kp: Float, kd: Float) -> Float:
    """The initial frequencies, the upper end extended by decades until ``chi`` is within
    ``pi/8`` of ``s^order`` over the last decade for the extreme gains of the batch."""
    omega = np.concatenate([[0.0], np.geomspace(1e-3, 0.1, 41)[:-1], np.geomspace(0.1, 3e3, BAND)[:-1],
                            np.geomspace(3e3, 1e5, 101)])
    probe_kp = np.array([kp.min(), kp.max(), kp.min(), kp.max()])
    probe_kd = np.array([kd.min(), kd.min(), kd.max(), kd.max()])
    while omega[-1] < 1e12:
        tail = np.geomspace(omega[-1] / 10.0, omega[-1], 9)
        if np.all(np.abs(_asymptotic_phase(char, tail, probe_kp, probe_kd)) < np.pi / 8):
            break
        omega = np.concatenate([omega, np.geomspace(omega[-1], omega[-1] * 10.0, 41)[1:]])
    return omega


def _count_chunk(
    char: ArrayCharacteristic, kp: Float, kd: Float, setup: tuple[Float, Numerics],
) -> tuple[NDArray[np.int8], NDArray[np.bool_], Float, Float, int]:
    """The count of one batch of gain pairs on shared frequency samples. The phase is
    carried as its wrapped steps between neighbouring samples (their sum is the unwrapped
    change); a bisected segment's step is replaced by its two halves' steps."""
    omega, num = setup
    n = char.n
    kabs_fixed = char.steady.b * (np.abs(kp)[:, None] + char.steady.Kp_min)  # (g, N)

    def evaluate(w: Float) -> tuple[Complex, Float]:
        s = 1j * w
        cw = char.coefficients(s)
        k = char.gains(s[None, :], kp[:, None], kd[:, None])
        chi = combine(cw[None], k, n)
        kabs = kabs_fixed[:, None, :] + char.steady.b * np.abs(kd[:, None, None] * s[None, :, None])
        scale = combine(np.abs(cw)[None], kabs, n)
        return chi, np.abs(chi) / scale

    chi, rel = evaluate(omega)
    rel_min, rel_0 = rel.min(axis=-1), rel[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):  # chi = 0: marginal (rel = 0)
        steps = np.angle(chi[:, 1:] / chi[:, :-1])
    # points whose chi is rounding noise somewhere are marginal whatever the sampling:
    # they do not drive the refinement of the batch
    bad = _refine_segments(steps, num.max_phase_step)
    for _ in range(num.max_refinements):
        seg = np.nonzero(bad[rel_min >= ROUNDING].any(axis=0))[0]
        lo, hi = omega[seg], omega[seg + 1]
        mid = np.where(lo > 0, np.sqrt(lo * np.where(lo > 0, hi, 1.0)), 0.5 * hi)
        fine = (mid > lo) & (mid < hi)
        seg, mid = seg[fine], mid[fine]
        if seg.size == 0:
            break
        chi_mid, rel_mid = evaluate(mid)
        rel_min = np.minimum(rel_min, rel_mid.min(axis=-1))
        with np.errstate(divide="ignore", invalid="ignore"):
            left = np.angle(chi_mid / chi[:, seg])
            right = np.angle(chi[:, seg + 1] / chi_mid)
        steps[:, seg] = left
        steps = np.insert(steps, seg + 1, right, axis=1)
        chi = np.insert(chi, seg + 1, chi_mid, axis=1)
        omega = np.insert(omega, seg + 1, mid)
        bad = _refine_segments(steps, num.max_phase_step)
    psi = np.angle(chi[:, -1] / (1j * omega[-1]) ** char.order)
    z = -(steps.sum(axis=-1) + np.angle(chi[:, 0]) - np.where(chi[:, 0].real > 0, 0.0, np.pi)
          - psi - char.order * np.pi / 2) / np.pi
    zr = np.rint(z)
    residual = np.abs(z - zr)
    near_kp_min = (np.abs(kp[:, None] - char.steady.Kp_min)
                   <= num.marginal_rtol * char.steady.Kp_min).any(axis=-1)
    # a zero at relative distance delta from the axis turns the phase at a rate of about
    # (multiplicity / delta) per relative frequency: above 1 / marginal_rtol it is marginal
    width = np.diff(omega) / (0.5 * (omega[:-1] + omega[1:]))
    rate = (np.abs(steps) / width).max(axis=-1)
    marginal = (bad.any(axis=-1) | ~np.isfinite(z) | (rate > 1.0 / num.marginal_rtol) | (rel_min < ROUNDING)
                | (rel_0 < num.marginal_rtol) | (residual > 0.1) | (np.abs(psi) > np.pi / 4)
                | near_kp_min)
    out = np.where(marginal, MARGINAL, zr).astype(np.int8)
    return out, marginal, residual, rel_min, int(omega.size)


def _refine_segments(steps: Float, max_step: float) -> NDArray[np.bool_]:
    """Segments to bisect: a phase step above ``max_step``, or one that differs from the
    mean of its neighbours by more than ``max_step / 2`` (the phase turning fast nearby: a
    cluster of zeros near the axis whose steps could add up to a multiple of ``2 pi``)."""
    bad = np.abs(steps) > max_step
    if steps.shape[-1] >= 3:
        mean = 0.5 * (steps[..., :-2] + steps[..., 2:])
        kink = np.abs(steps[..., 1:-1] - mean) > 0.5 * max_step
        bad[..., 1:-1] |= kink
        bad[..., :-2] |= kink
        bad[..., 2:] |= kink
    return bad


# --------------------------------------------------------------------------- a whole gain plane


#: the most points of a plane counted one by one (`count_array`) where the curves are not
#: resolved; beyond it those points are marginal
MAX_FALLBACK = 4000


@dataclass(frozen=True)
class ArrayPlaneCount:
    """Counts on a gain plane at one speed (`count_array_plane`).

    ``n_unstable`` (nkd, nkp) int8, ``MARGINAL`` (-1) where marginal; ``boundary`` (n, 3)
    rows ``[Kp, Kd, omega]`` of the ``N`` curves near the chart, pieces split by NaN rows,
    ``boundary_curve`` the curve of each row (``0 .. N-1``, -1 on the NaN rows); ``curves``
    the labelled sampling; ``crossing_omega`` the refined frequencies where a
    curve crosses a grid row (seeds of the eigenvalue search); ``fallback`` the points
    counted one by one (`count_array`); ``residual`` the distance of each raw count from
    an integer."""

    n_unstable: NDArray[np.int8]
    boundary: Float
    boundary_curve: NDArray[np.int8]
    curves: CurveSampling
    crossing_omega: Float
    fallback: int
    residual: Float


def count_array_plane(
    char: ArrayCharacteristic, kp: ArrayLike, kd: ArrayLike, numerics: Numerics | None = None,
) -> ArrayPlaneCount:
    """Certified number of zeros of ``chi`` in ``Re s > 0`` on the grid ``kp`` x ``kd`` (V/m,
    V s/m), ``n_unstable[j, i]`` at ``(kp[i], kd[j])``: the single magnet's row-crossing
    count (`hlstab.linear.counting`) on each of the ``N`` curves of `sample_curves`.

    ``Delta arg chi = Delta arg L + sum_r Delta arg q_r``; each ``q_r`` turns only where its
    curve crosses a grid row (refined by the Illinois method), and its phase there is 0 or
    ``pi`` by the side of the crossing.  Points within ``marginal_rtol`` (or the merge spread
    of a multiple root) of a crossing or of ``Kp_min,n``, a non-integer count, or a phase at
    the end of the samples more than ``pi/4`` from ``s^order`` are marginal; points on rows
    that an unresolved segment touches, in a box about roots whose labels may be confused,
    or beside a crossing whose curve is not certain (`_ambiguity`) are counted by
    `count_array` (at most ``MAX_FALLBACK``, otherwise marginal).

    Each crossing is refined following its root about the mean of the roots (as the labels
    were matched): following the plain interpolation of the segment's ends once put two
    curves 45 V/m apart, crossing a row between the same two samples, on one curve."""
    if not char.array.guideway.poles_stable:
        raise ParameterError("guideway", "the count needs every pole of the guideway's "
                             "receptance in Re s < 0 (a damped lumped guideway)")
    num = numerics or Numerics()
    kp = np.atleast_1d(np.asarray(kp, dtype=float))
    kd = np.atleast_1d(np.asarray(kd, dtype=float))
    for name, axis in (("kp", kp), ("kd", kd)):
        if axis.ndim != 1 or not np.all(np.isfinite(axis)) or np.any(np.diff(axis) <= 0):
            raise ParameterError(name, "the gains of a plane must be finite and increasing")
    plane = GainPlane(kp, kd)
    kpm = char.steady.Kp_min
    hp, hd = plane.scales(float(kpm.max()))
    window = (float(kp.min()), float(kp.max()), hp, float(kd.min()), float(kd.max()), hd)
    cs = sample_curves(char, window, num)
    KP = kp[None, :]
    tol = num.marginal_rtol * (np.abs(KP) + float(np.abs(kpm).max()) + hp)
    marginal = np.broadcast_to((np.abs(KP[..., None] - kpm) <= tol[..., None]).any(axis=-1),
                               (kd.size, kp.size)).copy()
    dq = np.zeros((kd.size, kp.size))
    n0_total = np.zeros((kd.size, kp.size))
    q_end = np.ones((kd.size, kp.size), dtype=np.complex128)
    crossings = []
    uncertain = np.zeros((kd.size, kp.size), dtype=bool)
    for r in range(char.n):
        part = _curve_phase(char, cs, r, (kp, kd, tol))
        dq += part.dq
        n0_total += part.n0
        marginal |= part.marginal
        uncertain |= part.uncertain
        q_end *= part.q_end
        crossings.append(part.omega)
    w_end = cs.omega[-1]
    arg_L0 = 0.0 if cs.lead[0].real > 0 else np.pi
    d_lead = cs.arg_L[-1] - cs.arg_L[0] + (np.angle(cs.lead[0]) - arg_L0)
    chi_end = cs.lead[-1] * q_end
    psi = np.angle(chi_end / (1j * w_end) ** char.order)
    z = -(d_lead + dq - psi - char.order * np.pi / 2) / np.pi
    zr = np.rint(z)
    residual = np.abs(z - zr)
    marginal |= (residual > 0.1) | (np.abs(psi) > np.pi / 4) | ~np.isfinite(z)
    out = np.where(marginal, MARGINAL, zr).astype(np.int8)
    rows = np.zeros(kd.size, dtype=bool)
    for lo, hi in cs.unresolved:
        rows |= (kd >= lo) & (kd <= hi)
    fallback = rows[:, None] | _in_boxes(cs.fuzzy, kp, kd) | uncertain
    n_fb = int(fallback.sum())
    if n_fb and n_fb <= MAX_FALLBACK:
        KP2, KD2 = np.meshgrid(kp, kd)
        out[fallback] = count_array(char, KP2[fallback], KD2[fallback], num).n_unstable
    elif n_fb:
        out[fallback] = MARGINAL
    boundary, curve = _boundary(cs, plane)
    return ArrayPlaneCount(n_unstable=out, boundary=boundary, boundary_curve=curve, curves=cs,
                           crossing_omega=np.concatenate(crossings),
                           fallback=n_fb if n_fb <= MAX_FALLBACK else 0, residual=residual)


def _in_boxes(boxes: Float, kp: Float, kd: Float) -> NDArray[np.bool_]:
    """Grid points inside any of the ``(kp_lo, kp_hi, kd_lo, kd_hi)`` boxes (each at most
    a few cells wide: the points of the 3 x 3 block from its lower corner are tested)."""
    hit = np.zeros((kd.size, kp.size), dtype=bool)
    if boxes.shape[0] == 0:
        return hit
    i0 = np.searchsorted(kp, boxes[:, 0])
    j0 = np.searchsorted(kd, boxes[:, 2])
    for di in range(3):
        for dj in range(3):
            i, j = np.minimum(i0 + di, kp.size - 1), np.minimum(j0 + dj, kd.size - 1)
            inside = ((kp[i] >= boxes[:, 0]) & (kp[i] <= boxes[:, 1])
                      & (kd[j] >= boxes[:, 2]) & (kd[j] <= boxes[:, 3]))
            hit[j[inside], i[inside]] = True
    return hit


@dataclass(frozen=True)
class _CurvePhase:
    dq: Float  # the unwrapped change of arg q_r from omega = 0 to the last sample
    n0: Float  # arg q_r(0) / pi (0 or 1)
    q_end: Complex  # q_r at the last sample
    marginal: NDArray[np.bool_]
    uncertain: NDArray[np.bool_]  # beside a crossing that may be on another curve
    omega: Float  # refined crossing frequencies


def _curve_phase(
    char: ArrayCharacteristic, cs: CurveSampling, r: int, grid: tuple[Float, Float, Float],
) -> _CurvePhase:
    """The phase change of ``q_r = (Kp - Kp_r) + i omega (Kd - Kd_r)`` at every grid point
    from the crossings of the grid rows by curve ``r`` (`hlstab.linear.counting`'s state
    machine: ``arg q = n pi`` at the last real-axis point, ``sigma`` the sign of ``Im q``)."""
    kp, levels, tol = grid
    KP = kp[None, :]
    omega, kpr, kdr = cs.omega, cs.kp[:, r], cs.kd[:, r]
    with np.errstate(invalid="ignore"):
        above = levels[:, None] > kdr[None, :]
    rows, segs = np.nonzero(above[:, :-1] != above[:, 1:])
    nrow = levels.size
    if rows.size:
        w_star, z_star, spread, ambiguity = _refine_crossings(char, (rows, segs), levels, (cs, r))
        kp_star = z_star.real
    else:
        w_star = kp_star = spread = ambiguity = np.empty(0)
    counts = np.bincount(rows, minlength=nrow)
    max_c = int(counts.max()) if rows.size else 0
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    n = np.where(KP > kpr[0], 0, 1) * np.ones((nrow, 1), dtype=int)
    n0 = n.copy()
    marginal = np.zeros(n.shape, dtype=bool)
    uncertain = np.zeros(n.shape, dtype=bool)
    sigma = np.where(above[:, 0], 1, -1)[:, None] * np.ones_like(n)
    for k in range(max_c):
        has = counts > k
        idx = np.where(has, start + k, 0)
        pk = np.where(has, kp_star[idx], np.nan)[:, None]
        sk = np.where(has, spread[idx], 0.0)[:, None]
        ak = np.where(has, ambiguity[idx], -1.0)[:, None]
        sig_after = np.where(above[np.arange(nrow), np.minimum(segs[idx] + 1, omega.size - 1)], 1, -1)
        r_pos = KP > pk
        even = n % 2 == 0
        upd = np.where(even == r_pos, n, np.where(even, n + sigma, n - sigma))
        h = has[:, None]
        n = np.where(h, upd, n)
        sigma = np.where(h, sig_after[:, None], sigma)
        marginal |= h & (np.abs(KP - pk) <= tol + 10.0 * sk)
        uncertain |= h & (np.abs(KP - pk) <= ak + tol)
    wm = omega[-1]
    q_end = (KP - kpr[-1]) + 1j * wm * (levels[:, None] - kdr[-1])
    theta = np.angle(q_end)
    odd = n % 2 == 1
    final = n * np.pi + theta + np.where(odd, np.where(sigma > 0, -np.pi, np.pi), 0.0)
    return _CurvePhase(dq=final - n0 * np.pi, n0=n0.astype(float), q_end=q_end,
                       marginal=marginal, uncertain=uncertain, omega=w_star)


def _refine_crossings(
    char: ArrayCharacteristic, where: tuple[NDArray[np.intp], NDArray[np.intp]], levels: Float,
    curve: tuple[CurveSampling, int],
) -> tuple[Float, Complex, Float, Float]:
    """Solve ``Kd_r(omega) = level`` in each crossed segment (Illinois in ``log omega``,
    `illinois_log`), following root ``r`` as the root nearest to the log-linear
    interpolation of the segment's ends, both about their sample's mean root; the
    frequencies, ``zeta_r``, its spread there and the ambiguity of each (`_ambiguity`)."""
    rows, segs = where
    cs, r = curve
    lo, hi = cs.omega[segs], cs.omega[segs + 1]
    # about the mean of the sample's roots, as the labels were matched (`label_tracks`):
    # the motion the roots share does not confuse two curves that run close together
    c_lo, c_hi = cs.zeta[segs, r] - _centre(cs.zeta[segs]), cs.zeta[segs + 1, r] - _centre(cs.zeta[segs + 1])
    lev = levels[rows]
    ulo, uhi = np.log(lo), np.log(hi)

    def follow(w: Float, which: NDArray[np.intp]) -> tuple[Complex, Float]:
        t = (np.log(w) - ulo[which]) / (uhi[which] - ulo[which])
        ref = c_lo[which] + t * (c_hi[which] - c_lo[which])
        z, _, spread = zeta_roots(char, w)
        dist = np.abs(z - _centre(z)[:, None] - ref[:, None])
        pick = np.argmin(np.where(np.isfinite(z), dist, np.inf), axis=1)
        take = np.arange(w.size)
        return z[take, pick], spread[take, pick]

    def g(w: Float, which: NDArray[np.intp]) -> Float:
        z, _ = follow(w, which)
        return np.asarray(z.imag / w - lev[which])

    w_star = illinois_log(g, (lo, hi), (cs.kd[segs, r] - lev, cs.kd[segs + 1, r] - lev))
    z_star, spread = follow(w_star, np.arange(rows.size))
    motion = np.abs(cs.kp[segs + 1, r] - cs.kp[segs, r])
    return w_star, z_star, spread, _ambiguity(char, w_star, z_star, (ulo, uhi, c_lo, c_hi, motion))


def _ambiguity(
    char: ArrayCharacteristic, w: Float, z_star: Complex,
    segment: tuple[Float, Float, Complex, Complex, Float],
) -> Float:
    """Per crossing, the half-width in ``Kp`` within which a grid point's side of it is not
    certain (-1 where it is): the crossing is on its curve for sure where the followed
    root, about the sample's mean, is nearer to the interpolated reference than a third of
    its distance to every other root not equal to it (the labels' own rule,
    `label_tracks`); elsewhere any root within reach (4 times that distance) could have
    been the one, and the points within the spread of those roots' ``Kp``, the segment's
    motion in ``Kp`` and 3 times the distance are counted by the argument principle."""
    ulo, uhi, c_lo, c_hi, motion = segment
    t = (np.log(w) - ulo) / (uhi - ulo)
    ref = c_lo + t * (c_hi - c_lo)
    z, _, _ = zeta_roots(char, w)
    zc = z - _centre(z)[:, None]
    pc = z_star - _centre(z)
    d = np.abs(pc - ref)
    sep = np.abs(zc - pc[:, None])
    sep = np.where(np.isfinite(sep) & (sep > 0), sep, np.inf)
    sure = 3.0 * d < sep.min(axis=1)
    reach = np.isfinite(z) & (np.abs(zc - ref[:, None]) <= 4.0 * d[:, None])
    with np.errstate(invalid="ignore"):
        width = np.where(reach, np.abs(z.real - z_star.real[:, None]), 0.0).max(axis=1)
    return np.where(sure, -1.0, width + motion + 3.0 * d)


def _centre(z: Complex) -> Complex:
    """The mean of each row's finite roots (0 where none)."""
    fin = np.isfinite(z)
    return np.where(fin, z, 0.0).sum(axis=1) / np.maximum(fin.sum(axis=1), 1)


def _boundary(cs: CurveSampling, plane: GainPlane) -> tuple[Float, NDArray[np.int8]]:
    """The ``N`` curves near the chart as ``[Kp, Kd, omega]`` rows, pieces split by NaN,
    and the curve of each row (-1 on the NaN rows)."""
    out: list[Float] = []
    index: list[NDArray[np.int8]] = []
    for r in range(cs.zeta.shape[1]):
        ok = np.isfinite(cs.kp[:, r])
        piece = boundary_pieces(cs.kp[ok, r], cs.kd[ok, r], cs.omega[ok], plane)
        if not piece.size:
            continue
        if out:
            out.append(np.full((1, 3), np.nan))
            index.append(np.array([-1], dtype=np.int8))
        out.append(piece)
        index.append(np.where(np.isnan(piece[:, 0]), -1, r).astype(np.int8))
    if not out:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int8)
    return np.concatenate(out), np.concatenate(index)
