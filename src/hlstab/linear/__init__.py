"""Linear analysis (docs/model.md section 7): certified counts, eigenvalues and exact
D-decomposition boundaries of one gain plane at one speed."""

from .boundaries import boundary_pieces
from .counting import (
    MARGINAL,
    AxisSampling,
    CountResult,
    GainPlane,
    count_direct,
    count_gain_plane,
    sample_axis,
)
from .eigenvalues import eigenvalues_gain_plane, refine_roots, sheet_residual, vehicle_eigenvalues
from .numerics import Numerics
from .plane import SliceResult, evaluate_slice

__all__ = [
    "MARGINAL",
    "AxisSampling",
    "CountResult",
    "GainPlane",
    "Numerics",
    "SliceResult",
    "boundary_pieces",
    "count_direct",
    "count_gain_plane",
    "eigenvalues_gain_plane",
    "evaluate_slice",
    "refine_roots",
    "sample_axis",
    "sheet_residual",
    "vehicle_eigenvalues",
]
