"""Compiled (numba) Newton iteration on ``chi`` of several magnets on the beam (docs/model.md
sections 5, 6 and 14), point by point.

The same arithmetic as `hlstab.model.magnets.ArrayCharacteristic` (``chi = det(Q) det(P + R
diag(k))``, ``chi'/chi = tr(A^-1 A')``) and `hlstab.model.cross` (the cross receptance by
residues over the four wavenumbers, which do not depend on the offset), with the wavenumbers
carried along each Newton path by the single magnet's kernels (`._kernels`): the residues of
the roots that were in ``Im kappa > 0`` at the seed are summed for ``x >= 0``, the others
for ``x < 0`` (the analytic continuation from the seed).  A converged point is accepted
where it is a zero of the physical sheet (``|chi|`` below ``zero_residual`` of the size of
its expansion in the gains, with the sheet's own labels) and not a root already known.

Packs: ``arr = (prm, offsets, Qt, S, bvec, kpm, scal)`` with ``prm`` the beam's kernel
parameters, ``offsets`` (N, N) ``x_n - x_m``, ``Qt`` the reduction's ``Q^T``, ``S`` the
inverse masses, ``bvec`` and ``kpm`` per magnet, ``scal = (a, rank, det Q)``;
``control = (tol, maxiter, zero_residual, off_axis)``: ``off_axis`` moves real seeds
(the rigid guideway's) off the real axis, from which Newton cannot reach a complex pair.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from ._kernels import cdiv, cisfinite, cmag, fresh_labelled, fresh_wavenumbers, track_wavenumbers

__all__ = ["probes", "sensitivities", "solve_points", "windings"]

Pack = tuple[Any, ...]

_jit = njit(cache=True, error_model="numpy", nogil=True)

#: relative step tolerance at a multiple zero (located to about sqrt(eps) = 1.5e-8 only)
MULTIPLE_TOL = 1e-7
#: a wavenumber this close to the real axis (relative) decides its sheet afresh
SHEET_MARGIN = 1e-9
#: plain Newton steps after a multiple-zero convergence (`_polish_simple`)
POLISH_STEPS = 8
#: a first step ratio within this of 1/2, close to the zero, is taken as a double zero
EARLY_DOUBLE = 0.05


@_jit
def _receptance_matrix(s: complex, sheet: Pack, arr: Pack, out: np.ndarray,
                       derivative: bool) -> None:
    """``G(x_n - x_m, s)`` into ``out[0]`` (and ``dG/ds`` into ``out[1]``) by residues
    (`hlstab.model.cross.cross_receptance_and_derivative`) over the wavenumbers ``sheet =
    (kappa, upper, tmp)`` (``tmp`` a (3, 4) scratch)."""
    kappa, upper, tmp = sheet
    prm, offsets = arr[0], arr[1]
    EI, rho, c_d, v = prm[0], prm[1], prm[3], prm[4]
    n = offsets.shape[0]
    inv, dk, dkk = tmp[0], tmp[1], tmp[2]
    D_ks = -2j * rho * v
    for j in range(4):
        k = kappa[j]
        dD = 4.0 * EI * k * k * k - 2.0 * rho * v * v * k - 1j * v * (2.0 * rho * s + c_d)
        inv[j] = cdiv(1.0, dD)
        if derivative:
            # d/ds of exp(i kappa x) / D_kappa = exp(i kappa x) (x dk[j] + dkk[j]) with these
            # two per-root factors (the kappa_s and D_kappa,kappa terms gathered)
            kappa_s = -(2.0 * rho * (s - 1j * k * v) + c_d) * inv[j]
            inv2 = inv[j] * inv[j]
            dk[j] = 1j * inv[j] * kappa_s
            dkk[j] = -(12.0 * EI * k * k - 2.0 * rho * v * v) * inv2 * kappa_s - D_ks * inv2
    for a in range(n):
        for c in range(n):
            x = offsets[a, c]
            ahead = x >= 0
            g = 0j
            dg = 0j
            for j in range(4):
                if upper[j] != ahead:
                    continue
                ex = np.exp(1j * kappa[j] * x) if x != 0 else 1.0 + 0j
                g += ex * inv[j]
                if derivative:
                    dg += ex * (x * dk[j] + dkk[j])
            sign = 1j if ahead else -1j
            out[0, a, c] = sign * g
            if derivative:
                out[1, a, c] = sign * dg


@_jit
def _pieces(s: complex, G: np.ndarray, arr: Pack, work: np.ndarray, derivative: bool) -> None:
    """``P``, ``R`` (and ``dP``, ``dR``) of `ArrayCharacteristic` into ``work[0:4]`` from
    ``G = work[4]`` (and ``dG = work[5]``)."""
    Qt, S, scal = arr[2], arr[3], arr[6]
    a, r = scal[0], int(scal[1])
    n = Qt.shape[0]
    s2 = s * s
    for i in range(n):
        for c in range(n):
            acc = 0j
            dacc = 0j
            for k in range(n):
                if i < r:
                    acc += Qt[i, k] * (s2 * G[0, k, c] + S[k, c])
                    if derivative:
                        dacc += Qt[i, k] * (2.0 * s * G[0, k, c] + s2 * G[1, k, c])
                else:
                    acc += Qt[i, k] * G[0, k, c]
                    if derivative:
                        dacc += Qt[i, k] * G[1, k, c]
            work[1, i, c] = acc
            if i < r:
                work[0, i, c] = s2 * (s + a) * Qt[i, c]
                if derivative:
                    work[2, i, c] = (3.0 * s2 + 2.0 * a * s) * Qt[i, c]
            else:
                work[0, i, c] = (s + a) * Qt[i, c]
                if derivative:
                    work[2, i, c] = Qt[i, c] + 0j
            if derivative:
                work[3, i, c] = dacc


@_jit
def _lu_det(A: np.ndarray) -> complex:
    """``det A`` by LU with partial pivoting, ``A`` overwritten by its factors (the row
    swaps applied; ``2 x 2``: the closed form, ``A`` kept); the pivot order into ``A``'s
    last use is not needed."""
    n = A.shape[0]
    if n == 2:  # two magnets, the common case: the closed form (A is not needed after)
        return A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    det = 1.0 + 0j
    for k in range(n):
        p = k
        best = cmag(A[k, k])
        for i in range(k + 1, n):
            m = cmag(A[i, k])
            if m > best:
                best = m
                p = i
        if best == 0.0:
            return 0j
        if p != k:
            for c in range(n):
                t = A[k, c]
                A[k, c] = A[p, c]
                A[p, c] = t
            det = -det
        piv = A[k, k]
        det *= piv
        for i in range(k + 1, n):
            f = cdiv(A[i, k], piv)
            A[i, k] = f
            for c in range(k + 1, n):
                A[i, c] -= f * A[k, c]
    return det


@_jit
def _det_and_ratio(A: np.ndarray, dA: np.ndarray) -> tuple[complex, complex]:
    """``det A`` and ``tr(A^-1 dA)`` (``A`` and ``dA`` overwritten; for ``2 x 2`` the closed
    forms ``det`` and ``tr(adj(A) dA) / det``, not overwritten)."""
    n = A.shape[0]
    if n == 2:
        det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
        if det == 0:
            return 0j, complex(np.nan, np.nan)
        adj_tr = A[1, 1] * dA[0, 0] - A[0, 1] * dA[1, 0] - A[1, 0] * dA[0, 1] + A[0, 0] * dA[1, 1]
        return det, cdiv(adj_tr, det)
    det = 1.0 + 0j
    for k in range(n):
        p = k
        best = cmag(A[k, k])
        for i in range(k + 1, n):
            m = cmag(A[i, k])
            if m > best:
                best = m
                p = i
        if best == 0.0:
            return 0j, complex(np.nan, np.nan)
        if p != k:
            for c in range(n):
                t = A[k, c]
                A[k, c] = A[p, c]
                A[p, c] = t
                t = dA[k, c]
                dA[k, c] = dA[p, c]
                dA[p, c] = t
            det = -det
        piv = A[k, k]
        det *= piv
        for i in range(k + 1, n):
            f = cdiv(A[i, k], piv)
            A[i, k] = f
            for c in range(k + 1, n):
                A[i, c] -= f * A[k, c]
            for c in range(n):
                dA[i, c] -= f * dA[k, c]
    # back substitution U X = dA (rows permuted alike: the trace is unchanged)
    trace = 0j
    for c in range(n):
        for i in range(n - 1, -1, -1):
            acc = dA[i, c]
            for k in range(i + 1, n):
                acc -= A[i, k] * dA[k, c]
            dA[i, c] = cdiv(acc, A[i, i])
        trace += dA[c, c]
    return det, trace


@_jit
def _chi_and_ratio(s: complex, gains: tuple[float, float], arr: Pack,
                   scratch: Pack) -> tuple[complex, complex]:
    """``chi`` and ``chi'/chi`` at ``s`` on the continuation (``ws[0]`` tracked to ``s``)."""
    p, d = gains
    ws, upper, work = scratch[0], scratch[1], scratch[2]
    prm, bvec, kpm, scal = arr[0], arr[4], arr[5], arr[6]
    n = bvec.shape[0]
    track_wavenumbers(s, prm, ws)
    G = work[4:6]
    _receptance_matrix(s, (ws[0], upper, ws[3:6]), arr, G, True)
    _pieces(s, G, arr, work, True)
    A = work[6]
    dA = work[7]
    for c in range(n):
        k = bvec[c] * (p - kpm[c] + d * s)
        dk = bvec[c] * d
        for i in range(n):
            A[i, c] = work[0, i, c] + work[1, i, c] * k
            dA[i, c] = work[2, i, c] + work[3, i, c] * k + work[1, i, c] * dk
    det, ratio = _det_and_ratio(A, dA)
    return scal[2] * det, ratio


