"""The linear analysis of one gain plane at one speed: the certified count, the
D-decomposition boundary, the branch points and (optionally) the eigenvalues
(docs/model.md sections 5-7).  A model of several magnets (section 14) is evaluated by
`hlstab.linear.array_plane` into the same `SliceResult`, with the curve index of each
boundary row and the per-magnet steady state besides."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypedDict, Unpack

import numpy as np
from numpy.typing import NDArray

from ..model.bridge import Model
from ..model.guideway import MAX_BRANCH_POINTS
from .array_plane import evaluate_array_slice
from .boundaries import boundary_pieces
from .counting import GainPlane, count_gain_plane
from .eigenvalues import eigenvalues_gain_plane
from .hopf import MagnetOnGuideway, boundary_criticality
from .numerics import Numerics

__all__ = ["CONTINUATION_MAX_POINTS", "MAGNET_FIELDS", "SliceResult", "evaluate_slice"]

#: largest gain plane for which eigenvalues are continued from the previous speed
CONTINUATION_MAX_POINTS = 4096
#: the several-magnet arrays of a slice (`SliceResult`), absent for one magnet
MAGNET_FIELDS = ("boundary_curve", "magnet_kp_min", "magnet_force", "magnet_current")


@dataclass
class SliceResult:
    """Everything computed for one gain plane at one speed."""

    n_unstable: NDArray[np.int8]  # (nkd, nkp), -1 marginal
    boundary: NDArray[np.float64]  # (n, 3): Kp (V/m), Kd (V s/m), omega (rad/s); NaN rows split
    branch_points: NDArray[np.complex128]  # (MAX_BRANCH_POINTS,) 1/s, NaN-padded
    kp_min: float
    eigenvalues: NDArray[np.complex128] | None = None  # (nkd, nkp, modes)
    n_located: NDArray[np.int8] | None = None  # located eigenvalues with Re s > 0
    # Hopf criticality along the boundary (docs/model.md section 11; magnet only): ell (n,)
    # 1/(s m^2), criticality (n,) int8 (-1 super, +1 sub, 0 undetermined), Bautin (m, 3)
    boundary_ell: NDArray[np.float64] | None = None
    boundary_criticality: NDArray[np.int8] | None = None
    bautin: NDArray[np.float64] | None = None
    # several magnets (docs/model.md section 14): which of the N curves each boundary row
    # is on (-1 on NaN rows), and per magnet Kp_min,n (V/m), steady force (N), current (A)
    boundary_curve: NDArray[np.int8] | None = None
    magnet_kp_min: NDArray[np.float64] | None = None
    magnet_force: NDArray[np.float64] | None = None
    magnet_current: NDArray[np.float64] | None = None

    def arrays(self) -> dict[str, NDArray]:
        out: dict[str, NDArray] = {
            "n_unstable": self.n_unstable,
            "boundary": self.boundary,
            "branch_points": self.branch_points,
            "kp_min": np.array(self.kp_min),
        }
        if self.eigenvalues is not None and self.n_located is not None:
            out["eigenvalues"] = self.eigenvalues
            out["n_located"] = self.n_located
        if self.boundary_ell is not None:
            out["boundary_ell"] = self.boundary_ell
            out["boundary_criticality"] = self.boundary_criticality  # type: ignore[assignment]
            out["bautin"] = self.bautin  # type: ignore[assignment]
        for name in MAGNET_FIELDS:
            value = getattr(self, name)
            if value is not None:
                out[name] = value
        return out

    @classmethod
    def from_arrays(cls, data: dict[str, NDArray]) -> SliceResult:
        return cls(
            n_unstable=data["n_unstable"],
            boundary=data["boundary"],
            branch_points=data["branch_points"],
            kp_min=float(data["kp_min"]),
            eigenvalues=data.get("eigenvalues"),
            n_located=data.get("n_located"),
            boundary_ell=data.get("boundary_ell"),
            boundary_criticality=data.get("boundary_criticality"),
            bautin=data.get("bautin"),
            **{name: data.get(name) for name in MAGNET_FIELDS},
        )


class SliceOptions(TypedDict, total=False):
    """Keyword options of `evaluate_slice`."""

    #: skip the eigenvalues (default False)
    verdicts_only: bool
    #: the eigenvalues at the previous speed, to continue from (default None)
    previous: NDArray[np.complex128] | None


def evaluate_slice(
    model: Model,
    v_ratio: float,
    plane: GainPlane,
    numerics: Numerics,
    **options: Unpack[SliceOptions],
) -> SliceResult:
    """Count, boundary, branch points (and eigenvalues) of one gain plane at ``v_ratio``
    (options ``verdicts_only``, ``previous``: see `SliceOptions`)."""
    verdicts_only = options.get("verdicts_only", False)
    if model.n_magnets > 1:
        arrays, parts = evaluate_array_slice(model, v_ratio, plane, numerics, verdicts_only)
        result = SliceResult.from_arrays(arrays)
        result.boundary_curve, result.magnet_kp_min = parts.curve, parts.magnet_kp_min
        result.magnet_force, result.magnet_current = parts.magnet_force, parts.magnet_current
        return result
    previous = options.get("previous")
    char = model.characteristic(v_ratio)
    count = count_gain_plane(char, plane, numerics)
    smp = count.sampling
    boundary = boundary_pieces(smp.kp, smp.kd, smp.omega, plane)
    bp = np.full(MAX_BRANCH_POINTS, np.nan + 0j)
    pts = model.guideway.branch_points(char.v)
    bp[: pts.size] = pts
    result = SliceResult(
        n_unstable=count.n_unstable, boundary=boundary, branch_points=bp, kp_min=char.p_offset
    )
    if model.coupling.nonlinear:
        result.boundary_ell, result.boundary_criticality, result.bautin = boundary_criticality(
            MagnetOnGuideway.from_model(model, v_ratio), boundary)
    if not verdicts_only:
        # continuation in speed: worth its cost on small planes (speed sweeps), where
        # the speed steps are fine; large planes are seeded well enough coarse-to-fine
        prev = None
        if (previous is not None and previous.shape[:2] == count.n_unstable.shape
                and count.n_unstable.size <= CONTINUATION_MAX_POINTS):
            prev = previous
        eig, _ = eigenvalues_gain_plane(
            char, plane, numerics, n_unstable=count.n_unstable, previous=prev, count=count
        )
        result.eigenvalues = eig
        result.n_located = np.sum(np.isfinite(eig) & (eig.real > 0), axis=-1).astype(np.int8)
    return result
