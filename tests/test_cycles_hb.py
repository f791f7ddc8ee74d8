"""Harmonic balance and Hill's method (docs/model.md section 13) against independent
references: the Hopf normal form of section 11, a direct ODE integration on the lumped
guideway, finite differences, and the limit of many harmonics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hlstab.linear.hopf import MagnetOnGuideway, hopf_on_line
from hlstab.model import build_model, lumped_equivalent
from hlstab.nonlinear.cycles.continuation import Continuation, ContinuationOptions
from hlstab.nonlinear.cycles.harmonic import HarmonicBalance
from hlstab.nonlinear.cycles.start import HopfStart, hopf_prediction

KP = 2e4


@pytest.fixture(scope="module")
def model():  # type: ignore[no-untyped-def]
    from hlstab.api import load_config
    return build_model(load_config(None))


def _hopf(m: MagnetOnGuideway, near: float | None = None):  # type: ignore[no-untyped-def]
    pts = hopf_on_line(m, kp=KP)
    j = 0 if near is None else int(np.argmin(np.abs(pts.kd - near)))
    return pts.take([j])


def _cycle(hb: HarmonicBalance, pt, amplitude: float):  # type: ignore[no-untyped-def]
    """The cycle of gap amplitude ~``amplitude`` next to the Hopf point ``pt``."""
    kd0, w0 = float(pt.kd[0]), float(pt.omega[0])
    slope = -float(pt.ell[0]) / float(pt.dmu_dkd[0])
    z0, z1 = hopf_prediction(hb, HopfStart(kd0, w0, slope, amplitude))
    t = (z1 - z0) / np.linalg.norm(z1 - z0)
    cont = Continuation(hb, hb.p_scale, ContinuationOptions(tol=1e-12, max_iter=12))
    z, _ = cont.correct(z1, t)
    return z[:-1], float(z[-1]) * hb.p_scale


@pytest.mark.parametrize(("v_ratio", "near", "stable"), [(1.3, 36.41e3, False), (0.5, None, True)])
def test_amplitude_and_period_match_the_normal_form(model, v_ratio, near, stable) -> None:  # type: ignore[no-untyped-def]
    m = MagnetOnGuideway.from_model(model, v_ratio)
    pt = _hopf(m, near)
    hb = HarmonicBalance(model.suspension, model.guideway, kp=KP, kd=float(pt.kd[0]), v=m.v,
                         parameter="kd", harmonics=8, omega_ref=float(pt.omega[0]))
    y, kd = _cycle(hb, pt, 2e-4)
    o = hb.orbit(y, kd)
    # the normal form's amplitude at the corrected Kd (section 11): sqrt(-mu/ell)
    predicted = float(pt.amplitude(dkd=kd - float(pt.kd[0]))[0])
    assert abs(o.amplitude / predicted - 1) < 0.03, (o.amplitude, predicted)
    assert abs(o.period * float(pt.omega[0]) / (2 * np.pi) - 1) < 2e-3
    assert o.residual < 1e-12
    # sub-critical: the bifurcating cycle is unstable; super-critical: stable
    assert o.stable is stable
    fl = hb.last_floquet
    assert fl is not None and fl.certified
    # the trivial exponent (phase shift) to the truncation's accuracy
    assert fl.trivial_error < 1e-9 * float(pt.omega[0])
    assert abs(o.multipliers[o.trivial] - 1) < 1e-9


def test_jacobian_against_finite_differences(model) -> None:  # type: ignore[no-untyped-def]
    m = MagnetOnGuideway.from_model(model, 1.3)
    pt = _hopf(m, 36.41e3)
    for parameter in ("kd", "kp", "v"):
        hb = HarmonicBalance(model.suspension, model.guideway, kp=KP, kd=float(pt.kd[0]), v=m.v,
                             parameter=parameter, harmonics=5, omega_ref=float(pt.omega[0]))
        p = {"kd": 3.7e4, "kp": KP, "v": m.v}[parameter]
        y = hb.guess(2e-3, float(pt.omega[0]), KP, 3.7e4)
        y[3] += 0.01  # a second harmonic
        J, dp = hb.jacobian(y, p)
        h = 1e-7
        Jn = np.stack([(hb.residual(y + h * e, p) - hb.residual(y - h * e, p)) / (2 * h)
                       for e in np.eye(y.size)], axis=1)
        assert np.max(np.abs(J - Jn)) < 1e-6 * np.max(np.abs(J))
        hp = 1e-6 * abs(p)
        dpn = (hb.residual(y, p + hp) - hb.residual(y, p - hp)) / (2 * hp)
        assert np.max(np.abs(dp - dpn)) < 1e-5 * max(np.max(np.abs(dp)), 1e-12)


def test_convergence_in_harmonics(model) -> None:  # type: ignore[no-untyped-def]
    """A 2 mm smooth cycle: the amplitude and period settle as N grows (spectral)."""
    m = MagnetOnGuideway.from_model(model, 1.3)
    pt = _hopf(m, 36.41e3)
    amps, periods, kds = [], [], []
    for n in (3, 5, 8, 12):
        hb = HarmonicBalance(model.suspension, model.guideway, kp=KP, kd=float(pt.kd[0]), v=m.v,
                             parameter="kd", harmonics=n, omega_ref=float(pt.omega[0]))
        # the cycle at a fixed Kd: continue from a small one is not needed, the normal-form
        # guess converges at this amplitude
        y, kd = _cycle(hb, pt, 2e-3)
        o = hb.orbit(y, kd, multipliers=False)
        amps.append(o.amplitude)
        periods.append(o.period)
        kds.append(kd)
    d = np.abs(np.diff(kds))
    assert d[-1] < 1e-2 * d[0] and d[-1] < 1e-3 * kds[-1]
    assert abs(periods[-1] - periods[-2]) < 1e-6 * periods[-1]


def _lumped_ode(sus, lg, kp: float, kd: float):  # type: ignore[no-untyped-def]
    """The lumped guideway's state-space model of docs/model.md section 2, states
    (w, w', u, u', q), q = I / Delta (no clamp)."""
    def f(_t: float, x: np.ndarray) -> np.ndarray:
        w, wd, u, ud, q = x
        d, dd = w - u, wd - ud
        F = sus.C * q * q
        U = kp * (d - sus.gap) + kd * dd + sus.U_ss
        return np.array([wd, (-F - lg.c_g * wd - lg.k_g * w) / lg.m_g, ud, F / sus.M - sus.g,
                         (U - sus.R * q * d) / (2 * sus.C)])
    return f


def test_cycle_is_periodic_in_a_direct_simulation(model) -> None:  # type: ignore[no-untyped-def]
    """On the lumped guideway (a finite ODE) the HB orbit, integrated over one period from
    its own initial state, returns to it and follows the same gap."""
    sus = model.suspension
    lg = lumped_equivalent(model.beam)
    m = MagnetOnGuideway(sus, lg, 0.0)
    pt = hopf_on_line(m, kp=4e4).take([0])
    hb = HarmonicBalance(sus, lg, kp=4e4, kd=float(pt.kd[0]), v=0.0, parameter="kd",
                         harmonics=12, omega_ref=float(pt.omega[0]), clamp=False)
    hb.kp = 4e4
    y, kd = _cycle(hb, pt, 1e-3)
    o = hb.orbit(y, kd)
    assert o.stable and o.amplitude > 5e-4
    # initial state from the harmonics: W_k = -G(ik omega) F_k, W_0 = -G(0) F_0
    n = o.time.size
    Fk = np.fft.rfft(o.force) / n
    w_ = 2 * np.pi / o.period
    k = np.arange(Fk.size)
    Wk = -lg.receptance(1j * k * w_) * Fk
    Wk[n // 2 + 1:] = 0
    w0 = float(np.real(Wk[0] + 2 * np.sum(Wk[1:])))
    wd0 = float(np.real(2 * np.sum(1j * k[1:] * w_ * Wk[1:])))
    dgap = np.gradient(o.gap, o.time, edge_order=2)
    gap_c = y[: hb.basis.size] * sus.gap
    dd0 = float(w_ * (hb.basis.Et[0] @ gap_c))
    x0 = np.array([w0, wd0, w0 - o.gap[0], wd0 - dd0, o.current[0] / o.gap[0]])
    sol = solve_ivp(_lumped_ode(sus, lg, 4e4, kd), (0, o.period), x0, rtol=1e-11, atol=1e-13,
                    t_eval=o.time, method="DOP853")
    gap_sim = sol.y[0] - sol.y[2]
    assert np.max(np.abs(gap_sim - o.gap)) < 1e-3 * o.amplitude
    assert np.max(np.abs(dgap)) > 0
    # Hill's multipliers against the monodromy matrix of the same ODE (central differences
    # of the flow over one period): all five, the trivial one included
    f = _lumped_ode(sus, lg, 4e4, kd)
    scale = np.array([1e-4, 1e-3, 1e-4, 1e-3, 1.0])
    cols = []
    for i in range(5):
        e = np.zeros(5)
        e[i] = 1e-4 * scale[i]
        ends = [solve_ivp(f, (0, o.period), x0 + sgn * e, rtol=1e-12, atol=1e-14,
                          method="DOP853").y[:, -1] for sgn in (1, -1)]
        cols.append((ends[0] - ends[1]) / (2 * e[i]))
    mono = np.linalg.eigvals(np.column_stack(cols))
    hill = np.asarray(o.multipliers)
    assert hill.size == 5
    for mu in hill:
        assert np.min(np.abs(mono - mu)) < 1e-5, (mu, mono)


@pytest.mark.slow
def test_stable_branch_through_the_published_cycle() -> None:
    """1.3 c_cr, 20 / 20 kV (configs/limit-cycle.toml): harmonic balance from the settled
    cycle of `hlstab simulate` (fast solver, 20 s) converges to the same clipping cycle
    (5.5 mm, 124 ms; published), and its harmonics converge."""
    import hlstab

    cfg = "configs/limit-cycle.toml"
    res = hlstab.cycles(cfg, along="Kd", v_ratio=1.3, kp=2e4, kd=2e4, start="cycle",
                        harmonics=24, max_points=2, method="harmonic_balance")
    sim = hlstab.simulate(cfg)
    b = res.branches[0]
    assert res.branches[0].origin == "cycle" and b.columns["kd"][0] == 2e4
    a, t, mg = b.columns["amplitude"][0], b.columns["period"][0], b.columns["mean_gap"][0]
    assert abs(a / sim.cycle.amplitude - 1) < 0.01, (a, sim.cycle.amplitude)
    assert abs(t / sim.cycle.period - 1) < 0.003, (t, sim.cycle.period)
    assert abs(mg / sim.cycle.mean_gap - 1) < 0.01
    assert abs(a - 5.5e-3) < 0.1e-3 and abs(t - 0.124) < 1e-3
    # the cycle clips: the current sits at zero on a share of the period
    assert b.columns["min_current"][0] == 0 and b.columns["current_off_fraction"][0] > 0.02


def test_fold_is_where_the_branch_turns(model) -> None:  # type: ignore[no-untyped-def]
    """1.3 c_cr, Kp = 20 kV/m: the sub-critical branch runs up in Kd from the Hopf point,
    clips, turns at the located fold (no branch point lies beyond it) and comes back; the
    sampled fold curve (`folds.fold_curve`) finds the same fold."""
    import hlstab
    from hlstab.nonlinear.cycles.folds import fold_curve

    res = hlstab.cycles(v_ratio=1.3, kp=KP, along="Kd", to=6e4, harmonics=8, max_points=80,
                        method="harmonic_balance")
    b = res.branches[int(np.argmin([abs(x.hopf["kd"] - 36.41e3) for x in res.branches]))]
    kinds = [s["kind"] for s in b.special]
    assert kinds[0] == "hopf" and "clamp_onset" in kinds and "fold" in kinds
    fold = next(s for s in b.special if s["kind"] == "fold")
    kd = b.columns["kd"]
    top = int(np.argmax(kd))
    assert 0 < top < kd.size - 1  # the branch turns
    assert kd[top] <= fold["kd"] + 1.0 and fold["kd"] - kd[top] < 0.05 * (kd[top] - kd[0])
    assert np.all(np.diff(kd[:top + 1]) > 0)
    clamp = next(s for s in b.special if s["kind"] == "clamp_onset")
    assert b.hopf["kd"] < clamp["kd"] <= fold["kd"]
    fc = fold_curve(model.suspension, model.guideway, model.speed(1.3), np.array([KP]),
                    (ContinuationOptions(max_points=80, step=0.05, max_step=0.2), 8, 6e4))
    j = int(np.argmin(np.abs(fc.kd_hopf - 36.41e3)))
    assert fc.status[j] == "fold" and abs(fc.kd[j] - fold["kd"]) < 1.0


def test_a_branch_ends_exactly_on_its_bound(model) -> None:  # type: ignore[no-untyped-def]
    """With ``p_max`` (the user's ``--to``) the last point is the orbit at the bound itself,
    not the first step past it: it solves the balance at ``p = p_max`` and lies between its
    two neighbours of the same branch continued further (the unstable branch at 1.3 c_cr
    grows monotonically in Kd here)."""
    from hlstab.nonlinear.cycles.start import branch_from_hopf

    m = MagnetOnGuideway.from_model(model, 1.3)
    pt = _hopf(m, 36.41e3)
    kd0 = float(pt.kd[0])
    hb = HarmonicBalance(model.suspension, model.guideway, kp=KP, kd=kd0, v=m.v,
                         parameter="kd", harmonics=8, omega_ref=float(pt.omega[0]))
    start = HopfStart(kd0, float(pt.omega[0]), -float(pt.ell[0]) / float(pt.dmu_dkd[0]), 1e-4)
    bound = 38.0e3
    br = branch_from_hopf(hb, start, ContinuationOptions(p_min=kd0, p_max=bound, max_points=60))
    assert br.status == "bounds", br.message
    assert "reached the end" in br.message
    last = br.points[-1]
    assert abs(last.p - bound) < 1e-9 * bound
    assert all(kd0 <= bp.p <= bound for bp in br.points)
    assert float(np.max(np.abs(hb.residual(last.y, bound)))) < 1e-9
    further = branch_from_hopf(hb, start, ContinuationOptions(p_min=kd0, p_max=39.0e3,
                                                              max_points=60))
    ps = np.array([bp.p for bp in further.points])
    amps = np.array([bp.orbit.amplitude for bp in further.points])
    j = int(np.searchsorted(ps, bound))
    assert ps[j - 1] < bound < ps[j]
    assert amps[j - 1] < last.orbit.amplitude < amps[j]
    # and by the interpolation of its neighbours, to the branch's curvature
    interp = float(np.interp(bound, ps[j - 1:j + 1], amps[j - 1:j + 1]))
    assert abs(last.orbit.amplitude / interp - 1) < 2e-2


def test_a_bound_before_the_first_cycle_ends_the_branch_on_it(model) -> None:  # type: ignore[no-untyped-def]
    """A bound closer to the Hopf point than the first predicted cycle: the branch is the one
    orbit at the bound (its amplitude the normal form's there), not a first point past it."""
    from hlstab.nonlinear.cycles.start import branch_from_hopf

    m = MagnetOnGuideway.from_model(model, 1.3)
    pt = _hopf(m, 36.41e3)
    kd0 = float(pt.kd[0])
    hb = HarmonicBalance(model.suspension, model.guideway, kp=KP, kd=kd0, v=m.v,
                         parameter="kd", harmonics=8, omega_ref=float(pt.omega[0]))
    slope = -float(pt.ell[0]) / float(pt.dmu_dkd[0])
    assert slope * 1e-8 > 2.0  # the first cycle (0.1 mm) lies more than 2 V s/m past kd0
    bound = kd0 + 1.0
    br = branch_from_hopf(hb, HopfStart(kd0, float(pt.omega[0]), slope, 1e-4),
                          ContinuationOptions(p_min=kd0, p_max=bound))
    assert br.status == "bounds" and len(br.points) == 1, (br.status, br.message)
    last = br.points[0]
    assert abs(last.p - bound) < 1e-9 * bound
    assert float(np.max(np.abs(hb.residual(last.y, bound)))) < 1e-9
    predicted = float(pt.amplitude(dkd=bound - kd0)[0])
    assert abs(last.orbit.amplitude / predicted - 1) < 0.03, (last.orbit.amplitude, predicted)
    assert [sp.kind for sp in br.special] == ["hopf"]
