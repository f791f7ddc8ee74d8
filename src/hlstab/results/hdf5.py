"""Reading helpers for hlstab HDF5 files: attributes, datasets checked against their
``dims`` attribute, coordinates.  Problems with the file raise
`UserError` naming the file."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import NDArray

from ..errors import UserError

__all__ = ["coordinate", "decoded", "read_array", "required_attr", "text_attr"]


def decoded(value: Any) -> Any:
    """An attribute value with bytes decoded to ``str``."""
    return value.decode() if isinstance(value, bytes) else value


def required_attr(obj: h5py.File | h5py.Group | h5py.Dataset, name: str, path: Path) -> Any:
    """Attribute ``name`` of ``obj``, or a `UserError` naming what is missing."""
    if name not in obj.attrs:
        raise UserError(
            f"{path}: incomplete hlstab result: attribute {name!r} missing on {obj.name}"
        )
    return decoded(obj.attrs[name])


def root_attributes(f: h5py.File, required: Sequence[str], path: Path) -> dict[str, Any]:
    """Every root attribute of ``f`` (decoded), or a `UserError` naming the first of
    ``required`` that is missing (as `required_attr`)."""
    for name in required:
        required_attr(f, name, path)
    return {key: decoded(value) for key, value in f.attrs.items()}


def text_attr(obj: h5py.File | h5py.Group | h5py.Dataset, name: str, default: str) -> str:
    return str(decoded(obj.attrs.get(name, default)))


def dims_of(ds: h5py.Dataset) -> list[str] | None:
    """The ``dims`` attribute of ``ds`` as a list (``None`` without one)."""
    stored = ds.attrs.get("dims")
    if stored is None:
        return None
    return [d.strip() for d in str(decoded(stored)).split(",")]


def read_array(f: h5py.File | h5py.Group, name: str, dims: Sequence[str],
               path: Path) -> NDArray[Any]:
    """Dataset ``name`` as an array with its axes in the order ``dims`` (checked against
    its ``dims`` attribute, transposed if stored in another order)."""
    if name not in f:
        raise UserError(f"{path}: incomplete hlstab result: dataset /{name} missing")
    ds = f[name]
    if not isinstance(ds, h5py.Dataset):
        raise UserError(f"{path}: /{name} is not a dataset")
    data = ds[()]
    have = dims_of(ds)
    if have is not None and have != list(dims):
        if sorted(have) != sorted(dims) or len(have) != np.ndim(data):
            raise UserError(
                f"{path}: /{name} has dims ({', '.join(have)}), expected ({', '.join(dims)})"
            )
        data = np.transpose(data, [have.index(d) for d in dims])
    if np.ndim(data) != len(dims):
        raise UserError(f"{path}: /{name} has {np.ndim(data)} dimensions, expected {len(dims)}")
    return np.asarray(data)


def coordinate(values: NDArray[Any], name: str, path: Path) -> NDArray[Any]:
    """A coordinate of the file: float64, or (text coordinates such as
    ``guideway_model``) an object array of ``str``."""
    if values.dtype.kind in "OSU":
        return np.array([decoded(v) if isinstance(v, bytes) else str(v) for v in values.ravel()],
                        dtype=object)
    try:
        return values.astype(float)
    except (TypeError, ValueError):
        raise UserError(f"{path}: /stability/{name} is neither numeric nor text") from None
