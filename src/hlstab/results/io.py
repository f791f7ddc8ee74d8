"""HDF5 result files: provenance, atomic writing, self-describing datasets.

Every hlstab output file carries, as root attributes, ``hlstab_version``,
``kind`` (``"sweep"`` or ``"simulation"``), ``created`` (ISO 8601 UTC),
``config`` (the fully resolved config as TOML text) and the versions of the
libraries that computed it.  Every dataset carries ``units`` and ``dims``.
Files are written to a temporary name and renamed only when complete, so a
result file is never half written (`hlstab.results.files`).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .._version import __version__
from ..config.schema import Config
from ..errors import UserError
from .files import atomic_output, check_output_path  # re-exported: moved to files.py

__all__ = [
    "KINDS",
    "DatasetMeta",
    "atomic_output",
    "check_output_path",
    "machine_description",
    "provenance",
    "read_kind",
    "write_dataset",
    "write_provenance",
]

KINDS = ("sweep", "simulation", "atlas", "hopf", "cycles", "basin", "design")


def _installed_version(name: str) -> str:
    """The version of the library ``name``: its ``__version__`` if it is imported already,
    else the installed distribution's (without importing it: joblib costs ~0.1 s)."""
    module = sys.modules.get(name)
    if module is not None:
        return str(module.__version__)
    from importlib.metadata import version

    return version(name)


def library_versions() -> dict[str, str]:
    """Versions of the libraries that compute and write results."""
    import scipy

    return {
        "python_version": platform.python_version(),
        "numpy_version": np.__version__,
        "scipy_version": scipy.__version__,
        "h5py_version": h5py.__version__,
        "hdf5_version": h5py.version.hdf5_version,
        "joblib_version": _installed_version("joblib"),
        "platform": platform.platform(),
    }


def machine_description() -> str:
    """One line naming the processor, cores, load and library versions (for benchmarks)."""
    cpu = platform.processor() or "unknown processor"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import scipy

    threads = os.environ.get("OPENBLAS_NUM_THREADS", "unset")
    return (f"{cpu}; {os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}; Python "
            f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
            f"hlstab {__version__}; OPENBLAS_NUM_THREADS={threads}")


def provenance(config: Config, kind: str,
               overrides: Mapping[str, Any] | None = None) -> dict[str, str]:
    """Root attributes of a result file of ``kind`` computed from ``config`` (the resolved
    config, overrides applied); ``overrides`` (name -> value as the call gave it) are also
    recorded as the JSON attribute ``overrides`` when there are any."""
    if kind not in KINDS:
        raise ValueError(f"unknown result kind {kind!r}")
    created = _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")
    out = {
        "hlstab_version": __version__,
        "kind": kind,
        "created": created,
        "config": config.to_toml(),
        **library_versions(),
    }
    if overrides:
        out["overrides"] = json.dumps({k: override_text(v) for k, v in overrides.items()})
    return out


def override_text(value: Any) -> str:
    """An override value as the call gave it, as text (``8``, ``'30 kN'``, ``[5, 8]``)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    return value if isinstance(value, str) else repr(value)


def write_provenance(file: h5py.File, config: Config, kind: str) -> None:
    """Write `provenance` as root attributes of ``file``."""
    for key, value in provenance(config, kind).items():
        file.attrs[key] = value


@dataclass(frozen=True)
class DatasetMeta:
    """What a dataset's attributes say about it: ``units`` (a pint-readable unit, ``"1"``
    for dimensionless), ``dims`` (the name of each axis, in order) and an optional
    ``description``."""

    units: str
    dims: Sequence[str]
    description: str = ""


def write_dataset(
    group: h5py.Group, name: str, data: Any, meta: DatasetMeta, **kwargs: Any
) -> h5py.Dataset:
    """Create ``group[name]`` with attributes ``units``, ``dims`` (comma-separated) and
    ``description`` (only if not empty) from ``meta``; extra keyword arguments go to
    `h5py.Group.create_dataset`."""
    ds = group.create_dataset(name, data=data, **kwargs)
    ds.attrs["units"] = meta.units
    ds.attrs["dims"] = ",".join(meta.dims)
    if meta.description:
        ds.attrs["description"] = meta.description
    return ds


def read_kind(path: Path) -> str:
    """The ``kind`` attribute of an hlstab result file, or a `UserError`."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: result file does not exist")
    try:
        with h5py.File(path, "r") as f:
            kind = f.attrs.get("kind")
            version = f.attrs.get("hlstab_version")
    except OSError:
        raise UserError(f"{path}: not an HDF5 file (not an hlstab result)") from None
    if isinstance(kind, bytes):
        kind = kind.decode()
    if version is None or kind not in KINDS:
        raise UserError(f"{path}: not an hlstab result file (no hlstab 'kind' attribute)")
    return str(kind)
