"""The one result protocol (`hlstab.results.protocol`): every kind in `RESULT_KINDS` has the
methods, a short repr, a file round trip with the same data, and an xarray view with
coordinates and units; the readers refuse tampered files with one line naming the file and
the problem."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

import hlstab
from hlstab.errors import UserError
from hlstab.results.protocol import RESULT_KINDS, Result, result_class

#: kinds whose class does not have the whole protocol yet: kind -> (missing, owner)
PENDING_METHODS: dict[str, tuple[set[str], str]] = {}
METHODS = ("from_hdf5", "to_hdf5", "to_xarray", "plot", "summary")
MAX_REPR = 300


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One small file of each kind this module writes (the atlas: house-atlas's tests)."""
    d = tmp_path_factory.mktemp("kinds")
    out = {"sweep": d / "sweep.h5", "simulation": d / "sim.h5", "hopf": d / "hopf.h5"}
    hlstab.stability_map(v_ratio=[1.3], Kp={"start": 1e4, "stop": 3e4, "num": 3},
                         Kd={"start": 2e4, "stop": 5e4, "num": 3}, path=out["sweep"])
    hlstab.simulate(duration="0.2 s").to_hdf5(out["simulation"])
    hlstab.hopf_points(v_ratio=1.3, Kp="20 kV/m").to_hdf5(out["hopf"])
    return out


@pytest.mark.parametrize("kind", sorted(RESULT_KINDS))
def test_every_kind_has_the_protocol(kind: str) -> None:
    cls = result_class(kind)
    missing = {m for m in METHODS if not callable(getattr(cls, m, None))}
    if getattr(cls, "kind", None) != kind:
        missing.add("kind")
    expected, _owner = PENDING_METHODS.get(kind, (set(), ""))
    assert missing == expected, (kind, missing, "update PENDING_METHODS if fixed")


@pytest.mark.parametrize("kind", sorted(RESULT_KINDS))
def test_every_kind_is_exported_by_the_package(kind: str) -> None:
    """``hlstab.<Kind>Result`` is the registered class, and it is in ``hlstab.__all__`` (a
    user reads any file with ``hlstab.open_result`` and names its class from the package)."""
    cls = result_class(kind)
    assert cls.__name__ in hlstab.__all__, cls.__name__
    assert getattr(hlstab, cls.__name__) is cls


@pytest.mark.parametrize("kind", ["sweep", "simulation", "hopf"])
def test_round_trip_repr_and_xarray(kind: str, files: dict[str, Path], tmp_path: Path) -> None:
    import xarray as xr

    res = hlstab.open_result(files[kind])
    assert type(res) is result_class(kind) and isinstance(res, Result)
    assert len(repr(res)) <= MAX_REPR, repr(res)
    again = tmp_path / "again.h5"
    res.to_hdf5(again)
    back = hlstab.open_result(again)
    a, b = res.to_xarray(), back.to_xarray()
    xr.testing.assert_identical(a, b)  # the same data, coordinates, units and attributes
    assert a.sizes and all(d in a.coords for d in a.sizes), a  # every dim a coordinate
    for name in [*a.data_vars, *a.coords]:
        assert "units" in a[name].attrs, (kind, name)
    assert res.summary().strip()


def test_hopf_round_trip_keeps_every_array(files: dict[str, Path], tmp_path: Path) -> None:
    """The points' arrays of `HopfPoints` come back bit for bit (the same machine)."""
    fresh = hlstab.hopf_points(v_ratio=1.3, Kp="20 kV/m")
    path = fresh.to_hdf5(tmp_path / "h.h5")
    back = hlstab.open_result(path)
    for name in ("kp", "kd", "omega", "v", "c1", "ell", "dlam_dkp", "dlam_dkd", "lambda_real",
                 "criticality"):
        np.testing.assert_array_equal(getattr(back.points, name), getattr(fresh.points, name))
    np.testing.assert_array_equal(back.n_other_unstable, fresh.n_other_unstable)
    assert back.summary() == fresh.summary()
    assert back.to_json() == fresh.to_json()


def test_sweep_repr_is_short() -> None:
    """The sweep's repr was 365,721 characters (every array)."""
    res = hlstab.stability_map(v_ratio=[1.3], Kp={"start": 1e4, "stop": 3e4, "num": 21},
                               Kd={"start": 2e4, "stop": 5e4, "num": 21})
    assert len(repr(res)) < 120 and "kp=21" in repr(res)


# ---- tampered files: one line naming the file and the problem


def _del(name: str) -> Callable[[h5py.File], None]:
    def f(h: h5py.File) -> None:
        del h[name]
    return f


def _del_attr(name: str) -> Callable[[h5py.File], None]:
    def f(h: h5py.File) -> None:
        del h.attrs[name]
    return f


def _set_attr(name: str, value: Any) -> Callable[[h5py.File], None]:
    def f(h: h5py.File) -> None:
        h.attrs[name] = value
    return f


