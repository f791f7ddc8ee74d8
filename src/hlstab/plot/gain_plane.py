"""Gain-plane charts of a sweep: one chart per speed (verdicts or the spectral abscissa)
and the overlay of many speeds' boundaries (the published two-panel figure)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import BoundaryNorm, ListedColormap, TwoSlopeNorm, to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from numpy.typing import NDArray

from ..errors import UserError
from .data import SweepData
from .draw import (
    CRITICALITY_STYLE,
    SUBCRITICAL,
    cell_edges,
    curve_style,
    draw_boundary,
    draw_boundary_by_criticality,
    draw_boundary_by_curve,
    draw_cells,
    gain_axes,
    is_uniform,
    kp_min_line,
    param_text,
    parameter_line,
    slice_label,
    verdict_rgba,
)
from .options import FIELDS, OptionError, opt
from .style import (
    GREY,
    MARGINAL,
    MAX_MARGINAL_MARKERS,
    NO_DATA,
    OVERLAY_SPLIT,
    STABLE,
    UNSTABLE_ALL,
    V_LABEL,
    grid_shape,
    legend_columns,
    new_figure,
    shown_axis,
    v_text,
    v_title,
)

__all__ = ["gain_plane_figure", "gain_plane_overlay_figure"]

Float = NDArray[np.float64]


def gain_plane_figure(
    data: SweepData, indices: Sequence[int] | None = None, field: str = "verdict"
) -> Figure:
    """One chart per speed of a gain-plane sweep.

    ``field = "verdict"``: grey where ``n_unstable > 0``, marginal cells marked,
    the D-decomposition boundary on top, ``Kp_min`` dashed.  ``field =
    "abscissa"``: the spectral abscissa on a diverging colour map centred on
    zero (one scale for all charts), with its zero contour.
    Axes are labelled ``v_ratio=<value>`` (used by tests to find them).
    """
    if field not in FIELDS:
        raise OptionError(f"{opt('field')}: {field!r} is not one of {', '.join(FIELDS)}")
    if not data.is_gain_plane:
        raise UserError(f"{data.source}: not a gain-plane sweep (needs several Kp and Kd values)")
    idx = list(range(data.v_ratio.size)) if indices is None else list(indices)
    if field == "abscissa" and data.spectral_abscissa is None:
        raise OptionError(
            f"{data.source}: no spectral abscissa in this file (a verdicts-only sweep); "
            f"use {opt('field')} verdict or rerun the sweep without {opt('verdicts_only')}"
        )
    nrows, ncols = grid_shape(len(idx))
    panel = 2.55 if len(idx) > 4 else (3.1 if len(idx) > 1 else 4.4)
    width = panel * ncols + (0.9 if field == "abscissa" else 0.35)
    fig = new_figure(width, panel * nrows + 0.9)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)
    norm = None
    if field == "abscissa":
        norm = abscissa_norm(data.spectral_abscissa[idx])
    any_marginal = False
    image = None
    for k, ax in enumerate(axes.flat):
        if k >= len(idx):
            ax.set_visible(False)
            continue
        i = idx[k]
        if field == "verdict":
            any_marginal |= _verdict_panel(ax, data, i)
        else:
            image = _draw_abscissa(ax, data, data.spectral_abscissa[i], norm)  # type: ignore[arg-type]
        left, bottom = panel_edges(k, ncols, len(idx))
        kp_min_line(ax, data, i, zorder=3)
        gain_axes(ax, data, left=left, bottom=bottom)
        extra = param_text(data, i)
        ax.set_title(v_title(data.v_ratio[i]) + (f",  {extra}" if extra else ""), pad=3)
        ax.set_label(slice_label(data, i))
    if field == "verdict":
        _verdict_legend(fig, data, any_marginal)
    else:
        _abscissa_legend(fig, axes, data, idx, image)
    return fig


def panel_edges(k: int, ncols: int, n: int) -> tuple[bool, bool]:
    """``(left, bottom)``: whether panel ``k`` of ``n`` in rows of ``ncols`` is in the
    left column and the lowest of its column (where the tick labels go)."""
    nrows = -(-n // ncols)
    row, col = divmod(k, ncols)
    return col == 0, row == nrows - 1 or (row + 1) * ncols + col >= n


def mark_marginal(ax: Axes, data: SweepData, marg: NDArray[np.bool_]) -> None:
    """Crosses on the marginal cells ``marg`` when they are few (isolated cells are smaller
    than a pixel; large marginal areas show as colour)."""
    if 0 < marg.sum() <= MAX_MARGINAL_MARKERS:
        jj, kk = np.nonzero(marg)
        ax.plot(shown_axis(data.p).shown(data.kp[kk]), shown_axis(data.d).shown(data.kd[jj]), "x",
                color=MARGINAL, ms=3.5, mew=1.0, zorder=4, clip_on=True)


def _verdict_panel(ax: Axes, data: SweepData, i: int) -> bool:
    """The verdicts of slice ``i`` with its boundary; True if a cell is marginal."""
    n = data.n_unstable[i]
    draw_cells(ax, data, verdict_rgba(n), zorder=0)
    marg = n < 0
    mark_marginal(ax, data, marg)
    b = data.boundaries.get(i)
    if b is not None and "curve" in b.extra:  # several magnets: a style per curve, a halo
        draw_boundary_by_curve(ax, data, b)      # on the sub-critical parts
    elif b is not None and "criticality" in b.extra:  # Hopf criticality (issue 10)
        draw_boundary_by_criticality(ax, data, b)
    elif b is not None:
        draw_boundary(ax, data, b, color="black", lw=1.0, zorder=3)
    return bool(marg.any())


def kp_min_handle() -> Line2D:
    return Line2D([], [], color="black", lw=1.0, ls=(0, (4, 2.5)), label=r"$K_p = K_{p,\min}$")


def _legend(fig: Figure, handles: Sequence[Any], title: str | None = None) -> None:
    fig.legend(handles=handles, loc="outside lower center",
               ncols=legend_columns(handles, fig.get_figwidth()), handlelength=2.2,
               columnspacing=1.6, title=title or None)


def layout_title(data: SweepData) -> str | None:
    """The legend's title for several magnets (``"magnets: 2 modules at -6 m, 6 m"``)."""
    return data.layout_text() if getattr(data, "n_magnets", 1) > 1 else None