@_jit
def _sheet_residual(s: complex, gains: tuple[float, float], arr: Pack, scratch: Pack) -> float:
    """``|chi| / sum_T |c_T| prod |k_n|`` on the physical sheet at ``s`` (fresh wavenumbers,
    labelled by ``Im kappa > 0``; `ArrayCharacteristic.relative_residual`)."""
    p, d = gains
    ws, work = scratch[0], scratch[2]
    prm, bvec, kpm, scal = arr[0], arr[4], arr[5], arr[6]
    n = bvec.shape[0]
    # the wavenumbers tracked to s (accurate to round-off), fresh ones only where one lies
    # within SHEET_MARGIN of the real axis (`._kernels`' rule): the sheet's labels
    track_wavenumbers(s, prm, ws)
    near = False
    for j in range(4):
        if abs(ws[0, j].imag) <= SHEET_MARGIN * cmag(ws[0, j]):
            near = True
    if near:
        fresh_wavenumbers(s, prm, ws[1])
    else:
        for j in range(4):
            ws[1, j] = ws[0, j]
    upper = scratch[3]
    for j in range(4):
        upper[j] = ws[1, j].imag > 0
    G = work[4:6]
    _receptance_matrix(s, (ws[1], upper, ws[3:6]), arr, G, False)
    _pieces(s, G, arr, work, False)
    A = work[6]
    kk = scratch[4]
    for c in range(n):
        kk[c] = bvec[c] * (p - kpm[c] + d * s)
        for i in range(n):
            A[i, c] = work[0, i, c] + work[1, i, c] * kk[c]
    chi = scal[2] * _lu_det(A)
    scale = _term_scale(s, gains, arr, scratch)
    return cmag(chi) / scale if scale > 0 else np.inf


