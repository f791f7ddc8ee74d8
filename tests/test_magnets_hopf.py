"""Hopf criticality of several magnets (docs/model.md sections 11 and 14) against independent
references.

* ``N = 1``: the single-magnet recipe of `hlstab.linear.hopf` (other code, the scalar form).
* Kuznetsov's n-dimensional first Lyapunov coefficient (Elements of Applied Bifurcation
  Theory, section 3.5; `kuznetsov_ell`, as in ``tests/test_hopf.py``, on finite differences
  of the vector field) on the finite ODE of ``N`` magnets written here by hand from docs/model.md
  sections 2 and 14: per magnet the flux variable ``q_n = I_n / Delta_n``, the body's
  coordinates (modules: ``u_n``; rigid: heave ``z`` and pitch ``theta``) and their rates, and
  for the lumped guideway the shared mass ``(w, dw/dt)``.  ``ell`` is for the largest gap
  amplitude, so the ODE's eigenvector is scaled by its largest gap.
* Limits on the beam: modules 1 km apart equal single magnets of ``M/2``; two coincident
  modules' in-phase mode equals one magnet of ``M/2`` on a guideway of receptance
  ``2 G0hat`` (the single-magnet code with a doubled receptance).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from test_hopf import KUZNETSOV_GAP, _bilinear

from hlstab.config.schema import Config
from hlstab.linear.array_hopf import (
    array_boundary_criticality,
    array_hopf_on_line,
    array_hopf_points,
)
from hlstab.linear.hopf import (
    SUB,
    SUPER,
    UNDETERMINED,
    MagnetOnGuideway,
    boundary_criticality,
    hopf_on_curve,
    hopf_on_line,
    hopf_points,
)
from hlstab.linear.magnets import Layout, boundary_curves, magnet_array
from hlstab.model.bridge import Model, build_model
from hlstab.model.guideway import LumpedGuideway
from hlstab.model.magnets import MagnetArray
from hlstab.model.suspension import MagnetSuspension

Field = Callable[[np.ndarray], np.ndarray]


def kuznetsov_ell(f: Field, x0: np.ndarray, scale: np.ndarray, gap: Callable[[np.ndarray], complex],
                  omega: float) -> tuple[float, float]:
    """``(ell, w)`` from Kuznetsov's ``l1`` of ``dx/dt = f(x)`` at the Hopf equilibrium ``x0``
    (as in ``tests/test_hopf.py``; the check that the field is quadratic is relative to the
    largest quadratic term, the states here spanning more orders of magnitude).

    ``l1 = Re <p, -2 B(q, A^-1 B(q, qbar)) + B(qbar, (2 i w - A)^-1 B(q, q))> / (2 w)`` with
    ``A q = i w q``, ``<p, q> = 1``; the eigenvector is scaled to ``gap(q) = KUZNETSOV_GAP``,
    and ``ell = w l1 / (4 KUZNETSOV_GAP^2)``."""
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
    u = np.real(q)
    third = (f(x0 + 2 * u) - 2 * f(x0 + u) + 2 * f(x0 - u) - f(x0 - 2 * u)) / 2.0
    assert np.max(np.abs(third)) <= 1e-9 * np.max(np.abs(B(u, u))), "cubic terms present"
    h11 = np.linalg.solve(A, B(q, np.conj(q)))
    h20 = np.linalg.solve(2j * w * np.eye(n) - A, B(q, q))
    l1 = np.vdot(p, -2.0 * B(q, h11) + B(np.conj(q), h20)).real / (2.0 * w)
    return w * l1 / (4.0 * size**2), w


def _rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def _model(guideway: str) -> Model:
    return build_model(Config() if guideway == "beam"
                       else Config().with_parameters({"guideway_model": guideway}))


# --------------------------------------------------------------------------- the ODE


def array_field(model: Model, array: MagnetArray, Kp: float, Kd: float
                ) -> tuple[Field, np.ndarray, np.ndarray]:
    """``(f, x0, gaps)``: the ``N``-magnet ODE ``dx/dt = f(x)`` on the rigid or lumped guideway,
    its equilibrium, and the matrix giving the gap perturbations from a state perturbation.

    State ``(q_body, dq_body/dt, [w, dw/dt], q_1..q_N)``: modules ``q_body = u_n``
    (``(M/N) u_n'' = F_n - M g / N``), rigid ``(z, theta)`` (``M z'' = sum F_n - M g``,
    ``J theta'' = sum x_n F_n``, ``u_n = z + x_n theta``); lumped ``m_g w'' + c_g w' + k_g w
    = -sum F_n``; gaps ``Delta_n = w - u_n``; ``2 C q_n' = U_n - R q_n Delta_n`` with
    ``U_n = Kp (Delta_n - Delta_ss) + Kd Delta_n' + R I_ss,n``, ``F_n = C q_n^2``."""
    n, x = array.n, np.asarray(array.positions)
    st = array.steady_state(0.0)
    C, R, gap, g, M = array.C, array.R, array.gap, array.g, array.M
    gw = model.guideway
    lumped = isinstance(gw, LumpedGuideway)
    rigid = array.body == "rigid"
    nb = 2 if rigid else n
    Bu = np.stack([np.ones(n), x], axis=1) if rigid else np.eye(n)  # u = Bu q_body
    mass = np.array([M, float(array.J or 0.0)]) if rigid else np.full(n, M / n)
    ng = 2 if lumped else 0
    size = 2 * nb + ng + n
    iq = slice(2 * nb + ng, size)
    w_ss = -M * g / gw.k_g if lumped else 0.0

    def split(y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float, np.ndarray]:
        qb, vb = y[:nb], y[nb:2 * nb]
        w, wd = (y[2 * nb], y[2 * nb + 1]) if lumped else (0.0, 0.0)
        return qb, vb, w, wd, y[iq]

    def f(y: np.ndarray) -> np.ndarray:
        qb, vb, w, wd, q = split(y)
        F = C * q * q
        delta, rate = w - Bu @ qb, wd - Bu @ vb
        U = Kp * (delta - gap) + Kd * rate + R * st.currents
        acc = (Bu.T @ F - (np.array([M * g, 0.0]) if rigid else M * g / n)) / mass
        out = [vb, acc]
        if lumped:
            out.append(np.array([wd, (-F.sum() - gw.c_g * wd - gw.k_g * w) / gw.m_g]))
        out.append((U - R * q * delta) / (2.0 * C))
        return np.concatenate(out)

    x0 = np.zeros(size)
    x0[:nb] = np.linalg.lstsq(Bu, np.full(n, w_ss - gap), rcond=None)[0]
    if lumped:
        x0[2 * nb] = w_ss
    x0[iq] = st.b
    assert np.allclose(f(x0), 0.0, atol=1e-9 * M * g), "not the equilibrium"
    gaps = np.zeros((n, size))
    gaps[:, :nb] = -Bu
    if lumped:
        gaps[:, 2 * nb] = 1.0
    return f, x0, gaps


