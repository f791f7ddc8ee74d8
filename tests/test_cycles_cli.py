"""`hlstab cycles`, `hlstab.cycles` and the cycles file (docs/model.md section 13):
the branch starts at the linear Hopf point, the file round-trips, the JSON has the
documented keys, bad input is one line with exit 2, `hlstab plot` draws the file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import hlstab
from hlstab.linear.hopf import MagnetOnGuideway, hopf_on_line

ARGS = ("--v-ratio", "1.3", "--kp", "20 kV/m", "--along", "Kd", "--to", "36.6 kV*s/m",
        "--harmonics", "5", "--max-points", "8")


@pytest.fixture(scope="module")
def result():  # type: ignore[no-untyped-def]
    return hlstab.cycles(v_ratio=1.3, kp="20 kV/m", along="Kd", to="36.6 kV*s/m", harmonics=5,
                         max_points=8)


def test_branch_starts_at_the_linear_hopf_point(result, published_model) -> None:  # type: ignore[no-untyped-def]
    pts = hopf_on_line(MagnetOnGuideway.from_model(published_model, 1.3), kp=2e4)
    assert len(result.branches) == len(pts) >= 1
    j = int(np.argmin(np.abs(pts.kd - 36.41e3)))
    b = result.branches[j]
    hopf = [s for s in b.special if s["kind"] == "hopf"]
    assert len(hopf) == 1 and abs(hopf[0]["kd"] - float(pts.kd[j])) < 1e-6 * float(pts.kd[j])
    assert abs(hopf[0]["period"] - 2 * np.pi / float(pts.omega[j])) < 1e-12
    c = b.columns
    # sub-critical: the branch lies on the stable side (Kd above the Hopf point), unstable,
    # with the amplitude growing along it; the far end bounds it
    assert np.all(c["kd"] > float(pts.kd[j])) and np.all(c["kd"] <= 36.6e3 + 1.0)
    assert np.all(b.stability == 0) and np.all(np.diff(c["amplitude"]) > 0)
    assert b.status in ("bounds", "max_points")
    assert np.all(np.abs(c["v_ratio"] - 1.3) < 1e-12) and np.all(c["kp"] == 2e4)


def test_file_round_trip_and_views(result, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path = result.to_hdf5(tmp_path / "c.h5")
    from hlstab.results.cycles import CyclesResult

    back = hlstab.open_result(path)
    assert isinstance(back, CyclesResult) and back.provenance["kind"] == "cycles"
    assert back.to_dict() == result.to_dict()
    ds = back.to_xarray()
    assert ds["amplitude"].attrs["units"] == "m" and ds.sizes["point"] == sum(len(b) for b in back.branches)
    fig = back.plot()
    assert len(fig.axes) >= 4
    assert "along kd" in back.summary() and "hopf" in back.summary()


def test_cli_json_and_plot(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    code, out, err = cli("cycles", *ARGS, "--json")
    assert code == 0, err
    doc = json.loads(out)
    point = doc["branches"][0]["points"][0]
    assert set(point) >= {"v_ratio", "kp", "kd", "amplitude", "period", "mean_gap", "min_gap",
                          "max_force", "min_current", "current_off_fraction", "stable",
                          "multipliers"}
    assert {"kind", "v_ratio", "kp", "kd", "amplitude", "period"} <= set(doc["branches"][0]["special"][0])
    out_h5 = tmp_path / "cycles.h5"
    code, out, err = cli("cycles", *ARGS, "-o", out_h5)
    assert code == 0 and out_h5.exists() and "wrote" in out, err
    code, out, err = cli("plot", out_h5)
    assert code == 0 and (tmp_path / "cycles.png").exists(), err


@pytest.mark.parametrize(("args", "word"), [
    (("--v-ratio", "1.3", "--kp", "20e3", "--along", "Foo"), "--along"),
    (("--v-ratio", "9", "--along", "Kd"), "--v-ratio"),
    (("--kp", "20e3", "--to", "abc kV"), "--to"),
    (("--v-ratio", "1.3", "--kp", "20e3", "--harmonics", "1000"), "--harmonics"),
    (("--v-ratio", "1.3", "--kp", "20 kV", "--along", "Kd"), "--kp"),
    (("--v-ratio", "1.3", "--kp", "20e3", "--from", "nowhere"), "--from"),
])
def test_bad_input_is_one_line(cli, args, word) -> None:  # type: ignore[no-untyped-def]
    cli.user_error("cycles", args, word)


def test_the_cycles_section_supplies_what_the_flags_do_not(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """[cycles] along/harmonics/max_points/to, [simulation] v_ratio and [control] Kp: the
    command needs no flag; a flag overrides the section."""
    cfg = tmp_path / "c.toml"
    cfg.write_text('[control]\nKp = "20 kV/m"\n[simulation]\nv_ratio = 1.3\n'
                   '[cycles]\nalong = "Kd"\nharmonics = 5\nmax_points = 4\nto = 36600.0\n')
    code, out, err = cli("cycles", cfg, "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["harmonics"] == 5 and doc["along"] == "kd" and doc["fixed"]["kp"] == 2e4
    pts = doc["branches"][0]["points"]
    assert 1 <= len(pts) <= 4 and all(abs(p["v_ratio"] - 1.3) < 1e-12 for p in pts)
    code, out, err = cli("cycles", cfg, "--json", "--max-points", "2")
    assert code == 0 and len(json.loads(out)["branches"][0]["points"]) <= 2, err
    cfg.write_text("[cycles]\nharmonics = 1\n")
    cli.user_error("cycles", (cfg,), "[cycles]", "harmonics")