@_jit
def _term_scale(s: complex, gains: tuple[float, float], arr: Pack, scratch: Pack) -> float:
    """``sum_T |c_T| prod_{n in T} b_n (|Kp| + Kp_min,n + |Kd s|)`` from the pieces ``P``,
    ``R`` at ``s`` in ``work[0:2]`` (``work[6]`` overwritten): the size of ``chi``'s terms."""
    p, d = gains
    work, kabs = scratch[2], scratch[5]
    bvec, kpm, scal = arr[4], arr[5], arr[6]
    n = bvec.shape[0]
    A = work[6]
    for c in range(n):
        kabs[c] = bvec[c] * (abs(p) + kpm[c] + abs(d) * cmag(s))
    scale = 0.0
    for t in range(2 ** n):
        prod = 1.0
        for c in range(n):
            use_r = (t >> c) & 1
            if use_r:
                prod *= kabs[c]
            for i in range(n):
                A[i, c] = work[1, i, c] if use_r else work[0, i, c]
        scale += cmag(_lu_det(A)) * abs(scal[2]) * prod
    return scale


@_jit
def _on_sheet(scratch: Pack) -> bool:
    """The wavenumbers tracked to the last point (``ws[0]``) carry the physical sheet's
    labels there: each in ``Im kappa > 0`` exactly where it was at the seed, none within
    ``SHEET_MARGIN`` of the real axis (`_sheet_residual`'s rule): ``chi`` of the
    continuation is then ``chi`` of the sheet."""
    ws, upper = scratch[0], scratch[1]
    for j in range(4):
        k = ws[0, j]
        if abs(k.imag) <= SHEET_MARGIN * cmag(k) or (k.imag > 0) != upper[j]:
            return False
    return True


