"""The nonlinear model with several magnets (docs/model.md sections 8 and 14): the common-pole
fit of ``G(x_n - x_m, s)``, the two solvers, and their checks against independent references.

References: the exact cross receptance by residues (`hlstab.model.cross`) off the fit's own
grid; the modal form of the cross kernel in the time domain (`modal_cross_response`, no
receptance); the single-magnet solvers (a far-apart pair, coincident modules on a lumped
guideway); the two-module model for the rigid dumbbell; the reference solver (exact kernels,
one convolution per pair) against the fast one; the eigenvalues of the certified linear
analysis (`hlstab.linear.magnets.array_verdict`) against the Jacobian and the growth of a
small perturbation.
"""

from __future__ import annotations

import numpy as np
import pytest

from hlstab.linear.magnets import array_verdict
from hlstab.model.bridge import lumped_equivalent
from hlstab.model.cross import BeamCross, SharedMass, cross_receptance
from hlstab.model.guideway import Beam
from hlstab.model.magnets import MagnetArray
from hlstab.nonlinear.array_plant import ArrayInitialState, ArrayPlant
from hlstab.nonlinear.array_rational import FitRequest, array_guideway
from hlstab.nonlinear.kernel import cross_weights, modal_cross_response
from hlstab.nonlinear.plant import InitialState, Plant
from hlstab.nonlinear.rational import state_space_guideway, state_space_of_lumped
from hlstab.nonlinear.solvers.array_fast import ArraySystem, simulate_array_fast
from hlstab.nonlinear.solvers.array_reference import solve_array_reference
from hlstab.nonlinear.solvers.fast import FastOptions, simulate_fast
from hlstab.nonlinear.solvers.reference import ReferenceOptions

BEAM = Beam(EI=2.5e10, rho=1400.0, k_d=2.8e7, c_d=2.0e4)
M, C, R, GAP = 7650.0, 0.05, 5.0, 0.015
V05 = 0.5 * BEAM.critical_speed
BAND = FitRequest(3000.0, 1e-4)


def pair(positions: tuple[float, ...], body: str = "modules", J: float | None = None,
         guideway: object = None) -> MagnetArray:
    return MagnetArray(guideway=guideway or BeamCross(BEAM), positions=positions, body=body,
                       M=M, C=C, R=R, gap=GAP, J=J)


@pytest.fixture(scope="module")
def fit_pm6():
    """The common-pole fit of the pair at -6 and 6 m, 0.5 c_cr (shared by several tests)."""
    arr = pair((-6.0, 6.0))
    return arr, array_guideway(arr.guideway, arr.offsets, V05, BAND, BEAM)


@pytest.fixture(scope="module")
def fit_13():
    """The fit of modules 12.5 m apart at 1.3 c_cr (unstable at 20/20 kV)."""
    v = 1.3 * BEAM.critical_speed
    arr = pair((-6.25, 6.25))
    return v, arr, array_guideway(arr.guideway, arr.offsets, v, BAND, BEAM)


def test_matrix_fit_against_exact_cross_receptance(fit_pm6):
    """Off the fit's grids (random frequencies of the band), every entry within 2x the bound
    of |G0hat|; the offsets +-12 m differ (the moving frame is not reciprocal)."""
    arr, fit = fit_pm6
    assert fit.max_rel_error <= 1e-4
    assert set(fit.offsets) == {-12.0, 0.0, 12.0}
    w = np.random.default_rng(1).uniform(1.0, 3000.0, 400)
    exact = cross_receptance(BEAM, arr.offsets, 1j * w, V05)
    got = fit.model.receptance(1j * w)
    g0 = np.abs(cross_receptance(BEAM, np.array(0.0), 1j * w, V05))
    assert np.max(np.abs(got - exact) / g0[:, None, None]) < 2e-4
    assert np.max(np.abs(exact[:, 0, 1] - exact[:, 1, 0]) / g0) > 0.05
    # the static entries (the steady state) to the same bound
    G0 = cross_receptance(BEAM, arr.offsets, 0.0, V05).real
    assert np.max(np.abs(fit.model.static_receptance() - G0)) < 2e-4 * abs(G0[0, 0])


