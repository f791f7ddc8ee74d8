"""Drawing pieces shared by the sweep charts: cells of a gain plane, verdict colours,
boundary curves clipped to the chart, the ``Kp = Kp_min`` line, title parameters."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import to_rgba
from numpy.typing import NDArray

from .data import SweepData
from .style import GREY, MARGINAL, STABLE, shown_axis, unit_label

__all__ = ["CURVE_STYLES", "clip_polyline", "curve_style", "draw_boundary_by_curve"]

Float = NDArray[np.float64]


def clip_polyline(
    x: Float, y: Float, xlim: tuple[float, float], ylim: tuple[float, float]
) -> tuple[Float, Float]:
    """The polyline ``(x, y)`` clipped to the box ``xlim x ylim``, pieces split by NaN.

    Segments that leave the box end on its edge (exact straight-line clipping,
    Liang-Barsky), so a curve that runs far outside the chart is drawn
    identically inside it without sending huge coordinates to the renderer.
    NaN in the input separates pieces.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.size < 2:
        return np.empty(0), np.empty(0)
    x0, x1, y0, y1 = x[:-1], x[1:], y[:-1], y[1:]
    dx, dy = x1 - x0, y1 - y0
    t0 = np.zeros(dx.shape)
    t1 = np.ones(dx.shape)
    ok = np.isfinite(x0) & np.isfinite(x1) & np.isfinite(y0) & np.isfinite(y1)
    with np.errstate(divide="ignore", invalid="ignore"):
        sides = ((-dx, x0 - xlim[0]), (dx, xlim[1] - x0), (-dy, y0 - ylim[0]), (dy, ylim[1] - y0))
        for p, q in sides:
            par = p == 0
            ok &= ~(par & (q < 0))
            r = q / p
            enter = ~par & (p < 0)
            leave = ~par & (p > 0)
            t0 = np.where(enter, np.maximum(t0, r), t0)
            t1 = np.where(leave, np.minimum(t1, r), t1)
    ok &= t0 <= t1
    n = dx.size
    # slots per segment: [separator, start point, end point]
    px = np.full((n, 3), np.nan)
    py = np.full((n, 3), np.nan)
    px[:, 1], py[:, 1] = x0 + t0 * dx, y0 + t0 * dy
    px[:, 2], py[:, 2] = x0 + t1 * dx, y0 + t1 * dy
    prev_joined = np.zeros(n, dtype=bool)
    prev_joined[1:] = ok[:-1] & (t1[:-1] >= 1.0) & (t0[1:] <= 0.0)
    keep = np.zeros((n, 3), dtype=bool)
    keep[:, 0] = ok & ~prev_joined
    keep[:, 1] = ok & ~prev_joined
    keep[:, 2] = ok
    keep[int(np.argmax(ok)), 0] = False  # no separator before the first piece
    return px[keep], py[keep]


def cell_edges(c: Float) -> Float:
    """Cell edges around the centres ``c`` (midpoints; half a step beyond the ends)."""
    c = np.asarray(c, dtype=float)
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def is_uniform(c: Float) -> bool:
    d = np.diff(c)
    return bool(np.allclose(d, d[0], rtol=1e-6, atol=0.0))


def draw_cells(ax: Axes, data: SweepData, rgba: NDArray[np.float64], **kw: Any) -> None:
    """Draw an image of cells centred on the grid points (in the axes' display units)."""
    x, y = shown_axis(data.p).shown(data.kp), shown_axis(data.d).shown(data.kd)
    if is_uniform(x) and is_uniform(y):
        ex, ey = cell_edges(x), cell_edges(y)
        ax.imshow(
            rgba, origin="lower", extent=(ex[0], ex[-1], ey[0], ey[-1]), aspect="auto",
            interpolation="nearest", **kw,
        )
    else:
        ax.pcolormesh(cell_edges(x), cell_edges(y), rgba, shading="flat", rasterized=True, **kw)


def verdict_rgba(n: NDArray[np.int8]) -> NDArray[np.float64]:
    """White where stable, grey where ``n_unstable > 0``, the marginal colour where -1."""
    out = np.empty(n.shape + (4,))
    out[...] = to_rgba(STABLE)
    out[n > 0] = to_rgba(GREY)
    out[n < 0] = to_rgba(MARGINAL)
    return out


INTERFACES = {"spring": "spring-dashpot contact", "mass": "rigid contact (moving mass)"}


