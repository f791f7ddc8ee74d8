"""Compiled (numba) per-point kernels of the eigenvalue Newton iteration for the beam
(docs/model.md sections 5-6).

The same iteration as the vectorised numpy code in `hlstab.linear.eigenvalues`,
point by point: the four wavenumbers of ``D(kappa, s) = EI kappa^4 + rho (s - i kappa
v)^2 + c_d (s - i kappa v) + k_d`` carried continuously from one Newton iterate to the
next (Newton polish of the previous roots, a fresh Ferrari solve with root matching
where that fails), the residue sum ``G0hat = i sum 1 / D_kappa`` over the roots that
were in the upper half plane at the seed (the analytic continuation from the seed),
Newton on ``chi = A + (p + d s) B`` with optional deflation of known roots, and the
acceptance test on the physical sheet (relative residual ``|chi| / term_scale``).

Compiled with ``cache=True``: the first call in a fresh environment compiles (a few
seconds, once per machine and numba version); later processes load the cache.
``error_model="numpy"`` gives numpy's inf/NaN semantics for divisions by zero.
"""

from __future__ import annotations

import cmath
import math
from typing import Any

import numpy as np
from numba import njit

from ..model.guideway import PERMUTATIONS, ROTATIONS  # the numpy code's, in its order

__all__ = ["merge_distinct", "refine_beam", "seed_states"]

#: a numba tuple of parameters (see the packs below)
Pack = tuple[Any, ...]


_jit = njit(cache=True, error_model="numpy", nogil=True)

# Parameter packs (numba tuples, so that no kernel takes more than five arguments):
#   beam    = (prm, chp, a_poly, da_poly): prm = (EI, rho, k_d, c_d, v, lambda, EI lambda^4),
#             chp = (M, beta, p_offset), the coefficients of A and of dA/ds (highest first);
#   control = (order, tol, maxiter, zero_residual);
#   scratch = (ws, upper): ws rows 0-2 the wavenumbers being tracked, a work row and the
#             matched fresh roots; upper the labels of the roots in Im kappa > 0 at the seed.


@_jit
def _div(a: complex, b: complex) -> complex:
    """``a / b`` by the textbook formula (no overflow guard: the operands here are far from
    the limits of double precision), NaN for ``b = 0`` (numba raises where numpy returns
    inf/NaN)."""
    n = b.real * b.real + b.imag * b.imag
    if n == 0:
        return complex(np.nan, np.nan)
    return a * complex(b.real / n, -b.imag / n)


@_jit
def _abs2(z: complex) -> float:
    return z.real * z.real + z.imag * z.imag


@_jit
def _mag(z: complex) -> float:
    """``|z|`` as ``sqrt(re^2 + im^2)``: a third of the cost of ``abs``, which calls libm's
    ``hypot`` (overflow-safe, not needed here), and within an ulp of it."""
    return math.sqrt(z.real * z.real + z.imag * z.imag)


@_jit
def _polish(x: np.ndarray, P: complex, Q: complex, R: complex, steps: int) -> None:
    """Newton steps on ``x^4 + P x^2 + Q x + R`` for the four roots ``x`` (in place)."""
    for _ in range(steps):
        for j in range(4):
            xj = x[j]
            f = ((xj * xj + P) * xj + Q) * xj + R
            df = (4.0 * xj * xj + 2.0 * P) * xj + Q
            if df != 0:
                x[j] = xj - _div(f, df)


