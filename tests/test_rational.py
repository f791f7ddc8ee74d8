"""The stable real rational fit of G0hat (the fast solver's state-space guideway).

Checked against the residue receptance at frequencies the fit never saw, the
modal-form kernel in the time domain, and closed forms for the lumped model.
"""

from __future__ import annotations

import numpy as np
import pytest

from hlstab.errors import UserError
from hlstab.model.guideway import Beam, LumpedGuideway, RigidGuideway
from hlstab.nonlinear import kernel as K
from hlstab.nonlinear.rational import (
    FitError,
    FitSettings,
    StateSpaceGuideway,
    feature_frequency,
    fit_receptance,
    state_space_guideway,
    state_space_of_lumped,
)

BEAM = Beam(EI=2.5e10, rho=1400.0, k_d=2.8e7, c_d=2.0e4)
C_CR = BEAM.critical_speed
TOL = 1e-4


@pytest.fixture(scope="module", params=[0.0, 0.5, 1.3, 2.0])
def fitted(request):
    v = request.param * C_CR
    band = 10 * feature_frequency(BEAM, v)
    return v, band, fit_receptance(BEAM, v, band, TOL)


def test_fit_error_is_bounded_on_unseen_frequencies(fitted) -> None:
    """|G_fit - G0hat| / |G0hat| < 1e-4 over 0..band, also at random frequencies and at 0."""
    v, band, fit = fitted
    assert fit.max_rel_error <= TOL
    assert fit.omega_max == band and fit.n_validation > 40000
    rng = np.random.default_rng(7)
    w = np.concatenate([[0.0], rng.uniform(0, band, 4000), rng.uniform(0, 3 * feature_frequency(BEAM, v), 4000)])
    G = BEAM.receptance(1j * w, v)
    err = np.abs(fit.model.receptance(1j * w) - G) / np.abs(G)
    assert err.max() <= TOL
    # the reported figure is the real maximum, not an underestimate by orders of magnitude
    assert err.max() > 0.1 * fit.max_rel_error


def test_fit_is_stable_real_and_strictly_proper(fitted) -> None:
    _, band, fit = fitted
    m = fit.model
    assert np.all(m.poles.real < 0)
    # conjugate-closed pole-residue set: G(conj s) = conj G(s); real on the real axis
    s = np.array([0.3 + 20j, 5 - 400j, 1e3 + 1e3j])
    assert np.allclose(m.receptance(np.conj(s)), np.conj(m.receptance(s)), rtol=1e-12)
    assert abs(m.receptance(2.0).imag) < 1e-12 * abs(m.receptance(2.0))
    # the real realisation has the same transfer function
    for si in s:
        direct = m.C @ np.linalg.solve(si * np.eye(m.n_states) - m.A, m.B)
        assert direct == pytest.approx(complex(m.receptance(si)), rel=1e-10)
    # relative degree 2: C B = sum of residues = 0, so G_fit ~ s^-2 and G_fit(t=0) = 0
    assert abs(m.direct_derivative) < 1e-12 * np.abs(m.residues).sum()
    assert abs(m.impulse_response(0.0)) < 1e-12 * np.abs(m.residues).sum()
    big = 1e7
    assert abs(m.receptance(1j * big)) * big**2 == pytest.approx(
        abs(m.receptance(2j * big)) * (2 * big) ** 2, rel=1e-3)


def test_fit_static_receptance_and_time_domain(fitted) -> None:
    """G_fit(0) = G0hat(0); the fitted impulse response follows the modal kernel after 2 ms."""
    v, _, fit = fitted
    m = fit.model
    assert m.static_receptance() == pytest.approx(float(BEAM.receptance(0.0, v).real), rel=TOL)
    t = np.linspace(2e-3, 1.0, 200)
    g = K.modal_impulse_response(BEAM, v, t)
    assert np.abs(m.impulse_response(t) - g).max() < 1e-4 * np.abs(g).max()


def test_impossible_tolerance_raises_one_line_fit_error() -> None:
    v = 1.3 * C_CR
    with pytest.raises(FitError) as exc:
        fit_receptance(BEAM, v, 2000.0, tolerance=1e-12, settings=FitSettings(max_pairs=8))
    assert isinstance(exc.value, UserError) and isinstance(exc.value, ValueError)
    assert exc.value.parameter == "fit_tolerance"
    msg = str(exc.value)
    assert "\n" not in msg and "fit_tolerance" in msg and "exceeds" in msg
    assert "[simulation]" not in msg  # the library names the parameter; the config bridge the section


def test_lumped_and_rigid_state_spaces_are_exact() -> None:
    g = LumpedGuideway(m_g=2000.0, k_g=5e7, c_g=2e4)
    ss = state_space_of_lumped(g)
    s = np.array([0.0, 1 + 10j, 3 - 200j, 1e4j])
    assert np.allclose(ss.receptance(s), g.receptance(s), rtol=1e-13, atol=0)
    assert ss.n_states == 2 and abs(ss.direct_derivative) < 1e-16
    fit = state_space_guideway(g, 0.0, 1000.0)
    assert fit.exact and fit.max_rel_error == 0.0
    rigid = state_space_guideway(RigidGuideway(), 0.0, 1000.0)
    assert rigid.model.n_states == 0 and not np.any(rigid.model.receptance(s))
    over = LumpedGuideway(m_g=1.0, k_g=1.0, c_g=10.0)  # overdamped: two real poles
    so = state_space_of_lumped(over)
    assert np.all(so.poles.imag == 0)
    assert np.allclose(so.receptance(s), over.receptance(s), rtol=1e-12)


def test_realisation_from_poles_requires_pairs() -> None:
    with pytest.raises(ValueError, match="conjugate pairs"):
        StateSpaceGuideway.from_poles(np.array([-1 + 2j]), np.array([1.0 + 0j]))
    ok = StateSpaceGuideway.from_poles(np.array([-1 + 2j, -1 - 2j, -3.0]),
                                       np.array([0.5 - 1j, 0.5 + 1j, -1.0]))
    s = 0.7 + 1.1j
    expect = (0.5 - 1j) / (s + 1 - 2j) + (0.5 + 1j) / (s + 1 + 2j) - 1.0 / (s + 3)
    assert complex(ok.receptance(s)) == pytest.approx(expect, rel=1e-14)
    assert ok.C @ np.linalg.solve(s * np.eye(3) - ok.A, ok.B) == pytest.approx(expect, rel=1e-13)
