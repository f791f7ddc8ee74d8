"""Cycles continued along a physical [sweep] axis (docs/model.md section 13, docs/cycles.md):
`ParameterBalance` keeps the meaning of its unknowns along the branch and its Jacobian is the
residual's; a branch point along ``R`` is the cycle the ordinary Kd problem and `simulate`
find at that ``R``; the refusals are one line; the file and the JSON carry the axis."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import hlstab
from hlstab.api import ParameterError, load_config
from hlstab.model.bridge import build_model
from hlstab.nonlinear.cycles.harmonic import HarmonicBalance
from hlstab.nonlinear.cycles.parameter import ParameterBalance

GAINS = {"v_ratio": 1.3, "kp": "20 kV/m", "kd": "20 kV*s/m"}


@pytest.fixture(scope="module")
def along_r():  # type: ignore[no-untyped-def]
    return hlstab.cycles(along="R", start="cycle", harmonics=8, max_points=6, **GAINS)


def _model_at(name: str):  # type: ignore[no-untyped-def]
    cfg = load_config(None)

    def model_at(p: float):  # type: ignore[no-untyped-def]
        m = build_model(cfg.with_parameters({name: p}))
        return m.suspension, m.guideway, m.speed(1.3)

    return model_at


def test_unknowns_keep_their_meaning_and_the_jacobian_is_the_residuals() -> None:
    # along the gap: the model's own scaling (by its gap) moves, the reference's does not
    model_at = _model_at("gap")
    pb = ParameterBalance(model_at, 0.015, 2e4, 2e4, harmonics=4, omega_ref=50.0)
    y = pb.reference.guess(1e-3, 50.0, 2e4, 2e4)
    y[pb.basis.size + 2] += 0.01  # a shape with every harmonic block touched
    p = 0.02
    sus, gw, v = model_at(p)
    hb = HarmonicBalance(sus, gw, kp=2e4, kd=2e4, v=v, parameter="kd", harmonics=4, omega_ref=50.0)
    gap, q, omega = pb.split(y)
    assert np.allclose(pb.residual(y, p), hb.residual(hb.pack(gap, q, omega), 2e4), rtol=0, atol=1e-13)
    J, dp = pb.jacobian(y, p)
    h = 1e-7
    fd = np.column_stack([(pb.residual(y + h * e, p) - pb.residual(y - h * e, p)) / (2 * h)
                          for e in np.eye(y.size)])
    assert np.allclose(J, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
    dh = 1e-6
    dp_fd = (pb.residual(y, p + dh) - pb.residual(y, p - dh)) / (2 * dh)
    assert np.allclose(dp, dp_fd, rtol=1e-4, atol=1e-6 * np.abs(dp_fd).max())


def test_a_branch_point_is_the_cycle_at_that_r(along_r) -> None:  # type: ignore[no-untyped-def]
    b = along_r.branches[0]
    k = len(b) - 1
    r = float(b.columns["R"][k])
    assert len(b) == 6 and abs(r - 5.0) > 1.0  # the branch moved away from the start
    assert b.methods == ["harmonic_balance"] * len(b)
    assert "not certified" in b.message  # the cycle clips: auto fell back to harmonic balance
    c = b.columns
    cfg = load_config(None).with_parameters({"R": r})
    # the ordinary Kd problem at that R, corrected from its own simulation (a second start)
    kd = hlstab.cycles(cfg, along="Kd", start="cycle", harmonics=8, max_points=2,
                       method="harmonic_balance", **GAINS)
    o = kd.branches[0].columns
    for name in ("amplitude", "period", "mean_gap", "min_gap", "current_off_fraction"):
        assert abs(o[name][0] - c[name][k]) <= 1e-7 * abs(c[name][k]) + 1e-12, name
    sim = hlstab.simulate(cfg, v_ratio=1.3, Kp=2e4, Kd=2e4)
    assert sim.outcome == "limit_cycle"
    # 8 harmonics of a clipping cycle against the time integration
    assert abs(sim.cycle.amplitude - c["amplitude"][k]) < 0.02 * c["amplitude"][k]
    assert abs(sim.cycle.period - c["period"][k]) < 0.005 * c["period"][k]


def test_file_and_json_carry_the_axis(along_r, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    doc = json.loads(along_r.to_json())
    assert doc["along"] == "R" and doc["fixed"]["v_ratio"] == 1.3
    pts = doc["branches"][0]["points"]
    assert all(set(pt) >= {"R", "v_ratio", "kp", "kd", "amplitude", "period"} for pt in pts)
    assert pts[0]["R"] == pytest.approx(5.0, rel=1e-12) and all(pt["v_ratio"] == 1.3 for pt in pts)
    assert doc["branches"][0]["hopf"]["R"] == 5.0
    back = hlstab.open_result(along_r.to_hdf5(tmp_path / "r.h5"))
    assert back.to_dict() == along_r.to_dict()
    ds = back.to_xarray()
    assert ds["R"].attrs["units"] == "ohm" and ds.attrs["parameter"] == "R"
    assert "R [ohm]" in back.summary()
    fig = back.plot()
    assert any("R [ohm]" in a.get_xlabel() for a in fig.axes)


@pytest.mark.parametrize(("args", "word"), [
    (("--along", "R"), "--to: needed with --along R --from hopf"),
    (("--along", "M", "--from", "cycle", "--method", "shooting"), "--method: shooting"),
    (("--along", "J"), "--along: must be"),
])
def test_refusals_are_one_line(cli, args, word) -> None:  # type: ignore[no-untyped-def]
    code, out, err = cli("cycles", "--v-ratio", "1.3", *args)
    assert code == 2 and word in err and len(err.strip().splitlines()) == 1, err


def test_api_refusals_name_the_parameter() -> None:
    with pytest.raises(ParameterError, match="^to: needed along R from a Hopf point"):
        hlstab.cycles(along="R", **GAINS)
    with pytest.raises(ParameterError, match="^method: shooting"):
        hlstab.cycles(along="EI", start="cycle", method="shooting", **GAINS)
    with pytest.raises(ParameterError, match="^along: must be"):
        hlstab.cycles(along="duration", **GAINS)
    # refused before the simulation that would start the branch
    with pytest.raises(ParameterError, match="^along: m_g acts only with"):
        hlstab.cycles(along="m_g", start="cycle", **GAINS)
    with pytest.raises(ParameterError, match="^along: c_d must be set and nonzero"):
        hlstab.cycles({"guideway": {"c_d": 0.0}}, along="c_d", start="cycle", **GAINS)


def test_the_cycles_section_takes_an_axis(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from hlstab.errors import UserError
    from hlstab.runs.cycles import CyclesQuery

    cfg = load_config({"cycles": {"along": "EI"}})
    q = CyclesQuery.from_config(cfg)
    assert q.along == "EI"
    with pytest.raises(UserError, match="^to: needed along EI from a Hopf point"):
        q.check()
    bad = tmp_path / "bad.toml"
    bad.write_text('[cycles]\nalong = "duration"\n')
    code, _, err = cli("cycles", str(bad))
    assert code == 2 and "[cycles] along" in err and len(err.strip().splitlines()) == 1, err