@_jit
def _quartic(P: complex, Q: complex, R: complex, x: np.ndarray) -> None:
    """The four roots of ``x^4 + P x^2 + Q x + R`` (Ferrari, as ``depressed_quartic_roots``
    with two polishing steps) into ``x``."""
    a2 = -0.5 * P
    a1 = -R
    a0 = (4.0 * P * R - Q * Q) / 8.0
    pc = a1 - a2 * a2 / 3.0
    qc = 2.0 * a2 * a2 * a2 / 27.0 - a2 * a1 / 3.0 + a0
    disc = cmath.sqrt(qc * qc / 4.0 + pc * pc * pc / 27.0)
    u1 = -0.5 * qc + disc
    u2 = -0.5 * qc - disc
    u = u1 if abs(u1) >= abs(u2) else u2
    c = 0j if u == 0 else cmath.exp(cmath.log(u) / 3.0)
    best = -1.0
    y = 0j
    alpha2 = 0j
    for k in range(3):
        ck = c * ROTATIONS[k]
        t = 0j if ck == 0 else ck - pc / (3.0 * ck)
        yk = t - a2 / 3.0
        al2 = 2.0 * yk - P
        if abs(al2) > best:
            best = abs(al2)
            y = yk
            alpha2 = al2
    alpha = cmath.sqrt(alpha2)
    h = 0j if alpha == 0 else Q / (2.0 * alpha)
    d1 = cmath.sqrt(alpha * alpha - 4.0 * (y + h))
    d2 = cmath.sqrt(alpha * alpha - 4.0 * (y - h))
    x[0] = (alpha + d1) / 2
    x[1] = (alpha - d1) / 2
    x[2] = (-alpha + d2) / 2
    x[3] = (-alpha - d2) / 2
    _polish(x, P, Q, R, 2)


@_jit
def _coefficients(s: complex, prm: np.ndarray) -> tuple[complex, complex, complex]:
    """``D / (EI lambda^4) = x^4 + P x^2 + Q x + R`` (``Beam.scaled_coefficients``)."""
    rho, k_d, c_d, v, lam, scale = prm[1], prm[2], prm[3], prm[4], prm[5], prm[6]
    P = complex(-rho * v * v * lam**2 / scale)
    Q = -1j * v * (2.0 * rho * s + c_d) * lam / scale
    R = (rho * s * s + c_d * s + k_d) / scale
    return P, Q, R


@_jit
def _fresh(s: complex, prm: np.ndarray, kappa: np.ndarray) -> None:
    """The four wavenumbers (1/m) at ``s`` into ``kappa`` (``Beam.wavenumbers``)."""
    P, Q, R = _coefficients(s, prm)
    _quartic(P, Q, R, kappa)
    for j in range(4):
        kappa[j] = prm[5] * kappa[j]


@_jit
def _polish_step(x: complex, coef: Pack, last: bool) -> tuple[complex, complex, float, bool]:
    """One step of `_track`'s polish of a root ``x`` of ``x^4 + P x^2 + Q x + R``
    (``coef = (P, Q, R, |P|, |Q|, |R|)``): the residual ``f`` and the size of the terms
    at ``x``, and, unless that is at round-off (or ``last``), the Newton step. Returns
    ``(x, f, size, done)``."""
    P, Q, R, aP, aQ, aR = coef
    x2 = _abs2(x)
    xx = x * x  # shared by f and df (4 xx = (4 x) x exactly)
    f = ((xx + P) * x + Q) * x + R
    size = x2 * x2 + aP * x2 + aQ * math.sqrt(x2) + aR
    if last or _abs2(f) <= (4e-15 * size) ** 2:
        return x, f, size, True
    df = (4.0 * xx + 2.0 * P) * x + Q
    if df == 0:
        return x, f, size, True
    return x - _div(f, df), f, size, False


@_jit
def _fresh_labelled(s: complex, prm: np.ndarray, kappa: np.ndarray, upper: np.ndarray) -> None:
    """The wavenumbers at a seed ``s`` into ``kappa`` (`_fresh`) and, into ``upper``,
    which of them lie in ``Im kappa > 0``: the roots whose residues the continuation from
    ``s`` sums."""
    _fresh(s, prm, kappa)
    for j in range(4):
        upper[j] = kappa[j].imag > 0


