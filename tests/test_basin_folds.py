"""The folds of cycles (`hlstab cycles`, docs/model.md section 13) on the basin maps and the
gain-plane charts (`hlstab plot basin.h5 --cycles cycles.h5`, `hlstab plot sweep.h5 --cycles
cycles.h5`): the fold that the cycles file holds is drawn on the panel of its speed, and the
wrong combinations are refused in one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from clihelp import cli_invoke, cli_user_error

BASIN = """
[basin]
v_ratio = [1.3]
Kp = ["19 kV/m", "20 kV/m", "21 kV/m"]
Kd = ["38 kV*s/m", "41 kV*s/m", "44 kV*s/m"]
duration = "6 s"
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    import hlstab

    tmp = tmp_path_factory.mktemp("folds")
    (tmp / "b.toml").write_text(BASIN)
    code, _, err = cli_invoke("basin", tmp / "b.toml", "-o", tmp / "b.h5", "--jobs", "1")
    assert code == 0, err
    hlstab.cycles(v_ratio=1.3, kp="20 kV/m", along="Kd", to="60 kV*s/m", method="harmonic_balance",
                  path=tmp / "c13.h5")
    hlstab.cycles(v_ratio=0.5, kp="20 kV/m", along="Kd", to="0 kV*s/m", method="harmonic_balance",
                  path=tmp / "c05.h5")
    hlstab.stability_map(v_ratio=[0.5, 1.3], Kp={"start": 0, "stop": "60 kV/m", "num": 21},
                         Kd={"start": 0, "stop": "100 kV*s/m", "num": 21}, path=tmp / "s.h5")
    return {"basin": tmp / "b.h5", "c13": tmp / "c13.h5", "c05": tmp / "c05.h5", "sweep": tmp / "s.h5",
            "tmp": tmp}


def test_the_fold_of_the_file_is_on_the_map(files: dict[str, Path]) -> None:
    import hlstab
    from hlstab.results.charts import build_figure

    folds = hlstab.open_result(files["c13"]).fold_points()
    assert folds.shape[1] == 3 and folds.shape[0] >= 1
    v, kp, kd = folds[0]
    # the fold of the sub-critical branch at 1.3 c_cr, Kp = 20 kV/m lies above the Hopf point
    # (36.41 kV s/m) where the unstable branch turns (at its clamp onset, 42.04 kV s/m, docs/cycles.md)
    assert v == pytest.approx(1.3) and kp == pytest.approx(20e3)
    assert 38e3 < kd < 46e3
    fig = build_figure(files["basin"], cycles=files["c13"])
    lines = [line for ax in fig.axes for line in ax.get_lines() if line.get_label() == "fold of cycles"]
    assert lines, "no fold drawn"
    x, y = lines[0].get_data()
    assert np.allclose(np.asarray(x) * 1e3, folds[:, 1]) and np.allclose(np.asarray(y) * 1e3, folds[:, 2])
    # without the option no fold is drawn
    plain = build_figure(files["basin"])
    assert not [ln for ax in plain.axes for ln in ax.get_lines() if ln.get_label() == "fold of cycles"]


def test_cli_draws_it_and_refuses_what_does_not_fit(files: dict[str, Path]) -> None:
    out = files["tmp"] / "map.png"
    code, stdout, err = cli_invoke("plot", files["basin"], "--cycles", files["c13"], "-o", out)
    assert code == 0, err
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "wrote" in stdout
    # folds at another speed than the map's
    cli_user_error("plot", (files["basin"], "--cycles", files["c05"], "-o", out), "--cycles", "none at")
    # --cycles on a file that is not a basin
    cli_user_error("plot", (files["c13"], "--cycles", files["c13"], "-o", files["tmp"] / "x.png"),
                      "--cycles", "basin")
    # a missing cycles file
    cli_user_error("plot", (files["basin"], "--cycles", files["tmp"] / "nope.h5", "-o", out), "nope.h5")


def test_basin_plot_output_never_overwrites_its_source(files: dict[str, Path]) -> None:
    import hlstab
    from hlstab.errors import UserError

    res = hlstab.open_result(files["basin"])
    before = files["basin"].read_bytes()
    with pytest.raises(UserError):
        res.plot(files["basin"])  # a chart over its own HDF5 file (named .h5: refused too)
    alias = files["tmp"] / "b.png"
    alias.symlink_to(files["basin"])
    with pytest.raises(UserError):
        res.plot(alias)  # through a symlink with a chart's name
    assert files["basin"].read_bytes() == before


def test_the_fold_is_on_the_gain_plane_panel_of_its_speed(files: dict[str, Path]) -> None:
    import hlstab
    from hlstab.results.charts import build_figure

    folds = hlstab.open_result(files["c13"]).fold_points()
    fig = build_figure(files["sweep"], cycles=files["c13"])
    drawn = {str(ax.get_label()): [ln for ln in ax.get_lines() if ln.get_label() == "fold of cycles"]
             for ax in fig.axes if str(ax.get_label()).startswith("v_ratio=")}
    assert set(drawn) == {"v_ratio=0.5", "v_ratio=1.3"}
    assert not drawn["v_ratio=0.5"] and len(drawn["v_ratio=1.3"]) == 1
    x, y = drawn["v_ratio=1.3"][0].get_data()
    assert np.allclose(np.asarray(x) * 1e3, folds[:, 1]) and np.allclose(np.asarray(y) * 1e3, folds[:, 2])
    out = files["tmp"] / "gain.png"
    code, _, err = cli_invoke("plot", files["sweep"], "--cycles", files["c13"], "-o", out)
    assert code == 0, err
    cli_user_error("plot", (files["sweep"], "--cycles", files["c13"], "--layout", "overlay", "-o", out),
                   "--cycles", "panels")
    cli_user_error("plot", (files["sweep"], "--cycles", files["c05"], "--speeds", "1.3", "-o", out),
                   "--cycles", "none at")


def test_a_fold_curve_is_drawn_whole_on_the_map_with_its_band(files: dict[str, Path]) -> None:
    """A cycles file with a fold curve (`hlstab cycles --fold-curve`): the basin map draws the
    curve (not only the branch's fold) and hatches the bistable band under it."""
    import hlstab
    from hlstab.results.charts import build_figure
    from hlstab.runs.fold_curves import add_fold_curves

    res = hlstab.open_result(files["c13"])
    add_fold_curves(hlstab.load_config(None), res, to=21e3, max_points=3)
    with_curve = files["tmp"] / "c13-curve.h5"
    res.to_hdf5(with_curve)
    (_, kp, kd, kd_hopf), = hlstab.open_result(with_curve).fold_lines()
    assert kp.size == 3 and np.all(kd > kd_hopf)
    fig = build_figure(files["basin"], cycles=with_curve)
    ax = fig.axes[0]
    curve = [ln for ln in ax.get_lines() if ln.get_label() == "fold curve of cycles"]
    assert len(curve) == 1
    x, y = curve[0].get_data()
    assert np.allclose(np.asarray(x) * 1e3, kp) and np.allclose(np.asarray(y) * 1e3, kd)
    assert [c for c in ax.collections if c.get_gid() == "bistable band"]
