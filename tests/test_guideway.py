"""Guideway receptances (docs/model.md section 5) against independent references.

The beam's residue formula is checked against direct quadrature of the
Fourier integral, closed forms (static, undamped moving load, free-beam
asymptote), numpy's polynomial roots and finite differences; the comparison
models against partial fractions and difference quotients.
"""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.integrate import IntegrationWarning, quad

from hlstab.model.guideway import (
    Beam,
    LumpedGuideway,
    RigidGuideway,
    conjugate_pairs,
    depressed_quartic_roots,
)

EI, RHO, K_D, C_D = 2.5e10, 1400.0, 2.8e7, 2.0e4
BEAM = Beam(EI=EI, rho=RHO, k_d=K_D, c_d=C_D)
LAM = (K_D / (4.0 * EI)) ** 0.25  # 1/m, docs/model.md section 5
C_CR = (4.0 * EI * K_D / RHO**2) ** 0.25  # m/s, docs/model.md section 4


# --------------------------------------------------------------------------- references


def dispersion(kappa: complex | NDArray[np.complex128], s: complex, v: float, beam: Beam = BEAM) -> complex:
    """``D(kappa, s)`` exactly as written in docs/model.md section 5."""
    z = s - 1j * kappa * v
    return beam.EI * kappa**4 + beam.rho * z * z + beam.c_d * z + beam.k_d


def numpy_wavenumbers(s: complex, v: float, beam: Beam = BEAM) -> NDArray[np.complex128]:
    """The four roots of ``D(kappa, s)`` from numpy's companion-matrix solver."""
    coeffs = [
        beam.EI,
        0.0,
        -beam.rho * v * v,
        -1j * v * (2.0 * beam.rho * s + beam.c_d),
        beam.rho * s * s + beam.c_d * s + beam.k_d,
    ]
    return np.roots(coeffs)


def quadrature_receptance(s: complex, v: float, beam: Beam = BEAM) -> tuple[complex, float]:
    """``(1/2pi) int dkappa / D(kappa, s)`` over the real line by adaptive quadrature.

    Real and imaginary parts are integrated separately.  The real line is cut
    at the real parts of the wavenumbers (where the integrand peaks, with a
    width of about their imaginary parts), four widths either side, and at
    ``+-L`` (a few wavenumber scales beyond every root); the tails go to quad's
    infinite-interval transform.  Returns the value and the summed error estimate.
    """
    lam = (beam.k_d / (4.0 * beam.EI)) ** 0.25
    roots = numpy_wavenumbers(s, v, beam)
    half = max(8.0 * lam, 3.0 * float(np.max(np.abs(roots))))
    marks = [r.real + f * abs(r.imag) for r in roots for f in (-4.0, 0.0, 4.0)]
    cuts = sorted({float(x) for x in marks if -half < x < half})
    edges = [-half, *cuts, half]

    def integrand(kappa: float) -> complex:
        return 1.0 / dispersion(kappa, s, v, beam)

    pieces = [(-np.inf, -half), *zip(edges[:-1], edges[1:], strict=True), (half, np.inf)]

    total, error = 0j, 0.0
    with warnings.catch_warnings():
        # quad warns when it meets the roundoff floor of the integrand; its error
        # estimate is returned and checked by the callers instead
        warnings.simplefilter("ignore", IntegrationWarning)
        for lo, hi in pieces:
            # roundoff floor: a part that is nearly zero on a piece (by symmetry, or
            # by cancellation) cannot be had to better than eps * int |1/D|
            floor = 1e-15 * quad(lambda k: abs(integrand(k)), lo, hi, epsrel=1e-6, limit=200)[0]
            re, e_re = quad(lambda k: integrand(k).real, lo, hi, epsabs=floor, epsrel=1e-12, limit=500)
            im, e_im = quad(lambda k: integrand(k).imag, lo, hi, epsabs=floor, epsrel=1e-12, limit=500)
            total += re + 1j * im
            error += e_re + e_im
    return total / (2.0 * np.pi), error / (2.0 * np.pi)


