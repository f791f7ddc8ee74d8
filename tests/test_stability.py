"""Stability engine: certified counts, D-decomposition boundaries, eigenvalues (docs/model.md 6-7, 10)."""

from __future__ import annotations

import numpy as np
import pytest

from hlstab.config.schema import Config
from hlstab.linear.counting import GainPlane, count_direct, count_gain_plane, sample_axis
from hlstab.linear.eigenvalues import (
    eigenvalues_gain_plane,
    refine_roots,
    sheet_residual,
    vehicle_eigenvalues,
)
from hlstab.model.bridge import build_model
from hlstab.model.characteristic import Characteristic
from hlstab.model.guideway import Beam, LumpedGuideway, RigidGuideway
from hlstab.model.suspension import MagnetSuspension

MODEL = build_model(Config())
SUS = MODEL.suspension
CHART = GainPlane(np.linspace(0.0, 6e4, 201), np.linspace(0.0, 1e5, 201))
SMALL = GainPlane(np.linspace(0.0, 6e4, 41), np.linspace(0.0, 1e5, 41))


def by_imag(x: np.ndarray) -> np.ndarray:
    """Eigenvalues in a robust order: by rounded imaginary part, then real part."""
    x = np.asarray(x)
    return x[np.lexsort((x.real, np.round(x.imag, 6)))]


def count_at(v_ratio: float, kp: float, kd: float) -> int:
    char = MODEL.characteristic(v_ratio)
    return int(count_gain_plane(char, GainPlane(np.array([kp]), np.array([kd]))).n_unstable[0, 0])


# --------------------------------------------------------------------------- counting


@pytest.mark.parametrize("v_ratio", [0.0, 0.5, 0.7, 1.0, 1.3, 1.6, 2.0])
def test_count_matches_brute_force_argument_principle(v_ratio: float) -> None:
    """The row-crossing labelling equals a direct winding count of chi(i omega)."""
    char = MODEL.characteristic(v_ratio)
    res = count_gain_plane(char, CHART)
    rng = np.random.default_rng(int(v_ratio * 100))
    for _ in range(8):
        i, j = rng.integers(0, 201, size=2)
        z, frac = count_direct(char, CHART.kp[i], CHART.kd[j])
        assert frac < 0.05
        assert res.n_unstable[j, i] == z, (CHART.kp[i], CHART.kd[j])
    assert (res.n_unstable >= 0).all(), "no marginal points expected on this generic grid"
    assert res.residual.max() < 1e-6


def test_count_is_an_exact_integer_from_consistent_phase() -> None:
    """The raw winding number is an integer to round-off, at every speed of the chart set."""
    for v in np.linspace(0.1, 2.0, 20):
        res = count_gain_plane(MODEL.characteristic(v), SMALL)
        assert res.residual.max() < 1e-9


def test_rigid_guideway_reproduces_routh_hurwitz() -> None:
    char = Characteristic.magnet(SUS, RigidGuideway(), 0.0)
    plane = GainPlane(np.linspace(0.0, 6e4, 121), np.linspace(0.0, 1e5, 121))
    n = count_gain_plane(char, plane).n_unstable
    KP, KD = np.meshgrid(plane.kp, plane.kd)
    stable = SUS.rigid_stable(KP, KD)
    on_line = np.isclose(KD, SUS.rigid_kd_min(KP), rtol=1e-12, atol=1e-9) | np.isclose(KP, SUS.Kp_min)
    assert np.array_equal((n == 0)[~on_line], stable[~on_line])
    # the unstable side of Kd = (Kp - Kp_min)/a has the complex pair in Re s > 0
    assert set(np.unique(n[~stable & (KP > SUS.Kp_min) & ~on_line])) == {2}
    assert set(np.unique(n[KP < SUS.Kp_min])) == {1}


def test_very_stiff_beam_tends_to_routh_hurwitz() -> None:
    """The rigid-guideway limit of the beam: scale EI and k_d up by 1e6."""
    stiff = Beam(EI=2.5e16, rho=1400.0, k_d=2.8e13, c_d=2.0e4)
    char = Characteristic.magnet(SUS, stiff, 0.5 * stiff.critical_speed)
    plane = GainPlane(np.linspace(0.0, 6e4, 61), np.linspace(0.0, 1e5, 61))
    n = count_gain_plane(char, plane).n_unstable
    KP, KD = np.meshgrid(plane.kp, plane.kd)
    stable = SUS.rigid_stable(KP, KD)
    far = np.abs(KD - SUS.rigid_kd_min(KP)) > 500.0  # farther than ~1/3 cell from the RH line
    assert np.array_equal((n == 0)[far], stable[far])


