"""The guideway's time-domain kernel ``G0(t)`` and its convolution weights (docs/model.md sections 5, 8).

``G0(t)`` is the beam displacement under the vehicle at time ``t`` after a unit
upward impulse applied there at ``t = 0``; its Laplace transform is
``G0hat(s)`` (`hlstab.model.guideway.Beam.receptance`).  This module computes it
in two independent ways:

* `modal_impulse_response` - the exact modal form of docs/model.md section 5,

      G0(t) = exp(-beta t) / (pi rho) * integral_0^inf cos(kappa v t) sin(omega_d t) / omega_d dkappa,

  by quadrature in ``kappa``: Gauss-Legendre panels on ``[0, K0]`` (the
  integrand ``sin(omega_d t)/omega_d`` is an entire function of
  ``omega_d^2``, so the points where ``omega_d^2 = 0`` need no care) and, for the
  oscillatory tail ``kappa > K0``, the exponentials ``exp(i (omega_d +- kappa v) t)``
  continued analytically onto the ray ``kappa = K0 + r exp(i pi/4)``, where they
  decay like ``exp(-a r^2 t)`` (``a = sqrt(EI/rho)``).  It needs no receptance
  and is the independent reference; `laplace_transform` checks it against
  ``G0hat`` on ``Re s > 0``.
* `beam_weights` - the convolution weights of the reference solver from
  ``G0hat`` by Laplace inversion: the large-``s`` expansion
  ``G0hat ~ (s + beta)^(-3/2) sum_q c_q (s + beta)^(-q)``
  (`asymptotic_coefficients`, re-expanded about ``s = -sigma``) is inverted
  in closed form (incomplete gamma functions: the ``t^(1/2)`` start is exact),
  and the smooth remainder by FFT on the Bromwich line.

The weights (`ConvolutionWeights`) are those of the published scheme
(docs/model.md section 8): the force is linear inside each step ``h``, so the
convolution ``w0(t_n) - w0_ss = -int_0^t_n G0(t_n - tau) (F - M g) dtau`` is a sum of
triangle-pulse (hat) responses ``W_m = int G0(m h - tau) Lambda(tau) dtau``
(``Lambda`` the hat of half-width ``h``), plus the half hat ``P_n`` of the first
node; ``W_0`` (the half hat on ``[t_n - h, t_n]``) is the instantaneous part.
`state_space_weights` gives the same weights exactly for a rational
(state-space) guideway, by matrix exponentials.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special

from ..model.guideway import Beam

if TYPE_CHECKING:
    from ..model.guideway import Guideway
    from ..nonlinear.rational import StateSpaceGuideway

__all__ = [
    "ConvolutionWeights",
    "asymptotic_coefficients",
    "asymptotic_receptance",
    "beam_weights",
    "kernel_weights",
    "laplace_transform",
    "cross_weights",
    "modal_cross_response",
    "modal_impulse_response",
    "state_space_weights",
]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

_GL_NODES = 24
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_GL_NODES)


def _beam_scales(beam: Beam) -> tuple[float, float, float]:
    """``beta = c_d/(2 rho)`` (1/s), ``a = sqrt(EI/rho)`` (m^2/s), ``omega_c^2 = k_d/rho - beta^2``."""
    beta = beam.c_d / (2.0 * beam.rho)
    a = math.sqrt(beam.EI / beam.rho)
    return beta, a, beam.k_d / beam.rho - beta * beta


# --------------------------------------------------------------------------- modal form


def _panel_nodes(edges: Float) -> tuple[Float, Float]:
    """Composite Gauss-Legendre nodes and weights on consecutive panels ``edges``."""
    lo, hi = edges[:-1, None], edges[1:, None]
    half = 0.5 * (hi - lo)
    x = (lo + half * (1.0 + _GL_X)).ravel()
    w = (half * _GL_W).ravel()
    return x, w


def _sin_over_omega(z: Float, t: float) -> Float:
    """``sin(sqrt(z) t) / sqrt(z)`` for real ``z`` (an entire function of ``z``)."""
    if z.min() > 0:
        r = np.sqrt(z)
        return np.sin(r * t) / r
    out = np.empty_like(z)
    pos = z > 0
    neg = z < 0
    r = np.sqrt(np.abs(z))
    out[pos] = np.sin(r[pos] * t) / r[pos]
    out[neg] = np.sinh(r[neg] * t) / r[neg]
    out[~(pos | neg)] = t
    return out


def modal_impulse_response(beam: Beam, v: float, t: ArrayLike) -> Float:
    """``G0(t)`` (m/(N s)) at speed ``v`` (m/s) from the modal form of docs/model.md section 5.

    Independent of the receptance: quadrature in ``kappa`` with the tail on the
    ray ``K0 + r exp(i pi/4)`` (see the module docstring).  Accurate to about
    ``1e-11`` relative to ``max |G0|``; the cost grows linearly with ``t``
    (the integrand on ``[0, K0]`` oscillates about ``(omega_d(K0) + K0 v) t``
    radians), so it is meant for checks, not for long kernels.
    """
    t_arr = np.atleast_1d(np.asarray(t, dtype=float))
    if np.any(t_arr < 0):
        raise ValueError("G0(t) is defined for t >= 0")
    beta, a, wc2 = _beam_scales(beam)
    r_branch = (abs(wc2) / (a * a)) ** 0.25  # |kappa| of the branch points of omega_d
    K0 = max(1.5 * r_branch, v / (2.0 * a) * 1.05, 1e-12)
    out = np.zeros_like(t_arr)
    theta = np.exp(0.25j * np.pi)
    for idx, ti in np.ndenumerate(t_arr):
        if ti == 0.0:
            continue
        # --- [0, K0]: the real, entire integrand cos(kappa v t) sin(omega_d t)/omega_d
        wK = math.sqrt(max(a * a * K0**4 + wc2, 0.0))
        phase = (wK + K0 * v) * ti + abs(wc2) ** 0.5 * ti
        n_pan = max(4, int(math.ceil(phase / (4.0 * np.pi))))  # <= 2 periods per panel
        k, wk = _panel_nodes(np.linspace(0.0, K0, n_pan + 1))
        seg = np.dot(wk, np.cos(k * v * ti) * _sin_over_omega(a * a * k**4 + wc2, ti))
        # --- tail: Im of the ray integral of (e^{i(w+kv)t} + e^{i(w-kv)t}) / (2 w)
        # |integrand| <= exp(-a r^2 t - (sqrt2 a K0 - v/sqrt2) r t) / |w|: stop at exponent 46
        lin = (math.sqrt(2.0) * a * K0 - v / math.sqrt(2.0)) * ti
        quad = a * ti
        r_max = (-lin + math.sqrt(lin * lin + 4.0 * quad * 46.0)) / (2.0 * quad)
        # phase along the ray is linear in r (Re kappa^2 = K0^2 + sqrt2 K0 r): <= 1 period per panel
        rate = (math.sqrt(2.0) * a * K0 + v / math.sqrt(2.0)) * ti
        n_osc = int(math.ceil(rate * r_max / (2.0 * np.pi)))
        geo = K0 * np.geomspace(1.0 / 64.0, max(r_max / K0, 1.0 / 32.0), 40)
        edges = np.unique(np.concatenate([[0.0], geo[geo < r_max], np.linspace(0, r_max, n_osc + 2)]))
        r, wr = _panel_nodes(edges)
        kap = K0 + r * theta
        k2 = kap * kap
        om = a * k2 * np.sqrt(1.0 + wc2 / (a * a * k2 * k2))
        f = (np.exp(1j * (om + kap * v) * ti) + np.exp(1j * (om - kap * v) * ti)) / (2.0 * om)
        tail = np.imag(theta * np.dot(wr, f))
        out[idx] = math.exp(-beta * ti) / (np.pi * beam.rho) * (seg + tail)
    return out if np.ndim(t) else out[0]


def modal_cross_response(beam: Beam, v: float, x: float, t: ArrayLike) -> Float:
    """``G(x, t)`` (m/(N s)): the beam displacement at offset ``x`` (m, moving frame, ahead
    positive) at time ``t`` after a unit upward impulse at 0 (docs/model.md section 14).

    The modal form of section 5 in the fixed frame, observed at ``X = x + v t``:
    ``exp(-beta t) / (pi rho) int_0^inf cos(kappa X) sin(omega_d t) / omega_d dkappa``, by
    the quadrature of `modal_impulse_response` (``K0`` large enough that the ray's tail
    decays from its start).  Independent of the receptance: the reference of the matrix
    fit's impulse responses and of `cross_weights`.
    """
    t_arr = np.atleast_1d(np.asarray(t, dtype=float))
    if np.any(t_arr < 0):
        raise ValueError("G(x, t) is defined for t >= 0")
    beta, a, wc2 = _beam_scales(beam)
    r_branch = (abs(wc2) / (a * a)) ** 0.25
    out = np.zeros_like(t_arr)
    theta = np.exp(0.25j * np.pi)
    for idx, ti in np.ndenumerate(t_arr):
        if ti == 0.0:
            continue
        X = abs(x + v * ti)  # cos is even: the sign of X does not matter
        K0 = max(1.5 * r_branch, X / (2.0 * a * ti) * 1.05, 1e-12)
        wK = math.sqrt(max(a * a * K0**4 + wc2, 0.0))
        phase = wK * ti + K0 * X + abs(wc2) ** 0.5 * ti
        n_pan = max(4, int(math.ceil(phase / (4.0 * np.pi))))
        k, wk = _panel_nodes(np.linspace(0.0, K0, n_pan + 1))
        seg = np.dot(wk, np.cos(k * X) * _sin_over_omega(a * a * k**4 + wc2, ti))
        lin = math.sqrt(2.0) * a * K0 * ti - X / math.sqrt(2.0)
        quad = a * ti
        r_max = (-lin + math.sqrt(lin * lin + 4.0 * quad * 46.0)) / (2.0 * quad)
        rate = math.sqrt(2.0) * a * K0 * ti + X / math.sqrt(2.0)
        n_osc = int(math.ceil(rate * r_max / (2.0 * np.pi)))
        geo = K0 * np.geomspace(1.0 / 64.0, max(r_max / K0, 1.0 / 32.0), 40)
        edges = np.unique(np.concatenate([[0.0], geo[geo < r_max], np.linspace(0, r_max, n_osc + 2)]))
        r, wr = _panel_nodes(edges)
        kap = K0 + r * theta
        k2 = kap * kap
        om = a * k2 * np.sqrt(1.0 + wc2 / (a * a * k2 * k2))
        f = (np.exp(1j * (om * ti + kap * X)) + np.exp(1j * (om * ti - kap * X))) / (2.0 * om)
        tail = np.imag(theta * np.dot(wr, f))
        out[idx] = math.exp(-beta * ti) / (np.pi * beam.rho) * (seg + tail)
    return out if np.ndim(t) else out[0]


def laplace_transform(
    beam: Beam, v: float, s: ArrayLike, t_end: float | None = None, panel: float = 0.01
) -> Complex:
    """Numerical Laplace transform ``int_0^inf exp(-s t) G0(t) dt`` of `modal_impulse_response`.

    For checking ``G0(t)`` against ``G0hat(s)`` on ``Re s > 0``: Gauss-Legendre
    panels of length ``panel`` (s) up to ``t_end`` (default: where
    ``exp(-(beta + min Re s) t) < 1e-14``), the first panel in ``sqrt(t)`` to
    absorb the ``t^(1/2)`` start.
    """
    s = np.atleast_1d(np.asarray(s, dtype=np.complex128))
    if np.any(s.real <= 0):
        raise ValueError("the Laplace check needs Re s > 0")
    beta, _, _ = _beam_scales(beam)
    if t_end is None:
        t_end = 32.0 / (beta + float(s.real.min()))
    t1 = min(panel, t_end)
    # first panel in tau = sqrt(t): dt = 2 tau dtau, smooth integrand
    tau, wtau = _panel_nodes(np.linspace(0.0, math.sqrt(t1), 3))
    t_a, w_a = tau * tau, 2.0 * tau * wtau
    t_b, w_b = _panel_nodes(np.arange(t1, t_end + 0.5 * panel, panel))
    tt = np.concatenate([t_a, t_b])
    ww = np.concatenate([w_a, w_b])
    g = modal_impulse_response(beam, v, tt)
    return np.exp(-s[:, None] * tt[None, :]) @ (ww * g)


# --------------------------------------------------------------------------- asymptotics


def asymptotic_coefficients(beam: Beam, v: float, n: int) -> Float:
    """``c_q``, ``q < n``, of ``G0hat(s) ~ S^(-3/2) sum_q c_q S^(-q)``, ``S = s + beta``.

    From ``1/D = sum_n (-N)^n / (rho A^(n+1))`` with ``A = a^2 kappa^4 + S^2``,
    ``N = -2 i kappa v S - kappa^2 v^2 + omega_c^2`` and the Beta-function
    integrals ``int kappa^m A^(-n-1) dkappa``; ``c_0 = sqrt(2)/(4 rho sqrt(a))`` is the
    point receptance of a beam, `hlstab.model.guideway.Beam.high_frequency_receptance`.
    The series is asymptotic for ``|s| -> infinity`` in ``Re s >= 0``.
    """
    _, a, wc2 = _beam_scales(beam)
    c = np.zeros(n)
    for q in range(n):
        total = 0.0
        for k in range(q // 2 + 1):
            for p in range(q - 2 * k + 1):
                j = q - 2 * k - p
                m = 2 * p + 2 * j
                nn = 2 * p + j + k
                e = (m + 1) / 4.0
                total += (
                    (-4.0) ** p
                    * v ** (2 * (p + j))
                    * (-wc2) ** k
                    * a ** (-(p + j + 0.5))
                    * math.exp(special.gammaln(e) + special.gammaln(nn + 1 - e))
                    / (math.factorial(2 * p) * math.factorial(j) * math.factorial(k))
                )
        c[q] = total / (4.0 * np.pi * beam.rho)
    return c


def _shifted_coefficients(c: Float, delta: float) -> Float:
    """``d_q`` with ``sum c_q (T - delta)^(-q-3/2) = sum d_q T^(-q-3/2) + O(T^(-n-3/2))``."""
    n = len(c)
    d = np.zeros(n)
    for q in range(n):
        for r in range(n - q):
            # rising factorial (q + 3/2)_r / r!
            coef = math.exp(special.gammaln(q + 1.5 + r) - special.gammaln(q + 1.5) - special.gammaln(r + 1))
            d[q + r] += c[q] * coef * delta**r
    return d


@dataclass(frozen=True)
class _Asymptotic:
    """``sum_q d_q (s + sigma)^(-q-3/2)`` and its inverse ``sum_q d_q t^(q+1/2) e^(-sigma t)/Gamma``."""

    sigma: float
    d: Float

    def laplace(self, s: Complex) -> Complex:
        T = s + self.sigma
        out = np.zeros(s.shape, dtype=np.complex128)
        for q, dq in enumerate(self.d):
            out += dq * T ** (-q - 1.5)
        return out

    def antiderivative(self, t: Float, order: int) -> Float:
        """``order``-fold integral from 0 of the time function (0 for ``t <= 0``)."""
        t = np.asarray(t, dtype=float)
        tp = np.maximum(t, 0.0)
        x = self.sigma * tp
        out = np.zeros_like(tp)
        sg = self.sigma
        for q, dq in enumerate(self.d):
            al = q + 0.5  # t^al e^{-sigma t} / Gamma(al + 1)
            # I1 = int_0^t tau^al e^{-sigma tau} dtau / Gamma(al+1) = sigma^-(al+1) P(al+1, x)
            if order == 0:
                term = np.exp(al * np.log(np.where(tp > 0, tp, 1.0)) - x - special.gammaln(al + 1))
                term = np.where(tp > 0, term, 0.0)
            elif order == 1:
                term = sg ** (-al - 1) * special.gammainc(al + 1, x)
            elif order == 2:
                # int_0^t I1 = t I1(t) - int_0^t tau g = t I1 - (al+1) sigma^-(al+2) P(al+2, x)
                term = tp * sg ** (-al - 1) * special.gammainc(al + 1, x) - (al + 1) * sg ** (
                    -al - 2
                ) * special.gammainc(al + 2, x)
            else:  # pragma: no cover - internal
                raise ValueError(order)
            out += dq * term
        return np.where(t > 0, out, 0.0)


def asymptotic_receptance(beam: Beam, v: float, s: ArrayLike, n: int = 6) -> Complex:
    """The first ``n`` terms of the large-``s`` expansion of ``G0hat`` (for tests and checks)."""
    s = np.asarray(s, dtype=np.complex128)
    beta, _, _ = _beam_scales(beam)
    S = s + beta
    c = asymptotic_coefficients(beam, v, n)
    out = np.zeros_like(S)
    for q, cq in enumerate(c):
        out += cq * S ** (-q - 1.5)
    return out


# --------------------------------------------------------------------------- weights


@dataclass(frozen=True)
class ConvolutionWeights:
    """Weights of the piecewise-linear convolution with ``G0`` at step ``h`` (docs/model.md section 8).

    For a force ``F`` linear between the nodes ``t_k = k h`` and equal to ``M g``
    before ``t = 0``:

        w0(t_n) - w0_ss = -(F_0 - M g) P[n] - sum_{k=1}^{n} (F_k - M g) W[n - k]
        w0'(t_n)        = -(F_0 - M g) dP[n] - sum_{k=1}^{n} (F_k - M g) dW[n - k]

    ``W[m]`` (m/N) is the response at lag ``m h`` to a unit hat of half-width
    ``h`` (``W[0]``: its half on ``[t_n - h, t_n]``, the instantaneous part);
    ``P[m]`` to the half hat ``1 - tau/h`` on ``[0, h]``; ``dW``, ``dP`` their time
    derivatives (m/(N s)).  Arrays hold lags ``0 .. len - 1``; beyond them the
    kernel is negligible when ``complete`` (then ``tail_bound`` bounds
    ``sum |W|`` beyond the end relative to ``sum |W|``) and otherwise the run
    must not be longer than ``len * h``.
    """

    h: float
    W: Float
    P: Float
    dW: Float
    dP: Float
    complete: bool
    tail_bound: float

    def __len__(self) -> int:
        return len(self.W)


def _window_transforms(s: Complex, h: float) -> tuple[Complex, Complex]:
    """Laplace transforms of the centred hat ``Lambda`` and of the half hat ``1 - tau/h`` on [0, h]."""
    z = s * h
    small = np.abs(z) < 1e-3
    zs = np.where(small, 1.0, z)
    half = 0.5 * zs
    sinhc = np.where(small, 1.0 + z * z / 24.0, np.sinh(half) / half)
    lam = h * sinhc * sinhc
    phi = h * np.where(small, 0.5 - z / 6.0 + z * z / 24.0, (zs + np.expm1(-zs)) / (zs * zs))
    return cast(Complex, lam), cast(Complex, phi)


def _irfft_line(values: Complex, n_fft: int, dt: float, c: float, n_out: int) -> Float:
    """Samples ``f(m dt)``, ``m < n_out``, of the inverse Laplace transform from ``F(c + i omega_k)``."""
    f = np.fft.irfft(values, n=n_fft)[:n_out] / dt
    return f * np.exp(c * dt * np.arange(n_out))


def beam_weights(beam: Beam, v: float, h: float, n: int, n_terms: int = 7) -> ConvolutionWeights:
    """Convolution weights of the beam at speed ``v`` and step ``h`` for lags ``0 .. n - 1``.

    ``G0hat = A(s) + R(s)`` with ``A = sum_q d_q (s + sigma)^(-q-3/2)`` (the
    re-expanded asymptotic series, ``sigma`` a few times its natural scale) whose
    window integrals are closed forms, and the remainder ``R = O(s^(-n_terms-3/2))``
    inverted by FFT on the Bromwich line ``Re s = c`` (``c = 0`` when the damping
    makes the periodic images negligible).  When the kernel's envelope
    ``exp(-beta t)`` makes the history beyond some lag negligible (below
    ``1e-15`` of the kernel's sum), the arrays stop there and ``complete`` is True.
    """
    if not (h > 0 and n >= 1):
        raise ValueError("need h > 0 and n >= 1")
    beta, a, wc2 = _beam_scales(beam)
    c_q = asymptotic_coefficients(beam, v, n_terms)
    scale = max(
        [abs(c_q[q] / c_q[0]) ** (1.0 / q) for q in range(1, n_terms) if c_q[q] != 0] + [1.0]
    )
    sigma = max(4.0 * scale, 4.0 * abs(wc2) ** 0.5, 10.0 * beta, 50.0)
    asym = _Asymptotic(sigma=sigma, d=_shifted_coefficients(c_q, sigma - beta))

    # memory: exp(-beta t) envelope (G0 is bounded by its undamped counterpart, which decays)
    complete = False
    if beta > 0:
        t_mem = 36.0 / beta + 20.0 * h
        if t_mem < n * h:
            n = int(math.ceil(t_mem / h)) + 1
            complete = True
    n_out = n + 1  # one more lag for the derivative stencil
    n_fft = 1 << int(math.ceil(math.log2(max(4 * n_out, 1024))))
    period = n_fft * h
    # damp the periodic images: exp(-(beta + c) (period - n h)) < 1e-16
    c = max(0.0, 37.0 / (period - n_out * h) - beta)
    omega = 2.0 * np.pi * np.fft.rfftfreq(n_fft, d=h)
    # The samples at t = m h see every frequency omega + 2 pi p / h folded onto omega
    # (Poisson); the remainder R decays like (sigma/omega)^n_terms, so a few images beyond
    # the Nyquist frequency make the folding exact to rounding.
    n_img = int(min(12, math.ceil(sigma * h / (2.0 * np.pi) * 1e13 ** (1.0 / n_terms))))
    spectra = {key: np.zeros(omega.shape, dtype=np.complex128) for key in ("W", "P", "dW", "dP")}
    for p in range(-n_img, n_img + 1):
        sp = cast(Complex, c + 1j * (omega + 2.0 * np.pi * p / h))
        R = beam.receptance(sp, v) - asym.laplace(sp)
        lam, phi = _window_transforms(sp, h)
        spectra["W"] += R * lam
        spectra["P"] += R * phi
        spectra["dW"] += sp * R * lam
        spectra["dP"] += sp * R * phi
    t = h * np.arange(n_out)
    # hat response W(t) and half hat P(t); derivatives by s * (...)
    W = _irfft_line(spectra["W"], n_fft, h, c, n_out)
    P = _irfft_line(spectra["P"], n_fft, h, c, n_out)
    dW = _irfft_line(spectra["dW"], n_fft, h, c, n_out)
    dP = _irfft_line(spectra["dP"], n_fft, h, c, n_out)
    # closed-form asymptotic part: hat = second difference of the 2nd antiderivative / h.
    # Only where exp(-sigma (t - h)) > e^-60: beyond, the terms are below rounding and the
    # differences of the saturated antiderivatives would only add cancellation noise.
    m_cut = min(n_out, int(math.ceil(60.0 / (sigma * h))) + 2)
    tc = cast(Float, t[:m_cut])
    g2 = {k: asym.antiderivative(tc + k * h, 2) for k in (-1, 0, 1)}
    g1 = {k: asym.antiderivative(tc + k * h, 1) for k in (-1, 0, 1)}
    g0 = asym.antiderivative(tc, 0)
    W[:m_cut] += (g2[1] - 2.0 * g2[0] + g2[-1]) / h
    dW[:m_cut] += (g1[1] - 2.0 * g1[0] + g1[-1]) / h
    P[:m_cut] += g1[0] - (g2[0] - g2[-1]) / h
    dP[:m_cut] += g0 - (g1[0] - g1[-1]) / h
    tail = 0.0
    if complete:
        tail = float(np.abs(W[-20:]).sum() / max(np.abs(W).sum(), 1e-300))
    return ConvolutionWeights(h=h, W=W[:n], P=P[:n], dW=dW[:n], dP=dP[:n], complete=complete,
                              tail_bound=tail)


#: periodic images of the spectrum summed by `cross_weights`
CROSS_IMAGES = 24


def cross_weights(beam: Beam, v: float, offsets: ArrayLike, h: float, n: int) -> list[ConvolutionWeights]:
    """Convolution weights of ``G(x, t)`` for each of ``offsets`` (m) at step ``h``, lags
    ``0 .. n - 1`` (docs/model.md section 14): the reference solver's kernel for each pair.

    Offset 0 is `beam_weights` (the point receptance, its ``t^(1/2)`` start in closed
    form).  For ``x != 0`` the kernel has no closed-form start (the dispersive bending wave
    arrives at once, bounded by ``t^(1/2)``), so the hat responses come from the exact
    `hlstab.model.cross.cross_receptance` by FFT on the Bromwich line as in `beam_weights`,
    with `CROSS_IMAGES` periodic images of the spectrum summed (Poisson) instead of the
    asymptotic subtraction: the images left out weigh ``|G| |Lambda| ~ omega^(-7/2)``,
    below ``1e-5`` of ``sum |W|`` for 24 images at ``h = 2e-4`` s (measured against
    `modal_cross_response` and against ``x -> 0``: docs/magnets-simulation.md).
    """
    from ..model.cross import cross_receptance

    xs = np.atleast_1d(np.asarray(offsets, dtype=float))
    out: list[ConvolutionWeights | None] = [None] * xs.size
    zero = xs == 0.0
    if np.any(zero):
        w0 = beam_weights(beam, v, h, n)
        for i in np.nonzero(zero)[0]:
            out[int(i)] = w0
    nz = np.nonzero(~zero)[0]
    if nz.size:
        beta, _, _ = _beam_scales(beam)
        complete = False
        if beta > 0:
            t_mem = 36.0 / beta + 20.0 * h
            if t_mem < n * h:
                n = int(math.ceil(t_mem / h)) + 1
                complete = True
        n_out = n + 1
        n_fft = 1 << int(math.ceil(math.log2(max(4 * n_out, 1024))))
        period = n_fft * h
        c = max(0.0, 37.0 / (period - n_out * h) - beta)
        omega = 2.0 * np.pi * np.fft.rfftfreq(n_fft, d=h)
        shape = omega.shape + (nz.size,)
        spectra = {key: np.zeros(shape, dtype=np.complex128) for key in ("W", "P", "dW", "dP")}
        for p in range(-CROSS_IMAGES, CROSS_IMAGES + 1):
            sp = cast(Complex, c + 1j * (omega + 2.0 * np.pi * p / h))
            G = cross_receptance(beam, xs[nz], sp, v)
            lam, phi = _window_transforms(sp, h)
            spectra["W"] += G * lam[:, None]
            spectra["P"] += G * phi[:, None]
            spectra["dW"] += G * (sp * lam)[:, None]
            spectra["dP"] += G * (sp * phi)[:, None]
        for j, i in enumerate(nz):
            arr = {key: _irfft_line(spectra[key][:, j], n_fft, h, c, n_out)[:n]
                   for key in spectra}
            tail = 0.0
            if complete:
                tail = float(np.abs(arr["W"][-20:]).sum() / max(np.abs(arr["W"]).sum(), 1e-300))
            out[int(i)] = ConvolutionWeights(h=h, W=arr["W"], P=arr["P"], dW=arr["dW"],
                                             dP=arr["dP"], complete=complete, tail_bound=tail)
    return [w for w in out if w is not None]


def state_space_weights(ss: StateSpaceGuideway, h: float, n: int) -> ConvolutionWeights:
    """Exact convolution weights of a rational guideway ``G0hat = C (sI - A)^-1 B``.

    The weights are outputs of the system driven by the pulses: with
    ``E = exp(A h)`` and the states reached at ``h`` under the rising ramp
    ``tau/h`` and the falling ramp ``1 - tau/h`` (one augmented matrix
    exponential each, Van Loan), ``W_0 = C x_rise``, the full hat seen at lag
    ``m >= 1`` is ``C E^(m-1) (E x_rise + x_fall)`` and the half hat ``P_m =
    C E^(m-1) x_fall``; the derivatives are ``C A x`` (plus ``C B`` times the
    input at that instant).  Exact to rounding at every lag.
    """
    from scipy.linalg import expm

    A, B, Cv = ss.A, ss.B, ss.C
    k = A.shape[0]
    if k == 0:
        z = np.zeros(n)
        return ConvolutionWeights(h=h, W=z, P=z.copy(), dW=z.copy(), dP=z.copy(), complete=True,
                                  tail_bound=0.0)
    # [x, y1, y0]: y0' = 0 (y0 = 1), y1' = y0 / h (y1 = tau/h), x' = A x + B y1
    Z = np.zeros((k + 2, k + 2))
    Z[:k, :k] = A
    Z[:k, k] = B
    Z[k, k + 1] = 1.0 / h
    x_rise = expm(Z * h)[:k, k + 1]
    Z2 = np.zeros((k + 1, k + 1))
    Z2[:k, :k] = A
    Z2[:k, k] = B
    x_step = expm(Z2 * h)[:k, k]
    x_fall = x_step - x_rise
    E = expm(A * h)
    W = np.empty(n)
    P = np.zeros(n)
    dW = np.empty(n)
    dP = np.zeros(n)
    W[0] = Cv @ x_rise
    dW[0] = Cv @ (A @ x_rise + B)  # the hat's value at its peak (t = t_n) is 1
    # propagate every lag at once: X[:, m-1] = E^(m-1) x  (m = 1 .. n-1)
    xW = E @ x_rise + x_fall
    xP = x_fall.copy()
    for m in range(1, n):
        W[m] = Cv @ xW
        P[m] = Cv @ xP
        dW[m] = ss.CA @ xW
        dP[m] = ss.CA @ xP
        xW = E @ xW
        xP = E @ xP
    rho_E = float(np.max(np.abs(np.linalg.eigvals(E))))
    return ConvolutionWeights(h=h, W=W, P=P, dW=dW, dP=dP, complete=False,
                              tail_bound=rho_E**n)


def kernel_weights(guideway: Guideway, v: float, h: float, n: int) -> ConvolutionWeights:
    """Convolution weights for any supported guideway: exact state-space weights for a
    rational receptance (zero for the rigid guideway), the modal kernel otherwise (the beam)."""
    from ..nonlinear.rational import StateSpaceGuideway, state_space_of_rational

    if isinstance(guideway, StateSpaceGuideway):
        return state_space_weights(guideway, h, n)
    if not hasattr(guideway, "rational_receptance"):
        raise TypeError(f"no time-domain kernel for guideway type {type(guideway).__name__}")
    rational = guideway.rational_receptance()
    if rational is None:
        if guideway.wave_model() is None:  # the modal kernel of section 5 needs the waves
            raise TypeError(f"no time-domain kernel for guideway type {type(guideway).__name__}")
        # a guideway with a wave model and no rational receptance is the beam of section 5
        # (its EI, rho, k_d, c_d define the kernel's scales): the capability, not the class
        return beam_weights(cast(Beam, guideway), v, h, n)
    if not np.any(rational[0]):
        z = np.zeros(n)
        return ConvolutionWeights(h=h, W=z, P=z.copy(), dW=z.copy(), dP=z.copy(), complete=True,
                                  tail_bound=0.0)
    return state_space_weights(state_space_of_rational(*rational), h, n)
