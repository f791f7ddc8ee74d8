"""Reading any hlstab result file into its result kind."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import UserError
from .io import read_kind

__all__ = ["open_result"]


def open_result(path: str | Path) -> Any:
    """The result in the hlstab file ``path``: a
    `SweepResult` or a simulation result."""
    path = Path(path)
    kind = read_kind(path)
    if kind == "sweep":
        from .sweep import SweepResult

        return SweepResult.from_hdf5(path)
    if kind == "atlas":
        from .atlas import AtlasResult

        return AtlasResult.from_hdf5(path)
    if kind == "basin":  # critical-disturbance maps (results/basin.py)
        from .basin import BasinResult

        return BasinResult.from_hdf5(path)
    if kind == "simulation":
        from .simulation import SimulationResult

        return SimulationResult.from_hdf5(path)
    raise UserError(f"{path}: a {kind} file; hlstab can read sweeps and simulations")
