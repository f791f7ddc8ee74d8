"""Issue 11, item 7: random configs, including extreme and malformed values (numbers, unit
strings, wrong types, unknown keys), never end in a traceback or a hang: every command
either succeeds or exits 2 with one line, within a time limit.

The examples are drawn deterministically (``derandomize``), so CI sees the same few dozen
configs on every run; a failure prints the config that caused it.
"""

from __future__ import annotations

import contextlib
import math
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from clihelp import cli_invoke
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from hlstab.config.parameters import PARAMETERS, Parameter

TINY_SWEEP = {"v_ratio": [1.3], "Kp": {"start": 0, "stop": 6e4, "num": 3},
              "Kd": {"start": 0, "stop": 1e5, "num": 3}}
SHORT_RUN = {"duration": "0.02 s", "output_step": "1 ms"}
#: the quantities drawn: every physical parameter, and the simulation's initial offsets
DRAWN = [p for p in PARAMETERS
         if p.section != "simulation" or p.name in ("gap_offset", "velocity_offset", "current_offset")]
COMMAND_SECONDS = 90.0  # per command: far above what any accepted tiny run takes


def _typical(p: Parameter) -> float:
    if p.default:
        return p.default
    return math.sqrt(p.valid.low * p.valid.high) if p.valid.low > 0 else 1.0


def value_for(p: Parameter) -> st.SearchStrategy[Any]:
    """Plausible, extreme and malformed values of one parameter."""
    typical = _typical(p)
    plausible = st.integers(-2, 2).map(lambda e: typical * 10.0**e)  # around the default
    in_unit = st.integers(-2, 2).map(lambda e: f"{typical * 10.0**e!r} {p.unit}")
    return st.one_of(
        plausible, in_unit, plausible, in_unit, plausible,  # mostly valid: the commands run
        st.integers(-8, 8).map(lambda e: typical * 10.0**e),  # at and beyond the valid range
        st.sampled_from([0.0, -1.0, 1e-300, -1e-300, 1e300, -1e300, math.nan, math.inf, -math.inf,
                         10**400, True]),
        st.floats(allow_nan=True, allow_infinity=True),
        st.builds(lambda x, u: f"{x!r} {u}", st.floats(-1e6, 1e6, allow_nan=False),
                  st.sampled_from([p.unit, p.shown_unit, "mol", "kg", "ohm", "m^2", "kN*m^-2"])),
        st.sampled_from(["10**400 ohm", "9**9**9 ohm", "", "abc", f"1 {p.unit}^99", "((", "nan",
                         f"1e400 {p.unit}", f"2*10**3 {p.unit}", f"10^-300 {p.unit}"]),
        st.lists(st.integers(-5, 5), max_size=2),
        st.dictionaries(st.sampled_from(["value", "start", "num"]), st.integers(0, 3), max_size=2),
    )


@st.composite
def configs(draw: st.DrawFn) -> dict[str, Any]:
    """A config with a tiny sweep and a short run, and up to three drawn values (maybe an
    unknown key, maybe a beam swept with zero damping)."""
    data: dict[str, Any] = {"sweep": dict(TINY_SWEEP), "simulation": dict(SHORT_RUN)}
    for p in draw(st.lists(st.sampled_from(DRAWN), max_size=3, unique_by=lambda p: (p.section, p.name))):
        data.setdefault(p.section, {})[p.name] = draw(value_for(p))
    if draw(st.booleans()):
        data["sweep"]["guideway_model"] = draw(st.sampled_from([["beam", "lumped"], ["rigid"],
                                                                ["lumped", "rigid", "beam"]]))
    if draw(st.integers(0, 7)) == 0:
        data.setdefault(draw(st.sampled_from(["vehicle", "magnet", "numerics", "nonsense"])), {})[
            draw(st.sampled_from(["mass", "Rr", "gap ", "x"]))] = 1.0
    return data


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    def expire(signum: int, frame: object) -> None:
        raise TimeoutError(f"command took more than {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def check(command: str, *args: str | Path) -> int:
    """Run ``hlstab COMMAND ARGS``; it succeeds, or exits 2 with one ``hlstab: error:`` line."""
    start = time.perf_counter()
    with time_limit(COMMAND_SECONDS):
        code, out, err = cli_invoke(command, *args)  # any exception propagates: a test failure
    assert code in (0, 2), (command, code, out, err)
    if code == 2:
        assert out == "" and err.startswith("hlstab: error: ") and err.count("\n") == 1, (command, err)
    else:
        assert "Traceback" not in err, err
    assert time.perf_counter() - start < COMMAND_SECONDS
    return code


def write_config(path: Path, data: dict[str, Any]) -> Path:
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=configs())
def test_info_on_random_configs(data: dict[str, Any], tmp_path: Path) -> None:
    path = write_config(tmp_path / "random.yaml", data)
    if check("info", path, "--json") == 0:
        check("info", path, "--v-ratio", "1.3")


@pytest.mark.slow
@settings(max_examples=30, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=configs())
def test_every_command_on_random_configs(data: dict[str, Any], tmp_path: Path) -> None:
    path = write_config(tmp_path / "random.yaml", data)
    for name in ("s.h5", "r.h5"):
        (tmp_path / name).unlink(missing_ok=True)
    code = check("info", path, "--json")
    event(f"info exit {code}")
    if code == 2:
        return  # refused at load: the other commands read the same config
    event(f"sweep exit {check('sweep', path, '-o', tmp_path / 's.h5', '--verdicts-only', '-q', '-j', '1')}")
    event(f"simulate exit {check('simulate', path, '-o', tmp_path / 'r.h5')}")