def kuznetsov_array(model: Model, array: MagnetArray, Kp: float, Kd: float,
                    omega: float) -> tuple[float, float]:
    """Kuznetsov's ``ell`` (for the largest gap amplitude) and the ODE's Hopf frequency."""
    f, x0, gaps = array_field(model, array, Kp, Kd)
    nb = (x0.size - array.n) // 2 if not isinstance(model.guideway, LumpedGuideway) \
        else (x0.size - array.n - 2) // 2
    scale = np.concatenate([np.full(2 * nb, 1e-3), np.full(x0.size - 2 * nb - array.n, 1e-3),
                            np.ones(array.n)])

    def largest_gap(v: np.ndarray) -> complex:
        d = gaps @ v
        return complex(d[int(np.argmax(np.abs(d)))])

    return kuznetsov_ell(f, x0, scale, largest_gap, omega)


def _array(model: Model, positions: tuple[float, ...], body: str = "modules",
           J: float | None = None) -> MagnetArray:
    return magnet_array(model, Layout(positions, body, J))


def _curve_points(array: MagnetArray, v: float, omega: list[float]) -> np.ndarray:
    """Boundary rows ``(Kp, Kd, omega)`` of every curve at the frequencies ``omega``."""
    kp, kd = boundary_curves(array.characteristic(v), np.asarray(omega))
    rows = np.stack([kp, kd, np.broadcast_to(np.asarray(omega)[:, None], kp.shape)], axis=-1)
    rows = rows.reshape(-1, 3)
    return rows[np.all(np.isfinite(rows), axis=1)]