def parameter_line(data: SweepData) -> str:
    """The file-wide parameters for a chart's title (a swept parameter is not file-wide)."""
    swept = set(data.params[0]) if data.params else set()
    parts = []
    if "guideway_model" not in swept:  # the model of every slice (docs/model.md section 5)
        parts.append(data.guideway_text)
    if data.interface == "ems":
        if "R" not in swept:
            parts.append(rf"$R$ = {data.R:g} $\Omega$")
        kp_mins = [data.slice_kp_min(i) for i in range(data.v_ratio.size)]
        if kp_mins and np.allclose(kp_mins, kp_mins[0], rtol=1e-9, atol=0.0):
            parts.append(rf"$K_{{p,\min}}$ = {kp_mins[0] / 1e3:.3g} kV/m")
    else:
        parts.append(INTERFACES.get(data.interface, data.interface))
    if not swept & {"EI", "rho", "k_d"}:
        parts.append(rf"$c_\mathrm{{cr}}$ = {data.c_cr:.0f} m/s")
    dims = {d.lower() for d in data.dims}
    given = {k: v for k, v in getattr(data, "overrides", {}).items() if k.lower() not in dims}
    if given:  # what the call changed (hlstab.stability_map's overrides that are no axis)
        parts.append("set: " + ", ".join(f"{k} = {v}" for k, v in given.items()))
    return ",  ".join(parts)


def gain_axes(ax: Axes, data: SweepData, left: bool, bottom: bool) -> None:
    ax.set_xlim(*shown_axis(data.p).shown([data.kp[0], data.kp[-1]]))
    ax.set_ylim(*shown_axis(data.d).shown([data.kd[0], data.kd[-1]]))
    if left:
        ax.set_ylabel(shown_axis(data.d).label)
    else:
        ax.tick_params(labelleft=False)
    if bottom:
        ax.set_xlabel(shown_axis(data.p).label)
    else:
        ax.tick_params(labelbottom=False)


def kp_min_line(ax: Axes, data: SweepData, i: int, **kw: Any) -> None:
    """The ``omega = 0`` boundary ``Kp = Kp_min`` of slice ``i`` (dashed); several magnets:
    one line per distinct ``Kp_min,n`` (docs/model.md section 14)."""
    if not data.has_kp_min_line:
        return
    values = [data.slice_kp_min(i)]
    if getattr(data, "n_magnets", 1) > 1:
        values = sorted({round(float(k), 6) for k in data.magnet_kp_mins(i)})
    for kpm in values:
        ax.axvline(float(shown_axis(data.p).shown(kpm)), color="black", ls=(0, (4, 2.5)),
                   lw=1.0, **kw)


def draw_boundary(ax: Axes, data: SweepData, b: Any, **kw: Any) -> None:
    """The boundary curve clipped to (a margin around) the chart window."""
    x0, x1 = shown_axis(data.p).shown([data.kp[0], data.kp[-1]])
    y0, y1 = shown_axis(data.d).shown([data.kd[0], data.kd[-1]])
    xr, yr = x1 - x0, y1 - y0
    xlim = (x0 - 0.05 * xr, x1 + 0.05 * xr)
    ylim = (y0 - 0.05 * yr, y1 + 0.05 * yr)
    x, y = clip_polyline(shown_axis(data.p).shown(b.kp), shown_axis(data.d).shown(b.kd), xlim, ylim)
    if x.size:
        ax.plot(x, y, solid_capstyle="round", **kw)



#: the styles of the N boundary curves of several magnets (the file's curve index 0, 1, ...;
#: docs/model.md section 14), cycled beyond four
CURVE_STYLES: tuple[dict[str, Any], ...] = (
    {"color": "black", "ls": "-", "lw": 1.0},
    {"color": "#009e73", "ls": (0, (5.0, 2.0)), "lw": 1.3},
    {"color": "#cc79a7", "ls": (0, (5.0, 1.5, 1.2, 1.5)), "lw": 1.3},
    {"color": "#e69f00", "ls": (0, (1.2, 1.5)), "lw": 1.5},
)


def curve_style(j: int) -> dict[str, Any]:
    """The line style of curve ``j`` of several magnets."""
    return dict(CURVE_STYLES[j % len(CURVE_STYLES)])