def test_boundary_curve_is_where_chi_vanishes_on_the_axis() -> None:
    char = MODEL.characteristic(1.3)
    smp = sample_axis(char, CHART)
    sel = slice(None, None, 37)
    w, kp, kd = smp.omega[sel], smp.kp[sel], smp.kd[sel]
    chi = char(1j * w, kp, kd)
    A, B = char.parts(1j * w)
    # rounding scale: Kp and Kp_min enter separately (their difference cancels at small omega)
    scale = np.abs(A) + (np.abs(kp) + char.p_offset + np.abs(w * kd)) * np.abs(B)
    assert np.max(np.abs(chi) / scale) < 1e-12


def test_eigenvalue_on_the_boundary_sits_on_the_imaginary_axis() -> None:
    char = MODEL.characteristic(1.3)
    smp = sample_axis(char, CHART)
    inside = (smp.kp > 1e4) & (smp.kp < 5e4) & (smp.kd > 5e3) & (smp.kd < 9e4)
    for j in np.nonzero(inside)[0][:: max(1, inside.sum() // 5)]:
        eig = vehicle_eigenvalues(char, smp.kp[j], smp.kd[j])
        k = np.nanargmin(np.abs(eig - 1j * smp.omega[j]))
        assert abs(eig[k] - 1j * smp.omega[j]) < 1e-6 * smp.omega[j]


def test_labels_change_by_two_across_a_curve_and_by_one_across_kp_min() -> None:
    char = MODEL.characteristic(1.3)
    res = count_gain_plane(char, CHART)
    rows, kps = res.crossing_row, res.crossing_kp
    good = (kps > 1e3) & (kps < 5.9e4)
    row, kp = rows[good][0], kps[good][0]
    kd = CHART.kd[row]
    eps = 1e-3 * kp
    left, right = count_at(1.3, kp - eps, kd), count_at(1.3, kp + eps, kd)
    assert abs(left - right) == 2
    kd_mid = 5e4
    assert count_at(1.3, SUS.Kp_min * (1 - 1e-6), kd_mid) - count_at(1.3, SUS.Kp_min * (1 + 1e-6), kd_mid) in (1, -1)


def test_points_on_a_boundary_are_marginal() -> None:
    char = MODEL.characteristic(1.3)
    smp = sample_axis(char, CHART)
    j = int(np.argmin(np.abs(smp.kp - 3e4) + np.abs(smp.kd - 4e4) * 0.5 + (smp.kd < 0) * 1e9))
    on = GainPlane(np.array([smp.kp[j]]), np.array([smp.kd[j]]))
    assert count_gain_plane(char, on).n_unstable[0, 0] == -1
    at_min = GainPlane(np.array([SUS.Kp_min]), np.array([4e4]))
    assert count_gain_plane(char, at_min).n_unstable[0, 0] == -1


# --------------------------------------------------------------------------- published findings


def test_stable_at_rest_for_published_gains() -> None:
    assert count_at(0.0, 2e4, 4e4) == 0
    eig = vehicle_eigenvalues(MODEL.characteristic(0.0), 2e4, 4e4)
    assert np.all(np.isfinite(eig)) and np.all(eig.real < 0)
    assert np.sum(np.abs(eig.imag) > 1.0) == 2  # one real eigenvalue and one complex pair


def test_hopf_crossing_between_1_25_and_1_40_and_stability_regained() -> None:
    assert count_at(1.25, 2e4, 4e4) == 0
    assert count_at(1.40, 2e4, 4e4) == 2
    lo, hi = 1.25, 1.40
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if count_at(mid, 2e4, 4e4) == 0 else (lo, mid)
    # at the crossing speed the complex pair is on the imaginary axis
    eig = vehicle_eigenvalues(MODEL.characteristic(hi), 2e4, 4e4)
    pair = eig[np.abs(eig.imag) > 1.0]
    assert pair.size == 2 and np.max(np.abs(pair.real)) < 1e-3
    assert 60.0 < abs(pair[0].imag) < 90.0
    # stability regained at higher speed
    assert count_at(2.0, 2e4, 4e4) == 0


def test_kp_below_kp_min_is_unstable_at_every_speed() -> None:
    plane = GainPlane(np.linspace(0.0, SUS.Kp_min * 0.99, 7), np.linspace(0.0, 1e5, 21))
    for v in np.linspace(0.0, 2.0, 11):
        n = count_gain_plane(MODEL.characteristic(v), plane).n_unstable
        assert (n >= 1).all(), v


def test_real_eigenvalue_almost_unchanged_with_speed() -> None:
    reals = []
    for v in np.linspace(0.0, 2.0, 9):
        eig = vehicle_eigenvalues(MODEL.characteristic(v), 2e4, 4e4)
        reals.append(eig[np.abs(eig.imag) < 1e-9].real[0])
    reals = np.array(reals)
    assert np.ptp(reals) < 0.01 * abs(reals.mean())


def test_complex_pair_decays_faster_towards_c_cr_then_jumps_at_a_cut() -> None:
    """docs/model.md section 10: the pair's decay grows towards c_cr and its location jumps."""
    decay = []
    imag = []
    for v in (0.1, 0.3, 0.5, 0.6):
        eig = vehicle_eigenvalues(MODEL.characteristic(v), 2e4, 4e4)
        decay.append(-eig[2].real)
        imag.append(eig[2].imag)
    assert np.all(np.diff(decay) > 0)
    after = vehicle_eigenvalues(MODEL.characteristic(0.7), 2e4, 4e4)[2]
    assert abs(after.imag - imag[-1]) > 5.0  # a jump of the imaginary part, not a drift


# --------------------------------------------------------------------------- eigenvalues


def test_newton_rejects_zeros_of_another_sheet() -> None:
    """From the rigid seed at 0.63 c_cr the continuation converges beyond the cut, to a zero
    of the analytic continuation that is not a zero of chi on the physical sheet: rejected."""
    char = MODEL.characteristic(0.63)
    seed = np.array([-0.3 + 75.0j])
    s, ok = refine_roots(char, seed, 2e4, 4e4)
    assert not ok[0] and np.isnan(s[0])
    # while the physical zero near the branch point is accepted with a tiny residual
    s, ok = refine_roots(char, np.array([-5.0 + 66.0j]), 2e4, 4e4)
    assert ok[0]
    assert sheet_residual(char, s, 2e4, 4e4)[0] < 1e-12


def test_eigenvalues_are_zeros_and_agree_with_the_count() -> None:
    for v in (0.1, 0.7, 1.3, 1.9):
        char = MODEL.characteristic(v)
        count = count_gain_plane(char, SMALL)
        eig, agree = eigenvalues_gain_plane(char, SMALL, n_unstable=count.n_unstable, count=count)
        assert agree.all()
        fin = np.isfinite(eig)
        KP = np.broadcast_to(SMALL.kp[None, :, None], eig.shape)
        KD = np.broadcast_to(SMALL.kd[:, None, None], eig.shape)
        assert sheet_residual(char, eig[fin], KP[fin], KD[fin]).max() < 1e-9
        # conjugate pairs come together
        for row in eig.reshape(-1, eig.shape[-1])[::97]:
            r = row[np.isfinite(row)]
            assert np.allclose(by_imag(r), by_imag(np.conj(r)), rtol=1e-8, atol=1e-8)


def test_vehicle_eigenvalues_at_rest_close_to_rigid_cubic() -> None:
    """At rest the beam only softens the suspension a little (G0hat(0) M omega^2 ~ 0.1)."""
    eig = vehicle_eigenvalues(MODEL.characteristic(0.0), 2e4, 4e4)
    rigid = by_imag(np.roots(SUS.rigid_polynomial(2e4, 4e4)))
    assert np.allclose(by_imag(eig), rigid, rtol=0.15)


def test_lumped_guideway_eigenvalues_are_the_polynomial_roots() -> None:
    gw = LumpedGuideway(m_g=2000.0, k_g=5e7, c_g=2e4)
    char = Characteristic.magnet(SUS, gw, 0.0)
    plane = GainPlane(np.linspace(1e4, 5e4, 9), np.linspace(1e4, 9e4, 9))
    eig, _ = eigenvalues_gain_plane(char, plane)
    counts = count_gain_plane(char, plane).n_unstable
    for j in range(9):
        for i in range(9):
            s = eig[j, i][np.isfinite(eig[j, i])]
            assert s.size == 5
            chi = char(s, plane.kp[i], plane.kd[j])
            A, B = char.parts(s)
            assert np.max(np.abs(chi) / (np.abs(A) + np.abs(B) * 1e5)) < 1e-9
            assert counts[j, i] == np.sum(s.real > 0)


def test_magnet_suspension_characteristic_matches_model_md() -> None:
    """chi = M s^2 (s + a) + b (Kd s + Kp - Kp_min)(1 + M s^2 G0hat), written out by hand."""
    sus = MagnetSuspension(M=7650.0, C=0.05, R=5.0, gap=0.015)
    beam = MODEL.beam
    v = 1.1 * beam.critical_speed
    char = Characteristic.magnet(sus, beam, v)
    s = np.array([0.3 + 80j, -1.0 + 20j, 5.0 - 3.0j])
    G = beam.receptance(s, v)
    expected = sus.M * s**2 * (s + sus.a) + sus.b * (4e4 * s + 2e4 - sus.Kp_min) * (1 + sus.M * s**2 * G)
    assert np.allclose(char(s, 2e4, 4e4), expected, rtol=1e-13)
