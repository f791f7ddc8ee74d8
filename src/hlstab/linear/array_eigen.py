"""Eigenvalues of several magnets on a whole gain plane (docs/model.md sections 6, 7 and 14).

`array_eigenvalues_plane` locates the zeros of ``chi`` at every grid point, as the single
magnet's `hlstab.linear.eigenvalues.eigenvalues_gain_plane` does:

* on a rational guideway (lumped, rigid) they are the eigenvalues of the state matrix
  (`hlstab.linear.magnets.state_matrix`), exact, batched over the plane;
* on the beam, by Newton with the analytic derivative in a compiled per-point kernel
  (`._array_kernels`): on every ``COARSE_STEP``-th grid line from the rigid-guideway seeds
  (each seed deflating the roots found before it at its point: identical magnets have
  double seeds), then from converged grid neighbours; on the full grid from the nearest
  coarse node's roots, the seeds again where a root of the node was not found; finally,
  wherever the certified count (``n_unstable``) reports more zeros in ``Re s > 0`` than were
  located, a deflated search from seeds just right of the axis at the curves' crossing
  frequencies and spread over ``Re s > 0``.

Only the seeds in ``Im s >= 0`` are run: the conjugate of each complex zero found is a zero
too and is added.  The result is NaN-padded, the modes of each point sorted by imaginary
then real part; ``located_unstable`` counts those in ``Re s > 0``.
"""

from __future__ import annotations

from typing import TypedDict, Unpack, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..compiled import interruptible
from ..model.cross import BeamCross
from ..model.magnets import ArrayCharacteristic
from .magnets import array_eigenvalues, state_matrix
from .numerics import Numerics

__all__ = ["CIRCLE", "COARSE_STEP", "MAX_POINT_SEARCHES", "PROBE_SIMPLE", "array_eigenvalues_plane",
           "kernel_pack", "located_unstable"]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]
#: the kernels' ``control = (tol, maxiter, zero_residual, off_axis)`` (`._array_kernels`)
Control = tuple[float, float, float, float]

#: stride of the coarse grid of the robust search
COARSE_STEP = 4
#: Newton iteration limit from a seed beside a branch point (the single magnet's)
BRANCH_MAXITER = 30.0
#: the branch-point seeds run on every this-th line of the coarse grid
BRANCH_STRIDE = 4
#: Newton iteration limit from a neighbour's or the coarse node's root
NEIGHBOUR_MAXITER = 8
#: the most points of a plane given the point search (`array_eigenvalues`, tens of ms each)
#: where the plane search located fewer zeros in ``Re s > 0`` than counted; the rest keep
#: what was located (``located_unstable`` below the count says so)
MAX_POINT_SEARCHES = 200
#: relative residual below which a point is a zero (as `hlstab.linear.magnets`)
ZERO_RESIDUAL = 1e-9


def located_unstable(eig: Complex) -> NDArray[np.int8]:
    """The located eigenvalues in ``Re s > 0`` per point."""
    return np.sum(np.isfinite(eig) & (eig.real > 0), axis=-1).astype(np.int8)


class PlaneHints(TypedDict, total=False):
    """Keyword options of `array_eigenvalues_plane`."""

    #: frequencies (rad/s) where the count's curves cross grid rows: seeds of the
    #: completeness search (`hlstab.linear.array_count.ArrayPlaneCount.crossing_omega`)
    crossing_omega: ArrayLike | None