def random_right_half_plane(rng: np.random.Generator, n: int) -> list[tuple[complex, float]]:
    """Points ``s`` with ``Re s >= 0`` over six decades of ``|s|`` and speeds ``v/c_cr in [0, 3]``."""
    out = []
    for _ in range(n):
        re = 10.0 ** rng.uniform(-2.0, 3.0)
        im = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-1.0, 3.5)
        out.append((complex(re, im), float(rng.uniform(0.0, 3.0) * C_CR)))
    # the imaginary axis itself (c_d > 0: no real wavenumber there) and the real axis
    for omega in (0.0, 3.0, 60.0, 140.0, 800.0):
        for ratio in (0.0, 0.7, 1.0, 1.3, 2.5):
            out.append((complex(0.0, omega), ratio * C_CR))
    out.append((complex(25.0, 0.0), 1.3 * C_CR))
    return out


# --------------------------------------------------------------------------- derived scales


def test_critical_speed_and_wavenumber_scale() -> None:
    assert BEAM.critical_speed == pytest.approx(1093.27, abs=0.005)
    assert BEAM.critical_speed == pytest.approx(C_CR, rel=1e-15)
    assert BEAM.wavenumber_scale == pytest.approx(LAM, rel=1e-15)
    # c_cr is the minimum over kappa of the free-wave phase speed sqrt((EI k^2 + k_d/k^2)/rho)
    kappa = np.linspace(0.2, 3.0, 200001) * LAM
    phase = np.sqrt((EI * kappa**2 + K_D / kappa**2) / RHO)
    assert phase.min() == pytest.approx(BEAM.critical_speed, rel=1e-9)


# --------------------------------------------------------------------------- quadrature


def test_receptance_matches_fourier_quadrature_right_half_plane() -> None:
    rng = np.random.default_rng(20240601)
    worst = 0.0
    for s, v in random_right_half_plane(rng, 120):
        ref, err = quadrature_receptance(s, v)
        assert err < 5e-10 * abs(ref), (s, v, ref, err)
        got = complex(BEAM.receptance(s, v))
        rel = abs(got - ref) / abs(ref)
        worst = max(worst, rel)
        assert rel < 1e-9, (s, v / C_CR, got, ref, rel)
    assert worst < 1e-9


def test_receptance_matches_fourier_quadrature_left_half_plane_off_the_cuts() -> None:
    """In Re s < 0 the physical sheet is still the Fourier integral where no root is real."""
    rng = np.random.default_rng(7)
    tested = 0
    while tested < 60:
        s = complex(-rng.uniform(0.5, 300.0), rng.uniform(-600.0, 600.0))
        v = float(rng.uniform(0.0, 3.0) * C_CR)
        roots = numpy_wavenumbers(s, v)
        if np.min(np.abs(roots.imag)) < 0.03 * LAM:  # too near a cut for a fair quadrature
            continue
        ref, err = quadrature_receptance(s, v)
        assert err < 5e-10 * abs(ref), (s, v, ref, err)
        got = complex(BEAM.receptance(s, v))
        assert abs(got - ref) < 1e-9 * abs(ref), (s, v / C_CR, got, ref)
        tested += 1


def test_receptance_of_other_beams_matches_quadrature() -> None:
    """Not only the default parameters: soft, heavy, undamped and strongly damped beams."""
    beams = [
        Beam(EI=1.0e8, rho=300.0, k_d=5.0e5, c_d=0.0),
        Beam(EI=4.0e11, rho=9000.0, k_d=2.0e8, c_d=5.0e5),
        Beam(EI=2.5e10, rho=1400.0, k_d=2.8e7, c_d=2.0e6),
    ]
    rng = np.random.default_rng(3)
    for beam in beams:
        ccr = beam.critical_speed
        for _ in range(10):
            s = complex(10.0 ** rng.uniform(-1.0, 2.5), rng.uniform(-1000.0, 1000.0))
            v = float(rng.uniform(0.0, 3.0) * ccr)
            ref, _ = quadrature_receptance(s, v, beam)
            got = complex(beam.receptance(s, v))
            assert abs(got - ref) < 1e-9 * abs(ref), (beam, s, v / ccr, got, ref)


