"""The fold of cycles in the gain plane at one speed (docs/model.md section 13), sampled.

For each ``Kp`` of a grid the branch of cycles born at each Hopf point of the line
``Kp = const`` is continued along ``Kd`` and its folds are located (the tangent's
``Kd`` component changes sign, bisection on the step: `hlstab.nonlinear.cycles.continuation`).
The points ``(Kp, Kd_fold)`` are the fold curve; between it and the sub-critical Hopf
boundary the equilibrium is stable yet a finite disturbance leaves it (bistability).

The fold curve itself is followed in ``Kp`` by `hlstab.nonlinear.cycles.fold_track`
(the minimally augmented system on smooth cycles, the turning-point tracker on clipping
ones, `hlstab.nonlinear.cycles.fold_curve` says why); this sampled version, one whole
branch from the Hopf point per ``Kp``, is its independent reference and the baseline of
``scripts/bench_folds.py``. Each ``Kp`` is independent (no branch switching between
them), so a missing fold at one ``Kp`` is reported as NaN with the branch's end status,
never interpolated.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ...model.guideway import Guideway
from ...model.suspension import MagnetSuspension
from .branches import BranchQuery, hopf_branches
from .continuation import ContinuationOptions

__all__ = ["FoldCurve", "fold_curve"]

Float = NDArray[np.float64]


@dataclass(frozen=True)
class FoldCurve:
    """Folds of cycles at one speed ``v`` (m/s): per sample ``kp`` (V/m), ``kd`` (V s/m),
    the cycle's ``amplitude`` (m) and ``period`` (s) there, the Hopf point ``kd_hopf``
    its branch starts from, and ``status`` (the branch's end, or ``"fold"``)."""

    v: float
    kp: Float
    kd: Float
    amplitude: Float
    period: Float
    kd_hopf: Float
    status: tuple[str, ...]


def fold_curve(sus: MagnetSuspension, guideway: Guideway, v: float, kp: Float,
               opts: tuple[ContinuationOptions, int, float] | None = None) -> FoldCurve:
    """The first fold on every Hopf branch of the lines ``Kp = kp[i]`` (module docstring).

    ``opts``: (continuation options, harmonics, the far end of Kd in V s/m)."""
    copts, harmonics, kd_max = opts or (ContinuationOptions(max_points=120, step=0.05,
                                                            max_step=0.2), 12, 1.2e5)
    rows: list[tuple[float, float, float, float, float, str]] = []
    for k in np.asarray(kp, dtype=float):
        q = BranchQuery(parameter="kd", kp=float(k), kd=0.0, v=v, to=kd_max, harmonics=harmonics)
        found = hopf_branches(sus, guideway, q, replace(copts))
        for hb in found:
            folds = [s for s in hb.branch.special if s.kind == "fold"]
            kd_h = float(hb.hopf.kd[hb.index])
            if folds:
                s = folds[0]
                rows.append((float(k), s.p, s.amplitude, s.period, kd_h, "fold"))
            else:
                rows.append((float(k), np.nan, np.nan, np.nan, kd_h, hb.branch.status))
        if not found:
            rows.append((float(k), np.nan, np.nan, np.nan, np.nan, "no Hopf point"))
    a = np.array([r[:5] for r in rows], dtype=float).reshape(-1, 5)
    return FoldCurve(v=v, kp=a[:, 0], kd=a[:, 1], amplitude=a[:, 2], period=a[:, 3],
                     kd_hopf=a[:, 4], status=tuple(r[5] for r in rows))
