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
