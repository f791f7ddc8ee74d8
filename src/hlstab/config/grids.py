"""Sweep grids: ``{start, stop, num}`` (linear or log spacing), a list, or one value."""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from .units import UnitError, to_si

__all__ = ["MAX_GRID_POINTS", "GridAxis", "convert", "parse_grid"]

#: the most values one grid axis may have (a larger ``num`` is refused before anything is
#: allocated; the sweep's memory estimate bounds the product of the axes)
MAX_GRID_POINTS = 1_000_000


def convert(value: object, unit: str) -> float:
    """``value`` in SI (`to_si`) with a plain ``ValueError``."""
    try:
        return to_si(value, unit)
    except UnitError as exc:
        raise ValueError(str(exc)) from None


class GridAxis(BaseModel):
    """One sweep axis: ``{start, stop, num}`` (linear or log spacing), a list, or one value.

    ``values`` holds the resolved, strictly increasing SI values.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    values: tuple[float, ...]
    start: float | None = None
    stop: float | None = None
    num: int | None = None
    spacing: Literal["linear", "log"] = "linear"

    @property
    def array(self) -> np.ndarray:
        return np.asarray(self.values, dtype=float)

    def table(self) -> Any:
        if self.num is not None:
            out: dict[str, Any] = {"start": self.start, "stop": self.stop, "num": self.num}
            if self.spacing != "linear":
                out["spacing"] = self.spacing
            return out
        return list(self.values) if len(self.values) > 1 else self.values[0]


def _count(num: object) -> int:
    """The ``num`` of a grid mapping: a whole number from 1 to `MAX_GRID_POINTS`."""
    if (isinstance(num, bool) or not isinstance(num, int | float) or not np.isfinite(num)
            or num != int(num)):
        raise ValueError(f"num must be a whole number, got {num!r}")
    count = int(num)
    if count < 1:
        raise ValueError(f"num must be at least 1, got {count}")
    if count > MAX_GRID_POINTS:
        raise ValueError(f"num must be at most {MAX_GRID_POINTS:,} per axis, got {count:,} "
                         "(split the sweep into several runs)")
    return count


def _check_keys(value: dict[str, Any]) -> None:
    unknown = set(value) - {"start", "stop", "num", "spacing"}
    if unknown:
        names = ", ".join(sorted(repr(k) for k in unknown))
        raise ValueError(f"unknown key {names}; valid keys: start, stop, num, spacing")
    missing = [k for k in ("start", "stop", "num") if k not in value]
    if missing:
        raise ValueError(f"a grid needs start, stop and num; missing {', '.join(missing)}")


def _spaced(value: dict[str, Any], unit: str) -> GridAxis:
    """A grid ``{start, stop, num[, spacing]}``."""
    _check_keys(value)
    start = convert(value["start"], unit)
    stop = convert(value["stop"], unit)
    num = _count(value["num"])
    spacing = value.get("spacing", "linear")
    if spacing not in ("linear", "log"):
        raise ValueError(f"spacing must be 'linear' or 'log', got {spacing!r}")
    if num > 1 and not stop > start:
        what = "empty" if stop == start else "reversed"
        raise ValueError(f"{what} grid: stop ({stop:g} {unit}) must exceed start ({start:g})")
    if num == 1 and stop != start:
        raise ValueError("num = 1 needs start == stop (or give a single value)")
    if not np.isfinite(stop - start):
        raise ValueError(f"the grid spans more than the float range ({start:g} to {stop:g})")
    if spacing == "log" and start <= 0:
        raise ValueError("a log-spaced grid needs start > 0")
    vals = np.geomspace(start, stop, num) if spacing == "log" else np.linspace(start, stop, num)
    return GridAxis(values=tuple(float(x) for x in vals), start=start, stop=stop, num=num,
                    spacing=spacing)


def _listed(value: list[Any] | tuple[Any, ...], unit: str) -> GridAxis:
    """A grid given as its values."""
    if len(value) == 0:
        raise ValueError("empty grid: the list has no values")
    if len(value) > MAX_GRID_POINTS:
        raise ValueError(f"a grid has at most {MAX_GRID_POINTS:,} values, got {len(value):,}")
    listed = [convert(x, unit) for x in value]
    if any(b <= a for a, b in zip(listed, listed[1:], strict=False)):
        raise ValueError("grid values must be strictly increasing")
    return GridAxis(values=tuple(listed))


def parse_grid(value: object, unit: str) -> GridAxis:
    """Read a grid given as a mapping, a list or a scalar, converting to SI."""
    if isinstance(value, GridAxis):
        return value
    if isinstance(value, dict):
        return _spaced(value, unit)
    if isinstance(value, list | tuple):
        return _listed(value, unit)
    return GridAxis(values=(convert(value, unit),))
