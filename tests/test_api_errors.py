"""Hostile calls of the Python API: each raises `hlstab.api.ParameterError` (a ``ValueError``),
in one line that names the parameter, before any work starts (no pydantic multi-line text,
no pathlib TypeError, no CLI flag names)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

import hlstab
from hlstab.api import ParameterError

SMALL = {"v_ratio": [1.3], "Kp": [2e4], "Kd": [4e4]}

#: (label, call, words the message must contain)
HOSTILE: list[tuple[str, Callable[[], Any], tuple[str, ...]]] = [
    ("jobs text", lambda: hlstab.stability_map(jobs="x", **SMALL), ("jobs",)),
    ("jobs zero", lambda: hlstab.stability_map(jobs=0, **SMALL), ("jobs",)),
    ("jobs bool", lambda: hlstab.stability_map(jobs=True, **SMALL), ("jobs",)),
    ("unknown keyword", lambda: hlstab.stability_map(foo=1, **SMALL), ("foo",)),
    ("wrong dimension", lambda: hlstab.stability_map(v_ratio=[1.3], Kp=[2e4], Kd="20 kg"),
     ("Kd", "V*s/m")),
    ("verdicts_only text", lambda: hlstab.stability_map(verdicts_only="no", **SMALL),
     ("verdicts_only",)),
    ("verdicts_only number", lambda: hlstab.stability_map(verdicts_only=0, **SMALL),
     ("verdicts_only",)),
    ("speed out of range", lambda: hlstab.stability_map(v_ratio=[1e300], Kp=[2e4], Kd=[4e4]),
     ("v_ratio",)),
    ("grid nonsense", lambda: hlstab.stability_map(v_ratio=[1.3], Kp={"start": "a"}, Kd=[4e4]),
     ("Kp",)),
    ("simulate unknown keyword", lambda: hlstab.simulate(foo=1), ("foo",)),
    ("simulate wrong dimension", lambda: hlstab.simulate(Kd="20 kg"), ("Kd",)),
    ("simulate solver", lambda: hlstab.simulate(solver="x"), ("solver",)),
    ("simulate jobs", lambda: hlstab.simulate(jobs=2), ("jobs",)),
    ("eigenvalues wrong dimension", lambda: hlstab.eigenvalues(v_ratio=1.3, Kp=2e4, Kd="20 kg"),
     ("Kd",)),
    ("eigenvalues grid", lambda: hlstab.eigenvalues(v_ratio=1.3, Kp=[1, 2], Kd=4e4), ("Kp",)),
    ("eigenvalues unknown keyword", lambda: hlstab.eigenvalues(v_ratio=1.3, Kp=2e4, Kd=4e4,
                                                               foo=1), ("foo",)),
    ("hopf wrong dimension", lambda: hlstab.hopf_points(v_ratio=1.3, Kp="20 kg"), ("Kp",)),
    ("hopf unknown keyword", lambda: hlstab.hopf_points(v_ratio=1.3, Kp=2e4, foo=1), ("foo",)),
    ("hopf speed text", lambda: hlstab.hopf_points(v_ratio="x", Kp=2e4), ("v_ratio",)),
    ("hopf speed huge", lambda: hlstab.hopf_points(v_ratio=1e300, Kp=2e4), ("v_ratio", "<=")),
    ("hopf speed negative", lambda: hlstab.hopf_points(v_ratio=-1, Kp=2e4), ("v_ratio", ">=")),
    ("hopf gain huge", lambda: hlstab.hopf_points(v_ratio=1.3, Kp=1e300), ("Kp",)),
    ("hopf gain NaN", lambda: hlstab.hopf_points(v_ratio=1.3, Kp=float("nan")), ("Kp",)),
    ("hopf both gains on a line", lambda: hlstab.hopf_points(v_ratio=1.3, Kp=2e4, Kd=4e4),
     ("Kp", "Kd")),
    ("hopf no gain", lambda: hlstab.hopf_points(v_ratio=1.3), ("Kp", "Kd")),
    ("hopf v_range one speed", lambda: hlstab.hopf_points(Kp=2e4, Kd=4e4, v_range=(1, 1)),
     ("v_ratio",)),
    ("hopf v_range text", lambda: hlstab.hopf_points(Kp=2e4, Kd=4e4, v_range="ab"),
     ("v_range",)),
    ("hopf v_range huge", lambda: hlstab.hopf_points(Kp=2e4, Kd=4e4, v_range=(1, 1e300)),
     ("v_range",)),
    ("hopf v_range on a line", lambda: hlstab.hopf_points(v_ratio=1.3, Kp=2e4, v_range=(1, 2)),
     ("v_range",)),
    ("open_result number", lambda: hlstab.open_result(12), ("path",)),
    ("open_result None", lambda: hlstab.open_result(None), ("path",)),  # type: ignore[arg-type]
    ("load_config bad value", lambda: hlstab.load_config({"magnet": {"R": "x ohm"}}), ("R",)),
    ("load_config two bad values", lambda: hlstab.load_config({"magnet": {"R": "x", "C": "y"}}),
     ("[magnet]", "1 more problem")),
    ("load_config number", lambda: hlstab.load_config(12), ("config",)),  # type: ignore[arg-type]
    ("stability_map config number", lambda: hlstab.stability_map(12), ("config",)),  # type: ignore[arg-type]
    ("load_config section not a table", lambda: hlstab.load_config({"magnet": 5}), ("[magnet]",)),
    ("hopf bad physics", lambda: hlstab.hopf_points(v_ratio=1.3, Kp=2e4, R=-1), ("R",)),
]


@pytest.mark.parametrize("case", HOSTILE, ids=[label for label, _, _ in HOSTILE])
def test_hostile_call_raises_one_line_parameter_error(
    case: tuple[str, Callable[[], Any], tuple[str, ...]],
) -> None:
    _label, call, words = case
    with pytest.raises(ParameterError) as info:
        call()
    text = str(info.value)
    assert isinstance(info.value, ValueError)
    assert "\n" not in text, text
    assert "--" not in text, text  # parameters, not command-line flags
    for word in words:
        assert word in text, (word, text)


def test_check_sweep_runs_once_per_call(monkeypatch: pytest.MonkeyPatch) -> None:
    from hlstab.config.schema import Config

    calls = []
    original = Config.check_sweep

    def counted(self: Config) -> None:
        calls.append(1)
        original(self)

    monkeypatch.setattr(Config, "check_sweep", counted)
    hlstab.stability_map(**SMALL, verdicts_only=True)
    assert len(calls) == 1
