"""Several magnets, the linear layer (docs/model.md sections 7 and 14) against independent
references: the single-magnet engine (`hlstab.linear`), the problems two coincident modules
factor into, Routh-Hurwitz on a rigid guideway, the dumbbell, decoupling far apart, the
D-decomposition curves as zeros of chi on the axis, and the findings of issue 22."""

from __future__ import annotations

import numpy as np
import pytest

from hlstab.config.schema import Config
from hlstab.errors import ParameterError
from hlstab.linear.counting import MARGINAL, GainPlane, count_direct, count_gain_plane
from hlstab.linear.eigenvalues import vehicle_eigenvalues
from hlstab.linear.magnets import (
    Layout,
    array_eigenvalues,
    boundary_curves,
    count_array,
    factor_curves,
    magnet_array,
    magnet_array_gain_plane,
    magnet_array_verdict,
    multiplicities,
)
from hlstab.model.bridge import build_model
from hlstab.model.characteristic import Characteristic
from hlstab.model.guideway import Beam, LumpedGuideway, RigidGuideway
from hlstab.model.magnets import MagnetArray, SharedMass
from hlstab.model.suspension import MagnetSuspension

MODEL = build_model(Config())
SUS = MODEL.suspension
M = SUS.M
BEAM = MODEL.beam
C_CR = BEAM.critical_speed


def suspension(mass: float) -> MagnetSuspension:
    return MagnetSuspension(M=mass, C=SUS.C, R=SUS.R, gap=SUS.gap, g=SUS.g)


def single(mass: float, beam: Beam, v_ratio: float, kp: float, kd: float) -> tuple[int, np.ndarray]:
    """Count and vehicle eigenvalues of one magnet of ``mass`` by `hlstab.linear`."""
    ch = Characteristic.magnet(suspension(mass), beam, v_ratio * C_CR)
    n = int(count_gain_plane(ch, GainPlane(np.array([kp]), np.array([kd]))).n_unstable[0, 0])
    return n, vehicle_eigenvalues(ch, kp, kd)


def rigid_cubic_roots(mass: float, kp: float, kd: float) -> np.ndarray:
    return np.roots(suspension(mass).rigid_polynomial(kp, kd))


def assert_same_roots(got: np.ndarray, ref: np.ndarray, rtol: float) -> None:
    """Every reference root has a distinct partner in ``got`` within ``rtol`` (greedy)."""
    got = list(np.asarray(got))
    assert len(got) >= len(ref), (got, ref)
    for z in ref:
        d = [abs(g - z) / abs(z) for g in got]
        j = int(np.argmin(d))
        assert d[j] <= rtol, (z, got)
        got.pop(j)


POINTS = [(0.0, 2e4, 4e4), (0.5, 4e4, 3e4), (0.8, 5e3, 1e4), (1.3, 2e4, 2e4), (1.3, 2e4, 4e4),
          (1.6, 3e4, 6e4)]


# --------------------------------------------------------------------------- one magnet


@pytest.mark.parametrize(("v_ratio", "kp", "kd"), POINTS)
def test_one_magnet_reproduces_the_single_magnet_engine(v_ratio: float, kp: float, kd: float) -> None:
    ver = magnet_array_verdict(MODEL, Layout((0.0,)), v_ratio, kp, kd)
    n, eig = single(M, BEAM, v_ratio, kp, kd)
    assert ver.n_unstable == n and not ver.marginal and ver.unlocated == 0
    assert count_direct(MODEL.characteristic(v_ratio), kp, kd)[0] == n
    assert_same_roots(ver.eigenvalues, eig, 1e-10)


def test_one_magnet_gain_plane_equals_the_single_magnet_chart() -> None:
    kp, kd = np.linspace(0.0, 6e4, 13), np.linspace(0.0, 1e5, 11)
    for v_ratio in (0.5, 1.3):
        got = magnet_array_gain_plane(MODEL, Layout((0.0,)), v_ratio, kp, kd)
        ref = count_gain_plane(MODEL.characteristic(v_ratio), GainPlane(kp, kd)).n_unstable
        both = (got >= 0) & (ref >= 0)
        assert both.mean() > 0.9 and np.array_equal(got[both], ref[both])


# --------------------------------------------------------------------------- limit cases


