"""The Hopf datasets of sweep files: /boundaries/<i>/{ell, criticality, bautin_*}."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

import hlstab
from hlstab.config.schema import Config
from hlstab.linear.hopf import MagnetOnGuideway, hopf_points
from hlstab.model.bridge import build_model


def test_sweep_file_carries_ell_and_criticality(tmp_path: Path) -> None:
    path = tmp_path / "s.h5"
    grid = {"start": 0, "stop": "60 kV/m", "num": 21}
    hlstab.stability_map(v_ratio=[0.5, 1.3], Kp=grid,
                         Kd={"start": 0, "stop": "100 kV*s/m", "num": 21},
                         verdicts_only=True, path=path)
    model = build_model(Config())
    with h5py.File(path, "r") as f:
        for i, v_ratio in enumerate((0.5, 1.3)):
            g = f[f"boundaries/{i}"]
            omega = g["omega"][()]
            ell, crit = g["ell"][()], g["criticality"][()]
            assert ell.shape == omega.shape and crit.dtype == np.int8
            for name in ("ell", "criticality", "bautin_kp", "bautin_kd", "bautin_omega"):
                assert g[name].attrs["units"] and g[name].attrs["description"]
                assert g[name].attrs["dims"] in ("sample", "bautin")
            assert np.all(np.isnan(ell[~(omega > 0)])) and np.all(crit[~(omega > 0)] == 0)
            pts = hopf_points(MagnetOnGuideway.from_model(model, v_ratio), g["kp"][()],
                              g["kd"][()], omega)
            np.testing.assert_array_equal(crit, pts.criticality)
            np.testing.assert_allclose(ell, pts.ell, rtol=1e-12)
            assert set(np.unique(crit[omega > 0])) >= {-1, 1}
            # each Bautin point lies on the curve, between samples of opposite criticality
            for w in g["bautin_omega"][()]:
                j = np.nonzero((omega[:-1] <= w) & (omega[1:] >= w))[0]
                assert any(crit[k] * crit[k + 1] == -1 for k in j)
    res = hlstab.open_result(path)
    assert "ell" in res.boundaries[1].extra  # type: ignore[attr-defined]


def test_gain_plane_chart_draws_criticality(tmp_path: Path) -> None:
    from matplotlib.colors import to_hex

    from hlstab.plot.draw import CRITICALITY_STYLE
    from hlstab.plot.gain_plane import gain_plane_figure
    from hlstab.results.sweep import SweepResult

    path = tmp_path / "s.h5"
    hlstab.stability_map(v_ratio=[1.3], Kp={"start": 0, "stop": "60 kV/m", "num": 21},
                         Kd={"start": 0, "stop": "100 kV*s/m", "num": 21},
                         verdicts_only=True, path=path)
    data = SweepResult.from_hdf5(path)
    fig = gain_plane_figure(data)
    ax = next(a for a in fig.axes if a.get_label().startswith("v_ratio=1.3"))
    lines = [ln for ln in ax.get_lines() if ln.get_gid() == "boundary"]
    colours = {to_hex(ln.get_color()) for ln in lines}
    assert to_hex(CRITICALITY_STYLE[1]["color"]) in colours  # the sub-critical line at 36 kV s/m
    assert to_hex(CRITICALITY_STYLE[-1]["color"]) in colours  # the super-critical oval part
    sub = next(ln for ln in lines if to_hex(ln.get_color()) == to_hex(CRITICALITY_STYLE[1]["color"]))
    assert sub.get_linestyle() != "-"
    y = np.asarray(sub.get_ydata(), float)
    assert np.nanmin(np.abs(y - 36.4)) < 1.0  # passes the almost horizontal line (kV s/m)
    labels = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert "boundary, super-critical Hopf" in labels and "boundary, sub-critical Hopf" in labels


def test_eigenvalue_chart_labels_the_crossing_by_criticality(tmp_path: Path) -> None:
    from hlstab.plot.derived import crossing_criticality
    from hlstab.plot.speed import eigenvalue_figure
    from hlstab.results.sweep import SweepResult

    path = tmp_path / "v.h5"
    hlstab.stability_map(v_ratio={"start": 1.25, "stop": 1.40, "num": 16}, Kp="20 kV/m",
                         Kd="40 kV*s/m", path=path)
    data = SweepResult.from_hdf5(path)
    exact = hlstab.hopf_points(Kp="20 kV/m", Kd="40 kV*s/m", v_range=(1.25, 1.40))
    assert len(exact) == 1
    v = float(exact.v_ratio[0])
    assert crossing_criticality(data, v) == exact.to_dict()["points"][0]["criticality"] == "sub"
    fig = eigenvalue_figure(data)
    notes = [t.get_text() for ax in fig.axes for t in ax.texts if "Hopf" in t.get_text()]
    assert len(notes) == 1 and notes[0].startswith("sub-critical Hopf: loss of stability")