@_jit
def _track(s: complex, prm: np.ndarray, ws: np.ndarray) -> None:
    """Continue the wavenumbers ``kappa = ws[0]`` (in place) to ``s`` (``_track_wavenumbers``):
    Newton-polish the previous roots (until the residual is at round-off, at most four
    steps); where that does not give four distinct accurate roots (residual below 1e-12
    of the terms) that moved less than half their separation, solve afresh and match."""
    kappa, work = ws[0], ws[1]
    lam = prm[5]
    ilam = 1.0 / lam
    P, Q, R = _coefficients(s, prm)
    aP, aQ, aR = _mag(P), _mag(Q), _mag(R)
    coef = (P, Q, R, aP, aQ, aR)
    # the four roots in lockstep (independent chains the processor can overlap); each root
    # takes the same steps as on its own
    x0a, x0b, x0c, x0d = kappa[0] * ilam, kappa[1] * ilam, kappa[2] * ilam, kappa[3] * ilam
    xa, xb, xc, xd = x0a, x0b, x0c, x0d
    fa = fb = fc = fd = 0j
    sa = sb = sc = sd = 1.0
    da = db = dc = dd = False
    for it in range(5):
        last = it == 4
        if not da:
            xa, fa, sa, da = _polish_step(xa, coef, last)
        if not db:
            xb, fb, sb, db = _polish_step(xb, coef, last)
        if not dc:
            xc, fc, sc, dc = _polish_step(xc, coef, last)
        if not dd:
            xd, fd, sd, dd = _polish_step(xd, coef, last)
        if da and db and dc and dd:
            break
    ok = (_abs2(fa) <= (1e-12 * sa) ** 2 and _abs2(fb) <= (1e-12 * sb) ** 2
          and _abs2(fc) <= (1e-12 * sc) ** 2 and _abs2(fd) <= (1e-12 * sd) ** 2)
    work[0], work[1], work[2], work[3] = xa, xb, xc, xd
    moved2 = max(max(_abs2(xa - x0a), _abs2(xb - x0b)), max(_abs2(xc - x0c), _abs2(xd - x0d)))
    gap2 = 100.0
    for i in range(3):
        for j in range(i + 1, 4):
            gap2 = min(gap2, _abs2(work[i] - work[j]))
    if ok and gap2 > 1e-6 and moved2 < 0.25 * gap2:
        for j in range(4):
            kappa[j] = lam * work[j]
        return
    _fresh_matched(s, prm, ws)


@_jit
def _fresh_matched(s: complex, prm: np.ndarray, ws: np.ndarray) -> None:
    """The fallback of `_track`: the wavenumbers at ``s`` solved afresh, in the order
    that matches the tracked ones ``ws[0]`` (in place) best."""
    kappa, work, fresh = ws[0], ws[1], ws[2]
    _fresh(s, prm, work)
    # match the fresh roots to the tracked ones: the permutation of least total distance
    # (the 16 distances once, then the 24 sums in the same order as match_roots)
    dist = np.empty((4, 4))
    for a in range(4):
        for j in range(4):
            dist[a, j] = _mag(work[a] - kappa[j])
    best = np.inf
    pick = 0
    for n in range(PERMUTATIONS.shape[0]):
        cost = 0.0
        for j in range(4):
            cost += dist[PERMUTATIONS[n, j], j]
        if cost < best:
            best = cost
            pick = n
    for j in range(4):
        fresh[j] = work[PERMUTATIONS[pick, j]]
    for j in range(4):
        kappa[j] = fresh[j]


