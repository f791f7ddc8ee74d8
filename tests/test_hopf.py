"""Hopf criticality (docs/model.md section 11) against the textbook first Lyapunov coefficient.

The independent check is Kuznetsov's n-dimensional formula (Elements of Applied
Bifurcation Theory, section 3.5),

    l1 = Re <p, C(q,q,qbar) - 2 B(q, A^-1 B(q,qbar)) + B(qbar, (2 i w - A)^-1 B(q,q))> / (2 w),

with ``A q = i w q``, ``A^T p = -i w p``, ``<p, q> = conj(p) . q = 1``, applied to
state-space forms of the models written here by hand (rigid: ``(u, du/dt, q)``;
lumped: ``(u, du/dt, w0, dw0/dt, q)``) or to the project's fast-solver ODE with the
fitted beam.  Its multilinear forms come from finite differences of the vector
field (polarization; exact for the quadratic fields here, and ``C = 0`` is checked
by a third difference).  Normalisation: with ``x = z q + c.c.``,
``dz/dt = i w z + w l1 |z|^2 z``; the gap is ``2 Re(z q_gap e^{i w t})``, so the gap
amplitude ``A = 2 |z| |q_gap|`` obeys ``dA/dt = mu A + w l1 A^3 / (4 |q_gap|^2)``:
``ell = w l1 / (4 |q_gap|^2)``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from hlstab.config.schema import Config
from hlstab.linear.hopf import (
    SUB,
    SUPER,
    UNDETERMINED,
    ZERO_HOPF_TOL,
    MagnetOnGuideway,
    NotApplicableError,
    bautin_points,
    criticality,
    hopf_on_curve,
    hopf_on_line,
    require_magnet,
    speed_crossings,
)
from hlstab.model.bridge import build_model
from hlstab.model.characteristic import Characteristic
from hlstab.model.guideway import LumpedGuideway, RigidGuideway
from hlstab.model.suspension import MagnetSuspension
from hlstab.nonlinear.plant import Plant
from hlstab.nonlinear.rational import state_space_guideway
from hlstab.nonlinear.solvers.fast import FastSystem

Field = Callable[[np.ndarray], np.ndarray]
SUS = MagnetSuspension(M=7650.0, C=0.05, R=5.0, gap=0.015)
RIGID = MagnetOnGuideway(SUS, RigidGuideway())


# --------------------------------------------------------------------------- Kuznetsov


def _bilinear(f: Field, x0: np.ndarray) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Complex-bilinear ``B`` of ``f`` at ``x0`` by polarization of second differences."""

    def b_real(u: np.ndarray, w: np.ndarray) -> np.ndarray:
        return (f(x0 + u + w) + f(x0 - u - w) - f(x0 + u - w) - f(x0 - u + w)) / 4.0

    def b(u: np.ndarray, w: np.ndarray) -> np.ndarray:
        re = b_real(u.real, w.real) - b_real(u.imag, w.imag)
        im = b_real(u.real, w.imag) + b_real(u.imag, w.real)
        return re + 1j * im

    return b


KUZNETSOV_GAP = 1e-3  # m: the gap of the scaled eigenvector in kuznetsov_ell


