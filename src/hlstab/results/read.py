"""Reading any hlstab result file into its result kind (the class `RESULT_KINDS` registers
for the file's ``kind``; each reader validates the file)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import UserError
from .io import read_kind
from .protocol import RESULT_KINDS, result_class

__all__ = ["open_result"]


def open_result(path: str | Path) -> Any:
    """The result in the hlstab file ``path``, by its ``kind``: a `SweepResult`, a
    simulation, Hopf or atlas result (each reader validates the file)."""
    path = Path(path)
    kind = read_kind(path)
    if kind not in RESULT_KINDS:
        raise UserError(f"{path}: a {kind} file; hlstab reads {', '.join(sorted(RESULT_KINDS))} "
                        "files")
    return result_class(kind).from_hdf5(path)