def test_matrix_fit_impulse_responses_against_modal_kernel(fit_pm6):
    """The fit's impulse responses against the modal form of G(x, t) (no receptance) at
    t = 5-300 ms: within 1e-4 of max |G0(t)| (measured 2e-6)."""
    arr, fit = fit_pm6
    t = np.array([0.005, 0.02, 0.05, 0.1, 0.3])
    got = fit.model.impulse_response(t)
    scale = np.abs(modal_cross_response(BEAM, V05, 0.0, np.linspace(0.002, 0.1, 50))).max()
    for n, m in ((0, 0), (0, 1), (1, 0)):
        ref = modal_cross_response(BEAM, V05, float(arr.offsets[n, m]), t)
        assert np.max(np.abs(got[:, n, m] - ref)) < 1e-4 * scale, (n, m)


def test_cross_weights_against_modal_kernel():
    """The reference solver's hat weights of G(12 m, t), G(-12 m, t) by FFT against the modal
    form integrated over the hat (Gauss-Legendre on each half), and x -> 0 against the
    closed-form start of the point kernel: within 1e-7 of max |W| (measured 1e-9, 1e-7)."""
    h = 2e-4
    ws = cross_weights(BEAM, V05, [0.0, 12.0, -12.0, 1e-9], h, 1200)
    assert np.abs(ws[3].W - ws[0].W).max() < 1e-6 * np.abs(ws[0].W).max()
    xg, wg = np.polynomial.legendre.leggauss(16)
    for k, x in ((1, 12.0), (2, -12.0)):
        for m in (40, 300, 1100):
            ref = 0.0
            for lo in (-1.0, 0.0):
                u = lo + 0.5 * (xg + 1.0)
                ref += np.sum(0.5 * wg * h * (1 - np.abs(u)) * modal_cross_response(BEAM, V05, x, m * h + h * u))
            assert abs(ws[k].W[m] - ref) < 1e-7 * np.abs(ws[k].W).max(), (x, m)


def test_fit_hat_weights_against_the_exact_pair_kernels(fit_pm6):
    """The fit's impulse responses against the reference solver's exact kernels, as hat
    weights (h = 2e-4 s, 0.24 s): beyond the first 5 ms within 1e-5 of max |W| (measured
    2.6e-6) and in sum within 1e-4 (measured 1.8e-5); the first lags carry frequencies
    beyond the fit band (their difference, up to 1e-3 of max |W|, is what the band leaves
    out: docs/magnets-simulation.md)."""
    from hlstab.nonlinear.kernel import state_space_weights
    from hlstab.nonlinear.rational import StateSpaceGuideway

    arr, fit = fit_pm6
    ws = cross_weights(BEAM, V05, [0.0, 12.0, -12.0], 2e-4, 1200)
    top = np.abs(ws[0].W).max()
    for k, (n, m) in enumerate(((0, 0), (1, 0), (0, 1))):
        assert arr.offsets[n, m] == (0.0, 12.0, -12.0)[k]
        entry = StateSpaceGuideway.from_poles(fit.model.poles, fit.model.residues[:, n, m])
        W = state_space_weights(entry, 2e-4, 1200).W
        diff = np.abs(W - ws[k].W[:1200])
        assert diff[25:].max() < 1e-5 * top, (n, m)
        assert diff.sum() < 1e-4 * np.abs(ws[0].W).sum(), (n, m)


def test_one_magnet_is_the_single_fit_bit_for_bit():
    """N = 1: the matrix guideway is the single magnet's fit itself."""
    arr = pair((0.0,))
    got = array_guideway(arr.guideway, arr.offsets, V05, FitRequest(3000.0, 1e-4), BEAM)
    ref = state_space_guideway(BEAM, V05, 3000.0, 1e-4)
    assert np.array_equal(got.model.A, ref.model.A)
    assert np.array_equal(got.model.B[:, 0], ref.model.B)
    assert np.array_equal(got.model.C[0], ref.model.C)
    assert got.max_rel_error == ref.max_rel_error


def test_jacobian_eigenvalues_are_the_linear_analysis(fit_pm6):
    """The fast model's Jacobian at the equilibrium against the certified eigenvalues of chi_N
    (rigid pair, 0.5 c_cr): the rightmost within 1e-4 (the fit's error; measured 1e-7)."""
    arr, fit = fit_pm6
    rigid = pair((-6.0, 6.0), "rigid", M * 36.0 / 3.0)
    plant = ArrayPlant.from_array(rigid, rigid.steady_state(V05), 40e3, 30e3)
    ev = np.linalg.eigvals(ArraySystem(plant, fit.model).linearisation())
    ver = array_verdict(rigid.characteristic(V05), 40e3, 30e3)
    ref = ver.eigenvalues[np.argmax(ver.eigenvalues.real)]
    assert np.min(np.abs(ev - ref)) < 1e-4 * abs(ref)
    assert ev.real.max() == pytest.approx(ref.real, abs=1e-4)


