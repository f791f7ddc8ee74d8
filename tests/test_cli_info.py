"""`hlstab --version/--help`, `hlstab info` and `hlstab init`, and one-line user errors.

The real console behaviour (exit codes, stderr, no traceback) is checked in a
subprocess (``python -m hlstab``); the many small variations go through
typer's CliRunner on the same app.
"""

from __future__ import annotations

import json
import math
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest
from clihelp import assert_user_error as assert_one_line_error  # the one CLI helper
from clihelp import cli_invoke as invoke
from clihelp import cli_process as hlstab
from scipy.integrate import quad

from hlstab.cli.info import derived
from hlstab.config.schema import Config, load_config
from hlstab.model.guideway import Beam

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "configs" / "paper.toml"

# docs/model.md sections 3-4, worked by hand for the defaults
M, G, C, R, GAP = 7650.0, 9.81, 0.05, 5.0, 0.015
EI, RHO, K_D, C_D = 2.5e10, 1400.0, 2.8e7, 2.0e4
B = math.sqrt(M * G / C)
LAM = (K_D / (4 * EI)) ** 0.25
C_CR = (4 * EI * K_D / RHO**2) ** 0.25


def moving_receptance_by_quadrature(v: float) -> float:
    """G0hat(0) at speed v: (1/2pi) int dk / (EI k^4 - rho v^2 k^2 - i c_d v k + k_d) (real part even)."""

    def re(k: float) -> float:
        return (1.0 / (EI * k**4 - RHO * v * v * k * k - 1j * C_D * v * k + K_D)).real

    return 2.0 * quad(re, 0.0, np.inf, epsabs=0.0, epsrel=1e-12, limit=200)[0] / (2 * np.pi)


# --------------------------------------------------------------------------- version, help


def test_version() -> None:
    proc = hlstab("--version")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"hlstab {version('hlstab')}"
    assert proc.stderr == ""


def test_help() -> None:
    proc = hlstab("--help")
    assert proc.returncode == 0, proc.stderr
    for command in ("info", "init", "sweep", "plot"):
        assert command in proc.stdout
    code, out, _ = invoke("info", "--help")
    assert code == 0 and "--json" in out and "--v-ratio" in out
    code, out, _ = invoke("init", "--help")
    assert code == 0 and "--force" in out


# --------------------------------------------------------------------------- info


def test_info_text_in_a_real_process() -> None:
    proc = hlstab("info")
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    assert "1093.27 m/s" in text  # c_cr
    assert "6.1256 kV/m" in text  # Kp_min = R I_ss / gap
    assert "18.3769 A" in text  # I_ss
    assert "R = 5 ohm" in text
    assert "STABLE" in text and "UNSTABLE" not in text  # 20 kV/m, 40 kV s/m on a rigid guideway
    assert "Traceback" not in text + proc.stderr


def test_info_json_values() -> None:
    code, out, err = invoke("info", "--json")
    assert code == 0, err
    data = json.loads(out)  # the whole of stdout is one JSON object
    assert isinstance(data, dict)
    for key in ("c_cr", "I_ss", "U_ss", "Kp_min", "w0_ss", "u_ss"):
        assert isinstance(data[key], float), key
    # independent numbers
    assert data["c_cr"] == pytest.approx(C_CR, rel=1e-14)
    assert data["c_cr"] == pytest.approx(1093.27, abs=0.005)
    assert data["I_ss"] == pytest.approx(GAP * B, rel=1e-14)
    assert data["I_ss"] == pytest.approx(18.3769, abs=5e-5)
    assert data["U_ss"] == pytest.approx(R * GAP * B, rel=1e-14)
    assert data["Kp_min"] == pytest.approx(R * B, rel=1e-14)
    assert data["Kp_min"] == pytest.approx(6125.62, abs=0.01)
    assert data["a"] == pytest.approx(0.75, rel=1e-14)
    w0 = -M * G * LAM / (2 * K_D)
    assert data["w0_ss"] == pytest.approx(w0, rel=1e-13)
    assert data["u_ss"] == pytest.approx(w0 - GAP, rel=1e-14)
    assert data["R"] == 5.0 and data["rigid_stable"] is True
    # equal to the library's numbers (JSON floats round-trip exactly)
    lib = derived(Config())
    for key in ("c_cr", "I_ss", "U_ss", "Kp_min", "w0_ss", "u_ss", "a", "b", "k_i", "k_e"):
        assert data[key] == lib[key], key
    assert data["parameters"]["guideway.EI"] == 2.5e10