@_jit
def _newton(s: complex, gains: tuple[float, float], deflate: Pack, arr: Pack,
            setup: Pack) -> tuple[complex, bool, float]:
    """Newton on the continuation of ``chi`` from ``s`` (wavenumbers and labels set up in
    ``scratch``), deflating ``known[:nk]``; the single magnet's step rule (`._kernels`).
    Returns the zero, whether it converged and, for a plain Newton convergence whose last
    point evaluated lies on the physical sheet (`_on_sheet`), the relative residual
    ``|chi| / term scale`` at that point (NaN otherwise): the last step only moved closer to
    the zero, so it bounds the residual at the zero and spares `_sheet_residual`."""
    known, nk = deflate
    control, scratch = setup
    tol, maxiter = control[0], int(control[1])
    previous = np.nan
    # a multiple zero (identical magnets: the coil modes of two modules) makes Newton linear,
    # each step (m - 1)/m of the last: two such ratios in a row give m, and the steps are
    # multiplied by it; such a zero is known to about sqrt(eps) only, so the tolerance is
    # MULTIPLE_TOL there
    mult = 1.0
    last_ratio = np.nan
    # the last point evaluated and its log-derivative (the polish's first model point)
    s_last = complex(np.nan, np.nan)
    r_last = complex(np.nan, np.nan)
    for _ in range(maxiter):
        chi, ratio = _chi_and_ratio(s, gains, arr, scratch)
        for q in range(nk):
            ratio = ratio - cdiv(1.0, s - known[q])
        step = cdiv(1.0, ratio)
        if not cisfinite(step):
            step = 0j
        abs_s = cmag(s)
        raw = cmag(step)
        if previous > 0:
            r = raw / previous
            if mult == 1.0:
                if 0.3 < r < 0.85 and 0.3 < last_ratio < 0.85 and abs(r - last_ratio) < 0.1:
                    mult = float(round(1.0 / (1.0 - r)))
                elif abs(r - 0.5) < EARLY_DOUBLE and raw <= 1e-2 * abs_s:
                    # a step half the last one, close in: a double zero (or two close
                    # zeros) from the first ratio (a simple zero overshot by the doubled
                    # step gives a ratio near 1 next, and the polish below)
                    mult = 2.0
            elif r > 0.9:  # two simple zeros close together: the multiplied step landed
                # between them, where Newton jumps away; the quadratic model splits them
                z = _polish_simple((s, ratio, s), gains, deflate, arr, setup)
                return z, cisfinite(z), np.nan
            last_ratio = r
        step = step * mult
        limit = 0.3 * (abs_s + 10.0)
        size = cmag(step)
        if size > limit:
            step = step * limit / size
            size = cmag(step)
        scale = (tol if mult == 1.0 else max(tol, MULTIPLE_TOL)) * max(abs_s, 1e-3)
        small = size <= scale or (size <= 1e-3 * previous and size * size <= 0.1 * scale * previous)
        previous = raw
        s_last, r_last = s, ratio
        s = s - step
        if (small or chi == 0) and mult > 1.0 and cisfinite(s):
            # converged as a multiple zero: plain Newton steps from there tell two close
            # simple zeros (it converges to one of them) from a multiple one (it creeps:
            # the multiplied result stands)
            if cmag(s - s_last) <= 1e-6 * (cmag(s) + 1e-3):  # the model at the last point
                return _polish_simple((s_last, r_last, s), gains, deflate, arr, setup), True, np.nan
            return (_polish_simple((s, complex(np.nan, np.nan), s), gains, deflate, arr, setup),
                    True, np.nan)
        if small and chi != 0 and cisfinite(s) and _on_sheet(scratch):
            scale = _term_scale(s_last, gains, arr, scratch)
            return s, True, cmag(chi) / scale if scale > 0 else np.inf
        if small or not cisfinite(s) or chi == 0:
            return s, cisfinite(s), np.nan
    return s, False, np.nan


