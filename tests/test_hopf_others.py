"""Hopf crossings of an equilibrium that has other unstable eigenvalues (docs/model.md sections
7 and 11): below ``Kp_min`` a real eigenvalue sits in ``Re s > 0`` on both sides of the
crossing, so no cycle born there is stable, whatever ``ell`` says; near the zero-Hopf point
the criticality is undetermined; the command's ranges are bounded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from clihelp import cli_invoke, cli_user_error

import hlstab


def _unstable_beside_the_pair(res: hlstab.HopfResult, k: int) -> int:
    """Independent count: the located eigenvalues (Newton on chi, `hlstab.eigenvalues`) with
    Re s > 0 at the gains 0.1 % past the point to the side where the crossing pair is stable."""
    p = res.points
    if res.query == "kp":
        kd = p.kd[k] * (1 - 1e-3 * np.sign(p.dmu_dkd[k]))
        ev = hlstab.eigenvalues(v_ratio=float(res.v_ratio[k]), Kp=float(p.kp[k]), Kd=float(kd))
    else:
        raise AssertionError(res.query)
    return int(np.sum(ev.real > 0))


def test_below_kp_min_every_crossing_has_an_unstable_real_eigenvalue() -> None:
    res = hlstab.hopf_points(v_ratio=1.3, Kp="3 kV/m")
    assert res.kp_min > 3e3 and len(res) == 2
    assert res.others.tolist() == [1, 1]
    assert [_unstable_beside_the_pair(res, k) for k in range(len(res))] == [1, 1]
    super_line = res.lines()[int(np.argmin(res.points.ell))]
    assert "super-critical" in super_line
    assert "stable cycle" not in super_line.replace("unstable cycle", "")
    assert "1 other unstable eigenvalue" in super_line and "not stable" in super_line
    assert [r["n_other_unstable"] for r in res.to_dict()["points"]] == [1, 1]


def test_above_kp_min_the_crossing_pair_is_alone() -> None:
    res = hlstab.hopf_points(v_ratio=1.3, Kp="20 kV/m")
    assert len(res) >= 1
    assert res.others.tolist() == [0] * len(res)
    assert [_unstable_beside_the_pair(res, k) for k in range(len(res))] == [0] * len(res)
    assert "other unstable" not in res.summary()


def test_near_the_zero_hopf_point_the_criticality_is_undetermined() -> None:
    """Just above Kp_min the real eigenvalue is within 1 % of the coil rate a of the axis."""
    kp_min = hlstab.hopf_points(v_ratio=1.3, Kp="20 kV/m").kp_min
    res = hlstab.hopf_points(v_ratio=1.3, Kp=kp_min * (1 + 1e-5))
    near = np.abs(res.points.lambda_real) < 1e-2 * 0.75
    assert near.any()
    assert (res.points.criticality[near] == 0).all()
    for line, n in zip(res.lines(), near, strict=True):
        assert ("undetermined" in line) == bool(n)


def test_cli_says_the_cycle_is_not_stable_and_writes_the_file(tmp_path: Path) -> None:
    out = tmp_path / "h.h5"
    code, text, err = cli_invoke("hopf", "--v-ratio", "1.3", "--kp", "3 kV/m", "-o", str(out))
    assert code == 0, err
    assert "other unstable eigenvalue" in text and "(stable cycle)" not in text
    back = hlstab.open_result(out)
    assert back.others.tolist() == [1, 1]
    assert back.summary() in text


@pytest.mark.parametrize(("args", "words"), [
    (("--v-ratio", "1e300", "--kp", "3 kV/m"), ("--v-ratio", "<= 10")),
    (("--v-ratio", "nan", "--kp", "3 kV/m"), ("--v-ratio",)),
    (("--v-ratio", "1.3", "--kp", "1e300 V/m"), ("--kp",)),
    (("--v-ratio", "1.3", "--kd", "-1e300"), ("--kd",)),
    (("--kp", "2e4", "--kd", "inf"), ("--kd",)),
])
def test_cli_bounds_the_ranges(args: tuple[str, ...], words: tuple[str, ...]) -> None:
    cli_user_error("hopf", args, *words)


def test_cli_output_is_not_the_config(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("")
    cli_user_error("hopf", (str(cfg), "--v-ratio", "1.3", "--kp", "3 kV/m", "-o", str(cfg)),
                   "-o")
    assert cfg.read_text() == ""


def test_chart_marks_criticality_and_the_unstable_equilibrium(tmp_path: Path) -> None:
    """Filled markers where ell alone decides, hollow where other eigenvalues are unstable;
    `hlstab plot` draws a Hopf file; options are refused in one line."""
    from hlstab.plot.options import OptionError

    below = hlstab.hopf_points(v_ratio=1.3, Kp="3 kV/m").plot()
    lines = {ln.get_gid(): ln for ln in below.axes[0].lines if ln.get_gid()}
    assert set(lines) == {"super", "sub"}
    assert all(ln.get_markerfacecolor() == "none" for ln in lines.values())
    above = hlstab.hopf_points(v_ratio=1.3, Kp="20 kV/m").plot()
    filled = [ln for ln in above.axes[0].lines if ln.get_gid() in ("super", "sub")]
    assert filled and all(ln.get_markerfacecolor() != "none" for ln in filled)
    assert "beam guideway" in above.axes[0].get_title()
    with pytest.raises(OptionError, match="speeds"):
        hlstab.hopf_points(v_ratio=1.3, Kp="20 kV/m").plot(speeds=[1.3])
    path = hlstab.hopf_points(v_ratio=1.3, Kp="20 kV/m").to_hdf5(tmp_path / "h.h5")
    code, text, err = cli_invoke("plot", str(path), "-o", str(tmp_path / "h.png"))
    assert code == 0, err
    assert (tmp_path / "h.png").stat().st_size > 0
    cli_user_error("plot", (str(path), "--speeds", "1"), "--speeds", "Hopf")
