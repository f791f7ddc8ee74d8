"""`hlstab.hopf_points`, ``hlstab hopf`` and the sweep's boundary criticality for a vehicle of
several magnets (docs/model.md sections 11 and 14): the same points as
`hlstab.linear.array_hopf`, the other unstable eigenvalues by the certified count, and the
layout in the result."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from clihelp import cli_invoke

import hlstab
from hlstab.config.schema import config_from_dict
from hlstab.linear.array_count import count_array
from hlstab.linear.array_hopf import array_hopf_on_line
from hlstab.model.bridge import build_model

PAIR = ["-6 m", "6 m"]


def test_line_of_two_modules() -> None:
    r = hlstab.hopf_points(None, v_ratio=1.3, Kp="20 kV/m", magnets=PAIR)
    model = build_model(config_from_dict({"vehicle": {"magnets": PAIR}}), several_magnets=True)
    char = model.magnet_array().characteristic(model.speed(1.3))
    ref = array_hopf_on_line(char, kp=20e3)
    assert len(r) == len(ref) >= 2 and r.magnets == (-6.0, 6.0)
    np.testing.assert_array_equal(r.points.omega, ref.points.omega)
    np.testing.assert_array_equal(r.points.ell, ref.points.ell)
    assert r.gap_shape is not None and r.gap_shape.shape == (len(r), 2)
    for k in range(len(r)):  # the other unstable eigenvalues: the count beside the point
        step = -np.sign(r.points.dmu_dkd[k]) * 1e-6 * r.points.kd[k]
        n = int(count_array(char, 20e3, r.points.kd[k] + step).n_unstable)
        assert r.others[k] == n
    assert r.kp_min == float(np.max(model.array_steady_state(1.3).Kp_min))


def test_along_speed_of_two_modules() -> None:
    r = hlstab.hopf_points(None, Kp="20 kV/m", Kd="40 kV*s/m", v_range=(1.3, 1.36),
                           magnets=PAIR)
    assert len(r) == 1 and 1.3 < r.v_ratio[0] < 1.36 and r.others[0] >= 0
    model = build_model(config_from_dict({"vehicle": {"magnets": PAIR}}), several_magnets=True)
    char = model.magnet_array().characteristic(float(r.points.v[0]))
    assert char.relative_residual(np.array([1j * r.points.omega[0]]), 20e3, 40e3)[0] < 1e-9


def test_cli_json_names_the_magnets(tmp_path: Path) -> None:
    cfg = tmp_path / "two.toml"
    cfg.write_text('[vehicle]\nmagnets = ["-6 m", "6 m"]\n')
    code, out, err = cli_invoke("hopf", cfg, "--v-ratio", "1.3", "--kp", "20 kV/m", "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["magnets"] == [-6.0, 6.0] and len(doc["points"]) >= 2
    assert all(abs(max(p["gap_ratio"]) - 1.0) < 1e-12 for p in doc["points"])