@_jit
def _ratio(z: complex, gains: tuple[float, float], deflate: Pack, arr: Pack,
           scratch: Pack) -> tuple[complex, complex]:
    """``chi`` and the log-derivative of the deflated ``chi / prod (s - known)`` at ``z``."""
    known, nk = deflate
    chi, ratio = _chi_and_ratio(z, gains, arr, scratch)
    for q in range(nk):
        ratio = ratio - cdiv(1.0, z - known[q])
    return chi, ratio


@_jit
def _polish_simple(start: tuple[complex, complex, complex], gains: tuple[float, float], deflate: Pack,
                   arr: Pack, setup: Pack) -> complex:
    """After a multiple-zero convergence at ``best`` (``start = (s, r, best)``: ``s`` a
    point within 1e-6 of it, ``r`` the deflated log-derivative there if Newton evaluated it,
    else NaN): plain Newton (`_plain`) from the first zero ``c + h`` of the quadratic model
    ``A ((z - c)^2 - h^2)`` of two close simple zeros, fitted to the log-derivative at ``s``
    and ``s + eta`` (Newton from their midpoint jumps away; from ``best`` it creeps towards
    one of them at half a step a step), else from ``best`` (a simple zero there), else from
    ``c - h``; ``best`` itself where none converges (a multiple zero).  The model first:
    from ``best`` two zeros 1e-6 apart cost 8 creeping steps that fail, then the model
    anyway."""
    s, r0, best = start
    scratch = setup[1]
    eta = 1e-6 * (cmag(s) + 1e-3)
    if not cisfinite(r0):
        _, r0 = _ratio(s, gains, deflate, arr, scratch)
    _, r1 = _ratio(s + eta, gains, deflate, arr, scratch)
    den = 2.0 * r1 * eta + 2.0 * cdiv(r1, r0) - 2.0
    d = cdiv(2.0 * eta - r1 * eta * eta, den)
    h = np.sqrt(d * d - 2.0 * cdiv(d, r0))
    c = s - d
    if cisfinite(c + h):
        z = _plain(c + h, gains, deflate, arr, setup)
        if cisfinite(z):
            return z
    z = _plain(best, gains, deflate, arr, setup)
    if cisfinite(z):
        return z
    if cisfinite(c - h):
        z = _plain(c - h, gains, deflate, arr, setup)
        if cisfinite(z):
            return z
    return best


