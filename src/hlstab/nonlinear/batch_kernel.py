"""Compiled kernel of the batched integrator (`hlstab.nonlinear.batch`), numba.

One point's state is ``x = [Re xi_1..m, Im xi_1..m]`` (the guideway modes) and
``mag = [z, vz, eta, w, wp]`` (the magnet states plus the cached beam deflection
``w = sum_j c_j Re(r_j xi_j)`` and its rate ``wp = sum_j c_j Re(r_j p_j xi_j)``).
Real arithmetic throughout, so that the loops over modes vectorise.  ETDRK4 (Cox &
Matthews) with the coefficients of `coefficients`; events inside a step are
located by linear interpolation and the step is re-taken up to them
(`grid_step`).  Every point is independent (``prange``): the results do not
depend on the number of threads.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# packed plant parameters
M_, CM, R_, GAP, MG, B_, USS, UMAX, GMAX, SR = range(10)
# point status codes
RUNNING, COLLIDED, LOST, STOPPED = 0, 1, 2, 3
# rows of the coefficient table (per mode)
(ER, EI, A2R, A2I, A2PR, A2PI, A3R, A3I, A3PR, A3PI,
 F1R, F1I, F2R, F2I, F3R, F3I, AR, AI, APR, API) = range(20)
N_ROWS = 20

#: fast-math flags of the arithmetic kernels: reassociation lets the loops over modes
#: vectorise; no flag that assumes finite values (NaN and inf keep their meaning)
_FAST: set[str] = {"reassoc", "contract", "nsz", "arcp"}


@numba.njit(cache=True)
def phis(z):  # type: ignore[no-untyped-def]
    """``phi_1, phi_2, phi_3`` of the complex ``z`` (power series below ``|z| = 0.5``)."""
    if abs(z) < 0.5:
        p1 = p2 = p3 = 0j
        term = 1.0 + 0j  # z^n
        f1, f2, f3 = 1.0, 2.0, 6.0  # (n+1)!, (n+2)!, (n+3)!
        for n in range(18):
            p1 += term / f1
            p2 += term / f2
            p3 += term / f3
            term = term * z
            f1 *= n + 2
            f2 *= n + 3
            f3 *= n + 4
        return p1, p2, p3
    ez = np.exp(z)
    return (ez - 1.0) / z, (ez - 1.0 - z) / (z * z), (ez - 1.0 - z - 0.5 * z * z) / (z * z * z)


@numba.njit(cache=True)
def coefficients(p, a, ap, h):  # type: ignore[no-untyped-def]
    """The coefficient table (rows above) and the four scalar sums of one step ``h``.

    ETDRK4: ``E = e^{ph}``, ``E2 = e^{ph/2}``, ``Q = (h/2) phi_1(ph/2)``,
    ``f1 = h (phi_1 - 3 phi_2 + 4 phi_3)``, ``f2 = h (phi_2 - 2 phi_3)``,
    ``f3 = h (4 phi_3 - phi_2)``; ``A2 = a E2`` and ``A3 = a E`` (``a = c r``,
    ``ap = c r p``) give the deflection of the stages; sums ``Re a.Q``, ``Re ap.Q``,
    ``Re a.E2 Q``, ``Re ap.E2 Q``.
    """
    m = p.size
    cf = np.empty((N_ROWS, m))
    cs = np.zeros(4)
    for j in range(m):
        z = p[j] * h
        q1, _, _ = phis(0.5 * z)
        p1, p2, p3 = phis(z)
        E = np.exp(z)
        E2 = np.exp(0.5 * z)
        Q = 0.5 * h * q1
        vals = (E, a[j] * E2, ap[j] * E2, a[j] * E, ap[j] * E, h * (p1 - 3.0 * p2 + 4.0 * p3),
                h * (p2 - 2.0 * p3), h * (4.0 * p3 - p2), a[j], ap[j])
        for k in range(10):
            cf[2 * k, j] = vals[k].real
            cf[2 * k + 1, j] = vals[k].imag
        cs[0] += (a[j] * Q).real
        cs[1] += (ap[j] * Q).real
        cs[2] += (a[j] * E2 * Q).real
        cs[3] += (ap[j] * E2 * Q).real
    return cf, cs


@numba.njit(cache=True, fastmath=_FAST)
def magnet(defl, st, on, gains, prm):  # type: ignore[no-untyped-def]
    """Rates of ``z``, ``vz``, ``eta`` and the force on the beam ``f = M g - F``, at the beam
    deflection ``defl = (w, wp)``, the magnet state ``st = (z, vz, eta)`` and the gains
    ``gains = (Kp, Kd)``."""
    w, wp = defl
    z, vz, eta = st
    Kp, Kd = gains
    q = prm[B_] + eta
    F = prm[CM] * q * q if on else 0.0
    f = prm[MG] - F
    D = prm[GAP] + w - z
    Dp = wp + prm[SR] * f - vz
    de = 0.0
    if on:
        U = Kp * (D - prm[GAP]) + Kd * Dp + prm[USS]
        U = min(max(U, -prm[UMAX]), prm[UMAX])
        de = (U - prm[R_] * q * D) / (2.0 * prm[CM])
    return vz, -f / prm[M_], de, f


@numba.njit(cache=True, fastmath=_FAST)
def observe(mag, on, gains, prm):  # type: ignore[no-untyped-def]
    """Gap, gap rate, force and the voltage with the current at zero (before the limit)."""
    Kp, Kd = gains
    z, vz, eta, w, wp = mag[0], mag[1], mag[2], mag[3], mag[4]
    q = prm[B_] + eta
    F = prm[CM] * q * q if on else 0.0
    D = prm[GAP] + w - z
    Dp = wp + prm[SR] * (prm[MG] - F) - vz
    U_off = Kp * (D - prm[GAP]) + Kd * (wp + prm[SR] * prm[MG] - vz) + prm[USS]
    return D, Dp, F, U_off


@numba.njit(cache=True, fastmath=_FAST)
def deflection(x, cf):  # type: ignore[no-untyped-def]
    """``(w, wp)`` of the modes ``x``."""
    m = cf.shape[1]
    w = wp = 0.0
    for j in range(m):
        w += cf[AR, j] * x[j] - cf[AI, j] * x[m + j]
        wp += cf[APR, j] * x[j] - cf[API, j] * x[m + j]
    return w, wp


@numba.njit(cache=True, fastmath=_FAST)
def step(arrs, on, pars, coef, h):  # type: ignore[no-untyped-def]
    """One ETDRK4 step of length ``h`` from ``(x, mag)`` to ``(out, new)``, ``arrs = (x, mag,
    out, new)``; ``pars = (gains, prm)``, ``coef = (cf, cs)`` (`coefficients` of ``h``).
    (The tuples are built once per point, not per step: building them costs time.)"""
    x, mag, out, new = arrs
    gains, prm = pars
    cf, cs = coef
    m = cf.shape[1]
    se2 = se2p = se = sep = 0.0
    for j in range(m):
        xr, xi = x[j], x[m + j]
        se2 += cf[A2R, j] * xr - cf[A2I, j] * xi
        se2p += cf[A2PR, j] * xr - cf[A2PI, j] * xi
        se += cf[A3R, j] * xr - cf[A3I, j] * xi
        sep += cf[A3PR, j] * xr - cf[A3PI, j] * xi
    z, vz, eta = mag[0], mag[1], mag[2]
    dz1, dv1, de1, fu = magnet((mag[3], mag[4]), (z, vz, eta), on, gains, prm)
    hh = 0.5 * h
    dz2, dv2, de2, fa = magnet((se2 + fu * cs[0], se2p + fu * cs[1]),
                               (z + hh * dz1, vz + hh * dv1, eta + hh * de1), on, gains, prm)
    dz3, dv3, de3, fb = magnet((se2 + fa * cs[0], se2p + fa * cs[1]),
                               (z + hh * dz2, vz + hh * dv2, eta + hh * de2), on, gains, prm)
    g = 2.0 * fb - fu
    dz4, dv4, de4, fc = magnet((se + fu * cs[2] + g * cs[0], sep + fu * cs[3] + g * cs[1]),
                               (z + h * dz3, vz + h * dv3, eta + h * de3), on, gains, prm)
    fab = 2.0 * (fa + fb)
    w = wp = 0.0
    for j in range(m):
        xr, xi = x[j], x[m + j]
        yr = cf[ER, j] * xr - cf[EI, j] * xi + cf[F1R, j] * fu + cf[F2R, j] * fab + cf[F3R, j] * fc
        yi = cf[ER, j] * xi + cf[EI, j] * xr + cf[F1I, j] * fu + cf[F2I, j] * fab + cf[F3I, j] * fc
        out[j] = yr
        out[m + j] = yi
        w += cf[AR, j] * yr - cf[AI, j] * yi
        wp += cf[APR, j] * yr - cf[API, j] * yi
    h6 = h / 6.0
    new[0] = z + h6 * (dz1 + 2.0 * dz2 + 2.0 * dz3 + dz4)
    new[1] = vz + h6 * (dv1 + 2.0 * dv2 + 2.0 * dv3 + dv4)
    new[2] = eta + h6 * (de1 + 2.0 * de2 + 2.0 * de3 + de4) if on else eta
    new[3] = w
    new[4] = wp


@numba.njit(cache=True)
def _event(mag, new, on, gains, prm):  # type: ignore[no-untyped-def]
    """The first event in the step from ``mag`` to ``new``:
    ``(kind, theta)``, kind 0 none, 1 collision, 2 lost, 3 current reaching zero, 4 voltage
    turning positive with the current at zero; ``theta`` the step fraction up to it."""
    D0, _, _, U0 = observe(mag, on, gains, prm)
    D1, _, _, U1 = observe(new, on, gains, prm)
    kind = 0
    theta = 1.0
    if D1 <= 0.0:
        kind, theta = 1, D0 / (D0 - D1)
    elif D1 > prm[GMAX]:
        kind, theta = 2, (prm[GMAX] - D0) / (D1 - D0)
    elif on and prm[B_] + new[2] < 0.0:
        q0 = prm[B_] + mag[2]
        kind, theta = 3, q0 / (q0 - (prm[B_] + new[2]))
    elif (not on) and U1 > 0.0:
        kind, theta = 4, (-U0 / (U1 - U0)) if U0 < 0.0 else 0.0
    return kind, theta


@numba.njit(cache=True)
def grid_step(arrs, on, pars, modes, ht):  # type: ignore[no-untyped-def]
    """Advance one point by one grid step ``h`` from time ``t`` (``ht = (h, t)``), events
    included (module docstring).

    ``arrs = (x, mag, tmp, new)``: ``x`` and ``mag`` are updated in place, ``tmp`` and
    ``new`` are scratch of the same sizes; ``pars = (gains, prm)``; ``modes = (p, a, ap,
    (cf, cs))``: the guideway modes and the coefficients of ``h``.  Returns ``(on, status,
    event_time, impact_speed)``.
    """
    x, mag, tmp, new = arrs
    gains, prm = pars
    h, t = ht
    remaining = h
    tt = t
    full = True
    for _ in range(12):
        if remaining <= 1e-12 * h:
            break
        if full:
            step(arrs, on, pars, modes[3], remaining)
        else:
            step(arrs, on, pars, coefficients(modes[0], modes[1], modes[2], remaining), remaining)
        kind, theta = _event(mag, new, on, gains, prm)
        if kind == 0:
            x[:] = tmp
            mag[:] = new
            return on, RUNNING, math.nan, math.nan
        he = min(max(theta, 0.0), 1.0) * remaining
        if he > 0.0:
            step(arrs, on, pars, coefficients(modes[0], modes[1], modes[2], he), he)
            x[:] = tmp
            mag[:] = new
        tt += he
        remaining -= he
        full = False
        if kind == 1 or kind == 2:
            _, Dp, _, _ = observe(mag, on, gains, prm)
            return on, (COLLIDED if kind == 1 else LOST), tt, -Dp
        mag[2] = -prm[B_]  # the current sits exactly at zero at a switch
        if kind == 3:
            _, _, _, Uz = observe(mag, False, gains, prm)
            on = Uz >= 0.0  # touching zero with U >= 0: it does not reverse
        else:
            on = True
    return on, RUNNING, math.nan, math.nan


@numba.njit(cache=True, parallel=True)
def advance(on, points, plant, modes, run):  # type: ignore[no-untyped-def]
    """Advance every running point by ``n_steps`` grid steps, a sample every ``per_out``
    steps into column ``col0 + k`` of the histories; a stopped point's last sample is its
    event and ``events[i] = (time, impact speed, samples)``.

    Per point, updated in place: ``on`` (the current flows) and ``points = (xs, mag, status,
    events)``; ``plant = (gains, prm)`` (per-point gains, the packed plant); ``modes = (p, a,
    ap, cf, cs)`` (`grid_step`); ``run = (h, t0, n_steps, per_out, col0, hist_gap,
    hist_force)``.  (``on`` stays a separate argument: inside the tuple the results changed
    in the last bits at points with current switching, measured.)"""
    xs, mag, status, events = points
    gains, prm = plant
    p, a, ap, cf, cs = modes
    h, t0, n_steps, per_out, col0, hist_gap, hist_force = run
    P = xs.shape[0]
    for i in numba.prange(P):
        if status[i] != RUNNING:
            continue
        tmp = np.empty(xs.shape[1])
        new = np.empty(5)
        row = xs[i]
        mg = mag[i]
        w, wp = deflection(row, cf)
        mg[3] = w
        mg[4] = wp
        g = (gains[i, 0], gains[i, 1])
        arrs = (row, mg, tmp, new)
        gm = (p, a, ap, (cf, cs))
        pars = (g, prm)
        oni = on[i]
        for k in range(n_steps):
            oni, st, te, imp = grid_step(arrs, oni, pars, gm, (h, t0 + k * h))
            if st != RUNNING:
                status[i] = st
                events[i, 0] = te
                events[i, 1] = imp
                D, _, F, _ = observe(mg, oni, g, prm)
                c = min(col0 + k // per_out + 1, hist_gap.shape[1] - 1)
                hist_gap[i, c] = D
                hist_force[i, c] = F
                events[i, 2] = c + 1
                break
            if (k + 1) % per_out == 0:
                D, _, F, _ = observe(mg, oni, g, prm)
                c = col0 + (k + 1) // per_out
                hist_gap[i, c] = D
                hist_force[i, c] = F
        on[i] = oni