def array_eigenvalues_plane(
    char: ArrayCharacteristic, kp: ArrayLike, kd: ArrayLike, numerics: Numerics | None = None,
    n_unstable: NDArray[np.int8] | None = None, **hints: Unpack[PlaneHints],
) -> Complex:
    """Zeros of ``chi`` at every point of the grid ``kp`` x ``kd`` (V/m, V s/m), shape
    ``(len(kd), len(kp), modes)``, NaN-padded (module docstring); ``n_unstable`` (the
    certified count, ``(len(kd), len(kp))``) drives the completeness search, whose seeds
    include the ``crossing_omega`` (rad/s) of the count."""
    num = numerics or Numerics()
    del hints  # the point search (`array_eigenvalues`) seeds itself
    kp = np.atleast_1d(np.asarray(kp, dtype=float))
    kd = np.atleast_1d(np.asarray(kd, dtype=float))
    KP, KD = np.meshgrid(kp, kd)
    if char.array.guideway.rational is not None or not char.array.guideway.has_cuts:
        roots = _state_roots(char, KP, KD)
        roots = np.where(np.abs(roots.imag) <= 1e-12 * np.abs(roots), roots.real + 0j, roots)
        return _sort(roots)
    arr = kernel_pack(char)
    # seeds of the rigid guideway (moved off the real axis) and roots of neighbours (not)
    control = (float(num.newton_tol), float(num.newton_maxiter), ZERO_RESIDUAL, 1.0)
    nb = (float(num.newton_tol), float(NEIGHBOUR_MAXITER), ZERO_RESIDUAL, 0.0)
    nb_seeds = (float(num.newton_tol), float(NEIGHBOUR_MAXITER), ZERO_RESIDUAL, 1.0)
    ci, cj = _coarse(kp.size), _coarse(kd.size)
    ckp, ckd = np.meshgrid(kp[ci], kd[cj])
    coarse = _robust(char, arr, (ckp.ravel(), ckd.ravel()), (control, nb), (cj.size, ci.size))
    if n_unstable is not None:  # complete the coarse nodes first: the full grid starts there
        ctarget = np.asarray(n_unstable)[np.ix_(cj, ci)]
        coarse = _complete(char, _sort(coarse).reshape(cj.size, ci.size, -1), (ckp, ckd),
                           ctarget, num).reshape(cj.size * ci.size, -1)
    # the full grid from the nearest coarse node's roots
    near_i = np.abs(np.arange(kp.size)[:, None] - ci[None, :]).argmin(axis=1)
    near_j = np.abs(np.arange(kd.size)[:, None] - cj[None, :]).argmin(axis=1)
    node = (near_j[:, None] * ci.size + near_i[None, :]).ravel()
    kp_f, kd_f = KP.ravel(), KD.ravel()
    coarse = _distinct(coarse)  # multiple zeros are one seed (their copies come last)
    start = _upper(_predict(arr, coarse, (ckp.ravel(), ckd.ravel()), node, (kp_f, kd_f)))
    found = _solve(arr, start, None, (kp_f, kd_f), nb)
    short = np.isfinite(found).sum(axis=1) < np.isfinite(coarse[node]).sum(axis=1)
    rows = np.nonzero(short)[0]
    if rows.size:
        seeds = _upper(_state_roots(char, kp_f[rows], kd_f[rows]))
        more = _solve(arr, seeds, found[rows], (kp_f[rows], kd_f[rows]), nb_seeds)
        found = _widen(found, rows, more)
    # one pass on the full grid (its points start next to roots already; a second pass found
    # next to nothing on the chart set)
    found = _from_neighbours(arr, found, (kp_f, kd_f), nb, (kd.size, kp.size, 1))
    eig = _sort(found).reshape(kd.size, kp.size, -1)
    if n_unstable is not None:
        eig = _complete(char, eig, (KP, KD), np.asarray(n_unstable), num)
    return eig


def _state_roots(char: ArrayCharacteristic, kp: ArrayLike, kd: ArrayLike) -> Complex:
    """The eigenvalues of the state matrices at the gains (the seeds; exact on a rational
    guideway)."""
    return np.asarray(np.linalg.eigvals(state_matrix(char, kp, kd)), dtype=np.complex128)


def _predict(
    arr: tuple[NDArray, ...], coarse: Complex, at: tuple[Float, Float], node: NDArray[np.intp],
    to: tuple[Float, Float],
) -> Complex:
    """The coarse roots moved to the fine points to first order in the gains (``ds/dK``,
    `._array_kernels.sensitivities`): Newton then needs about two steps instead of four.
    Real roots stay real; a prediction that is not finite falls back to the root itself."""
    from ._array_kernels import sensitivities

    flat = coarse.ravel()
    kp_c = np.repeat(at[0], coarse.shape[1])
    kd_c = np.repeat(at[1], coarse.shape[1])
    with interruptible():
        dp, dd = sensitivities(np.ascontiguousarray(flat), (kp_c, kd_c), arr)
    dp, dd = dp.reshape(coarse.shape), dd.reshape(coarse.shape)
    real = np.isfinite(coarse) & (coarse.imag == 0)
    dp = np.where(real, dp.real + 0j, dp)
    dd = np.where(real, dd.real + 0j, dd)
    step = (dp[node] * (to[0] - at[0][node])[:, None] + dd[node] * (to[1] - at[1][node])[:, None])
    pred = coarse[node] + step
    return np.where(np.isfinite(pred), pred, coarse[node])