@_jit
def _receptance(s: complex, kappa: np.ndarray, upper: np.ndarray,
                prm: np.ndarray) -> tuple[complex, complex]:
    """Residue sum over the labelled roots, and its ``s``-derivative
    (``Beam.receptance_from_wavenumbers``)."""
    EI, rho, c_d, v = prm[0], prm[1], prm[3], prm[4]
    g = 0j
    dg = 0j
    for j in range(4):
        if not upper[j]:
            continue
        k = kappa[j]
        dD = 4.0 * EI * k * k * k - 2.0 * rho * v * v * k - 1j * v * (2.0 * rho * s + c_d)
        inv = _div(1.0, dD)
        D_s = 2.0 * rho * (s - 1j * k * v) + c_d
        D_kk = 12.0 * EI * k * k - 2.0 * rho * v * v
        D_ks = -2j * rho * v
        g += inv
        dg += (D_kk * (-D_s * inv) + D_ks) * inv * inv
    return 1j * g, -1j * dg


@_jit
def _horner(c: np.ndarray, s: complex) -> complex:
    out = 0j
    for k in range(c.shape[0]):
        out = out * s + c[k]
    return out


@_jit
def _sheet_residual(s: complex, gains: tuple[float, float], beam: Pack,
                    kappa: np.ndarray) -> float:
    """``|chi| / term_scale`` on the physical sheet at user gains ``(p + p_offset, d)``
    (``gains = (p, d)``), with ``kappa`` as scratch for the fresh wavenumbers."""
    _fresh(s, beam[0], kappa)
    return _residual_from(s, gains, beam, kappa)


@_jit
def _residual_from(s: complex, gains: tuple[float, float], beam: Pack,
                   kappa: np.ndarray) -> float:
    """``|chi| / term_scale`` on the physical sheet from the wavenumbers ``kappa`` at ``s``
    (the residue sum over those in ``Im kappa > 0``)."""
    p, d = gains
    prm, chp, a_poly = beam[0], beam[1], beam[2]
    M, beta, p_offset = chp[0], chp[1], chp[2]
    EI, rho, c_d, v = prm[0], prm[1], prm[3], prm[4]
    g = 0j
    for j in range(4):
        k = kappa[j]
        if k.imag > 0:
            g += _div(1.0, 4.0 * EI * k * k * k - 2.0 * rho * v * v * k
                      - 1j * v * (2.0 * rho * s + c_d))
    G = 1j * g
    A = _horner(a_poly, s)
    B = beta * (1.0 + M * s * s * G)
    kp = p + p_offset
    chi = A + (kp - p_offset + d * s) * B
    b_terms = beta * (1.0 + M * _abs2(s) * _mag(G))
    gains = abs(kp) + abs(p_offset) + abs(d) * _mag(s)
    return _mag(chi) / (_mag(A) + gains * b_terms)


@_jit
def _isfinite(z: complex) -> bool:
    return math.isfinite(z.real) and math.isfinite(z.imag)


#: step ratio below which the Newton iteration counts as superlinear (`_newton_point`)
SUPERLINEAR = 1e-3


@_jit
def _parts(s: complex, beam: Pack, ws: np.ndarray, upper: np.ndarray,
           ) -> tuple[complex, complex, complex, complex]:
    """``A``, ``dA/ds``, ``B``, ``dB/ds`` of ``chi = A + (p + d s) B`` at ``s`` on the
    continuation: the wavenumbers ``ws[0]`` tracked to ``s`` (in place), the residue sum over
    the ``upper`` ones."""
    prm, chp, a_poly, da_poly = beam
    M, beta = chp[0], chp[1]
    _track(s, prm, ws)
    G, dG = _receptance(s, ws[0], upper, prm)
    A = _horner(a_poly, s)
    dA = _horner(da_poly, s)
    B = beta * (1.0 + M * s * s * G)
    dB = beta * (M * (2.0 * s * G + s * s * dG))
    return A, dA, B, dB


