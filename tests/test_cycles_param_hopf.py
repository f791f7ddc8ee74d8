"""Branches from Hopf points along a physical [sweep] axis (docs/model.md sections 11 and 13,
docs/cycles.md): the located point against the Kd boundary at that value and the brute-force
count on both sides, ``dmu/dp`` against the boundary's motion, the branch's first amplitudes
against the normal form ``sqrt((p - p0) / slope)`` (sub- and super-critical), a branch point
against the ordinary Kd problem at that value; the notes on count changes that are no Hopf
point; the CLI's JSON, its no-Hopf-point message and its range refusals (one line)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import hlstab
from hlstab.api import ParameterError, load_config
from hlstab.linear.counting import count_direct
from hlstab.linear.hopf import MagnetOnGuideway, hopf_on_line
from hlstab.linear.parameter_hopf import explain_counts, hopf_along_parameter
from hlstab.model.bridge import build_model

KP = 2e4
#: (v_ratio, fixed Kd, the range of R): the sub-critical case next to the published boundary
#: (36.41 kV s/m at R = 5 ohm) and a super-critical one at 0.5 c_cr
SUB = (1.3, 3.6e4, (5.0, 6.5))
SUPER = (0.5, 1.55e4, (4.0, 5.0))


#: a lumped guideway on which, along m_g, a pair of crossings with Kd = 16 kV s/m vanishes
#: (near 161.7 t, where Kd_b's extremum passes the row) next to the Hopf point (148 t)
LUMPED = {"guideway": {"model": "lumped", "k_g": 2e8, "m_g": 5000.0, "c_g": 1e5}}


def magnet_at(name: str, v_ratio: float, config: dict | None = None) -> Callable[[float], MagnetOnGuideway]:  # type: ignore[type-arg]
    cfg = load_config(config)

    def at(p: float) -> MagnetOnGuideway:
        m = build_model(cfg.with_parameters({name: p}))
        return MagnetOnGuideway(m.suspension, m.guideway, m.speed(v_ratio))

    return at


@pytest.mark.parametrize(("name", "case", "config"), [
    ("R", SUB, None), ("R", SUPER, None), ("EI", (1.3, 3.6e4, (1e10, 1e11)), None),
    ("m_g", (0.0, 1.6e4, (1.3e5, 1.7e5)), LUMPED),
])
def test_the_hopf_point_is_on_the_kd_boundary_there(name, case, config) -> None:  # type: ignore[no-untyped-def]
    v_ratio, kd, (lo, hi) = case
    at = magnet_at(name, v_ratio, config)
    found = hopf_along_parameter(at, KP, kd, lo, hi, name=name)
    assert len(found) == 1 and found.notes == ()
    p0, w0 = float(found.p[0]), float(found.points.omega[0])
    assert lo < p0 < hi
    # second route: the Hopf points along Kd of the model at p0 (the speed ratio held)
    line = hopf_on_line(at(p0), kp=KP)
    j = int(np.argmin(np.abs(line.omega - w0)))
    assert abs(line.kd[j] - kd) <= 1e-8 * kd and abs(line.omega[j] - w0) <= 1e-8 * w0
    assert found.points.ell[0] == pytest.approx(float(line.ell[j]), rel=1e-6)
    # the brute-force count on both sides: the pair is in Re s > 0 on the side dmu/dp says
    dmu = float(found.dmu_dp[0])
    side = [count_direct(at(p0 * (1 + s * 1e-3)).characteristic(), KP, kd) for s in (-1.0, 1.0)]
    assert all(res < 0.1 for _, res in side)
    assert side[1][0] - side[0][0] == 2 * np.sign(dmu)
    # dmu/dp against the boundary's motion: mu = 0 on it, so dmu/dp = -dmu/dKd dKd_b/dp
    h = 1e-4 * p0
    kd_b = [float(hopf_on_line(at(p0 + s * h), kp=KP).kd[j]) for s in (1.0, -1.0)]
    assert dmu == pytest.approx(-float(line.dmu_dkd[j]) * (kd_b[0] - kd_b[1]) / (2 * h), rel=1e-5)
    assert found.slope[0] == pytest.approx(-found.points.ell[0] / dmu, rel=1e-12)


def test_a_real_root_through_zero_is_noted_not_a_hopf_point() -> None:
    # Kp_min grows with R and passes Kp = 20 kV/m near 16.3 ohm: the count goes up by one
    found = hopf_along_parameter(magnet_at("R", 1.3), KP, 3.6e4, 10.0, 20.0, name="R", unit="ohm")
    assert len(found) == 0
    assert found.counts[0] == 0 and found.counts[-1] == 1
    assert len(found.notes) == 1 and "a real root crosses 0 between R = 16" in found.notes[0]
    assert "not a Hopf point" in found.notes[0]


def test_a_pole_of_the_curve_is_not_a_hopf_point() -> None:
    # at 1.3 c_cr, 20/20 kV the crossing near 294 rad/s has Kp_b - Kp through infinity (from
    # -1.3e11 to +9.7e11 V/m) between rho = 98.3 and 98.5 kg/m: no root, the count stays 2
    found = hopf_along_parameter(magnet_at("rho", 1.3), KP, 2e4, 90.0, 110.0, name="rho")
    assert len(found) == 0 and found.notes == () and np.all(found.counts == 2)


def test_a_crossing_that_does_not_solve_is_noted_not_dropped(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from hlstab.linear import parameter_hopf

    monkeypatch.setattr(parameter_hopf, "SOLVE_TOL", 0.0)  # no solve is accepted
    found = hopf_along_parameter(magnet_at("R", 1.3), KP, 3.6e4, 5.0, 6.5, name="R", unit="ohm")
    assert len(found) == 0 and len(found.notes) == 2
    assert "a Hopf crossing between R = 5.9" in found.notes[0] and "did not solve" in found.notes[0]
    assert "the unstable count goes from 2 to 0 between R = 5.9" in found.notes[1]


def test_count_changes_the_points_do_not_explain_are_noted() -> None:
    grid = np.array([1.0, 2.0, 3.0, 4.0, 5.0])

    def at(p: float) -> str:
        return f"p = {p:g}"

    # a +2 explained by a Hopf point with dmu/dp > 0, then a +2 and a -1 with none
    notes = explain_counts(grid, np.array([0, 2, 4, 3, -1]), np.array([1.5]), np.array([0.3]),
                           [0.0] * 5, 1.0, at)
    assert len(notes) == 3
    assert "not settled at 1 scan value(s), first at p = 5" in notes[0]
    assert "from 2 to 4 between p = 2 and p = 3" in notes[1] and "a pair not resolved" in notes[1]
    assert "from 4 to 3 between p = 3 and p = 4" in notes[2] and "an odd change" in notes[2]
    # the same counts with the Hopf points (and direction) that explain them: no note
    assert explain_counts(grid[:4], np.array([2, 0, 0, 2]), np.array([1.2, 3.7]),
                          np.array([-1.0, 2.0]), [0.0] * 4, 1.0, at) == []


@pytest.fixture(scope="module")
def branches():  # type: ignore[no-untyped-def]
    out = {}
    for key, (v_ratio, kd, (lo, hi)) in (("sub", SUB), ("super", SUPER)):
        to = hi if key == "sub" else lo
        out[key] = hlstab.cycles(along="R", start="hopf", v_ratio=v_ratio, kp=KP, kd=kd, to=to,
                                 harmonics=6, max_points=8, method="harmonic_balance")
    return out


@pytest.mark.parametrize("key", ["sub", "super"])
def test_first_amplitudes_follow_the_normal_form(branches, key) -> None:  # type: ignore[no-untyped-def]
    res = branches[key]
    assert len(res.branches) == 1
    b = res.branches[0]
    h = b.hopf
    c = b.columns
    r0, slope = h["R"], h["slope"]
    # sub-critical (ell > 0): the unstable cycle on the stable side, R > R0 here; super: stable, R < R0
    assert (h["ell"] > 0) == (key == "sub") and (slope > 0) == (key == "sub")
    small = c["amplitude"] <= 2.5e-4
    assert small.sum() >= 4
    predicted = np.sqrt((c["R"][small] - r0) / slope)
    assert np.allclose(c["amplitude"][small], predicted, rtol=5e-3, atol=0)
    assert np.all(b.stability[small] == (0 if key == "sub" else 1))
    assert c["period"][0] == pytest.approx(2 * np.pi / h["omega"], rel=1e-3)
    hopf = [s for s in b.special if s["kind"] == "hopf"]
    assert len(hopf) == 1 and hopf[0]["R"] == h["R"] and hopf[0]["v_ratio"] == h["v_ratio"]


def test_a_branch_point_is_the_kd_problems_cycle_at_that_r(branches) -> None:  # type: ignore[no-untyped-def]
    from hlstab.nonlinear.cycles.continuation import Continuation, ContinuationOptions
    from hlstab.nonlinear.cycles.harmonic import HarmonicBalance

    v_ratio, kd, _ = SUB
    b = branches["sub"].branches[0]
    k = len(b) - 1
    r = float(b.columns["R"][k])
    m = build_model(load_config(None).with_parameters({"R": r}))
    line = hopf_on_line(MagnetOnGuideway(m.suspension, m.guideway, m.speed(v_ratio)), kp=KP)
    j = int(np.argmin(np.abs(line.kd - kd)))
    # the ordinary Kd problem at R, corrected at Kd = kd from its own normal-form cycle
    amp = float(line.amplitude(dkd=kd - line.kd[j])[j])
    hb = HarmonicBalance(m.suspension, m.guideway, kp=KP, kd=kd, v=m.speed(v_ratio), parameter="kd",
                         harmonics=6, omega_ref=float(line.omega[j]))
    y = hb.guess(amp, float(line.omega[j]), KP, kd)
    ps = hb.p_scale
    e_p = np.zeros(y.size + 1)
    e_p[-1] = 1.0
    opts = ContinuationOptions(max_iter=60, divergence=1e6)
    z, _ = Continuation(hb, ps, opts).correct(np.concatenate([y, [kd / ps]]), e_p)
    o = hb.orbit_shape(z[:-1], z[-1] * ps)
    assert abs(z[-1] * ps - kd) < 1e-9 * kd
    for name in ("amplitude", "period", "mean_gap", "min_gap"):
        assert abs(getattr(o, name) - b.columns[name][k]) <= 1e-7 * abs(b.columns[name][k]), name
    assert b.columns["amplitude"][k] > 2.5e-4  # a cycle away from the Hopf point


def test_cli_json_carries_r_and_the_file_reads_back(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "r.h5"
    code, text, err = cli("cycles", "--v-ratio", "1.3", "--kp", "20 kV/m", "--kd", "36 kV*s/m",
                          "--along", "R", "--from", "hopf", "--to", "6.5 ohm", "--harmonics", "4",
                          "--max-points", "3", "--json", "-o", str(out))
    assert code == 0, err
    doc = json.loads(text)
    assert doc["along"] == "R" and doc["fixed"] == {"v_ratio": 1.3, "kp": 2e4, "kd": 3.6e4}
    (br,) = doc["branches"]
    found = hopf_along_parameter(magnet_at("R", 1.3), KP, 3.6e4, 5.0, 6.5)
    assert br["origin"] == "hopf" and br["hopf"]["R"] == pytest.approx(float(found.p[0]), rel=1e-12)
    assert br["hopf"]["v_ratio"] == 1.3 and br["hopf"]["slope"] > 0
    assert all(set(pt) >= {"R", "v_ratio", "kp", "kd", "amplitude", "period"} for pt in br["points"])
    assert [s["kind"] for s in br["special"]] == ["hopf"] and "R" in br["special"][0]
    back = hlstab.open_result(out)
    assert back.to_dict() == doc
    assert "from the Hopf point R = 5.967 ohm" in back.summary()


@pytest.mark.parametrize(("args", "word"), [
    (("--to", "5.5 ohm"), "to: no Hopf point along R between 5 and 5.5 ohm at Kp = 20 kV/m, "
     "Kd = 36 kV s/m, v/c_cr = 1.3 (the unstable count is 2 all along"),
    (("--to", "1e9 ohm"), "--to: must be between 0.0001 and 10000 ohm, got 1e+09 ohm"),
    (("--to", "5 ohm"), "to: must differ from the config's R = 5 ohm"),
    (("--to", "6 kg"), "--to: expected a quantity in ohm"),
    ((), "--to: needed with --along R --from hopf"),
    (("--to", "6 ohm", "--method", "shooting"), "--method: shooting continues along Kp or Kd only"),
])
def test_cli_refusals_are_one_line(cli, args, word) -> None:  # type: ignore[no-untyped-def]
    code, _, err = cli("cycles", "--v-ratio", "1.3", "--kp", "20 kV/m", "--kd", "36 kV*s/m",
                       "--along", "R", "--from", "hopf", *args)
    assert code == 2 and word in err and len(err.strip().splitlines()) == 1, err


def test_api_no_hopf_point_names_to() -> None:
    with pytest.raises(ParameterError, match="^to: no Hopf point along gap between"):
        hlstab.cycles(along="gap", start="hopf", v_ratio=1.3, kp=KP, kd=3.6e4, to="16 mm")
    with pytest.raises(ParameterError, match="^to: must be between"):
        hlstab.cycles(along="gap", start="hopf", v_ratio=1.3, kp=KP, kd=3.6e4, to="2 m")


def test_auto_stays_with_harmonic_balance_and_flags_the_clipping_points() -> None:
    # the super-critical stable cycle at 0.5 c_cr grows as R falls and starts to clip near 2.4 ohm
    res = hlstab.cycles(along="R", start="hopf", v_ratio=0.5, kp=KP, kd=SUPER[1], to="2.3 ohm",
                        harmonics=4, max_points=40)
    (b,) = res.branches
    assert b.methods == ["harmonic_balance"] * len(b)
    assert b.status == "bounds" and b.columns["current_off_fraction"][-1] > 0
    onset = [s for s in b.special if s["kind"] == "clamp_onset"]
    assert len(onset) == 1 and 2.3 < onset[0]["R"] < b.hopf["R"]
    assert "their multipliers are not certified" in b.message