def kernel_pack(char: ArrayCharacteristic) -> tuple[NDArray, ...]:
    """The kernels' ``arr`` pack of ``char`` on the beam (`._array_kernels` module docstring)."""
    gw = cast(BeamCross, char.array.guideway)  # the only guideway with cuts
    prm = gw.beam.kernel_parameters(char.v)
    st = char.steady
    scal = np.array([char.array.a, float(char.rank), char.det_Q])
    return (prm, np.ascontiguousarray(char.array.offsets), np.ascontiguousarray(char.Q.T),
            np.ascontiguousarray(char.S), np.ascontiguousarray(st.b),
            np.ascontiguousarray(st.Kp_min), scal)


def _solve(
    arr: tuple[NDArray, ...], seeds: Complex, known: Complex | None, gains: tuple[Float, Float],
    control: Control,
) -> Complex:
    from ._array_kernels import solve_points

    kn = np.zeros((seeds.shape[0], 0), dtype=np.complex128) if known is None else known
    with interruptible():
        out = solve_points(np.ascontiguousarray(seeds, dtype=np.complex128),
                           np.ascontiguousarray(kn, dtype=np.complex128),
                           (np.ascontiguousarray(gains[0]), np.ascontiguousarray(gains[1])),
                           arr, control)
    return _compact(np.asarray(out))


def _compact(roots: Complex) -> Complex:
    """The finite roots of each row first, the columns that are NaN everywhere dropped."""
    order = np.argsort(~np.isfinite(roots), axis=1, kind="stable")
    out = np.take_along_axis(roots, order, axis=1)
    keep = np.asarray(np.isfinite(out).any(axis=0))
    keep[0] = True
    return out[:, keep]


def _coarse(n: int) -> NDArray[np.intp]:
    return _every(n, COARSE_STEP)


def _every(n: int, step: int) -> NDArray[np.intp]:
    """Every ``step``-th index of ``n`` and the last."""
    idx = np.arange(0, n, step)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def _upper(roots: Complex) -> Complex:
    """The roots in ``Im s >= 0`` (others NaN), the finite ones first."""
    up = np.where(np.isfinite(roots) & (roots.imag >= 0), roots, np.nan + 0j)
    order = np.argsort(~np.isfinite(up), axis=1, kind="stable")
    out = np.take_along_axis(up, order, axis=1)
    keep = np.isfinite(out).any(axis=0)
    return out[:, keep] if keep.any() else out[:, :1]


def _widen(found: Complex, rows: NDArray[np.intp], more: Complex) -> Complex:
    """``found`` with the distinct roots of ``more`` added at ``rows`` (columns grown)."""
    merged = _distinct(np.concatenate([found[rows], more], axis=1))
    width = max(found.shape[1], int(np.isfinite(merged).sum(axis=1).max(initial=0)))
    out = np.full((found.shape[0], width), np.nan + 0j)
    out[:, : found.shape[1]] = found
    out[rows] = np.nan
    k = min(width, merged.shape[1])
    out[rows, :k] = merged[:, :k]
    return out


def _distinct(roots: Complex) -> Complex:
    """Rows of roots with later duplicates (1e-7 relative) removed, the finite first."""
    d = np.abs(roots[:, :, None] - roots[:, None, :]) / (np.abs(roots)[:, :, None] + 1e-9)
    earlier = np.tril(np.ones((roots.shape[1],) * 2, dtype=bool), -1)
    with np.errstate(invalid="ignore"):
        dup = (earlier[None] & (d < 1e-7)).any(axis=2)
    out = np.where(dup, np.nan + 0j, roots)
    order = np.argsort(~np.isfinite(out), axis=1, kind="stable")
    return np.take_along_axis(out, order, axis=1)


def _sort(roots: Complex) -> Complex:
    """Each point's roots sorted by imaginary then real part, NaN last; all-NaN columns
    dropped."""
    flat = roots.reshape(-1, roots.shape[-1])
    fin = np.isfinite(flat)
    im = np.where(fin, np.round(flat.imag, 9), np.inf)
    re = np.where(fin, flat.real, np.inf)
    order = np.lexsort((re, im), axis=-1)
    out = np.take_along_axis(flat, order, axis=1)
    keep = np.isfinite(out).any(axis=0)
    out = out[:, keep] if keep.any() else out[:, :1]
    return out.reshape(roots.shape[:-1] + (out.shape[1],))


