"""`hlstab design` (docs/model.md section 13): the recommended pair against independent
checks -- its eigenvalues from `hlstab.eigenvalues` (a separate one-point sweep), direct
runs of the batched integrator from the required disturbance at every speed, and a brute
force over the design's own arrays for the ranking -- the failing requirement when no
pair qualifies, the JSON, the chart and bad input."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from clihelp import assert_user_error, cli_invoke

from hlstab.config.schema import config_from_dict
from hlstab.nonlinear.batch import OUTCOME_CODES, BatchPoints, simulate_batch

TEXT = """
[sweep]
v_ratio = [0.5, 1.3]
Kp = {start = "10 kV/m", stop = "50 kV/m", num = 5}
Kd = {start = "20 kV*s/m", stop = "80 kV*s/m", num = 5}
[basin]
duration = "10 s"
tolerance = "0.1 mm"
"""


def _cfg() -> Any:
    import tomllib

    return config_from_dict(tomllib.loads(TEXT))


@pytest.fixture(scope="module")
def designed() -> Any:
    from hlstab.runs.design import run_design

    return run_design(_cfg(), 2e-3, 0.3)


def test_recommended_pair_meets_every_requirement(designed: Any) -> None:
    import hlstab
    from hlstab.model.bridge import build_model
    from hlstab.nonlinear.plant import Plant
    from hlstab.runs.atlas import plan_atlas, slice_fit
    from hlstab.runs.basin import atlas_config, plan_basin
    from hlstab.runs.design import speed_config

    res = designed
    assert res.recommended is not None and res.failure is None
    kp, kd = res.to_dict()["recommended"]["kp"], res.to_dict()["recommended"]["kd"]
    for v in res.v_ratio:
        ev = hlstab.eigenvalues(None, v_ratio=float(v), Kp=kp, Kd=kd)
        assert ev.real.max() < -0.3, (v, ev.real.max())
        # direct runs from the disturbance, both signs, on the fit hlstab basin uses
        cfg = speed_config(_cfg(), float(v))
        plan = plan_basin(cfg)
        acfg = atlas_config(cfg)
        fit = slice_fit(acfg, plan_atlas(acfg), 0)
        plant = Plant.from_model(build_model(cfg), 0.0, 0.0, float(v), None)
        out = simulate_batch(plant, fit.model, BatchPoints(np.array([kp, kp]), np.array([kd, kd]),
                                                           np.array([-2e-3, 2e-3]), 0.0),
                             plan.atlas.settings).outcome
        assert np.all(out == OUTCOME_CODES["decays"]), (v, out)


def test_ranking_is_the_largest_worst_case(designed: Any) -> None:
    res = designed
    assert np.all(res.region <= res.linear_ok)
    smaller = np.fmin(res.critical["closing"], res.critical["opening"])
    worst = np.where(res.region, smaller.min(axis=0), -np.inf)
    j, i = res.recommended
    assert worst[j, i] >= worst.max() - res.tolerance
    assert np.all(smaller[:, res.region] > 2e-3)
    d = res.to_dict()
    assert d["worst_critical_offset"] == pytest.approx(float(smaller[:, j, i].min()))
    assert d["binding_v_ratio"] in (0.5, 1.3)
    assert d["worst_decay_rate"] > 0.3
    assert d["worst_decay_rate"] == pytest.approx(float(res.decay_rate[:, j, i].min()))


def test_no_pair_names_the_failing_requirement(tmp_path: Path) -> None:
    from hlstab.runs.design import run_design

    res = run_design(_cfg(), 2e-3, 1e3)  # a decay rate no gain of the grid reaches
    assert res.failure is not None and res.failure["requirement"] == "linear"
    assert res.failure["v_ratio"] in (0.5, 1.3) and "1000 1/s" in res.failure["message"]
    cfg = tmp_path / "d.toml"
    cfg.write_text(TEXT)
    code, stdout, err = cli_invoke("design", cfg, "--disturbance", "13 mm", "-o", tmp_path / "r.png",
                                   "--quiet", "--decay-margin", "0.3")
    assert code == 1, (stdout, err)
    assert "no pair qualifies" in stdout and "critical offset above 13 mm" in stdout
    assert (tmp_path / "r.png").stat().st_size > 5_000


def test_cli_json_and_chart(tmp_path: Path, designed: Any) -> None:
    cfg = tmp_path / "d.toml"
    cfg.write_text(TEXT)
    code, stdout, err = cli_invoke("design", cfg, "--disturbance", "2 mm", "--decay-margin", "0.3",
                                   "--json", "-o", tmp_path / "d.h5", "--chart", tmp_path / "d.png")
    assert code == 0, err
    d = json.loads(stdout)
    assert d["recommended"] == designed.to_dict()["recommended"]
    for key in ("worst_critical_offset", "binding_v_ratio", "worst_decay_rate", "n_qualifying"):
        assert key in d
    assert (tmp_path / "d.png").stat().st_size > 5_000
    import hlstab

    back = hlstab.open_result(tmp_path / "d.h5")  # the file says what the JSON says
    assert json.loads(json.dumps(back.to_dict(), allow_nan=True).replace("Infinity", "null")) == d
    assert not (tmp_path / "d.h5.parts").exists()


@pytest.mark.parametrize(("args", "words"), [
    (("--disturbance", "-1 mm"), ("--disturbance", "positive")),
    (("--disturbance", "3 kg"), ("--disturbance",)),
    (("--disturbance", "20 mm"), ("--disturbance", "max_offset")),
    (("--disturbance", "2 mm", "--decay-margin", "-1"), ("--decay-margin",)),
    ((), ("--disturbance", "required")),
])
def test_bad_inputs(tmp_path: Path, args: tuple[str, ...], words: tuple[str, ...]) -> None:
    cfg = tmp_path / "d.toml"
    cfg.write_text(TEXT)
    out = tmp_path / "x.png"
    out.write_bytes(b"keep")
    code, stdout, err = cli_invoke("design", cfg, *args, "-o", out)
    assert_user_error(code, stdout, err, *words)
    assert out.read_bytes() == b"keep"


def test_python_api(designed: Any, tmp_path: Path) -> None:
    import hlstab

    # an override equal to the config's value: the same design, recorded in the provenance
    res = hlstab.design(_cfg(), disturbance="2 mm", decay_margin=0.3, duration="10 s",
                        path=tmp_path / "api.h5")
    assert res.to_dict()["recommended"] == designed.to_dict()["recommended"]
    back = hlstab.open_result(tmp_path / "api.h5")
    assert back.to_dict() == res.to_dict() and res.path == tmp_path / "api.h5"
    assert json.loads(back.attrs["overrides"]) == {"duration": "10 s"}
    with pytest.raises(ValueError, match="path"):
        hlstab.design(_cfg(), disturbance="2 mm", path=tmp_path / "x.png")
    with pytest.raises(ValueError, match="disturbance"):
        hlstab.design(_cfg(), disturbance="-2 mm")
    with pytest.raises(ValueError, match="disturbance"):
        hlstab.design(_cfg(), disturbance="2 kg")


def test_parameter_axes_refused(tmp_path: Path) -> None:
    cfg = tmp_path / "d.toml"
    cfg.write_text(TEXT + "R = [4.0, 5.0]\n")  # under [basin]
    code, stdout, err = cli_invoke("design", cfg, "--disturbance", "2 mm", "-o", tmp_path / "x.png")
    assert_user_error(code, stdout, err, "d.toml", "[basin] R", "speeds and gains only")