def test_info_at_speed_uses_the_moving_load_receptance() -> None:
    code, out, err = invoke("info", "--json", "--v-ratio", "0.5")
    assert code == 0, err
    data = json.loads(out)
    rest = json.loads(invoke("info", "--json")[1])
    assert data["v_ratio"] == 0.5 and data["v"] == pytest.approx(0.5 * C_CR, rel=1e-14)
    assert data["w0_ss"] < rest["w0_ss"] < 0  # deflects more (downward) when moving
    g0 = moving_receptance_by_quadrature(0.5 * C_CR)
    assert data["w0_ss"] == pytest.approx(-M * G * g0, rel=1e-10)
    assert data["u_ss"] == pytest.approx(data["w0_ss"] - GAP, rel=1e-14)
    # the damped beam is close to the undamped closed form lambda/(2 k_d sqrt(1 - 0.25))
    assert data["w0_ss"] == pytest.approx(-M * G * LAM / (2 * K_D * math.sqrt(0.75)), rel=5e-3)
    # the undamped beam gives the closed form exactly
    undamped = Beam(EI=EI, rho=RHO, k_d=K_D, c_d=0.0)
    assert complex(undamped.receptance(0.0, 0.5 * C_CR)).real == pytest.approx(
        LAM / (2 * K_D * math.sqrt(0.75)), rel=1e-12
    )
    # the speed-independent quantities do not change
    for key in ("c_cr", "I_ss", "U_ss", "Kp_min"):
        assert data[key] == rest[key]
    code, out, _ = invoke("info", "--v-ratio", "0.5")
    assert code == 0 and "v = 0.5 c_cr" in out


def test_info_with_the_paper_config() -> None:
    code, out, err = invoke("info", PAPER)
    assert code == 0, err
    assert str(PAPER) in out
    assert "25e6 kN*m^2" in out  # the value as given, beside its SI value
    assert "1093.27 m/s" in out and "6.1256 kV/m" in out and "R = 5 ohm" in out
    code, out, err = invoke("info", "--json", PAPER)
    assert code == 0, err
    data, rest = json.loads(out), json.loads(invoke("info", "--json")[1])
    assert data["source"] == str(PAPER)
    for key in ("c_cr", "I_ss", "U_ss", "Kp_min", "w0_ss", "u_ss"):
        assert data[key] == rest[key], key


def test_info_reports_the_configured_resistance(tmp_path: Path) -> None:
    path = tmp_path / "r7.yaml"
    path.write_text("magnet:\n  R: 7000 mohm\ncontrol:\n  Kd: 5 kV*s/m\n", encoding="utf-8")
    code, out, err = invoke("info", path)
    assert code == 0, err
    assert "R = 7 ohm" in out
    assert f"{7 * B / 1e3:.4f} kV/m" in out  # Kp_min = 8.5759 kV/m
    # Kd = 5 kV s/m < (Kp - Kp_min)/a = (20 - 8.576) kV/m / 1.05 1/s: unstable on a rigid guideway
    assert "UNSTABLE" in out
    data = json.loads(invoke("info", "--json", path)[1])
    assert data["R"] == 7.0 and data["Kp_min"] == pytest.approx(7 * B, rel=1e-14)
    assert data["rigid_stable"] is False
    assert data["rigid_Kd_min"] == pytest.approx((2e4 - 7 * B) / (GAP * 7 / (2 * C)), rel=1e-13)