@dataclass(frozen=True)
class Doubled:
    """A guideway of receptance ``2 G0hat``: two coincident magnets' in-phase mode."""

    inner: Any

    def receptance(self, s: Any, v: float = 0.0) -> Any:
        return 2.0 * self.inner.receptance(s, v)

    def receptance_and_derivative(self, s: Any, v: float = 0.0) -> Any:
        g, dg = self.inner.receptance_and_derivative(s, v)
        return 2.0 * g, 2.0 * dg

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def _half(model: Model) -> MagnetSuspension:
    sus = model.suspension
    return MagnetSuspension(M=sus.M / 2, C=sus.C, R=sus.R, gap=sus.gap)


# --------------------------------------------------------------------------- N = 1


@pytest.mark.parametrize(("guideway", "v_ratio"), [("beam", 0.5), ("beam", 1.3), ("lumped", 0.0),
                                                   ("rigid", 0.0)])
def test_one_magnet_is_the_single_magnet_recipe(guideway: str, v_ratio: float) -> None:
    model = _model(guideway)
    v = model.speed(v_ratio)
    m = MagnetOnGuideway.from_model(model, v_ratio)
    single = hopf_on_curve(m, np.geomspace(2.0, 400.0, 25))
    char = _array(model, (0.0,)).characteristic(v)
    got = array_hopf_points(char, single.kp, single.kd, single.omega)
    ok = np.isfinite(single.ell)
    assert ok.sum() >= 20
    np.testing.assert_allclose(got.points.ell[ok], single.ell[ok], rtol=1e-8)
    np.testing.assert_allclose(got.points.dlam_dkp[ok], single.dlam_dkp[ok], rtol=1e-8)
    assert np.array_equal(got.points.criticality, single.criticality)
    np.testing.assert_allclose(got.shape[ok], 1.0)


def test_one_magnet_boundary_criticality_and_bautin_points() -> None:
    """The lumped guideway's curve changes sign: the same ell, criticality and Bautin points."""
    model = _model("lumped")
    m = MagnetOnGuideway.from_model(model, 0.0)
    w = np.geomspace(5.0, 300.0, 80)
    kp, kd = m.characteristic().boundary(w)
    rows = np.column_stack([kp, kd, w])
    rows = np.concatenate([rows[:40], np.full((1, 3), np.nan), rows[40:]])
    ell, crit, bautin = boundary_criticality(m, rows)
    ell_n, crit_n, bautin_n = array_boundary_criticality(_array(model, (0.0,)), 0.0, rows)
    assert bautin.shape[0] >= 1 and bautin_n.shape == bautin.shape
    np.testing.assert_allclose(ell_n, ell, rtol=1e-8)
    assert np.array_equal(crit_n, crit)
    np.testing.assert_allclose(bautin_n, bautin, rtol=1e-8)


# --------------------------------------------------------------------------- Kuznetsov


KUZ = 1e-6  # relative agreement with Kuznetsov's formula on the ODE


def _check_kuznetsov(model: Model, array: MagnetArray, omega: list[float]) -> set[int]:
    """Every determined boundary point at ``omega`` against Kuznetsov; the signs met."""
    rows = _curve_points(array, 0.0, omega)
    got = array_hopf_points(array.characteristic(0.0), rows[:, 0], rows[:, 1], rows[:, 2])
    signs = set()
    for k in range(len(rows)):
        if got.points.criticality[k] == UNDETERMINED:
            continue
        ell, w = kuznetsov_array(model, array, *rows[k])
        assert _rel(w, rows[k, 2]) < 1e-9
        assert _rel(got.points.ell[k], ell) < KUZ, (rows[k], got.points.ell[k], ell)
        assert got.points.criticality[k] == (SUPER if ell < 0 else SUB)
        signs.add(int(np.sign(ell)))
    return signs


