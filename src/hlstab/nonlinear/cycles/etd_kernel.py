"""Compiled kernel of shooting's fixed-grid flow (`hlstab.nonlinear.cycles.etd_flow`), numba
(docs/model.md section 13).

The fast solver's equations (`hlstab.nonlinear.solvers.fast.FastSystem`) with the guideway in
complex modal form: a real pole's state ``x_k`` is ``zeta = x_k``, a conjugate pair's block
``[[s, w], [-w, s]]`` on ``(x_k, x_k+1)`` is ``zeta = x_k - i x_k+1`` with ``zeta' = (s + i w)
zeta + b f``; ``C x = Re(c . zeta)``, ``C A x = Re(c p . zeta)``.  The magnet states
``mag = (z, u', q - b)``.  One step is Hochbruck and Ostermann's five-stage exponential
Runge-Kutta method of stiff order 4 (`coefficients` states its weights): the modes' linear
part exactly, the force through the stages' ``phi``-function weights, the magnet by the same
method's stages at ``z = 0`` (classical order 4).  Not the ETDRK4 of
`hlstab.nonlinear.batch_kernel`: its stiff order is 2, measured here as an error ~``h^2``
while the fit's moderately fast poles are under-resolved (docs/cycles-methods.md).

With ``tangent`` the step also carries the derivative of its result with respect to the start
and the gains (``K`` columns: ``Tz`` complex ``m x K``, ``Tm`` real ``3 x K``), the exact
derivative of the discrete step (forward mode through the stages, all columns at once), so
Newton's Jacobian and the monodromy are those of the map that the residual evaluates.

`advance` steps on the grid ``t_k = k h`` from ``t0`` (off the grid after an event: a short
first step to the next grid time; from ``t = 0`` first in growing substeps that resolve the
initial layer of a perturbed fast mode) to ``t_end`` and stops at the first event inside a
step: the current reaching 0 (also a dip below 0 and back within one step, found from the
cubic through the step's ends and their rates and confirmed by the step itself), the voltage
turning positive with the current off, collision, loss.  The event time is found by the
Illinois method on the step's own fraction (the step evaluated with a shorter length,
`locate`) and the step re-taken up to it, with its tangent.

Compile time (22-24 s of CPU into an empty cache): no literal ``True``/``False`` or integer
is passed to a kernel (each literal compiles the callee once more) and no slice assignment is
used (their broadcasting checks cost seconds to compile): loops instead; ``error_model="numpy"``
(no zero-division checks: no division here can be by zero but the secant's, which `locate`
guards by its bracket).
"""

from __future__ import annotations

import math

import numba
import numpy as np

# packed plant parameters
P_M, P_CM, P_R, P_GAP, P_MG, P_B, P_USS, P_GMAX, P_SR, P_KP, P_KD = range(11)
N_PRM = 11
# stages of the scheme (Hochbruck & Ostermann's five-stage exponential Runge-Kutta method of
# stiff order 4): their nodes' exponentials (0: 1, 1: e^{z/2}, 2: e^{z}); the magnet's stage
# weights (the scheme at z = 0) and final weights
STAGES = 5
NODE = np.array([0, 1, 1, 2, 1])
A0 = np.array([[0.0, 0.0, 0.0, 0.0, 0.0],
               [0.5, 0.0, 0.0, 0.0, 0.0],
               [0.0, 0.5, 0.0, 0.0, 0.0],
               [0.0, 0.5, 0.5, 0.0, 0.0],
               [0.25, 0.125, 0.125, 0.0, 0.0]])
B0 = np.array([1.0 / 6.0, 0.0, 0.0, 1.0 / 6.0, 2.0 / 3.0])
#: fast-math flags of the derivative's loops over its columns (as `hlstab.nonlinear.batch_kernel`:
#: reassociation lets them vectorise; no flag that assumes finite values)
FAST: set[str] = {"reassoc", "contract", "nsz", "arcp"}
#: a run-time False (a literal False or True passed to a kernel compiles it once more)
NO = np.zeros(1, dtype=np.bool_)
# events returned by advance
EV_NONE, EV_CURRENT, EV_VOLTAGE, EV_COLLISION, EV_LOST = 0, 1, 2, 3, 4