# --------------------------------------------------------------------------- wavenumbers


def test_wavenumbers_agree_with_numpy_roots_and_two_lie_in_the_upper_half_plane() -> None:
    rng = np.random.default_rng(11)
    for s, v in random_right_half_plane(rng, 80):
        ours = BEAM.wavenumbers(s, v)
        assert ours.shape == (4,)
        ref = numpy_wavenumbers(s, v)
        scale = max(LAM, float(np.max(np.abs(ref))))
        best = min(np.max(np.abs(ours[list(p)] - ref)) for p in itertools.permutations(range(4)))
        assert best < 1e-10 * scale, (s, v, ours, ref)
        # |D(kappa_j)| tiny compared with its terms
        terms = EI * np.abs(ours) ** 4 + K_D + RHO * abs(s) ** 2
        assert np.all(np.abs(dispersion(ours, s, v)) < 1e-12 * terms)
        assert int(np.sum(ref.imag > 0)) == 2, (s, v, ref)
        assert int(np.sum(ours.imag > 0)) == 2, (s, v, ours)


def test_depressed_quartic_roots_against_numpy_roots() -> None:
    rng = np.random.default_rng(5)
    shape = (7, 9)

    def crandn() -> NDArray[np.complex128]:
        scale = 10.0 ** rng.uniform(-2.0, 2.0, shape)
        return scale * (rng.standard_normal(shape) + 1j * rng.standard_normal(shape))

    p, q, r = crandn(), crandn(), crandn()
    x = depressed_quartic_roots(p, q, r)
    assert x.shape == shape + (4,)
    worst = 0.0
    for idx in np.ndindex(shape):
        ref = np.roots([1.0, 0.0, p[idx], q[idx], r[idx]])
        ours = x[idx]
        scale = max(1.0, float(np.max(np.abs(ref))))
        best = min(np.max(np.abs(ours[list(perm)] - ref)) for perm in itertools.permutations(range(4)))
        worst = max(worst, best / scale)
    assert worst < 1e-10
    # special structure: biquadratic (q = 0) and a zero constant term (root at 0)
    xb = depressed_quartic_roots(-5.0, 0.0, 4.0)  # (x^2-1)(x^2-4)
    assert np.allclose(np.sort_complex(xb), [-2, -1, 1, 2], atol=1e-12)
    xz = depressed_quartic_roots(-7.0, 6.0, 0.0)  # x (x-1)(x-2)(x+3)
    assert np.allclose(np.sort_complex(xz), [-3, 0, 1, 2], atol=1e-12)


# --------------------------------------------------------------------------- vectorisation, symmetry


def test_receptance_vectorises_over_any_shape() -> None:
    rng = np.random.default_rng(2)
    s = rng.uniform(-50.0, 200.0, (5, 6)) + 1j * rng.uniform(-500.0, 500.0, (5, 6))
    for v in (0.0, 0.8 * C_CR, 1.7 * C_CR):
        g = BEAM.receptance(s, v)
        g2, dg2 = BEAM.receptance_and_derivative(s, v)
        assert g.shape == s.shape and g2.shape == s.shape and dg2.shape == s.shape
        loop = np.array([[complex(BEAM.receptance(complex(x), v)) for x in row] for row in s])
        dloop = np.array(
            [[complex(BEAM.receptance_and_derivative(complex(x), v)[1]) for x in row] for row in s]
        )
        # same numbers up to rounding (numpy's SIMD loops may differ in the last bit)
        np.testing.assert_allclose(g, loop, rtol=1e-14, atol=0)
        np.testing.assert_allclose(g2, loop, rtol=1e-14, atol=0)
        np.testing.assert_allclose(dg2, dloop, rtol=1e-13, atol=0)
        assert BEAM.receptance(s[None, :, :, None], v).shape == (1, 5, 6, 1)
    assert np.shape(BEAM.receptance(1.0 + 2.0j, 0.0)) == ()
    assert BEAM.wavenumbers(s, 0.5 * C_CR).shape == (5, 6, 4)