@pytest.mark.parametrize(("v_ratio", "kp", "kd"), POINTS[1:5])
def test_coincident_modules_factor_into_in_phase_and_anti_phase(v_ratio: float, kp: float, kd: float) -> None:
    """Two modules at one point: the in-phase problem is one magnet of mass M/2 on ``2 G0hat``
    (the beam with EI, rho, k_d, c_d halved: the same c_cr), the anti-phase one the
    rigid-guideway cubic of mass M/2."""
    ver = magnet_array_verdict(MODEL, Layout((3.0, 3.0)), v_ratio, kp, kd)
    soft = Beam(EI=BEAM.EI / 2, rho=BEAM.rho / 2, k_d=BEAM.k_d / 2, c_d=BEAM.c_d / 2)
    n_in, e_in = single(M / 2, soft, v_ratio, kp, kd)
    e_anti = rigid_cubic_roots(M / 2, kp, kd)
    n_anti = int(np.sum(e_anti.real > 0))
    assert ver.n_unstable == n_in + n_anti and ver.unlocated == 0
    assert_same_roots(ver.eigenvalues, np.concatenate([e_in, e_anti]), 1e-8)


@pytest.mark.parametrize(("v_ratio", "kp", "kd"), [(0.5, 4e4, 3e4), (1.3, 2e4, 2e4), (0.9, 2e4, 4e4)])
def test_magnets_far_apart_decouple_into_single_magnets(v_ratio: float, kp: float, kd: float) -> None:
    n1, e1 = single(M / 2, BEAM, v_ratio, kp, kd)
    errors = []
    for gap in (300.0, 1000.0, 3000.0):
        ver = magnet_array_verdict(MODEL, Layout((0.0, gap)), v_ratio, kp, kd)
        assert ver.n_unstable == 2 * n1 and ver.unlocated == 0
        errors.append(max(np.min(np.abs(ver.eigenvalues - z)) / abs(z) for z in e1))
    assert errors[2] < 1e-5 and errors[2] < errors[0]
    ver = magnet_array_verdict(MODEL, Layout((0.0, 3000.0)), v_ratio, kp, kd)
    assert_same_roots(ver.eigenvalues, np.concatenate([e1, e1]), 1e-5)  # each one twice


@pytest.mark.parametrize("v_ratio", [0.5, 1.3])
@pytest.mark.parametrize("spacing", [5.0, 25.0])
def test_rigid_dumbbell_equals_two_modules(v_ratio: float, spacing: float) -> None:
    x = spacing / 2
    kp, kd = (4e4, 3e4) if v_ratio < 1 else (2e4, 2e4)
    a = magnet_array_verdict(MODEL, Layout((-x, x)), v_ratio, kp, kd)
    b = magnet_array_verdict(MODEL, Layout((-x, x), "rigid", M * x * x), v_ratio, kp, kd)
    assert a.n_unstable == b.n_unstable >= 0
    assert_same_roots(b.eigenvalues, a.eigenvalues, 1e-9)
    ca = magnet_array(MODEL, Layout((-x, x))).characteristic(v_ratio * C_CR)
    cb = magnet_array(MODEL, Layout((-x, x), "rigid", M * x * x)).characteristic(v_ratio * C_CR)
    s = np.array([0.5 + 30j, 2.0 + 300j])
    np.testing.assert_allclose(cb(s, kp, kd), ca(s, kp, kd), rtol=1e-12)


@pytest.mark.parametrize("layout", [Layout((-2.5, 2.5)), Layout((-6.0, 6.0), "rigid", M * 12.0),
                                    Layout((-2.0, 6.0), "rigid", M * 10.0), Layout((-4.0, 0.0, 4.0))])
def test_rigid_guideway_gives_routh_hurwitz_per_mode(layout: Layout) -> None:
    arr = magnet_array(MODEL, layout)
    arr = MagnetArray(guideway=SharedMass(RigidGuideway()), positions=arr.positions, body=arr.body,
                      M=arr.M, C=arr.C, R=arr.R, gap=arr.gap, g=arr.g, J=arr.J)
    ch = arr.characteristic(0.0)
    kp = np.linspace(0.0, 4e4, 21)
    kd = np.linspace(0.0, 6e4, 17)
    KP, KD = np.meshgrid(kp, kd)
    cnt = count_array(ch, KP, KD).n_unstable
    st = ch.steady
    # each mode's cubic s^3 + a s^2 + b lam Kd s + b lam (Kp - Kp_min), lam > 0 an eigenvalue
    # of S: stable iff Kp > Kp_min,n and Kd > (Kp - Kp_min,n)/a (for every magnet's Kp_min)
    stable = np.ones(KP.shape, dtype=bool)
    for kpm in st.Kp_min:
        stable &= (KP > kpm) & (KD > (KP - kpm) / arr.a)
    ok = cnt >= 0
    assert ok.mean() > 0.85
    assert np.array_equal(cnt[ok] == 0, stable[ok])
    if ch.uniform:  # and the eigenvalues are the cubics' roots
        lam = np.linalg.eigvalsh(ch.S)
        lam = lam[lam > 1e-12]
        eig, _ = array_eigenvalues(ch, 3e4, 5e4)
        ref = np.concatenate([np.roots([1.0, arr.a, st.b[0] * l * 5e4, st.b[0] * l * (3e4 - st.Kp_min[0])])
                              for l in lam])
        assert_same_roots(eig, ref, 1e-9)