@numba.njit(cache=True, error_model="numpy")
def phi123(z):  # type: ignore[no-untyped-def]
    """``phi_1, phi_2, phi_3`` of the complex ``z``: below ``|z| = 1/2`` the series of ``phi_3``
    (16 terms: below 1e-17 of it) and ``phi_k = z phi_{k+1} + 1/k!``; else from ``e^z``."""
    if abs(z) < 0.5:
        p3 = 0j
        coef = 1.0 / 6.0  # 1 / (n + 3)!
        term = 1.0 + 0j  # z^n
        for n in range(16):
            p3 += coef * term
            term = term * z
            coef /= n + 4
        p2 = z * p3 + 0.5
        return z * p2 + 1.0, p2, p3
    ez = np.exp(z)
    return (ez - 1.0) / z, (ez - 1.0 - z) / (z * z), (ez - 1.0 - z - 0.5 * z * z) / (z * z * z)


@numba.njit(cache=True, error_model="numpy")
def coefficients(p, bz, c, h):  # type: ignore[no-untyped-def]
    """The tables of one step of length ``h`` (``z = p h`` per mode, ``phi_k`` of
    `phi123`, ``phi_k'`` at ``z / 2``):

    ``cA[i, j]`` = ``h b a_ij(z)`` (the stage weights: ``a21 = phi_1' / 2``, ``a31 = phi_1' / 2
    - phi_2'``, ``a32 = phi_2'``, ``a41 = phi_1 - 2 phi_2``, ``a42 = a43 = phi_2``, ``a52 = a53 =
    phi_2' / 2 - phi_3 + phi_2 / 4 - phi_3' / 2``, ``a54 = phi_2' / 4 - a52``, ``a51 = phi_1' / 2
    - 2 a52 - a54``), ``cB[i]`` = ``h b b_i(z)`` (``b1 = phi_1 - 3 phi_2 + 4 phi_3``, ``b4 =
    -phi_2 + 4 phi_3``, ``b5 = 4 phi_2 - 8 phi_3``), ``cE[r]`` the nodes' exponentials, ``cCE``
    and ``cCPE`` those times ``c`` and ``c p``, and the sums over the modes ``SA[i, j] = Re
    c.cA[i, j]``, ``SAp[i, j] = Re cp.cA[i, j]``."""
    m = p.size
    cA = np.zeros((STAGES, STAGES, m), dtype=np.complex128)
    cB = np.zeros((STAGES, m), dtype=np.complex128)
    cE = np.empty((3, m), dtype=np.complex128)
    cCE = np.empty((3, m), dtype=np.complex128)
    cCPE = np.empty((3, m), dtype=np.complex128)
    SA = np.zeros((STAGES, STAGES))
    SAp = np.zeros((STAGES, STAGES))
    for j in range(m):
        z = p[j] * h
        f1h, f2h, f3h = phi123(0.5 * z)
        f1, f2, f3 = phi123(z)
        hb = h * bz[j]
        a52 = 0.5 * f2h - f3 + 0.25 * f2 - 0.5 * f3h
        a54 = 0.25 * f2h - a52
        cA[1, 0, j] = 0.5 * f1h * hb
        cA[2, 0, j] = (0.5 * f1h - f2h) * hb
        cA[2, 1, j] = f2h * hb
        cA[3, 0, j] = (f1 - 2.0 * f2) * hb
        cA[3, 1, j] = f2 * hb
        cA[3, 2, j] = f2 * hb
        cA[4, 0, j] = (0.5 * f1h - 2.0 * a52 - a54) * hb
        cA[4, 1, j] = a52 * hb
        cA[4, 2, j] = a52 * hb
        cA[4, 3, j] = a54 * hb
        cB[0, j] = (f1 - 3.0 * f2 + 4.0 * f3) * hb
        cB[3, j] = (4.0 * f3 - f2) * hb
        cB[4, j] = (4.0 * f2 - 8.0 * f3) * hb
        cE[0, j] = 1.0
        cE[1, j] = np.exp(0.5 * z)
        cE[2, j] = np.exp(z)
        for r in range(3):
            cCE[r, j] = c[j] * cE[r, j]
            cCPE[r, j] = c[j] * p[j] * cE[r, j]
        for i in range(STAGES):
            for k in range(i):
                SA[i, k] += (c[j] * cA[i, k, j]).real
                SAp[i, k] += (c[j] * p[j] * cA[i, k, j]).real
    return cA, cB, cE, cCE, cCPE, SA, SAp


