"""Shooting as a method of `hlstab cycles` and `hlstab.cycles` (docs/model.md section 13,
docs/cycles-methods.md): ``--method shooting``, the ``auto`` switch from harmonic balance
to shooting at the clamp onset, the corner there, grazing as the end of a branch, and the
refusals (the CLI's shooting branch to grazing: tests/test_cycles_atlas.py).

References: the normal form of section 11 (the amplitude near the Hopf point), harmonic
balance on the exact receptance (the same smooth cycle), a direct integration of the
perturbed orbit (the multipliers of a clipping cycle), the minimum gap itself (grazing).
"""

from __future__ import annotations

import numpy as np
import pytest
from clihelp import cli_user_error

import hlstab
from hlstab.linear.hopf import MagnetOnGuideway, hopf_on_line

KP = 2e4


@pytest.fixture(scope="module")
def auto_branch():  # type: ignore[no-untyped-def]
    """The default (auto) branch from the sub-critical Hopf point at 1.3 c_cr, Kp = 20 kV/m,
    cut after 30 points: harmonic balance up to the clamp onset, shooting past it."""
    res = hlstab.cycles(v_ratio=1.3, kp=KP, along="Kd", harmonics=8, max_points=30)
    return res, res.branches[int(np.argmin([abs(b.hopf["kd"] - 36.41e3) for b in res.branches]))]


def test_shooting_from_python_matches_the_normal_form_and_harmonic_balance(published_model) -> None:  # type: ignore[no-untyped-def]
    """``method="shooting"``: the branch from the Hopf point, each point made by shooting;
    its first cycle has the normal form's amplitude (measured 0.06 % at 0.2 mm) and every
    point is harmonic balance's cycle at the same Kd (amplitude to 1e-3: the fit moves the
    Hopf point by 4e-7 of Kd, which near the Hopf point changes the amplitude most)."""
    from hlstab.nonlinear.cycles.harmonic import HarmonicBalance
    from hlstab.nonlinear.cycles.shooting_start import correct

    sh = hlstab.cycles(v_ratio=1.3, kp=KP, along="Kd", to="36.6 kV*s/m", max_points=4,
                       method="shooting")
    pts = hopf_on_line(MagnetOnGuideway.from_model(published_model, 1.3), kp=KP)
    j = int(np.argmin(np.abs(pts.kd - 36.41e3)))
    b = sh.branches[j]
    assert sh.method == "shooting" and b.methods == ["shooting"] * len(b) and len(b) == 4
    c = b.columns
    assert np.all(np.diff(c["kd"]) > 0) and np.all(b.stability == 0)  # unstable, Kd up
    kd_h, omega = float(pts.kd[j]), float(pts.omega[j])
    dkd = c["kd"][0] - kd_h
    assert c["amplitude"][0] == pytest.approx(float(pts.amplitude(dkd=dkd)[j]), rel=0.01)
    assert c["period"][0] == pytest.approx(2 * np.pi / omega, rel=1e-3)
    doc = sh.to_dict()
    assert doc["method"] == "shooting" and doc["branches"][j]["points"][0]["method"] == "shooting"
    # the same cycles by harmonic balance at each Kd: the amplitude to twice what the fit's
    # shift of the Hopf point (0.017 V s/m) makes, dKd_H / (2 (Kd - Kd_H)), the period to 1e-5
    sus, gw, v = published_model.suspension, published_model.guideway, published_model.speed(1.3)
    for kd, amp, period in zip(c["kd"], c["amplitude"], c["period"], strict=True):
        hb = HarmonicBalance(sus, gw, kp=KP, kd=float(kd), v=v, parameter="kd", harmonics=8,
                             omega_ref=omega)
        yh, _ = correct(hb, hb.guess(float(amp), omega, KP, float(kd)), float(kd), tol=1e-12)
        o = hb.orbit(yh, float(kd), multipliers=False)
        assert o.amplitude == pytest.approx(amp, rel=0.02 / (kd - kd_h) + 1e-4)
        assert o.period == pytest.approx(period, rel=1e-5)


