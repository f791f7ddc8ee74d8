"""The PD-controlled magnet (docs/model.md sections 2, 4 and 6) against independent references.

Derived quantities against numbers worked by hand; the linearisation against a
complex-step Jacobian of the nonlinear equations of section 2; the published
3x3 matrix against the scalar characteristic function; Routh-Hurwitz against
the roots of the cubic; the R window of section 3 by bisection on the roots.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from hlstab.config.schema import Config, config_from_dict
from hlstab.model.bridge import build_model
from hlstab.model.characteristic import Characteristic
from hlstab.model.guideway import Beam, LumpedGuideway, RigidGuideway
from hlstab.model.suspension import MagnetSuspension

M, C, R, GAP, G = 7650.0, 0.05, 5.0, 0.015, 9.81
SUS = MagnetSuspension(M=M, C=C, R=R, gap=GAP, g=G)
BEAM = Beam(EI=2.5e10, rho=1400.0, k_d=2.8e7, c_d=2.0e4)
C_CR = BEAM.critical_speed


# --------------------------------------------------------------------------- derived quantities


def test_derived_quantities_against_hand_computed_numbers() -> None:
    # M g / C = 7650 * 9.81 / 0.05 = 1 500 930 A^2/m^2, sqrt = 1225.1245 A/m
    assert SUS.b == pytest.approx(1225.1245, rel=1e-7)
    assert SUS.I_ss == pytest.approx(18.3769, abs=5e-5)  # 0.015 * 1225.1245
    assert SUS.U_ss == pytest.approx(91.8843, abs=5e-4)  # 5 ohm * I_ss
    assert SUS.Kp_min == pytest.approx(6125.62, abs=0.01)  # R I_ss / gap = 6.1256 kV/m
    assert SUS.a == pytest.approx(0.75, rel=1e-15)  # 0.015 * 5 / (2 * 0.05)
    # and the defining formulas, to rounding
    assert SUS.I_ss == pytest.approx(GAP * math.sqrt(M * G / C), rel=1e-15)
    assert SUS.U_ss == pytest.approx(R * GAP * math.sqrt(M * G / C), rel=1e-15)
    assert SUS.Kp_min == pytest.approx(R * SUS.I_ss / GAP, rel=1e-15)
    # the steady current holds the weight: C I^2 / gap^2 = M g
    assert C * SUS.I_ss**2 / GAP**2 == pytest.approx(M * G, rel=1e-14)
    # linearised force gains: dF/dI and -dF/dDelta of F = C I^2 / Delta^2
    assert SUS.k_i == pytest.approx(2 * M * G / SUS.I_ss, rel=1e-14)
    assert SUS.k_e == pytest.approx(2 * M * G / GAP, rel=1e-14)


def test_steady_state() -> None:
    g0 = complex(BEAM.receptance(0.0, 0.0))
    lam = (2.8e7 / (4 * 2.5e10)) ** 0.25
    assert g0.real == pytest.approx(lam / (2 * 2.8e7), rel=1e-13)
    ss = SUS.steady_state(g0.real)
    assert ss.force == pytest.approx(M * G, rel=1e-15)
    assert ss.w0_ss == pytest.approx(-M * G * lam / (2 * 2.8e7), rel=1e-13)
    assert ss.w0_ss == pytest.approx(-1.733532e-4, rel=1e-6)  # 75046.5 N * 2.309944e-9 m/N, downward
    assert ss.u_ss == pytest.approx(ss.w0_ss - GAP, rel=1e-15)
    assert ss.I_ss == SUS.I_ss and ss.U_ss == SUS.U_ss
    # through the model at speed: G0hat(0) of the moving beam (real by conjugate symmetry)
    model = build_model(Config())
    for ratio in (0.0, 0.5, 0.9, 1.5):
        v = ratio * C_CR
        ref = complex(BEAM.receptance(0.0, v))
        assert abs(ref.imag) < 1e-14 * abs(ref)
        st = model.steady_state(ratio)
        assert st.v == pytest.approx(v, rel=1e-15)
        assert st.w0_ss == pytest.approx(-M * G * ref.real, rel=1e-13)
        assert st.u_ss == pytest.approx(st.w0_ss - GAP, rel=1e-15)
    # lightly damped beam below c_cr: close to the undamped moving-load closed form
    st = model.steady_state(0.5)
    closed = -M * G * lam / (2 * 2.8e7 * math.sqrt(1 - 0.25))
    assert st.w0_ss == pytest.approx(closed, rel=5e-3)


# --------------------------------------------------------------------------- linearisation


def _nonlinear_force(current: complex, gap: complex) -> complex:
    return C * current**2 / gap**2


def _nonlinear_current_rate(current: complex, gap: complex, gap_rate: complex, Kp: float, Kd: float) -> complex:
    """dI/dt of docs/model.md section 2 with the PD voltage law inserted."""
    I_ss = GAP * math.sqrt(M * G / C)
    voltage = Kp * (gap - GAP) + Kd * gap_rate + R * I_ss
    return (gap / (2 * C)) * (voltage - R * current + (2 * C * current / gap**2) * gap_rate)


def _complex_step(f: Callable[[complex], complex], x: float) -> float:
    h = 1e-30 * max(1.0, abs(x))
    return f(x + 1j * h).imag / h


def _jacobian(Kp: float, Kd: float) -> tuple[float, float, float, float, float]:
    """Complex-step partial derivatives of the nonlinear current rate and force at the steady state."""
    I0 = GAP * math.sqrt(M * G / C)
    return (
        _complex_step(lambda x: _nonlinear_current_rate(x, GAP, 0.0, Kp, Kd), I0),
        _complex_step(lambda x: _nonlinear_current_rate(I0, x, 0.0, Kp, Kd), GAP),
        _complex_step(lambda x: _nonlinear_current_rate(I0, GAP, x, Kp, Kd), 0.0),
        _complex_step(lambda x: _nonlinear_force(x, GAP), I0),
        _complex_step(lambda x: _nonlinear_force(I0, x), GAP),
    )


def impedance_by_elimination(s: complex, Kp: float, Kd: float) -> complex:
    """F_tr / d from the Jacobian of the nonlinear equations at the steady state.

    i s = J_I i + (J_D + J_V s) d (the current equation), F_tr = F_I i + F_D d.
    """
    I0 = GAP * math.sqrt(M * G / C)
    # the steady state is an equilibrium of the current equation
    assert abs(_nonlinear_current_rate(I0, GAP, 0.0, Kp, Kd)) < 1e-9
    J_I, J_D, J_V, F_I, F_D = _jacobian(Kp, Kd)
    i_per_d = (J_D + J_V * s) / (s - J_I)
    return F_I * i_per_d + F_D


def test_impedance_against_elimination_of_the_current() -> None:
    rng = np.random.default_rng(1)
    for _ in range(40):
        s = complex(rng.uniform(-50.0, 50.0), rng.uniform(-300.0, 300.0))
        Kp, Kd = rng.uniform(0.0, 6e4), rng.uniform(0.0, 1e5)
        ref = impedance_by_elimination(s, Kp, Kd)
        got = complex(SUS.impedance(s, Kp, Kd))
        assert abs(got - ref) < 1e-12 * abs(ref), (s, Kp, Kd, got, ref)
    # the closed form of docs/model.md as well
    s = 2.0 + 7.0j
    b, a, kp_min = math.sqrt(M * G / C), GAP * R / (2 * C), R * math.sqrt(M * G / C)
    assert complex(SUS.impedance(s, 2e4, 4e4)) == pytest.approx(b * (2e4 - kp_min + 4e4 * s) / (s + a), rel=1e-14)


def test_impedance_broadcasts() -> None:
    s = np.array([[1.0 + 1.0j], [2.0 - 3.0j]])
    Kp = np.array([1e4, 2e4, 3e4])
    K = SUS.impedance(s, Kp, 4e4)
    assert K.shape == (2, 3)
    for i in range(2):
        for j in range(3):
            assert K[i, j] == pytest.approx(impedance_by_elimination(complex(s[i, 0]), Kp[j], 4e4), rel=1e-12)


# --------------------------------------------------------------------------- matrix vs scalar


@pytest.mark.parametrize("ratio", [0.0, 0.5, 0.95, 1.3, 2.2])
def test_matrix_determinant_is_chi_over_M_s2(ratio: float) -> None:
    v = ratio * C_CR
    chi = Characteristic.magnet(SUS, BEAM, v)
    rng = np.random.default_rng(int(ratio * 100))
    s = rng.uniform(-30.0, 60.0, 25) + 1j * rng.uniform(-400.0, 400.0, 25)
    for Kp, Kd in [(2e4, 4e4), (2e4, 2e4), (5e3, 1e5), (6e4, 0.0), (0.0, 3e4)]:
        G0 = BEAM.receptance(s, v)
        det = np.linalg.det(SUS.matrix(s, Kp, Kd, G0))
        ref = chi(s, Kp, Kd) / (M * s**2)
        np.testing.assert_allclose(det, ref, rtol=1e-10, atol=0)
        # and docs/model.md's written chi
        a, b, kp_min = GAP * R / (2 * C), math.sqrt(M * G / C), R * math.sqrt(M * G / C)
        written = M * s**2 * (s + a) + b * (Kd * s + Kp - kp_min) * (1 + M * s**2 * G0)
        np.testing.assert_allclose(chi(s, Kp, Kd), written, rtol=1e-12, atol=0)


def test_matrix_rows_are_the_linearised_equations() -> None:
    """Each row of the 3x3 matrix applied to any (w0, u, i) is the linearised equation's residual."""
    rng = np.random.default_rng(8)
    v = 0.5 * C_CR
    for Kp, Kd in [(2e4, 4e4), (3e3, 7e4)]:
        J_I, J_D, J_V, F_I, F_D = _jacobian(Kp, Kd)
        # up to the row scaling, the current row is (s - J_I) i - (J_D + J_V s) d; J_I = -a
        assert J_I == pytest.approx(-SUS.a, rel=1e-13)
        for _ in range(5):
            s = complex(rng.uniform(-20, 40), rng.uniform(-300, 300))
            G0 = complex(BEAM.receptance(s, v))
            m = SUS.matrix(s, Kp, Kd, G0)
            assert m.shape == (3, 3)
            x = rng.standard_normal(3) + 1j * rng.standard_normal(3)
            w0, u, i_cur = x
            d = w0 - u
            F = F_I * i_cur + F_D * d
            expected = [w0 + G0 * F, u - F / (M * s * s), (s - J_I) * i_cur - (J_D + J_V * s) * d]
            np.testing.assert_allclose(m @ x, expected, rtol=1e-12, atol=1e-12 * np.max(np.abs(expected)))


