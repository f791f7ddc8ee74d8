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
#: the datasets of a file of several magnets (docs/model.md section 14)
MAGNET_DATASETS = ("magnet", "current_off_magnet")
#: every dataset a simulation file may hold
KNOWN = (*REQUIRED, "gap_rate", "current_off", *MAGNET_DATASETS)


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
        n_mag = magnet_count(f, path)
        dims = ["time"] if n_mag == 1 else ["time", "magnet"]
        arrays: dict[str, Any] = {"time": read_array(f, "time", ["time"], path)}
        for name in REQUIRED[1:]:
            arrays[name] = read_array(f, name, dims, path)
        check_series(path, arrays)
        arrays = {name: a.astype(float) for name, a in arrays.items()}
        n = arrays["time"].size
        for name, a in arrays.items():
            if a.shape[0] != n:
                raise UserError(f"{path}: /{name} has {a.shape[0]} samples, /time has {n}")
            if n_mag > 1 and a.ndim == 2 and a.shape[1] != n_mag:
                raise UserError(f"{path}: /{name} has {a.shape[1]} magnets, the file has {n_mag}")
        if "gap_rate" in f:
            arrays["gap_rate"] = read_array(f, "gap_rate", dims, path).astype(float)
            if arrays["gap_rate"].shape != arrays["gap"].shape:
                raise UserError(f"{path}: /gap_rate has shape {arrays['gap_rate'].shape}, "
                                f"/gap {arrays['gap'].shape}")
        else:  # files of early versions: a finite difference of the stored gap
            arrays["gap_rate"] = np.gradient(arrays["gap"], arrays["time"], axis=0)
        off = None  # files of early versions: from the current samples when charted
        if "current_off" in f:
            off = read_array(f, "current_off", ["interval", "bound"], path).astype(float)
            if off.ndim != 2 or off.shape[1] != 2:
                raise UserError(f"{path}: /current_off must have shape (n, 2), got {off.shape}")
        if n_mag > 1:
            arrays["current_off_magnet"] = check_magnets(f, path, n_mag, off)
        attrs = {key: decoded(value) for key, value in f.attrs.items()}
    return SimulationResult.from_stored(arrays, off, attrs, path)


def magnet_count(f: h5py.File, path: Path) -> int:
    """``n_magnets`` of the file (1 without it); a file of one magnet holds none of the
    several-magnet datasets, one of several holds ``magnet_positions`` for each."""
    raw = decoded(f.attrs.get("n_magnets"))
    if raw is None:
        extra = [name for name in MAGNET_DATASETS if name in f]
        if extra:
            raise UserError(f"{path}: /{extra[0]} in a file without the attribute 'n_magnets'")
        return 1
    try:
        n = int(raw)
    except (TypeError, ValueError):
        raise UserError(f"{path}: attribute 'n_magnets' is {raw!r}, expected an integer") from None
    if n < 1 or n != float(raw):
        raise UserError(f"{path}: attribute 'n_magnets' is {raw!r}, expected an integer >= 1")
    pos = np.atleast_1d(np.asarray(decoded(f.attrs.get("magnet_positions", [0.0])), dtype=float))
    if n > 1 and (pos.shape != (n,) or not np.all(np.isfinite(pos))):
        raise UserError(f"{path}: attribute 'magnet_positions' must hold {n} finite positions (m), "
                        f"got {pos.tolist()}")
    return n


def check_magnets(f: h5py.File, path: Path, n: int, off: Any) -> Any:
    """The several-magnet datasets: ``/magnet`` the indices ``0 .. n-1``, ``/current_off_magnet``
    one magnet index per interval of ``/current_off``, ``stop_magnet`` an index or -1."""
    idx = read_array(f, "magnet", ["magnet"], path)
    if idx.shape != (n,) or idx.dtype.kind not in "iu" or np.any(idx != np.arange(n)):
        raise UserError(f"{path}: /magnet must be the indices 0 .. {n - 1}")
    who = read_array(f, "current_off_magnet", ["interval"], path)
    rows = 0 if off is None else off.shape[0]
    if who.shape != (rows,) or (who.size and (who.dtype.kind not in "iu" or who.min() < 0
                                              or who.max() >= n)):
        raise UserError(f"{path}: /current_off_magnet must hold one magnet index (0 .. {n - 1}) "
                        f"for each of the {rows} intervals of /current_off")
    stop = decoded(f.attrs.get("stop_magnet", -1))
    if not isinstance(stop, int | np.integer) or not -1 <= int(stop) < n:
        raise UserError(f"{path}: attribute 'stop_magnet' is {stop!r}, expected -1 or 0 .. {n - 1}")
    return who.astype(np.int64)