def _curve_handles(fig: Figure, data: SweepData, **kw: Any) -> list[Any]:
    """Legend entries of the curves of several magnets drawn (found by their gid)."""
    gids = {str(ln.get_gid()) for ax in fig.axes for ln in ax.get_lines()}
    drawn = sorted(int(g[len("boundary-"):]) for g in gids if g.startswith("boundary-"))
    n = data.n_magnets
    out: list[Any] = [Line2D([], [], label=f"boundary {j + 1} of {n}", **{**curve_style(j), **kw})
                      for j in drawn]
    if "subcritical" in gids:
        out.append(Line2D([], [], color=SUBCRITICAL, lw=5.0, alpha=0.35,
                          label="sub-critical Hopf (halo)"))
    if "bautin" in gids:
        out.append(Line2D([], [], color="#d55e00", marker="D", mec="black", mew=0.6, ms=4.5,
                          ls="none", label="Bautin point"))
    return out


def _criticality_handles(fig: Figure) -> list[Any]:
    """Legend entries of the boundaries drawn by Hopf criticality (found by their gid)."""
    from matplotlib.colors import to_hex

    colours = {to_hex(st["color"]): c for c, st in CRITICALITY_STYLE.items()}
    drawn: set[int] = set()
    for ax in fig.axes:
        for ln in ax.get_lines():
            if ln.get_gid() == "boundary":
                drawn.add(colours.get(to_hex(ln.get_color()), 0))
            elif ln.get_gid() == "bautin":
                drawn.add(2)
    labels = {-1: "boundary, super-critical Hopf", 1: "boundary, sub-critical Hopf",
              0: "boundary, criticality undetermined"}
    out: list[Any] = [Line2D([], [], label=labels[c], **CRITICALITY_STYLE[c])
                      for c in (-1, 1, 0) if c in drawn]
    if 2 in drawn:
        out.append(Line2D([], [], color="#d55e00", marker="D", mec="black", mew=0.6, ms=4.5,
                          ls="none", label="Bautin point"))
    return out


def _verdict_legend(fig: Figure, data: SweepData, any_marginal: bool) -> None:
    handles: list[Any] = [
        Patch(facecolor=GREY, edgecolor="none", label=r"unstable ($n_\mathrm{unstable} > 0$)"),
        Patch(facecolor=STABLE, edgecolor="0.4", lw=0.6, label="stable"),
        Line2D([], [], color="black", lw=1.0, label="D-decomposition boundary"),
    ]
    hopf = _criticality_handles(fig)
    if hopf:
        handles[-1:] = hopf
    curves = _curve_handles(fig, data) if layout_title(data) else []
    if curves:
        handles[-1:] = curves
    if data.has_kp_min_line:
        handles.append(kp_min_handle())
    if any_marginal:
        handles.append(Line2D([], [], color=MARGINAL, marker="s", ls="none", ms=6,
                              mec=MARGINAL, label=r"marginal ($n_\mathrm{unstable} = -1$)"))
    _legend(fig, handles, layout_title(data))
    fig.suptitle("Linear stability in the gain plane\n" + parameter_line(data))