def test_chi_is_M_s2_s_plus_a_times_one_plus_gamma_K() -> None:
    rng = np.random.default_rng(4)
    s = rng.uniform(-30.0, 60.0, 30) + 1j * rng.uniform(-400.0, 400.0, 30)
    for v in (0.0, 0.7 * C_CR, 1.3 * C_CR):
        chi = Characteristic.magnet(SUS, BEAM, v)
        for Kp, Kd in [(2e4, 4e4), (2e4, 2e4), (1e4, 6e4)]:
            gamma = BEAM.receptance(s, v) + 1 / (M * s**2)
            K = np.array([impedance_by_elimination(complex(x), Kp, Kd) for x in s])
            ref = M * s**2 * (s + SUS.a) * (1 + gamma * K)
            np.testing.assert_allclose(chi(s, Kp, Kd), ref, rtol=1e-11, atol=0)


def test_chi_of_the_comparison_guideways() -> None:
    s = np.array([0.3 + 2.0j, -1.0 + 15.0j, 4.0 - 60.0j])
    Kp, Kd = 2e4, 4e4
    K = SUS.impedance(s, Kp, Kd)
    # rigid: the cubic M s^3 + M a s^2 + b Kd s + b (Kp - Kp_min)
    chi_r = Characteristic.magnet(SUS, RigidGuideway(), 0.0)
    np.testing.assert_allclose(chi_r(s, Kp, Kd), np.polyval(SUS.rigid_polynomial(Kp, Kd), s), rtol=1e-13)
    np.testing.assert_allclose(chi_r(s, Kp, Kd), M * s**2 * (s + SUS.a) * (1 + K / (M * s**2)), rtol=1e-12)
    # lumped: chi carries the factor den_G(s) = m_g s^2 + c_g s + k_g that clears its poles
    m_g, k_g, c_g = 3e3, 2e7, 1e4
    lumped = LumpedGuideway(m_g=m_g, k_g=k_g, c_g=c_g)
    chi_l = Characteristic.magnet(SUS, lumped, 0.0)
    den = m_g * s**2 + c_g * s + k_g
    gamma = 1 / den + 1 / (M * s**2)
    np.testing.assert_allclose(chi_l(s, Kp, Kd), den * M * s**2 * (s + SUS.a) * (1 + gamma * K), rtol=1e-12)