# --------------------------------------------------------------------------- count and eigenvalues


@pytest.mark.parametrize("layout", [Layout((-2.5, 2.5)), Layout((-12.5, 12.5)),
                                    Layout((-9.0, 0.0, 7.0), "rigid", M * 12.0)])
def test_located_eigenvalues_are_zeros_and_agree_with_the_count(layout: Layout) -> None:
    ch = magnet_array(MODEL, layout).characteristic(1.3 * C_CR)
    for kp, kd in ((2e4, 2e4), (4e4, 3e4), (5e3, 1e4)):
        n = int(count_array(ch, kp, kd).n_unstable)
        eig, missing = array_eigenvalues(ch, kp, kd, n)
        assert n >= 0 and missing == 0
        assert int(np.sum(eig.real > 0)) == n
        assert np.all(ch.relative_residual(eig, kp, kd) < 1e-9)


def test_batched_counts_equal_one_at_a_time() -> None:
    ch = magnet_array(MODEL, Layout((-2.5, 2.5))).characteristic(0.5 * C_CR)
    rng = np.random.default_rng(3)
    kp, kd = rng.uniform(0, 6e4, 12), rng.uniform(0, 1e5, 12)
    batch = count_array(ch, kp, kd).n_unstable
    one = np.array([int(count_array(ch, a, b).n_unstable) for a, b in zip(kp, kd, strict=True)])
    np.testing.assert_array_equal(batch, one)


def test_kp_min_and_boundary_points_are_marginal() -> None:
    ch = magnet_array(MODEL, Layout((-2.5, 2.5))).characteristic(0.5 * C_CR)
    kpm = float(ch.steady.Kp_min[0])
    assert count_array(ch, kpm, 3e4).n_unstable == MARGINAL
    kp_b, kd_b = factor_curves(ch, np.array([60.0, 75.0, 80.0]))
    for j in range(2):
        for i in range(3):
            if 0 < kd_b[i, j] < 2e5 and kp_b[i, j] > kpm:
                assert count_array(ch, kp_b[i, j], kd_b[i, j]).marginal