@numba.njit(cache=True, error_model="numpy")
def rates(s, on, prm, jac):  # type: ignore[no-untyped-def]
    """``(z', u'', (q - b)', f)`` at the stage ``s = (w, wp, z, u', q - b)`` (``w = C x``, ``wp
    = C A x``), and their derivatives into ``jac`` (4 x 7: the five inputs, then ``Kp``,
    ``Kd``; rows of the outputs)."""
    w, wp, z, v, eta = s[0], s[1], s[2], s[3], s[4]
    for i in range(4):
        for k in range(7):
            jac[i, k] = 0.0
    jac[0, 3] = 1.0
    q = prm[P_B] + eta
    Cm = prm[P_CM]
    if not on:
        return v, -prm[P_MG] / prm[P_M], 0.0, prm[P_MG]
    F = Cm * q * q
    f = prm[P_MG] - F
    D = prm[P_GAP] + w - z
    Dp = wp + prm[P_SR] * f - v
    Kp, Kd = prm[P_KP], prm[P_KD]
    two_c = 2.0 * Cm
    U = Kp * (D - prm[P_GAP]) + Kd * Dp + prm[P_USS]
    de = (U - prm[P_R] * q * D) / two_c
    dfq = -2.0 * Cm * q
    jac[1, 4] = -dfq / prm[P_M]
    jac[2, 0] = (Kp - prm[P_R] * q) / two_c
    jac[2, 1] = Kd / two_c
    jac[2, 2] = (-Kp + prm[P_R] * q) / two_c
    jac[2, 3] = -Kd / two_c
    jac[2, 4] = (Kd * prm[P_SR] * dfq - prm[P_R] * D) / two_c
    jac[2, 5] = (D - prm[P_GAP]) / two_c
    jac[2, 6] = Dp / two_c
    jac[3, 4] = dfq
    return v, -f / prm[P_M], de, f


@numba.njit(cache=True, error_model="numpy")
def base_sums(Z, k, coef, out):  # type: ignore[no-untyped-def]
    """``out[0, r] = Re c e^{c_r z}.Z[:, k]`` and ``out[1, r]`` the same with ``c p`` (the three
    nodes ``r``) for the column ``k`` of the modes ``Z`` (``m x K``)."""
    cCE, cCPE = coef[3], coef[4]
    for r in range(3):
        a = 0.0
        b = 0.0
        for j in range(Z.shape[0]):
            a += (cCE[r, j] * Z[j, k]).real
            b += (cCPE[r, j] * Z[j, k]).real
        out[0, r] = a
        out[1, r] = b


@numba.njit(cache=True, error_model="numpy")
def stage_input(i, base, mag0, hg, work):  # type: ignore[no-untyped-def]
    """The input ``s = (w, wp, z, u', q - b)`` of stage ``i`` into ``work[0]`` from the node sums
    ``base``, the start ``mag0`` and the earlier stages' forces and rates (``hg = (h, G, Kr,
    SA, SAp)``)."""
    h, G, Kr, SA, SAp = hg
    s = work[0][0]
    r = NODE[i]
    w, wp = base[0, r], base[1, r]
    s2, s3, s4 = mag0[0], mag0[1], mag0[2]
    for j in range(i):
        w += G[j] * SA[i, j]
        wp += G[j] * SAp[i, j]
        a = h * A0[i, j]
        s2 += a * Kr[j, 0]
        s3 += a * Kr[j, 1]
        s4 += a * Kr[j, 2]
    s[0], s[1], s[2], s[3], s[4] = w, wp, s2, s3, s4