def test_rigid_dumbbell_equals_two_modules(fit_pm6):
    """J = M x^2: the body's inverse-mass matrix is the modules' (2/M) I, so the histories
    agree to the integrator's tolerance (measured 1e-12 m)."""
    arr, fit = fit_pm6
    dumb = pair((-6.0, 6.0), "rigid", M * 36.0)
    init = ArrayInitialState(gap_offsets=(1e-3, -4e-4))
    a = simulate_array_fast(ArrayPlant.from_array(arr, arr.steady_state(V05), 20e3, 40e3),
                            fit.model, init, 0.15, FastOptions())
    b = simulate_array_fast(ArrayPlant.from_array(dumb, dumb.steady_state(V05), 20e3, 40e3),
                            fit.model, init, 0.15, FastOptions())
    assert np.abs(a.gap - b.gap).max() < 1e-9
    assert np.abs(a.force - b.force).max() < 1e-5 * a.force.max()


def test_fast_and_reference_solvers_agree(fit_pm6):
    """Modules at -6 and 6 m from unequal gaps: the reference solver (exact cross kernels, one
    convolution per pair, h = 1e-4 s) against the fast one, within 1e-4 of the excursion
    (measured 6e-6 for modules, 3e-5 rigid at h = 1e-4)."""
    arr, fit = fit_pm6
    plant = ArrayPlant.from_array(arr, arr.steady_state(V05), 20e3, 40e3)
    init = ArrayInitialState(gap_offsets=(1e-3, -5e-4))
    fast = simulate_array_fast(plant, fit.model, init, 0.12, FastOptions())
    ref = solve_array_reference(plant, BEAM, init, 0.12, ReferenceOptions(time_step=1e-4))
    assert fast.gap.shape == ref.gap.shape == (121, 2)
    excursion = np.abs(fast.gap - GAP).max()
    assert np.abs(fast.gap - ref.gap).max() < 1e-4 * excursion
    assert np.abs(fast.w0 - ref.w0).max() < 1e-3 * np.abs(fast.w0 - fast.w0[0]).max()


def test_far_apart_modules_are_single_magnets_of_half_mass():
    """Two modules 2 km apart on a beam of ten times the damping (the bending waves between
    them attenuated below 1e-8 of G0hat over the band: with the published damping the fast
    waves still couple at 2 % of G0hat over 3 km and the fit is refused): each gap history
    is the single magnet of mass M/2 from the same offset (its own fit), within 1e-3 of the
    excursion."""
    beam = Beam(EI=BEAM.EI, rho=BEAM.rho, k_d=BEAM.k_d, c_d=10 * BEAM.c_d)
    v = 0.5 * beam.critical_speed
    arr = pair((0.0, 2000.0), guideway=BeamCross(beam))
    fit = array_guideway(arr.guideway, arr.offsets, v, BAND, beam)
    init = ArrayInitialState(gap_offsets=(1e-3, -6e-4))
    got = simulate_array_fast(ArrayPlant.from_array(arr, arr.steady_state(v), 20e3, 40e3),
                              fit.model, init, 0.12, FastOptions())
    single = Plant(M=M / 2, C=C, R=R, gap=GAP, g=9.81, Kp=20e3, Kd=40e3,
                   w0_ss=-M / 2 * 9.81 * float(beam.receptance(0.0, v).real), u_ss=0.0, v=v)
    ss = state_space_guideway(beam, v, 3000.0, 1e-4).model
    for k, off in enumerate((1e-3, -6e-4)):
        ref = simulate_fast(single, ss, InitialState(off), 0.12, FastOptions())
        assert np.abs(got.gap[:, k] - ref.gap).max() < 1e-3 * abs(off)


