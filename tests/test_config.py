"""The configuration schema: defaults, units, errors, file formats, round trips, grids."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from hlstab.config.parameters import parameter
from hlstab.config.schema import (
    SWEEPABLE,
    Config,
    ConfigError,
    GridAxis,
    config_from_dict,
    load_config,
    read_config_file,
)

REPO = Path(__file__).resolve().parents[1]
SWEEP_SECTION = "sweep"


def unit_fields() -> list[tuple[str, str, str, Any]]:
    """``(section, key, SI unit, default)`` of every field with a physical unit, from the schema."""
    out = []
    for section, info in Config.model_fields.items():
        if section in ("atlas", "basin"):  # grids and optional settings: test_atlas_cli.py, test_basin.py
            continue
        model = info.annotation
        for key, field in model.model_fields.items():  # type: ignore[union-attr]
            extra = field.json_schema_extra
            unit = extra.get("unit") if isinstance(extra, dict) else None
            if unit is None:
                continue
            default = field.get_default(call_default_factory=True)
            out.append((section, key, str(unit), default))
    return out


UNIT_FIELDS = unit_fields()
# lists of quantities ([vehicle] magnets) are not scalars, and [vehicle] J is valid only with
# body = "rigid": both checked in tests/test_magnets_sweep_config.py
SCALAR_UNIT_FIELDS = [f for f in UNIT_FIELDS if f[0] != SWEEP_SECTION and f[2] != "1"
                      and not isinstance(f[3], tuple) and f[:2] != ("vehicle", "J")]
GRID_FIELDS = [f for f in UNIT_FIELDS if f[0] == SWEEP_SECTION]


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def assert_one_line_error(exc: pytest.ExceptionInfo[ConfigError], *words: str) -> str:
    message = str(exc.value)
    assert "\n" not in message and message.strip() == message and message, repr(message)
    for word in words:
        assert word in message, (word, message)
    return message


# --------------------------------------------------------------------------- defaults


def test_defaults_are_the_published_case() -> None:
    """docs/model.md section 3, typed in from the table (not from the code)."""
    cfg = Config()
    gw, mg, ctl = cfg.guideway, cfg.magnet, cfg.control
    assert (gw.EI, gw.rho, gw.k_d, gw.c_d) == (2.5e10, 1400.0, 2.8e7, 2.0e4)
    assert cfg.vehicle.M == 7650.0
    assert (mg.C, mg.R, mg.gap, mg.g) == (0.05, 5.0, 0.015, 9.81)
    assert (ctl.Kp, ctl.Kd) == (2.0e4, 4.0e4)
    # the published chart set: 20 speeds 0.1..2.0 c_cr, 201 x 201 gains 0-60 kV/m, 0-100 kV s/m
    sw = cfg.sweep
    np.testing.assert_allclose(sw.v_ratio.array, 0.1 * np.arange(1, 21), rtol=1e-14)
    np.testing.assert_allclose(sw.Kp.array, 300.0 * np.arange(201), rtol=1e-14, atol=1e-9)
    np.testing.assert_allclose(sw.Kd.array, 500.0 * np.arange(201), rtol=1e-14, atol=1e-9)
    # the limit-cycle case of section 10
    assert cfg.simulation.v_ratio == 1.3
    assert Config() == config_from_dict({}) == load_config(None)


def test_packaged_and_repository_paper_configs_are_identical_and_the_default(tmp_path: Path) -> None:
    packaged = REPO / "src" / "hlstab" / "config" / "paper.toml"
    repo_copy = REPO / "configs" / "paper.toml"
    assert packaged.read_bytes() == repo_copy.read_bytes()
    assert load_config(packaged) == Config()
    assert load_config(repo_copy) == Config()
    # the file really spells the values out (it is not an empty file loading to defaults)
    raw = read_config_file(repo_copy)
    assert raw["guideway"]["EI"] == "25e6 kN*m^2"
    assert {"guideway", "vehicle", "magnet", "control", "sweep"} <= set(raw)


# --------------------------------------------------------------------------- units


SCALED = [
    ("guideway", "EI", "25e6 kN*m^2", 2.5e10),
    ("guideway", "EI", "2.5e4 MN*m^2", 2.5e10),
    ("guideway", "rho", "1.4 Mg/m", 1400.0),
    ("guideway", "k_d", "28e3 kN/m^2", 2.8e7),
    ("guideway", "k_d", "28 MPa", 2.8e7),
    ("guideway", "c_d", "20 kN*s/m^2", 2.0e4),
    ("guideway", "c_d", "20 kPa*s", 2.0e4),
    ("vehicle", "M", "7650000 g", 7650.0),
    ("vehicle", "M", "7.65 t", 7650.0),
    ("magnet", "C", "50 mN*m^2/A^2", 0.05),
    ("magnet", "C", "0.05 H*m", 0.05),
    ("magnet", "R", "5000 mohm", 5.0),
    ("magnet", "R", "5 V/A", 5.0),
    ("magnet", "gap", "15 mm", 0.015),
    ("magnet", "gap", "1.5 cm", 0.015),
    ("magnet", "g", "981 cm/s^2", 9.81),
    ("control", "Kp", "20 kV/m", 2.0e4),
    ("control", "Kp", "20 V/mm", 2.0e4),
    ("control", "Kd", "40 kV*s/m", 4.0e4),
    ("control", "Kd", "40 V*s/mm", 4.0e4),
    ("simulation", "duration", "1 min", 60.0),
    ("simulation", "output_step", "1 ms", 1e-3),
    ("simulation", "gap_offset", "-2 mm", -2e-3),
    ("simulation", "velocity_offset", "5 cm/s", 0.05),
    ("simulation", "current_offset", "100 mA", 0.1),
    ("simulation", "voltage_limit", "1.5 kV", 1500.0),
    ("simulation", "time_step", "0.2 ms", 2e-4),
]


@pytest.mark.parametrize(("section", "key", "text", "si"), SCALED)
def test_quantities_with_units_convert_to_si(section: str, key: str, text: str, si: float) -> None:
    cfg = config_from_dict({section: {key: text}})
    assert getattr(getattr(cfg, section), key) == pytest.approx(si, rel=1e-13)
    # a plain number is SI
    cfg = config_from_dict({section: {key: si}})
    assert getattr(getattr(cfg, section), key) == si


def test_every_unit_field_is_covered_by_the_generic_checks() -> None:
    """The schema really has unit metadata (the generic tests below would be vacuous otherwise)."""
    names = {(s, k) for s, k, _, _ in SCALAR_UNIT_FIELDS}
    assert {("guideway", "EI"), ("vehicle", "M"), ("magnet", "R"), ("control", "Kd")} <= names
    assert {(s, k) for s, k, _, _, in SCALED} <= names
    assert {("sweep", "Kp"), ("sweep", "Kd"), ("sweep", "v_ratio")} <= {(s, k) for s, k, _, _ in GRID_FIELDS}


def _sample_value(section: str, key: str, default: Any) -> float:
    """The default, or (none or zero) 0.25 if valid, else a value inside the valid range."""
    if isinstance(default, int | float) and default not in (0, 0.0):
        return float(default)
    valid = parameter(section, key).valid
    return 0.25 if valid.contains(0.25) else float(np.sqrt(valid.low * valid.high))


@pytest.mark.parametrize(("section", "key", "unit", "default"), SCALAR_UNIT_FIELDS)
def test_every_unit_field_reads_its_own_unit_and_rejects_a_wrong_dimension(
    section: str, key: str, unit: str, default: Any, tmp_path: Path
) -> None:
    value = _sample_value(section, key, default)
    cfg = config_from_dict({section: {key: f"{value!r} {unit}"}})
    assert getattr(getattr(cfg, section), key) == pytest.approx(value, rel=1e-13)
    path = write(tmp_path, "wrong.toml", f'[{section}]\n{key} = "1 mol"\n')
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    assert_one_line_error(exc, str(path), f"[{section}] {key}", "mol")


def test_wrong_dimension_message(tmp_path: Path) -> None:
    path = write(tmp_path, "bad units.toml", '[guideway]\nEI = "25e6 kN*m"\n')
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    msg = assert_one_line_error(exc, str(path), "[guideway] EI", "N*m^2", "25e6 kN*m")
    assert msg.startswith(str(path))


# --------------------------------------------------------------------------- errors


def test_unknown_key_lists_the_valid_keys(tmp_path: Path) -> None:
    path = write(tmp_path, "typo.toml", "[guideway]\nEJ = 2.5e10\n")
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    msg = assert_one_line_error(exc, str(path), "[guideway]", "EJ")
    valid = msg.split("valid keys:")[1]
    for key in Config.model_fields["guideway"].annotation.model_fields:  # type: ignore[union-attr]
        assert key in valid, (key, msg)
    # an unknown section lists the sections
    path = write(tmp_path, "section.toml", "[wheels]\nn = 4\n")
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    msg = assert_one_line_error(exc, str(path), "wheels")
    for section in Config.model_fields:
        assert section in msg.split("valid keys:")[1]
    # and a misspelt grid key
    with pytest.raises(ConfigError) as exc:
        config_from_dict({"sweep": {"Kp": {"start": 0, "stop": 1, "n": 3}}}, source="grid.toml")
    assert_one_line_error(exc, "grid.toml", "[sweep] Kp", "'n'", "num")


@pytest.mark.parametrize(
    ("section", "key", "value"),
    [
        ("vehicle", "M", 0),
        ("vehicle", "M", -7650.0),
        ("vehicle", "M", "-7650 kg"),
        ("vehicle", "M", "0 kg"),
        ("guideway", "EI", 0.0),
        ("guideway", "rho", -1.0),
        ("guideway", "k_d", "0 N/m^2"),
        ("guideway", "c_d", "-1 N*s/m^2"),
        ("magnet", "C", 0.0),
        ("magnet", "R", "-5 ohm"),
        ("magnet", "gap", "0 mm"),
        ("simulation", "duration", "0 s"),
    ],
)
def test_non_positive_physical_values_are_errors(section: str, key: str, value: object, tmp_path: Path) -> None:
    path = write(tmp_path, "neg.yaml", yaml.safe_dump({section: {key: value}}))
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    msg = assert_one_line_error(exc, str(path), f"[{section}] {key}")
    assert ">" in msg  # says what the bound is


def test_zero_damping_is_allowed() -> None:
    assert config_from_dict({"guideway": {"c_d": 0}}).guideway.c_d == 0.0


@pytest.mark.parametrize("value", ['"heavy"', '""', "true", "[7650]", "{ value = 7650 }", '"7650 kg kg"', '"nan kg"'])
def test_non_numeric_values_are_errors(value: str, tmp_path: Path) -> None:
    path = write(tmp_path, "nonnum.toml", f"[vehicle]\nM = {value}\n")
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    assert_one_line_error(exc, str(path), "[vehicle] M")


def test_malformed_toml(tmp_path: Path) -> None:
    path = write(tmp_path, "broken.toml", '[guideway]\nEI = "25e6 kN*m^2"\n[vehicle\nM = 7650\n')
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    assert_one_line_error(exc, str(path), "TOML", "line 3")


def test_malformed_yaml(tmp_path: Path) -> None:
    path = write(tmp_path, "broken.yaml", "guideway:\n  EI: 2.5e10\nvehicle: {M: [7650,\n")
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    assert_one_line_error(exc, str(path), "YAML", "line")
    # a YAML document that is not a mapping
    path = write(tmp_path, "list.yml", "- 1\n- 2\n")
    with pytest.raises(ConfigError) as exc:
        load_config(path)
    assert_one_line_error(exc, str(path), "mapping")


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as exc:
        load_config(tmp_path / "absent.toml")
    assert_one_line_error(exc, str(tmp_path / "absent.toml"), "does not exist")
    with pytest.raises(ConfigError) as exc:
        load_config(tmp_path)
    assert_one_line_error(exc, str(tmp_path), "directory")


def test_only_the_first_of_several_problems_is_spelled_out() -> None:
    with pytest.raises(ConfigError) as exc:
        config_from_dict({"vehicle": {"M": -1}, "magnet": {"R": "3 m"}}, source="two.toml")
    assert_one_line_error(exc, "two.toml", "1 more problem")


# --------------------------------------------------------------------------- formats and round trips


def test_yaml_loads_the_same_as_toml(tmp_path: Path) -> None:
    raw = tomllib.loads((REPO / "configs" / "paper.toml").read_text(encoding="utf-8"))
    path = write(tmp_path, "paper.yaml", yaml.safe_dump(raw))
    assert load_config(path) == Config()
    custom = {
        "guideway": {"EI": "2e7 kN*m^2", "c_d": 0},
        "magnet": {"R": "7 ohm", "gap": "12 mm"},
        "control": {"Kp": "25 kV/m", "Kd": 30000},
        "sweep": {"v_ratio": [0.5, 1.3], "Kp": {"start": "10 kV/m", "stop": "30 kV/m", "num": 5}},
    }
    toml_text = (
        '[guideway]\nEI = "2e7 kN*m^2"\nc_d = 0\n[magnet]\nR = "7 ohm"\ngap = "12 mm"\n'
        '[control]\nKp = "25 kV/m"\nKd = 30000\n[sweep]\nv_ratio = [0.5, 1.3]\n'
        'Kp = { start = "10 kV/m", stop = "30 kV/m", num = 5 }\n'
    )
    from_toml = load_config(write(tmp_path, "custom.toml", toml_text))
    from_yaml = load_config(write(tmp_path, "custom.yml", yaml.safe_dump(custom)))
    assert from_toml == from_yaml == config_from_dict(custom)
    assert from_yaml.guideway.EI == pytest.approx(2e10, rel=1e-14)
    assert from_yaml != Config()
    # an empty YAML file is the default
    assert load_config(write(tmp_path, "empty.yaml", "")) == Config()


def test_to_toml_round_trips() -> None:
    for cfg in (
        Config(),
        config_from_dict(
            {
                "guideway": {"EI": "3e7 kN*m^2", "c_d": 0},
                "magnet": {"R": 1.0 / 3.0},
                "control": {"Kp": 12345.678901234567},
                "sweep": {
                    "v_ratio": [0.3, 1.3, 2.0],
                    "Kp": "20 kV/m",
                    "Kd": {"start": "1 kV*s/m", "stop": "100 kV*s/m", "num": 7, "spacing": "log"},
                },
                "simulation": {"voltage_limit": "2 kV", "solver": "reference", "gap_offset": "-1 mm"},
            }
        ),
    ):
        text = cfg.to_toml()
        again = config_from_dict(tomllib.loads(text))
        assert again == cfg
        assert again.to_toml() == text  # a fixed point


# --------------------------------------------------------------------------- sweep grids


def grid(key: str, value: object) -> GridAxis:
    return getattr(config_from_dict({"sweep": {key: value}}).sweep, key)


def test_grid_from_start_stop_num() -> None:
    axis = grid("Kp", {"start": "5 kV/m", "stop": "25 kV/m", "num": 5})
    np.testing.assert_allclose(axis.array, [5e3, 10e3, 15e3, 20e3, 25e3], rtol=1e-14)
    assert (axis.start, axis.stop, axis.num) == (5e3, 25e3, 5)
    axis = grid("v_ratio", {"start": 0.5, "stop": 1.5, "num": 11})
    np.testing.assert_allclose(axis.array, 0.5 + 0.1 * np.arange(11), rtol=1e-14)
    axis = grid("Kd", {"start": "1 kV*s/m", "stop": "100 kV*s/m", "num": 3, "spacing": "log"})
    np.testing.assert_allclose(axis.array, [1e3, 1e4, 1e5], rtol=1e-13)
    axis = grid("Kd", {"start": 7.0, "stop": 7.0, "num": 1})
    assert axis.values == (7.0,)
    assert grid("Kp", {"start": 0, "stop": 1, "num": 3.0}).values == (0.0, 0.5, 1.0)  # whole float


def test_grid_from_a_list_and_a_single_value() -> None:
    assert grid("Kp", ["10 kV/m", 15000, "20000 V/m"]).values == (1e4, 1.5e4, 2e4)
    assert grid("v_ratio", [0.5, 1.3]).values == (0.5, 1.3)
    assert grid("Kd", "40 kV*s/m").values == (4e4,)
    assert grid("v_ratio", 1.3).values == (1.3,)
    assert grid("v_ratio", 0).values == (0.0,)


@pytest.mark.parametrize(("section", "key", "unit", "default"), GRID_FIELDS)
def test_every_grid_reads_units(section: str, key: str, unit: str, default: Any) -> None:
    row = {"v_ratio": None, "Kp": "control", "Kd": "control", "k_c": "suspension",
           "c_c": "suspension"}.get(key, SWEEPABLE.get(key))
    scale = 1.0
    if row is not None and not all(parameter(row, key).valid.contains(x) for x in (0.75, 1.5)):
        valid = parameter(row, key).valid
        scale = float(10 ** np.round(np.log10(np.sqrt(valid.low * valid.high))))
    a, b = 0.75 * scale, 1.5 * scale
    text = f"{a!r}" if unit in ("", "1") else f"{a!r} {unit}"
    assert grid(key, text).values == pytest.approx((a,), rel=1e-14)
    assert grid(key, [text, f"{b!r}" if unit in ("", "1") else f"{b!r} {unit}"]).values == pytest.approx((a, b))
    with pytest.raises(ConfigError) as exc:
        grid(key, "2 mol")
    assert_one_line_error(exc, f"[sweep] {key}")


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("Kp", [], ("empty",)),
        ("Kp", {"start": "30 kV/m", "stop": "10 kV/m", "num": 5}, ("reversed",)),
        ("Kp", {"start": 1.0, "stop": 1.0, "num": 5}, ("empty",)),
        ("Kd", {"start": 0, "stop": 1e5, "num": 0}, ("num",)),
        ("Kd", {"start": 0, "stop": 1e5, "num": -3}, ("num",)),
        ("Kd", {"start": 0, "stop": 1e5, "num": 2.5}, ("num", "2.5")),
        ("Kd", {"start": 0, "stop": 1e5, "num": "ten"}, ("num",)),
        ("Kd", {"start": 0, "stop": 1e5, "num": True}, ("num",)),
        ("Kd", {"start": 0, "stop": 1e5}, ("num",)),
        ("Kd", {"start": 0, "stop": 1, "num": 2, "spacing": "cubic"}, ("spacing",)),
        ("Kd", {"start": 0, "stop": 1, "num": 2, "spacing": "log"}, ("log",)),
        ("Kp", [3e4, 1e4], ("increasing",)),
        ("Kp", [1e4, 1e4], ("increasing",)),
        ("Kp", {"start": 1.0, "stop": 2.0, "num": 1}, ("num",)),
        ("v_ratio", -0.1, ("v_ratio", ">= 0")),
        ("v_ratio", [-0.5, 0.5], ("v_ratio", ">= 0")),
        ("v_ratio", {"start": -1.0, "stop": 1.0, "num": 3}, ("v_ratio", ">= 0")),
        ("v_ratio", "1 m/s", ("v_ratio",)),
    ],
)
def test_bad_grids_are_errors(key: str, value: object, words: tuple[str, ...]) -> None:
    with pytest.raises(ConfigError) as exc:
        config_from_dict({"sweep": {key: value}}, source="grid.toml")
    assert_one_line_error(exc, "grid.toml", f"[sweep] {key}", *words)


def test_config_is_frozen() -> None:
    cfg = Config()
    with pytest.raises(ValidationError, match="frozen"):
        cfg.vehicle.M = 1.0  # type: ignore[misc]
    assert cfg.vehicle.M == 7650.0


# --------------------------------------------------------------------------- the parameter table


def test_the_table_and_the_schema_agree() -> None:
    """Every table row is a field of its section with the row's unit, default and description,
    and every unit-carrying scalar field outside the sweep grids is a row."""
    from hlstab.config.parameters import PARAMETERS

    rows = {(p.section, p.name): p for p in PARAMETERS}
    for (section, key), p in rows.items():
        field = type(getattr(Config(), section)).model_fields[key]
        assert field.json_schema_extra == {"unit": p.unit}
        assert field.description == p.description
        assert field.get_default() == p.default
        assert p.default is None or p.valid.contains(p.default), (section, key)
    for section, key, unit, _ in SCALAR_UNIT_FIELDS:
        if section not in ("atlas", "basin"):
            assert (section, key) in rows, (section, key, unit)


def test_user_units_match_their_factors() -> None:
    """The chart units of the table (kV/m, mm, ...) against pint, not against the table."""
    from hlstab.config.parameters import PARAMETERS
    from hlstab.config.units import registry

    ureg = registry()
    for p in PARAMETERS:
        if p.user_unit:
            assert ureg.Quantity(1.0, p.unit).to(p.user_unit).magnitude == pytest.approx(p.user_factor)


def test_generated_lists_are_unchanged() -> None:
    """The sweep axes (their order is the axis order of a file) and `hlstab info`'s list,
    as they were written out before the table."""
    from hlstab.cli.info import PARAMETERS as INFO

    assert list(SWEEPABLE.items()) == [
        ("EI", "guideway"), ("rho", "guideway"), ("k_d", "guideway"), ("c_d", "guideway"),
        ("M", "vehicle"), ("C", "magnet"), ("R", "magnet"), ("gap", "magnet"),
        ("m_g", "guideway"), ("k_g", "guideway"), ("c_g", "guideway")]
    assert INFO == [
        ("guideway", "EI", "N*m^2"), ("guideway", "rho", "kg/m"), ("guideway", "k_d", "N/m^2"),
        ("guideway", "c_d", "N*s/m^2"), ("vehicle", "M", "kg"), ("magnet", "C", "N*m^2/A^2"),
        ("magnet", "R", "ohm"), ("magnet", "gap", "m"), ("magnet", "g", "m/s^2"),
        ("control", "Kp", "V/m"), ("control", "Kd", "V*s/m")]


@pytest.mark.parametrize(("section", "key"), [("guideway", "rho"), ("magnet", "gap"), ("vehicle", "M"),
                                              ("guideway", "c_d"), ("control", "Kp")])
def test_range_ends_are_valid_and_beyond_them_is_an_error(section: str, key: str) -> None:
    from hlstab.config.parameters import parameter

    valid = parameter(section, key).valid
    for inside in (valid.low, valid.high):
        assert getattr(getattr(config_from_dict({section: {key: inside}}), section), key) == inside
    for outside in (valid.low / 2 if valid.low > 0 else valid.low * 2, valid.high * 2):
        with pytest.raises(ConfigError) as exc:
            config_from_dict({section: {key: outside}}, source="r.toml")
        assert (exc.value.source, exc.value.section, exc.value.field) == ("r.toml", section, key)
        assert_one_line_error(exc, f"[{section}] {key}", "between")
