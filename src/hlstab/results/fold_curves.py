"""Fold curves of cycles in a cycles file (docs/model.md section 13): `FoldCurveData`, one
curve of folds in ``(Kp, Kd)`` at one speed, as `hlstab cycles --fold-curve` stores it.

File layout: one group ``fold_curve_<i>`` per curve (the root attribute
``n_fold_curves`` counts them) with attributes ``status`` (how it ended: `FOLD_ENDS`),
``message``, ``branch`` (the branch whose fold it starts from) and ``direction`` (+1
towards larger ``Kp``, -1 smaller), and over ``fold_point`` the quantities of
`FOLD_FIELDS` with their units and descriptions. The reader validates every dataset's
units and dims, the lengths (empty only for a curve that ended at its start), the
status and method names, finite gains and cycles, one speed, and the fold check (both
neighbours of a fold on one side in ``Kd``): a tampered curve is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["FOLD_ENDS", "FOLD_FIELDS", "FOLD_METHODS", "FoldCurveData", "read_fold_curve",
           "write_fold_curve"]

Float = NDArray[np.float64]

#: (name, units, description) over ``fold_point``, in JSON order
FOLD_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("v_ratio", "1", "speed v / c_cr"),
    ("kp", "V/m", "proportional gain Kp of the fold"),
    ("kd", "V*s/m", "derivative gain Kd of the fold"),
    ("kd_hopf", "V*s/m", "Kd of the nearest Hopf point below the fold at its Kp (linear; NaN: "
     "none): the bistable band lies between"),
    ("amplitude", "m", "half the gap's peak-to-peak of the cycle at the fold"),
    ("period", "s", "period of the cycle at the fold"),
    ("min_gap", "m", "smallest gap of the cycle at the fold"),
    ("clipped", "1", "grid points of the period where the clamp holds the current at 0"),
    ("turn_before", "V*s/m", "Kd of the branch's neighbour before the fold, minus the fold's (onset: "
     "of the smooth half-branch's, to first order)"),
    ("turn_after", "V*s/m", "Kd of the branch's neighbour after the fold, minus the fold's (onset: "
     "of the clipping half-branch's, to first order)"),
    ("residual", "1", "final residual of the corrector (the fold condition included)"),
)
#: how a fold curve ends (`hlstab.nonlinear.cycles.fold_curve`)
FOLD_ENDS = ("bounds", "max_points", "clamp_onset", "grazing", "not_a_fold", "failed")
#: how its points are computed: the minimally augmented system (smooth cycles), the
#: turning-point tracker (clipping cycles) or the clamp-onset system (a fold at the onset)
FOLD_METHODS = ("augmented", "turning", "onset")


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass
class FoldCurveData:
    """One fold curve as arrays (SI; ``columns`` holds `FOLD_FIELDS` over the points,
    ``method`` each point's method)."""

    columns: dict[str, Float]
    method: list[str]
    status: str
    message: str
    branch: int = 0
    direction: int = 1
    extra: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.columns["kp"].size)

    @property
    def turns(self) -> NDArray[np.bool_]:
        """Per point: the branch turns there (both neighbours on one side in ``Kd``)."""
        a, b = self.columns["turn_before"], self.columns["turn_after"]
        return np.isfinite(a) & np.isfinite(b) & (a * b > 0)

    def to_dict(self) -> dict[str, Any]:
        """The JSON record (SI): ``points`` with ``kp``, ``kd``, ``amplitude``, ``period``
        and the rest of `FOLD_FIELDS`, ``turns`` and ``method``; ``end`` the status."""
        c = self.columns
        pts = []
        for k in range(len(self)):
            rec: dict[str, Any] = {name: _num(float(c[name][k])) for name, _, _ in FOLD_FIELDS}
            rec["clipped"] = int(c["clipped"][k])
            rec["turns"] = bool(self.turns[k])
            rec["method"] = self.method[k]
            pts.append(rec)
        return {"points": pts, "end": self.status, "message": self.message,
                "branch": self.branch, "direction": self.direction}


def write_fold_curve(group: Any, curve: FoldCurveData) -> None:
    """Fill the HDF5 ``group`` with ``curve`` (module docstring)."""
    import h5py

    from .io import DatasetMeta, write_dataset

    group.attrs.update({"status": curve.status, "message": curve.message,
                        "branch": curve.branch, "direction": curve.direction})
    for name, unit, description in FOLD_FIELDS:
        write_dataset(group, name, curve.columns[name], DatasetMeta(unit, ("fold_point",), description))
    write_dataset(group, "method", np.array(curve.method, dtype=h5py.string_dtype()),
                  DatasetMeta("1", ("fold_point",),
                              "augmented (smooth cycle), turning (clipping) or onset (at the clamp onset)"))


def read_fold_curve(group: Any) -> FoldCurveData:
    """The curve of the HDF5 ``group``; a `ValueError` says what is wrong (module docstring)."""
    units = {name: unit for name, unit, _ in FOLD_FIELDS}
    cols: dict[str, Float] = {}
    for name in [*units, "method"]:
        if name not in group:
            raise ValueError(f"fold curve {group.name}: no dataset {name!r}")
        ds = group[name]
        want = units.get(name, "1")
        if str(ds.attrs.get("units", "")) != want or str(ds.attrs.get("dims", "")) != "fold_point":
            raise ValueError(f"fold curve {group.name}/{name}: units or dims are not "
                             f"{want!r}, 'fold_point'")
        if name != "method":
            cols[name] = np.asarray(ds[()], dtype=float)
    method = [m.decode() if isinstance(m, bytes) else str(m) for m in group["method"][()]]
    n = cols["kp"].size
    status = str(group.attrs.get("status", ""))
    empty_ok = status in ("failed", "not_a_fold")  # a curve that ended at its start
    if any(c.shape != (n,) for c in cols.values()) or len(method) != n or (n == 0 and not empty_ok):
        raise ValueError(f"fold curve {group.name}: the datasets differ in length (or are empty)")
    if status not in FOLD_ENDS:
        raise ValueError(f"fold curve {group.name}: unknown end {status!r}")
    if any(m not in FOLD_METHODS for m in method):
        raise ValueError(f"fold curve {group.name}: unknown method in {sorted(set(method))}")
    for name in ("v_ratio", "kp", "kd", "amplitude", "period", "min_gap", "clipped"):
        if not np.all(np.isfinite(cols[name])):
            raise ValueError(f"fold curve {group.name}/{name}: not finite")
    if np.any(cols["kp"] <= 0) or np.any(cols["amplitude"] <= 0) or np.any(cols["period"] <= 0):
        raise ValueError(f"fold curve {group.name}: gains, amplitudes and periods must be positive")
    if np.ptp(cols["v_ratio"]) > 1e-9 * max(1.0, float(np.max(np.abs(cols["v_ratio"])))):
        raise ValueError(f"fold curve {group.name}: its points are not at one speed")
    curve = FoldCurveData(columns=cols, method=method, status=status,
                          message=str(group.attrs.get("message", "")),
                          branch=int(group.attrs.get("branch", 0)),
                          direction=int(group.attrs.get("direction", 1)))
    checked = np.isfinite(cols["turn_before"]) & np.isfinite(cols["turn_after"])
    if np.any(checked & ~curve.turns):
        raise ValueError(f"fold curve {group.name}: a point fails the fold check (its branch "
                         "neighbours lie on both sides in Kd)")
    return curve
