"""The one result protocol: every kind of hlstab result (sweep, simulation, Hopf, atlas,
and the kinds to come) is a class with the same five methods, registered here by its file
``kind``.

``from_hdf5(path)`` reads (and validates) the file ``hlstab <command>`` writes,
``to_hdf5(path)`` writes it (through `hlstab.results.files`: lock, temporary file and
rename, output-is-not-an-input refusal), ``to_xarray()`` gives the data with coordinates and
units, ``plot(**options)`` returns a matplotlib ``Figure`` drawn by `hlstab.plot` (no
pyplot), ``summary()`` the line the command prints. ``repr()`` is short.

A new kind is a class in ``results/<kind>.py`` on this protocol plus one line in
`RESULT_KINDS`; `hlstab.open_result` and `hlstab plot` then read it.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, runtime_checkable

if TYPE_CHECKING:  # pragma: no cover - typing only
    from matplotlib.figure import Figure

__all__ = ["RESULT_KINDS", "Result", "result_class"]

#: file ``kind`` -> ``"module:Class"`` of its result class (imported on first use)
RESULT_KINDS: dict[str, str] = {
    "sweep": "hlstab.results.sweep:SweepResult",
    "simulation": "hlstab.results.simulation:SimulationResult",
    "atlas": "hlstab.results.atlas:AtlasResult",
    "cycles": "hlstab.results.cycles:CyclesResult",
    "hopf": "hlstab.results.hopf:HopfResult",
    "basin": "hlstab.results.basin:BasinResult",
    "design": "hlstab.results.design:DesignResult",
}


@runtime_checkable
class Result(Protocol):
    """What every result class provides (see the module docstring)."""

    kind: ClassVar[str]

    @classmethod
    def from_hdf5(cls, path: str | Path) -> Any: ...

    def to_hdf5(self, path: str | Path) -> Path: ...

    def to_xarray(self) -> Any: ...

    def plot(self, **options: Any) -> Figure: ...

    def summary(self) -> str: ...


def result_class(kind: str) -> type[Any]:
    """The result class registered for the file ``kind`` (a `KeyError` if there is none)."""
    module, name = RESULT_KINDS[kind].split(":")
    cls: type[Any] = getattr(importlib.import_module(module), name)
    return cls
