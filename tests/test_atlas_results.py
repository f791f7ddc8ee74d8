"""AtlasResult on the result protocol: round trip, the validating reader (tampered files: one
line naming the file), files written before the kp/kd spelling, the chart of a chosen slice,
and `hlstab.atlas` in api.py (bad arguments name the parameter).

tests/data/atlas-old-layout.h5 was written by `hlstab atlas` before this change (dims
``Kd``, ``Kp``; lumped guideway, 1.3 c_cr, R = 4 and 12 ohm, 3 x 3 gains, 1 s)."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from clihelp import assert_user_error, cli_invoke

import hlstab
from hlstab.errors import UserError
from hlstab.results.atlas import AtlasResult
from hlstab.results.protocol import Result, result_class

OLD = Path(__file__).parent / "data" / "atlas-old-layout.h5"


@pytest.fixture(scope="module")
def old() -> AtlasResult:
    return AtlasResult.from_hdf5(OLD)


@pytest.fixture
def new_file(old: AtlasResult, tmp_path: Path) -> Path:
    return old.to_hdf5(tmp_path / "new.h5")


def test_old_layout_reads_with_the_new_dims(old: AtlasResult) -> None:
    with h5py.File(OLD, "r") as f:  # the file is the old layout
        assert str(f["atlas/outcome"].attrs["dims"]).endswith("Kd,Kp")
        kp = f["atlas/Kp"][...]
    assert old.dims == ("v_ratio", "R", "gap_offset", "velocity_offset", "kd", "kp")
    np.testing.assert_array_equal(old.axes["kp"], kp)
    assert old.outer_dims == ("v_ratio", "R")
    assert old.outcome.shape == (1, 2, 1, 1, 3, 3) and old.n_unstable.shape == (1, 2, 3, 3)
    assert len(old.boundaries) == 2


def test_protocol_round_trip_and_xarray(old: AtlasResult, new_file: Path) -> None:
    assert isinstance(old, Result) and result_class("atlas") is AtlasResult
    back = hlstab.open_result(new_file)
    assert isinstance(back, AtlasResult)
    assert back.dims == old.dims and back.outcome_names == old.outcome_names
    np.testing.assert_array_equal(back.outcome, old.outcome)
    for name in old.figures:
        np.testing.assert_array_equal(back.figures[name], old.figures[name], err_msg=name)
    for name in ("n_unstable", "spectral_abscissa", "kp_min"):
        np.testing.assert_array_equal(getattr(back, name), getattr(old, name), err_msg=name)
    for a, b in zip(back.boundaries, old.boundaries, strict=True):
        np.testing.assert_array_equal(a, b)
    for name in old.fits:
        np.testing.assert_array_equal(back.fits[name], old.fits[name])
    assert back.attrs["config"] == old.attrs["config"]
    with h5py.File(new_file, "r") as f:
        assert str(f["atlas/outcome"].attrs["dims"]) == "v_ratio,R,gap_offset,velocity_offset,kd,kp"
        assert "kp" in f["atlas"] and "Kp" not in f["atlas"] and "kd" in f["stability"]
    xr = pytest.importorskip("xarray")
    ds = xr.open_dataset(new_file, group="atlas", engine="h5netcdf")
    assert ds["outcome"].dims[-2:] == ("kd", "kp")
    mem = old.to_xarray()
    assert mem["amplitude"].attrs["units"] == "m" and mem["kp"].attrs["units"] == "V/m"
    assert mem["n_unstable"].dims == ("v_ratio", "R", "kd", "kp")
    assert "R" not in mem.attrs  # R is an axis: the slices' values, not the config's
    assert len(repr(old)) < 200 and "AtlasResult(" in repr(old)


def test_summary_names_the_resistances_used(old: AtlasResult) -> None:
    assert "R = 4, 12 ohm" in old.summary()


def test_the_chart_draws_the_chosen_slice(old: AtlasResult) -> None:
    """--at R=12: the boundaries and Kp_min of R = 12 ohm, not of R = 4 ohm.  Kp_min against
    its closed form R I_ss / gap = R b (docs/model.md section 4)."""
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    from hlstab.config.schema import Config
    from hlstab.model.bridge import build_model

    before = plt.get_fignums()
    for R, s in ((4.0, 0), (12.0, 1)):
        fig = old.plot(at={"R": R})
        assert isinstance(fig, Figure)
        ax = fig.axes[0]
        assert f"R = {R:g}" in ax.get_title()
        want = R * build_model(Config()).suspension.b / 1e3  # kV/m
        vlines = [ln for ln in ax.get_lines() if np.ptp(ln.get_xdata()) == 0]
        assert len(vlines) == 1
        assert vlines[0].get_xdata()[0] == pytest.approx(want, rel=1e-12)
        drawn = [ln for ln in ax.get_lines() if ln not in vlines]
        xs = np.concatenate([ln.get_xdata() for ln in drawn])
        xs = np.unique(xs[np.isfinite(xs)])
        mine, other = (old.boundaries[k][:, 0] / 1e3 for k in (s, 1 - s))
        assert xs.size > 10 and np.all(np.isin(xs, mine))  # this slice's boundary ...
        assert not np.all(np.isin(xs, other))  # ... not the other's
    assert want == pytest.approx(14.70, abs=0.01)
    assert plt.get_fignums() == before  # no pyplot figure: a plain Figure


def test_cli_plot_at_r12(tmp_path: Path) -> None:
    code, _, err = cli_invoke("plot", OLD, "-o", tmp_path / "r12.png", "--at", "R=12")
    assert code == 0, err
    code, stdout, err = cli_invoke("plot", OLD, "-o", tmp_path / "x.png", "--at", "v_ratio=1.3")
    assert_user_error(code, stdout, err, "--at", "--speeds")
    code, stdout, err = cli_invoke("plot", OLD, "-o", tmp_path / "x.png", "--at", "kd=20e3")
    assert_user_error(code, stdout, err, "--at", "draws every kd")
    code, stdout, err = cli_invoke("plot", OLD, "-o", tmp_path / "x.png", "--at", "R=many")
    assert_user_error(code, stdout, err, "--at", "not a number")
    assert not (tmp_path / "x.png").exists()


# --------------------------------------------------------------------------- tampered files


def _drop(name: str) -> Callable[[h5py.File], None]:
    return lambda f: f.__delitem__(name)


def _drop_attr(obj: str, name: str) -> Callable[[h5py.File], None]:
    return lambda f: f[obj].attrs.__delitem__(name)


def _replace(name: str, make: Callable[[np.ndarray], np.ndarray]) -> Callable[[h5py.File], None]:
    def edit(f: h5py.File) -> None:
        data = make(f[name][...])
        attrs = dict(f[name].attrs)
        del f[name]
        f[name] = data
        for k, v in attrs.items():
            if k not in ("DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME"):
                f[name].attrs[k] = v
    return edit


def _set(name: str, index: Any, value: float) -> Callable[[h5py.File], None]:
    def edit(f: h5py.File) -> None:
        f[name][index] = value
    return edit


def _root_attr(name: str, value: Any) -> Callable[[h5py.File], None]:
    return lambda f: f.attrs.__setitem__(name, value)


TAMPER = {
    "outcome removed": (_drop("atlas/outcome"), "no dataset /atlas/outcome"),
    "figure removed": (_drop("atlas/amplitude"), "no dataset /atlas/amplitude"),
    "axis removed": (_drop("atlas/kp"), "no dataset /atlas/kp"),
    "stability removed": (_drop("stability/n_unstable"), "no dataset /stability/n_unstable"),
    "group removed": (_drop("stability"), "no group /stability"),
    "slice boundary removed": (_drop("boundaries/1"), "no group /boundaries/1"),
    "boundary column removed": (_drop("boundaries/0/kd"), "no dataset /boundaries/0/kd"),
    "dims removed": (_drop_attr("atlas/outcome", "dims"), "attribute 'dims' missing"),
    "flags removed": (_drop_attr("atlas/outcome", "flag_meanings"), "'flag_meanings' missing"),
    "R removed": (lambda f: f.attrs.__delitem__("R"), "attribute 'R' missing"),
    "config removed": (lambda f: f.attrs.__delitem__("config"), "attribute 'config' missing"),
    "R not finite": (_root_attr("R", np.nan), "'R' of / is not finite"),
    "bad continuation": (_root_attr("continuation", "Kq"), "'continuation' is 'Kq'"),
    "figure shape": (_replace("atlas/period", lambda a: a[..., :2]), "/atlas/period has shape"),
    "stability shape": (_replace("stability/n_unstable", lambda a: a[..., :1]),
                        "/stability/n_unstable has shape"),
    "axis length": (_replace("atlas/kd", lambda a: a[:2]), "/atlas/kd has shape"),
    "kp_min shape": (_replace("stability/kp_min", lambda a: a.ravel()), "/stability/kp_min has shape"),
    "outcome as floats": (_replace("atlas/outcome", lambda a: a.astype(float)), "expected integers"),
    "NaN axis": (_set("atlas/kp", 1, np.nan), "/atlas/kp holds values that are not finite"),
    "repeated axis value": (_set("atlas/kd", 1, 1e4), "/atlas/kd repeats a value"),
    "code 99": (_set("atlas/outcome", (0, 0, 0, 0, 0, 0), 99), "holds code 99"),
    "code -1": (_set("atlas/outcome", (0, 1, 0, 0, 2, 2), -1), "holds code -1"),
    "wrong dims": (lambda f: f["atlas/outcome"].attrs.__setitem__("dims", "a,b,c,d,e,f"),
                   "dims a,b,c,d,e,f are not"),
    "dims count": (lambda f: f["atlas/outcome"].attrs.__setitem__("dims", "v_ratio,kp"),
                   "has 6 dimensions but dims names 2"),
    "extra group": (lambda f: f.create_group("extra"), "unexpected member extra in /"),
    "extra slice": (lambda f: f.create_group("boundaries/7"), "unexpected member 7 in /boundaries"),
    "extra dataset": (lambda f: f["atlas"].create_dataset("foo", data=[1]), "unexpected member foo"),
    "boundary lengths": (_replace("boundaries/0/omega", lambda a: a[:-1]),
                         "kp, kd and omega differ in length"),
}


@pytest.mark.parametrize("case", list(TAMPER))
def test_tampered_files_give_one_line(new_file: Path, case: str) -> None:
    edit, words = TAMPER[case]
    with h5py.File(new_file, "r+") as f:
        edit(f)
    with pytest.raises(UserError) as exc:
        hlstab.open_result(new_file)
    message = str(exc.value)
    assert "\n" not in message and str(new_file) in message and words in message, message


@pytest.mark.parametrize("case", ["code 99", "NaN axis", "extra group", "figure removed"])
def test_tampered_files_on_the_cli(new_file: Path, tmp_path: Path, case: str) -> None:
    with h5py.File(new_file, "r+") as f:
        TAMPER[case][0](f)
    out = tmp_path / "chart.png"
    code, stdout, err = cli_invoke("plot", new_file, "-o", out)
    assert_user_error(code, stdout, err, str(new_file), TAMPER[case][1])
    assert not out.exists()


@pytest.fixture(scope="module")
def other_kinds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("kinds")
    sweep = hlstab.stability_map(None, path=tmp / "sweep.h5", v_ratio=[1.3], Kp=[1e4, 2e4],
                                 Kd=[1e4, 2e4], verdicts_only=True)
    assert sweep is not None
    sim = hlstab.simulate(None, duration="0.05 s", model="lumped")
    sim.to_hdf5(tmp / "sim.h5")
    return {"sweep": tmp / "sweep.h5", "simulation": tmp / "sim.h5"}


@pytest.mark.parametrize("kind", ["sweep", "simulation"])
def test_kind_atlas_on_another_file(other_kinds: dict[str, Path], tmp_path: Path, kind: str) -> None:
    path = tmp_path / f"{kind}.h5"
    shutil.copy(other_kinds[kind], path)
    with h5py.File(path, "r+") as f:
        f.attrs["kind"] = "atlas"
    with pytest.raises(UserError) as exc:
        hlstab.open_result(path)
    assert "\n" not in str(exc.value) and str(path) in str(exc.value)
    code, stdout, err = cli_invoke("plot", path, "-o", tmp_path / "x.png")
    assert_user_error(code, stdout, err, str(path), "not a valid atlas file")


def test_reader_refuses_non_paths_and_missing_files(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="path"):
        AtlasResult.from_hdf5(12)  # type: ignore[arg-type]
    with pytest.raises(UserError, match="does not exist"):
        AtlasResult.from_hdf5(tmp_path / "none.h5")
    (tmp_path / "text.h5").write_text("not hdf5")
    with pytest.raises(UserError, match="not an HDF5 file"):
        AtlasResult.from_hdf5(tmp_path / "text.h5")


def test_plot_output_never_overwrites_its_source(new_file: Path) -> None:
    named_like_a_chart = new_file.with_name("r.pdf")
    shutil.copy(new_file, named_like_a_chart)
    res = AtlasResult.from_hdf5(named_like_a_chart)
    size = named_like_a_chart.stat().st_size
    with pytest.raises(UserError, match="is the result file"):
        res.plot(named_like_a_chart)
    with pytest.raises(UserError, match="chart format"):
        res.plot(new_file)  # an .h5 is no chart
    assert named_like_a_chart.stat().st_size == size and AtlasResult.from_hdf5(new_file)
    chart = new_file.with_name("chart.svg")
    assert res.plot(chart).axes and chart.read_text().startswith("<?xml")


# --------------------------------------------------------------------------- hlstab.atlas

TINY = {"guideway": {"model": "lumped"},
        "atlas": {"v_ratio": 1.3, "Kp": [2e4, 4e4], "Kd": [2e4], "duration": "1 s"}}


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"jobs": "x"}, "jobs"), ({"jobs": 0}, "jobs"), ({"jobs": True}, "jobs"),
    ({"foo": 1}, "foo"), ({"Kd": "20 kg"}, "Kd"), ({"duration": "-1 s"}, "duration"),
    ({"path": 12}, "path"), ({"gap_offset": "-20 mm"}, "gap_offset"),
])
def test_atlas_bad_arguments_name_the_parameter(kwargs: dict[str, Any], name: str) -> None:
    with pytest.raises(hlstab.ParameterError) as exc:
        hlstab.atlas(TINY, **kwargs)
    assert name in str(exc.value) and "\n" not in str(exc.value)
    assert isinstance(exc.value, ValueError)


def test_atlas_path_and_the_deprecated_output(tmp_path: Path) -> None:
    res = hlstab.atlas(TINY, path=tmp_path / "a.h5")
    assert res.path == tmp_path / "a.h5" and res.outcome.shape == (1, 1, 1, 1, 2)
    with pytest.warns(DeprecationWarning, match="path"):
        old = hlstab.atlas(TINY, output=tmp_path / "b.h5")
    np.testing.assert_array_equal(old.outcome, res.outcome)
    mem = hlstab.atlas(TINY)
    assert mem.path is None
    np.testing.assert_array_equal(mem.outcome, res.outcome)
    assert hlstab.atlas is hlstab.api.atlas


def test_the_chart_module_imports_no_physics_and_no_results() -> None:
    """plot/atlas.py draws what it is handed: numpy, matplotlib and plot's own options only."""
    import ast

    import hlstab.plot.atlas as chart

    tree = ast.parse(Path(chart.__file__).read_text())
    found = {(node.module or "") if isinstance(node, ast.ImportFrom) else alias.name
             for node in ast.walk(tree) if isinstance(node, ast.Import | ast.ImportFrom)
             for alias in node.names}
    allowed = ("numpy", "matplotlib", "options", "__future__", "typing")
    assert all(name.split(".")[0] in allowed or name == "options" for name in found), found
    assert not any("pyplot" in name for name in found)


def test_the_writer_takes_a_file_object(old: AtlasResult, tmp_path: Path) -> None:
    """The run engine may build the file in memory (a BytesIO) and write it with plain I/O."""
    import io

    from hlstab.results.atlas_file import write_atlas

    buf = io.BytesIO()
    write_atlas(old, buf)
    (tmp_path / "mem.h5").write_bytes(buf.getvalue())
    back = AtlasResult.from_hdf5(tmp_path / "mem.h5")
    np.testing.assert_array_equal(back.outcome, old.outcome)


def test_to_hdf5_refuses_a_locked_output(old: AtlasResult, tmp_path: Path) -> None:
    """Another writer holds the output's lock: refused at once, nothing written."""
    from hlstab.results.files import output_lock

    out = tmp_path / "locked.h5"
    with output_lock(out), pytest.raises(UserError, match="another hlstab run"):
        old.to_hdf5(out)
    assert not out.exists()
    with pytest.raises(UserError, match="does not exist"):
        old.to_hdf5(tmp_path / "nodir" / "x.h5")
