"""The fast several-magnet gain plane (docs/model.md sections 7 and 14): the count from the
``N`` D-decomposition curves (`count_array_plane`) against the brute-force argument
principle at every point (`count_array`), its boundary rows against ``chi(i omega) = 0``,
and ``N = 1`` against the single-magnet engine."""

from __future__ import annotations

import numpy as np
import pytest

from hlstab.config.schema import Config
from hlstab.errors import ParameterError
from hlstab.linear.array_count import count_array, count_array_plane
from hlstab.linear.array_eigen import array_eigenvalues_plane, located_unstable
from hlstab.linear.counting import MARGINAL, GainPlane, count_gain_plane
from hlstab.linear.eigenvalues import eigenvalues_gain_plane
from hlstab.linear.magnets import Layout, array_eigenvalues, magnet_array
from hlstab.model.bridge import build_model
from hlstab.model.guideway import LumpedGuideway
from hlstab.model.magnets import ArrayCharacteristic, MagnetArray, SharedMass

MODEL = build_model(Config())
SUS = MODEL.suspension
M = SUS.M
C_CR = MODEL.beam.critical_speed
LUMPED = LumpedGuideway(m_g=2e4, k_g=4e8, c_g=3e5)


def beam_char(layout: Layout, v_ratio: float) -> ArrayCharacteristic:
    return magnet_array(MODEL, layout).characteristic(v_ratio * C_CR)


def lumped_char(body: str) -> ArrayCharacteristic:
    arr = MagnetArray(guideway=SharedMass(LUMPED), positions=(-3.0, 3.0), body=body, M=M,
                      C=SUS.C, R=SUS.R, gap=SUS.gap, J=M * 9.0 if body == "rigid" else None)
    return arr.characteristic(0.0)