def test_two_modules_on_the_lumped_guideway_against_kuznetsov() -> None:
    model = _model("lumped")
    arr = _array(model, (-6.0, 6.0))
    rows = _curve_points(arr, 0.0, [20.0, 50.0, 100.0])
    assert len(rows) == 6
    _check_kuznetsov(model, arr, [20.0, 50.0, 100.0])
    got = array_hopf_points(arr.characteristic(0.0), rows[:, 0], rows[:, 1], rows[:, 2])
    assert np.all(got.points.criticality != UNDETERMINED)


def test_three_modules_on_the_lumped_guideway() -> None:
    """The in-phase curve against Kuznetsov; the anti-phase curve is double (two modes whose
    gaps sum to zero): undetermined, never guessed."""
    model = _model("lumped")
    arr = _array(model, (-6.0, 0.0, 6.0))
    rows = _curve_points(arr, 0.0, [20.0, 50.0, 100.0])
    got = array_hopf_points(arr.characteristic(0.0), rows[:, 0], rows[:, 1], rows[:, 2])
    in_phase = np.all(np.abs(got.shape - 1.0) < 1e-9, axis=1)
    assert in_phase.sum() == 3
    assert np.all(got.points.criticality[~in_phase] == UNDETERMINED)
    assert np.all(got.points.criticality[in_phase] != UNDETERMINED)
    _check_kuznetsov(model, arr, [20.0, 50.0, 100.0])


@pytest.mark.parametrize(("guideway", "positions", "J"), [
    ("rigid", (-6.0, 6.0), 7650.0 * 12.0),   # heave and pitch apart (symmetric pair)
    ("rigid", (-4.0, 8.0), 7650.0 * 30.0),   # centre of mass off-centre: unequal forces, coupled
    ("lumped", (-4.0, 8.0), 7650.0 * 30.0),
])
def test_rigid_pair_against_kuznetsov(guideway: str, positions: tuple[float, float], J: float) -> None:
    model = _model(guideway)
    arr = _array(model, positions, "rigid", J)
    signs = _check_kuznetsov(model, arr, [3.0, 20.0, 50.0, 60.0, 100.0])
    if positions[0] == -4.0:
        assert signs == {-1, 1}, "both criticalities are covered"
        assert np.ptp(arr.steady_state(0.0).forces) > 0


def test_modules_on_the_rigid_guideway_are_undetermined() -> None:
    """Identical modules that nothing couples cross together (a double null space)."""
    model = _model("rigid")
    arr = _array(model, (-6.0, 6.0))
    rows = _curve_points(arr, 0.0, [20.0, 50.0])
    got = array_hopf_points(arr.characteristic(0.0), rows[:, 0], rows[:, 1], rows[:, 2])
    assert np.all(got.points.criticality == UNDETERMINED)


def test_rigid_pair_bautin_points_are_where_kuznetsov_changes_sign() -> None:
    model = _model("rigid")
    arr = _array(model, (-4.0, 8.0), "rigid", 7650.0 * 30.0)
    char = arr.characteristic(0.0)
    w = np.geomspace(1.0, 400.0, 60)
    kp, kd = boundary_curves(char, w)
    nan = np.full((1, 3), np.nan)
    rows = np.concatenate([np.column_stack([kp[:, 0], kd[:, 0], w]), nan,
                           np.column_stack([kp[:, 1], kd[:, 1], w])])
    ell, crit, bautin = array_boundary_criticality(arr, 0.0, rows)
    assert bautin.shape == (2, 3)
    scale = np.nanmax(np.abs(ell))
    at = array_hopf_points(char, bautin[:, 0], bautin[:, 1], bautin[:, 2])
    assert np.all(np.abs(at.points.ell) < 1e-8 * scale) and np.all(at.residual < 1e-12)
    for kpb, kdb, wb in bautin:
        signs = set()
        for f in (1 - 1e-4, 1 + 1e-4):
            kp1, kd1 = boundary_curves(char, np.array([wb * f]))
            j = int(np.argmin(np.hypot(kp1[0] - kpb, (kd1[0] - kdb) * arr.a)))
            signs.add(int(np.sign(kuznetsov_array(model, arr, kp1[0, j], kd1[0, j], wb * f)[0])))
        assert signs == {-1, 1}