def test_conjugate_symmetry_on_the_whole_sheet() -> None:
    rng = np.random.default_rng(9)
    s = rng.uniform(-300.0, 300.0, 400) + 1j * rng.uniform(-900.0, 900.0, 400)
    for v in (0.0, 0.4 * C_CR, 1.0 * C_CR, 1.3 * C_CR, 3.0 * C_CR):
        g = BEAM.receptance(s, v)
        gc = BEAM.receptance(np.conj(s), v)
        np.testing.assert_allclose(gc, np.conj(g), rtol=1e-12, atol=0)
        # real s: real receptance (away from the cuts, which cross the real axis only at rest)
        x = np.linspace(0.0, 400.0, 41)
        assert np.all(np.abs(BEAM.receptance(x, v).imag) <= 1e-13 * np.abs(BEAM.receptance(x, v)))


# --------------------------------------------------------------------------- closed forms


def test_static_receptance_at_rest() -> None:
    expected = LAM / (2.0 * K_D)  # 2.30994e-9 m/N
    assert expected == pytest.approx(2.30994e-9, rel=1e-5)
    assert complex(BEAM.receptance(0.0, 0.0)) == pytest.approx(expected, rel=1e-13)
    assert BEAM.static_receptance() == pytest.approx(expected, rel=1e-15)
    # the damping does not enter at s = 0, v = 0
    for c_d in (0.0, 1e3, 1e6):
        b = Beam(EI=EI, rho=RHO, k_d=K_D, c_d=c_d)
        assert complex(b.receptance(0.0, 0.0)) == pytest.approx(expected, rel=1e-13)
    # and it is the Fourier integral (1/2pi) int dk / (EI k^4 + k_d)
    ref = quad(lambda k: 1.0 / (EI * k**4 + K_D), -np.inf, np.inf, epsabs=0, epsrel=1e-13)[0] / (2 * np.pi)
    assert expected == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize("ratio", [0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99])
def test_undamped_moving_load_closed_form(ratio: float) -> None:
    undamped = Beam(EI=EI, rho=RHO, k_d=K_D, c_d=0.0)
    v = ratio * C_CR
    expected = LAM / (2.0 * K_D * math.sqrt(1.0 - ratio**2))
    assert complex(undamped.receptance(0.0, v)) == pytest.approx(expected, rel=1e-11)
    # s -> 0+ from the right (the limit of docs/model.md), and the helper closed form
    assert complex(undamped.receptance(1e-9, v)) == pytest.approx(expected, rel=1e-11)
    assert complex(undamped.receptance(1e-9 + 1e-9j, v)) == pytest.approx(expected, rel=1e-10)
    assert undamped.moving_load_receptance(v) == pytest.approx(expected, rel=1e-13)


def test_moving_load_helper_rejects_supercritical_speed() -> None:
    with pytest.raises(ValueError):
        BEAM.moving_load_receptance(1.2 * C_CR)
    with pytest.raises(ValueError):
        BEAM.moving_load_receptance(-1.0)


@pytest.mark.parametrize("ratio", [0.0, 0.5, 1.3, 3.0])
@pytest.mark.parametrize("angle", [0.0, 0.9, -1.3, math.pi / 2])
def test_high_frequency_asymptote(ratio: float, angle: float) -> None:
    """G0hat ~ 1 / (2 sqrt 2 EI^(1/4) (rho s^2)^(3/4)): the free beam's point receptance."""
    v = ratio * C_CR
    radii = 10.0 ** np.arange(4.0, 9.0)
    s = radii * np.exp(1j * angle)
    # independent closed form: (1/2pi) int dk / (EI k^4 + rho s^2) = 1 / (2 sqrt2 EI beta^3),
    # beta^4 = rho s^2 / EI, beta in the sector |arg| < pi/4
    beta = (RHO / EI) ** 0.25 * np.sqrt(s)
    free = 1.0 / (2.0 * math.sqrt(2.0) * EI * beta**3)
    np.testing.assert_allclose(BEAM.high_frequency_receptance(s), free, rtol=1e-13)
    error = np.abs(BEAM.receptance(s, v) / BEAM.high_frequency_receptance(s) - 1.0)
    assert np.all(np.diff(error) < 0), error
    assert np.all(error[1:] < error[:-1] / 5.0), error  # ~ 1/|s|
    assert error[-1] < 1e-5, error