def _abscissa_legend(fig: Figure, axes: NDArray[Any], data: SweepData, idx: list[int],
                     image: Any) -> None:
    """The colour bar (one scale for every panel) and the legend of the abscissa charts."""
    norm = image.norm
    cb = fig.colorbar(image, ax=axes[_axes_in_use(axes, len(idx))], shrink=0.9,
                      extend="both", aspect=40 if axes.shape[0] > 2 else 25)
    cb.set_label(r"spectral abscissa $\max\,\mathrm{Re}\,s$ (1/s)")
    cb.set_ticks(list(two_sided_ticks(norm.vmin, norm.vmax)))
    cb.minorticks_off()
    cb.ax.axhline(0.0, color="black", lw=1.2)
    handles: list[Any] = [
        Line2D([], [], color="black", lw=1.0, label=r"zero contour ($\max\,\mathrm{Re}\,s = 0$)"),
    ]
    if data.has_kp_min_line:
        handles.append(kp_min_handle())
    if not np.isfinite(data.spectral_abscissa[idx]).all():
        handles.append(Patch(facecolor=NO_DATA, label="no eigenvalue located"))
    _legend(fig, handles)
    fig.suptitle("Spectral abscissa in the gain plane (red: unstable)\n" + parameter_line(data))


def _axes_in_use(axes: NDArray[Any], n: int) -> Any:
    """Boolean mask of the first ``n`` axes of a grid (the ones in use)."""
    mask = np.zeros(axes.shape, dtype=bool)
    mask.flat[:n] = True
    return mask


def abscissa_norm(sigma: Float) -> TwoSlopeNorm:
    """A norm centred on zero, each side scaled to a robust (2 %/98 %) extreme."""
    finite = sigma[np.isfinite(sigma)]
    if finite.size == 0:
        return TwoSlopeNorm(vcenter=0.0, vmin=-1.0, vmax=1.0)
    lo = float(np.percentile(finite, 2.0))
    hi = float(np.percentile(finite, 98.0))
    span = max(abs(lo), abs(hi), 1e-12)
    lo = min(lo, -0.02 * span)
    hi = max(hi, 0.02 * span)
    return TwoSlopeNorm(vcenter=0.0, vmin=lo, vmax=hi)


def two_sided_ticks(lo: float, hi: float) -> Float:
    """Nice ticks on both sides of zero for a colour bar centred on zero."""
    from matplotlib.ticker import MaxNLocator

    loc = MaxNLocator(nbins=4, steps=[1, 2, 2.5, 5, 10])
    neg = -np.asarray(loc.tick_values(0.0, -lo), dtype=float)
    pos = np.asarray(loc.tick_values(0.0, hi), dtype=float)
    ticks = np.concatenate([neg[(neg >= lo) & (neg < 0)], [0.0], pos[(pos <= hi) & (pos > 0)]])
    return np.unique(ticks)


def _draw_abscissa(ax: Axes, data: SweepData, sigma: Float, norm: TwoSlopeNorm) -> Any:
    cmap = mpl.colormaps["RdBu_r"].with_extremes(bad=NO_DATA)
    x, y = shown_axis(data.p).shown(data.kp), shown_axis(data.d).shown(data.kd)
    masked = np.ma.masked_invalid(sigma)
    image: Any
    if is_uniform(x) and is_uniform(y):
        ex, ey = cell_edges(x), cell_edges(y)
        image = ax.imshow(masked, origin="lower", extent=(ex[0], ex[-1], ey[0], ey[-1]),
                          aspect="auto", cmap=cmap, norm=norm, interpolation="nearest", zorder=0)
    else:
        image = ax.pcolormesh(cell_edges(x), cell_edges(y), masked, cmap=cmap, norm=norm,
                              shading="flat", rasterized=True, zorder=0)
    finite = np.isfinite(sigma)
    if finite.any() and np.nanmin(sigma) < 0 < np.nanmax(sigma):
        ax.contour(x, y, np.where(finite, sigma, np.nan), levels=[0.0], colors="black",
                   linewidths=1.0, zorder=3)
    return image