@numba.njit(cache=True, error_model="numpy")
def finish(io, coef, h, on, GK):  # type: ignore[no-untyped-def]
    """The result of the step from the stages' forces ``G`` and rates ``Kr`` (``GK``):
    ``zo = E zeta + sum_i cB_i G_i``, ``mo = mag + h sum_i b_i(0) K_i`` (``q`` held with the
    current off); ``io = (zeta, mag, zo, mo)`` (also used for the tangent's columns)."""
    zeta, mag, zo, mo = io
    G, Kr = GK
    cB, cE = coef[1], coef[2]
    for j in range(zeta.size):
        zo[j] = cE[2, j] * zeta[j] + cB[0, j] * G[0] + cB[3, j] * G[3] + cB[4, j] * G[4]
    for r in range(3):
        acc = 0.0
        for i in range(STAGES):
            acc += B0[i] * Kr[i, r]
        mo[r] = mag[r] + h * acc
    if not on:
        mo[2] = mag[2]


@numba.njit(cache=True, error_model="numpy")
def new_work(m, K):  # type: ignore[no-untyped-def]
    """Scratch of `step`: ``(s, base, G, Kr, Js, -, -, zcol, -, zout, mout, (TB, dG, dK))``
    (the last for the derivative's ``K`` columns)."""
    return (np.empty((1, 5)), np.empty((2, 3)), np.empty(STAGES), np.empty((STAGES, 3)),
            np.empty((STAGES, 4, 7)), np.empty(STAGES), np.empty((STAGES, 3)),
            np.empty((m, 1), dtype=np.complex128), np.empty(3), np.empty(m, dtype=np.complex128),
            np.empty(3), (np.empty((6, K)), np.empty((STAGES, K)), np.empty((STAGES, 3, K))))


@numba.njit(cache=True, error_model="numpy")
def step(io, on, prm, coef, ht):  # type: ignore[no-untyped-def]
    """One step of length ``h`` (module docstring), ``ht = (h, tangent, work)`` (``work`` of
    `new_work`).  ``io = (st, out)``: the start ``st = (zeta, mag, Tz, Tm)`` and the result's
    four arrays (``Tz``, ``Tm`` untouched without ``tangent``); ``coef`` the tables of
    `coefficients` for ``h``; ``prm`` packed; the gains' columns are the last two of the
    tangent."""
    st, out = io
    h, tangent, work = ht
    zeta, mag, Tz, Tm = st
    zo, mo, Tzo, Tmo = out
    SA, SAp = coef[5], coef[6]
    s, base, G, Kr, Js = work[0], work[1], work[2], work[3], work[4]
    zc = work[7]
    for j in range(zeta.size):
        zc[j, 0] = zeta[j]
    base_sums(zc, 0, coef, base)
    hg = (h, G, Kr, SA, SAp)
    for i in range(STAGES):
        stage_input(i, base, mag, hg, work)
        dz, dv, de, f = rates(s[0], on, prm, Js[i])
        Kr[i, 0], Kr[i, 1], Kr[i, 2] = dz, dv, de
        G[i] = f
    finish((zeta, mag, zo, mo), coef, h, on, (G, Kr))
    if tangent:
        tw = work[11]
        tangent_bases(Tz, coef, tw[0])
        tangent_stages(Tm, coef, (h, Js, tw))
        tangent_finish(st, out, coef, (h, on, (tw[1], tw[2])))


