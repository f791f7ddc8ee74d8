"""The time-domain kernel G0(t) and the convolution weights (docs/model.md sections 5 and 8).

Independent references: the residue receptance ``Beam.receptance`` (against the
numerical Laplace transform of the modal-form kernel), the closed-form
``t^(1/2)`` start, direct quadrature of the modal kernel against the hat
pulses, the partition-of-unity sum rule and closed-form impulse responses of
rational guideways.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hlstab.model.guideway import Beam, LumpedGuideway, RigidGuideway
from hlstab.nonlinear import kernel as K
from hlstab.nonlinear.rational import StateSpaceGuideway, state_space_of_lumped

BEAM = Beam(EI=2.5e10, rho=1400.0, k_d=2.8e7, c_d=2.0e4)
C_CR = BEAM.critical_speed
SPEEDS = [0.0, 0.5, 1.3, 2.0]
BETA = BEAM.c_d / (2 * BEAM.rho)
GL_X, GL_W = np.polynomial.legendre.leggauss(30)


def quad(f, a: float, b: float) -> float:
    t = a + 0.5 * (b - a) * (1 + GL_X)
    return float(np.sum(0.5 * (b - a) * GL_W * f(t)))


def quad_sqrt_start(f, a: float, b: float) -> float:
    """int_a^b f with f ~ sqrt(t - a) at a: substitution t = a + u^2."""
    u = 0.5 * math.sqrt(b - a) * (1 + GL_X)
    return float(np.sum(0.5 * math.sqrt(b - a) * GL_W * 2 * u * f(a + u * u)))


# ----------------------------------------------------------------- Laplace check


@pytest.mark.slow
@pytest.mark.parametrize("v_ratio", SPEEDS)
def test_laplace_transform_of_modal_kernel_matches_receptance(v_ratio: float) -> None:
    """int exp(-s t) G0(t) dt of the modal-form G0 equals the residue G0hat on Re s > 0."""
    v = v_ratio * C_CR
    s = np.array([1.0, 2 + 50j, 5 + 140j, 1 + 300j, 3 + 64j, 10 + 250j])
    L = K.laplace_transform(BEAM, v, s, panel=0.04)
    G = BEAM.receptance(s, v)
    assert np.max(np.abs(L / G - 1)) < 1e-10


@pytest.mark.slow
def test_laplace_check_can_fail() -> None:
    """A kernel that is slightly wrong (a 0.1 % stiffer foundation) fails the same check."""
    v = 1.3 * C_CR
    wrong = Beam(EI=BEAM.EI, rho=BEAM.rho, k_d=BEAM.k_d * 1.001, c_d=BEAM.c_d)
    s = np.array([1.0, 2 + 50j, 3 + 64j])
    L = K.laplace_transform(wrong, v, s, panel=0.04)
    assert np.max(np.abs(L / BEAM.receptance(s, v) - 1)) > 1e-4


# ----------------------------------------------------------------- start and decay


@pytest.mark.parametrize("v_ratio", [0.0, 1.3, 2.0])
def test_kernel_starts_as_sqrt_t(v_ratio: float) -> None:
    """G0(t) ~ c0 t^(1/2) / Gamma(3/2), c0 from G0hat ~ c0 s^(-3/2) (point receptance of a beam)."""
    v = v_ratio * C_CR
    c0 = abs(complex(BEAM.high_frequency_receptance(1.0)))
    t = np.array([1e-7, 1e-6, 1e-5])
    ratio = K.modal_impulse_response(BEAM, v, t) / (c0 * np.sqrt(t) / math.gamma(1.5))
    err = np.abs(ratio - 1)
    assert err[0] < 2e-3
    # the correction is O(t): ten times shorter, about ten times closer
    assert err[0] < err[1] < err[2]
    assert 5 < err[2] / err[1] < 20
    assert K.modal_impulse_response(BEAM, v, 0.0) == 0.0


@pytest.mark.parametrize("v_ratio", [0.5, 0.9, 1.3, 2.0])
def test_kernel_decays_sub_and_super_critical(v_ratio: float) -> None:
    """The kernel dies out at every speed: late values are tiny and bounded by the damping envelope."""
    v = v_ratio * C_CR
    early = K.modal_impulse_response(BEAM, v, np.linspace(1e-3, 0.3, 400))
    late = K.modal_impulse_response(BEAM, v, np.linspace(2.5, 3.0, 60))
    peak = np.abs(early).max()
    assert peak > 0
    assert np.abs(late).max() < 1e-6 * peak
    # decay on the scale of beta = c_d / (2 rho): between 1 s and 2 s by more than e^-5
    mid = K.modal_impulse_response(BEAM, v, np.linspace(1.0, 1.2, 60))
    assert np.abs(late).max() < math.exp(-5) * np.abs(mid).max()


def test_undamped_supercritical_kernel_is_not_damped_away() -> None:
    """Without foundation damping nothing makes G0 decay exponentially (guards the decay test)."""
    undamped = Beam(EI=BEAM.EI, rho=BEAM.rho, k_d=BEAM.k_d, c_d=0.0)
    v = 1.3 * C_CR
    early = K.modal_impulse_response(undamped, v, np.linspace(1e-3, 0.3, 400))
    late = K.modal_impulse_response(undamped, v, np.linspace(2.5, 3.0, 200))
    assert np.abs(late).max() > 1e-2 * np.abs(early).max()


# ----------------------------------------------------------------- asymptotics


@pytest.mark.parametrize("v_ratio", [0.0, 0.5, 1.3, 2.0])
def test_asymptotic_series_of_receptance(v_ratio: float) -> None:
    """G0hat - sum_{q<n} c_q S^(-q-3/2) = O(|s|^(-n-3/2)) along several directions in Re s >= 0."""
    v = v_ratio * C_CR
    c = K.asymptotic_coefficients(BEAM, v, 1)
    assert c[0] == pytest.approx(math.sqrt(2) / (4 * BEAM.rho * math.sqrt(math.sqrt(BEAM.EI / BEAM.rho))))
    for direction in [1.0, 1j, np.exp(0.4j), np.exp(1.5j)]:
        s = 1e5 * direction
        G = complex(BEAM.receptance(s, v))
        errs = [abs(complex(K.asymptotic_receptance(BEAM, v, s, n)) - G) / abs(G) for n in (1, 3, 5)]
        assert errs[2] < 1e-12
        assert errs[2] < errs[1] < errs[0] or errs[0] < 1e-12
        # one decade closer in |s|: the 3-term error grows by 10^q, q the first nonzero
        # omitted term (q = 3; q = 4 at rest, where the odd coefficients vanish)
        q = 4 if v == 0 else 3
        s2 = 1e4 * direction
        G2 = complex(BEAM.receptance(s2, v))
        e2 = abs(complex(K.asymptotic_receptance(BEAM, v, s2, 3)) - G2) / abs(G2)
        assert 10 ** (q - 0.5) < e2 / errs[1] < 10 ** (q + 0.5)
    if v == 0:
        assert np.all(K.asymptotic_coefficients(BEAM, v, 6)[1::2] == 0)


# ----------------------------------------------------------------- convolution weights


def hat_quadrature(G, h: float, m: int) -> tuple[float, float, float, float]:
    """W_m, dW_m/dt, P_m, dP_m/dt by quadrature of a kernel G (G ~ sqrt(t) at 0) against the pulses."""
    if m == 0:
        W = quad_sqrt_start(lambda t: G(t) * (1 - t / h), 0, h)
        return W, quad_sqrt_start(G, 0, h) / h, 0.0, 0.0
    left = quad_sqrt_start if m == 1 else quad
    a, b, c = (m - 1) * h, m * h, (m + 1) * h
    # P_m = int_0^h G(m h - tau) (1 - tau/h) dtau = int_a^b G(t) (t - a)/h dt
    P = left(lambda t: G(t) * (t - a) / h, a, b)
    W = P + quad(lambda t: G(t) * (c - t) / h, b, c)
    # W'(m h) = (int_b^c G - int_a^b G) / h;  P'(m h) = G(m h) - int_a^b G / h
    dW = (quad(G, b, c) - left(G, a, b)) / h
    dP = float(G(np.array([b]))[0]) - left(G, a, b) / h
    return W, dW, P, dP


@pytest.mark.slow
@pytest.mark.parametrize("v_ratio", SPEEDS)
def test_beam_weights_match_quadrature_of_modal_kernel(v_ratio: float) -> None:
    v = v_ratio * C_CR
    h = 2e-4
    cw = K.beam_weights(BEAM, v, h, 40000)
    Wmax, dWmax = np.abs(cw.W).max(), np.abs(cw.dW).max()
    G = lambda t: K.modal_impulse_response(BEAM, v, t)  # noqa: E731
    for m in [0, 1, 2, 5, 50, 700, 5000]:
        W, dW, P, dP = hat_quadrature(G, h, m)
        assert abs(cw.W[m] - W) < 1e-11 * Wmax, m
        assert abs(cw.dW[m] - dW) < 1e-11 * dWmax, m
        if m:
            assert abs(cw.P[m] - P) < 1e-11 * Wmax, m
            assert abs(cw.dP[m] - dP) < 1e-11 * dWmax, m


@pytest.mark.slow
@pytest.mark.parametrize("v_ratio", SPEEDS)
def test_hat_weights_sum_to_static_receptance(v_ratio: float) -> None:
    """sum_m W_m = int G0 = G0hat(0): the hats are a partition of unity."""
    v = v_ratio * C_CR
    cw = K.beam_weights(BEAM, v, 5e-4, 40000)
    assert cw.complete and cw.tail_bound < 1e-9
    assert cw.W.sum() == pytest.approx(float(BEAM.receptance(0.0, v).real), rel=1e-10)
    # the memory is cut where exp(-beta t) is below rounding
    assert len(cw) * cw.h == pytest.approx(36 / BETA, rel=0.01)


def test_undamped_beam_keeps_full_memory() -> None:
    undamped = Beam(EI=BEAM.EI, rho=BEAM.rho, k_d=BEAM.k_d, c_d=0.0)
    cw = K.beam_weights(undamped, 0.5 * C_CR, 1e-3, 3000)
    assert not cw.complete and len(cw) == 3000
    G = lambda t: K.modal_impulse_response(undamped, 0.5 * C_CR, t)  # noqa: E731
    for m in [3, 1500, 2900]:
        assert abs(cw.W[m] - hat_quadrature(G, 1e-3, m)[0]) < 1e-11 * np.abs(cw.W).max()


def test_state_space_weights_are_exact() -> None:
    """Lumped guideway: the weights from matrix exponentials equal quadrature of its closed-form G0."""
    g = LumpedGuideway(m_g=2000.0, k_g=5e7, c_g=2e4)
    ss = state_space_of_lumped(g)
    h = 1e-3
    cw = K.kernel_weights(g, 0.0, h, 400)
    zeta = g.c_g / (2 * g.m_g)
    wd = math.sqrt(g.k_g / g.m_g - zeta**2)
    G = lambda t: np.exp(-zeta * t) * np.sin(wd * t) / (g.m_g * wd)  # noqa: E731
    Gp = lambda t: np.exp(-zeta * t) * (wd * np.cos(wd * t) - zeta * np.sin(wd * t)) / (g.m_g * wd)  # noqa: E731
    assert np.allclose(ss.impulse_response(np.linspace(0, 0.1, 50)), G(np.linspace(0, 0.1, 50)),
                       rtol=0, atol=1e-14 / g.m_g)
    Wmax, dWmax = np.abs(cw.W).max(), np.abs(cw.dW).max()
    for m in [0, 1, 7, 150, 399]:
        W, dW, P, dP = hat_quadrature(G, h, m)
        assert abs(cw.W[m] - W) < 1e-12 * Wmax, m
        assert abs(cw.dW[m] - dW) < 1e-12 * dWmax, m
        assert abs(cw.P[m] - P) < 1e-12 * Wmax, m
        assert abs(cw.dP[m] - dP) < 1e-12 * dWmax, m
    assert Gp(0.0) == pytest.approx(1 / g.m_g)


def test_rigid_guideway_has_no_memory() -> None:
    cw = K.kernel_weights(RigidGuideway(), 0.0, 1e-3, 10)
    assert cw.complete and not np.any(cw.W) and not np.any(cw.dW)
    assert K.kernel_weights(StateSpaceGuideway.empty(), 0.0, 1e-3, 5).W.sum() == 0.0


def test_kernel_weights_reject_unknown_guideway() -> None:
    with pytest.raises(TypeError, match="no time-domain kernel"):
        K.kernel_weights(object(), 0.0, 1e-3, 10)  # type: ignore[arg-type]