# --------------------------------------------------------------------------- beam limits


def test_modules_far_apart_are_single_magnets_of_half_the_mass() -> None:
    """3 km apart at 0.5 c_cr: both curves and their ell are the single magnet of M/2's; the
    coupling is at rounding level, so the two crossings are double: undetermined."""
    model = _model("beam")
    v = model.speed(0.5)
    arr = _array(model, (-1500.0, 1500.0))
    rows = _curve_points(arr, v, [30.0, 80.0])
    assert len(rows) == 4
    got = array_hopf_points(arr.characteristic(v), rows[:, 0], rows[:, 1], rows[:, 2])
    m = MagnetOnGuideway(_half(model), model.guideway, v)
    kp, kd = m.characteristic().boundary(rows[:, 2])
    np.testing.assert_allclose(rows[:, 0], kp, rtol=1e-6)
    np.testing.assert_allclose(rows[:, 1], kd, rtol=1e-6)
    single = hopf_points(m, kp, kd, rows[:, 2])
    np.testing.assert_allclose(got.points.ell, single.ell, rtol=1e-5)
    assert set(single.criticality.tolist()) == {SUPER, SUB}
    assert np.all(got.points.criticality == UNDETERMINED)
    assert np.all(np.sort(np.abs(got.shape), axis=1)[:, 0] < 1e-3)  # one magnet moves


@pytest.mark.parametrize("v_ratio", [0.0, 0.5, 1.3])
def test_coincident_modules_in_phase_is_one_magnet_on_twice_the_receptance(v_ratio: float) -> None:
    model = _model("beam")
    v = model.speed(v_ratio)
    arr = _array(model, (0.0, 0.0))
    rows = _curve_points(arr, v, [30.0, 80.0, 150.0])
    got = array_hopf_points(arr.characteristic(v), rows[:, 0], rows[:, 1], rows[:, 2])
    in_phase = np.all(np.abs(got.shape - 1.0) < 1e-9, axis=1)
    assert in_phase.sum() == 3
    assert np.all(np.abs(got.shape[~in_phase].sum(axis=1)) < 1e-9)  # the other: anti-phase
    m = MagnetOnGuideway(_half(model), Doubled(model.guideway), v)
    w = rows[in_phase, 2]
    kp, kd = m.characteristic().boundary(w)
    np.testing.assert_allclose(rows[in_phase, 0], kp, rtol=1e-9)
    single = hopf_points(m, kp, kd, w)
    np.testing.assert_allclose(got.points.ell[in_phase], single.ell, rtol=1e-8)
    np.testing.assert_allclose(got.points.dlam_dkp[in_phase], single.dlam_dkp, rtol=1e-8)
    assert np.array_equal(got.points.criticality[in_phase], single.criticality)


def test_line_points_are_on_the_line_and_on_the_curves() -> None:
    """Two modules 25 m apart at 1.3 c_cr on Kp = 20 kV/m: every point has chi(i omega) = 0,
    Kp = 20 kV/m; far apart (3 km) the points pair up with the single magnet of M/2's."""
    model = _model("beam")
    v = model.speed(1.3)
    char = _array(model, (-12.5, 12.5)).characteristic(v)
    got = array_hopf_on_line(char, kp=20e3)
    assert len(got) >= 2
    assert np.all(got.points.kp == 20e3) and np.all(np.diff(got.points.omega) > 0)
    assert np.all(got.residual < 1e-9)
    assert np.all(char.relative_residual(1j * got.points.omega, got.points.kp, got.points.kd)
                  < 1e-9)
    far = array_hopf_on_line(_array(model, (-1500.0, 1500.0)).characteristic(v), kd=30e3)
    single = hopf_on_line(MagnetOnGuideway(_half(model), model.guideway, v), kd=30e3)
    assert len(far) == 2 * len(single) and len(single) >= 1
    for w in single.omega:
        assert np.sum(np.abs(far.points.omega / w - 1.0) < 1e-5) == 2