# --------------------------------------------------------------------------- derivative


def test_analytic_derivative_against_finite_differences() -> None:
    rng = np.random.default_rng(13)
    points = [
        (complex(rng.uniform(-100.0, 300.0), rng.uniform(-700.0, 700.0)), float(rng.uniform(0, 3) * C_CR))
        for _ in range(60)
    ]
    worst = 0.0
    for s, v in points:
        if np.min(np.abs(numpy_wavenumbers(s, v).imag)) < 0.03 * LAM:
            continue  # next to a cut the difference quotient would straddle it
        g, dg = BEAM.receptance_and_derivative(s, v)
        assert complex(g) == complex(BEAM.receptance(s, v))
        h = 1e-4 * (abs(s) + 10.0)
        for step in (h, 1j * h):  # both directions: the function is analytic
            f = [complex(BEAM.receptance(s + k * step, v)) for k in (-2, -1, 1, 2)]
            fd = (f[0] - 8.0 * f[1] + 8.0 * f[2] - f[3]) / (12.0 * step)
            rel = abs(complex(dg) - fd) / abs(fd)
            worst = max(worst, rel)
            assert rel < 1e-7, (s, v / C_CR, dg, fd)
    assert worst < 1e-7


# --------------------------------------------------------------------------- singular set


@pytest.mark.parametrize("ratio", [0.2, 0.7, 1.0, 1.3, 2.5])
def test_branch_points_are_double_roots(ratio: float) -> None:
    v = ratio * C_CR
    bps = BEAM.branch_points(v)
    assert bps.shape == (6,)
    assert np.all(np.diff(bps.real) >= 0)
    for sb in bps:
        roots = numpy_wavenumbers(complex(sb), v)
        gaps = np.abs(roots[:, None] - roots[None, :])[np.triu_indices(4, 1)]
        # a double root splits like sqrt of the error in s_b: ~1e-7 of lambda here
        assert gaps.min() < 1e-5 * LAM, (sb, roots)
        # while a nearby generic point has four well-separated roots
        nearby = numpy_wavenumbers(complex(sb) + 1e-2 * abs(sb), v)
        gaps_near = np.abs(nearby[:, None] - nearby[None, :])[np.triu_indices(4, 1)]
        assert gaps_near.min() > 1e-3 * LAM
        # the common root also annihilates dD/dkappa (relative to its terms)
        i, j = divmod(int(np.argmin(np.abs(roots[:, None] - roots[None, :]) + 1e9 * np.eye(4))), 4)
        kd = 0.5 * (roots[i] + roots[j])
        dD = 4 * EI * kd**3 - 2 * RHO * v * v * kd - 1j * v * (2 * RHO * sb + C_D)
        assert abs(dD) < 1e-5 * (4 * EI * abs(kd) ** 3 + RHO * v * abs(2 * sb + C_D / RHO))


@pytest.mark.parametrize("ratio", [0.2, 1.3, 2.5])
def test_branch_points_come_in_exact_conjugate_pairs(ratio: float) -> None:
    """Each branch point of Im > 0 is followed by its exact conjugate, the pairs by increasing
    real part: an order that last-bit differences between CPUs cannot swap."""
    bps = BEAM.branch_points(ratio * C_CR)
    assert np.all(bps[0::2].imag > 0) and np.array_equal(bps[1::2], bps[0::2].conj())
    assert np.all(np.diff(bps[0::2].real) > 0)
    # the same set as the polynomial's roots, whatever their computed order
    shuffled = bps[::-1] * (1 + 1e-13j)
    again = conjugate_pairs(shuffled)
    assert np.allclose(again, bps, rtol=1e-12)