def test_coincident_modules_in_phase_on_the_beam():
    """Two modules at one point of the beam, started alike (the matrix fit of one offset,
    realised for two inputs): one magnet of mass M/2 on the beam of half EI, rho, k_d, c_d
    (receptance 2 G0hat, the same c_cr), within 1e-5 of the 1 mm excursion (the two fits of
    the same function; measured 3e-18 m: they find the same poles)."""
    arr = pair((0.0, 0.0))
    fit = array_guideway(arr.guideway, arr.offsets, V05, BAND, BEAM)
    half = Beam(EI=BEAM.EI / 2, rho=BEAM.rho / 2, k_d=BEAM.k_d / 2, c_d=BEAM.c_d / 2)
    plant = ArrayPlant.from_array(arr, arr.steady_state(V05), 20e3, 40e3)
    got = simulate_array_fast(plant, fit.model, InitialState(1e-3), 0.15, FastOptions())
    ss = state_space_guideway(half, V05, 3000.0, 1e-4).model
    single = Plant(M=M / 2, C=C, R=R, gap=GAP, g=9.81, Kp=20e3, Kd=40e3,
                   w0_ss=-M / 2 * 9.81 * float(half.receptance(0.0, V05).real), u_ss=0.0, v=V05)
    ref = simulate_fast(single, ss, InitialState(1e-3), 0.15, FastOptions())
    for k in (0, 1):
        assert np.abs(got.gap[:, k] - ref.gap).max() < 1e-8
        assert np.abs(got.w0[:, k] - ref.w0).max() < 1e-8


def test_coincident_modules_in_phase_on_a_lumped_guideway():
    """Two modules at one point on a lumped guideway, started alike: the single magnet of mass
    M/2 on the lumped guideway of half mass, stiffness and damping (G -> 2 G0hat), both exact
    state spaces: to the integrator's tolerance (measured 1e-12 m)."""
    lumped = lumped_equivalent(BEAM)
    arr = pair((0.0, 0.0), guideway=SharedMass(lumped))
    fit = array_guideway(arr.guideway, arr.offsets, 0.0, BAND, lumped)
    assert fit.exact
    plant = ArrayPlant.from_array(arr, arr.steady_state(0.0), 20e3, 40e3)
    got = simulate_array_fast(plant, fit.model, InitialState(1e-3), 0.2, FastOptions())
    half = type(lumped)(m_g=lumped.m_g / 2, k_g=lumped.k_g / 2, c_g=lumped.c_g / 2)
    g0 = 1.0 / half.k_g
    single = Plant(M=M / 2, C=C, R=R, gap=GAP, g=9.81, Kp=20e3, Kd=40e3,
                   w0_ss=-M / 2 * 9.81 * g0, u_ss=0.0)
    ref = simulate_fast(single, state_space_of_lumped(half), InitialState(1e-3), 0.2, FastOptions())
    assert np.abs(got.gap[:, 0] - ref.gap).max() < 1e-9
    assert np.abs(got.gap[:, 1] - ref.gap).max() < 1e-9
    assert np.abs(got.w0[:, 0] - ref.w0).max() < 1e-9


def test_growth_of_a_small_perturbation_is_the_rightmost_eigenvalue(fit_13):
    """1.3 c_cr, 20/20 kV, modules 12.5 m apart (two unstable eigenvalues, 1.951 +- 65.34i):
    the gap of a 1 um perturbation, fitted on 1.2-2.4 s by the three slowest modes (the
    unstable pair, the decaying pair near it, a real one), grows at the rightmost
    eigenvalue's rate within 1 % and its frequency within 0.1 % (measured 0.08 %, 0.001 %)."""
    from scipy.optimize import curve_fit

    v, arr, fit = fit_13
    ver = array_verdict(arr.characteristic(v), 20e3, 20e3)
    lead = ver.eigenvalues[np.argmax(ver.eigenvalues.real + 1e-9 * ver.eigenvalues.imag)]
    assert ver.n_unstable == 2
    tr = simulate_array_fast(ArrayPlant.from_array(arr, arr.steady_state(v), 20e3, 20e3),
                             fit.model, InitialState(1e-6), 2.4, FastOptions())
    sel = tr.time >= 1.2
    t, d = tr.time[sel] - 1.2, tr.gap[sel, 0] - GAP

    def model(t, *c):
        a1, s1, w1, p1, a2, s2, w2, p2, a3, s3 = c
        return (a1 * np.exp(s1 * t) * np.cos(w1 * t + p1) + a2 * np.exp(s2 * t) * np.cos(w2 * t + p2)
                + a3 * np.exp(s3 * t))

    amp = np.abs(d).max()
    best = None
    for p0 in np.linspace(0, 5, 6):  # starts: the growth and frequencies rounded, every phase
        try:
            popt, _ = curve_fit(model, t, d, p0=[amp / 10, 1.9, 65.3, p0, amp / 50, -0.8, 66.5, 0.0,
                                                 amp / 50, -0.8], maxfev=40000)
        except RuntimeError:
            continue
        r = np.abs(model(t, *popt) - d).max()
        if best is None or r < best[1]:
            best = (popt, r)
    assert best is not None and best[1] < 3e-3 * amp
    assert best[0][1] == pytest.approx(lead.real, rel=1e-2)
    assert abs(best[0][2]) == pytest.approx(abs(lead.imag), rel=1e-3)


