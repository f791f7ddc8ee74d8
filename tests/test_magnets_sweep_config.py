"""[vehicle] magnets, body, J (docs/model.md section 14): the config, its refusals (one line,
exit 2, nothing written), the model built from it, and one magnet unchanged."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from clihelp import assert_user_error, cli_invoke, cli_process

from hlstab.config.parameters import MAX_MAGNETS
from hlstab.config.schema import Config, config_from_dict, load_config
from hlstab.errors import ConfigError
from hlstab.model.bridge import build_model, check_layout, magnet_array
from hlstab.model.magnets import Layout, MagnetArray

REPO = Path(__file__).resolve().parents[1]
M, G = 7650.0, 9.81


def vehicle(**keys: object) -> dict[str, object]:
    return {"vehicle": keys}


# --------------------------------------------------------------------------- the config


def test_the_default_is_one_magnet_and_reads_as_before() -> None:
    cfg = Config()
    assert cfg.vehicle.magnets == (0.0,) and cfg.vehicle.body == "modules" and cfg.vehicle.J is None
    # the resolved config of one magnet has no layout keys (the files of one magnet unchanged)
    assert "magnets" not in cfg.to_toml() and "body" not in cfg.to_toml()
    model = build_model(cfg, several_magnets=True)
    assert model.n_magnets == 1
    assert model.steady_state().force == pytest.approx(M * G, rel=1e-15)


def test_the_init_template_spells_out_the_layout_and_is_the_default() -> None:
    raw = tomllib.loads((REPO / "src" / "hlstab" / "config" / "paper.toml").read_text())
    assert raw["vehicle"]["magnets"] == ["0 m"] and raw["vehicle"]["body"] == "modules"
    assert load_config(REPO / "configs" / "paper.toml") == Config()


def test_units_lists_and_round_trip() -> None:
    cfg = config_from_dict(vehicle(magnets=["-600 cm", "6 m"], body="rigid", J="91.8e3 kg*m^2"))
    assert cfg.vehicle.magnets == (-6.0, 6.0) and cfg.vehicle.J == pytest.approx(91800.0, rel=1e-15)
    again = config_from_dict(tomllib.loads(cfg.to_toml()))
    assert again == cfg and again.to_toml() == cfg.to_toml()
    with pytest.raises(ConfigError, match=r"\[vehicle\] J: .*mol"):
        config_from_dict(vehicle(magnets=[-1.0, 1.0], body="rigid", J="1 mol"))
    with pytest.raises(ConfigError, match=r"\[vehicle\] magnets: .*mol"):
        config_from_dict(vehicle(magnets=["1 mol"]))
    # two modules at one point are allowed (docs/model.md section 14's coincident check)
    assert config_from_dict(vehicle(magnets=["3 m", "3 m"])).vehicle.n_magnets == 2


@pytest.mark.parametrize(("keys", "field", "words"), [
    ({"magnets": ["6 m", "6 m"], "body": "rigid", "J": 1e5}, "magnets", "one position (6 m)"),
    ({"magnets": ["6 m"], "body": "rigid", "J": 1e5}, "magnets", "at least two magnets"),
    ({"magnets": ["-6 m", "6 m"], "body": "rigid"}, "J", "needs its pitch inertia"),
    ({"magnets": ["-6 m", "6 m"], "body": "rigid", "J": "-1 kg*m^2"}, "J", "must be > 0"),
    ({"magnets": ["-6 m", "6 m"], "body": "rigid", "J": 0}, "J", "must be > 0"),
    ({"magnets": ["-6 m", "6 m"], "J": 1e5}, "J", "only a rigid body"),
    ({"magnets": [f"{i} m" for i in range(MAX_MAGNETS + 1)]}, "magnets", f"at most {MAX_MAGNETS}"),
    ({"magnets": []}, "magnets", "give a list"),
    ({"magnets": ["3 kg"]}, "magnets", "expected a quantity in m"),
    ({"body": "stiff"}, "body", "'modules' or 'rigid'"),
])
def test_bad_layouts_are_refused_in_one_line_naming_the_field(
    keys: dict[str, object], field: str, words: str,
) -> None:
    with pytest.raises(ConfigError) as exc:
        config_from_dict(vehicle(**keys), source="two.toml")
    assert isinstance(exc.value, ValueError)
    assert (exc.value.section, exc.value.field) == ("vehicle", field)
    message = str(exc.value)
    assert "\n" not in message and message.startswith(f"two.toml: [vehicle] {field}: ")
    assert words in message, message


def test_several_magnets_need_the_magnet_interface() -> None:
    with pytest.raises(ConfigError, match=r"\[vehicle\] magnets: 2 magnets need \[suspension\]"):
        config_from_dict({"vehicle": {"magnets": ["-1 m", "1 m"]}, "suspension": {"kind": "spring"}})


# --------------------------------------------------------------------------- the model


def test_the_model_carries_the_layout_and_builds_the_array() -> None:
    cfg = config_from_dict(vehicle(magnets=["-2 m", "10 m"], body="rigid", J="1e5 kg*m^2"))
    model = build_model(cfg, several_magnets=True)
    assert model.n_magnets == 2 and model.layout == Layout((-2.0, 10.0), "rigid", 1e5)
    array = model.magnet_array()
    assert isinstance(array, MagnetArray) and array.positions == (-2.0, 10.0)
    assert (array.body, array.J, array.M) == ("rigid", 1e5, M)
    # statics alone fix two forces: F1 + F2 = M g, -2 F1 + 10 F2 = 0
    ss = model.array_steady_state(1.3)
    np.testing.assert_allclose(ss.forces, [M * G * 10 / 12, M * G * 2 / 12], rtol=1e-12)
    # the old names of hlstab.linear.magnets are the model layer's
    from hlstab.linear import magnets as lin

    assert lin.Layout is Layout and lin.magnet_array is magnet_array
    # single-magnet accessors refuse instead of answering for one magnet
    with pytest.raises(ConfigError, match=r"\[vehicle\] magnets: .* handles one magnet"):
        model.characteristic(0.5)
    with pytest.raises(ConfigError, match=r"\[vehicle\] magnets"):
        model.steady_state(0.5)
    modules = build_model(config_from_dict(vehicle(magnets=["-6 m", "6 m"])), several_magnets=True)
    np.testing.assert_allclose(modules.array_steady_state(0.5).forces, M * G / 2, rtol=1e-15)


def test_a_pushing_or_indeterminate_layout_is_refused_where_the_model_is_built() -> None:
    push = config_from_dict(vehicle(magnets=["1 m", "5 m"], body="rigid", J=1e5))
    with pytest.raises(ConfigError) as exc:
        build_model(push, several_magnets=True)
    assert (exc.value.section, exc.value.field) == ("vehicle", "magnets")
    assert "5 m would have to push" in str(exc.value)
    # three magnets of a rigid body on a rigid guideway: the forces are not determined
    indet = config_from_dict({"vehicle": {"magnets": ["-1 m", "0 m", "5 m"], "body": "rigid", "J": 1e5},
                              "guideway": {"model": "rigid"}})
    with pytest.raises(ConfigError, match=r"\[vehicle\] body: .*statically indeterminate"):
        check_layout(indet)


# --------------------------------------------------------------------------- the command line


@pytest.mark.parametrize(("text", "words"), [
    ('[vehicle]\nmagnets = ["1 m", "5 m"]\nbody = "rigid"\nJ = "1e5 kg*m^2"\n',
     "[vehicle] magnets: the magnet at 5 m would have to push"),
    ('[vehicle]\nmagnets = ["6 m", "6 m"]\nbody = "rigid"\nJ = "1e5 kg*m^2"\n',
     "[vehicle] magnets: two magnets of a rigid body at one position"),
    ('[vehicle]\nmagnets = ["6 m"]\nbody = "rigid"\nJ = "1e5 kg*m^2"\n', "[vehicle] magnets: a rigid body"),
    ('[vehicle]\nmagnets = ["-6 m", "6 m"]\nbody = "rigid"\nJ = "0 kg*m^2"\n', "[vehicle] J: must be > 0"),
    ('[vehicle]\nmagnets = ["-6 m", "6 m"]\nbody = "rigid"\n', "[vehicle] J: a rigid body"),
    ('[vehicle]\nmagnets = ["-6 m", "6 m"]\nJ = "1e5 kg*m^2"\n', "[vehicle] J: only a rigid body"),
])
def test_the_cli_refuses_in_one_line_and_writes_nothing(tmp_path: Path, text: str, words: str) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    out = tmp_path / "out.h5"
    for command, args in (("sweep", (cfg, "-o", out)), ("info", (cfg,))):
        assert_user_error(*cli_invoke(command, *args), f"{cfg}: {words}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_the_real_process_exits_2_without_a_traceback(tmp_path: Path) -> None:
    cfg = tmp_path / "push.toml"
    cfg.write_text('[vehicle]\nmagnets = ["1 m", "5 m"]\nbody = "rigid"\nJ = "1e5 kg*m^2"\n')
    proc = cli_process("sweep", cfg, "-o", tmp_path / "out.h5")
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith(f"hlstab: error: {cfg}: [vehicle] magnets: ")
    assert not (tmp_path / "out.h5").exists()


# --------------------------------------------------------------------------- hlstab info


def test_info_prints_the_per_magnet_steady_state(tmp_path: Path) -> None:
    import json

    cfg = tmp_path / "rigid.toml"
    cfg.write_text('[vehicle]\nmagnets = ["-2 m", "10 m"]\nbody = "rigid"\nJ = "1e5 kg*m^2"\n')
    array = build_model(load_config(cfg), several_magnets=True).magnet_array()
    ss = array.steady_state(1.3 * build_model(load_config(cfg), several_magnets=True).critical_speed)
    code, out, err = cli_invoke("info", cfg, "--v-ratio", "1.3", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert (data["n_magnets"], data["body"], data["J"]) == (2, "rigid", 1e5)
    for n, m in enumerate(data["magnets"]):
        assert m["position"] == array.positions[n]
        assert (m["force"], m["current"], m["b"], m["Kp_min"], m["w"]) == (
            ss.forces[n], ss.currents[n], ss.b[n], ss.Kp_min[n], ss.w[n])
    assert (data["heave"], data["pitch"]) == (ss.z, ss.theta)
    code, text, err = cli_invoke("info", cfg, "--v-ratio", "1.3")
    assert code == 0, err
    assert "Magnets: 2 on a rigid body (heave and pitch, J = 100000 kg m^2), at -2 m, 10 m" in text
    for n in range(2):
        assert f"{ss.forces[n]:>11.6g} {ss.currents[n]:>11.6g}" in text
        assert f"{ss.Kp_min[n] / 1e3:>14.6g}" in text
    assert "pitch theta" in text
    # a layout pushing at this speed only: one line naming the file
    four = tmp_path / "four.toml"
    four.write_text('[vehicle]\nmagnets = ["-9 m", "-3 m", "3 m", "9 m"]\nbody = "rigid"\n'
                    'J = "2e5 kg*m^2"\n')
    assert cli_invoke("info", four)[0] == 0
    assert_user_error(*cli_invoke("info", four, "--v-ratio", "1.3"),
                      f"{four}: [vehicle] magnets: the magnet at -3 m would have to push",
                      "(at v = 1.3 c_cr)")


def test_commands_of_one_magnet_refuse_several_instead_of_computing_one(tmp_path: Path) -> None:
    cfg = config_from_dict(vehicle(magnets=["-6 m", "6 m"]))
    with pytest.raises(ConfigError, match=r"\[vehicle\] magnets: this computation handles one magnet"):
        build_model(cfg)
    path = tmp_path / "two.toml"
    path.write_text('[vehicle]\nmagnets = ["-6 m", "6 m"]\n')
    for command in ("cycles", "basin"):
        out = tmp_path / f"{command}.h5"
        assert_user_error(*cli_invoke(command, path, "-o", out), "[vehicle] magnets: ",
                          "handles one magnet")
        assert not out.exists()
