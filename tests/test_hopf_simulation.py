"""Hopf criticality against the nonlinear simulation (the fast solver's ODE, fitted beam).

The runs integrate the fast solver's right-hand side (`FastSystem`, current
on: the clamp plays no part for small cycles, and the tests check that the current
stays positive) from the crossing eigenvector, so that the Hopf mode is excited
alone at a chosen gap amplitude.

* Super-critical (0.5 c_cr, Kp = 20 kV/m, the rising boundary at Kd ~ 15.02 kV s/m):
  0.25 and 1 kV s/m into the unstable side the settled amplitudes scale as the square
  root of the distance, and the nearer one matches ``sqrt(-mu/ell)`` within 15 %.
  The settled amplitude is the Aitken extrapolation of the envelope at three equally
  spaced times (the approach to a cycle is exponential at rate ``2 mu``).
* Sub-critical (1.3 c_cr, Kp = 20 kV/m, the almost horizontal line at 36.41 kV s/m):
  0.2 kV s/m into the unstable side no small cycle settles; the growth rate of the
  envelope starts at ``mu`` and rises with the amplitude (``mu + ell A^2``).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hlstab.config.schema import Config
from hlstab.linear.hopf import SUB, SUPER, HopfPoints, MagnetOnGuideway, hopf_on_line
from hlstab.model.bridge import build_model
from hlstab.nonlinear.plant import Plant
from hlstab.nonlinear.rational import state_space_guideway
from hlstab.nonlinear.solvers.fast import FastSystem

MODEL = build_model(Config())


def _point(v_ratio: float, kd_near: float) -> HopfPoints:
    pts = hopf_on_line(MagnetOnGuideway.from_model(MODEL, v_ratio), kp=20e3)
    return pts.take([int(np.argmin(np.abs(pts.kd - kd_near)))])


def _run(v_ratio: float, kd: float, amplitude: float, omega: float,
         duration: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Time, gap deviation and least ``q = I/Delta`` of ``MODEL`` at ``Kp = 20 kV/m``, from
    the Hopf eigenvector at ``amplitude``."""
    model = MODEL
    fit = state_space_guideway(model.guideway, model.speed(v_ratio), omega_max=1000.0)
    system = FastSystem(Plant.from_model(model, 20e3, kd, v_ratio), fit.model)
    ev, V = np.linalg.eig(system.linearisation())
    vec = V[:, int(np.argmin(np.abs(ev - 1j * omega)))]
    gap = fit.model.C @ vec[: system.n] - vec[system.iz]
    y0 = np.real(vec * amplitude / gap)
    t = np.linspace(0.0, duration, int(duration * 40 * omega / (2 * np.pi)) + 1)
    sol = solve_ivp(system.rhs, (0.0, duration), y0, method="LSODA", jac=system.jac, args=(True,),
                    t_eval=t, rtol=1e-8, atol=1e-11)
    assert sol.status == 0
    g = fit.model.C @ sol.y[: system.n] - sol.y[system.iz]
    return sol.t, g, float((system.plant.b + sol.y[system.iq]).min())


def _envelope(t: np.ndarray, g: np.ndarray, omega: float, at: float) -> float:
    """Half peak-to-peak of the gap over the two periods before ``at``."""
    sel = (t > at - 4 * np.pi / omega) & (t <= at)
    return float((g[sel].max() - g[sel].min()) / 2)


@pytest.mark.slow
def test_super_critical_cycle_grows_as_the_square_root() -> None:
    pt = _point(0.5, 15e3)
    assert pt.criticality[0] == SUPER
    w = float(pt.omega[0])
    settled, predicted = [], []
    for dkd, duration in ((-1e3, 60.0), (-0.25e3, 90.0)):
        a_pred = float(pt.amplitude(dkd=dkd)[0])
        t, g, qmin = _run(0.5, float(pt.kd[0]) + dkd, 0.6 * a_pred, w, duration)
        assert qmin > 0.5 * MODEL.suspension.b  # the current stays far from zero
        a1, a2, a3 = (_envelope(t, g, w, duration * f) for f in (1 / 3, 2 / 3, 1.0))
        assert a1 < a2 < a3  # still approaching from below: a cycle above the start
        settled.append((a1 * a3 - a2 * a2) / (a1 + a3 - 2 * a2))
        predicted.append(a_pred)
    exponent = np.log(settled[0] / settled[1]) / np.log(4.0)
    assert 0.4 < exponent < 0.6, exponent
    assert abs(settled[1] / predicted[1] - 1) < 0.15, (settled, predicted)


@pytest.mark.slow
def test_sub_critical_no_small_cycle_and_growth_rises_with_amplitude() -> None:
    pt = _point(1.3, 36.41e3)
    assert pt.criticality[0] == SUB
    w = float(pt.omega[0])
    dkd = -0.2e3
    mu = float(pt.dmu_dkd[0]) * dkd
    t, g, qmin = _run(1.3, float(pt.kd[0]) + dkd, 2e-4, w, 26.0)
    assert qmin > 0.2 * MODEL.suspension.b  # still the smooth model: the current stays on
    times = np.arange(2.0, 26.5, 2.0)
    env = np.array([_envelope(t, g, w, x) for x in times])
    rate = np.diff(np.log(env)) / np.diff(times)
    assert np.all(np.diff(env) > 0), "the oscillation keeps growing: no small cycle"
    assert env[-1] > 5 * env[0]
    amp_mid = np.sqrt(env[1:] * env[:-1])
    # the rate starts at the linear mu and rises with the amplitude as mu + ell A^2
    assert abs(rate[0] / mu - 1) < 0.25, (rate[0], mu)
    assert rate[-1] > 2.5 * rate[0]
    assert np.all(np.diff(rate) > -0.1 * abs(mu))
    predicted = mu + float(pt.ell[0]) * amp_mid**2
    np.testing.assert_allclose(rate, predicted, rtol=0.15)


@pytest.mark.parametrize("v_ratio", [0.5])
def test_fast_solver_linearisation_matches_the_crossing(v_ratio: float) -> None:
    """The simulated system's Jacobian has the Hopf pair on the axis at the boundary."""
    pt = _point(v_ratio, 15e3)
    fit = state_space_guideway(MODEL.guideway, MODEL.speed(v_ratio), omega_max=1000.0)
    system = FastSystem(Plant.from_model(MODEL, 20e3, float(pt.kd[0]), v_ratio), fit.model)
    ev = np.linalg.eigvals(system.linearisation())
    k = int(np.argmin(np.abs(ev - 1j * pt.omega[0])))
    assert abs(ev[k].real) < 1e-3 * abs(pt.dmu_dkd[0]) * 1e3  # within 1e-3 kV s/m of the axis
