"""Content digests of hlstab result files: every dataset's bytes and every attribute,
except the provenance that changes from run to run (creation time, versions, platform,
wall time). Two files with equal digests hold bit-identical results."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import h5py
import numpy as np

VOLATILE = {"created", "platform", "wall_time", "hostname"}
# dimension-scale bookkeeping holds object addresses, which differ between equal files
ADDRESSES = {"REFERENCE_LIST", "DIMENSION_LIST"}


def _volatile(name: str) -> bool:
    return name in VOLATILE or name in ADDRESSES or name.endswith("_version")


def _attr_bytes(value: Any) -> bytes:
    if isinstance(value, bytes):
        return value
    if isinstance(value, str):
        return value.encode()
    return np.asarray(value).tobytes()


def digests(path: str | Path) -> dict[str, str]:
    """``{"/name": sha256, "/name@attr": sha256}`` over the whole file."""
    out: dict[str, str] = {}

    def attrs(name: str, obj: h5py.HLObject) -> None:
        for key in sorted(obj.attrs):
            if not _volatile(key):
                out[f"/{name}@{key}"] = hashlib.sha256(_attr_bytes(obj.attrs[key])).hexdigest()

    def visit(name: str, obj: h5py.HLObject) -> None:
        if isinstance(obj, h5py.Dataset):
            data = obj[()]
            h = hashlib.sha256(str(data.dtype).encode() + str(data.shape).encode())
            if data.dtype == object:  # variable-length strings: by value, not by address
                h.update(repr(np.asarray(data).tolist()).encode())
            else:
                h.update(np.ascontiguousarray(data).tobytes())
            out[f"/{name}"] = h.hexdigest()
            scales = [[dim[i].name for i in range(len(dim))] for dim in obj.dims]
            if any(scales):
                out[f"/{name}@dims"] = hashlib.sha256(repr(scales).encode()).hexdigest()
        attrs(name, obj)

    with h5py.File(path, "r") as f:
        attrs("", f)
        f.visititems(visit)
    return out