def test_info_rejects_a_negative_speed() -> None:
    code, out, err = invoke("info", "--v-ratio", "-0.5")
    assert_one_line_error(code, out, err, "--v-ratio")


# --------------------------------------------------------------------------- init


def test_init_writes_a_loadable_config_and_respects_force(tmp_path: Path) -> None:
    path = tmp_path / "my case.toml"
    code, out, err = invoke("init", path)
    assert code == 0, err
    assert path.is_file() and str(path) in out
    assert load_config(path) == Config()
    assert path.read_bytes() == (REPO / "src" / "hlstab" / "config" / "paper.toml").read_bytes()
    # refuses to overwrite
    path.write_text("[magnet]\nR = 9\n", encoding="utf-8")
    code, out, err = invoke("init", path)
    assert_one_line_error(code, out, err, str(path), "--force")
    assert path.read_text(encoding="utf-8") == "[magnet]\nR = 9\n"
    # --force overwrites
    code, out, err = invoke("init", path, "--force")
    assert code == 0, err
    assert load_config(path) == Config()


@pytest.mark.slow
def test_init_in_a_real_process(tmp_path: Path) -> None:
    proc = hlstab("init", "new.toml", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert load_config(tmp_path / "new.toml") == Config()
    proc = hlstab("init", "new.toml", cwd=tmp_path)
    assert_one_line_error(proc.returncode, proc.stdout, proc.stderr, "new.toml", "exists")


def test_init_into_a_missing_directory(tmp_path: Path) -> None:
    target = tmp_path / "nowhere" / "x.toml"
    code, out, err = invoke("init", target)
    assert_one_line_error(code, out, err, str(target))
    assert not target.exists()


# --------------------------------------------------------------------------- bad inputs

BAD_INPUTS = {
    # name: (file name, content or None for a missing file, words the error line must contain)
    "missing file": ("absent.toml", None, ("absent.toml", "does not exist")),
    "malformed TOML": ("broken.toml", '[vehicle]\nM = "7650 kg\n', ("broken.toml", "TOML", "line 2")),
    "malformed YAML": ("broken.yaml", "vehicle:\n  M: [7650,\n", ("broken.yaml", "YAML", "line")),
    "unknown key": ("typo.toml", "[vehicle]\nmass = 7650\n", ("typo.toml", "[vehicle]", "mass", "valid keys: M")),
    "wrong dimension": ("dim.toml", '[guideway]\nEI = "25e6 kN/m^2"\n', ("dim.toml", "[guideway] EI", "N*m^2")),
    "non-positive mass": ("mass.yaml", "vehicle:\n  M: -7650\n", ("mass.yaml", "[vehicle] M", "> 0")),
    "non-numeric value": ("text.toml", '[magnet]\nR = "five ohm"\n', ("text.toml", "[magnet] R")),
}


def _bad_file(tmp_path: Path, name: str) -> tuple[Path, tuple[str, ...]]:
    filename, content, words = BAD_INPUTS[name]
    path = tmp_path / filename
    if content is not None:
        path.write_text(content, encoding="utf-8")
    return path, words


@pytest.mark.slow
@pytest.mark.parametrize("name", list(BAD_INPUTS))
def test_bad_input_is_one_line_exit_2_in_a_real_process(name: str, tmp_path: Path) -> None:
    path, words = _bad_file(tmp_path, name)
    proc = hlstab("info", path)
    assert_one_line_error(proc.returncode, proc.stdout, proc.stderr, str(path), *words)


@pytest.mark.parametrize("name", list(BAD_INPUTS))
@pytest.mark.parametrize("extra", [(), ("--json",), ("--v-ratio", "1.3")])
def test_bad_input_with_options(name: str, extra: tuple[str, ...], tmp_path: Path) -> None:
    path, words = _bad_file(tmp_path, name)
    code, out, err = invoke("info", *extra, path)
    assert_one_line_error(code, out, err, str(path), *words)
