"""Numerical controls of the linear engine (docs/model.md section 7) and its root finder.

`Numerics` (the plain settings) is defined in `hlstab.config.numerics`, below the
config schema, so that `hlstab.config.NumericsConfig.to_numerics` needs no import from
this layer; it is re-exported here.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from ..config.numerics import Numerics

__all__ = ["Numerics", "illinois_log"]

Float = NDArray[np.float64]


def illinois_log(
    func: Callable[[Float, NDArray[np.intp]], Float], bracket: tuple[Float, Float],
    values: tuple[Float, Float], xtol: float = 1e-14, maxiter: int = 80,
) -> Float:
    """Roots of ``f`` in the brackets ``bracket = (lo, hi)`` (positive, one root each),
    where ``f`` takes the ``values = (f(lo), f(hi))`` of opposite signs: the Illinois
    method (regula falsi that halves a stale end's value) in ``log x``, vectorised.
    ``func(x, which)`` is ``f`` at ``x`` in the brackets ``which`` (indices).

    A bracket is done when ``f`` vanishes at its newest point, when it is narrower than
    ``xtol`` (relative to ``max(1, |log x|)``), or when the next secant step from its
    newest point would be: that point is the root to within ``xtol``, and the step (or the
    point itself, if rounding puts the step outside the bracket) is the answer.  Without
    the last test a bracket whose newest point is the root to the last bits would
    bisect towards it for some 30 more steps and end up *less* accurate.  ``func`` is
    called on the brackets still open only.
    """
    lo, hi = bracket
    a, b = np.log(np.asarray(lo, dtype=float)), np.log(np.asarray(hi, dtype=float))
    fa = np.array(values[0], dtype=float)
    fb = np.array(values[1], dtype=float)
    side = np.zeros(a.shape, dtype=int)
    root = np.where(fa == 0, a, b)
    live = np.nonzero((fa != 0) & (fb != 0))[0]
    for _ in range(maxiter):
        if live.size == 0:
            break
        al, bl, fal, fbl = a[live], b[live], fa[live], fb[live]
        tol = xtol * np.maximum(1.0, np.abs(bl))
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(fbl != fal, bl - fbl * (bl - al) / (fbl - fal), 0.5 * (al + bl))
        inside = (c > np.minimum(al, bl)) & (c < np.maximum(al, bl))
        settled = np.isfinite(c) & (np.abs(c - bl) <= tol)
        root[live[settled]] = np.where(inside[settled], c[settled], bl[settled])
        keep = ~settled
        live, al, bl, fal, fbl, c = live[keep], al[keep], bl[keep], fal[keep], fbl[keep], c[keep]
        if live.size == 0:
            break
        c = np.where(inside[keep] & np.isfinite(c), c, 0.5 * (al + bl))
        fc = np.asarray(func(np.exp(c), live), dtype=np.float64)
        same = np.sign(fc) == np.sign(fbl)
        sl = side[live]
        a[live] = np.where(same, al, bl)
        fa[live] = np.where(same, np.where(sl == 1, fal / 2, fal), fbl)
        side[live] = np.where(same, 1, -1)
        b[live], fb[live], root[live] = c, fc, c
        width = np.abs(c - a[live])
        live = live[(fc != 0) & (width >= xtol * np.maximum(1.0, np.abs(c)))]
    return np.exp(root)