def _robust(
    char: ArrayCharacteristic, arr: tuple[NDArray, ...], gains: tuple[Float, Float],
    controls: tuple[Control, Control], shape: tuple[int, int],
) -> Complex:
    """The coarse grid: the seeds at every point, then roots carried from grid neighbours
    (`_from_neighbours`)."""
    control, nb = controls
    kp, kd = gains
    seeds = _upper(_state_roots(char, kp, kd))
    found = _solve(arr, seeds, None, gains, control)
    # points short of the vehicle modes: seeds beside the branch points (zeros near the start
    # of a cut are hard to reach from far away), as the single magnet's search does, on every
    # BRANCH_STRIDE-th coarse line (the neighbour passes carry what they find)
    nj, ni = shape
    sparse = np.zeros((nj, ni), dtype=bool)
    sparse[_every(nj, BRANCH_STRIDE)[:, None], _every(ni, BRANCH_STRIDE)[None, :]] = True
    short = np.nonzero((np.isfinite(found).sum(axis=1) < char.order) & sparse.ravel())[0]
    bps = _branch_seeds(char, 4.0 * float(np.nanmax(np.abs(seeds))) + 10.0)
    if short.size and bps.size:
        more = _solve(arr, np.broadcast_to(bps, (short.size, bps.size)), found[short],
                      (kp[short], kd[short]), (control[0], BRANCH_MAXITER, control[2], 0.0))
        found = _widen(found, short, more)
    return _from_neighbours(arr, found, gains, nb, (*shape, 3))


def _branch_seeds(char: ArrayCharacteristic, reach: float) -> Complex:
    """Seeds beside the beam's branch points in ``Im s > 0`` with ``|s| < reach`` (the
    single magnet's, `hlstab.linear.eigenvalues`)."""
    gw = cast(BeamCross, char.array.guideway)
    if char.v == 0:
        return np.empty(0, dtype=np.complex128)
    bp = np.asarray(gw.beam.branch_points(char.v), dtype=np.complex128)
    bp = bp[(bp.imag > 0) & (np.abs(bp) < reach)]
    offsets = np.array([d * np.exp(1j * th) for d in (1.5, 4.0)
                        for th in (0.0, -np.pi / 4, -np.pi / 2, np.pi / 4)])
    return np.asarray((bp[:, None] + offsets[None, :]).ravel(), dtype=np.complex128)


def _from_neighbours(
    arr: tuple[NDArray, ...], found: Complex, gains: tuple[Float, Float],
    nb: Control, grid: tuple[int, int, int],
) -> Complex:
    """Roots carried from grid neighbours (``grid = (rows, columns, passes)``, each pass over
    the four directions) to the points that have fewer than a neighbour."""
    kp, kd = gains
    nj, ni, passes = grid
    for _ in range(passes):
        before = int(np.isfinite(found).sum())
        for axis, shift in ((0, 1), (0, -1), (1, 1), (1, -1)):
            rolled = np.roll(found.reshape(nj, ni, -1), shift, axis=axis)
            edge = [slice(None)] * 3
            edge[axis] = 0 if shift == 1 else -1  # type: ignore[call-overload]
            rolled[tuple(edge)] = np.nan
            nbr = rolled.reshape(nj * ni, -1)
            rows = np.nonzero(np.isfinite(nbr).sum(axis=1) > np.isfinite(found).sum(axis=1))[0]
            if rows.size:
                more = _solve(arr, _upper(nbr[rows]), found[rows], (kp[rows], kd[rows]), nb)
                found = _widen(found, rows, more)
        if int(np.isfinite(found).sum()) == before:
            break
    return found


#: points on the small circle of the multiplicity test: a double zero (two identical
#: magnets) turns the phase by 0.63 rad a step, below the pi/4 the test needs; a triple one
#: is not resolved (multiplicity 1: the point search then runs there)
CIRCLE = 20
#: a zero whose probe (`._array_kernels.probes`: ``rho chi'/chi`` at ``r + rho``) is within
#: this of 1 is taken as simple and not wound: a second zero within ``rho`` adds more than
#: 1/2 to the probe, a zero beyond ``3 rho`` (the radius is at most a third of the distance
#: to the nearest located root) at most 1/2.  A search decision, not a certificate: a
#: multiple zero taken as simple leaves fewer zeros located than counted, and the point
#: search of `_complete` takes the point up
PROBE_SIMPLE = 0.25


