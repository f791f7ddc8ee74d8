"""Hopf results of several magnets (docs/model.md sections 11 and 14): the magnets, the body and
each point's gap null vector in the result, its file, JSON and xarray; a one-magnet result
without any of them."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import h5py
import numpy as np
import pytest

from hlstab.config.schema import Config
from hlstab.errors import UserError
from hlstab.linear.array_hopf import array_hopf_on_line, array_other_unstable
from hlstab.linear.magnets import Layout, magnet_array
from hlstab.model.bridge import build_model
from hlstab.results.hopf import HopfResult
from hlstab.results.io import provenance


@lru_cache(maxsize=2)  # one line query per layout for the whole module (read-only use)
def _result(positions: tuple[float, ...]) -> HopfResult:
    cfg = Config()
    model = build_model(cfg)
    arr = magnet_array(model, Layout(positions))
    char = arr.characteristic(model.speed(1.3))
    got = array_hopf_on_line(char, kp=20e3)
    several = len(positions) > 1
    extra = {"magnets": arr.positions, "body": arr.body, "gap_shape": got.shape} if several else {}
    return HopfResult(query="kp", points=got.points, v_ratio=np.full(len(got), 1.3),
                      c_cr=model.critical_speed, R=5.0,
                      kp_min=float(np.max(char.steady.Kp_min)), guideway_model="beam",
                      fixed={"v_ratio": 1.3, "kp": 20e3},
                      n_other_unstable=array_other_unstable(char, got.points, "kd"),
                      provenance=provenance(cfg, "hopf", {}), **extra)  # type: ignore[arg-type]


def test_two_magnets_round_trip(tmp_path: Path) -> None:
    r = _result((-6.0, 6.0))
    assert len(r) == 2 and r.n_magnets == 2
    assert r.gap_shape is not None
    np.testing.assert_allclose(np.max(np.abs(r.gap_shape), axis=1), 1.0)
    back = HopfResult.from_hdf5(r.to_hdf5(tmp_path / "h.h5"))
    assert back.magnets == (-6.0, 6.0) and back.body == "modules"
    assert back.gap_shape is not None
    np.testing.assert_array_equal(back.gap_shape, r.gap_shape)
    np.testing.assert_array_equal(back.points.ell, r.points.ell)
    doc = json.loads(r.to_json())
    assert doc["magnets"] == [-6.0, 6.0] and doc["body"] == "modules"
    assert [p["gap_ratio"] for p in doc["points"]] == [
        pytest.approx(list(np.abs(row)), rel=1e-12) for row in r.gap_shape]
    assert "2 magnets (modules) at -6, 6 m" in r.summary() and "gaps 1, " in r.summary()
    ds = r.to_xarray()
    assert ds["gap_shape"].dims == ("point", "magnet") and list(ds["position"].values) == [-6, 6]


def test_one_magnet_result_has_no_layout(tmp_path: Path) -> None:
    r = _result((0.0,))
    assert r.n_magnets == 1 and r.gap_shape is None
    assert "magnets" not in r.to_dict() and "gap_ratio" not in r.records()[0]
    path = r.to_hdf5(tmp_path / "one.h5")
    with h5py.File(path) as f:
        assert "gap_shape" not in f and "magnets" not in f.attrs
    assert "magnet" not in r.to_xarray().dims


def test_bad_several_magnet_files_are_refused(tmp_path: Path) -> None:
    path = _result((-6.0, 6.0)).to_hdf5(tmp_path / "h.h5")
    with h5py.File(path, "a") as f:
        del f.attrs["body"]
    with pytest.raises(UserError, match="several magnets need"):
        HopfResult.from_hdf5(path)
    path = _result((-6.0, 6.0)).to_hdf5(tmp_path / "g.h5")
    with h5py.File(path, "a") as f:
        f.attrs["magnets"] = json.dumps([-6.0, 0.0, 6.0])
    with pytest.raises(UserError, match="gap_shape must be complex of shape"):
        HopfResult.from_hdf5(path)
    with pytest.raises(ValueError, match="gap_shape"):
        HopfResult(query="kp", points=_result((0.0,)).points, v_ratio=np.zeros(1), c_cr=1.0,
                   R=5.0, kp_min=1.0, guideway_model="beam", magnets=(-1.0, 1.0))