@_jit
def _newton_point(s: complex, point: Pack, beam: Pack, control: Pack,
                  scratch: Pack) -> tuple[complex, bool, int]:
    """Newton on the continuation of ``chi`` from ``s`` at ``point = (p, d, known,
    deflate, first)``, with the wavenumbers at ``s`` in ``scratch[0][0]`` and their labels
    in ``scratch[1]``.  ``first = (given, A, dA, B, dB)``: when ``given``, the first
    iteration's `_parts` at ``s``, computed once for a seed that many points share
    (`seed_states`), with ``scratch[0][0]`` tracked to ``s`` already.  Returns the
    iterate and whether the iteration stopped (step below ``tol``, non-finite iterate or
    ``chi = 0``), and the number of Newton steps."""
    p, d, known, deflate, first = point
    tol, maxiter = control[1], control[2]
    ws, upper = scratch
    previous = np.nan  # no previous step: the first step never stops on the ratio
    for it in range(maxiter):
        if it == 0 and first[0]:
            A, dA, B, dB = first[1], first[2], first[3], first[4]
        else:
            A, dA, B, dB = _parts(s, beam, ws, upper)
        chi = A + (p + d * s) * B
        dchi = dA + d * B + (p + d * s) * dB
        if deflate:
            ratio = _div(dchi, chi)
            for r in known:
                if _isfinite(r):
                    ratio = ratio - _div(1.0, s - r)
            step = _div(1.0, ratio)
        else:
            step = _div(chi, dchi)
        if not _isfinite(step):
            step = 0j
        abs_s = _mag(s)
        limit = 0.3 * (abs_s + 10.0)
        size = _mag(step)
        if size > limit:
            step = step * limit / size
            size = _mag(step)
        new = s - step
        scale = tol * max(abs_s, 1e-3)
        # stop on a step below tol, or on a step so much smaller than the one before
        # (superlinear: ratio <= 1e-3) that the steps still to come add up to less than a
        # tenth of tol
        small = size <= scale or (size <= SUPERLINEAR * previous
                                  and size * size <= 0.1 * scale * previous)
        previous = size
        s = new
        if small or not _isfinite(s) or chi == 0:
            return s, True, it + 1
    return s, False, maxiter


#: a wavenumber closer to the real axis than this (relative) decides its sheet afresh
SHEET_MARGIN = 1e-9


@_jit
def _sheet_residual_tracked(s: complex, gains: tuple[float, float], beam: Pack,
                            ws: np.ndarray) -> float:
    """`_sheet_residual` from the wavenumbers tracked to ``s`` (``ws[0]``, continued
    from the last Newton iterate: no fresh quartic solve), or from fresh ones where a
    wavenumber lies within ``SHEET_MARGIN`` of the real axis.  The tracked roots are
    accurate to round-off (``_track``), so the value differs from the fresh one only in its
    last bits, and so never decides the acceptance test differently."""
    prm = beam[0]
    _track(s, prm, ws)
    kappa = ws[0]
    for j in range(4):
        if abs(kappa[j].imag) <= SHEET_MARGIN * _mag(kappa[j]):
            return _sheet_residual(s, gains, beam, ws[1])
    return _residual_from(s, gains, beam, kappa)