# --------------------------------------------------------------------------- Routh-Hurwitz


def roots_stable(sus: MagnetSuspension, Kp: float, Kd: float) -> tuple[bool, float]:
    roots = np.roots(sus.rigid_polynomial(Kp, Kd))
    assert len(roots) == 3
    abscissa = float(np.max(roots.real))
    return abscissa < 0, abscissa


@pytest.mark.parametrize("r_coil", [3.0, 5.0, 12.0])
def test_routh_hurwitz_against_roots(r_coil: float) -> None:
    sus = MagnetSuspension(M=M, C=C, R=r_coil, gap=GAP, g=G)
    cubic_ref = [M, M * sus.a, sus.b * 3e4, sus.b * (2e4 - sus.Kp_min)]
    np.testing.assert_allclose(sus.rigid_polynomial(2e4, 3e4), cubic_ref, rtol=1e-15)
    Kp_grid = np.linspace(0.0, 6e4, 31)
    Kd_grid = np.linspace(0.0, 1e5, 26)
    verdict = sus.rigid_stable(Kp_grid[None, :], Kd_grid[:, None])
    assert verdict.shape == (26, 31)
    n_stable = 0
    for j, Kd in enumerate(Kd_grid):
        for i, Kp in enumerate(Kp_grid):
            stable, abscissa = roots_stable(sus, Kp, Kd)
            assert abs(abscissa) > 1e-9, (Kp, Kd)  # no grid point sits on the boundary
            assert bool(verdict[j, i]) == stable, (r_coil, Kp, Kd, abscissa)
            assert bool(sus.rigid_stable(Kp, Kd)) == stable
            n_stable += stable
    assert 0 < n_stable < verdict.size  # both verdicts occur
    # the boundary Kd = (Kp - Kp_min)/a: a root pair sits on the imaginary axis there
    Kp = sus.Kp_min + 1e4
    kd_min = float(sus.rigid_kd_min(Kp))
    assert kd_min == pytest.approx(1e4 / sus.a, rel=1e-14)
    assert abs(roots_stable(sus, Kp, kd_min)[1]) < 1e-9
    assert roots_stable(sus, Kp, kd_min * 1.001)[0] and not roots_stable(sus, Kp, kd_min * 0.999)[0]


