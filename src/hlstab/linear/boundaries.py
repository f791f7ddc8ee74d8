"""D-decomposition boundaries in the gain plane (docs/model.md section 7).

The curve ``(Kp_b, Kd_b)(omega)`` itself is sampled by `hlstab.linear.counting.sample_axis`;
this module cuts it to the part that a chart of the gain plane shows.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .counting import GainPlane

__all__ = ["boundary_pieces"]


def boundary_pieces(kp: NDArray, kd: NDArray, omega: NDArray, plane: GainPlane) -> NDArray:
    """The D-decomposition samples near the chart, pieces separated by NaN rows."""
    lo_p, hi_p = plane.kp.min(), plane.kp.max()
    lo_d, hi_d = plane.kd.min(), plane.kd.max()
    wp = max(hi_p - lo_p, abs(hi_p), 1.0)
    wd = max(hi_d - lo_d, abs(hi_d), 1.0)
    near = (kp > lo_p - wp) & (kp < hi_p + wp) & (kd > lo_d - wd) & (kd < hi_d + wd)
    keep = near.copy()
    keep[:-1] |= near[1:]  # keep one sample beyond each end so lines reach the frame
    keep[1:] |= near[:-1]
    rows: list[tuple[float, float, float]] = []
    prev = -2
    for j in np.nonzero(keep)[0]:
        if j != prev + 1 and rows:
            rows.append((np.nan, np.nan, np.nan))
        rows.append((kp[j], kd[j], omega[j]))
        prev = int(j)
    return np.array(rows, dtype=float).reshape(-1, 3)