# --------------------------------------------------------------------------- rigid N > 2


@dataclass(frozen=True)
class OwnMasses:
    """Every magnet on its own guideway mass (``m_g w_n'' + c_g w_n' + k_g w_n = -F_n``):
    ``G = g(s) I``, ``g = 1 / (m_g s^2 + c_g s + k_g)``.  It determines the forces of a rigid
    body of three magnets (the shared mass does not), so the rows of ``S``'s null space
    (docs/model.md section 14, ``rank S = 2``) meet a finite ODE."""

    m_g: float = 2000.0
    c_g: float = 4.0e4
    k_g: float = 2.0e7
    has_cuts: bool = False
    poles_stable: bool = True
    rational: None = None

    def _g(self, s: Any) -> tuple[np.ndarray, np.ndarray]:
        s = np.asarray(s, dtype=np.complex128)
        den = self.m_g * s * s + self.c_g * s + self.k_g
        return 1.0 / den, -(2.0 * self.m_g * s + self.c_g) / den**2

    def matrix(self, offsets: np.ndarray, s: Any, v: float) -> np.ndarray:
        g, _ = self._g(s)
        return g[..., None, None] * np.eye(offsets.shape[0])

    def matrix_and_derivative(self, offsets: np.ndarray, s: Any, v: float,
                              continuation: Any = None) -> tuple[np.ndarray, np.ndarray]:
        g, dg = self._g(s)
        eye = np.eye(offsets.shape[0])
        return g[..., None, None] * eye, dg[..., None, None] * eye

    def start(self, s: Any, v: float) -> None:
        return None

    def follow(self, state: Any, s: Any, v: float) -> None:
        return None


def own_masses_field(array: MagnetArray, gw: OwnMasses, Kp: float, Kd: float
                     ) -> tuple[Field, np.ndarray, np.ndarray]:
    """The rigid body's ODE on `OwnMasses`: state ``(z, theta, z', theta', w_n, w_n', q_n)``."""
    n, x = array.n, np.asarray(array.positions)
    st = array.steady_state(0.0)
    C, R, gap, g, M, J = array.C, array.R, array.gap, array.g, array.M, float(array.J or 0.0)
    Bu = np.stack([np.ones(n), x], axis=1)

    def f(y: np.ndarray) -> np.ndarray:
        qb, vb, w, wd, q = y[:2], y[2:4], y[4:4 + n], y[4 + n:4 + 2 * n], y[4 + 2 * n:]
        F = C * q * q
        delta, rate = w - Bu @ qb, wd - Bu @ vb
        U = Kp * (delta - gap) + Kd * rate + R * st.currents
        acc = (Bu.T @ F - np.array([M * g, 0.0])) / np.array([M, J])
        return np.concatenate([vb, acc, wd, (-F - gw.c_g * wd - gw.k_g * w) / gw.m_g,
                               (U - R * q * delta) / (2.0 * C)])

    x0 = np.zeros(4 + 3 * n)
    x0[:2] = [st.z, st.theta]
    x0[4:4 + n] = st.w
    x0[4 + 2 * n:] = st.b
    assert np.allclose(f(x0), 0.0, atol=1e-9 * M * g), "not the equilibrium"
    gaps = np.zeros((n, x0.size))
    gaps[:, :2] = -Bu
    gaps[:, 4:4 + n] = np.eye(n)
    return f, x0, gaps