@numba.njit(cache=True, fastmath=FAST, error_model="numpy")
def tangent_bases(Tz, coef, TB):  # type: ignore[no-untyped-def]
    """``TB[r, k] = Re c e^{c_r z}.Tz[:, k]`` and ``TB[3 + r, k]`` the same with ``c p``: the node
    sums of every column of the modes' derivative (columns innermost: contiguous)."""
    cCE, cCPE = coef[3], coef[4]
    m, K = Tz.shape
    for r in range(6):
        for k in range(K):
            TB[r, k] = 0.0
    for j in range(m):
        row = Tz[j]
        for r in range(3):
            ar, ai = cCE[r, j].real, cCE[r, j].imag
            br, bi = cCPE[r, j].real, cCPE[r, j].imag
            for k in range(K):
                tr, ti = row[k].real, row[k].imag
                TB[r, k] += ar * tr - ai * ti
                TB[3 + r, k] += br * tr - bi * ti


@numba.njit(cache=True, fastmath=FAST, error_model="numpy")
def tangent_stages(Tm, coef, how):  # type: ignore[no-untyped-def]
    """The stages' force and rate derivatives ``dG`` (``5 x K``), ``dK`` (``5 x 3 x K``) of every
    column (forward mode through the stages of `step` with its stage Jacobians ``Js``; the
    gains' columns ``K - 2``, ``K - 1``); ``how = (h, Js, (TB, dG, dK))``."""
    h, Js, tw = how
    TB, dG, dK = tw
    SA, SAp = coef[5], coef[6]
    K = Tm.shape[1]
    for i in range(STAGES):
        r = NODE[i]
        J = Js[i]
        for k in range(K):
            w, wp = TB[r, k], TB[3 + r, k]
            s2, s3, s4 = Tm[0, k], Tm[1, k], Tm[2, k]
            for j in range(i):
                g = dG[j, k]
                w += g * SA[i, j]
                wp += g * SAp[i, j]
                a = h * A0[i, j]
                s2 += a * dK[j, 0, k]
                s3 += a * dK[j, 1, k]
                s4 += a * dK[j, 2, k]
            for o in range(3):
                dK[i, o, k] = J[o, 0] * w + J[o, 1] * wp + J[o, 2] * s2 + J[o, 3] * s3 + J[o, 4] * s4
            dG[i, k] = J[3, 0] * w + J[3, 1] * wp + J[3, 2] * s2 + J[3, 3] * s3 + J[3, 4] * s4
        for o in range(3):
            dK[i, o, K - 2] += J[o, 5]
            dK[i, o, K - 1] += J[o, 6]
        dG[i, K - 2] += J[3, 5]
        dG[i, K - 1] += J[3, 6]


@numba.njit(cache=True, fastmath=FAST, error_model="numpy")
def tangent_finish(st, out, coef, how):  # type: ignore[no-untyped-def]
    """The step's derivative from the stages' (`tangent_stages`): ``how = (h, on, (dG, dK))``."""
    h, on, dd = how
    dG, dK = dd
    _, _, Tz, Tm = st
    _, _, Tzo, Tmo = out
    cB, cE = coef[1], coef[2]
    m, K = Tz.shape
    for j in range(m):
        e, b0, b3, b4 = cE[2, j], cB[0, j], cB[3, j], cB[4, j]
        for k in range(K):
            Tzo[j, k] = e * Tz[j, k] + b0 * dG[0, k] + b3 * dG[3, k] + b4 * dG[4, k]
    for r in range(3):
        held = r == 2 and not on
        for k in range(K):
            acc = 0.0
            for i in range(STAGES):
                acc += B0[i] * dK[i, r, k]
            Tmo[r, k] = Tm[r, k] if held else Tm[r, k] + h * acc


