"""`hlstab plot CYCLES.h5`: the orbit at a chosen branch point (``--at branch=B --at point=K``)
and the settled cycles of an atlas on the bifurcation diagram (``--atlas ATLAS.h5``), issue 20
item 5. The overlay is checked against the atlas file read independently (xarray)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from clihelp import cli_invoke, cli_user_error

import hlstab
from hlstab.results.charts import atlas_cycles_on_line, build_figure


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A short unstable branch at 1.3 c_cr, Kp = 20 kV/m, an atlas on its line (Kd 16 and 20
    kV s/m: the large stable cycle) and one at another Kp."""
    tmp = tmp_path_factory.mktemp("cycles-plot")
    cyc = tmp / "cycles.h5"
    hlstab.cycles(v_ratio=1.3, kp="20 kV/m", along="Kd", to="36.6 kV*s/m", harmonics=5,
                  max_points=6, path=cyc)

    def atlas(kp: str, path: Path) -> Path:
        hlstab.atlas({"simulation": {"gap_offset": "1 mm"},
                      "atlas": {"v_ratio": 1.3, "Kp": {"start": kp, "stop": kp, "num": 1},
                                "Kd": {"start": "16 kV*s/m", "stop": "20 kV*s/m", "num": 2},
                                "duration": "20 s"}}, path=path)
        return path

    return cyc, atlas("20 kV/m", tmp / "atlas.h5"), atlas("30 kV/m", tmp / "other.h5")


def test_atlas_overlay_is_the_atlas_cycles_on_the_line(files: tuple[Path, Path, Path]) -> None:
    cyc, atl, _ = files
    res = hlstab.open_result(cyc)
    got = atlas_cycles_on_line(res, atl)
    ds = hlstab.open_result(atl).to_xarray()
    cycle = ds["outcome"].values == list(ds["outcome"].attrs["flag_meanings"].split()).index(
        "limit_cycle")
    assert cycle.sum() >= 1, "the atlas points should settle on the large published cycle"
    assert np.allclose(np.sort(got["kd"]), np.sort(np.broadcast_to(
        ds["kd"].values[None, None, None, :, None], cycle.shape)[cycle]))
    assert np.allclose(np.sort(got["amplitude"]), np.sort(ds["amplitude"].values[cycle]))
    assert np.all((got["amplitude"] > 4e-3) & (got["amplitude"] < 7e-3))  # the 5.5 mm cycle
    fig = build_figure(cyc, atlas=atl)
    marks = [line for ax in fig.axes for line in ax.get_lines()
             if line.get_label() == "atlas: settled cycles"]
    assert len(marks) == 2  # amplitude and minimum gap panels
    assert np.allclose(np.sort(marks[0].get_xdata()), np.sort(got["kd"]) * 1e-3)


def test_cli_draws_the_chosen_point_and_the_atlas(files: tuple[Path, Path, Path],
                                                  tmp_path: Path) -> None:
    cyc, atl, _ = files
    out = tmp_path / "c.png"
    code, stdout, err = cli_invoke("plot", cyc, "-o", out, "--atlas", atl, "--at", "point=2",
                                   "--at", "branch=0")
    assert code == 0, err
    assert out.stat().st_size > 10_000
    # the orbit panel shows point 2 of branch 0 (its amplitude and period in the title), not
    # the default last point
    res = hlstab.open_result(cyc)
    cols = res.branches[0].columns

    def title(**options: object) -> str:
        fig = build_figure(cyc, **options)
        return next(ax.get_title() for ax in fig.axes if ax.get_title().startswith("one period"))

    expect = f"A = {cols['amplitude'][2] * 1e3:.3f} mm, T = {cols['period'][2] * 1e3:.2f} ms"
    assert expect in title(at=["point=2"])
    last = len(res.branches[0]) - 1
    assert f"A = {cols['amplitude'][last] * 1e3:.3f} mm" in title()
    assert expect not in title()


@pytest.mark.parametrize(("args", "words"), [
    (("--at", "point=999"), ("--at", "point=999", "points")),
    (("--at", "branch=7"), ("--at", "branch=7")),
    (("--at", "kp=2e4"), ("--at", "branch=B and point=K")),
    (("--at", "point=x"), ("--at", "integer")),
    (("--layout", "overlay"), ("--layout", "cycles file")),
])
def test_bad_options_are_one_line(files: tuple[Path, Path, Path], tmp_path: Path,
                                  args: tuple[str, ...], words: tuple[str, ...]) -> None:
    cli_user_error("plot", (files[0], "-o", tmp_path / "x.png", *args), *words)
    assert not (tmp_path / "x.png").exists()


def test_atlas_of_another_line_or_kind_is_refused(files: tuple[Path, Path, Path],
                                                 tmp_path: Path) -> None:
    cyc, atl, other = files
    cli_user_error("plot", (cyc, "-o", tmp_path / "x.png", "--atlas", other), "--atlas", "kp = 20000")
    cli_user_error("plot", (atl, "-o", tmp_path / "y.png", "--atlas", atl), "--atlas")
    cli_user_error("plot", (cyc, "-o", atl, "--atlas", atl), "--atlas", "overwrite")
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "y.png").exists()
