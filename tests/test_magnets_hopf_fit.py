"""Hopf criticality of two modules on the beam (docs/model.md sections 11 and 14) against
Kuznetsov's ODE formula on the state-space guideway of the several-magnet simulation (the
common-pole fit of ``G(x_n - x_m, s)``, `hlstab.nonlinear.array_rational`).

The section-11 recipe with matrix null vectors on the fit's own transfer matrix is exact for
that ODE (agreement to rounding); the exact beam agrees with its fit to the fit's accuracy.
The ODE is written here: guideway states ``x' = A x - B (F - F_ss)``, ``w = w_ss + C x`` (so
that ``w - w_ss = -G F_tr``, docs/model.md section 14), modules ``(M/N) u_n'' = F_n - M g / N``,
``Delta_n = w_n - u_n``, the coil and PD law of section 2 per magnet.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from test_magnets_hopf import _model, _rel, kuznetsov_ell

from hlstab.linear.array_hopf import array_hopf_on_line, array_hopf_points
from hlstab.linear.hopf import SUB, SUPER
from hlstab.linear.magnets import Layout, boundary_curves, magnet_array
from hlstab.model.magnets import MagnetArray
from hlstab.nonlinear.array_rational import FitRequest, StateSpaceArray, array_guideway


@dataclass(frozen=True)
class FitCross:
    """The fitted transfer matrix ``G(s) = sum_j R_j / (s - p_j)`` as a guideway of the
    several-magnet model (`hlstab.model.cross.CrossReceptance`), with ``dG/ds``."""

    fit: StateSpaceArray
    has_cuts: bool = False
    poles_stable: bool = True
    rational: None = None

    def matrix(self, offsets: np.ndarray, s: Any, v: float) -> np.ndarray:
        return self.fit.receptance(s)

    def matrix_and_derivative(self, offsets: np.ndarray, s: Any, v: float,
                              continuation: Any = None) -> tuple[np.ndarray, np.ndarray]:
        s = np.asarray(s, dtype=np.complex128)
        d = 1.0 / (s[..., None] - self.fit.poles)
        G = np.einsum("...j,jnm->...nm", d, self.fit.residues)
        dG = -np.einsum("...j,jnm->...nm", d * d, self.fit.residues)
        return G, dG

    def start(self, s: Any, v: float) -> None:
        return None

    def follow(self, state: Any, s: Any, v: float) -> None:
        return None


def fitted_field(array: MagnetArray, fit: StateSpaceArray, Kp: float, Kd: float,
                 ) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray]:
    """``(f, x0, gaps, scale)`` of the ODE of the module docstring."""
    n, st = array.n, array.steady_state(0.0)
    C, R, gap, g, M = array.C, array.R, array.gap, array.g, array.M
    ng = fit.n_states

    def f(y: np.ndarray) -> np.ndarray:
        x, u, ud, q = y[:ng], y[ng:ng + n], y[ng + n:ng + 2 * n], y[ng + 2 * n:]
        F = C * q * q
        w, wd = st.w + fit.C @ x, fit.C @ (fit.A @ x - fit.B @ (F - st.forces))
        delta, rate = w - u, wd - ud
        U = Kp * (delta - gap) + Kd * rate + R * st.currents
        return np.concatenate([fit.A @ x - fit.B @ (F - st.forces), ud, (F - M * g / n) * n / M,
                               (U - R * q * delta) / (2.0 * C)])

    x0 = np.concatenate([np.zeros(ng), st.u, np.zeros(n), st.b])
    assert np.allclose(f(x0), 0.0, atol=1e-9 * M * g)
    gaps = np.zeros((n, x0.size))
    gaps[:, :ng] = fit.C
    gaps[:, ng:ng + n] = -np.eye(n)
    scale = np.concatenate([np.full(ng + 2 * n, 1e-3), np.ones(n)])
    return f, x0, gaps, scale


def _fitted(v_ratio: float, layout: Layout) -> tuple[MagnetArray, StateSpaceArray]:
    """``layout`` on the common-pole fit of the beam at ``v_ratio`` (band 500 rad/s)."""
    model = _model("beam")
    v = model.speed(v_ratio)
    exact = magnet_array(model, layout)
    fit = array_guideway(exact.guideway, exact.offsets, v,
                         FitRequest(omega_max=500.0, tolerance=1e-4), model.guideway)
    return MagnetArray(guideway=FitCross(fit.model), positions=exact.positions, body=exact.body,
                       M=exact.M, C=exact.C, R=exact.R, gap=exact.gap, g=exact.g,
                       J=exact.J), fit.model


@pytest.mark.parametrize("v_ratio", [0.5, 1.3])
def test_two_modules_on_the_fitted_beam_against_kuznetsov(v_ratio: float) -> None:
    model = _model("beam")
    v = model.speed(v_ratio)
    exact = magnet_array(model, Layout((-6.25, 6.25)))
    fitted, ss = _fitted(v_ratio, Layout((-6.25, 6.25)))  # carries its speed: v = 0 below
    omega = np.array([30.0, 60.0])  # 2 omega inside the fitted band
    kp, kd = boundary_curves(fitted.characteristic(0.0), omega)
    w = np.repeat(omega, 2)
    got = array_hopf_points(fitted.characteristic(0.0), kp.ravel(), kd.ravel(), w)
    kp_b, kd_b = boundary_curves(exact.characteristic(v), omega)
    beam = array_hopf_points(exact.characteristic(v), kp_b.ravel(), kd_b.ravel(), w)
    for k in range(w.size):  # the exact beam's point of the same curve: the fit's accuracy
        off = np.where(beam.points.omega == w[k], np.abs(beam.points.kp - got.points.kp[k]), np.inf)
        j = int(np.argmin(off))
        assert _rel(beam.points.kp[j], got.points.kp[k]) < 1e-4  # measured <= 1e-5
        assert _rel(beam.points.ell[j], got.points.ell[k]) < 1e-3  # measured <= 3e-5
    checked = 0
    for k in range(got.points.kp.size):
        if got.points.criticality[k] == 0:
            continue
        f, x0, gaps, scale = fitted_field(fitted, ss, got.points.kp[k], got.points.kd[k])

        def largest_gap(z: np.ndarray, gaps: np.ndarray = gaps) -> complex:
            d = gaps @ z
            return complex(d[int(np.argmax(np.abs(d)))])

        ell, w = kuznetsov_ell(f, x0, scale, largest_gap, got.points.omega[k])
        assert _rel(got.points.ell[k], ell) < 1e-6, (k, got.points.ell[k], ell)
        checked += 1
    assert checked >= 3


@pytest.mark.parametrize(("v_ratio", "layout", "amplitude", "kind"), [
    (1.3, Layout((-6.25, 6.25)), 5e-4, SUB),                   # two modules 12.5 m apart
    (0.5, Layout((-6.0, 6.0), "rigid", 7650.0 * 12.0), 1e-3, SUPER),  # the 12 m rigid pair
])
def test_the_simulation_at_a_hopf_point(v_ratio: float, layout: Layout, amplitude: float,
                                        kind: int) -> None:
    """The several-magnet fast solver's ODE (`hlstab.nonlinear.solvers.array_fast`), at a
    Hopf point of its own fitted guideway on Kp = 20 kV/m (``mu = 0``; no other unstable
    mode, none lightly damped nearby), from the crossing eigenvector with the largest gap at
    ``amplitude``: after the second-order transient (1 s) the envelope of the largest gap
    changes at the rate ``ell A^2`` over the next 3 s (measured within 5 %; asserted 20 %),
    growing where sub-critical, decaying where super-critical.  (At 0.5 c_cr two modules'
    crossings have a second, weakly damped pair 1 rad/s away: it beats with the Hopf mode
    for seconds, so the pair of modules is checked above 1.3 c_cr only.)"""
    from scipy.integrate import solve_ivp

    from hlstab.linear.array_hopf import array_other_unstable
    from hlstab.nonlinear.array_plant import ArrayPlant
    from hlstab.nonlinear.solvers.array_fast import ArraySystem

    fitted, ss = _fitted(v_ratio, layout)
    char = fitted.characteristic(0.0)
    line = array_hopf_on_line(char, kp=20e3)
    others = array_other_unstable(char, line.points, "kd")
    k = int(np.nonzero((others == 0) & (line.points.criticality == kind))[0][0])
    kd, w, ell = (float(x[k]) for x in (line.points.kd, line.points.omega, line.points.ell))
    plant = ArrayPlant.from_array(fitted, fitted.steady_state(0.0), 20e3, kd)
    system = ArraySystem(plant, ss)
    ev, V = np.linalg.eig(system.linearisation())
    i = int(np.argmin(np.abs(ev - 1j * w)))
    assert abs(ev[i].real) < 1e-9 * w
    vec = V[:, i]
    gap = (system.gaps(vec.real) - plant.gap) + 1j * (system.gaps(vec.imag) - plant.gap)
    j = int(np.argmax(np.abs(gap)))
    np.testing.assert_allclose(np.abs(gap / gap[j]), np.abs(line.shape[k]), rtol=1e-6)
    on = np.ones(2, dtype=bool)
    t = np.linspace(0.0, 4.0, int(4.0 * 40 * w / (2 * np.pi)) + 1)
    sol = solve_ivp(system.rhs, (0.0, 4.0), np.real(vec * amplitude / gap[j]), method="LSODA",
                    jac=system.jac, args=(on,), t_eval=t, rtol=1e-9, atol=1e-12)
    assert sol.status == 0
    g = np.array([system.gaps(y) for y in sol.y.T])[:, j] - plant.gap

    def envelope(at: float) -> float:
        return float(np.ptp(g[(sol.t > at - 4 * np.pi / w) & (sol.t <= at)]) / 2)

    a1, a4 = envelope(1.0), envelope(4.0)
    rate = np.log(a4 / a1) / 3.0
    predicted = ell * a1 * a4
    assert np.sign(rate) == np.sign(ell) == kind
    assert abs(rate / predicted - 1) < 0.2, (rate, predicted)