def test_current_switching_per_magnet_in_both_solvers(fit_13):
    """1.3 c_cr, 20/20 kV, the rear magnet started 5 mm low and the front 5 mm high: the rear
    current reaches zero twice (free fall) within 0.5 s; the reference solver (h = 1e-4 s)
    finds the same intervals of the same magnet within two steps and the same gaps within
    1e-3 of the excursion."""
    v, arr, fit = fit_13
    plant = ArrayPlant.from_array(arr, arr.steady_state(v), 20e3, 20e3)
    init = ArrayInitialState(gap_offsets=(-5e-3, 5e-3))
    fast = simulate_array_fast(plant, fit.model, init, 0.5, FastOptions())
    ref = solve_array_reference(plant, BEAM, init, 0.5, ReferenceOptions(time_step=1e-4))
    assert list(fast.current_off_magnet) == list(ref.current_off_magnet) == [0, 0]
    assert np.abs(fast.current_off - ref.current_off).max() < 2e-4
    assert np.all(fast.force[(fast.time > 0.3475) & (fast.time < 0.349), 0] == 0.0)
    assert np.abs(fast.gap - ref.gap).max() < 1e-3 * np.abs(fast.gap - GAP).max()


def test_collision_names_the_magnet(fit_pm6):
    """Kp = 100 kV/m, Kd = 2 kV s/m, the front magnet (x = 6 m) started 5 mm low:
    it hits the rail first, in both solvers, at the same time within a step."""
    arr, fit = fit_pm6
    plant = ArrayPlant.from_array(arr, arr.steady_state(V05), 100e3, 2e3)
    init = ArrayInitialState(gap_offsets=(0.0, 5e-3))
    fast = simulate_array_fast(plant, fit.model, init, 0.3, FastOptions())
    assert fast.stop == "collision" and fast.stop_magnet == 1
    assert fast.stop_message().startswith("collision at magnet 2 (x = 6 m) at t = 0.1")
    assert fast.gap[-1, 1] == pytest.approx(0.0, abs=1e-12) and fast.gap[-1, 0] > 0.01
    ref = solve_array_reference(plant, BEAM, init, 0.3, ReferenceOptions())
    assert ref.stop == "collision" and ref.stop_magnet == 1
    assert ref.stop_time == pytest.approx(fast.stop_time, abs=1e-3)


def test_one_magnet_through_the_array_solvers_is_the_single_magnet():
    """The N-magnet equations with one magnet against the single-magnet solvers (lumped
    guideway, exact state space): the same arithmetic but for summation order, so both to
    rounding (measured 2e-15 m and 2e-16 m)."""
    from hlstab.nonlinear.array_rational import StateSpaceArray
    from hlstab.nonlinear.kernel import kernel_weights
    from hlstab.nonlinear.solvers.array_reference import PairWeights, simulate_array_reference
    from hlstab.nonlinear.solvers.reference import simulate_reference

    lumped = lumped_equivalent(BEAM)
    arr = pair((0.0,), guideway=SharedMass(lumped))
    plant = ArrayPlant.from_array(arr, arr.steady_state(0.0), 20e3, 40e3)
    ss = state_space_of_lumped(lumped)
    single = Plant(M=M, C=C, R=R, gap=GAP, g=9.81, Kp=20e3, Kd=40e3,
                   w0_ss=-M * 9.81 / lumped.k_g, u_ss=0.0)
    init = InitialState(2e-3, 0.01)
    one = StateSpaceArray(A=ss.A, B=ss.B[:, None], C=ss.C[None, :], poles=ss.poles,
                          residues=ss.residues[:, None, None])
    got = simulate_array_fast(plant, one, init, 0.3, FastOptions())
    ref = simulate_fast(single, ss, init, 0.3, FastOptions())
    assert np.abs(got.gap[:, 0] - ref.gap).max() < 1e-12
    assert np.abs(got.w0[:, 0] - ref.w0).max() < 1e-12
    w = kernel_weights(lumped, 0.0, 2e-4, 1600)
    got_r = simulate_array_reference(plant, PairWeights([[w]]), init, 0.3)
    ref_r = simulate_reference(single, w, init, 0.3)
    assert np.abs(got_r.gap[:, 0] - ref_r.gap).max() < 1e-13
    assert np.abs(got_r.current[:, 0] - ref_r.current).max() < 1e-9
