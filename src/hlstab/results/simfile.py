"""Simulation files: `SimulationResult` from HDF5 (the
layout written by `SimulationResult.to_hdf5`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np

from ..errors import UserError
from .hdf5 import decoded, read_array
from .io import read_kind

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .simulation import SimulationResult

__all__ = ["read_simulation_file"]

#: time series every simulation file has (``gap_rate`` is computed if missing)
REQUIRED = ("time", "gap", "force", "current", "voltage", "w0", "u")


def read_simulation_file(path: Path) -> SimulationResult:
    """Read the simulation file ``path`` (see `SimulationResult.from_hdf5`)."""
    from .simulation import SimulationResult

    kind = read_kind(path)
    if kind != "simulation":
        raise UserError(f"{path}: a {kind} file, not a simulation")
    with h5py.File(path, "r") as f:
        arrays: dict[str, Any] = {}
        for name in REQUIRED:
            arrays[name] = read_array(f, name, ["time"], path).astype(float)
        n = arrays["time"].size
        for name, a in arrays.items():
            if a.size != n:
                raise UserError(f"{path}: /{name} has {a.size} samples, /time has {n}")
        if "gap_rate" in f:
            arrays["gap_rate"] = read_array(f, "gap_rate", ["time"], path).astype(float)
        else:  # files of early versions: a finite difference of the stored gap
            arrays["gap_rate"] = np.gradient(arrays["gap"], arrays["time"])
        off = None  # files of early versions: from the current samples when charted
        if "current_off" in f:
            off = read_array(f, "current_off", ["interval", "bound"], path).astype(float)
            if off.ndim != 2 or off.shape[1] != 2:
                raise UserError(f"{path}: /current_off must have shape (n, 2), got {off.shape}")
        attrs = {key: decoded(value) for key, value in f.attrs.items()}
    return SimulationResult.from_stored(arrays, off, attrs, path)