def test_conjugate_pairs_with_real_and_asymmetric_roots() -> None:
    roots = np.array([3.0 + 0j, -1 - 2j, 5 + 0j, -1 + 2j + 1e-12, -4 - 1j, -4 + 1j])
    assert np.allclose(conjugate_pairs(roots), [-4 + 1j, -4 - 1j, -1 + 2j, -1 - 2j, 3, 5])
    lopsided = np.array([1 + 1j, 2 + 3j, 0.5 + 0j])  # not closed under conjugation
    assert np.array_equal(conjugate_pairs(lopsided), lopsided[[2, 0, 1]])


def test_branch_points_at_rest() -> None:
    """v = 0: D = EI k^4 + (rho s^2 + c_d s + k_d), a four-fold root k = 0 where the bracket vanishes."""
    bps = BEAM.branch_points(0.0)
    expected = np.roots([RHO, C_D, K_D])
    best = min(np.max(np.abs(bps[list(p)] - expected)) for p in itertools.permutations(range(len(bps))))
    assert len(bps) == 2 and best < 1e-10 * abs(expected[0])


@pytest.mark.parametrize("ratio", [0.0, 0.5, 1.3, 2.0])
def test_cut_carries_a_real_wavenumber(ratio: float) -> None:
    v = ratio * C_CR
    kappa = np.array([-3.0, -1.0, -0.2, 0.0, 0.4, 1.5, 4.0]) * LAM
    s_cut = BEAM.cut(kappa, v)
    assert s_cut.shape == kappa.shape + (2,)
    for k, pair in zip(kappa, s_cut, strict=True):
        for s in pair:
            # independent: D(kappa, s) = 0 with this real kappa
            terms = EI * k**4 + K_D + RHO * abs(s) ** 2
            assert abs(dispersion(k, complex(s), v)) < 1e-12 * terms
            # and one of the solver's roots is real (and equals kappa)
            roots = BEAM.wavenumbers(s, v)
            j = int(np.argmin(np.abs(roots - k)))
            assert abs(roots[j] - k) < 1e-9 * LAM, (k, s, roots)
            assert abs(roots[j].imag) < 1e-9 * LAM


def test_receptance_jumps_across_a_cut() -> None:
    """Off the cut the sheet is analytic; across it, it is not (a root changes half plane)."""
    v = 1.3 * C_CR
    kappa = 0.8 * LAM
    s0 = complex(BEAM.cut(np.array(kappa), v)[0])
    assert s0.real < 0
    # normal to the cut: perturb in Re s (the cut is s(kappa), tangent i v + sigma'(kappa))
    eps = 1e-6 * abs(s0)
    jump = abs(complex(BEAM.receptance(s0 + eps, v)) - complex(BEAM.receptance(s0 - eps, v)))
    smooth = abs(complex(BEAM.receptance(s0 + 2 * eps, v)) - complex(BEAM.receptance(s0 + eps, v)))
    assert jump > 1e3 * smooth


# --------------------------------------------------------------------------- comparison models


def test_rigid_guideway_is_zero() -> None:
    rigid = RigidGuideway()
    s = np.array([[0.0, 1.0 + 2.0j, -3.0j], [5.0, -1.0 + 0.5j, 1e6]])
    g = rigid.receptance(s, 100.0)
    g2, dg = rigid.receptance_and_derivative(s, 100.0)
    assert g.shape == s.shape and g.dtype == np.complex128
    assert np.all(g == 0) and np.all(g2 == 0) and np.all(dg == 0)
    assert np.shape(rigid.receptance(1.0j)) == ()
    np.testing.assert_array_equal(rigid.denominator, [1.0])