@numba.njit(cache=True, error_model="numpy")
def observe(zeta, mag, prm, coef):  # type: ignore[no-untyped-def]
    """Gap, the current's ``q = I / gap`` and the voltage with the current off (before any
    limit) of a state."""
    c, cp = coef[3][0], coef[4][0]
    w = 0.0
    wp = 0.0
    for j in range(zeta.size):
        w += (c[j] * zeta[j]).real
        wp += (cp[j] * zeta[j]).real
    D = prm[P_GAP] + w - mag[0]
    U_off = prm[P_KP] * (D - prm[P_GAP]) + prm[P_KD] * (wp + prm[P_SR] * prm[P_MG] - mag[1]) + prm[P_USS]
    return D, prm[P_B] + mag[2], U_off, w, wp


@numba.njit(cache=True, error_model="numpy")
def current_rate(zeta, mag, on, prm, coef):  # type: ignore[no-untyped-def]
    """``q'`` of a state in mode ``on`` (a run-time bool, never a literal: each literal would
    compile the callees once more)."""
    _, _, _, w, wp = observe(zeta, mag, prm, coef)
    s = np.empty(5)
    s[0], s[1], s[2], s[3], s[4] = w, wp, mag[0], mag[1], mag[2]
    _, _, de, _ = rates(s, on, prm, np.empty((4, 7)))
    return de


@numba.njit(cache=True, error_model="numpy")
def event_value(kind, zeta, mag, prm, coef):  # type: ignore[no-untyped-def]
    """The event function of ``kind`` (negative before the event, >= 0 at and after it)."""
    D, q, U_off, _, _ = observe(zeta, mag, prm, coef)
    if kind == EV_COLLISION:
        return -D
    if kind == EV_LOST:
        return D - prm[P_GMAX]
    if kind == EV_CURRENT:
        return -q
    return U_off


@numba.njit(cache=True, error_model="numpy")
def first_event(zeta, mag, on, prm, coef):  # type: ignore[no-untyped-def]
    """The event whose function is >= 0 at the end of a step (none: ``EV_NONE``)."""
    D, q, U_off, _, _ = observe(zeta, mag, prm, coef)
    if D <= 0.0:
        return EV_COLLISION
    if D >= prm[P_GMAX]:
        return EV_LOST
    if on and q < 0.0:
        return EV_CURRENT
    if (not on) and U_off > 0.0:
        return EV_VOLTAGE
    return EV_NONE


@numba.njit(cache=True, error_model="numpy")
def partial(st, on, prm, modal, hw):  # type: ignore[no-untyped-def]
    """The state ``(zeta, mag)`` after a step of length ``hw[0]`` from ``st`` without the tangent:
    the scratch arrays ``work[9]``, ``work[10]`` of ``hw[1]`` (`new_work`), overwritten by the
    next call."""
    he, work = hw
    p, bz, c = modal
    zt, mt = work[9], work[10]
    dummy = (st[2], st[3], st[2], st[3])
    step(((st[0], st[1], st[2], st[3]), (zt, mt, dummy[2], dummy[3])), on, prm,
         coefficients(p, bz, c, he), (he, NO[0], work))
    return zt, mt


@numba.njit(cache=True, error_model="numpy")
def dip(st, trial, prm, modal, hw):  # type: ignore[no-untyped-def]
    """A dip of the current below 0 and back inside a step of length ``hw[0]`` (mode on) from
    ``st`` to ``trial = (zeta, mag)``: the step fraction where the cubic through the ends and
    their rates is smallest if the step's own state is below 0 there, else 0 (``hw = (hs,
    work, coef, on)``, ``coef`` the step's tables)."""
    hs, work, coef, on = hw
    mag = st[1]
    r0 = work[3][0, 2]  # q' at the start: the first stage's rate (the step just taken)
    if r0 >= 0.0:
        return 0.0
    r1 = current_rate(trial[0], trial[1], on, prm, coef)
    if r1 <= 0.0:
        return 0.0
    q0 = prm[P_B] + mag[2]
    q1 = prm[P_B] + trial[1][2]
    best = 1.0
    qmin = min(q0, q1)
    for ii in range(1, 32):
        th = ii / 32.0
        u2 = (1 - th) * (1 - th)
        qq = ((1 + 2 * th) * u2 * q0 + th * u2 * hs * r0
              + th * th * (3 - 2 * th) * q1 + th * th * (th - 1) * hs * r1)
        if qq < qmin:
            qmin, best = qq, th
    if qmin >= 0.25 * min(q0, q1):
        return 0.0
    _, mt = partial(st, on, prm, modal, (best * hs, work))
    return best if prm[P_B] + mt[2] < 0.0 else 0.0


