"""`hlstab atlas`: the file (kind "atlas", xarray-readable), resume after SIGKILL and a dask
cluster give the same bits, bad inputs give one line and exit 2, `hlstab plot` draws it,
continuation files, hlstab.atlas from Python.

Small grids on the lumped guideway (its state space is exact: no fit to wait for) and
short runs keep the CI time modest."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from clihelp import assert_user_error, cli_invoke, cli_process

from hlstab.nonlinear.outcomes import OUTCOMES

SMALL = """
[guideway]
model = "lumped"
[atlas]
v_ratio = [0.5, 1.3]
Kp = {{start = "10 kV/m", stop = "50 kV/m", num = {n}}}
Kd = {{start = "10 kV*s/m", stop = "60 kV*s/m", num = {m}}}
duration = "{duration} s"
"""


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def datasets(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[...]
        f.visititems(visit)
    return out


def assert_same_bits(a: Path, b: Path) -> None:
    da, db = datasets(a), datasets(b)
    assert da.keys() == db.keys()
    for name in da:
        np.testing.assert_array_equal(da[name], db[name], err_msg=name)


@pytest.fixture(scope="module")
def small_atlas(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("atlas")
    cfg = write(tmp / "a.toml", SMALL.format(n=6, m=5, duration=3))
    out = tmp / "a.h5"
    code, stdout, err = cli_invoke("atlas", cfg, "-o", out, "--jobs", "1")
    assert code == 0, err
    assert "wrote" in stdout and "R = 5 ohm" in stdout
    return out


def test_file_layout(small_atlas: Path) -> None:
    with h5py.File(small_atlas, "r") as f:
        assert f.attrs["kind"] == "atlas"
        assert "config" in f.attrs and "hlstab_version" in f.attrs
        o = f["atlas/outcome"]
        assert o.dtype == np.int8
        assert list(o.attrs["flag_values"]) == list(range(5))
        assert str(o.attrs["flag_meanings"]).split() == list(OUTCOMES)
        assert str(o.attrs["dims"]) == "v_ratio,gap_offset,velocity_offset,kd,kp"
        assert o.shape == (2, 1, 1, 5, 6)
        for name in ("amplitude", "period", "mean_gap", "min_gap", "max_force",
                     "current_off_fraction", "collision_time", "impact_speed", "stop_time"):
            ds = f[f"atlas/{name}"]
            assert ds.shape == o.shape and ds.attrs["units"] and ds.attrs["description"]
        assert f["stability/n_unstable"].shape == (2, 5, 6)
        assert f["stability/spectral_abscissa"].shape == (2, 5, 6)
        assert "0" in f["boundaries"] and "kp" in f["boundaries/0"]
        stop = f["atlas/stop_time"][...]
        assert np.all((stop > 0) & (stop <= 3.0 + 1e-9))


def test_xarray_reads_the_file(small_atlas: Path) -> None:
    xr = pytest.importorskip("xarray")
    ds = xr.open_dataset(small_atlas, group="atlas", engine="h5netcdf")
    assert ds["outcome"].dims == ("v_ratio", "gap_offset", "velocity_offset", "kd", "kp")
    np.testing.assert_allclose(ds["kp"].values, np.linspace(1e4, 5e4, 6))
    st = xr.open_dataset(small_atlas, group="stability", engine="h5netcdf")
    assert st["n_unstable"].dims == ("v_ratio", "kd", "kp")


def test_linear_and_nonlinear_verdicts_agree_where_they_must(small_atlas: Path) -> None:
    """A linearly stable equilibrium from 1 mm mostly decays; an unstable one never does."""
    d = datasets(small_atlas)
    n = d["stability/n_unstable"]
    o = d["atlas/outcome"][:, 0, 0]
    assert not np.any((n > 0) & (o == OUTCOMES.index("decays")))


@pytest.mark.slow
def test_result_object_and_plot(small_atlas: Path, tmp_path: Path) -> None:
    import hlstab

    res = hlstab.open_result(small_atlas)
    assert isinstance(res, hlstab.AtlasResult)
    assert "atlas 2 v_ratio" in res.summary()
    assert sum(res.counts().values()) == res.outcome.size
    assert res.to_xarray()["amplitude"].attrs["units"] == "m"
    code, stdout, err = cli_invoke("plot", small_atlas, "-o", tmp_path / "m.png")
    assert code == 0, err
    assert (tmp_path / "m.png").stat().st_size > 10_000
    code, _, _ = cli_invoke("plot", small_atlas, "-o", tmp_path / "m1.png", "--speeds", "1.3")
    assert code == 0


def test_python_api_matches_the_cli(small_atlas: Path) -> None:
    import hlstab

    cfg = hlstab.load_config(None)
    text = SMALL.format(n=6, m=5, duration=3)
    import tomllib

    from hlstab.config.schema import config_from_dict

    cfg = config_from_dict(tomllib.loads(text))
    res = hlstab.atlas(cfg)
    np.testing.assert_array_equal(res.outcome, datasets(small_atlas)["atlas/outcome"])


def _wait_for_parts(parts: Path, n: int, proc: subprocess.Popen[bytes]) -> None:
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if len(list(parts.glob("part-*.npz"))) >= n:
            return
        if proc.poll() is not None:
            raise AssertionError("the atlas finished before it could be killed")
        time.sleep(0.05)
    proc.kill()
    raise AssertionError("no parts appeared")


@pytest.mark.slow
def test_resume_after_sigkill_is_bit_identical(tmp_path: Path) -> None:
    # 20 x 20 points: two pieces of 256, the linear part and the fit per speed, 8 parts in all
    cfg = write(tmp_path / "a.toml", SMALL.format(n=20, m=20, duration=4))
    out = tmp_path / "r.h5"
    proc = subprocess.Popen([sys.executable, "-m", "hlstab", "atlas", str(cfg), "-o", str(out),
                             "--jobs", "1", "--quiet"])
    _wait_for_parts(out.with_name(out.name + ".parts"), 2, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    saved = len(list((tmp_path / "r.h5.parts").glob("part-*.npz")))
    assert 2 <= saved < 8  # 2 speeds x (linear + 2 pieces + the fit)
    res = cli_process("atlas", cfg, "-o", out, "--resume", "--jobs", "2", "--quiet", timeout=600)
    assert res.returncode == 0, res.stderr
    assert not (tmp_path / "r.h5.parts").exists()
    fresh = tmp_path / "fresh.h5"
    assert cli_process("atlas", cfg, "-o", fresh, "--jobs", "1", "--quiet",
                       timeout=600).returncode == 0
    assert_same_bits(out, fresh)


@pytest.mark.slow
def test_dask_local_cluster_is_bit_identical(small_atlas: Path, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    cfg = write(tmp_path / "a.toml", SMALL.format(n=6, m=5, duration=3))
    out = tmp_path / "d.h5"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        code, _, err = cli_invoke("atlas", cfg, "-o", out, "--backend", "dask",
                                  "--scheduler", cluster.scheduler_address, "--quiet")
    assert code == 0, err
    assert_same_bits(out, small_atlas)


@pytest.mark.parametrize(("atlas", "words"), [
    ("Kp = []", ("[atlas] Kp", "empty grid")),
    ("Kd = {start = 5e4, stop = 1e4, num = 5}", ("[atlas] Kd", "reversed")),
    ('gap_offset = "-20 mm"', ("[atlas] gap_offset", "closes the gap")),
    ('continuation = "v_ratio"', ("[atlas] continuation", "unknown continuation axis")),
    ('continuation = "Kq"', ("[atlas] continuation", "not an atlas axis")),
    ("duration = -1", ("[atlas] duration",)),
    ('colour = "red"', ("[atlas]", "unknown key")),
    # the run settings and offsets are checked against [simulation]'s valid ranges
    ("fit_band = 1e12", ("[atlas] fit_band", "between 0.01 and 1e+08 rad/s")),
    ("fit_band = -5", ("[atlas] fit_band", "> 0")),
    ("velocity_offset = 1000", ("[atlas] velocity_offset", "between -100 and 100 m/s")),
    ('velocity_offset = [0, "2000 m/s"]', ("[atlas] velocity_offset", "2000 m/s")),
    ("fit_tolerance = 2", ("[atlas] fit_tolerance", "< 1")),
    ("gap_offset = 50", ("[atlas] gap_offset", "between -1 and 10 m")),
    ("duration = 1e5", ("[atlas] duration", "between 1e-06 and 3600 s")),
    ("output_step = 1e-12", ("[atlas] output_step", "between 1e-08 and 1000 s")),
    ("duration = 1\noutput_step = 2", ("[atlas]", "output_step", "must not exceed duration")),
    ("max_gap = 100", ("[atlas] max_gap", "between 0.0001 and 20 m")),
    ("block = 1e-9", ("[atlas] block", ">= 0.001")),
    ("block = 1e9", ("[atlas] block", "<= 3600")),
])
def test_bad_inputs_one_line_exit_2(tmp_path: Path, atlas: str, words: tuple[str, ...]) -> None:
    cfg = write(tmp_path / "bad.toml", f"[atlas]\n{atlas}\n")
    out = tmp_path / "x.h5"
    out.write_bytes(b"keep")
    code, stdout, err = cli_invoke("atlas", cfg, "-o", out)
    assert_user_error(code, stdout, err, "bad.toml", *words)
    assert out.read_bytes() == b"keep"


def test_bad_flags(tmp_path: Path) -> None:
    code, stdout, err = cli_invoke("atlas", "-o", tmp_path / "x.h5", "--jobs", "0")
    assert_user_error(code, stdout, err, "--jobs")
    code, stdout, err = cli_invoke("atlas", "-o", tmp_path / "x.h5", "--backend", "spark")
    assert_user_error(code, stdout, err, "--backend")
    code, stdout, err = cli_invoke("atlas", "-o", tmp_path / "nodir" / "x.h5")
    assert_user_error(code, stdout, err, "does not exist")


def test_continuation_file_and_diagram(tmp_path: Path) -> None:
    cfg = write(tmp_path / "c.toml", """