def test_auto_switches_to_shooting_at_the_clamp_onset(auto_branch) -> None:  # type: ignore[no-untyped-def]
    """Auto: harmonic balance while the cycle is smooth, shooting from the last point before
    the clamp onset on; shooting's orbit there is harmonic balance's (checked by the switch);
    the onset (Kd 42.04 kV s/m, 2.514 mm) is a corner where the branch turns back (a fold)
    and becomes stable; the clipping points are certified, not marginal."""
    res, b = auto_branch
    assert res.method == "auto"
    m = np.array(b.methods)
    k = int(np.argmax(m == "shooting"))
    assert k > 3 and np.all(m[:k] == "harmonic_balance") and np.all(m[k:] == "shooting")
    c = b.columns
    assert np.all(c["current_off_fraction"][:k] == 0)  # harmonic balance only on smooth cycles
    kinds = [s["kind"] for s in b.special]
    assert kinds[0] == "hopf" and "clamp_onset" in kinds and "fold" in kinds
    onset = next(s for s in b.special if s["kind"] == "clamp_onset")
    fold = next(s for s in b.special if s["kind"] == "fold")
    assert onset["kd"] == pytest.approx(42.042e3, abs=2.0) and fold["kd"] == onset["kd"]
    assert onset["amplitude"] == pytest.approx(2.5145e-3, rel=1e-3)
    clip = c["current_off_fraction"] > 0
    assert clip.sum() >= 3
    top = int(np.argmax(c["kd"]))
    assert np.all(np.diff(c["kd"][top:]) < 0)  # back down in Kd past the corner
    assert np.all(b.stability[clip] == 1) and np.all(b.stability[:k] == 0)
    assert np.all(np.diff(c["current_off_fraction"][clip]) > 0)


def test_clipping_multipliers_predict_the_growth_of_a_perturbation(auto_branch, published_model) -> None:  # type: ignore[no-untyped-def]
    """On a clipping point of the auto branch, the largest non-trivial multiplier of shooting
    (with saltation) against the decay of a perturbation along its eigenvector integrated
    directly for 6 periods (to 1e-3), where harmonic balance's Hill multipliers leave the
    same cycle marginal (not certified)."""
    from hlstab.nonlinear.cycles.harmonic import HarmonicBalance
    from hlstab.nonlinear.cycles.shooting_branch import shooting_problem
    from hlstab.nonlinear.cycles.shooting_start import correct, guess_from_samples

    _, b = auto_branch
    c = b.columns
    i = int(np.nonzero(c["current_off_fraction"] > 0.01)[0][0])
    kd = float(c["kd"][i])
    v = published_model.speed(1.3)
    sp = shooting_problem(published_model.suspension, published_model.guideway, KP, kd, v, "kd")
    y, _ = correct(sp, guess_from_samples(sp, kd, b.orbit_gap[i], b.orbit_current[i],
                                          float(c["period"][i])), kd)
    o = sp.orbit(y, kd)
    assert o.stability == "stable" and o.amplitude == pytest.approx(c["amplitude"][i], rel=1e-6)
    mu = np.delete(o.multipliers, o.trivial)
    k = int(np.argmax(np.abs(mu)))
    assert abs(mu[k].imag) < 1e-9 and 0.9 < mu[k].real < 1.0
    fl = sp.flight(y, kd)
    s = sp.state_scale
    w, vec = np.linalg.eig(fl.monodromy * (s[None, :] / s[:, None]))
    e = np.real(vec[:, int(np.argmin(np.abs(w - mu[k])))])
    x0, period = sp.split(y)
    # the direct integration by LSODA (independent of shooting's compiled grid flow)
    from hlstab.nonlinear.cycles.shooting import ShootingOptions, ShootingSystem

    sysm = ShootingSystem(sp.system(kd).plant, sp.guideway, ShootingOptions(method="LSODA"))
    x = x0 + 1e-4 * e * s / np.linalg.norm(e)
    dev = [np.linalg.norm((x - x0) / s)]
    for _ in range(6):
        x = sysm.flow(x, period, True, variational=False).state
        dev.append(np.linalg.norm((x - x0) / s))
    rate = (dev[-1] / dev[1]) ** (1 / 5)
    assert rate == pytest.approx(mu[k].real, abs=1e-3)
    # harmonic balance's multipliers on the same clipping cycle: not certified
    hb = HarmonicBalance(published_model.suspension, published_model.guideway, kp=KP, kd=kd, v=v,
                         parameter="kd", harmonics=8, omega_ref=2 * np.pi / float(c["period"][i]))
    from hlstab.nonlinear.cycles.start import coefficients_from_samples

    yh, _ = correct(hb, coefficients_from_samples(hb, o.gap, o.current, o.period), kd, tol=1e-10,
                    max_iter=60)
    assert hb.orbit(yh, kd).stability != "stable" or hb.orbit(yh, kd).unit_circle_tol > 1e-3


