"""The guideway models compared (a sweep over ``guideway_model``) and the map of
``n_unstable`` or the spectral abscissa over any two axes of a sweep (``axes="X,Y"``)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from numpy.typing import NDArray

from ..errors import UserError
from .data import SweepData
from .draw import (
    cell_edges,
    clip_polyline,
    draw_boundary,
    draw_cells,
    gain_axes,
    is_uniform,
    kp_min_line,
    parameter_line,
    verdict_rgba,
)
from .gain_plane import abscissa_norm, kp_min_handle, mark_marginal, panel_edges, two_sided_ticks
from .options import FIELDS, OptionError, grid_text, opt, value_text
from .style import (
    BLUE,
    GREEN,
    GREY,
    MARGINAL,
    MAX_MARGINAL_MARKERS,
    NO_DATA,
    ORANGE,
    PURPLE,
    SKY,
    STABLE,
    dim_axis,
    legend_columns,
    new_figure,
    unit_label,
    v_title,
)

__all__ = ["axes_figure", "comparison_categories", "guideway_comparison_figure"]

Float = NDArray[np.float64]

_CATEGORY_LABELS = {"guideway_model": "guideway model"}
#: a chart axis with at most this many grid values has its ticks at the values
MAX_LABELLED_VALUES = 8

# =========================================================================== guideway comparison

#: Fills of the guideway comparison: the verdicts of every model at a cell, seen from the
#: reference model (the beam): what the simpler models miss stands out in vermilion.
COMPARE_STABLE = "#ffffff"
COMPARE_UNSTABLE_ALL = GREY
COMPARE_REF_ONLY = "#e1662a"  #: unstable on the beam, stable on every simpler model
COMPARE_REF_SOME = "#f6c6a6"  #: unstable on the beam and on some simpler models
COMPARE_OTHERS_ONLY = "#c4dcef"  #: stable on the beam, unstable on a simpler model
COMPARE_MARGINAL = MARGINAL
#: category codes of `comparison_categories`
(CAT_STABLE, CAT_UNSTABLE_ALL, CAT_REF_ONLY, CAT_REF_SOME, CAT_OTHERS_ONLY,
 CAT_MARGINAL) = range(6)
COMPARE_FILLS = (COMPARE_STABLE, COMPARE_UNSTABLE_ALL, COMPARE_REF_ONLY, COMPARE_REF_SOME,
                 COMPARE_OTHERS_ONLY, COMPARE_MARGINAL)
#: boundary colours of the models (the reference, the beam, in black)
MODEL_COLOURS = {"beam": "black", "lumped": BLUE, "rigid": GREEN}
_EXTRA_MODEL_COLOURS = (PURPLE, SKY, ORANGE)
MODEL_NAMES = {"beam": "beam", "lumped": "lumped (1 DOF)", "rigid": "rigid"}


def reference_model(models: Sequence[str]) -> int:
    """Index of the reference model of a comparison: the beam if swept, else the first."""
    return list(models).index("beam") if "beam" in models else 0


def comparison_categories(n: NDArray[np.int8], ref: int = 0) -> NDArray[np.int8]:
    """Per cell, how the models' verdicts relate to the reference model's.

    ``n`` has shape ``(models, ...)`` (the file's ``n_unstable``); the result has
    ``n.shape[1:]`` and holds `CAT_STABLE` (stable on every model),
    `CAT_UNSTABLE_ALL`, `CAT_REF_ONLY` (unstable on the reference
    only: every other model misses the instability), `CAT_REF_SOME`
    (unstable on the reference and some, not all, others),
    `CAT_OTHERS_ONLY` (stable on the reference, unstable on another) or
    `CAT_MARGINAL` (marginal on some model).
    """
    n = np.asarray(n)
    unstable = n > 0
    ref_u = unstable[ref]
    others = np.delete(unstable, ref, axis=0)
    any_o, all_o = others.any(axis=0), others.all(axis=0)
    out = np.full(n.shape[1:], CAT_STABLE, dtype=np.int8)
    out[ref_u & all_o] = CAT_UNSTABLE_ALL
    out[ref_u & ~any_o] = CAT_REF_ONLY
    out[ref_u & any_o & ~all_o] = CAT_REF_SOME
    out[~ref_u & any_o] = CAT_OTHERS_ONLY
    out[(n < 0).any(axis=0)] = CAT_MARGINAL
    return out


def _model_colour(models: Sequence[str], k: int) -> Any:
    name = models[k]
    if name in MODEL_COLOURS:
        return MODEL_COLOURS[name]
    extra = [m for m in models if m not in MODEL_COLOURS]
    return _EXTRA_MODEL_COLOURS[extra.index(name) % len(_EXTRA_MODEL_COLOURS)]


def _model_name(name: str) -> str:
    return MODEL_NAMES.get(name, name)


def _joined(names: Sequence[str]) -> str:
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _comparison_labels(models: Sequence[str], ref: int,
                       subsets: dict[int, set[tuple[str, ...]]]) -> dict[int, str]:
    """Legend text of each category; ``subsets[cat]`` holds the sets of non-reference
    models that are unstable in the cells of that category (to name them when unique)."""
    r = models[ref]
    the = "the beam" if r == "beam" else f"the {r} model"
    others = [m for k, m in enumerate(models) if k != ref]
    labels = {
        CAT_STABLE: "stable on every model",
        CAT_UNSTABLE_ALL: "unstable on every model",
        CAT_REF_ONLY: f"unstable on {the} only: missed by {_joined(others)}",
        CAT_REF_SOME: f"unstable on {the} and some simpler models",
        CAT_OTHERS_ONLY: f"stable on {the}, unstable on a simpler model",
        CAT_MARGINAL: r"marginal on some model ($n_\mathrm{unstable} = -1$)",
    }
    if len(subsets.get(CAT_REF_SOME, ())) == 1:
        (u,) = subsets[CAT_REF_SOME]
        missed = [m for m in others if m not in u]
        labels[CAT_REF_SOME] = f"unstable on {the} and {_joined(list(u))}, missed by {_joined(missed)}"
    if len(subsets.get(CAT_OTHERS_ONLY, ())) == 1:
        (u,) = subsets[CAT_OTHERS_ONLY]
        labels[CAT_OTHERS_ONLY] = f"stable on {the}, unstable on {_joined(list(u))}"
    return labels


def guideway_comparison_figure(data: SweepData, speeds: Sequence[int] | None = None) -> Figure:
    """The guideway models of a ``guideway_model`` sweep axis compared, one axes per speed.

    Each axes overlays the D-decomposition boundaries of the models (the beam in
    black, the lumped model blue, the rigid one green) over a categorical map of
    `comparison_categories`: white where every model is stable, grey where
    every model is unstable, vermilion where only the beam is unstable (the
    wave-induced instability the simpler models miss), pale vermilion where the
    beam and some simpler models are, pale blue where the beam is stable and a
    simpler model is not; ``Kp = Kp_min`` dashed.  The right of each title gives
    the share of the chart unstable on the beam only.  ``speeds`` are indices
    into `SweepResult.speeds` (default: all).  Every outer axis other than
    the speed and the model must have one value (`SweepResult.take`).
    Axes are labelled ``compare:v_ratio=<value>``.
    """
    _check_comparison(data)
    models = data.models
    grid = data.coord("v_ratio")
    chosen = list(range(grid.size)) if speeds is None else list(speeds)
    ref = reference_model(models)
    order = [ref] + [k for k in range(len(models)) if k != ref]
    n_all = data.grid(data.n_unstable)  # (v_ratio, guideway_model, [1, ...], kd, kp)
    n_all = n_all.reshape(n_all.shape[:2] + n_all.shape[-2:]) if n_all.ndim > 4 else n_all
    cats = {iv: comparison_categories(n_all[iv], ref) for iv in chosen}
    labels = _comparison_labels(models, ref, _category_subsets(models, order, n_all, cats))
    present = set().union(*(set(np.unique(c).tolist()) for c in cats.values()))

    npan = len(chosen)
    ncols = min(npan, 3)
    nrows = math.ceil(npan / ncols)
    panel = 4.4 if npan > 1 else 5.0
    width = panel * ncols + 0.3 if npan > 1 else 7.0
    fig = new_figure(width, (panel - 0.3) * nrows + 1.7)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True, sharey=True)
    for k, ax in enumerate(axes.flat):
        if k >= npan:
            ax.set_visible(False)
            continue
        iv = chosen[k]
        _comparison_panel(ax, data, cats[iv], iv, order)
        left, bottom = panel_edges(k, ncols, npan)
        gain_axes(ax, data, left=left, bottom=bottom)
    _comparison_legend(fig, data, order, labels, present)
    return fig


def _check_comparison(data: SweepData) -> None:
    if len(data.models) < 2:
        raise UserError(f"{data.source}: the comparison chart needs a guideway_model axis with "
                        "two or more models")
    if not data.is_gain_plane:
        raise UserError(f"{data.source}: not a gain-plane sweep (needs several Kp and Kd values)")
    multi = [a for a in data.outer_axes if a not in ("v_ratio", "guideway_model")
             and data.coord(a).size > 1]
    if multi:
        raise OptionError(f"{data.source}: the comparison chart takes one value of "
                          f"{', '.join(multi)}; fix it with {opt('at')} {multi[0]}=VALUE")


def _category_subsets(models: Sequence[str], order: list[int], n_all: NDArray[np.int8],
                      cats: dict[int, NDArray[np.int8]]) -> dict[int, set[tuple[str, ...]]]:
    """Per mixed category, the sets of non-reference models unstable in its cells."""
    subsets: dict[int, set[tuple[str, ...]]] = {CAT_REF_SOME: set(), CAT_OTHERS_ONLY: set()}
    others = list(order[1:])
    for iv, c in cats.items():
        unstable = n_all[iv] > 0
        for cat in subsets:
            mask = c == cat
            if mask.any():
                pattern = unstable[others][:, mask]
                for col in np.unique(pattern, axis=1).T:
                    subsets[cat].add(tuple(models[k] for k, u in zip(others, col, strict=True) if u))
    return subsets


def _comparison_panel(ax: Axes, data: SweepData, c: NDArray[np.int8], iv: int,
                      order: list[int]) -> None:
    """The categories ``c`` at speed index ``iv``, every model's boundary (the reference,
    ``order[0]``, on top), ``Kp_min`` and the titles."""
    models, ref = data.models, order[0]
    palette = np.array([to_rgba(col) for col in COMPARE_FILLS])
    draw_cells(ax, data, palette[c], zorder=0)
    mark_marginal(ax, data, c == CAT_MARGINAL)
    drawn: set[float] = set()
    for m in reversed(order):  # the reference last, on top
        i = data.slice_index(v_ratio=iv, guideway_model=m)
        b = data.boundaries.get(i)
        if b is not None:
            draw_boundary(ax, data, b, color=_model_colour(models, m),
                           lw=1.6 if m == ref else 1.4, zorder=3 + (m == ref))
        kpm = round(data.slice_kp_min(i), 6)
        if kpm not in drawn:
            drawn.add(kpm)
            kp_min_line(ax, data, i, zorder=5)
    v = float(data.coord("v_ratio")[iv])
    ax.set_title(v_title(v), loc="left", pad=3)
    share = float(np.mean(c == CAT_REF_ONLY))
    the = "beam" if models[ref] == "beam" else models[ref]
    ax.set_title(f"unstable on the {the} only: {100 * share:.1f} % of the chart", loc="right",
                 pad=3, fontsize=8.0, color="#a0410f" if share > 0 else "0.3")
    ax.set_label(f"compare:v_ratio={v:.12g}")


def _comparison_legend(fig: Figure, data: SweepData, order: list[int], labels: dict[int, str],
                       present: set[int]) -> None:
    """One legend below the axes: the regions in the left column, the lines in the right."""
    models, ref = data.models, order[0]
    fills = [CAT_STABLE, CAT_UNSTABLE_ALL, CAT_REF_ONLY] + [
        cat for cat in (CAT_REF_SOME, CAT_OTHERS_ONLY, CAT_MARGINAL) if cat in present]
    region_handles = [
        Patch(facecolor=COMPARE_FILLS[cat], edgecolor="0.4" if cat == CAT_STABLE else "none",
              lw=0.6, label=labels[cat]) for cat in fills]
    line_handles: list[Any] = [
        Line2D([], [], color=_model_colour(models, m), lw=1.6 if m == ref else 1.4,
               label=f"boundary, {_model_name(models[m])}") for m in order]
    if data.has_kp_min_line:
        line_handles.append(kp_min_handle())
    rows = max(len(region_handles), len(line_handles))

    def blank() -> Line2D:
        return Line2D([], [], ls="none", label=" ")

    handles = (region_handles + [blank() for _ in range(rows - len(region_handles))]
               + line_handles + [blank() for _ in range(rows - len(line_handles))])
    fig.legend(handles=handles, loc="outside lower center", ncols=2, handlelength=2.2,
               columnspacing=2.5)
    names = ", ".join(_model_name(models[m]) for m in order)
    fig.suptitle(f"Guideway models compared: {names}\n" + parameter_line(data))


# =========================================================================== any two axes


#: how ``--axes`` / ``--at`` may also spell the gains (the config's names)

def _is_log_uniform(c: Float) -> bool:
    c = np.asarray(c, dtype=float)
    if c.size < 3 or np.any(c <= 0) or not np.all(np.isfinite(c)):
        return False
    return is_uniform(np.log(c)) and c[-1] / c[0] > 20.0


def _log_edges(c: Float) -> Float:
    return np.exp(cell_edges(np.log(np.asarray(c, dtype=float))))


@dataclass(frozen=True)
class _ChartAxis:
    """A dimension of the file as an axis of `axes_figure`, in display units."""

    centres: Float  #: a text axis: positions 0, 1, ...
    edges: Float
    scale: str
    label: str
    uniform: bool
    factor: float  #: display value = SI value x factor
    categories: tuple[str, ...] = ()  #: tick labels of an axis of equal cells, one per value


def _chart_axis(data: SweepData, name: str) -> _ChartAxis:
    """A text coordinate, or a numeric one with at most `MAX_LABELLED_VALUES`
    values (a list such as ``v_ratio = [0.5, 1.3]``), gives equal cells labelled
    with the values; a finer grid a numeric axis (log-scaled if log-spaced)."""
    values = data.coord(name)
    pos = np.arange(values.size, dtype=float)
    cells = np.arange(values.size + 1, dtype=float) - 0.5
    if values.dtype == object:
        return _ChartAxis(pos, cells, "linear", _CATEGORY_LABELS.get(name, name), True, 1.0,
                          tuple(_model_name(str(v)) for v in values))
    ax = dim_axis(data, name)
    if values.size <= MAX_LABELLED_VALUES:
        return _ChartAxis(pos, cells, "linear", ax.label, True, ax.factor,
                          tuple(f"{v:.4g}" for v in ax.shown(values)))
    if _is_log_uniform(values):  # a log axis: the SI unit itself, decades as ticks
        unit = unit_label(ax.units)
        shown = np.asarray(values, dtype=float)
        return _ChartAxis(shown, _log_edges(shown), "log",
                          f"{ax.symbol} ({unit})" if unit else ax.symbol, False, 1.0)
    shown = ax.shown(values)
    return _ChartAxis(shown, cell_edges(shown), "linear", ax.label, is_uniform(shown), ax.factor)


def axes_figure(data: SweepData, x: str, y: str, at: Mapping[str, int] | None = None,
                field: str = "verdict") -> Figure:
    """``n_unstable`` (or the spectral abscissa) over any two dimensions ``x``, ``y`` of
    the file, every other dimension fixed at the grid index ``at[name]``.

    Grey where unstable, white where stable, marginal cells in orange (marked with
    a cross when few); ``v = c_cr`` dotted when the speed is an axis; on the gain
    plane itself the file's boundary and ``Kp = Kp_min``.  Text axes (the guideway
    model) are categorical; a log-spaced axis is drawn on a log scale.  The axes is
    labelled ``axes=<x>,<y>``.
    """
    if field not in FIELDS:
        raise OptionError(f"{opt('field')}: {field!r} is not one of {', '.join(FIELDS)}")
    at = dict(at or {})
    values = _axes_values(data, x, y, at, field)
    cx_, cy_ = _chart_axis(data, x), _chart_axis(data, y)
    fig = new_figure(6.0, 5.4)
    ax = fig.add_subplot()
    image = _draw_field(ax, values, cx_, cy_, field)
    _set_chart_axes(ax, cx_, cy_)
    handles: list[Any] = _verdict_handles(ax, values, cx_, cy_) if field == "verdict" else []
    _speed_lines(ax, data, (x, y), (cx_, cy_), handles)
    if {x, y} == {data.p.name, data.d.name} and not (cx_.categories or cy_.categories):
        i = data.slice_index(**{a: at[a] for a in data.outer_axes})
        handles += _gain_plane_lines(ax, data, i, x == data.d.name, (cx_, cy_, field))
    if field == "abscissa":
        _abscissa_bar(fig, ax, image, values, (cx_, cy_, handles))
    if handles:
        fig.legend(handles=handles, loc="outside lower center",
                   ncols=legend_columns(handles, 6.0), handlelength=2.2, columnspacing=1.4)
    ax.set_label(f"axes={x},{y}")
    fig.suptitle(_axes_title(data, x, y, at, field))
    return fig


def _axes_values(data: SweepData, x: str, y: str, at: dict[str, int],
                 field: str) -> NDArray[Any]:
    """The values to map (rows: ``y``, columns: ``x``); ``at`` gains the one-valued axes."""
    index: list[Any] = []
    for name in data.dims:
        if name in (x, y):
            index.append(slice(None))
        elif name in at:
            index.append(at[name])
        elif data.coord(name).size == 1:
            index.append(0)
            at[name] = 0
        else:
            raise OptionError(f"{opt('axes')} {x},{y}: fix {name} ({grid_text(data, name)}) "
                              f"with {opt('at')} {name}=VALUE")
    if field == "abscissa":
        if data.spectral_abscissa is None:
            raise OptionError(f"{data.source}: no spectral abscissa in this file (a verdicts-only "
                              f"sweep); use {opt('field')} verdict or rerun the sweep without "
                              f"{opt('verdicts_only')}")
        values = data.grid(data.spectral_abscissa)[tuple(index)]
    else:
        values = data.grid(data.n_unstable)[tuple(index)]
    dims_left = [d for d in data.dims if d in (x, y)]
    return values.T if dims_left != [y, x] else values


def _draw_field(ax: Axes, values: NDArray[Any], cx_: _ChartAxis, cy_: _ChartAxis,
                field: str) -> Any:
    """The verdict colours or the abscissa image; returns the image of the abscissa."""
    xe, ye = cx_.edges, cy_.edges
    uniform = cx_.uniform and cy_.uniform
    if field == "verdict":
        rgba = verdict_rgba(values)
        if uniform:
            ax.imshow(rgba, origin="lower", extent=(xe[0], xe[-1], ye[0], ye[-1]), aspect="auto",
                      interpolation="nearest", zorder=0)
        else:
            ax.pcolormesh(xe, ye, rgba, shading="flat", rasterized=True, zorder=0)
        return None
    norm = abscissa_norm(values)
    cmap = mpl.colormaps["RdBu_r"].with_extremes(bad=NO_DATA)
    masked = np.ma.masked_invalid(values)
    if uniform:
        return ax.imshow(masked, origin="lower", extent=(xe[0], xe[-1], ye[0], ye[-1]),
                         aspect="auto", cmap=cmap, norm=norm, interpolation="nearest", zorder=0)
    return ax.pcolormesh(xe, ye, masked, cmap=cmap, norm=norm, shading="flat", rasterized=True,
                         zorder=0)


def _set_chart_axes(ax: Axes, cx_: _ChartAxis, cy_: _ChartAxis) -> None:
    """Scales, limits, labels; categorical axes get one tick per value and white gaps."""
    ax.set_xscale(cx_.scale)
    ax.set_yscale(cy_.scale)
    ax.set_xlim(cx_.edges[0], cx_.edges[-1])
    ax.set_ylim(cy_.edges[0], cy_.edges[-1])
    for spec, axis in ((cx_, ax.xaxis), (cy_, ax.yaxis)):
        if spec.categories:
            axis.set_ticks(list(spec.centres), labels=list(spec.categories))
            axis.set_minor_locator(mpl.ticker.NullLocator())
            axis.set_tick_params(which="both", length=0)
            for k in range(1, spec.centres.size):  # the values as separate columns (rows)
                (ax.axvline if axis is ax.xaxis else ax.axhline)(k - 0.5, color="white", lw=2.5,
                                                                  zorder=2)
    ax.set_xlabel(cx_.label)
    ax.set_ylabel(cy_.label)


def _verdict_handles(ax: Axes, values: NDArray[Any], cx_: _ChartAxis,
                     cy_: _ChartAxis) -> list[Any]:
    handles: list[Any] = [
        Patch(facecolor=GREY, edgecolor="none", label=r"unstable ($n_\mathrm{unstable} > 0$)"),
        Patch(facecolor=STABLE, edgecolor="0.4", lw=0.6, label="stable"),
    ]
    marg = values < 0
    if marg.any():
        handles.append(Line2D([], [], color=MARGINAL, marker="s", ls="none", ms=6,
                              mec=MARGINAL, label=r"marginal ($n_\mathrm{unstable} = -1$)"))
        if marg.sum() <= MAX_MARGINAL_MARKERS:
            jj, kk = np.nonzero(marg)
            ax.plot(cx_.centres[kk], cy_.centres[jj], "x", color=MARGINAL, ms=3.5, mew=1.0,
                    zorder=4)
    return handles


def _speed_lines(ax: Axes, data: SweepData, names: tuple[str, str],
                 specs: tuple[_ChartAxis, _ChartAxis], handles: list[Any]) -> None:
    """``v = c_cr`` dotted on a numeric speed axis that spans it."""
    for name, spec, line in ((names[0], specs[0], ax.axvline), (names[1], specs[1], ax.axhline)):
        if (name == "v_ratio" and not spec.categories
                and data.coord(name)[0] <= 1.0 <= data.coord(name)[-1]):
            line(1.0, color="0.25", ls=(0, (1, 1.5)), lw=1.0, zorder=3)
            if not any(h.get_label() == r"$v = c_\mathrm{cr}$" for h in handles):
                handles.append(Line2D([], [], color="0.25", ls=(0, (1, 1.5)),
                                      label=r"$v = c_\mathrm{cr}$"))


def _gain_plane_lines(ax: Axes, data: SweepData, i: int, swap: bool,
                      chart: tuple[_ChartAxis, _ChartAxis, str]) -> list[Any]:
    """On the gain plane itself: slice ``i``'s boundary (verdicts only) and ``Kp_min``."""
    cx_, cy_, field = chart
    xe, ye = cx_.edges, cy_.edges
    handles: list[Any] = []
    b = data.boundaries.get(i)
    if b is not None and field == "verdict":
        bx, by = (b.kd, b.kp) if swap else (b.kp, b.kd)
        xr, yr = xe[-1] - xe[0], ye[-1] - ye[0]
        cx, cy = clip_polyline(bx * cx_.factor, by * cy_.factor,
                               (xe[0] - 0.05 * xr, xe[-1] + 0.05 * xr),
                               (ye[0] - 0.05 * yr, ye[-1] + 0.05 * yr))
        ax.plot(cx, cy, color="black", lw=1.0, zorder=3)
        handles.append(Line2D([], [], color="black", lw=1.0, label="D-decomposition boundary"))
    if data.has_kp_min_line:
        kpm = data.slice_kp_min(i) * (cy_.factor if swap else cx_.factor)
        (ax.axhline if swap else ax.axvline)(kpm, color="black", ls=(0, (4, 2.5)), lw=1.0,
                                             zorder=3)
        handles.append(kp_min_handle())
    return handles