@pytest.mark.parametrize("positions", [(-6.0, 1.0, 6.0), (-6.0, -2.0, 3.0, 7.0)])
def test_rigid_body_of_several_magnets_against_kuznetsov(positions: tuple[float, ...]) -> None:
    """``rank S = 2 < N``: the reduced rows of `hlstab.model.magnets.ArrayCharacteristic`."""
    gw = OwnMasses()
    model = _model("rigid")
    sus = model.suspension
    arr = MagnetArray(guideway=gw, positions=positions, body="rigid", M=sus.M, C=sus.C, R=sus.R,
                      gap=sus.gap, g=sus.g, J=sus.M * 25.0)
    char = arr.characteristic(0.0)
    assert char.rank == 2 and np.ptp(arr.steady_state(0.0).forces) > 0
    rows = _curve_points(arr, 0.0, [20.0, 60.0, 150.0])
    got = array_hopf_points(char, rows[:, 0], rows[:, 1], rows[:, 2])
    assert np.sum(got.points.criticality != UNDETERMINED) >= 2 * len(positions)
    scale = np.concatenate([np.full(4, 1e-3), np.full(2 * len(positions), 1e-3),
                            np.ones(len(positions))])
    for k in range(len(rows)):
        if got.points.criticality[k] == UNDETERMINED:
            continue
        f, x0, gaps = own_masses_field(arr, gw, rows[k, 0], rows[k, 1])

        def largest_gap(v: np.ndarray, gaps: np.ndarray = gaps) -> complex:
            d = gaps @ v
            return complex(d[int(np.argmax(np.abs(d)))])

        ell, w = kuznetsov_ell(f, x0, scale, largest_gap, rows[k, 2])
        assert _rel(got.points.ell[k], ell) < KUZ, (rows[k], got.points.ell[k], ell)


# --------------------------------------------------------------------------- along speed


def test_speed_crossings_one_magnet_and_two_modules() -> None:
    """20 kV/m, 40 kV s/m near 1.3 c_cr: N = 1 is `speed_crossings`; two modules 12 m apart
    cross at a zero of chi where the certified count changes by two."""
    from hlstab.linear.array_count import count_array
    from hlstab.linear.array_hopf import array_speed_crossings
    from hlstab.linear.hopf import speed_crossings

    model = _model("beam")
    c = model.critical_speed
    grid = np.linspace(1.2, 1.45, 11) * c
    single = speed_crossings(MagnetOnGuideway(model.suspension, model.guideway), grid, 20e3, 40e3)
    one = array_speed_crossings(_array(model, (0.0,)), grid, 20e3, 40e3)
    assert len(single) == 1 and len(one) == 1
    np.testing.assert_allclose([one.points.v[0], one.points.omega[0]],
                               [single.v[0], single.omega[0]], rtol=1e-9)
    np.testing.assert_allclose(one.points.ell, single.ell, rtol=1e-8)
    arr = _array(model, (-6.0, 6.0))
    two = array_speed_crossings(arr, grid, 20e3, 40e3)
    assert len(two) >= 1
    for k in range(len(two)):
        v, w = float(two.points.v[k]), float(two.points.omega[k])
        assert arr.characteristic(v).relative_residual(np.array([1j * w]), 20e3, 40e3)[0] < 1e-9
        counts = [int(count_array(arr.characteristic(v * f), 20e3, 40e3).n_unstable)
                  for f in (1 - 1e-3, 1 + 1e-3)]
        assert abs(counts[1] - counts[0]) == 2, counts
        assert two.points.criticality[k] != UNDETERMINED


def test_rows_off_the_curve_are_evaluated_on_it() -> None:
    """A piece's end interpolated to the chart's edge (here: a row moved 1e-4 off its curve) is
    evaluated at the curve's root at its omega; the rows keep their gains."""
    model = _model("lumped")
    arr = _array(model, (-4.0, 8.0), "rigid", 7650.0 * 30.0)
    rows = _curve_points(arr, 0.0, [20.0, 50.0, 100.0])
    exact, crit, _ = array_boundary_criticality(arr, 0.0, rows)
    moved = rows * np.array([1.0 + 1e-4, 1.0 - 1e-4, 1.0])
    raw = array_hopf_points(arr.characteristic(0.0), moved[:, 0], moved[:, 1], moved[:, 2])
    assert np.all(raw.points.criticality == UNDETERMINED)  # not zeros of chi
    ell, crit_moved, _ = array_boundary_criticality(arr, 0.0, moved)
    np.testing.assert_allclose(ell, exact, rtol=1e-9)
    assert np.array_equal(crit_moved, crit) and np.all(crit != UNDETERMINED)