@numba.njit(cache=True, error_model="numpy")
def locate(ev, st, on, prm, modal_hw):  # type: ignore[no-untyped-def]
    """The fraction of the step (``modal_hw = (modal, hs, theta_hi, work)``) at which the event
    ``ev`` happens, below ``theta_hi``: the Illinois method on the step's own fraction
    (bisection every third iteration and whenever the secant leaves the bracket), to 1e-14
    of the step; the side where the event function is >= 0, the midpoint for the current."""
    modal, hs, theta_hi, work = modal_hw
    coef0 = coefficients(modal[0], modal[1], modal[2], hs)
    lo, hi = 0.0, theta_hi
    g_lo = event_value(ev, st[0], st[1], prm, coef0)
    zt, mt = partial(st, on, prm, modal, (hi * hs, work))
    g_hi = event_value(ev, zt, mt, prm, coef0)
    if not (g_lo < 0.0 <= g_hi):  # no proper bracket (an event at the start): bisection only
        g_lo, g_hi = -1.0, 1.0
    side = 0
    for it in range(100):
        if hi - lo <= 1e-14:
            break
        x = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
        if it % 3 == 2 or not lo < x < hi:
            x = 0.5 * (lo + hi)
        zt, mt = partial(st, on, prm, modal, (x * hs, work))
        g = event_value(ev, zt, mt, prm, coef0)
        if g >= 0.0:
            hi, g_hi = x, g
            if side == 1:
                g_lo *= 0.5
            side = 1
        else:
            lo, g_lo = x, g
            if side == -1:
                g_hi *= 0.5
            side = -1
    return hi if ev != EV_CURRENT else 0.5 * (lo + hi)


@numba.njit(cache=True, error_model="numpy")
def next_time(t, span, sub):  # type: ignore[no-untyped-def]
    """The end of the step from ``t`` (``span = (t_end, h)``): the next grid time ``k h`` or
    ``t_end``, or within the first steps ``t + sub``."""
    t_end, h = span
    k = math.floor(t / h * (1.0 + 1e-14) + 1e-9)
    tg = (k + 1) * h
    if tg <= t * (1.0 + 1e-14) + 1e-300:
        tg += h
    t1 = min(tg, t_end)
    if 0.0 < sub < h:
        t1 = min(t + sub, t1)
    return t1


@numba.njit(cache=True, error_model="numpy")
def record(rec, t, zeta, mag):  # type: ignore[no-untyped-def]
    """A step's start into ``rec = (times, zetas, mags, count)``."""
    rt, rz, rm, count = rec
    i = count[0]
    if i < rt.size:
        rt[i] = t
        for j in range(zeta.size):
            rz[i, j] = zeta[j]
        for j in range(3):
            rm[i, j] = mag[j]
        count[0] = i + 1


@numba.njit(cache=True, error_model="numpy")
def copy_state(src, dst, tangent):  # type: ignore[no-untyped-def]
    """``dst = src`` for the states ``(zeta, mag, Tz, Tm)`` (the derivative with ``tangent``)."""
    for j in range(src[0].size):
        dst[0][j] = src[0][j]
    for j in range(3):
        dst[1][j] = src[1][j]
    if tangent:  # loops, not slice assignments (whose broadcasting checks cost seconds to compile)
        Tz, Tm, Tzs, Tms = dst[2], dst[3], src[2], src[3]
        for j in range(Tz.shape[0]):
            for k in range(Tz.shape[1]):
                Tz[j, k] = Tzs[j, k]
        for j in range(3):
            for k in range(Tm.shape[1]):
                Tm[j, k] = Tms[j, k]


