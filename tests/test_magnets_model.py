"""Several magnets, the model layer (docs/model.md section 14) against independent references.

The cross receptance against adaptive quadrature of its Fourier integral and against its
own limits (``G(0, s) = G0hat``, conjugate symmetry, the lower-root formula at ``x = 0``,
reciprocity only at rest) and finite differences; the steady state against the equations
it solves; ``chi_N`` against docs/model.md's determinant, ``chi / M`` of section 6 and the
factorisation over the eigenvalues of ``s^2 G + S``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.integrate import IntegrationWarning, quad

from hlstab.errors import ParameterError
from hlstab.model.characteristic import Characteristic
from hlstab.model.guideway import Beam, LumpedGuideway, RigidGuideway
from hlstab.model.magnets import (
    ArrayCharacteristic,
    BeamCross,
    MagnetArray,
    SharedMass,
    combine,
    cross_receptance,
    cross_receptance_and_derivative,
)
from hlstab.model.suspension import MagnetSuspension

EI, RHO, K_D, C_D = 2.5e10, 1400.0, 2.8e7, 2.0e4
BEAM = Beam(EI=EI, rho=RHO, k_d=K_D, c_d=C_D)
C_CR = BEAM.critical_speed
M, C, R, GAP = 7650.0, 0.05, 5.0, 0.015
SUS = MagnetSuspension(M=M, C=C, R=R, gap=GAP)


def array(positions: tuple[float, ...], body: str = "modules", J: float | None = None,
          guideway: BeamCross | SharedMass | None = None) -> MagnetArray:
    return MagnetArray(guideway=guideway or BeamCross(BEAM), positions=positions, body=body,
                       M=M, C=C, R=R, gap=GAP, J=J)


def quadrature(x: float, s: complex, v: float) -> complex:
    """``(1/2pi) int exp(i kappa x) / D(kappa, s) dkappa`` over the real line, with ``D`` as
    written in docs/model.md section 5; the integrand decays as ``kappa^-4``, so the line is
    cut at 2000 ``lambda`` (tail below 1e-10 of the value)."""
    lam = BEAM.wavenumber_scale

    def part(t: float, which: int) -> float:
        kap = lam * t
        z = s - 1j * kap * v
        val = np.exp(1j * kap * x) / (EI * kap**4 + RHO * z * z + C_D * z + K_D) * lam / (2 * np.pi)
        return float(val.real if which == 0 else val.imag)

    total = 0j
    with warnings.catch_warnings():
        warnings.simplefilter("error", IntegrationWarning)
        for a, b in ((-2000.0, -20.0), (-20.0, 20.0), (20.0, 2000.0)):
            re = quad(part, a, b, args=(0,), limit=2000, epsabs=1e-21, epsrel=1e-10)[0]
            im = quad(part, a, b, args=(1,), limit=2000, epsabs=1e-21, epsrel=1e-10)[0]
            total += re + 1j * im
    return total


# --------------------------------------------------------------------------- cross receptance


@pytest.mark.parametrize("v_ratio", [0.0, 0.5, 1.3])
@pytest.mark.parametrize("x", [5.0, -5.0, 25.0, -12.5])
def test_cross_receptance_matches_quadrature(v_ratio: float, x: float) -> None:
    v = v_ratio * C_CR
    for s in (0.5 + 20j, 3.0 + 100j, 0.2 - 60j):
        ref = quadrature(x, s, v)
        got = complex(cross_receptance(BEAM, x, s, v))
        assert abs(got - ref) <= 1e-8 * abs(ref), (s, got, ref)


def test_zero_offset_is_the_point_receptance_and_the_two_formulas_agree() -> None:
    s = np.array([0.3 + 20j, 1.0 + 200j, -2.0 - 50j, 0.5 + 3000j, -8.0 + 40j])
    for v_ratio in (0.0, 0.7, 1.3):
        v = v_ratio * C_CR
        g = cross_receptance(BEAM, np.array([0.0]), s, v)[:, 0]
        g0 = BEAM.receptance(s, v)
        # bit for bit: the same wavenumbers and residues, times exp(0) = 1 and i (both exact)
        np.testing.assert_array_equal(g, g0)
        # x < 0 formula at x = 0: -i sum over the lower roots (the residues sum to zero)
        kappa = BEAM.wavenumbers(s, v)
        dD = 4 * EI * kappa**3 - 2 * RHO * v * v * kappa - 1j * v * (2 * RHO * s[:, None] + C_D)
        lower = -1j * np.where(kappa.imag < 0, 1.0 / dD, 0).sum(axis=-1)
        np.testing.assert_allclose(lower, g0, rtol=1e-9)


def test_conjugate_symmetry_and_reciprocity_only_at_rest() -> None:
    s = np.array([0.3 + 20j, 2.0 + 90j, -3.0 + 40j, 1.0 + 700j])
    x = np.array([-25.0, -5.0, 0.0, 5.0, 25.0])
    for v_ratio in (0.0, 0.5, 1.3):
        v = v_ratio * C_CR
        g = cross_receptance(BEAM, x, s, v)
        np.testing.assert_allclose(cross_receptance(BEAM, x, s.conj(), v), g.conj(), rtol=1e-12)
        asym = np.abs(g[:, ::-1] - g) / np.abs(g)
        if v_ratio == 0:
            assert asym.max() < 1e-12
        else:  # ahead and behind differ in the moving frame
            assert asym[:, 1].min() > 1e-2 and asym[:, 0].min() > 1e-3


def test_derivative_matches_difference_quotients() -> None:
    x = np.array([-12.5, -5.0, 0.0, 5.0, 25.0])
    for v_ratio in (0.0, 0.5, 1.3):
        v = v_ratio * C_CR
        for s0 in (0.5 + 30j, 2.0 + 250j, -1.0 + 5j):
            h = 1e-4 * abs(s0)
            g, dg = cross_receptance_and_derivative(BEAM, x, s0, v)
            fd = (cross_receptance(BEAM, x, s0 + h, v) - cross_receptance(BEAM, x, s0 - h, v)) / (2 * h)
            fdi = (cross_receptance(BEAM, x, s0 + 1j * h, v)
                   - cross_receptance(BEAM, x, s0 - 1j * h, v)) / (2j * h)
            np.testing.assert_allclose(dg, fd, rtol=1e-6)
            np.testing.assert_allclose(dg, fdi, rtol=1e-6)  # analytic: the same along i


def test_shared_mass_is_the_point_receptance_for_every_pair() -> None:
    lumped = LumpedGuideway(m_g=2e4, k_g=4e8, c_g=3e5)
    offs = np.array([[0.0, -5.0], [5.0, 0.0]])
    s = np.array([1.0 + 30j, -0.5 + 3j])
    g = SharedMass(lumped).matrix(offs, s, 0.0)
    np.testing.assert_array_equal(g, np.repeat(lumped.receptance(s)[:, None, None], 4, -1).reshape(2, 2, 2))
    assert not SharedMass(RigidGuideway()).matrix(offs, s, 0.0).any()
    assert SharedMass(lumped).poles_stable
    assert not SharedMass(LumpedGuideway(m_g=2e4, k_g=4e8, c_g=0.0)).poles_stable


# --------------------------------------------------------------------------- steady state


def test_modules_steady_state() -> None:
    st = array((-2.5, 2.5, 10.0)).steady_state(0.5 * C_CR)
    np.testing.assert_allclose(st.forces, M * 9.81 / 3, rtol=1e-15)
    single = MagnetSuspension(M=M / 3, C=C, R=R, gap=GAP)
    np.testing.assert_allclose(st.b, single.b, rtol=1e-15)
    np.testing.assert_allclose(st.Kp_min, single.Kp_min, rtol=1e-15)
    np.testing.assert_allclose(st.currents, single.I_ss, rtol=1e-15)


def test_rigid_steady_state_solves_its_equations() -> None:
    v = 0.8 * C_CR
    Mg = M * 9.81
    # two magnets: the forces follow from the balances alone
    st = array((-2.0, 6.0), "rigid", M * 10).steady_state(v)
    np.testing.assert_allclose(st.forces, [Mg * 6 / 8, Mg * 2 / 8], rtol=1e-13)
    # three: every gap at Delta_ss with the beam's cross receptance at s = 0
    x = np.array([-9.0, 0.0, 7.0])
    st = array(tuple(x), "rigid", M * 12).steady_state(v)
    G0 = np.array([[quadrature(xn - xm, 0.0, v).real for xm in x] for xn in x])  # independent
    w = -G0 @ st.forces
    np.testing.assert_allclose(w - (st.z + x * st.theta), GAP, rtol=1e-12)
    np.testing.assert_allclose([st.forces.sum(), x @ st.forces], [Mg, 0.0], atol=1e-9 * Mg)
    np.testing.assert_allclose(st.u, st.w - GAP, rtol=1e-15)


@pytest.mark.parametrize(("kwargs", "parameter"), [
    ({"positions": ()}, "positions"),
    ({"positions": (0.0, np.nan)}, "positions"),
    ({"positions": (0.0, 1.0), "body": "train"}, "body"),
    ({"positions": (0.0,), "body": "rigid", "J": 1e5}, "positions"),
    ({"positions": (2.0, 2.0), "body": "rigid", "J": 1e5}, "positions"),
    ({"positions": (-2.0, 2.0), "body": "rigid", "J": 0.0}, "J"),
    ({"positions": (-2.0, 2.0), "body": "rigid", "J": -1.0}, "J"),
    ({"positions": (-2.0, 2.0), "body": "rigid"}, "J"),
])
def test_bad_layouts_are_refused_naming_the_parameter(kwargs: dict, parameter: str) -> None:
    with pytest.raises(ParameterError) as err:
        array(**kwargs)
    assert isinstance(err.value, ValueError) and err.value.parameter == parameter


def test_layouts_that_need_a_push_or_are_indeterminate_are_refused() -> None:
    with pytest.raises(ParameterError, match="push") as err:
        array((1.0, 6.0), "rigid", M * 10).steady_state(0.5 * C_CR)  # both ahead of the centre
    assert err.value.parameter == "positions"
    with pytest.raises(ParameterError, match="push"):
        array((-6.0, 1.0, 6.0), "rigid", M * 12).steady_state(0.5 * C_CR)  # the middle one
    rigid_gw = SharedMass(RigidGuideway())
    with pytest.raises(ParameterError, match="indeterminate") as err:
        array((-6.0, 0.0, 6.0), "rigid", M * 12, rigid_gw).steady_state(0.0)
    assert err.value.parameter == "body"


# --------------------------------------------------------------------------- chi_N


S_TEST = np.array([0.4 + 20j, 1.5 + 75j, -0.3 + 8j, 0.01 + 400j])


def test_one_magnet_is_chi_over_m_of_section_6() -> None:
    for v_ratio in (0.0, 0.5, 1.3):
        v = v_ratio * C_CR
        chi1 = array((0.0,)).characteristic(v)
        ref = Characteristic.magnet(SUS, BEAM, v)
        for kp, kd in ((2e4, 4e4), (5e3, 1e3), (6e4, 0.0)):
            np.testing.assert_allclose(chi1(S_TEST, kp, kd), ref(S_TEST, kp, kd) / M, rtol=1e-12)


def test_chi_is_the_determinant_of_model_md_and_one_plus_gamma_k() -> None:
    v = 1.3 * C_CR
    for arr in (array((-2.5, 2.5)), array((-3.0, 9.0), "rigid", M * 20), array((0.0, 4.0, 30.0))):
        ch = arr.characteristic(v)
        kp, kd = 2.5e4, 3e4
        full = ch.chi_full(S_TEST, kp, kd)
        np.testing.assert_allclose(ch(S_TEST, kp, kd), full, rtol=1e-11)
        # chi_N = s^(2N) (s + a)^N det(I + Gamma K), K_n = k_n / (s + a)
        a = arr.a
        K = ch.gains(S_TEST, kp, kd) / (S_TEST[:, None] + a)
        det = np.linalg.det(np.eye(arr.n) + ch.compliance(S_TEST) * K[:, None, :])
        np.testing.assert_allclose(full, S_TEST ** (2 * arr.n) * (S_TEST + a) ** arr.n * det, rtol=1e-9)


def test_rigid_body_with_three_magnets_loses_the_spurious_zero_at_the_origin() -> None:
    ch = array((-9.0, 0.0, 7.0), "rigid", M * 12).characteristic(0.5 * C_CR)
    assert (ch.rank, ch.order) == (2, 7)
    kp, kd = 3e4, 3e4
    np.testing.assert_allclose(ch(S_TEST, kp, kd) * S_TEST**2, ch.chi_full(S_TEST, kp, kd), rtol=1e-10)
    small = np.array([1e-3j, 1e-4 + 1e-4j])
    assert np.all(np.abs(ch.chi_full(small, kp, kd)) < 1e-6 * np.abs(ch(small, kp, kd)))
    assert abs(ch(0.0, kp, kd)) > 0  # the reduced function has no zero there


@pytest.mark.parametrize("positions", [(0.0,), (-2.5, 2.5), (-9.0, 0.0, 7.0)])
def test_leading_term_is_s_to_the_order(positions: tuple[float, ...]) -> None:
    body = "rigid" if len(positions) == 3 else "modules"
    ch = array(positions, body, M * 12).characteristic(0.9 * C_CR)
    big = np.array([1e7j, 3e7 + 1e7j])
    np.testing.assert_allclose(ch(big, 2e4, 4e4) / big**ch.order, 1.0, atol=1e-6)


def test_gain_expansion_and_factorisation_equal_the_determinant() -> None:
    rng = np.random.default_rng(1)
    kp, kd = rng.uniform(0, 6e4, 5), rng.uniform(0, 1e5, 5)
    for arr in (array((-2.5, 2.5)), array((-9.0, 0.0, 7.0), "rigid", M * 12), array((-4.0, 0.0, 4.0, 40.0))):
        ch = arr.characteristic(1.1 * C_CR)
        c = ch.coefficients(S_TEST)
        k = ch.gains(S_TEST[:, None], kp[None, :], kd[None, :])
        np.testing.assert_allclose(combine(c[:, None], k, arr.n), ch(S_TEST[:, None], kp, kd), rtol=1e-10)
        if ch.uniform:
            lam = ch.factors(S_TEST)
            x = S_TEST**2 * (S_TEST + arr.a)
            kk = ch.gains(S_TEST, kp[0], kd[0])[:, 0]
            prod = np.prod(x[:, None] + kk[:, None] * lam, axis=-1)
            np.testing.assert_allclose(prod, ch(S_TEST, kp[0], kd[0]), rtol=1e-10)


def test_symmetric_rigid_pair_has_equal_forces_and_factors() -> None:
    ch = array((-6.0, 6.0), "rigid", M * 12).characteristic(1.3 * C_CR)
    assert ch.uniform and ch.rank == 2
    assert not array((-2.0, 6.0), "rigid", M * 12).characteristic(1.3 * C_CR).uniform


def test_characteristic_objects_are_reusable_with_the_same_steady_state() -> None:
    arr = array((-2.5, 2.5))
    st = arr.steady_state(0.5 * C_CR)
    a = ArrayCharacteristic(arr, st)
    b = arr.characteristic(0.5 * C_CR)
    np.testing.assert_array_equal(a(S_TEST, 2e4, 3e4), b(S_TEST, 2e4, 3e4))