def test_zero_hopf_of_two_modules_is_undetermined_and_not_a_bautin_point() -> None:
    """At 1.6 c_cr a curve of two modules 12 m apart meets Kp = Kp_min: ell flips sign through
    infinity there (the real eigenvalue at 0), undetermined within the tolerance, no Bautin
    point at the crossing."""
    model = _model("beam")
    arr = _array(model, (-6.0, 6.0))
    v = model.speed(1.6)
    char = arr.characteristic(v)
    w = np.geomspace(1.0, 300.0, 4000)
    kp, kd = boundary_curves(char, w)
    p = kp - char.steady.Kp_min[0]
    j = int(np.nonzero((np.sign(p[:-1]) != np.sign(p[1:])).any(axis=0))[0][0])
    i = int(np.nonzero(np.sign(p[:-1, j]) != np.sign(p[1:, j]))[0][0])
    got = array_hopf_points(char, kp[:, j], kd[:, j], w).points
    near = np.abs(got.lambda_real) <= 1e-2 * arr.a
    assert near[i] and np.all(got.criticality[near] == UNDETERMINED)
    window = np.nonzero(near)[0]
    left, right = got.criticality[window[0] - 1], got.criticality[window[-1] + 1]
    assert left == -right != UNDETERMINED  # the sign flips through infinity
    assert np.all(np.diff(window) == 1) and window.size < 20
    rows = np.column_stack([kp[:, j], kd[:, j], w])
    _, _, bautin = array_boundary_criticality(arr, v, rows)
    assert np.all(np.abs(np.log(bautin[:, 2] / w[i])) > 1e-3)


@pytest.mark.parametrize(("positions", "body", "J"), [((-6.25, 6.25), "modules", None),
                                                      ((-4.0, 8.0), "rigid", 7650.0 * 30.0)])
def test_transversality_against_the_moving_eigenvalue(positions: tuple[float, ...], body: str,
                                                      J: float | None) -> None:
    """``dlambda/dKp`` from the null vectors vs central differences of the zero of ``chi_N``
    located by Newton (`hlstab.linear.magnets.refine_array_roots`) at ``Kp +- h``."""
    from hlstab.linear.magnets import refine_array_roots

    model = _model("beam")
    v = model.speed(1.3)
    char = _array(model, positions, body, J).characteristic(v)
    got = array_hopf_on_line(char, kd=30e3)
    assert len(got) >= 1
    for k in range(len(got)):
        kp, w = float(got.points.kp[k]), float(got.points.omega[k])
        h = 1e-4 * kp
        lam = [refine_array_roots(char, np.array([1j * w]), (kp + sgn * h, 30e3))[0][0]
               for sgn in (1.0, -1.0)]
        fd = (lam[0] - lam[1]) / (2.0 * h)
        assert abs(fd - got.points.dlam_dkp[k]) < 1e-5 * abs(got.points.dlam_dkp[k])
        np.testing.assert_allclose(got.points.dlam_dkd[k], 1j * w * got.points.dlam_dkp[k])


def test_a_singular_point_spoils_only_itself() -> None:
    """A row with ``Kd = 0`` (``A'(0)`` singular for modules: no real-eigenvalue estimate)
    is undetermined; the other rows of the batch are unchanged."""
    model = _model("lumped")
    arr = _array(model, (-6.0, 6.0))
    rows = _curve_points(arr, 0.0, [20.0, 50.0])
    char = arr.characteristic(0.0)
    alone = array_hopf_points(char, rows[:, 0], rows[:, 1], rows[:, 2])
    bad = np.vstack([rows, [[rows[0, 0], 0.0, rows[0, 2]]]])
    got = array_hopf_points(char, bad[:, 0], bad[:, 1], bad[:, 2])
    assert got.points.criticality[-1] == UNDETERMINED and np.isnan(got.points.lambda_real[-1])
    np.testing.assert_array_equal(got.points.ell[:-1], alone.points.ell)
    assert np.array_equal(got.points.criticality[:-1], alone.points.criticality)
