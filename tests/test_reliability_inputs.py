"""Issue 11, items 5-6: every bad input ends in one line and exit code 2, fast, and nothing is
overwritten. Each case of the issue is reproduced here; the property test at the end draws
random configs (extreme and malformed values, wrong types, unknown keys) and checks that
every command either succeeds or refuses in one line, within a time limit."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from clihelp import assert_user_error, cli_invoke, cli_process

from hlstab.config.schema import Config, ConfigError, config_from_dict, load_config
from hlstab.config.tomlwriter import dumps
from hlstab.config.units import UnitError, to_si

TINY_SWEEP = {"v_ratio": [1.3], "Kp": {"start": 0, "stop": 6e4, "num": 3},
              "Kd": {"start": 0, "stop": 1e5, "num": 3}}
SHORT_RUN = {"duration": "0.02 s", "output_step": "1 ms"}


def write(path: Path, data: dict[str, Any]) -> Path:
    path.write_text(dumps(data) if path.suffix == ".toml" else yaml.safe_dump(data), encoding="utf-8")
    return path


# --------------------------------------------------------------------------- unit expressions


@pytest.mark.parametrize("text", ["10**400 ohm", "9**9**9 ohm", "1e400 ohm", "2*10**999 ohm",
                                  "1 ohm^99", "1 ohm**2**3", "(((ohm", "1 ohm)", "1" * 300 + " ohm",
                                  "nan ohm", "inf ohm", "1e308 Gohm"])
def test_unit_expression_attacks_are_one_line_and_fast(text: str, tmp_path: Path) -> None:
    start = time.perf_counter()
    with pytest.raises(UnitError) as exc:
        to_si(text, "ohm")
    assert "\n" not in str(exc.value)
    path = write(tmp_path / "u.toml", {"magnet": {"R": text}})
    code, out, err = cli_invoke("info", path)
    assert_user_error(code, out, err, str(path), "[magnet] R")
    assert time.perf_counter() - start < 5.0


def test_power_tower_in_a_real_process_does_not_hang(tmp_path: Path) -> None:
    path = write(tmp_path / "tower.toml", {"magnet": {"R": "9**9**9 ohm"}})
    proc = cli_process("info", path, timeout=60)
    assert_user_error(proc.returncode, proc.stdout, proc.stderr, "[magnet] R", "10**N")


@pytest.mark.parametrize(("text", "value"), [("5 ohm", 5.0), ("2*10**3 ohm", 2e3), ("10^-3 kohm", 1.0),
                                             ("2 * 10^3 ohm", 2e3), ("0.5 kohm", 500.0), ("kohm", 1e3),
                                             ("-2.5e-3 ohm", -2.5e-3), ("1.5e3", 1.5e3)])
def test_ordinary_unit_strings_still_read(text: str, value: float) -> None:
    assert to_si(text, "ohm") == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize(("text", "unit", "value"), [("25e6 kN*m^2", "N*m^2", 2.5e10),
                                                     ("20 kN*s/m^2", "N*s/m^2", 2e4),
                                                     ("0.05 N*m^2/A^2", "N*m^2/A^2", 0.05),
                                                     ("40 kV*s/m", "V*s/m", 4e4),
                                                     ("1 V/(m*s)*s", "V/m", 1.0),
                                                     ("1 N*s/m**2", "N*s/m^2", 1.0)])
def test_compound_units_still_read(text: str, unit: str, value: float) -> None:
    assert to_si(text, unit) == pytest.approx(value, rel=1e-14)


def test_huge_integer_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    path.write_text(f"vehicle:\n  M: {10**400}\n", encoding="utf-8")
    assert_user_error(*cli_invoke("info", path), "[vehicle] M", "finite")


# --------------------------------------------------------------------------- ranges


@pytest.mark.parametrize(("section", "key", "value"), [
    ("guideway", "rho", 1e300), ("magnet", "gap", 1e-300), ("guideway", "c_d", 1e-300),
    ("vehicle", "M", 1e300), ("magnet", "C", 1e-300), ("magnet", "R", 1e300),
    ("guideway", "k_d", 1e300), ("guideway", "EI", 1e-300), ("magnet", "g", 1e300),
    ("control", "Kp", 1e300), ("guideway", "k_g", 1e-300), ("suspension", "k_c", 1e300),
])
def test_extreme_physical_values_are_refused_with_their_range(section: str, key: str, value: float,
                                                              tmp_path: Path) -> None:
    path = write(tmp_path / "x.toml", {section: {key: value}})
    for extra in ((), ("--json",), ("--v-ratio", "1.3")):
        assert_user_error(*cli_invoke("info", *extra, path), str(path), f"[{section}] {key}", "between")


@pytest.mark.parametrize(("section", "key", "value", "words"), [
    ("numerics", "curve_resolution", 1e-12, (">= 0.01",)),
    ("numerics", "max_phase_step", 1e-12, (">= 0.01",)),
    ("simulation", "atol", 1e-300, (">= 1e-14",)),
    ("simulation", "rtol", 1e-300, (">= 1e-12",)),
    ("simulation", "duration", "1e9 s", ("between",)),
    ("simulation", "time_step", "1e-12 s", ("between",)),
    ("simulation", "velocity_offset", "1e6 m/s", ("between",)),
    ("simulation", "v_ratio", math.inf, ("v_ratio",)),
    ("simulation", "v_ratio", 1e6, ("<= 10",)),
])
def test_unbounded_numerics_are_refused_with_a_range(section: str, key: str, value: Any, words: tuple[str, ...],
                                                     tmp_path: Path) -> None:
    path = write(tmp_path / "n.toml", {section: {key: value}, "sweep": TINY_SWEEP})
    out = tmp_path / "out.h5"
    command = "simulate" if section == "simulation" else "sweep"
    assert_user_error(*cli_invoke(command, path, "-o", out), str(path), f"[{section}] {key}", *words)
    assert not out.exists()


@pytest.mark.parametrize("grid", [{"start": 0, "stop": 6e4, "num": 10**7},
                                  {"start": 0, "stop": 6e4, "num": math.inf},
                                  {"start": 0, "stop": 6e4, "num": math.nan},
                                  {"start": -1e308, "stop": 1e308, "num": 3}])
def test_grid_sizes_and_spans_are_bounded(grid: dict[str, Any], tmp_path: Path) -> None:
    path = write(tmp_path / "g.toml", {"sweep": {"v_ratio": [1.3], "Kp": grid}})
    assert_user_error(*cli_invoke("sweep", path, "-o", tmp_path / "o.h5"), "[sweep] Kp")
    assert not (tmp_path / "o.h5").exists()


# --------------------------------------------------------------------------- the beam c_d = 0 rule


@pytest.mark.parametrize(("data", "where"), [
    ({"guideway": {"c_d": 0}}, "[guideway] c_d"),
    ({"guideway": {"c_d": 0}, "sweep": {"guideway_model": ["beam", "lumped"]}}, "[guideway] c_d"),
    ({"guideway": {"model": "lumped", "c_d": 0}, "sweep": {"guideway_model": ["lumped", "beam"]}},
     "[guideway] c_d"),
    ({"sweep": {"c_d": [0.0, 2e4]}}, "[sweep] c_d"),
    ({"sweep": {"c_d": [0.0, 2e4], "guideway_model": ["rigid", "beam"]}}, "[sweep] c_d"),
])
def test_no_beam_without_damping_in_any_sweep(data: dict[str, Any], where: str, tmp_path: Path) -> None:
    data.setdefault("sweep", {}).update({k: v for k, v in TINY_SWEEP.items() if k not in data["sweep"]})
    path = write(tmp_path / "cd.toml", data)
    out = tmp_path / "o.h5"
    assert_user_error(*cli_invoke("sweep", path, "-o", out), str(path), where, "c_d > 0")
    assert not out.exists() and not (tmp_path / "o.h5.parts").exists()


def test_zero_damping_is_fine_without_a_beam() -> None:
    cfg = config_from_dict({"guideway": {"model": "lumped", "c_d": 0},
                            "sweep": {"guideway_model": ["lumped", "rigid"]}})
    cfg.check_sweep()  # no beam anywhere: nothing to refuse
    config_from_dict({"sweep": {"c_d": [1.0, 2e4]}}).check_sweep()
    with pytest.raises(ConfigError) as exc:
        config_from_dict({"sweep": {"c_d": [0.0, 2e4]}}).check_sweep()
    assert (exc.value.section, exc.value.field) == ("sweep", "c_d") and isinstance(exc.value, ValueError)


# --------------------------------------------------------------------------- gaps of a simulation


def test_max_gap_below_the_gap_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path / "mg.toml", {"simulation": {"max_gap": "10 mm", **SHORT_RUN}})
    assert_user_error(*cli_invoke("simulate", path, "-o", tmp_path / "r.h5"), str(path),
                      "[simulation] max_gap", "nominal gap")
    assert not (tmp_path / "r.h5").exists()


@pytest.mark.parametrize("offset", ["1 m", "285 mm", "10 m"])
def test_gap_offset_beyond_max_gap_is_refused(offset: str, tmp_path: Path) -> None:
    path = write(tmp_path / "go.toml", {"simulation": {"gap_offset": offset, **SHORT_RUN}})
    assert_user_error(*cli_invoke("simulate", path, "-o", tmp_path / "r.h5"), str(path),
                      "[simulation] gap_offset", "max_gap")


def test_gap_offset_closing_the_gap_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path / "gc.toml", {"simulation": {"gap_offset": "-20 mm", **SHORT_RUN}})
    assert_user_error(*cli_invoke("simulate", path, "-o", tmp_path / "r.h5"), str(path), "gap_offset")
    assert not (tmp_path / "r.h5").exists()


# --------------------------------------------------------------------------- files and formats


def test_duplicate_yaml_keys_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "dup.yaml"
    path.write_text("vehicle:\n  M: 1000\n  M: 7650\n", encoding="utf-8")
    assert_user_error(*cli_invoke("info", path), str(path), "duplicate key 'M'", "line 3")
    path.write_text("vehicle:\n  M: 7650\nmagnet:\n  R: 5\nvehicle:\n  M: 1\n", encoding="utf-8")
    assert_user_error(*cli_invoke("info", path), str(path), "duplicate key 'vehicle'")


def test_duplicate_toml_keys_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "dup.toml"
    path.write_text("[vehicle]\nM = 1000\nM = 7650\n", encoding="utf-8")
    assert_user_error(*cli_invoke("info", path), str(path), "TOML", "line 3")
    path.write_text("[vehicle]\nM = 1000\n[vehicle]\nM = 7650\n", encoding="utf-8")
    assert_user_error(*cli_invoke("info", path), str(path), "TOML")


@pytest.mark.parametrize("name", ["my.yaml", "my.yml", "my.toml", "my.cfg"])
def test_init_writes_what_hlstab_reads_back(name: str, tmp_path: Path) -> None:
    path = tmp_path / name
    code, out, err = cli_invoke("init", path)
    assert code == 0 and err == "", err
    if path.suffix == ".cfg":  # not YAML by name: TOML, read as TOML
        assert load_config(path.rename(tmp_path / "my.toml")) == Config()
    else:
        assert load_config(path) == Config()
    if path.suffix in (".yaml", ".yml"):
        assert isinstance(yaml.safe_load(path.read_text(encoding="utf-8")), dict)


def test_init_refusals(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert_user_error(*cli_invoke("init", tmp_path, "--force"), str(tmp_path), "directory")
    assert_user_error(*cli_invoke("init", tmp_path / "absent" / "x.toml"), "does not exist")
    blocker = tmp_path / "file"
    blocker.write_text("keep", encoding="utf-8")
    assert_user_error(*cli_invoke("init", blocker / "x.toml"), "not a directory")
    assert blocker.read_text(encoding="utf-8") == "keep"
    import hlstab.cli.init as init_module

    monkeypatch.setattr(init_module.os, "access", lambda *a, **k: False)  # an unwritable directory
    assert_user_error(*cli_invoke("init", tmp_path / "x.toml"), "not writable")
    assert not (tmp_path / "x.toml").exists()


def test_init_into_a_read_only_directory_in_a_real_process(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        proc = cli_process("init", ro / "x.toml")
        if proc.returncode == 0:  # root may write anyway: then the file must be a valid config
            assert load_config(ro / "x.toml") == Config()
        else:
            assert_user_error(proc.returncode, proc.stdout, proc.stderr, "x.toml")
    finally:
        ro.chmod(0o755)


def test_plot_of_a_directory_is_one_line(tmp_path: Path) -> None:
    assert_user_error(*cli_invoke("plot", tmp_path), str(tmp_path), "directory")
    proc = cli_process("plot", ".", cwd=tmp_path)
    assert_user_error(proc.returncode, proc.stdout, proc.stderr, "directory")


def test_scheduler_without_dask_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "o.h5"
    assert_user_error(*cli_invoke("sweep", "--scheduler", "tcp://localhost:8786", "-o", out),
                      "--scheduler", "--backend dask")
    assert not out.exists()


# --------------------------------------------------------------------------- usage errors


@pytest.mark.parametrize("args", [("sweep", "--jobs", "abc"), ("info", "--v-ratio", "abc"),
                                  ("info", "--no-such-flag"), ("plot",), ("sweep", "-j"),
                                  ("simulate", "a.toml", "b.toml")])
def test_usage_errors_are_one_line_in_a_real_process(args: tuple[str, ...], tmp_path: Path) -> None:
    proc = cli_process(*args, cwd=tmp_path)
    assert_user_error(proc.returncode, proc.stdout, proc.stderr, "--help")


def test_usage_errors_are_one_line_in_process() -> None:
    assert_user_error(*cli_invoke("sweep", "--jobs", "abc"), "--jobs", "integer")
    assert_user_error(*cli_invoke("info", "--v-ratio", "abc"), "--v-ratio")


def test_help_and_version_still_work() -> None:
    proc = cli_process("--version")
    assert proc.returncode == 0 and proc.stdout.startswith("hlstab ")
    proc = cli_process()
    assert proc.returncode == 2 and "Commands:" in proc.stdout + proc.stderr


# --------------------------------------------------------------------------- strict JSON


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e999", "11"])
def test_info_json_refuses_non_finite_speeds(value: str) -> None:
    assert_user_error(*cli_invoke("info", "--v-ratio", value, "--json"), "--v-ratio")


def _strict(text: str) -> Any:
    def refuse(name: str) -> Any:
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("v_ratio", ["0", "1.3", "2", "10"])
def test_info_json_is_strict_json(v_ratio: str) -> None:
    code, out, err = cli_invoke("info", "--v-ratio", v_ratio, "--json")
    assert code == 0, err
    data = _strict(out)
    assert data["v_ratio"] == float(v_ratio)


def test_strict_json_maps_missing_values_to_null() -> None:
    from hlstab.cli.info import strict_json

    assert _strict(strict_json({"a": math.nan, "b": [1.0, math.inf], "c": {"d": -math.inf}})) == {
        "a": None, "b": [1.0, None], "c": {"d": None}}


# --------------------------------------------------------------------------- output equals input


@pytest.fixture
def config_file(tmp_path: Path) -> Path:
    return write(tmp_path / "c.toml", {"sweep": TINY_SWEEP, "simulation": SHORT_RUN})


@pytest.mark.parametrize("args", [
    ("sweep", "{c}", "-o", "{c}"),
    ("simulate", "{c}", "-o", "{c}"),
    ("simulate", "{c}", "-o", "{d}/r.h5", "--csv", "{c}"),
    ("simulate", "{c}", "-o", "{d}/r.h5", "--csv", "{d}/r.h5"),
    ("simulate", "{c}", "-o", "{d}/./r.h5", "--csv", "{d}/r.h5"),
])
def test_outputs_never_overwrite_inputs(args: tuple[str, ...], config_file: Path) -> None:
    before = config_file.read_bytes()
    filled = [a.format(c=config_file, d=config_file.parent) for a in args]
    assert_user_error(*cli_invoke(*filled), "is also the")
    assert config_file.read_bytes() == before
    assert not (config_file.parent / "r.h5").exists()


def test_output_through_a_symlink_to_the_config_is_refused(config_file: Path) -> None:
    link = config_file.parent / "link.h5"
    link.symlink_to(config_file)
    before = config_file.read_bytes()
    assert_user_error(*cli_invoke("sweep", config_file, "-o", link), "is also the config file")
    assert config_file.read_bytes() == before


def test_plot_output_equal_to_its_input_is_refused(tmp_path: Path) -> None:
    fake = tmp_path / "r.h5"
    fake.write_bytes(b"not really a result")
    assert_user_error(*cli_invoke("plot", fake, "-o", fake), "overwrite the result file")
    assert fake.read_bytes() == b"not really a result"


@pytest.mark.parametrize(("code", "rc", "stderr"), [(None, 0, ""), (0, 0, ""), (3, 3, ""),
                                                     ("'boom'", 1, "boom\n")])
def test_the_console_script_ends_with_sys_exit_semantics(code: Any, rc: int, stderr: str) -> None:
    """hlstab.cli.app._end skips the interpreter's teardown after a success (os._exit) but
    keeps what sys.exit does: the exit code, a message on stderr, flushed output and the
    exit handlers (loky cleans up its semaphores in one)."""
    import subprocess
    import sys

    prog = ("import atexit, sys; atexit.register(lambda: sys.stderr.write('handler ran'));"
            f"print('x' * 100000, end=''); from hlstab.cli.app import _end; _end({code})")
    out = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True, timeout=60)
    assert (out.returncode, out.stderr) == (rc, stderr + "handler ran")
    assert out.stdout == "x" * 100000  # buffered output into a pipe is not lost


def test_the_console_script_waits_for_live_workers() -> None:
    """With a worker process still alive (joblib's reusable pool after an atlas), the normal
    interpreter exit runs and shuts it down: no hang, no orphan."""
    import subprocess
    import sys

    prog = ("from joblib import Parallel, delayed\n"
            "import os\n"
            "pids = Parallel(n_jobs=2)(delayed(os.getpid)() for _ in range(4))\n"
            "print(' '.join(map(str, set(pids))))\n"
            "from hlstab.cli.app import _end\n"
            "_end(0)\n")
    out = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    time.sleep(1.0)
    for pid in map(int, out.stdout.split()):
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text()