@pytest.mark.parametrize(("layout", "v_ratio"), [
    (Layout((-2.5, 2.5)), 0.5), (Layout((-12.5, 12.5)), 1.3), (Layout((-6.0, 6.0), "rigid", M * 12.0), 1.3),
    (Layout((-2.0, 6.0), "rigid", M * 10.0), 1.3), (Layout((-9.0, 0.0, 7.0), "rigid", M * 12.0), 0.8),
])
def test_boundary_curves_are_zeros_on_the_axis_and_labels_change_by_two(layout: Layout, v_ratio: float) -> None:
    ch = magnet_array(MODEL, layout).characteristic(v_ratio * C_CR)
    omega = np.geomspace(5.0, 300.0, 400)
    kp_b, kd_b = boundary_curves(ch, omega)
    assert kp_b.shape == (400, ch.n) and np.isfinite(kp_b).all()
    for j in range(ch.n):
        res = ch.relative_residual(1j * omega, kp_b[:, j], kd_b[:, j])
        assert res.max() < 1e-11
    if ch.uniform:  # the factorisation gives the same curves
        kp_f, kd_f = factor_curves(ch, omega)
        np.testing.assert_allclose(np.sort(kp_b + 1j * omega[:, None] * kd_b, axis=1),
                                   np.sort(kp_f + 1j * omega[:, None] * kd_f, axis=1), rtol=1e-9)
    # across a curve point inside the chart, the count changes by 2 (a pair crosses)
    inside = np.nonzero((kp_b > 1e4) & (kp_b < 6e4) & (kd_b > 1e3) & (kd_b < 1e5))
    assert inside[0].size
    for pick in (len(inside[0]) // 3, 2 * len(inside[0]) // 3):
        i, j = inside[0][pick], inside[1][pick]
        p, d = kp_b[i, j], kd_b[i, j]
        lo = count_array(ch, p, d * (1 - 1e-4)).n_unstable
        hi = count_array(ch, p, d * (1 + 1e-4)).n_unstable
        assert lo >= 0 and hi >= 0 and abs(int(lo) - int(hi)) == 2
        assert count_array(ch, p, d).marginal


def test_unequal_forces_do_not_factor_and_bad_guideways_are_refused() -> None:
    ch = magnet_array(MODEL, Layout((-2.0, 6.0), "rigid", M * 10.0)).characteristic(0.5 * C_CR)
    with pytest.raises(ParameterError) as err:
        factor_curves(ch, np.array([10.0]))
    assert err.value.parameter == "positions"
    undamped = MagnetArray(guideway=SharedMass(LumpedGuideway(m_g=2e4, k_g=4e8, c_g=0.0)),
                           positions=(0.0, 1.0), body="modules", M=M, C=SUS.C, R=SUS.R, gap=SUS.gap)
    with pytest.raises(ParameterError) as err:
        count_array(undamped.characteristic(0.0), 2e4, 4e4)
    assert err.value.parameter == "guideway"


@pytest.mark.parametrize(("kp", "kd"), [(2e4, 4e4), (2e4, 2e4), (5e3, 1e4), (4e4, 3e3)])
def test_modules_on_a_lumped_guideway_are_the_single_magnet_problems(kp: float, kd: float) -> None:
    """Two modules on one lumped mass: in phase, one magnet of M/2 on the lumped guideway with
    ``2 G0hat`` (m_g, k_g, c_g halved); in anti-phase, the rigid-guideway cubic of M/2.  The
    single-magnet engine's lumped eigenvalues are exact polynomial roots."""
    lumped = LumpedGuideway(m_g=2e4, k_g=4e8, c_g=3e5)
    arr = MagnetArray(guideway=SharedMass(lumped), positions=(-3.0, 3.0), body="modules", M=M,
                      C=SUS.C, R=SUS.R, gap=SUS.gap)
    ch = arr.characteristic(0.0)
    half = LumpedGuideway(m_g=1e4, k_g=2e8, c_g=1.5e5)
    ref = Characteristic.magnet(suspension(M / 2), half, 0.0)
    n_in = int(count_gain_plane(ref, GainPlane(np.array([kp]), np.array([kd]))).n_unstable[0, 0])
    e_in = vehicle_eigenvalues(ref, kp, kd)
    e_anti = rigid_cubic_roots(M / 2, kp, kd)
    n = int(count_array(ch, kp, kd).n_unstable)
    assert n == n_in + int(np.sum(e_anti.real > 0))
    eig, missing = array_eigenvalues(ch, kp, kd, n)
    assert missing == 0
    assert_same_roots(eig, np.concatenate([e_in, e_anti]), 1e-9)


def test_multiplicity_counts_a_double_zero() -> None:
    arr = MagnetArray(guideway=SharedMass(RigidGuideway()), positions=(0.0, 10.0), body="modules",
                      M=M, C=SUS.C, R=SUS.R, gap=SUS.gap)
    ch = arr.characteristic(0.0)
    roots = rigid_cubic_roots(M / 2, 2e4, 4e4)  # each a double zero of chi
    np.testing.assert_array_equal(multiplicities(ch, roots, 2e4, 4e4), [2, 2, 2])
    eig, _ = array_eigenvalues(ch, 2e4, 4e4)
    assert_same_roots(eig, np.concatenate([roots, roots]), 1e-7)


# --------------------------------------------------------------------------- issue 22's findings


@pytest.mark.parametrize(("v_ratio", "kp", "kd", "spacing", "expected"), [
    (0.5, 4e4, 3e4, 5.0, 2), (0.5, 4e4, 3e4, 12.5, 0), (0.5, 4e4, 3e4, 25.0, 0),
    (1.3, 2e4, 2e4, 5.0, 2), (1.3, 2e4, 2e4, 12.5, 2), (1.3, 2e4, 2e4, 25.0, 4),
])
def test_issue_findings_two_modules(v_ratio: float, kp: float, kd: float, spacing: float,
                                    expected: int) -> None:
    ver = magnet_array_verdict(MODEL, Layout((-spacing / 2, spacing / 2)), v_ratio, kp, kd)
    assert ver.n_unstable == expected and not ver.marginal and ver.unlocated == 0
    assert int(np.sum(ver.eigenvalues.real > 0)) == expected


def test_issue_finding_rigid_twelve_metre_body_is_stable() -> None:
    ver = magnet_array_verdict(MODEL, Layout((-6.0, 6.0), "rigid", M * 6.0**2 / 3), 1.3, 2e4, 2e4)
    assert ver.n_unstable == 0 and not ver.marginal
    # the same magnets as two modules are not
    assert magnet_array_verdict(MODEL, Layout((-6.0, 6.0)), 1.3, 2e4, 2e4).n_unstable == 2


def test_batched_counts_agree_with_the_located_eigenvalues() -> None:
    """On the beam, the batched count of a grid equals, point by point, the number of
    right-half-plane zeros that Newton locates and certifies (an independent method)."""
    rng = np.random.default_rng(7)
    for layout, v_ratio in ((Layout((-2.5, 2.5)), 0.5), (Layout((-12.5, 12.5)), 1.3),
                            (Layout((-9.0, 0.0, 7.0), "rigid", M * 12.0), 1.1)):
        ch = magnet_array(MODEL, layout).characteristic(v_ratio * C_CR)
        kp, kd = rng.uniform(2e3, 6e4, 25), rng.uniform(0.0, 1e5, 25)
        batch = count_array(ch, kp, kd).n_unstable
        for a, b, n in zip(kp, kd, batch, strict=True):
            eig, missing = array_eigenvalues(ch, a, b, int(n))
            assert n >= 0 and missing == 0 and int(np.sum(eig.real > 0)) == n, (layout, a, b, n, eig)


def test_two_zeros_in_one_frequency_step_are_not_lost() -> None:
    """Two right-half-plane pairs 0.45 rad/s apart, one 4e-4 from the axis (0.5 c_cr, 5 m):
    a coarse axis sampling sees their phase turns add up to 2 pi and counts 2 instead of 4."""
    ch = magnet_array(MODEL, Layout((-2.5, 2.5))).characteristic(0.5 * C_CR)
    p, d = 9516.32872500148, 6472.189706066331 * 0.999  # just below a boundary point
    eig, _ = array_eigenvalues(ch, p, d, 4)
    assert int(np.sum(eig.real > 0)) == 4
    assert int(count_array(ch, p, d).n_unstable) == 4
    ver = magnet_array_verdict(MODEL, Layout((-2.5, 2.5)), 0.5, p, d)
    assert ver.n_unstable == 4 and ver.unlocated == 0


def test_zeros_counted_but_not_located_are_reported() -> None:
    """Asked for more right-half-plane zeros than exist, the search reports the shortfall
    instead of inventing zeros."""
    ch = magnet_array(MODEL, Layout((-2.5, 2.5))).characteristic(0.5 * C_CR)
    eig, missing = array_eigenvalues(ch, 4e4, 3e4, 4)  # the true count is 2
    assert int(np.sum(eig.real > 0)) == 2 and missing == 2
    assert np.all(ch.relative_residual(eig, 4e4, 3e4) < 1e-9)


def test_four_nearly_equal_real_zeros_below_kp_min_are_all_located() -> None:
    """Four modules below Kp_min: one real unstable zero each, equal to 1e-12 (the beam
    hardly couples them at s ~ 0.006); seeds from the state matrix keep them accurate and
    the winding on a small circle counts all four."""
    ch = magnet_array(MODEL, Layout((-12.0, -4.0, 4.0, 12.0))).characteristic(0.9 * C_CR)
    kp, kd = 2841.469543303017, 38907.09874035916
    assert kp < ch.steady.Kp_min.min()
    n = int(count_array(ch, kp, kd).n_unstable)
    eig, missing = array_eigenvalues(ch, kp, kd, n)
    assert n == 4 and missing == 0
    real = eig[eig.real > 0]
    assert real.size == 4 and np.all(np.abs(real.imag) < 1e-9)


def test_work_that_would_not_fit_is_refused_before_it_starts() -> None:
    with pytest.raises(ParameterError) as err:
        magnet_array_gain_plane(MODEL, Layout((-2.5, 2.5)), 0.5, np.linspace(0, 6e4, 600),
                                np.linspace(0, 1e5, 600))
    assert err.value.parameter == "kp"
    with pytest.raises(ParameterError) as err:
        magnet_array(MODEL, Layout(tuple(float(x) for x in range(11))))
    assert err.value.parameter == "positions"