def _both_published_sets_stable(r_coil: float) -> bool:
    sus = MagnetSuspension(M=M, C=C, R=r_coil, gap=GAP, g=G)
    return all(roots_stable(sus, 2e4, kd)[0] for kd in (4e4, 2e4))


def _bisect(f: Callable[[float], bool], lo: float, hi: float) -> float:
    flo = f(lo)
    assert f(hi) != flo
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if f(mid) == flo:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_resistance_window_of_the_published_gain_sets() -> None:
    """docs/model.md section 3: both gain sets rigid-stable at rest exactly for 4.73 < R < 16.3 ohm."""
    assert _both_published_sets_stable(5.0)  # the project's choice
    lower = _bisect(_both_published_sets_stable, 1.0, 5.0)
    upper = _bisect(_both_published_sets_stable, 5.0, 30.0)
    assert round(lower, 2) == 4.73, lower
    assert round(upper, 1) == 16.3, upper
    # the bounds in closed form: Kp > R b (upper), Kd a > Kp - R b at Kd = 20 kV s/m (lower)
    b = math.sqrt(M * G / C)
    assert lower == pytest.approx(2e4 / (2e4 * GAP / (2 * C) + b), rel=1e-9)
    assert upper == pytest.approx(2e4 / b, rel=1e-9)
    # on a fine R grid, rigid_stable gives the same window
    grid = np.linspace(1.0, 25.0, 2401)
    both = np.array(
        [bool(np.all(MagnetSuspension(M=M, C=C, R=r, gap=GAP, g=G).rigid_stable(2e4, [4e4, 2e4]))) for r in grid]
    )
    np.testing.assert_array_equal(both, [_both_published_sets_stable(r) for r in grid])
    assert grid[both].min() == pytest.approx(4.74, abs=1e-9)  # first grid point above 4.7336
    assert grid[both].max() == pytest.approx(16.32, abs=1e-9)  # last grid point below 16.325
    # the 40 kV s/m set alone is stable further down: the window's lower end is the 20 set's
    sus = MagnetSuspension(M=M, C=C, R=4.0, gap=GAP, g=G)
    assert roots_stable(sus, 2e4, 4e4)[0] and not roots_stable(sus, 2e4, 2e4)[0]


def test_resistance_window_through_the_config() -> None:
    """The same window through the config's R (unit-checked) and build_model."""
    inside = [4.8, 5.0, 16.2]
    outside = [4.7, 16.4]
    for r_coil in inside + outside:
        for kd in ("40 kV*s/m", "20 kV*s/m"):
            cfg = config_from_dict({"magnet": {"R": f"{r_coil * 1000} mohm"}, "control": {"Kd": kd}})
            sus = build_model(cfg).suspension
            assert sus.R == pytest.approx(r_coil, rel=1e-12)
            stable = bool(sus.rigid_stable(cfg.control.Kp, cfg.control.Kd))
            assert stable == roots_stable(sus, cfg.control.Kp, cfg.control.Kd)[0]
        assert _both_published_sets_stable(r_coil) == (r_coil in inside)