def _replace(name: str, make: Callable[[np.ndarray], np.ndarray],
             keep_attrs: bool = True) -> Callable[[h5py.File], None]:
    def f(h: h5py.File) -> None:
        old = h[name]
        data, attrs = make(old[()]), dict(old.attrs)
        if isinstance(old.parent, h5py.Group):
            for other in ("grid",):  # /grid holds hard links to the sweep's axes
                leaf = name.split("/")[-1]
                if other in h and leaf in h[other] and name.startswith("stability/"):
                    del h[other][leaf]
        del h[name]
        new = h.create_dataset(name, data=data)
        if keep_attrs:
            for k, v in attrs.items():
                if k not in ("DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME"):
                    new.attrs[k] = v
    return f


def _extra_group(h: h5py.File) -> None:
    h.create_group("surprise")


TAMPER: list[tuple[str, str, Callable[[h5py.File], None], tuple[str, ...]]] = [
    # (kind, label, change, words of the one-line message)
    ("hopf", "dataset removed", _del("ell"), ("/ell", "missing")),
    ("hopf", "attribute removed", _del_attr("query"), ("'query'", "missing")),
    ("hopf", "wrong shape", _replace("kd", lambda a: np.concatenate([a, a])), ("/kd",)),
    ("hopf", "kind of another kind", _set_attr("kind", "simulation"), ()),
    ("hopf", "NaN axis", _replace("kp", lambda a: np.full_like(a, np.nan)), ("/kp", "finite")),
    ("hopf", "extra group", _extra_group, ("unexpected", "/surprise")),
    ("hopf", "codes out of range", _replace("criticality", lambda a: a * 0 + 5),
     ("/criticality", "-1, 0, 1")),
    ("hopf", "wrong dtype", _replace("c1", lambda a: a.real.astype(int)), ("/c1", "dtype")),
    ("hopf", "bad query", _set_attr("query", "nonsense"), ("'query'",)),
    ("hopf", "bad fixed", _set_attr("fixed", '{"kp": 1}'), ("'fixed'",)),
    ("sweep", "dataset removed", _del("stability/n_unstable"), ("n_unstable", "missing")),
    ("sweep", "attribute removed", _del_attr("c_cr"), ("'c_cr'", "missing")),
    ("sweep", "wrong shape", _replace("stability/n_unstable", lambda a: a[..., :2]),
     ("/stability/n_unstable", "shape")),
    ("sweep", "kind of another kind", _set_attr("kind", "hopf"), ()),
    ("sweep", "NaN axis", _replace("stability/kp", lambda a: a * np.nan), ("/stability/kp",
                                                                         "finite")),
    ("sweep", "extra group", _extra_group, ("unexpected", "/surprise")),
    ("sweep", "codes out of range", _replace("stability/n_unstable", lambda a: a * 0 - 7),
     ("n_unstable", "-1..127")),
    ("sweep", "criticality codes out of range",
     _replace("boundaries/0/criticality", lambda a: a * 0 + 9), ("criticality",)),
    ("sweep", "boundary of no slice", lambda h: h.copy("boundaries/0", "boundaries/7"),
     ("/boundaries/7",)),
    ("sweep", "physics attribute NaN", _set_attr("R", np.nan), ("'R'", "finite")),
    ("sweep", "eigenvalues not complex", _replace("stability/eigenvalues", lambda a: a.real),
     ("eigenvalues", "dtype")),
    ("simulation", "dataset removed", _del("gap"), ("/gap", "missing")),
    ("simulation", "attribute removed", _del_attr("outcome"), ("'outcome'", "missing")),
    ("simulation", "wrong shape", _replace("force", lambda a: a[:-3]), ("/force",)),
    ("simulation", "kind of another kind", _set_attr("kind", "sweep"), ()),
    ("simulation", "NaN axis", _replace("time", lambda a: a * np.nan), ("/time", "finite")),
    ("simulation", "extra group", _extra_group, ("unexpected", "/surprise")),
    ("simulation", "outcome out of range", _set_attr("outcome", "explodes"), ("'outcome'",)),
    ("simulation", "time backwards", _replace("time", lambda a: a[::-1]), ("/time",)),
]


@pytest.mark.parametrize("case", TAMPER, ids=[f"{k}-{label}" for k, label, _, _ in TAMPER])
def test_tampered_files_are_refused_in_one_line(
    case: tuple[str, str, Callable[[h5py.File], None], tuple[str, ...]],
    files: dict[str, Path], tmp_path: Path,
) -> None:
    kind, label, change, words = case
    path = tmp_path / f"{kind}.h5"
    shutil.copy(files[kind], path)
    with h5py.File(path, "r+") as h:
        change(h)
    cls = result_class(kind)
    for read in (cls.from_hdf5, hlstab.open_result):
        try:
            read(path)
        except UserError as exc:
            text = str(exc)
        else:
            if label == "kind of another kind" and read is hlstab.open_result:
                continue  # read as the other kind: refused by that kind's reader or not
            raise AssertionError(f"{kind} {label}: read without complaint")
        assert text.startswith(f"{path}: ") and "\n" not in text, text
        for word in words:
            assert word in text, (word, text)