@_jit
def _plain(s: complex, gains: tuple[float, float], deflate: Pack, arr: Pack,
           setup: Pack) -> complex:
    """Up to ``POLISH_STEPS`` plain Newton steps from ``s``: their end if they converge to
    ``tol``, NaN if not (or if they move by more than 1e-3 relative)."""
    known, nk = deflate
    control, scratch = setup
    tol = control[0]
    z = s
    for _ in range(POLISH_STEPS):
        chi, ratio = _chi_and_ratio(z, gains, arr, scratch)
        for q in range(nk):
            ratio = ratio - cdiv(1.0, z - known[q])
        step = cdiv(1.0, ratio)
        if not cisfinite(step) or chi == 0:
            return z if chi == 0 else complex(np.nan, np.nan)
        z = z - step
        if cmag(step) <= tol * max(cmag(z), 1e-3):
            return z
        if cmag(z - s) > 1e-3 * (cmag(s) + 1e-3):
            break
    return complex(np.nan, np.nan)


@_jit
def _seed_wavenumbers(s0: complex, prm: np.ndarray, column: Pack, scratch: Pack) -> None:
    """The wavenumbers at the seed ``s0`` into ``ws[0]`` and their labels (``Im kappa > 0``)
    into ``upper``: tracked from those of the last seed of its column (``column = (last,
    have, j)``: the previous point's, next to it on a grid; `track_wavenumbers` solves
    afresh where the roots moved too far) where there is one, solved afresh
    (`fresh_labelled`) where there is not or where a root lies within ``SHEET_MARGIN`` of
    the real axis (its label then is the fresh solve's); stored as the column's last."""
    last, have, j = column
    ws, upper = scratch[0], scratch[1]
    fresh = not have[j]
    if not fresh:
        for q in range(4):
            ws[0, q] = last[j, q]
        track_wavenumbers(s0, prm, ws)
        for q in range(4):
            upper[q] = ws[0, q].imag > 0
            if abs(ws[0, q].imag) <= SHEET_MARGIN * cmag(ws[0, q]):
                fresh = True
    if fresh:
        fresh_labelled(s0, prm, ws[0], upper)
    for q in range(4):
        last[j, q] = ws[0, q]
    have[j] = True


@_jit
def solve_points(seeds: np.ndarray, known: np.ndarray, gains: tuple[np.ndarray, np.ndarray],
                 arr: Pack, control: Pack) -> np.ndarray:
    """Zeros of ``chi`` at every point ``i`` (gains ``Kp - 0 = kp[i]``, ``kd[i]``: user gains,
    ``Kp_min`` is in ``arr``) from its ``seeds[i]`` (NaN: none), one after the other, each
    deflating the roots known at the point (``known[i]``, NaN-padded) and those found so
    far.  Returns ``(npt, slots)`` roots, NaN-padded: each accepted root and, for a complex
    one, its conjugate, in the order found (``slots = seeds.shape[1] * 2``)."""
    kp, kd = gains
    zero_residual = control[2]
    npt, k = seeds.shape
    kk = known.shape[1]
    n = arr[4].shape[0]
    out = np.full((npt, 2 * k), np.nan + 0j)
    # the wavenumbers at the last seed of each column (the previous point's: next to this
    # point's seed on a grid), tracked to the new seed instead of a fresh quartic solve
    last = np.empty((k, 4), dtype=np.complex128)
    have = np.zeros(k, dtype=np.bool_)
    buf = np.empty(kk + 2 * k, dtype=np.complex128)
    ws = np.empty((6, 4), dtype=np.complex128)
    upper = np.empty(4, dtype=np.bool_)
    work = np.empty((8, n, n), dtype=np.complex128)
    scratch = (ws, upper, work, np.empty(4, dtype=np.bool_), np.empty(n, dtype=np.complex128),
               np.empty(n))
    for i in range(npt):
        nb = 0
        for q in range(kk):
            if cisfinite(known[i, q]):
                buf[nb] = known[i, q]
                nb += 1
        nout = 0
        for j in range(k):
            s0 = seeds[i, j]
            if not cisfinite(s0):
                continue
            # a seed on a root already found (double seeds: magnets alike) is moved off it
            # (the deflation's pole), as `hlstab.linear.magnets.array_eigenvalues` does
            for q in range(nb):
                if cmag(s0 - buf[q]) <= 1e-6 * (cmag(s0) + 1e-3):
                    s0 = s0 + 1e-3 * (cmag(s0) + 1e-3) * (0.7071067811865476 + 0.7071067811865476j)
                    break
            if s0.imag == 0 and control[3]:  # off the axis: a pair of zeros may lie close to it
                s0 = complex(s0.real, 1e-4 * (abs(s0.real) + 1e-3))
            _seed_wavenumbers(s0, arr[0], (last, have, j), scratch)
            s, ok, res = _newton(s0, (kp[i], kd[i]), (buf, nb), arr, (control, scratch))
            if not ok:
                continue
            near = np.inf
            for q in range(nb):
                near = min(near, cmag(s - buf[q]) / (cmag(s) + 1e-9))
            if near < 1e-7:
                continue
            if not (res <= zero_residual
                    or _sheet_residual(s, (kp[i], kd[i]), arr, scratch) <= zero_residual):
                continue
            if abs(s.imag) <= 1e-9 * cmag(s):
                s = complex(s.real, 0.0)
            buf[nb] = s
            nb += 1
            out[i, nout] = s
            nout += 1
            if s.imag != 0:
                c = s.conjugate()
                buf[nb] = c
                nb += 1
                out[i, nout] = c
                nout += 1
    return out