[guideway]
model = "lumped"
[atlas]
v_ratio = 1.3
Kp = "20 kV/m"
Kd = {start = "10 kV*s/m", stop = "40 kV*s/m", num = 4}
continuation = "Kd"
duration = "3 s"
""")
    out = tmp_path / "c.h5"
    code, _, err = cli_invoke("atlas", cfg, "-o", out, "--jobs", "1", "--quiet")
    assert code == 0, err
    with h5py.File(out, "r") as f:
        o = f["atlas/outcome"]
        assert str(o.attrs["dims"]) == "v_ratio,direction,gap_offset,velocity_offset,kd,kp"
        assert [s.decode() for s in f["atlas/direction"][...]] == ["up", "down"]
        assert f.attrs["continuation"] == "Kd"
    code, _, err = cli_invoke("plot", out, "-o", tmp_path / "b.png")
    assert code == 0, err
    import hlstab

    res = hlstab.open_result(out)  # the protocol's round trip keeps the direction axis
    assert res.continued_dim == "kd" and list(res.axes["direction"]) == ["up", "down"]
    back = hlstab.open_result(res.to_hdf5(tmp_path / "c2.h5"))
    assert back.dims == res.dims and back.continuation == "Kd"
    np.testing.assert_array_equal(back.outcome, res.outcome)
    np.testing.assert_array_equal(back.figures["amplitude"], res.figures["amplitude"])
    assert back.plot().axes[1].get_xlabel() == "Kd (kV s/m)"


def test_atlas_units_convert_and_wrong_dimensions_are_refused(tmp_path: Path) -> None:
    from hlstab.config.schema import ConfigError, config_from_dict, load_config

    at = config_from_dict({"atlas": {"duration": "5000 ms", "gap_offset": ["1 mm", "2 mm"],
                                     "velocity_offset": "-10 cm/s", "Kp": "20 kV/m",
                                     "max_gap": "10 cm", "voltage_limit": "2 kV"}}).atlas
    assert at.duration == pytest.approx(5.0)
    assert at.gap_offset is not None and at.gap_offset.values == pytest.approx((1e-3, 2e-3))
    assert at.velocity_offset is not None and at.velocity_offset.values == pytest.approx((-0.1,))
    assert at.Kp.values == (2e4,) and at.max_gap == pytest.approx(0.1)
    assert at.voltage_limit == pytest.approx(2000.0)
    for key in ("duration", "Kd", "gap_offset", "max_gap"):
        path = write(tmp_path / "u.toml", f'[atlas]\n{key} = "1 mol"\n')
        with pytest.raises(ConfigError) as exc:
            load_config(path)
        assert f"[atlas] {key}" in str(exc.value) and "\n" not in str(exc.value)


def test_plot_options_that_do_not_apply(small_atlas: Path, tmp_path: Path) -> None:
    code, stdout, err = cli_invoke("plot", small_atlas, "-o", tmp_path / "x.png", "--axes", "Kp,Kd")
    assert_user_error(code, stdout, err, "--axes", "atlas")
    code, stdout, err = cli_invoke("plot", small_atlas, "-o", tmp_path / "x.png", "--at", "R=5")
    assert_user_error(code, stdout, err, "--at", "not an axis")
