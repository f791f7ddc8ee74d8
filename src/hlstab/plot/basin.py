"""Charts of basin files: critical-disturbance maps per speed and critical offsets along a line.

Map (one panel per speed, ``Kp`` in kV/m across, ``Kd`` in kV s/m up): filled contours of
the smaller of the two critical offsets (closing, opening) in mm, the linearly unstable
points grey, points that return from ``max_offset`` in the top band; the linear
D-decomposition boundaries by Hopf criticality (super-critical solid black, sub-critical
dashed red, undetermined dotted grey), the line ``Kp = Kp_min`` and, when given, the fold
of cycles (an array of ``(Kp, Kd)`` points in SI; the end of bistability, docs/model.md
section 13).  Line: both critical offsets against one gain (the other fixed) or against
the speed.

The charts read the result through the attributes `hlstab.results.basin.BasinResult`
documents (``axes``, ``dims``, ``arrays``, ``n_unstable``, ``boundaries``,
``criticality``, ``kp_min``, ``attrs``); no physics.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from .atlas import draw_boundary
from .style import style

__all__ = ["basin_figure", "basin_line_figure", "basin_map_figure", "design_figure"]

UNSTABLE = "0.75"
OFFSET_CMAP = "viridis"


class BasinLike(Protocol):
    axes: dict[str, NDArray[Any]]
    dims: tuple[str, ...]
    arrays: dict[str, NDArray[Any]]
    n_unstable: NDArray[np.int8]
    boundaries: list[NDArray[np.float64]]
    criticality: list[NDArray[np.int8] | None]
    kp_min: NDArray[np.float64]
    attrs: dict[str, Any]


def _index(res: BasinLike, fixed: Mapping[str, int], free: Sequence[str],
           at: Mapping[str, float] | None) -> tuple[Any, ...]:
    """Index over ``res.dims``: ``fixed`` positions, ``free`` axes whole, every other axis at
    its nearest value in ``at`` (else its first)."""
    idx: list[Any] = []
    for d in res.dims:
        if d in fixed:
            idx.append(fixed[d])
        elif d in free:
            idx.append(slice(None))
        else:
            vals = np.asarray(res.axes[d], dtype=float)
            idx.append(int(np.argmin(np.abs(vals - float(at[d])))) if at and d in at else 0)
    return tuple(idx)


def _slice_number(res: BasinLike, index: tuple[Any, ...]) -> int:
    outer = res.dims[:-2]
    shape = tuple(res.axes[d].size for d in outer)
    return int(np.ravel_multi_index(tuple(index[: len(outer)]), shape)) if shape else 0


def _smaller(res: BasinLike) -> NDArray[np.float64]:
    return np.fmin(res.arrays["critical_closing"], res.arrays["critical_opening"])


def _top(res: BasinLike, crit: NDArray[np.float64]) -> float:
    """The top of the colour scale (mm): ``max_offset`` where the file states it, else the
    largest finite critical offset."""
    top = float(res.attrs.get("max_offset", np.nan))
    if not np.isfinite(top):
        finite = crit[np.isfinite(crit)]
        top = float(finite.max()) if finite.size else 1e-3
    return max(top, 1e-6) * 1e3


def _grey() -> Any:
    from matplotlib.colors import ListedColormap

    return ListedColormap([UNSTABLE])


def _map_panel(ax: Any, res: BasinLike, s: int, at: Mapping[str, float] | None,
               fold: NDArray[np.float64] | None) -> Any:
    idx = _index(res, {"v_ratio": s} if "v_ratio" in res.dims else {}, ("kd", "kp"), at)
    kp, kd = res.axes["kp"] / 1e3, res.axes["kd"] / 1e3
    crit = _smaller(res)[idx] * 1e3
    top = _top(res, _smaller(res))
    shown = np.where(np.isposinf(crit), top, crit)
    step = 0.5 if top <= 15 else 1.0
    levels = np.arange(0.0, top + step, step)
    unstable = (res.n_unstable[idx] != 0)
    mesh = None
    # unstable points carry 0 (the contours fall to it at the boundary); NaN: not searched
    data = np.ma.masked_invalid(np.where(unstable, 0.0, shown))
    if kp.size > 1 and kd.size > 1 and data.count() > 0:
        mesh = ax.contourf(kp, kd, data, levels=levels, cmap=OFFSET_CMAP, extend="neither")
        grey = np.ma.masked_where(~unstable, np.ones_like(shown))
        ax.pcolormesh(kp, kd, grey, shading="nearest", cmap=_grey(), vmin=0, vmax=1)
    n = _slice_number(res, idx)
    if n < len(res.boundaries):
        draw_boundary(ax, res.boundaries[n], res.criticality[n] if n < len(res.criticality) else None)
    ax.axvline(float(np.ravel(res.kp_min)[n]) / 1e3, color="k", ls="--", lw=1.0)
    if fold is not None and np.size(fold) and np.shape(fold)[-1] == 3:  # a fold curve, its band
        from .cycles import fold_overlay

        f = np.asarray(fold, dtype=float)
        fold_overlay(ax, f[:, 0], f[:, 1], label="fold curve of cycles", kd_hopf=f[:, 2])
    elif fold is not None and np.size(fold):
        f = np.asarray(fold, dtype=float).reshape(-1, 2)
        ax.plot(f[:, 0] / 1e3, f[:, 1] / 1e3, color="#ff7f0e", lw=1.6, ls="-.", label="fold of cycles")
    ax.set_xlim(kp[0], kp[-1])
    ax.set_ylim(kd[0], kd[-1])
    ax.set_xlabel("Kp (kV/m)")
    ax.set_ylabel("Kd (kV s/m)")
    if "v_ratio" in res.dims:
        ax.set_title(f"v = {res.axes['v_ratio'][s]:.3g} c_cr")
    return mesh


def basin_map_figure(res: BasinLike, speeds: Sequence[float] | None = None,
                     at: Mapping[str, float] | None = None,
                     fold: NDArray[np.float64] | None = None) -> Figure:
    """The critical-disturbance maps, one panel per speed (``speeds``: nearest grid speeds;
    default all); ``fold`` (n, 2): fold-of-cycle points ``(Kp, Kd)`` in SI, drawn on every
    panel (one speed's folds), or (n, 3) ``(Kp, Kd, Kd_hopf)``: a fold curve with the
    bistable band down to the Hopf boundary hatched."""
    v = np.asarray(res.axes.get("v_ratio", np.array([np.nan])), dtype=float)
    chosen = (sorted({int(np.argmin(np.abs(v - w))) for w in speeds}) if speeds
              else list(range(v.size)))
    n = len(chosen)
    cols = min(n, 3)
    rows = -(-n // cols)
    with style():
        fig = Figure(figsize=(5.2 * cols + 1.4, 4.4 * rows + 0.6), layout="constrained")
        axs = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
        mesh = None
        for ax, s in zip(axs, chosen, strict=False):
            mesh = _map_panel(ax, res, s, at, fold) or mesh
        for ax in axs[n:]:
            ax.set_visible(False)
        if mesh is not None:
            cb = fig.colorbar(mesh, ax=list(axs[:n]), shrink=0.9)
            cb.set_label("critical offset (mm; top band: returns from max_offset)")
        fig.suptitle(f"Smaller critical gap offset (closing or opening), to "
                     f"{float(res.attrs.get('tolerance', np.nan)) * 1e3:g} mm; grey: linearly "
                     "unstable\nboundary: red dashed sub-critical, black super-critical; "
                     "vertical dashed: Kp = Kp_min", fontsize="small")
    return fig


def basin_line_figure(res: BasinLike, along: str, at: Mapping[str, float] | None = None) -> Figure:
    """Critical closing and opening offsets (mm) against ``along`` (``"kp"``, ``"kd"`` or
    ``"v_ratio"``), every other axis at its nearest value in ``at`` (else its first)."""
    if along not in res.dims:
        raise ValueError(f"along: {along!r} is not an axis of the file ({', '.join(res.dims)})")
    idx = _index(res, {}, (along,), at)
    x = np.asarray(res.axes[along], dtype=float)
    xs = x / 1e3 if along in ("kp", "kd") else x
    label = {"kp": "Kp (kV/m)", "kd": "Kd (kV s/m)", "v_ratio": "v / c_cr"}.get(along, along)
    with style():
        fig = Figure(figsize=(6.4, 4.2), layout="constrained")
        ax = fig.subplots()
        top = _top(res, _smaller(res))
        for name, colour in (("closing", "#d62728"), ("opening", "#1f77b4")):
            y = res.arrays[f"critical_{name}"][idx] * 1e3
            ax.plot(xs, np.where(np.isposinf(y), np.nan, y), "o-", color=colour, ms=3,
                    label=f"critical {name}")
            inf = np.isposinf(y)
            if inf.any():
                ax.plot(xs[inf], np.full(inf.sum(), top), "^", color=colour, ms=5,
                        label=f"{name}: returns from max_offset")
        unstable = res.n_unstable[idx] != 0
        if unstable.any():
            ax.plot(xs[unstable], np.zeros(unstable.sum()), "x", color="0.4", label="linearly unstable")
        fixed = ", ".join(f"{d} = {float(res.axes[d][i]):g}" for d, i in zip(res.dims, idx, strict=True)
                          if d != along)
        ax.set_title(fixed, fontsize="small")
        ax.set_xlabel(label)
        ax.set_ylabel("critical offset (mm)")
        ax.set_ylim(bottom=0)
        ax.legend(fontsize="small")
    return fig


def basin_figure(res: BasinLike, speeds: Sequence[float] | None = None,
                 at: Mapping[str, float] | None = None, along: str | None = None,
                 fold: NDArray[np.float64] | None = None) -> Figure:
    """The chart of a basin: the line chart along ``along`` if given, or when the file has a
    single gain pair (against the speed) or a single value of one gain (against the other);
    otherwise the maps (`basin_map_figure`)."""
    if along is None:
        nkp, nkd = res.axes["kp"].size, res.axes["kd"].size
        if nkp == 1 and nkd == 1:
            along = "v_ratio" if "v_ratio" in res.dims else None
        elif nkp == 1 or nkd == 1:
            along = "kd" if nkp == 1 else "kp"
    if along is not None:
        return basin_line_figure(res, along, at)
    return basin_map_figure(res, speeds, at, fold)


def _edges(c: NDArray[np.float64]) -> NDArray[np.float64]:
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def design_figure(grid: tuple[NDArray[np.float64], NDArray[np.float64]], region: NDArray[np.bool_],
                  worst: NDArray[np.float64], recommended: tuple[float, float] | None,
                  title: str = "") -> Figure:
    """The gain design: the worst-case critical offset (mm) over the speeds where the pair
    passes the linear test, the region meeting every requirement shaded, the recommended
    pair marked (SI inputs: ``grid = (Kp, Kd)`` axes, arrays over ``Kd x Kp``; ``worst``
    NaN where not computed)."""
    with style():
        fig = Figure(figsize=(6.4, 5.0), layout="constrained")
        ax = fig.subplots()
        k1, k2 = grid[0] / 1e3, grid[1] / 1e3
        data = np.ma.masked_invalid(np.where(np.isposinf(worst), np.nan, worst) * 1e3)
        if data.count() and k1.size > 1 and k2.size > 1:
            mesh = ax.pcolormesh(k1, k2, data, cmap=OFFSET_CMAP, shading="nearest")
            fig.colorbar(mesh, ax=ax, label="worst-case critical offset over the speeds (mm)")
        if region.any() and k1.size > 1 and k2.size > 1:
            ax.pcolor(_edges(k1), _edges(k2), np.ma.masked_where(~region, np.ones(region.shape)),
                      hatch="//", facecolor="none", edgecolor="k", linewidth=0)
        if recommended is not None:
            ax.plot(recommended[0] / 1e3, recommended[1] / 1e3, "*", color="#d62728", ms=16,
                    mec="k", label="recommended")
            ax.legend(loc="lower right")
        ax.set_xlabel("Kp (kV/m)")
        ax.set_ylabel("Kd (kV s/m)")
        ax.set_title(title or "Gains meeting every requirement (hatched)", fontsize="small")
    return fig