def gain_plane_overlay_figure(data: SweepData, indices: Sequence[int] | None = None) -> Figure:
    """The boundaries of many speeds on one axes, coloured by speed.

    Speeds up to ``OVERLAY_SPLIT`` (1.1 c_cr) and above it go in separate panels
    (the published two-panel figure).  The grey level of a cell is the share of
    the panel's speeds at which it is unstable (darkest: unstable at all of them);
    cells marginal at any of them are tinted with the marginal colour.
    """
    if not data.is_gain_plane:
        raise UserError(f"{data.source}: not a gain-plane sweep (needs several Kp and Kd values)")
    idx = list(range(data.v_ratio.size)) if indices is None else list(indices)
    groups = [
        [i for i in idx if data.v_ratio[i] <= OVERLAY_SPLIT + 1e-9],
        [i for i in idx if data.v_ratio[i] > OVERLAY_SPLIT + 1e-9],
    ]
    groups = [g for g in groups if g]
    width = 4.3 * len(groups) + 0.2 if len(groups) > 1 else 6.0
    fig = new_figure(width, 4.5 if len(groups) > 1 else 5.6)
    axes = fig.subplots(1, len(groups), squeeze=False, sharey=True)[0]
    grey = mpl.colors.LinearSegmentedColormap.from_list("unstable", ["#ffffff", UNSTABLE_ALL])
    cmap = mpl.colormaps["viridis"]
    any_marginal = False
    for k, (ax, group) in enumerate(zip(axes, groups, strict=True)):
        share = np.mean([data.n_unstable[i] > 0 for i in group], axis=0)
        rgba = grey(share)
        marginal = np.any([data.n_unstable[i] < 0 for i in group], axis=0)
        if marginal.any():
            any_marginal = True
            rgba[marginal] = 0.55 * rgba[marginal] + 0.45 * np.array(to_rgba(MARGINAL))
        draw_cells(ax, data, rgba, zorder=0)
        vs = data.v_ratio[group]
        colours = _speed_colours(vs, cmap)
        for i, c in zip(group, colours, strict=True):
            b = data.boundaries.get(i)
            if b is not None and "curve" in b.extra:  # several magnets: a style per curve
                draw_boundary_by_curve(ax, data, b, color=c, lw=1.1)
            elif b is not None:
                draw_boundary(ax, data, b, color=c, lw=1.1, zorder=3)
        drawn: set[float] = set()
        for i in group:
            kpm = round(data.slice_kp_min(i), 6)
            if kpm not in drawn:
                drawn.add(kpm)
                kp_min_line(ax, data, i, zorder=4)
        gain_axes(ax, data, left=k == 0, bottom=True)
        ax.set_title(rf"$v/c_\mathrm{{cr}}$ = {v_text(vs[0])} to {v_text(vs[-1])}"
                     if len(vs) > 1 else v_title(vs[0]), pad=3)
        ax.set_label(f"v_ratio={vs[0]:.12g}..{vs[-1]:.12g}")
        sm, norm = _speed_mappable(vs, cmap)
        cb = fig.colorbar(sm, ax=ax, location="right", pad=0.02, shrink=0.92, aspect=30)
        cb.set_label(V_LABEL)
        ticks = vs if len(vs) <= 11 else vs[:: math.ceil(len(vs) / 10)]
        cb.set_ticks(list(ticks), labels=[v_text(float(x)) for x in ticks])
        cb.minorticks_off()
        cb.ax.tick_params(labelsize=7.5)
    handles = [
        Patch(facecolor=UNSTABLE_ALL, edgecolor="none",
              label="unstable at every speed of the panel"),
        Patch(facecolor=grey(0.4), edgecolor="none", label="unstable at some of them"),
        Line2D([], [], color=cmap(0.5), lw=1.1, label="boundary at each speed (colour)"),
    ]
    if data.has_kp_min_line:
        handles.append(Line2D([], [], color="black", lw=1.0, ls=(0, (4, 2.5)),
                              label=r"$K_p = K_{p,\min}$"))
    if any_marginal:
        handles.append(Patch(facecolor=MARGINAL, alpha=0.6, edgecolor="none",
                             label="marginal at some speed of the panel"))
    if layout_title(data):  # several magnets: the line style of each curve
        handles += _curve_handles(fig, data, color="0.3")
    fig.legend(handles=handles, loc="outside lower center", ncols=legend_columns(handles, width),
               handlelength=2.2, columnspacing=1.4, title=layout_title(data))
    fig.suptitle("Stability boundaries in the gain plane\n" + parameter_line(data))
    return fig


def _speed_colours(vs: Float, cmap: Any) -> list[Any]:
    if len(vs) == 1:
        return [cmap(0.5)]
    return [cmap(t) for t in np.linspace(0.0, 1.0, len(vs))]


def _speed_mappable(vs: Float, cmap: Any) -> tuple[Any, Any]:
    """A discrete colour scale with one colour per speed."""
    colours = _speed_colours(vs, cmap)
    lc = ListedColormap(colours)
    if len(vs) == 1:
        bounds = np.array([vs[0] - 0.05, vs[0] + 0.05])
    else:
        bounds = cell_edges(np.asarray(vs, float))
    norm = BoundaryNorm(bounds, lc.N)
    return mpl.cm.ScalarMappable(norm=norm, cmap=lc), norm