def _abscissa_bar(fig: Figure, ax: Axes, image: Any, values: NDArray[Any],
                  rest: tuple[_ChartAxis, _ChartAxis, list[Any]]) -> None:
    """The colour bar, the zero contour and their legend entries."""
    cx_, cy_, handles = rest
    norm = image.norm
    cb = fig.colorbar(image, ax=ax, shrink=0.92, extend="both", aspect=30)
    cb.set_label(r"spectral abscissa $\max\,\mathrm{Re}\,s$ (1/s)")
    cb.set_ticks(list(two_sided_ticks(norm.vmin, norm.vmax)))
    cb.minorticks_off()
    finite = np.isfinite(values)
    if finite.any() and np.nanmin(values) < 0 < np.nanmax(values):
        ax.contour(cx_.centres, cy_.centres, np.where(finite, values, np.nan), levels=[0.0],
                   colors="black", linewidths=1.0, zorder=3)
        handles.insert(0, Line2D([], [], color="black", lw=1.0,
                                 label=r"zero contour ($\max\,\mathrm{Re}\,s = 0$)"))
    if not finite.all():
        handles.append(Patch(facecolor=NO_DATA, label="no eigenvalue located"))


def _axes_title(data: SweepData, x: str, y: str, at: Mapping[str, int], field: str) -> str:
    order = [*data.outer_axes, data.p.name, data.d.name]
    fixed = [value_text(data, d, data.coord(d)[at[d]]) for d in order if d not in (x, y)]
    what = "Linear stability" if field == "verdict" else "Spectral abscissa (red: unstable)"
    lines = [f"{what} over {_axis_symbol(data, x)} and {_axis_symbol(data, y)}"]
    if fixed:
        lines.append("at " + ",  ".join(fixed))
    lines.append(parameter_line(data))
    return "\n".join(line for line in lines if line)


def _axis_symbol(data: SweepData, name: str) -> str:
    if data.coord(name).dtype == object:
        return _CATEGORY_LABELS.get(name, name)
    return dim_axis(data, name).symbol