def random_grid(seed: int, n: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Sorted random gains over the published chart (0-60 kV/m, 0-100 kV s/m)."""
    rng = np.random.default_rng(seed)
    return np.sort(rng.uniform(0.0, 6e4, n[0])), np.sort(rng.uniform(0.0, 1e5, n[1]))


def assert_same_counts(fast: np.ndarray, ref: np.ndarray) -> None:
    """Equal wherever the brute force is certain; the fast count marginal only where the
    brute force is too (or the point is within rounding of a curve: none on random gains)."""
    assert np.array_equal(fast[ref >= 0], ref[ref >= 0]), (fast, ref)
    assert np.all(ref[fast == MARGINAL] == MARGINAL)


CASES = [
    ("modules 5 m", 0.5), ("modules 5 m", 1.3), ("modules 25 m", 1.3),
    ("rigid 12 m", 0.5), ("rigid 12 m", 1.3), ("rigid off-centre", 1.3), ("rigid three", 0.8),
]
LAYOUTS = {
    "modules 5 m": Layout((-2.5, 2.5)), "modules 25 m": Layout((-12.5, 12.5)),
    "rigid 12 m": Layout((-6.0, 6.0), "rigid", M * 12.0),
    "rigid off-centre": Layout((-2.0, 6.0), "rigid", M * 10.0),
    "rigid three": Layout((-9.0, 0.0, 7.0), "rigid", M * 12.0),
}


@pytest.mark.parametrize(("name", "v_ratio"), CASES)
def test_plane_count_equals_the_brute_force_count_on_the_beam(name: str, v_ratio: float) -> None:
    ch = beam_char(LAYOUTS[name], v_ratio)
    kp, kd = random_grid(CASES.index((name, v_ratio)), (9, 8))
    fast = count_array_plane(ch, kp, kd)
    KP, KD = np.meshgrid(kp, kd)
    assert_same_counts(fast.n_unstable, count_array(ch, KP, KD).n_unstable)
    assert fast.n_unstable.shape == (kd.size, kp.size) and fast.n_unstable.dtype == np.int8


def test_two_curves_crossing_a_row_between_two_samples_are_refined_on_their_own_curves() -> None:
    """Two modules 12.5 m apart, 0.5 c_cr, 25 x 25 gains: both curves cross the row Kd =
    4.17 kV s/m between the same two samples, 45 V/m apart, about Kp = 7.5 kV/m. Refined
    along the plain interpolation of the samples both crossings landed on one curve (the
    point between them counted 0 instead of 2); refined about the mean root, the curve count
    alone (no point counted one by one) equals the argument principle on those rows."""
    ch = beam_char(Layout((-6.25, 6.25)), 0.5)
    kp, kd = np.linspace(0.0, 6e4, 25), np.linspace(0.0, 1e5, 25)
    fast = count_array_plane(ch, kp, kd)
    assert fast.fallback == 0
    KP, KD = np.meshgrid(kp, kd[:4])
    ref = count_array(ch, KP, KD).n_unstable
    assert ref[1, 3] == 2 and np.all(ref >= 0)
    assert np.array_equal(fast.n_unstable[:4], ref)


@pytest.mark.parametrize("body", ["modules", "rigid"])
def test_plane_count_equals_the_brute_force_count_on_a_lumped_guideway(body: str) -> None:
    """Modules on one lumped mass have a double curve at every frequency (the anti-phase
    mode), merged exactly."""
    ch = lumped_char(body)
    kp, kd = random_grid(7 if body == "rigid" else 8, (9, 8))
    fast = count_array_plane(ch, kp, kd)
    KP, KD = np.meshgrid(kp, kd)
    assert_same_counts(fast.n_unstable, count_array(ch, KP, KD).n_unstable)


def test_one_magnet_through_the_array_path_equals_the_single_magnet_engine() -> None:
    kp, kd = np.linspace(0.0, 6e4, 31), np.linspace(0.0, 1e5, 26)
    for v_ratio in (0.5, 1.3):
        fast = count_array_plane(beam_char(Layout((0.0,)), v_ratio), kp, kd).n_unstable
        ref = count_gain_plane(MODEL.characteristic(v_ratio), GainPlane(kp, kd)).n_unstable
        both = (fast >= 0) & (ref >= 0)
        assert both.mean() > 0.97 and np.array_equal(fast[both], ref[both])


@pytest.mark.parametrize(("name", "v_ratio"), [("modules 5 m", 0.5), ("rigid off-centre", 1.3)])
def test_boundary_rows_are_zeros_of_chi_on_the_axis(name: str, v_ratio: float) -> None:
    ch = beam_char(LAYOUTS[name], v_ratio)
    kp, kd = np.linspace(0.0, 6e4, 21), np.linspace(0.0, 1e5, 21)
    pc = count_array_plane(ch, kp, kd)
    b = pc.boundary
    assert b.ndim == 2 and b.shape[1] == 3
    assert pc.boundary_curve.shape == (b.shape[0],)
    assert np.array_equal(pc.boundary_curve < 0, np.isnan(b[:, 0]))
    assert set(np.unique(pc.boundary_curve[pc.boundary_curve >= 0])) == set(range(ch.n))
    rows = b[np.isfinite(b).all(axis=1)]
    inside = rows[(rows[:, 0] > 0) & (rows[:, 0] < 6e4) & (rows[:, 1] > 0) & (rows[:, 1] < 1e5)]
    assert inside.shape[0] > 50
    res = ch.relative_residual(1j * rows[:, 2], rows[:, 0], rows[:, 1])
    assert res.max() < 1e-10
    # the NaN rows split the pieces: the N curves are not joined
    assert np.isnan(b).any()


def test_a_grid_point_on_a_curve_is_marginal() -> None:
    ch = beam_char(LAYOUTS["modules 5 m"], 0.5)
    kp, kd = np.linspace(0.0, 6e4, 21), np.linspace(0.0, 1e5, 21)
    b = count_array_plane(ch, kp, kd).boundary
    rows = b[np.isfinite(b).all(axis=1)]
    p, d = rows[np.argmin(np.abs(rows[:, 0] - 3e4) + np.abs(rows[:, 1] - 5e4))][:2]
    # a grid of three rows through the curve point: the middle point sits on the curve
    kp3, kd3 = np.array([p - 3e3, p, p + 3e3]), np.array([d - 5e3, d, d + 5e3])
    got = count_array_plane(ch, kp3, kd3).n_unstable
    assert got[1, 1] == MARGINAL
    KP, KD = np.meshgrid(kp3, kd3)
    ref = count_array(ch, KP, KD).n_unstable
    ok = np.ones((3, 3), dtype=bool)
    ok[1, 1] = False
    assert np.array_equal(got[ok], ref[ok])


# --------------------------------------------------------------------------- eigenvalues


@pytest.mark.parametrize(("name", "v_ratio"), [("modules 5 m", 0.5), ("modules 25 m", 1.3),
                                               ("rigid 12 m", 1.3)])
def test_plane_eigenvalues_are_zeros_and_agree_with_the_count(name: str, v_ratio: float) -> None:
    ch = beam_char(LAYOUTS[name], v_ratio)
    kp, kd = np.linspace(0.0, 6e4, 13), np.linspace(0.0, 1e5, 11)
    count = count_array_plane(ch, kp, kd)
    eig = array_eigenvalues_plane(ch, kp, kd, None, count.n_unstable)
    assert eig.shape[:2] == (kd.size, kp.size)
    KP, KD = np.meshgrid(kp, kd)
    fin = np.isfinite(eig)
    gains = (np.broadcast_to(KP[..., None], eig.shape)[fin], np.broadcast_to(KD[..., None], eig.shape)[fin])
    assert ch.relative_residual(eig[fin], *gains).max() < 1e-9
    ok = count.n_unstable >= 0
    assert ok.mean() > 0.95
    np.testing.assert_array_equal(located_unstable(eig)[ok], count.n_unstable[ok])
    # the same zeros as the point search of `array_eigenvalues` (each of its roots found)
    for j, i in ((2, 3), (7, 9), (10, 12)):
        ref, _ = array_eigenvalues(ch, kp[i], kd[j], int(count.n_unstable[j, i]))
        got = eig[j, i][np.isfinite(eig[j, i])]
        for z in ref[ref.real > -0.5 * np.abs(ref)]:  # the vehicle modes near the axis
            assert np.min(np.abs(got - z)) <= 1e-9 * abs(z), (z, got)


def test_plane_eigenvalues_on_a_lumped_guideway_are_the_exact_roots() -> None:
    ch = lumped_char("modules")
    kp, kd = np.linspace(0.0, 6e4, 7), np.linspace(0.0, 1e5, 6)
    count = count_array_plane(ch, kp, kd)
    eig = array_eigenvalues_plane(ch, kp, kd, None, count.n_unstable)
    ok = count.n_unstable >= 0
    np.testing.assert_array_equal(located_unstable(eig)[ok], count.n_unstable[ok])
    KP, KD = np.meshgrid(kp, kd)
    fin = np.isfinite(eig)
    res = ch.relative_residual(eig[fin], np.broadcast_to(KP[..., None], eig.shape)[fin],
                               np.broadcast_to(KD[..., None], eig.shape)[fin])
    assert res.max() < 1e-9


def test_one_magnet_plane_eigenvalues_are_the_single_magnet_engines() -> None:
    """N = 1 through the array path: every zero the single magnet's plane search locates
    (vehicle modes and the sheet's further zeros) is located, to 1e-9."""
    kp, kd = np.linspace(0.0, 6e4, 9), np.linspace(0.0, 1e5, 7)
    plane = GainPlane(kp, kd)
    for v_ratio in (0.5, 1.3):
        ch = beam_char(Layout((0.0,)), v_ratio)
        count = count_array_plane(ch, kp, kd)
        eig = array_eigenvalues_plane(ch, kp, kd, None, count.n_unstable)
        single = MODEL.characteristic(v_ratio)
        ref_count = count_gain_plane(single, plane)
        ref, _ = eigenvalues_gain_plane(single, plane, n_unstable=ref_count.n_unstable, count=ref_count)
        np.testing.assert_array_equal(located_unstable(eig), located_unstable(ref))
        for j in range(kd.size):
            for i in range(kp.size):
                got = eig[j, i][np.isfinite(eig[j, i])]
                for z in ref[j, i][np.isfinite(ref[j, i])]:
                    assert np.min(np.abs(got - z)) <= 1e-9 * abs(z), (v_ratio, kp[i], kd[j], z, got)


def test_a_plane_of_unsorted_gains_is_refused() -> None:
    ch = beam_char(LAYOUTS["modules 5 m"], 0.5)
    with pytest.raises(ParameterError) as err:
        count_array_plane(ch, np.array([3e4, 1e4]), np.array([1e4, 2e4]))
    assert err.value.parameter == "kp"


def test_the_multiplicity_probe_agrees_with_the_winding_on_the_circle() -> None:
    """Two modules 5 m apart at 0.5 and 1.7 c_cr: every located zero in Re s > 0 of a
    coarse plane, its probe (rho chi'/chi at r + rho, one evaluation) against the winding
    number of chi on the circle of radius rho (20 samples), rho as the search takes it:
    every zero the probe skips (within PROBE_SIMPLE of 1) winds once, every double one (the
    coil zeros of two identical modules) is wound and its probe is 2; most simple ones are
    skipped."""
    from hlstab.linear._array_kernels import probes, windings
    from hlstab.linear.array_eigen import CIRCLE, PROBE_SIMPLE, kernel_pack

    kinds = set()
    for v_ratio in (0.5, 1.7):
        ch = beam_char(LAYOUTS["modules 5 m"], v_ratio)
        kp, kd = np.linspace(2e3, 6e4, 7), np.linspace(1e3, 1e5, 6)
        eig = array_eigenvalues_plane(ch, kp, kd)
        KP, KD = np.meshgrid(kp, kd)
        jj, ii, kk = np.nonzero(np.isfinite(eig) & (eig.real > 0))
        r = eig[jj, ii, kk]
        others = np.abs(eig[jj, ii] - r[:, None])
        others = np.where(np.isfinite(others) & (others > 0), others, np.inf).min(axis=1)
        radius = np.minimum(1e-6 * (np.abs(r) + 1.0), others / 3.0)
        gains = (np.ascontiguousarray(KP[jj, ii]), np.ascontiguousarray(KD[jj, ii]))
        pack = kernel_pack(ch)
        probe = probes(np.ascontiguousarray(r), radius, gains, pack)
        wind = windings(np.ascontiguousarray(r), radius, gains, pack, CIRCLE)
        skip = np.abs(probe - 1.0) < PROBE_SIMPLE
        assert np.all(wind >= 1) and np.all(wind[skip] == 1)
        assert np.allclose(probe[wind == 2], 2.0, atol=0.05)
        assert skip.sum() >= 0.8 * np.sum(wind == 1)
        kinds |= set(wind.tolist())
    assert kinds == {1, 2}