def _repeat_multiple(
    char: ArrayCharacteristic, eig: Complex, grid: tuple[Float, Float], where: NDArray[np.bool_],
) -> Complex:
    """The located zeros in ``Re s > 0`` at the points ``where`` repeated by their
    multiplicity: the winding number of ``chi`` on a circle of radius ``1e-6 (|r| + 1)`` (at
    most a third of the distance to the point's nearest other root) about each, where every
    phase step is below ``pi/4`` (`hlstab.linear.magnets.multiplicities`, batched), for the
    zeros whose probe is not that of a simple zero (``PROBE_SIMPLE``).  Identical magnets
    have double zeros that Newton finds once."""
    KP, KD = grid
    jj, ii = np.nonzero(where)
    roots = eig[jj, ii]  # (P, modes)
    dist = np.abs(roots[:, :, None] - roots[:, None, :])
    dist = np.where(np.eye(roots.shape[1], dtype=bool)[None] | ~np.isfinite(dist), np.inf, dist)
    pick = np.isfinite(roots) & (roots.real > 0)
    p, k = np.nonzero(pick)
    if p.size == 0:
        return eig
    r = roots[p, k]
    radius = np.minimum(1e-6 * (np.abs(r) + 1.0), dist[p, k].min(axis=1) / 3.0)
    from ._array_kernels import probes, windings

    at = (np.ascontiguousarray(KP[jj[p], ii[p]]), np.ascontiguousarray(KD[jj[p], ii[p]]))
    pack = kernel_pack(char)
    with interruptible():
        probe = probes(np.ascontiguousarray(r), np.ascontiguousarray(radius), at, pack)
    # a probe within PROBE_SIMPLE of 1: a simple zero; the others are wound
    wind = np.ones(r.size, dtype=np.int64)
    test = np.nonzero(~(np.abs(probe - 1.0) < PROBE_SIMPLE))[0]
    if test.size:
        with interruptible():
            wind[test] = windings(np.ascontiguousarray(r[test]), np.ascontiguousarray(radius[test]),
                                  (at[0][test], at[1][test]), pack, CIRCLE)
    mult = np.where(wind >= 1, wind, 1)
    extra = np.zeros(roots.shape[0], dtype=int)
    np.add.at(extra, p, mult - 1)
    if not extra.any():
        return eig
    width = int(np.isfinite(roots).sum(axis=1).max()) + int(extra.max())
    flat = eig.reshape(-1, eig.shape[-1])
    out = np.full((flat.shape[0], max(width, flat.shape[1])), np.nan + 0j)
    out[:, : flat.shape[1]] = flat
    rows = jj * eig.shape[1] + ii
    for q in np.nonzero(mult > 1)[0]:  # the few multiple zeros: append the copies
        row = rows[p[q]]
        free = np.nonzero(~np.isfinite(out[row]))[0]
        out[row, free[: mult[q] - 1]] = r[q]
    return _sort(out).reshape(eig.shape[:2] + (-1,))


def _complete(
    char: ArrayCharacteristic, eig: Complex, grid: tuple[Float, Float], target: NDArray,
    num: Numerics,
) -> Complex:
    """Where the count reports more zeros in ``Re s > 0`` than were located, the point's
    own search (`hlstab.linear.magnets.array_eigenvalues`: seeds, doubled seeds deflated,
    multiplicities by winding, the deflated search right of the axis); a point where that
    finds fewer keeps them (``located_unstable`` then says so)."""
    KP, KD = grid
    t = target.astype(int)
    miss = (t >= 0) & (t > located_unstable(eig))
    if not miss.any():
        return eig
    eig = _repeat_multiple(char, eig, (KP, KD), miss)
    miss = (t >= 0) & (t > located_unstable(eig))
    if not miss.any():
        return eig
    jj, ii = np.nonzero(miss)
    jj, ii = jj[:MAX_POINT_SEARCHES], ii[:MAX_POINT_SEARCHES]
    if jj.size == 0:
        return eig
    flat = eig.reshape(-1, eig.shape[-1])
    rows = jj * eig.shape[1] + ii
    found = [array_eigenvalues(char, float(KP[j, i]), float(KD[j, i]), int(t[j, i]), num)[0]
             for j, i in zip(jj, ii, strict=True)]  # the few points the plane search missed
    width = max(flat.shape[1], max(f.size for f in found))
    more = np.full((rows.size, width), np.nan + 0j)
    for r, f in enumerate(found):
        more[r, : f.size] = f
    out = np.full((flat.shape[0], width), np.nan + 0j)
    out[:, : flat.shape[1]] = flat
    out[rows] = more
    return _sort(out).reshape(eig.shape[:2] + (-1,))