@_jit
def _chi_near(s: complex, gains: tuple[float, float], arr: Pack, scratch: Pack,
              first: bool) -> complex:
    """``chi`` at ``s`` on the physical sheet: at the ``first`` point fresh wavenumbers
    labelled by ``Im kappa > 0``, then those tracked from the last point (``ws[0]``) with the
    same labels (points a tiny distance apart: the continuation is the sheet unless a cut
    passes between them)."""
    p, d = gains
    ws, work = scratch[0], scratch[2]
    prm, bvec, kpm, scal = arr[0], arr[4], arr[5], arr[6]
    n = bvec.shape[0]
    upper = scratch[3]
    if first:
        fresh_labelled(s, prm, ws[0], upper)
    else:
        track_wavenumbers(s, prm, ws)
    G = work[4:6]
    _receptance_matrix(s, (ws[0], upper, ws[3:6]), arr, G, False)
    _pieces(s, G, arr, work, False)
    A = work[6]
    for c in range(n):
        k = bvec[c] * (p - kpm[c] + d * s)
        for i in range(n):
            A[i, c] = work[0, i, c] + work[1, i, c] * k
    return scal[2] * _lu_det(A)


@_jit
def probes(roots: np.ndarray, radius: np.ndarray, gains: tuple[np.ndarray, np.ndarray],
           arr: Pack) -> np.ndarray:
    """``radius[i] chi'/chi`` (physical sheet) at ``roots[i] + radius[i]`` at the gains
    ``(kp[i], kd[i])``: close to the number of zeros within ``radius[i]`` of ``roots[i]``
    where the others are farther (about 1 beside a simple zero; a second zero within the
    radius moves it by more than 1/2), one evaluation instead of a winding's circle."""
    kp, kd = gains
    n = arr[4].shape[0]
    ws = np.empty((6, 4), dtype=np.complex128)
    upper = np.empty(4, dtype=np.bool_)
    work = np.empty((8, n, n), dtype=np.complex128)
    scratch = (ws, upper, work, np.empty(4, dtype=np.bool_), np.empty(n, dtype=np.complex128),
               np.empty(n))
    out = np.full(roots.shape[0], np.nan + 0j)
    for i in range(roots.shape[0]):
        z = roots[i] + radius[i]
        fresh_labelled(z, arr[0], ws[0], upper)
        _, ratio = _chi_and_ratio(z, (kp[i], kd[i]), arr, scratch)
        out[i] = radius[i] * ratio
    return out