def draw_boundary_by_curve(ax: Axes, data: SweepData, b: Any, **kw: Any) -> set[int]:
    """The ``N`` curves of a boundary of several magnets (the file's ``curve`` index), one
    style each (`CURVE_STYLES`; ``kw`` overrides, e.g. a colour per speed); the lines of
    curve ``j`` have ``gid = "boundary-j"``.  Returns the curves drawn."""
    curve = np.asarray(b.extra["curve"].data, dtype=int)
    drawn: set[int] = set()
    for j in np.unique(curve[curve >= 0]).tolist():
        keep = curve == j
        part = replace(b, kp=np.where(keep, b.kp, np.nan), kd=np.where(keep, b.kd, np.nan), extra={})
        draw_boundary(ax, data, part, zorder=3, gid=f"boundary-{j}", **{**curve_style(j), **kw})
        drawn.add(int(j))
    if "criticality" in b.extra:  # the sub-critical parts under a halo, the Bautin points
        crit = np.asarray(b.extra["criticality"].data, dtype=int)
        sub = crit == 1
        sub[1:] |= (crit[1:] != 1) & (crit[:-1] == 1) & (curve[1:] == curve[:-1])
        if sub.any():
            halo = replace(b, kp=np.where(sub, b.kp, np.nan), kd=np.where(sub, b.kd, np.nan), extra={})
            draw_boundary(ax, data, halo, zorder=2, gid="subcritical", color=SUBCRITICAL, lw=5.0,
                          alpha=0.35)
        draw_bautin_points(ax, data, b)
    return drawn


#: the sub-critical parts of a boundary: dashed, in a colour apart from black, grey and orange
SUBCRITICAL = "#0072b2"
#: line styles by Hopf criticality (-1 super, +1 sub, 0 undetermined; docs/model.md section 11)
CRITICALITY_STYLE: dict[int, dict[str, Any]] = {
    -1: {"color": "black", "ls": "-", "lw": 1.0},
    1: {"color": SUBCRITICAL, "ls": (0, (3.5, 2.0)), "lw": 1.4},
    0: {"color": "0.45", "ls": "-", "lw": 0.7},
}


def draw_boundary_by_criticality(ax: Axes, data: SweepData, b: Any) -> set[int]:
    """The boundary drawn per criticality (the file's ``criticality`` along the curve) and its
    Bautin points; returns the criticalities drawn (and 2 if Bautin points were marked).
    The curve's lines have ``gid = "boundary"``, the markers ``gid = "bautin"``."""
    crit = np.asarray(b.extra["criticality"].data, dtype=int)
    drawn: set[int] = set()
    for c, style in CRITICALITY_STYLE.items():
        keep = crit == c
        keep[1:] |= (crit[1:] != c) & (crit[:-1] == c)  # reach the next sample: no gaps
        if not keep.any():
            continue
        kp = np.where(keep, b.kp, np.nan)
        kd = np.where(keep, b.kd, np.nan)
        part = replace(b, kp=kp, kd=kd, extra={})
        draw_boundary(ax, data, part, zorder=3, gid="boundary", **style)
        drawn.add(c)
    if draw_bautin_points(ax, data, b):
        drawn.add(2)
    return drawn


def draw_bautin_points(ax: Axes, data: SweepData, b: Any) -> bool:
    """The boundary's Bautin points inside the chart (``gid = "bautin"``); True if any."""
    if "bautin_kp" in b.extra and b.extra["bautin_kp"].data.size:
        x = shown_axis(data.p).shown(b.extra["bautin_kp"].data)
        y = shown_axis(data.d).shown(b.extra["bautin_kd"].data)
        inside = ((x >= min(shown_axis(data.p).shown([data.kp[0], data.kp[-1]])))
                  & (x <= max(shown_axis(data.p).shown([data.kp[0], data.kp[-1]])))
                  & (y >= min(shown_axis(data.d).shown([data.kd[0], data.kd[-1]])))
                  & (y <= max(shown_axis(data.d).shown([data.kd[0], data.kd[-1]]))))
        if inside.any():
            ax.plot(x[inside], y[inside], "D", color="#d55e00", mec="black", mew=0.6, ms=4.5,
                    zorder=5, clip_on=True, gid="bautin")
            return True
    return False


def param_text(data: SweepData, i: int) -> str:
    """``"R = 4 ohm, ..."`` for the swept parameters of slice ``i`` ('' if none)."""
    if not data.params:
        return ""
    parts = []
    for name, value in data.params[i].items():
        if isinstance(value, str):
            parts.append(f"{value} guideway" if name == "guideway_model" else f"{name} = {value}")
            continue
        sym = f"${name}$" if len(name) <= 3 else name
        unit = unit_label(data.param_units.get(name, ""))
        parts.append(f"{sym} = {value:.4g}" + (f" {unit}" if unit else ""))
    return ", ".join(parts)


def slice_label(data: SweepData, i: int) -> str:
    """The label of slice ``i``'s axes (``v_ratio=0.5``; the parameters appended)."""
    extra = "".join(f",{k}={v}" if isinstance(v, str) else f",{k}={v:.12g}"
                    for k, v in (data.params[i] if data.params else {}).items())
    return f"v_ratio={data.v_ratio[i]:.12g}{extra}"