def test_lumped_guideway_against_partial_fractions() -> None:
    m, k, c = 2.0e3, 5.0e6, 4.0e3
    lumped = LumpedGuideway(m_g=m, k_g=k, c_g=c)
    p1, p2 = np.roots([m, c, k])
    rng = np.random.default_rng(17)
    s = rng.uniform(-100.0, 100.0, (4, 5)) + 1j * rng.uniform(-200.0, 200.0, (4, 5))
    # 1/(m (s-p1)(s-p2)) = (1/(m (p1-p2))) (1/(s-p1) - 1/(s-p2))
    ref = (1.0 / (s - p1) - 1.0 / (s - p2)) / (m * (p1 - p2))
    dref = -(1.0 / (s - p1) ** 2 - 1.0 / (s - p2) ** 2) / (m * (p1 - p2))
    for v in (0.0, 700.0):  # speed-independent
        g, dg = lumped.receptance_and_derivative(s, v)
        np.testing.assert_allclose(lumped.receptance(s, v), ref, rtol=1e-12)
        np.testing.assert_allclose(g, ref, rtol=1e-12)
        np.testing.assert_allclose(dg, dref, rtol=1e-11)
    assert complex(lumped.receptance(0.0)) == pytest.approx(1.0 / k, rel=1e-15)
    np.testing.assert_array_equal(lumped.denominator, [m, c, k])
    # denominator clears the poles: den(s) * G(s) == 1
    np.testing.assert_allclose(np.polyval(lumped.denominator, s) * lumped.receptance(s), 1.0, rtol=1e-13)
    # the derivative by a central difference as well
    s0, h = 3.0 + 40.0j, 1e-4
    fd = (lumped.receptance(s0 + h) - lumped.receptance(s0 - h)) / (2 * h)
    assert complex(lumped.receptance_and_derivative(s0)[1]) == pytest.approx(complex(fd), rel=1e-8)


# ---- the Guideway protocol: what every caller may ask of any guideway model


def _every_guideway():
    from hlstab.model import Beam, RigidGuideway, lumped_equivalent

    beam = Beam(EI=2.5e10, rho=1400.0, k_d=2.8e7, c_d=2.0e4)
    return {"beam": beam, "lumped": lumped_equivalent(beam), "rigid": RigidGuideway()}


@pytest.mark.parametrize("name", ["beam", "lumped", "rigid"])
def test_moving_mass_asymptote_matches_large_s(name: str) -> None:
    """den_G (1 + M s^2 G0hat) ~ lead s^order along the positive real axis and i omega."""
    gw = _every_guideway()[name]
    M = 7650.0
    order, lead = gw.moving_mass_asymptote(M)
    v = 0.5 * 1093.27
    for direction in (1.0, 1j, np.exp(0.25j * np.pi)):
        s = direction * np.array([1e8, 1e10])
        den = np.polyval(gw.denominator, s)
        chi = den * (1.0 + M * s * s * gw.receptance(s, v))
        ratio = chi / (lead * s**order)
        assert np.allclose(ratio[-1], 1.0, rtol=1e-3), (name, direction, ratio)
        assert abs(ratio[-1] - 1) <= abs(ratio[0] - 1) + 1e-12  # the corrections decay


@pytest.mark.parametrize("name", ["lumped", "rigid"])
def test_rational_receptance_reproduces_receptance(name: str) -> None:
    gw = _every_guideway()[name]
    num, den = gw.rational_receptance()
    s = np.array([0.3 + 2.0j, -1.0 + 40.0j, 5.0])
    assert np.allclose(np.polyval(num, s) / np.polyval(den, s), gw.receptance(s, 0.0), rtol=1e-14)
    assert gw.branch_points(100.0).size == 0 and not gw.has_cuts


def test_beam_protocol() -> None:
    gw = _every_guideway()["beam"]
    assert gw.rational_receptance() is None and gw.has_cuts
    v = 1.3 * gw.critical_speed
    bp = gw.branch_points(v)
    assert gw.feature_frequency(v) == pytest.approx(max(np.sqrt(gw.k_d / gw.rho), np.abs(bp.imag).max()))
    assert gw.feature_frequency(v) >= np.sqrt(gw.k_d / gw.rho)