@_jit
def windings(roots: np.ndarray, radius: np.ndarray, gains: tuple[np.ndarray, np.ndarray],
             arr: Pack, points: int) -> np.ndarray:
    """The winding number of ``chi`` (physical sheet) on the circle of ``radius[i]`` about
    ``roots[i]`` at the gains ``(kp[i], kd[i])``, from ``points`` samples; 0 where a phase
    step reaches ``pi/4`` (not resolved)."""
    kp, kd = gains
    n = arr[4].shape[0]
    ws = np.empty((6, 4), dtype=np.complex128)
    work = np.empty((8, n, n), dtype=np.complex128)
    scratch = (ws, np.empty(4, dtype=np.bool_), work, np.empty(4, dtype=np.bool_),
               np.empty(n, dtype=np.complex128), np.empty(n))
    out = np.zeros(roots.shape[0], dtype=np.int64)
    for i in range(roots.shape[0]):
        first = 0j
        last = 0j
        total = 0.0
        resolved = True
        for q in range(points + 1):
            t = 2.0 * np.pi * (q % points) / points
            z = roots[i] + radius[i] * complex(np.cos(t), np.sin(t))
            chi = _chi_near(z, (kp[i], kd[i]), arr, scratch, q == 0) if q < points else first
            if q == 0:
                first = chi
            else:
                step = np.angle(cdiv(chi, last))
                if abs(step) >= np.pi / 4:
                    resolved = False
                total += step
            last = chi
        out[i] = round(total / (2.0 * np.pi)) if resolved else 0
    return out


@_jit
def sensitivities(roots: np.ndarray, gains: tuple[np.ndarray, np.ndarray],
                  arr: Pack) -> tuple[np.ndarray, np.ndarray]:
    """``ds/dKp`` and ``ds/dKd`` of each zero ``roots[i]`` of ``chi`` (physical sheet) at the
    gains ``(kp[i], kd[i])``: ``-tr(A^-1 dA/dK) / tr(A^-1 dA/ds)`` (the implicit function;
    both traces grow like ``1 / (s - root)`` near a simple zero, their ratio does not). NaN
    for non-finite roots."""
    kp, kd = gains
    bvec, kpm = arr[4], arr[5]
    n = bvec.shape[0]
    npt = roots.shape[0]
    dp = np.full(npt, np.nan + 0j)
    dd = np.full(npt, np.nan + 0j)
    ws = np.empty((6, 4), dtype=np.complex128)
    upper = np.empty(4, dtype=np.bool_)
    work = np.empty((8, n, n), dtype=np.complex128)
    A = np.empty((n, n), dtype=np.complex128)
    D = np.empty((n, n), dtype=np.complex128)
    for i in range(npt):
        s = roots[i]
        if not cisfinite(s):
            continue
        fresh_labelled(s, arr[0], ws[0], upper)
        G = work[4:6]
        _receptance_matrix(s, (ws[0], upper, ws[3:6]), arr, G, True)
        _pieces(s, G, arr, work, True)
        traces = np.empty(3, dtype=np.complex128)
        for which in range(3):
            for c in range(n):
                k = bvec[c] * (kp[i] - kpm[c] + kd[i] * s)
                for r in range(n):
                    A[r, c] = work[0, r, c] + work[1, r, c] * k
                    if which == 0:
                        D[r, c] = work[2, r, c] + work[3, r, c] * k + work[1, r, c] * bvec[c] * kd[i]
                    elif which == 1:
                        D[r, c] = work[1, r, c] * bvec[c]
                    else:
                        D[r, c] = work[1, r, c] * bvec[c] * s
            _, traces[which] = _det_and_ratio(A, D)
        dp[i] = -cdiv(traces[1], traces[0])
        dd[i] = -cdiv(traces[2], traces[0])
    return dp, dd