def kuznetsov_ell(f: Field, x0: np.ndarray, scale: np.ndarray, gap: Callable[[np.ndarray], complex],
                  omega: float) -> tuple[float, float]:
    """``(ell, w)`` from Kuznetsov's l1 of ``dx/dt = f(x)`` at the Hopf equilibrium ``x0``.

    ``scale``: state scales for the Jacobian differences; ``gap(x)``: the gap of a state
    perturbation; the eigenvector is scaled to a gap of ``KUZNETSOV_GAP`` (m) so that the
    finite differences work on physical perturbation sizes.
    """
    size = KUZNETSOV_GAP
    n = x0.size
    A = np.empty((n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = scale[k]
        A[:, k] = (f(x0 + e) - f(x0 - e)) / (2.0 * scale[k])
    ev, V = np.linalg.eig(A)
    k = int(np.argmin(np.abs(ev - 1j * omega)))
    w = ev[k].imag
    assert abs(ev[k].real) < 1e-8 * w, "not a Hopf point of the ODE"
    q = V[:, k] / gap(V[:, k]) * size
    evl, W = np.linalg.eig(A.T)
    p = W[:, int(np.argmin(np.abs(evl + 1j * w)))]
    p = p / np.conj(np.vdot(p, q))
    B = _bilinear(f, x0)
    # the fields are quadratic: the third difference (C) vanishes
    u = np.real(q)
    third = (f(x0 + 2 * u) - 2 * f(x0 + u) + 2 * f(x0 - u) - f(x0 - 2 * u)) / 2.0
    assert np.all(np.abs(third) <= 1e-7 * (np.abs(B(u, u)) + 1e-300) + 1e-12), "cubic terms present"
    h11 = np.linalg.solve(A, B(q, np.conj(q)))
    h20 = np.linalg.solve(2j * w * np.eye(n) - A, B(q, q))
    l1 = np.vdot(p, -2.0 * B(q, h11) + B(np.conj(q), h20)).real / (2.0 * w)
    return w * l1 / (4.0 * size**2), w


def rigid_field(sus: MagnetSuspension, Kp: float, Kd: float) -> tuple[Field, np.ndarray]:
    """``(u, du/dt, q = I/Delta)`` on a rigid guideway (``Delta = -u``), docs/model.md section 2."""
    M, C, R, g, gap, b = sus.M, sus.C, sus.R, sus.g, sus.gap, sus.b

    def f(x: np.ndarray) -> np.ndarray:
        u, ud, q = x
        delta, rate = -u, -ud
        U = Kp * (delta - gap) + Kd * rate + R * b * gap
        return np.array([ud, (C * q * q - M * g) / M, (U - R * q * delta) / (2.0 * C)])

    return f, np.array([-gap, 0.0, b])


def lumped_field(sus: MagnetSuspension, gw: LumpedGuideway, Kp: float, Kd: float) -> tuple[Field, np.ndarray]:
    """``(u, du/dt, w0, dw0/dt, q)``: ``m_g w0'' + c_g w0' + k_g w0 = -F``, ``Delta = w0 - u``."""
    M, C, R, g, gap, b = sus.M, sus.C, sus.R, sus.g, sus.gap, sus.b
    w_ss = -M * g / gw.k_g

    def f(x: np.ndarray) -> np.ndarray:
        u, ud, w0, wd, q = x
        F = C * q * q
        delta, rate = w0 - u, wd - ud
        U = Kp * (delta - gap) + Kd * rate + R * b * gap
        return np.array([ud, (F - M * g) / M, wd, (-F - gw.c_g * wd - gw.k_g * w0) / gw.m_g,
                         (U - R * q * delta) / (2.0 * C)])

    return f, np.array([w_ss - gap, 0.0, w_ss, 0.0, b])


def _rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


# --------------------------------------------------------------------------- rigid


RIGID_OMEGA = [0.5, 2.0, 10.0, 30.0, 45.0, 50.0, 52.0, 60.0, 100.0, 400.0]


@pytest.mark.parametrize("R", [5.0, 10.0])
def test_rigid_against_kuznetsov_along_the_hopf_line(R: float) -> None:
    sus = MagnetSuspension(M=7650.0, C=0.05, R=R, gap=0.015)
    pts = hopf_on_curve(MagnetOnGuideway(sus, RigidGuideway()), RIGID_OMEGA)
    # on the rigid Hopf line Kd = (Kp - Kp_min) / a (Routh-Hurwitz)
    np.testing.assert_allclose(pts.kd, (pts.kp - sus.Kp_min) / sus.a, rtol=1e-12)
    signs = set()
    for k, w in enumerate(RIGID_OMEGA):
        f, x0 = rigid_field(sus, pts.kp[k], pts.kd[k])
        ell, wk = kuznetsov_ell(f, x0, np.array([1e-3, 1e-2, 1.0]), lambda x: -x[0], w)
        assert _rel(wk, w) < 1e-9
        assert _rel(pts.ell[k], ell) < 1e-6, (w, pts.ell[k], ell)
        signs.add(int(np.sign(ell)))
        assert pts.criticality[k] == (SUPER if ell < 0 else SUB)
    assert signs == {-1, 1}, "the sign change along the rigid line is covered"


def test_rigid_bautin_point_is_where_kuznetsov_changes_sign() -> None:
    w = np.geomspace(1.0, 400.0, 60)
    bp = bautin_points(RIGID, hopf_on_curve(RIGID, w))
    assert len(bp) == 1 and bp.criticality[0] == UNDETERMINED
    wb = float(bp.omega[0])
    kp, kd = Characteristic.magnet(SUS, RigidGuideway(), 0.0).boundary(np.array([wb]))
    np.testing.assert_allclose([bp.kp[0], bp.kd[0]], [kp[0], kd[0]], rtol=1e-12)
    for side, sign in ((1 - 1e-6, -1), (1 + 1e-6, 1)):
        pt = hopf_on_curve(RIGID, [wb * side])
        f, x0 = rigid_field(SUS, pt.kp[0], pt.kd[0])
        ell, _ = kuznetsov_ell(f, x0, np.array([1e-3, 1e-2, 1.0]), lambda x: -x[0], wb * side)
        assert np.sign(ell) == sign
    # far from zero, against the scale of ell along the line: root to ~1e-9 relative in omega
    scale = np.max(np.abs(hopf_on_curve(RIGID, w).ell))
    assert abs(hopf_on_curve(RIGID, [wb]).ell[0]) < 1e-8 * scale


def test_transversality_against_cubic_roots() -> None:
    """``dlambda/dKp``, ``dlambda/dKd`` from the affine form vs the rigid cubic's roots."""
    pts = hopf_on_curve(RIGID, [3.0, 40.0, 200.0])
    for k in range(len(pts)):
        w = pts.omega[k]
        for gain, exact in (("kp", pts.dlam_dkp[k]), ("kd", pts.dlam_dkd[k])):
            h = 1e-4 * (pts.kp[k] - SUS.Kp_min if gain == "kp" else pts.kd[k])
            lam = []
            for sgn in (1, -1):
                kp = pts.kp[k] + (sgn * h if gain == "kp" else 0.0)
                kd = pts.kd[k] + (sgn * h if gain == "kd" else 0.0)
                r = np.roots(SUS.rigid_polynomial(kp, kd))
                lam.append(r[np.argmin(np.abs(r - 1j * w))])
            fd = (lam[0] - lam[1]) / (2 * h)
            assert abs(fd - exact) < 1e-6 * abs(exact)


# --------------------------------------------------------------------------- lumped


@pytest.mark.parametrize("omega", [20.0, 49.7, 80.0, 150.0])
def test_lumped_against_kuznetsov_five_states(omega: float) -> None:
    model = build_model(Config().with_parameters({"guideway_model": "lumped"}))
    gw = model.guideway
    assert isinstance(gw, LumpedGuideway)
    sus = model.suspension
    pts = hopf_on_curve(MagnetOnGuideway(sus, gw), [omega])
    assert np.isfinite(pts.ell[0])
    f, x0 = lumped_field(sus, gw, pts.kp[0], pts.kd[0])
    scale = np.array([1e-3, 1e-2, 1e-3, 1e-2, 1.0])
    ell, _ = kuznetsov_ell(f, x0, scale, lambda x: x[2] - x[0], omega)
    assert _rel(pts.ell[0], ell) < 1e-6, (pts.ell[0], ell)


def test_lumped_curve_crosses_sign() -> None:
    model = build_model(Config().with_parameters({"guideway_model": "lumped"}))
    m = MagnetOnGuideway(model.suspension, model.guideway)
    pts = hopf_on_curve(m, np.geomspace(5, 300, 80))
    crit = set(pts.criticality.tolist())
    assert {SUPER, SUB} <= crit
    assert len(bautin_points(m, pts)) >= 1


# --------------------------------------------------------------------------- beam


@pytest.mark.parametrize(("v_ratio", "kd_window"), [(0.5, (10e3, 25e3)), (1.3, (30e3, 45e3))])
def test_beam_against_kuznetsov_on_the_state_space_fit(v_ratio: float, kd_window: tuple) -> None:
    """The exact section-11 ``ell`` of the beam vs Kuznetsov on the fast solver's fitted ODE."""
    model = build_model(Config())
    sus, v = model.suspension, model.speed(v_ratio)
    pts = hopf_on_line(MagnetOnGuideway(sus, model.guideway, v), kp=20e3)
    pts = pts.take((pts.kd > kd_window[0]) & (pts.kd < kd_window[1]))
    assert len(pts) == 1
    fit = state_space_guideway(model.guideway, v, omega_max=2000.0, tolerance=1e-5)
    w = float(pts.omega[0])
    on_fit = hopf_on_curve(MagnetOnGuideway(sus, fit.model, v), [w])  # the fit's own Hopf point at this omega
    plant = Plant.from_model(model, float(on_fit.kp[0]), float(on_fit.kd[0]), v_ratio)
    system = FastSystem(plant, fit.model)
    scale = np.full(system.size, 1e-3)
    scale[system.iq] = 1.0
    C = fit.model.C

    def gap(x: np.ndarray) -> complex:
        return complex(C @ x[: system.n] - x[system.iz])

    ell, _ = kuznetsov_ell(lambda y: system.rhs(0.0, y, True), np.zeros(system.size), scale, gap, w)
    assert _rel(on_fit.ell[0], ell) < 1e-7  # same ODE: the section-11 recipe is exact
    assert _rel(pts.ell[0], ell) < 1e-3  # exact beam vs its fit
    assert pts.criticality[0] == (SUPER if v_ratio == 0.5 else SUB)


def test_the_issues_cases() -> None:
    """1.3 c_cr, Kp = 20 kV/m: the almost horizontal line at 36.41 kV s/m is sub-critical;
    0.5 c_cr: the rising boundary is super-critical with a ~3 mm cycle 1 kV s/m past it."""
    model = build_model(Config())
    sus = model.suspension
    hi = hopf_on_line(MagnetOnGuideway(sus, model.guideway, model.speed(1.3)), kp=20e3)
    k = int(np.argmin(np.abs(hi.kd - 36.41e3)))
    assert abs(hi.kd[k] - 36.41e3) < 10.0 and hi.criticality[k] == SUB
    lo = hopf_on_line(MagnetOnGuideway(sus, model.guideway, model.speed(0.5)), kp=20e3)
    k = int(np.argmin(np.abs(lo.kd - 15e3)))
    assert lo.criticality[k] == SUPER and lo.dmu_dkd[k] < 0
    assert 2e-3 < lo.amplitude_into_cycle(1e3, "kd")[k] < 4e-3
    np.testing.assert_allclose(lo.amplitude(dkd=-1e3)[k], lo.amplitude_into_cycle(1e3, "kd")[k])
    assert np.isnan(lo.amplitude(dkd=+1e3)[k])  # no cycle on the stable side


def test_transversality_identities_on_the_beam() -> None:
    """``-B/chi'`` equals the null-vector form ``l1 / (l^T D' r)`` (finite differences of chi)."""
    model = build_model(Config())
    sus, v = model.suspension, model.speed(1.3)
    pts = hopf_on_line(MagnetOnGuideway(sus, model.guideway, v), kd=30e3)
    char = model.characteristic(1.3)
    assert len(pts) >= 1
    for k in range(len(pts)):
        # the eigenvalue moves with Kp: Newton on chi from the Hopf point
        h = 1.0
        s = 1j * pts.omega[k]
        for _ in range(20):
            f = char(s, pts.kp[k] + h, pts.kd[k])
            df = (char(s + 1e-6, pts.kp[k] + h, pts.kd[k]) - char(s - 1e-6, pts.kp[k] + h, pts.kd[k])) / 2e-6
            s = s - f / df
        fd = (s - 1j * pts.omega[k]) / h
        assert abs(fd - pts.dlam_dkp[k]) < 1e-3 * abs(pts.dlam_dkp[k])
        np.testing.assert_allclose(pts.dlam_dkd[k], 1j * pts.omega[k] * pts.dlam_dkp[k])


# --------------------------------------------------------------------------- zero-Hopf, errors


def test_zero_hopf_is_undetermined_and_not_a_bautin_point() -> None:
    """Where the Hopf curve meets Kp = Kp_min (the oval at high speed) ell ~ 1/p flips sign
    through infinity: undetermined within the tolerance, never reported as Bautin."""
    model = build_model(Config())
    sus, v = model.suspension, model.speed(1.6)
    char = model.characteristic(1.6)
    w = np.geomspace(1.0, 300.0, 4000)
    kp, _ = char.boundary(w)
    p = kp - sus.Kp_min
    j = np.nonzero(np.sign(p[:-1]) != np.sign(p[1:]))[0]
    assert j.size >= 1, "the curve meets Kp = Kp_min"
    m = MagnetOnGuideway(sus, model.guideway, v)
    pts = hopf_on_curve(m, w)
    near = np.abs(pts.lambda_real) <= ZERO_HOPF_TOL * sus.a
    assert near.any() and np.all(pts.criticality[near] == UNDETERMINED)
    far = ~near & np.isfinite(pts.ell)
    assert np.all(pts.criticality[far] != UNDETERMINED)
    # ell * p stays bounded through the crossing, ell itself diverges
    i = int(j[0])
    assert abs(pts.ell[i]) > 10 * np.median(np.abs(pts.ell[far]))
    bp = bautin_points(m, pts)
    for wb in bp.omega:  # no Bautin point at the zero-Hopf crossing
        assert np.min(np.abs(np.log(wb / w[j]))) > 1e-3


def test_criticality_tolerance_edges() -> None:
    a = SUS.a
    lam = np.array([-0.5, -ZERO_HOPF_TOL * a * 0.999, -ZERO_HOPF_TOL * a * 1.001, -0.5, -0.5])
    ell = np.array([-1.0, -1.0, -1.0, 2.0, np.nan])
    c1 = np.array([-4 + 1j, -4 + 1j, -4 + 1j, 8 + 1e10j, np.nan])
    out = criticality(ell, c1, lam, a)
    assert out.tolist() == [SUPER, UNDETERMINED, SUPER, UNDETERMINED, UNDETERMINED]
    assert out.dtype == np.int8


@pytest.mark.parametrize("interface", ["spring", "mass"])
def test_linear_interfaces_are_not_applicable(interface: str) -> None:
    with pytest.raises(NotApplicableError, match="not applicable"):
        require_magnet(interface)
    assert issubclass(NotApplicableError, ValueError)
    model = build_model(Config().model_copy(update={
        "suspension": Config().suspension.model_copy(update={"kind": interface})}))
    with pytest.raises(NotApplicableError, match=repr(interface)):
        MagnetOnGuideway.from_model(model, 1.3)
    require_magnet("ems")
    m = MagnetOnGuideway.from_model(build_model(Config()), 1.3)
    assert m.v == pytest.approx(1.3 * build_model(Config()).critical_speed)


def test_speed_crossings_are_zeros_of_chi() -> None:
    """The published eigenvalue-versus-speed case (20 kV/m, 40 kV s/m): crossings near 1.3 c_cr."""
    model = build_model(Config())
    c = model.critical_speed
    m = MagnetOnGuideway(model.suspension, model.guideway)
    pts = speed_crossings(m, np.linspace(1.0, 2.0, 41) * c, 20e3, 40e3)
    assert len(pts) >= 1
    assert np.any(np.abs(pts.v / c - 1.3) < 0.15)
    for k in range(len(pts)):
        char = Characteristic.magnet(model.suspension, model.guideway, float(pts.v[k]))
        chi = char(1j * pts.omega[k], 20e3, 40e3)
        assert abs(chi) < 1e-9 * float(char.term_scale(1j * pts.omega[k], 20e3, 40e3))
        assert pts.criticality[k] in (SUPER, SUB)
