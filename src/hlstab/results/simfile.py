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
#: every dataset a simulation file may hold
KNOWN = (*REQUIRED, "gap_rate", "current_off")


def check_simulation_layout(f: h5py.File, path: Path) -> None:
    """Nothing but `KNOWN` datasets, and a known ``outcome`` (docs/model.md section 8)."""
    from ..nonlinear.classify import OUTCOMES

    extra = sorted(set(f.keys()) - set(KNOWN))
    if extra:
        raise UserError(f"{path}: unexpected /{extra[0]} in a simulation file")
    for name in f:
        if not isinstance(f[name], h5py.Dataset):
            raise UserError(f"{path}: /{name} is not a dataset")
    outcome = decoded(f.attrs.get("outcome"))
    if outcome is None:
        raise UserError(f"{path}: incomplete hlstab result: attribute 'outcome' missing on /")
    if str(outcome) not in OUTCOMES:
        raise UserError(f"{path}: attribute 'outcome' is {outcome!r}, expected one of "
                        f"{', '.join(OUTCOMES)}")


def check_series(path: Path, arrays: dict[str, Any]) -> None:
    """Float series; the time finite and non-decreasing."""
    for name, a in arrays.items():
        if a.dtype.kind not in "fiu":
            raise UserError(f"{path}: /{name} has dtype {a.dtype}, expected float")
    t = arrays["time"]
    if not np.all(np.isfinite(t)):
        raise UserError(f"{path}: /time has values that are not finite")
    if t.size > 1 and np.any(np.diff(t) < 0):
        raise UserError(f"{path}: /time is not non-decreasing")


def read_simulation_file(path: Path) -> SimulationResult:
    """Read the simulation file ``path`` (see `SimulationResult.from_hdf5`)."""
    from .simulation import SimulationResult

    kind = read_kind(path)
    if kind != "simulation":
        raise UserError(f"{path}: a {kind} file, not a simulation")
    with h5py.File(path, "r") as f:
        check_simulation_layout(f, path)
        arrays: dict[str, Any] = {}
        for name in REQUIRED:
            arrays[name] = read_array(f, name, ["time"], path)
        check_series(path, arrays)
        arrays = {name: a.astype(float) for name, a in arrays.items()}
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
