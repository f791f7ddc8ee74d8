"""`hlstab hopf` and `hlstab.hopf_points`: output formats, agreement with the library, errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from clihelp import cli_invoke, cli_user_error

import hlstab
from hlstab.config.schema import Config
from hlstab.linear.hopf import MagnetOnGuideway, hopf_on_line
from hlstab.model.bridge import build_model
from hlstab.model.characteristic import Characteristic
from hlstab.results.hopf import POINT_FIELDS

KEYS = [name for name, _, _ in POINT_FIELDS]


def _strict(text: str) -> dict:
    def reject(value: str) -> None:
        raise AssertionError(f"non-strict JSON constant {value}")

    return json.loads(text, parse_constant=reject)


def test_line_json_matches_the_library() -> None:
    code, out, err = cli_invoke("hopf", "--v-ratio", "1.3", "--kp", "20 kV/m", "--json")
    assert code == 0, err
    doc = _strict(out)
    model = build_model(Config())
    pts = hopf_on_line(MagnetOnGuideway.from_model(model, 1.3), kp=20e3)
    assert len(doc["points"]) == len(pts) >= 1
    for rec, k in zip(doc["points"], range(len(pts)), strict=True):
        assert list(rec) == KEYS
        assert rec["kp"] == 20e3 and rec["v_ratio"] == 1.3
        assert rec["kd"] == pytest.approx(pts.kd[k], rel=1e-12)
        assert rec["ell"] == pytest.approx(pts.ell[k], rel=1e-12)
        assert rec["criticality"] in ("super", "sub")
        # 1 kV s/m into the side of the cycle: sqrt(|dmu_dkd| 1000 / |ell|)
        amp = math.sqrt(abs(rec["dmu_dkd"]) * 1e3 / abs(rec["ell"]))
        assert rec["amplitude_1k"] == pytest.approx(amp, rel=1e-12)
    assert doc["amplitude_step"] == {"gain": "kd", "value": 1000.0, "units": "V*s/m"}
    assert doc["R"] == 5.0
    near = [r for r in doc["points"] if abs(r["kd"] - 36.41e3) < 20]
    assert len(near) == 1 and near[0]["criticality"] == "sub"


def test_line_of_fixed_kd_text() -> None:
    code, out, err = cli_invoke("hopf", "--v-ratio", "1.3", "--kd", "36 kV*s/m")
    assert code == 0, err
    lines = out.strip().splitlines()
    assert "R = 5 ohm" in lines[0]
    assert len(lines) >= 2
    for line in lines[1:]:
        assert "kV/m" in line and "kV s/m" in line and "rad/s" in line and "Hz" in line
        assert "super-critical" in line or "sub-critical" in line or "undetermined" in line
        assert "1 kV/m past" in line or "amplitude -" in line


def test_along_speed_the_published_crossing() -> None:
    """Kp = 20 kV/m, Kd = 40 kV s/m over [sweep] v_ratio: the loss of stability near 1.3 c_cr."""
    code, out, err = cli_invoke("hopf", "--kp", "20 kV/m", "--kd", "40 kV*s/m", "--json")
    assert code == 0, err
    doc = _strict(out)
    assert doc["query"] == "speed" and doc["v_ratio_range"] == [0.1, 2.0]
    v = [r["v_ratio"] for r in doc["points"]]
    assert v == sorted(v) and any(abs(x - 1.31) < 0.02 for x in v)
    model = build_model(Config())
    for r in doc["points"]:
        char = Characteristic.magnet(model.suspension, model.guideway, r["v_ratio"] * model.critical_speed)
        s = 1j * r["omega"]
        assert abs(char(s, 20e3, 40e3)) < 1e-9 * float(char.term_scale(s, 20e3, 40e3))


def test_python_entry_and_xarray() -> None:
    res = hlstab.hopf_points(v_ratio=0.5, Kp="20 kV/m")
    assert isinstance(res, hlstab.HopfResult)
    ds = res.to_xarray()
    assert ds.sizes["point"] == len(res)
    assert ds["ell"].attrs["units"] == "1/(s*m^2)" and ds["criticality"].dtype == np.int8
    assert "R = 5 ohm" in res.summary()
    k = int(np.argmin(np.abs(ds["kd"].values - 15e3)))
    assert ds["criticality"].values[k] == -1
    assert 2e-3 < ds["amplitude_1k"].values[k] < 4e-3  # the issue's ~3 mm cycle
    other = hlstab.hopf_points(v_ratio=0.5, Kp=20e3, R=8.0)
    assert other.R == 8.0


@pytest.mark.parametrize(("args", "words"), [
    (("--v-ratio", "1.3"), ("--kp/--kd",)),
    (("--v-ratio", "1.3", "--kp", "20 kV/m", "--kd", "40 kV*s/m"), ("--kp/--kd",)),
    (("--kp", "20 kV/m"), ("--v-ratio",)),
    (("--v-ratio", "1.3", "--kp", "20 kV"), ("--kp", "V/m")),
    (("--v-ratio", "-1", "--kp", "20 kV/m"), ("--v-ratio", ">= 0")),
    (("--v-ratio", "1.3", "--kd", "abc"), ("--kd",)),
])
def test_bad_flags(args: tuple[str, ...], words: tuple[str, ...]) -> None:
    cli_user_error("hopf", args, *words)


@pytest.mark.parametrize("kind", ["spring", "mass"])
def test_linear_interfaces_say_not_applicable(tmp_path: Path, kind: str) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[suspension]\nkind = "{kind}"\n')
    cli_user_error("hopf", (cfg, "--v-ratio", "1.0", "--kp", "20 kV/m"),
                   str(cfg), "[suspension] kind", "not applicable")
    with pytest.raises(ValueError, match="not applicable"):
        hlstab.hopf_points(cfg, v_ratio=1.0, Kp=20e3)


def test_single_speed_sweep_axis_is_an_error(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[sweep]\nv_ratio = 1.3\n")
    cli_user_error("hopf", (cfg, "--kp", "20 kV/m", "--kd", "40 kV*s/m"), str(cfg), "v_ratio")