@_jit
def refine_beam(seeds: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
                gains: tuple[np.ndarray, np.ndarray],
                known: np.ndarray, beam: Pack, control: Pack,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Newton from every seed ``s0[i]`` (NaN: none) at gains ``p[i] = Kp - Kp_min``,
    ``d[i]`` (``gains = (p, d)``); ``known[i]`` (NaN-padded, possibly zero columns) are
    deflated while fewer than ``order`` are known, and converging onto one of them is
    rejected.

    ``seeds = (s0, states, labels, row)``: ``states[row[i]]`` and ``labels[row[i]]`` are
    `seed_states` at ``s0[i]`` (for seeds that many points share, whose wavenumbers
    and first iteration are then evaluated once); with ``row`` empty they are computed
    here, point by point.  The result is the same bits either way.
    ``beam = (prm, chp, a_poly, da_poly)``, ``control = (order, tol, maxiter,
    zero_residual)`` (see the parameter packs above).  Returns the roots (NaN where
    rejected), the acceptance mask and the Newton steps taken.
    """
    s0, states, labels, row = seeds
    p, d = gains
    order, zero_residual = control[0], control[3]
    n = s0.shape[0]
    given = row.shape[0] == n
    out = np.full(n, np.nan + 0j)
    ok = np.zeros(n, dtype=np.bool_)
    steps = np.zeros(n, dtype=np.int32)
    scratch = (np.empty((3, 4), dtype=np.complex128), np.empty(4, dtype=np.bool_))
    ws, upper = scratch
    for i in range(n):
        if not _isfinite(s0[i]):
            continue
        kn = known[i]
        nfin = 0
        for r in kn:
            if _isfinite(r):
                nfin += 1
        if given:
            st = states[row[i]]
            for j in range(4):
                ws[0, j] = st[j]
                upper[j] = labels[row[i], j]
            first = (True, st[4], st[5], st[6], st[7])
        else:
            _fresh_labelled(s0[i], beam[0], ws[0], upper)
            first = (False, 0j, 0j, 0j, 0j)
        point = (p[i], d[i], kn, nfin < order, first)
        s, stopped, steps[i] = _newton_point(s0[i], point, beam, control, scratch)
        if not (stopped and _isfinite(s)):
            continue
        if not _sheet_residual_tracked(s, (p[i], d[i]), beam, ws) <= zero_residual:
            continue
        near = np.inf
        for r in kn:
            dist = _mag(s - r) / (_mag(s) + 1e-9)
            if math.isfinite(dist):
                near = min(near, dist)
        if near < 1e-7:
            continue
        out[i] = s
        ok[i] = True
    return out, ok, steps


@_jit
def seed_states(s: np.ndarray, beam: Pack) -> tuple[np.ndarray, np.ndarray]:
    """What `refine_beam` computes first for a seed of its own, at every seed ``s``
    (seeds that many Newton runs share): the wavenumbers solved there and labelled (``Im
    kappa > 0``), then tracked, and the first iteration's `_parts`.  Returns
    ``states`` (rows ``kappa[0:4], A, dA, B, dB``; NaN rows for non-finite ``s``) and
    ``labels`` (rows of four booleans)."""
    n = s.shape[0]
    states = np.full((n, 8), np.nan + 0j)
    labels = np.zeros((n, 4), dtype=np.bool_)
    ws = np.empty((3, 4), dtype=np.complex128)
    upper = np.empty(4, dtype=np.bool_)
    for i in range(n):
        if not _isfinite(s[i]):
            continue
        _fresh_labelled(s[i], beam[0], ws[0], upper)
        A, dA, B, dB = _parts(s[i], beam, ws, upper)
        for j in range(4):
            states[i, j] = ws[0, j]
            labels[i, j] = upper[j]
        states[i, 4] = A
        states[i, 5] = dA
        states[i, 6] = B
        states[i, 7] = dB
    return states, labels


@_jit
def merge_distinct(out: np.ndarray, new: np.ndarray, cols: np.ndarray) -> None:
    """Fill NaN slots ``cols`` of the rows of ``out`` (in place) with the finite roots of
    ``new`` (same rows) that are not already there (relative distance 1e-7), column by
    column of ``new``, each into the first free slot (``eigenvalues._merge_distinct``)."""
    for r in range(out.shape[0]):
        for j in range(new.shape[1]):
            cand = new[r, j]
            if not _isfinite(cand):
                continue
            scale = abs(cand) + 1e-6
            dup = False
            for k in range(out.shape[1]):
                if abs(out[r, k] - cand) / scale < 1e-7:  # False for NaN slots
                    dup = True
                    break
            if dup:
                continue
            for k in cols:
                if not _isfinite(out[r, k]):
                    out[r, k] = cand
                    break


# public names of the pieces the several-magnet kernels (`._array_kernels`) share
cdiv = _div
cmag = _mag
cisfinite = _isfinite
fresh_wavenumbers = _fresh
fresh_labelled = _fresh_labelled
track_wavenumbers = _track
