"""Eigenvalues: the zeros of ``chi`` on the physical sheet (docs/model.md sections 5-7).

Zeros of ``chi`` on the physical sheet by vectorised Newton iteration with the
analytic derivative, seeded from the rigid-guideway cubic, then from grid
neighbours, and finally by a deflated search until the located right-half-plane
zeros agree with the count (`hlstab.linear.counting`).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import NamedTuple, TypedDict, Unpack

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..compiled import interruptible
from ..model.characteristic import Characteristic
from ..model.guideway import WaveModel, match_roots
from .counting import CountResult, GainPlane
from .numerics import Numerics

#: run the beam's Newton iteration in the compiled kernels (`._kernels`, numba) when
#: numba can be imported; False (or no numba) runs the vectorised numpy iteration below
USE_COMPILED = True
_KERNELS: list[ModuleType | None] = []  # the imported kernels module (or None), once


def _compiled_kernels() -> ModuleType | None:
    """The compiled kernels, imported on first use (numba's import costs ~0.5 s, which
    verdicts-only runs and ``import hlstab`` should not pay); None without numba."""
    if not USE_COMPILED:
        return None
    if not _KERNELS:
        try:
            from . import _kernels
        except ImportError:  # pragma: no cover - numba is a dependency
            _KERNELS.append(None)
        else:
            _KERNELS.append(_kernels)
    return _KERNELS[0]

__all__ = ["eigenvalues_gain_plane", "refine_roots", "sheet_residual", "vehicle_eigenvalues"]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

# --------------------------------------------------------------------------- eigenvalues

#: relative residual |chi| / sum|terms| below which a point is a zero of chi
ZERO_RESIDUAL = 1e-9
#: extra eigenvalue slots (beyond the vehicle modes) for further zeros of the sheet
EXTRA_SLOTS = 2


def sheet_residual(char: Characteristic, s: Complex, Kp: ArrayLike, Kd: ArrayLike) -> Float:
    """``|chi(s)| / term_scale`` on the physical sheet (0 at a zero; see
    `Characteristic.term_scale`)."""
    s = np.asarray(s, dtype=np.complex128)
    return np.abs(char(s, Kp, Kd)) / char.term_scale(s, Kp, Kd)


class NewtonOptions(TypedDict, total=False):
    """Keyword options of `refine_roots`."""

    #: relative step tolerance (default 1e-11)
    tol: float
    #: iteration limit (default 60)
    maxiter: int
    #: roots already found, shape ``s0.shape + (m,)``, NaN-padded (default none)
    known: Complex | None
    #: the first Newton iteration at seeds that many points share, as ``(states, row)``:
    #: ``states`` from `seed_states`, ``row`` (shape ``s0.shape``) each seed's row
    #: there (default: evaluated at every seed)
    seed_states: tuple[SeedStates, NDArray[np.intp]] | None


class SeedStates(NamedTuple):
    """The compiled kernel's first Newton iteration at shared seeds (`seed_states`):
    ``states`` rows ``(kappa_1..4, A, dA/ds, B, dB/ds)`` (the beam's wavenumbers tracked to
    the seed and ``chi``'s parts there), ``labels`` the wavenumbers in ``Im kappa > 0``."""

    states: Complex
    labels: NDArray[np.bool_]


@dataclass(frozen=True)
class _Points:
    """The flattened Newton problem: seeds ``s``, gains ``p = Kp - Kp_min`` and ``d``,
    known roots ``kn`` (rows, NaN-padded) or None, the seeds' first iteration ``first =
    (states, row)`` or None."""

    s: Complex
    p: Float
    d: Float
    kn: Complex | None
    first: tuple[SeedStates, NDArray[np.intp]] | None = None


def refine_roots(
    char: Characteristic, s0: ArrayLike, Kp: ArrayLike, Kd: ArrayLike,
    **options: Unpack[NewtonOptions],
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

    ``seed_states = (states, row)`` (`seed_states` at seeds that many points share,
    and each seed's row there) saves solving the beam's quartic and evaluating the first
    iteration at every seed (the compiled kernel uses them; the result is the same bits).
    ``known`` (shape ``s0.shape + (m,)``, NaN-padded) holds roots already found:
    they are deflated while fewer than ``char.order`` are known (so that the
    deflated function still grows at infinity) and converging onto one of them
    is rejected.  ``tol`` is the relative step tolerance (1e-11), ``maxiter`` the
    iteration limit (60).  Returns the roots and the mask of accepted ones.
    """
    tol = float(options.get("tol", 1e-11))
    maxiter = int(options.get("maxiter", 60))
    known = options.get("known")
    s = np.array(s0, dtype=np.complex128, copy=True)
    shape = s.shape
    s = s.ravel()
    p = np.broadcast_to(np.asarray(Kp, dtype=float) - char.p_offset, shape).ravel()
    d = np.broadcast_to(np.asarray(Kd, dtype=float), shape).ravel()
    kn = None if known is None else np.asarray(known).reshape(s.size, -1)
    first = options.get("seed_states")
    if first is not None:
        first = (first[0], np.asarray(first[1]).ravel())
    pts = _Points(s, p, d, kn, first)
    kernels = _compiled_kernels() if char.guideway.kernel_parameters(char.v) is not None else None
    if kernels is not None:
        out, good = _refine_compiled(kernels, char, pts, tol, maxiter)
    else:
        out, good = _refine_numpy(char, pts, tol, maxiter)
    return out.reshape(shape), good.reshape(shape)


def _refine_numpy(
    char: Characteristic, pts: _Points, tol: float, maxiter: int,
) -> tuple[Complex, NDArray[np.bool_]]:
    """`refine_roots` by the vectorised numpy iteration (every guideway)."""
    s, kn = pts.s, pts.kn  # s is refine_roots' own copy: updated in place
    alive = np.isfinite(s)
    done = ~alive
    gw = char.guideway
    waves = gw.wave_model()
    kappa = upper = None
    if waves is not None:
        kappa = np.full((s.size, 4), np.nan + 0j)
        upper = np.zeros((s.size, 4), dtype=bool)
        ia = np.nonzero(alive)[0]
        kappa[ia] = waves.wavenumbers(s[ia], char.v)
        upper[ia] = kappa[ia].imag > 0
    for _ in range(maxiter):
        idx = np.nonzero(~done)[0]
        if idx.size == 0:
            break
        sa = s[idx]
        if waves is not None and kappa is not None and upper is not None:
            k_new = _track_wavenumbers(waves, kappa[idx], sa, char.v)
            kappa[idx] = k_new
            G, dG = waves.receptance_from_wavenumbers(k_new, sa, char.v, derivative=True,
                                                   upper=upper[idx])
        else:
            G, dG = gw.receptance_and_derivative(sa, char.v)
        step, chi = _numpy_step(char, sa, (pts.p[idx], pts.d[idx]), (G, dG),
                                None if kn is None else kn[idx])
        s[idx] = sa - step
        small = np.abs(step) <= tol * np.maximum(np.abs(sa), 1e-3)
        done[idx[small | ~np.isfinite(s[idx]) | (chi == 0)]] = True
    ok = np.isfinite(s) & alive & done
    if ok.any():
        _reject(char, pts, ok)
    s = np.where(ok, s, np.nan + 0j)
    return s, ok


def _numpy_step(
    char: Characteristic, sa: Complex, gains: tuple[Float, Float],
    receptance: tuple[Complex, Complex | None], r: Complex | None,
) -> tuple[Complex, Complex]:
    """One (deflated, limited) Newton step at the live points ``sa`` (``receptance = (G0hat,
    dG0hat/ds)`` there, ``r`` the known roots or None), and ``chi`` there."""
    A, dA, B, dB = char.assemble(sa, *receptance)
    assert dA is not None and dB is not None
    pa, da = gains
    chi = A + (pa + da * sa) * B
    dchi = dA + da * B + (pa + da * sa) * dB
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = dchi / chi
        if r is not None:
            # deflate the known roots, but only while the deflated function still grows
            # at infinity (fewer known roots than the order of chi): otherwise Newton
            # runs off to infinity, and known roots are only rejected as duplicates
            use = (np.isfinite(r).sum(axis=-1) < char.order)[:, None]
            ratio = ratio - np.nansum(np.where(use, 1.0 / (sa[:, None] - r), np.nan), axis=-1)
        step = 1.0 / ratio
    step = np.where(np.isfinite(step), step, 0.0)
    limit = 0.3 * (np.abs(sa) + 10.0)
    big = np.abs(step) > limit
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.where(big, step * limit / np.abs(step), step)
    return step, chi


def _reject(char: Characteristic, pts: _Points, ok: NDArray[np.bool_]) -> None:
    """Clear ``ok`` (in place) where the converged ``pts.s`` is no zero of the physical
    sheet or duplicates a known root."""
    s, kn = pts.s, pts.kn
    io = np.nonzero(ok)[0]
    good = sheet_residual(char, s[io], pts.p[io] + char.p_offset, pts.d[io]) <= ZERO_RESIDUAL
    if kn is not None:
        with np.errstate(invalid="ignore"):
            dist = np.abs(s[io][:, None] - kn[io]) / (np.abs(s[io][:, None]) + 1e-9)
        near = np.min(np.where(np.isfinite(dist), dist, np.inf), axis=-1)
        good &= ~(near < 1e-7)
    ok[io[~good]] = False


def _beam_pack(char: Characteristic) -> tuple[Float, Float, Complex, Complex]:
    """The compiled kernels' ``beam = (prm, chp, a_poly, da_poly)`` (see `._kernels`)."""
    chp = np.array([char.M, char.beta, char.p_offset])
    a_poly = np.asarray(char.a_poly, dtype=np.complex128)
    da_poly = np.asarray(np.polyder(char.a_poly) if a_poly.size > 1 else [0.0], dtype=np.complex128)
    prm = char.guideway.kernel_parameters(char.v)
    assert prm is not None  # only called where the guideway has a compiled kernel
    return prm, chp, a_poly, da_poly


def seed_states(char: Characteristic, s: Complex) -> SeedStates | None:
    """The first Newton iteration at the seeds ``s`` (flattened, in C order; NaN rows where
    ``s`` is not finite) for `refine_roots`' ``seed_states``, or None where the
    compiled kernel does not run (other guideways, no numba)."""
    kernels = _compiled_kernels() if char.guideway.kernel_parameters(char.v) is not None else None
    if kernels is None:
        return None
    flat = np.ascontiguousarray(np.asarray(s, dtype=np.complex128).ravel())
    with interruptible():
        states, labels = kernels.seed_states(flat, _beam_pack(char))
    return SeedStates(states, labels)


def _refine_compiled(
    kernels: ModuleType, char: Characteristic, pts: _Points, tol: float, maxiter: int,
) -> tuple[Complex, NDArray[np.bool_]]:
    """`refine_roots` for the beam by the compiled per-point kernel."""
    kn = pts.kn
    known = np.empty((pts.s.size, 0), dtype=np.complex128) if kn is None else np.ascontiguousarray(
        kn, dtype=np.complex128)
    if pts.first is None:
        states = np.empty((0, 8), dtype=np.complex128)
        labels = np.empty((0, 4), dtype=np.bool_)
        row = np.empty(0, dtype=np.intp)
    else:
        (states, labels), row = pts.first[0], np.ascontiguousarray(pts.first[1], dtype=np.intp)
    with interruptible():  # Ctrl-C inside the kernel stays a KeyboardInterrupt
        out, ok, _ = kernels.refine_beam(
            (np.ascontiguousarray(pts.s), states, labels, row),
            (np.ascontiguousarray(pts.p), np.ascontiguousarray(pts.d)),
            known, _beam_pack(char),
            (float(char.order), float(tol), int(maxiter), ZERO_RESIDUAL))
    return out, ok


def _track_wavenumbers(beam: WaveModel, previous: Complex, s: Complex, v: float) -> Complex:
    """The four wavenumbers at ``s``, continued from ``previous`` (roots at a nearby point).

    Newton-polishes the previous roots (cheap, and continuous by construction);
    where that does not give four distinct accurate roots, solves afresh and
    matches the new roots to the previous ones.
    """
    k = beam.polish_wavenumbers(previous, s, v, steps=4)
    lam = beam.wavenumber_scale
    x = k / lam
    P, Q, R = beam.scaled_coefficients(s, v)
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
    if not char.guideway.has_cuts or char.v == 0:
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
        g0 = complex(char.guideway.receptance(0.0, char.v)).real
        if g0 > 0:  # a flexible guideway (the beam): the mass on its static stiffness
            # 1 + M s^2 G0hat(0) = 0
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
    return _sort_modes(np.asarray(np.linalg.eigvals(comp), dtype=np.complex128))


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
    cols = np.arange(out.shape[1])[slots or slice(None)]
    # the compiled merge where the kernels are loaded already (a beam's search loads them
    # first): the same result, and other guideways do not pay numba's start-up for it
    kernels = _KERNELS[0] if _KERNELS and USE_COMPILED else None
    if kernels is not None and out.dtype == np.complex128 and new.dtype == np.complex128:
        kernels.merge_distinct(out, np.ascontiguousarray(new), cols)
        return out
    for j in range(new.shape[1]):
        rows = np.nonzero(np.isfinite(new[:, j]))[0]  # the work is on these rows only
        if rows.size == 0:
            continue
        cand, have = new[rows, j], out[rows]
        with np.errstate(invalid="ignore"):
            dist = np.abs(have - cand[:, None]) / (np.abs(cand[:, None]) + 1e-6)
        dup = np.min(np.where(np.isfinite(dist), dist, np.inf), axis=1) < 1e-7
        free = ~np.isfinite(have[:, cols])
        take = ~dup & free.any(axis=1)
        if not take.any():
            continue
        out[rows[take], cols[np.argmax(free[take], axis=1)]] = cand[take]
    return out


class PlaneHints(TypedDict, total=False):
    """Keyword options of `eigenvalues_gain_plane` (each None by default)."""

    #: the certified count of zeros in ``Re s > 0`` at every grid point
    n_unstable: NDArray[np.int8] | None
    #: the eigenvalues at the previous speed, same shape as the result
    previous: Complex | None
    #: the count's full result (crossing frequencies seed the completeness search)
    count: CountResult | None


class _Search(NamedTuple):
    """What every step of the plane's search needs: the characteristic and the numerics."""

    char: Characteristic
    num: Numerics


def eigenvalues_gain_plane(
    char: Characteristic,
    plane: GainPlane,
    numerics: Numerics | None = None,
    **hints: Unpack[PlaneHints],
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
    num = numerics or Numerics()
    n_unstable, previous = hints.get("n_unstable"), hints.get("previous")
    ctx = _Search(char, num)
    KP, KD = np.meshgrid(plane.kp, plane.kd)
    kp_f, kd_f = KP.ravel(), KD.ravel()
    coarse_to_fine = (char.guideway.has_cuts
                      and min(plane.kp.size, plane.kd.size) > 4 * COARSE_STEP)
    if coarse_to_fine:  # the seeds are needed on the coarse grid (and at a few leftovers) only
        m = _rigid_seeds(char, kp_f[:1], kd_f[:1]).shape[1]
        roots = _coarse_to_fine(char, plane, m, num, previous)
    else:
        seeds = _rigid_seeds(char, kp_f, kd_f)
        m = seeds.shape[1]
        if not char.guideway.has_cuts:
            roots = seeds  # rigid: the cubic; lumped: the exact polynomial roots
        else:
            roots = _newton_modes(ctx, seeds, (kp_f, kd_f), previous, plane)
    roots = np.concatenate([_sort_modes(roots[:, :m]), _sort_modes(roots[:, m:])], axis=1)
    eig = roots.reshape(KP.shape + (roots.shape[1],))
    agree = np.ones(KP.shape, dtype=bool)
    if n_unstable is not None:
        eig, agree = _complete_rhp(ctx, eig, (KP, KD), (n_unstable, hints.get("count")), m)
    return eig, agree


#: Newton iteration limit from a grid neighbour's root (one grid line away): such a run
#: converges in a few steps or not at all. On the published chart set every success took at
#: most 5 steps, and every failure (about 51,000, near the branch points, where the iterates
#: oscillate about a cut) ran to the former limit of 30: 14 % of all Newton steps
NEIGHBOUR_MAXITER = 10

#: stride of the coarse grid on which the robust (expensive) root search runs
COARSE_STEP = 4


def _coarse_indices(n: int) -> NDArray[np.intp]:
    idx = np.arange(0, n, COARSE_STEP)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def _coarse_to_fine(
    char: Characteristic, plane: GainPlane, m: int, num: Numerics, previous: Complex | None,
) -> Complex:
    """Robust search on every ``COARSE_STEP``-th grid line, then Newton on the full grid
    from the nearest coarse node's roots; leftovers fall back to the robust search
    (``m`` vehicle modes, from the rigid-guideway seeds)."""
    nkd, nkp = plane.kd.size, plane.kp.size
    ci, cj = _coarse_indices(nkp), _coarse_indices(nkd)
    coarse = GainPlane(plane.kp[ci], plane.kd[cj])
    ckp, ckd = np.meshgrid(coarse.kp, coarse.kd)
    cseeds = _rigid_seeds(char, ckp.ravel(), ckd.ravel())
    cprev = None
    if previous is not None:
        cprev = previous[np.ix_(cj, ci)].reshape(cj.size * ci.size, -1)
    croots = _newton_modes(_Search(char, num), cseeds, (ckp.ravel(), ckd.ravel()), cprev, coarse)
    total = croots.shape[1]
    croots = croots.reshape(cj.size, ci.size, total)
    # nearest coarse node of every fine index
    near_i = np.abs(np.arange(nkp)[:, None] - ci[None, :]).argmin(axis=1)
    near_j = np.abs(np.arange(nkd)[:, None] - cj[None, :]).argmin(axis=1)
    start = croots[near_j[:, None], near_i[None, :]].reshape(nkd * nkp, total)
    # the first Newton iteration at the coarse roots, evaluated once (each seeds about
    # COARSE_STEP**2 points): the wavenumbers there and chi's parts
    cstates = seed_states(char, croots)
    node = near_j[:, None] * ci.size + near_i[None, :]  # fine point -> its coarse node
    seed_rows = (node.reshape(-1, 1) * total + np.arange(total)).reshape(-1)
    first = None if cstates is None else (cstates, seed_rows)
    KP, KD = np.meshgrid(plane.kp, plane.kd)
    kp_f, kd_f = KP.ravel(), KD.ravel()
    s, ok = refine_roots(char, start, kp_f[:, None], kd_f[:, None], tol=num.newton_tol,
                         maxiter=num.newton_maxiter, seed_states=first)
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
        seeds = _rigid_seeds(char, kp_f[rows], kd_f[rows])
        again = _newton_modes(_Search(char, num), seeds, (kp_f[rows], kd_f[rows]), found[rows], sub)
        found[rows] = _merge_distinct(found[rows], again[:, :m], slice(0, m))
    return found


def _newton_modes(
    ctx: _Search, seeds: Complex, gains: tuple[Float, Float], previous: Complex | None,
    plane: GainPlane,
) -> Complex:
    """The vehicle modes (and further zeros) at the points ``gains = (kp, kd)`` from the
    rigid-guideway ``seeds``, the ``previous`` speed's roots, grid neighbours (when the
    points are the whole ``plane``) and seeds beside the branch points."""
    char, num = ctx
    kp, kd = gains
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
                found[rows] = _merge_distinct(found[rows], newton(rows, cand, NEIGHBOUR_MAXITER),
                                              vehicle)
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
    ctx: _Search, eig: Complex, grid: tuple[Float, Float],
    counted: tuple[NDArray[np.int8], CountResult | None], m: int,
) -> tuple[Complex, NDArray[np.bool_]]:
    """Locate right-half-plane zeros that the count reports but continuation missed.

    Deflated Newton from seeds just right of the axis at the crossing
    frequencies of the D-decomposition and from a spread in ``Re s > 0``
    (``grid = (KP, KD)``, ``counted = (n_unstable, count)``).
    """
    char, num = ctx
    KP, KD = grid
    n_unstable, count = counted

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