@pytest.mark.parametrize(("args", "word"), [
    (("--method", "newton"), "--method"),
    (("--method", "shooting", "--along", "v_ratio", "--kd", "40 kV*s/m"), "--method"),
])
def test_bad_method_is_one_line(args, word) -> None:  # type: ignore[no-untyped-def]
    cli_user_error("cycles", ("--v-ratio", "1.3", "--kp", "20 kV/m", *args), word)


def test_bad_method_from_python_names_the_parameter() -> None:
    from hlstab.api import ParameterError

    with pytest.raises(ParameterError, match="method"):
        hlstab.cycles(v_ratio=1.3, kp=KP, method="newton")
    with pytest.raises(ParameterError, match="method"):
        hlstab.cycles(kp=KP, kd=4e4, along="v_ratio", method="shooting")


def test_the_atlas_settles_on_the_stable_clipping_branch(auto_branch) -> None:  # type: ignore[no-untyped-def]
    """Past the corner the clipping cycles are stable (shooting's multipliers; harmonic
    balance leaves them marginal): a 7 mm closing of the gap at the Kd of the branch's last
    point settles, in the atlas, on that point's cycle (amplitude and period to 2e-3;
    measured 1e-4 along the branch, docs/cycles-methods.md)."""
    _, b = auto_branch
    c = b.columns
    i = len(b) - 1
    assert c["current_off_fraction"][i] > 0 and b.stability[i] == 1
    res = hlstab.atlas(v_ratio=[1.3], Kp=["20 kV/m"], Kd=[float(c["kd"][i])],
                       gap_offset=["-7 mm"], duration="30 s")
    assert res.outcome_names[int(np.asarray(res.outcome).reshape(-1)[0])] == "limit_cycle"
    assert float(np.asarray(res.figures["amplitude"]).reshape(-1)[0]) == pytest.approx(
        c["amplitude"][i], rel=2e-3)
    assert float(np.asarray(res.figures["period"]).reshape(-1)[0]) == pytest.approx(
        c["period"][i], rel=2e-3)


def test_the_switch_refuses_another_cycle(published_model) -> None:  # type: ignore[no-untyped-def]
    """The switch checks that shooting converged to harmonic balance's cycle: handed the
    cycle of Kd = 40 kV s/m as the last point of a branch at Kd = 41 (where the cycle is 5 %
    larger), shooting corrects to the cycle of 41.0 and the branch stops there, failed,
    with the distances in its message, keeping its points; handed the right one it goes on."""
    from hlstab.nonlinear.cycles.continuation import Branch, BranchPoint, ContinuationOptions
    from hlstab.nonlinear.cycles.harmonic import HarmonicBalance
    from hlstab.nonlinear.cycles.shooting_branch import shooting_problem, switch_to_shooting
    from hlstab.nonlinear.cycles.shooting_start import correct

    sus, gw, v = published_model.suspension, published_model.guideway, published_model.speed(1.3)
    hb = HarmonicBalance(sus, gw, kp=KP, kd=40e3, v=v, parameter="kd", harmonics=12,
                         omega_ref=71.9)
    yh, _ = correct(hb, hb.guess(2.2e-3, 71.9, KP, 40e3), 40e3, tol=1e-12)
    o = hb.orbit(yh, 40e3)
    assert o.current_off_fraction == 0 and o.stability == "unstable"
    tangent = np.zeros(yh.size + 1)
    tangent[-1] = 1.0
    sp = shooting_problem(sus, gw, KP, 40e3, v, "kd")
    wrong = Branch(points=[BranchPoint(p=41.0e3, y=yh, tangent=tangent, orbit=o)], status="switch",
                   message="the cycle starts to clip")
    out = switch_to_shooting(wrong, sp, ContinuationOptions(max_points=3))
    assert out.status == "failed" and "another cycle" in out.message and len(out.points) == 1
    right = Branch(points=[BranchPoint(p=40e3, y=yh, tangent=tangent, orbit=o)], status="switch",
                   message="the cycle starts to clip")
    out = switch_to_shooting(right, sp, ContinuationOptions(max_points=2))
    assert out.status == "max_points", out.message
    assert [bp.orbit.method for bp in out.points] == ["shooting", "shooting"]
    assert out.points[0].orbit.amplitude == pytest.approx(o.amplitude, rel=1e-4)