@numba.njit(cache=True, error_model="numpy")
def advance(st, on, prm, modal, plan):  # type: ignore[no-untyped-def]
    """Step ``st = (zeta, mag, Tz, Tm)`` (updated in place) on the grid ``k h`` from ``t0`` to
    ``t_end``, stopping at the first event (module docstring); ``plan = (full, t_span,
    tangent, rec)``: ``full`` the coefficients of ``h``, ``t_span = (t0, t_end, h, sub,
    ratio)`` (with ``sub > 0`` the first steps are substeps ``sub``, ``sub ratio``, ... up to
    ``h``: the initial layer of a perturbed fast mode resolved, module docstring), each
    step's start recorded in ``rec = (times, zetas, mags, count)`` (`record`: the dense
    output); ``modal = (p, bz, c)``.  Returns ``(event, time reached)``."""
    full, t_span, tangent, rec = plan
    zeta, mag, Tz, Tm = st
    t0, t_end, h, sub, ratio = t_span
    work = new_work(zeta.size, Tz.shape[1])
    out = (np.empty_like(zeta), np.empty(3), np.empty_like(Tz), np.empty_like(Tm))
    t = t0
    while t < t_end * (1.0 - 1e-15) - 1e-300:
        t1 = next_time(t, (t_end, h), sub)
        sub = sub * ratio if sub > 0.0 else sub
        hs = t1 - t
        coef = full if abs(hs - h) <= 1e-12 * h else coefficients(modal[0], modal[1], modal[2], hs)
        record(rec, t, zeta, mag)
        step((st, out), on, prm, coef, (hs, tangent, work))
        ev = first_event(out[0], out[1], on, prm, coef)
        theta_hi = 1.0
        if ev == EV_NONE and on:
            theta_hi = dip(st, (out[0], out[1]), prm, modal, (hs, work, coef, on))
            ev = EV_CURRENT if theta_hi > 0.0 else EV_NONE
        if ev != EV_NONE:
            hs *= locate(ev, st, on, prm, (modal, hs, theta_hi, work))
            step((st, out), on, prm, coefficients(modal[0], modal[1], modal[2], hs), (hs, tangent, work))
        copy_state(out, st, tangent)
        if ev != EV_NONE:
            return ev, t + hs
        t = t1
    return EV_NONE, t_end


@numba.njit(cache=True, error_model="numpy")
def last_at_or_before(rt, n, t):  # type: ignore[no-untyped-def]
    """The last index ``i < n`` with ``rt[i] <= t`` (0 if none): bisection on the sorted times."""
    lo, hi = 0, n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if rt[mid] <= t:
            lo = mid
        else:
            hi = mid
    return lo


@numba.njit(cache=True, error_model="numpy")
def evaluate(times, on, prm, modal, rec):  # type: ignore[no-untyped-def]
    """The states at ``times`` (inside the recorded steps ``rec = (times, zetas, mags, count)``
    of one segment of mode ``on``): each from the start of its step, by the step itself with
    the shorter length.  Returns ``(zetas, mags)`` (``k x m``, ``k x 3``)."""
    rt, rz, rm, n = rec
    m = modal[0].size
    k = times.size
    outz = np.empty((k, m), dtype=np.complex128)
    outm = np.empty((k, 3))
    dz = np.empty((m, 1), dtype=np.complex128)
    work = new_work(m, dz.shape[1])
    dm = np.empty((3, 1))
    for ii in range(k):
        t = times[ii]
        i = last_at_or_before(rt, n, t)
        hs = t - rt[i]
        zt, mt = rz[i], rm[i]
        if hs > 0.0:
            zt, mt = partial((rz[i], rm[i], dz, dm), on, prm, modal, (hs, work))
        for j in range(m):
            outz[ii, j] = zt[j]
        for j in range(3):
            outm[ii, j] = mt[j]
    return outz, outm
