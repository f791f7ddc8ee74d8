"""The fold curve in a cycles file (`hlstab cycles --fold-curve`, docs/model.md section 13):
CLI and JSON keys, the file round trip, the reader refusing a tampered curve, the Python
entry, and the charts that draw it (gain-plane panel with the band, basin-free panel of
`hlstab plot cycles.h5`)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from clihelp import cli_invoke, cli_user_error

ARGS = ("--v-ratio", "1.3", "--kp", "20 kV/m", "--along", "Kd", "--from", "hopf", "--to",
        "60 kV*s/m", "--harmonics", "8", "--max-points", "40")


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    import hlstab

    tmp = tmp_path_factory.mktemp("foldfile")
    out = tmp / "c.h5"
    code, stdout, err = cli_invoke("cycles", *ARGS, "--fold-curve", "--fold-to", "21 kV/m",
                                   "--fold-points", "8", "-o", out, "--json")
    assert code == 0, err
    (tmp / "c.json").write_text(stdout)
    hlstab.stability_map(v_ratio=[1.3], Kp={"start": "5 kV/m", "stop": "40 kV/m", "num": 15},
                         Kd={"start": "20 kV*s/m", "stop": "60 kV*s/m", "num": 11},
                         path=tmp / "s.h5")
    return {"cycles": out, "json": tmp / "c.json", "sweep": tmp / "s.h5", "tmp": tmp}


def test_json_keys_and_the_curve(files: dict[str, Path]) -> None:
    doc = json.loads(files["json"].read_text())
    curves = doc["fold_curves"]
    assert len(curves) == 1  # --fold-to: one direction
    c = curves[0]
    assert c["end"] == "bounds" and c["direction"] == 1 and "left" in c["message"]
    pts = c["points"]
    assert 3 <= len(pts) <= 8
    for p in pts:
        assert {"kp", "kd", "amplitude", "period", "v_ratio", "kd_hopf", "turns", "method"} <= set(p)
        assert p["turns"] and p["method"] == "onset" and p["v_ratio"] == pytest.approx(1.3)
        # the band: the fold lies 5-6 kV s/m above the Hopf boundary at 1.3 c_cr
        assert 5e3 < p["kd"] - p["kd_hopf"] < 6.5e3
    # it starts at the branch's own located fold
    branch = doc["branches"][0]
    fold = next(s for s in branch["special"] if s["kind"] == "fold")
    assert pts[0]["kp"] == 2e4 and abs(pts[0]["kd"] - fold["kd"]) < 0.5
    assert pts[-1]["kp"] >= 21e3 > pts[-2]["kp"]


def test_round_trip_and_views(files: dict[str, Path]) -> None:
    import hlstab

    res = hlstab.open_result(files["cycles"])
    doc = json.loads(files["json"].read_text())
    assert res.to_dict()["fold_curves"] == doc["fold_curves"]
    assert "fold_curves=1" in repr(res)
    assert "fold curve 0" in res.summary() and "end: bounds" in res.summary()
    ds = res.to_xarray()
    assert ds["fold_kd"].dims == ("fold_point",) and ds["fold_kd"].attrs["units"] == "V*s/m"
    assert np.array_equal(ds["fold_kp"].values, res.fold_curves[0].columns["kp"])
    (v, kp, kd, kd_hopf), = res.fold_lines()
    assert v == pytest.approx(1.3) and np.all(np.diff(kp) > 0) and np.all(kd > kd_hopf)


@pytest.mark.parametrize(("edit", "words"), [
    (lambda g: g["kd"].attrs.__setitem__("units", "V/m"), "units"),
    (lambda g: g.attrs.__setitem__("status", "jumped"), "unknown end"),
    (lambda g: g["turn_after"].__setitem__(0, 1.0), "fold check"),
    (lambda g: g["kp"].__setitem__(1, np.nan), "not finite"),
])
def test_reader_refuses_a_tampered_curve(files: dict[str, Path], edit, words: str) -> None:  # type: ignore[no-untyped-def]
    import hlstab
    from hlstab.errors import UserError

    bad = files["tmp"] / "bad.h5"
    shutil.copy(files["cycles"], bad)
    with h5py.File(bad, "r+") as f:
        edit(f["fold_curve_0"])
    with pytest.raises(UserError, match=words):
        hlstab.open_result(bad)
    shutil.copy(files["cycles"], bad)  # a shortened dataset
    with h5py.File(bad, "r+") as f:
        data = f["fold_curve_0/kd"][()][:-1]
        attrs = dict(f["fold_curve_0/kd"].attrs)
        del f["fold_curve_0/kd"]
        f["fold_curve_0"].create_dataset("kd", data=data).attrs.update(attrs)
    with pytest.raises(UserError, match="length"):
        hlstab.open_result(bad)


def test_refusals_before_any_work(files: dict[str, Path]) -> None:
    out = files["tmp"] / "x.h5"
    cli_user_error("cycles", ("--kd", "40 kV*s/m", "--kp", "20 kV/m", "--along", "v_ratio",
                              "--fold-curve", "-o", out), "--fold-curve", "Kd")
    cli_user_error("cycles", (*ARGS, "--fold-to", "30 kV/m"), "--fold-to", "--fold-curve")
    cli_user_error("cycles", (*ARGS, "--fold-curve", "--fold-points", "1"), "--fold-points")
    cli_user_error("cycles", (*ARGS, "--fold-curve", "--fold-to", "fast"), "--fold-to")
    assert not out.exists()
    import hlstab
    from hlstab.api import ParameterError

    with pytest.raises(ParameterError, match="fold_curve"):
        hlstab.cycles(along="Kp", kd="40 kV*s/m", fold_curve=True)
    with pytest.raises(ParameterError, match="fold_to"):
        hlstab.cycles(v_ratio=1.3, kp="20 kV/m", fold_curve=True, fold_to="fast")
    with pytest.raises(ParameterError, match="fold_points"):
        hlstab.cycles(v_ratio=1.3, kp="20 kV/m", fold_curve=True, fold_points=1)


def test_gain_plane_chart_draws_the_curve_and_its_band(files: dict[str, Path]) -> None:
    import hlstab
    from hlstab.results.charts import build_figure

    (_, kp, kd, _), = hlstab.open_result(files["cycles"]).fold_lines()
    fig = build_figure(files["sweep"], cycles=files["cycles"])
    ax = next(a for a in fig.axes if str(a.get_label()).startswith("v_ratio=1.3"))
    curve = [ln for ln in ax.get_lines() if ln.get_label() == "fold curve of cycles"]
    assert len(curve) == 1
    x, y = curve[0].get_data()
    assert np.allclose(np.asarray(x) * 1e3, kp) and np.allclose(np.asarray(y) * 1e3, kd)
    band = [c for c in ax.collections if c.get_gid() == "bistable band"]
    assert len(band) == 1 and band[0].get_hatch()
    # and the PNG through the CLI differs from the chart without it (pixels drawn)
    with_c, without = files["tmp"] / "with.png", files["tmp"] / "without.png"
    assert cli_invoke("plot", files["sweep"], "--cycles", files["cycles"], "-o", with_c)[0] == 0
    assert cli_invoke("plot", files["sweep"], "-o", without)[0] == 0
    from matplotlib.image import imread

    a, b = imread(with_c), imread(without)
    assert a.shape == b.shape
    red = (a[..., 0] > 0.7) & (a[..., 1] < 0.35) & (a[..., 2] < 0.35)
    red0 = (b[..., 0] > 0.7) & (b[..., 1] < 0.35) & (b[..., 2] < 0.35)
    assert red.sum() > red0.sum() + 50


def test_cycles_chart_has_the_fold_panel(files: dict[str, Path]) -> None:
    import hlstab

    res = hlstab.open_result(files["cycles"])
    fig = res.plot()
    labels = [ln.get_label() for a in fig.axes for ln in a.get_lines()]
    assert any(str(s).startswith("fold of cycles, v/c_cr = 1.3") for s in labels)
    assert "Hopf boundary (linear)" in labels
    res.fold_curves = []
    assert not any(str(s).startswith("fold of cycles, v/c") for a in res.plot().axes
                   for s in (ln.get_label() for ln in a.get_lines()))
