"""The options of a chart (``speeds``, ``layout``, ``field``, ``axes``, ``at``): parsing
and checking against a sweep.  Problems raise `OptionError`, a ``ValueError``
whose message names the parameter (the command line shows it as its flag)."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import UserError
from .data import SweepData
from .style import dim_axis

__all__ = ["FIELDS", "LAYOUTS", "OptionError", "opt", "parse_at", "parse_axes", "resolve_at",
           "select_speeds"]

Float = NDArray[np.float64]

LAYOUTS = ("panels", "overlay")
FIELDS = ("verdict", "abscissa")
_MARK = "\x00"
#: how ``axes`` / ``at`` may also spell the gains (the config's names)
_AXIS_ALIASES = {"Kp": "kp", "Kd": "kd"}


def opt(name: str) -> str:
    """A reference to the option ``name`` inside an `OptionError` message."""
    return f"{_MARK}{name}{_MARK}"


class OptionError(UserError, ValueError):
    """A chart option is wrong.  ``str(error)`` names the option as the Python parameter
    (``speeds: ...``); `cli_message` as the command-line flag (``--speeds: ...``)."""

    def __init__(self, template: str) -> None:
        self.template = template
        super().__init__(self.render(lambda name: name))

    def render(self, spell: Any) -> str:
        return re.sub(f"{_MARK}(\\w+){_MARK}", lambda m: spell(m.group(1)), self.template)

    def cli_message(self) -> str:
        """The message with each option spelled as its flag (``--speeds``)."""
        return self.render(lambda name: "--" + name.replace("_", "-"))


def select_speeds(requested: Sequence[float | str] | None, grid: Float) -> list[int]:
    """Indices into ``grid`` (the file's ``v/c_cr`` values) for the requested speeds.

    Each item is a number, a comma-separated list (``"0.5,1.3"``) or an
    inclusive range ``"a:b"``; a number selects the nearest grid speed and is an
    error if it is far (more than a quarter of the grid spacing) from every
    grid speed.  ``None`` selects every speed.  The result is sorted.
    """
    grid = np.asarray(grid, dtype=float)
    if requested is None or len(requested) == 0:
        return list(range(grid.size))
    steps = np.diff(grid)
    tol = 0.25 * float(steps.min()) if grid.size > 1 else 0.01
    tol = max(tol, 1e-9)
    have = ", ".join(f"{x:g}" for x in grid) if grid.size <= 12 else (
        f"{grid.size} speeds from {grid[0]:g} to {grid[-1]:g}"
    )
    chosen: set[int] = set()

    def number(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise OptionError(f"{opt('speeds')}: {text!r} is not a number (v/c_cr)") from None
        if not math.isfinite(value):
            raise OptionError(f"{opt('speeds')}: {text!r} is not a finite number")
        return value

    items: list[str] = []
    for item in requested:
        items.extend(p.strip() for p in str(item).split(",") if p.strip())
    if not items:
        raise OptionError(f"{opt('speeds')}: no speed given")
    for item in items:
        if ":" in item:
            lo_text, _, hi_text = item.partition(":")
            lo, hi = number(lo_text), number(hi_text)
            if hi < lo:
                raise OptionError(
                    f"{opt('speeds')}: empty range {item!r} (the upper end is below the lower)"
                )
            hits = np.flatnonzero((grid >= lo - tol) & (grid <= hi + tol))
            if hits.size == 0:
                raise OptionError(f"{opt('speeds')}: no speed of the file in {item} (the file has {have})")
            chosen.update(int(i) for i in hits)
        else:
            value = number(item)
            i = int(np.argmin(np.abs(grid - value)))
            if abs(grid[i] - value) > tol:
                raise OptionError(
                    f"{opt('speeds')}: v/c_cr = {value:g} is not a speed of the file (the file has {have})"
                )
            chosen.add(i)
    return sorted(chosen)

_AXIS_ALIASES = {"Kp": "kp", "Kd": "kd"}
_CATEGORY_LABELS = {"guideway_model": "guideway model"}
#: a chart axis with at most this many grid values has its ticks at the values
MAX_LABELLED_VALUES = 8


def parse_at(at: Mapping[str, float | str] | Sequence[str] | str | None) -> dict[str, float | str]:
    """``--at`` values as ``{name: value}``: from a mapping, or from ``"name=value"`` items."""
    if at is None:
        return {}
    if isinstance(at, Mapping):
        return {_AXIS_ALIASES.get(str(k), str(k)): v for k, v in at.items()}
    items = [at] if isinstance(at, str) else list(at)
    out: dict[str, float | str] = {}
    for item in items:
        name, sep, value = str(item).partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise OptionError(f"{opt('at')}: {item!r} is not NAME=VALUE (e.g. {opt('at')} kp=20e3)")
        name = _AXIS_ALIASES.get(name, name)
        if name in out:
            raise OptionError(f"{opt('at')}: {name} is fixed twice")
        out[name] = value
    return out


def parse_axes(axes: str | Sequence[str], data: SweepData) -> tuple[str, str]:
    """``(x, y)`` dimension names of ``--axes X,Y``, checked against the file."""
    parts = [p.strip() for p in axes.split(",")] if isinstance(axes, str) else [
        str(p).strip() for p in axes]
    if len(parts) != 2 or not all(parts):
        raise OptionError(f"{opt('axes')}: give two axes of the file as X,Y (e.g. v_ratio,kd), got "
                        f"{','.join(parts)!r}")
    x, y = (_AXIS_ALIASES.get(p, p) for p in parts)
    for name in (x, y):
        if name not in data.dims:
            raise OptionError(f"{opt('axes')}: {name!r} is not an axis of {data.source}; its axes are "
                            f"{', '.join(data.dims)}")
    if x == y:
        raise OptionError(f"{opt('axes')}: give two different axes, got {x} twice")
    for name in (x, y):
        if data.coord(name).size < 2:
            raise OptionError(f"{opt('axes')}: {name} has one value in {data.source} "
                            f"({value_text(data, name, data.coord(name)[0])}); chart an axis "
                            "with several values")
    return x, y


def value_text(data: SweepData, name: str, value: Any) -> str:
    """``value`` of dimension ``name`` as shown in titles (display units)."""
    if isinstance(value, str):
        return f"{value} guideway" if name == "guideway_model" else f"{name} = {value}"
    return dim_axis(data, name).text(float(value))


def grid_text(data: SweepData, name: str) -> str:
    values = data.coord(name)
    if values.dtype == object:
        return ", ".join(str(v) for v in values)
    unit = data.units_of(name)
    unit = "" if unit in ("1", "") else f" {unit}"
    if values.size <= 6:
        return ", ".join(f"{v:.6g}" for v in values) + unit
    return f"{values.size} values from {values[0]:.6g} to {values[-1]:.6g}{unit}"


def nearest_index(data: SweepData, name: str, value: float | str) -> int:
    """Index of the grid value of ``name`` nearest to ``value`` (SI, as in the file, or a
    quantity with units such as ``"20 kV/m"``; a model name for a text axis)."""
    values = data.coord(name)
    if values.dtype == object:
        text = str(value).strip()
        hits = [k for k, v in enumerate(values) if str(v) == text]
        if not hits:
            raise OptionError(f"{opt('at')}: {name}={text!r} is not in {data.source} "
                            f"(it has {grid_text(data, name)})")
        return hits[0]
    unit = data.units_of(name)
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            from ..config.units import UnitError, to_si

            try:
                number = to_si(value, unit if unit not in ("", "1") else "dimensionless")
            except UnitError as exc:
                raise OptionError(f"{opt('at')}: {name}: {exc}") from None
    else:
        number = float(value)
    if not math.isfinite(number):
        raise OptionError(f"{opt('at')}: {name}={value!r} is not a finite number")
    v = np.asarray(values, dtype=float)
    k = int(np.argmin(np.abs(v - number)))
    if v.size == 1:
        ok = abs(number - v[0]) <= 1e-6 * max(abs(v[0]), abs(number)) + 1e-12
    else:
        lo = v[0] - 0.5 * abs(v[1] - v[0])
        hi = v[-1] + 0.5 * abs(v[-1] - v[-2])
        ok = min(lo, hi) <= number <= max(lo, hi)
    if not ok:
        raise OptionError(f"{opt('at')}: {name}={value} is outside the file's grid "
                        f"({grid_text(data, name)}; values in SI, as in the file)")
    return k


def resolve_at(data: SweepData, at: Mapping[str, float | str],
               chart: Sequence[str] = ()) -> dict[str, int]:
    """``{dimension: grid index}`` of the ``--at`` values (not the chart's own axes)."""
    out: dict[str, int] = {}
    for name, value in at.items():
        if name not in data.dims:
            raise OptionError(f"{opt('at')}: {name!r} is not an axis of {data.source}; its axes are "
                            f"{', '.join(data.dims)}")
        if name in chart:
            raise OptionError(f"{opt('at')}: {name} is an axis of the chart; fix only the other axes")
        out[name] = nearest_index(data, name, value)
    return out


def check_options(kind: str, options: Mapping[str, Any]) -> None:
    """Check the ``layout`` and ``field`` choices of ``options`` (``{name: value}``), and
    that a ``kind = "simulation"`` result gets no option at all."""
    layout, field = options.get("layout"), options.get("field")
    if layout is not None and layout not in LAYOUTS:
        raise OptionError(f"{opt('layout')}: {layout!r} is not one of {', '.join(LAYOUTS)}")
    if field is not None and field not in FIELDS:
        raise OptionError(f"{opt('field')}: {field!r} is not one of {', '.join(FIELDS)}")
    if kind == "simulation":
        for name, value in options.items():
            if value:
                what = "sweeps" if name in ("axes", "at") else "gain-plane sweeps"
                name = opt(name)
                raise OptionError(f"{name} applies to {what}, not to a simulation file")


def parse_speed_list(speeds: Sequence[float | str] | float | str | None) -> list[float | str] | None:
    if speeds is None:
        return None
    if isinstance(speeds, str | int | float):
        return [speeds]
    return list(speeds)


def multi_valued(data: SweepData, names: Sequence[str]) -> list[str]:
    return [a for a in names if data.coord(a).size > 1]

