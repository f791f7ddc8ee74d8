"""Charts of atlas results: outcome maps per speed and continuation bifurcation diagrams.

Outcome map (one panel per speed, ``Kp`` in kV/m across, ``Kd`` in kV s/m up): decays
white, limit cycles shaded by amplitude (mm, with a colour bar), collision dark red,
lost purple, unsettled hatched; the linear D-decomposition boundaries and the line
``Kp = Kp_min`` of the same slice (the speed and every other outer axis as chosen) on
top.  Continuation results: amplitude and minimum gap against the continued axis, up
and down, with the linear Hopf points of that line.

Draws what it is handed: an atlas result read through the attributes of
`hlstab.results.atlas.AtlasResult` (``dims``, ``axes``, ``outer_dims``, ``outcome``,
``outcome_names``, ``figures``, ``n_unstable``, ``spectral_abscissa``, ``kp_min``,
``boundaries``, ``criticality``, ``ell``, ``continuation``, ``continued_dim``, and with
several magnets ``n_magnets`` and ``magnet``); builds a
``matplotlib.figure.Figure`` (no pyplot).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from matplotlib.figure import Figure

from .options import OptionError, opt

__all__ = ["CRITICALITY_STYLE", "atlas_figure", "draw_boundary", "plot_atlas"]

COLLISION = "#7f0000"
LOST = "#6a3d9a"
#: limit-cycle shading: light to dark blue-green, distinct from the collision red and lost purple
AMPLITUDE_CMAP = "YlGnBu"


def _nearest(values: np.ndarray, wanted: list[float] | None) -> list[int]:
    if not wanted:
        return list(range(values.size))
    return sorted({int(np.argmin(np.abs(values - w))) for w in wanted})


def _code(res: Any, name: str) -> int:
    """The outcome code of ``name`` in ``res`` (the names it hands over)."""
    return list(res.outcome_names).index(name)


def _index(res: Any, s: int, at: dict[str, float] | None) -> dict[str, int]:
    """The index of every dim that is not drawn: the speed ``s``, every other axis at the
    nearest value given in ``at`` or at its first value."""
    out: dict[str, int] = {}
    for d in res.dims:
        if d == "v_ratio":
            out[d] = s
        elif d not in ("kd", "kp", "direction"):
            vals = res.axes[d]
            out[d] = int(np.argmin(np.abs(vals - at[d]))) if at and d in at else 0
    return out


def _select(res: Any, arr: np.ndarray, s: int, at: dict[str, float] | None) -> np.ndarray:
    """The ``(kd, kp)`` (or ``(direction, kd, kp)``) plane of speed index ``s`` (`_index`)."""
    idx = _index(res, s, at)
    return arr[tuple(idx.get(d, slice(None)) for d in res.dims)]


class _Slice(NamedTuple):
    """The linear picture of the chosen slice: its flat index (into ``boundaries``), its
    index over the outer dims, the boundary, its criticality and ``ell``, ``Kp_min``."""

    flat: int
    outer: tuple[int, ...]
    boundary: np.ndarray
    criticality: np.ndarray | None
    ell: np.ndarray | None
    kp_min: float


def _slice(res: Any, s: int, at: dict[str, float] | None) -> _Slice:
    """The slice of speed ``s`` and of the outer axes chosen by ``at`` (not the first one)."""
    idx = _index(res, s, at)
    outer = tuple(idx[d] for d in res.outer_dims)
    flat = int(np.ravel_multi_index(outer, res.kp_min.shape)) if outer else 0
    crit = res.criticality[flat] if flat < len(res.criticality) else None
    ell = res.ell[flat] if flat < len(res.ell) else None
    return _Slice(flat, outer, res.boundaries[flat], crit, ell, float(res.kp_min[outer]))


def _map_panel(ax: Any, res: Any, s: int, at: dict[str, float] | None) -> Any:
    import matplotlib.colors as mcolors

    kp = res.axes["kp"] / 1e3
    kd = res.axes["kd"] / 1e3
    out = _select(res, res.outcome, s, at)
    amp = _select(res, res.figures["amplitude"], s, at) * 1e3
    ext = _edges(kp), _edges(kd)
    solid = np.full(out.shape + (4,), 1.0)
    solid[out == _code(res, "collision")] = mcolors.to_rgba(COLLISION)
    solid[out == _code(res, "lost")] = mcolors.to_rgba(LOST)
    ax.pcolormesh(*ext, solid[..., 0], shading="flat", alpha=0)  # sets the extent
    ax.imshow(solid, origin="lower", aspect="auto", interpolation="nearest",
              extent=(ext[0][0], ext[0][-1], ext[1][0], ext[1][-1]))
    lc = np.where(out == _code(res, "limit_cycle"), amp, np.nan)
    mesh = None
    if np.isfinite(lc).any():
        mesh = ax.pcolormesh(*ext, np.ma.masked_invalid(lc), cmap=_amplitude_cmap(), shading="flat")
    uns = np.where(out == _code(res, "unsettled"), 1.0, np.nan)
    if np.isfinite(uns).any():
        ax.pcolor(*ext, np.ma.masked_invalid(uns), hatch="///", facecolor="none",
                  edgecolor="0.4", linewidth=0)
    _mark_magnets(ax, res, s, at, (kp, kd))
    sl = _slice(res, s, at)
    draw_boundary(ax, sl.boundary, sl.criticality)
    ax.axvline(sl.kp_min / 1e3, color="k", ls="--", lw=1.0, label="Kp = Kp_min")
    ax.set_xlim(ext[0][0], ext[0][-1])
    ax.set_ylim(ext[1][0], ext[1][-1])
    ax.set_xlabel("Kp (kV/m)")
    ax.set_ylabel("Kd (kV s/m)")
    ax.set_title(_title(res, s, at))
    return mesh


#: most cells of an outcome map whose collision magnet is written in (beyond: too small to read)
MARKED_CELLS = 400


def _mark_magnets(ax: Any, res: Any, s: int, at: dict[str, float] | None,
                  gains: tuple[np.ndarray, np.ndarray]) -> None:
    """Several magnets: the number (from 1) of the magnet that collided or was lost, in its
    cell (maps of at most `MARKED_CELLS` cells)."""
    magnet = getattr(res, "magnet", None)
    if magnet is None:
        return
    m = _select(res, magnet, s, at)
    if m.size > MARKED_CELLS:
        return
    kp, kd = gains
    for j, i in zip(*np.nonzero(m >= 0), strict=True):
        ax.text(kp[i], kd[j], str(int(m[j, i]) + 1), ha="center", va="center", fontsize=7,
                color="white")


def _title(res: Any, s: int, at: dict[str, float] | None) -> str:
    """``v = 1.3 c_cr`` and the value of every other outer axis of the slice drawn (and the
    number of magnets where there are several)."""
    idx = _index(res, s, at)
    parts = [f"v = {res.axes['v_ratio'][s]:.3g} c_cr"]
    n = int(getattr(res, "n_magnets", 1))
    if n > 1:
        parts.insert(0, f"{n} magnets (digits: the one that collided or was lost)")
    parts += [f"{d} = {res.axes[d][idx[d]]:.4g}" for d in res.outer_dims if d != "v_ratio"]
    return ", ".join(parts)


#: boundary style by Hopf criticality (docs/model.md section 11): super, sub, undetermined
CRITICALITY_STYLE = {-1: ("k", "-"), 1: ("#d62728", "--"), 0: ("0.55", ":")}


def draw_boundary(ax: Any, b: np.ndarray, crit: np.ndarray | None) -> None:
    """The linear boundary: one black line, or by criticality (super-critical solid black,
    sub-critical dashed red, undetermined dotted grey) where the file has it."""
    if not b.size:
        return
    x, y = b[:, 0] / 1e3, b[:, 1] / 1e3
    if crit is None or crit.size != x.size:
        ax.plot(x, y, color="k", lw=1.2)
        return
    for code, (colour, ls) in CRITICALITY_STYLE.items():
        # the segment from a sample to the next is drawn when both have this criticality
        keep = (crit[:-1] == code) & (crit[1:] == code)
        seg_x = np.column_stack([x[:-1], x[1:], np.full(keep.size, np.nan)])[keep].ravel()
        seg_y = np.column_stack([y[:-1], y[1:], np.full(keep.size, np.nan)])[keep].ravel()
        if seg_x.size:
            ax.plot(seg_x, seg_y, color=colour, ls=ls, lw=1.4)


def _amplitude_cmap() -> Any:
    """The upper 70 % of YlGnBu: even the smallest cycle is visibly not white (decays)."""
    import matplotlib
    from matplotlib.colors import ListedColormap

    return ListedColormap(matplotlib.colormaps[AMPLITUDE_CMAP](np.linspace(0.3, 1.0, 256)))


def _edges(c: np.ndarray) -> np.ndarray:
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def _legend(fig: Any, criticality: bool = True) -> None:
    """The legend of the outcome maps; ``criticality``: the boundaries are drawn by Hopf
    criticality (else, several magnets, one black line whose criticality is not computed)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    lines = ([Line2D([], [], color="k", label="boundary, super-critical Hopf"),
              Line2D([], [], color="#d62728", ls="--", label="boundary, sub-critical Hopf"),
              Line2D([], [], color="0.55", ls=":", label="boundary, criticality undetermined")]
             if criticality else
             [Line2D([], [], color="k", lw=1.2, label="boundary (criticality not computed)")])
    handles = [Patch(facecolor="white", edgecolor="k", label="decays"),
               Patch(facecolor="#41b6c4", label="limit cycle"),
               Patch(facecolor=COLLISION, label="collision"), Patch(facecolor=LOST, label="lost"),
               Patch(facecolor="white", edgecolor="0.4", hatch="///", label="unsettled"),
               *lines,
               Line2D([], [], color="k", ls="--", lw=1.0, label="Kp = Kp_min")]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, frameon=False)


class _Cut(NamedTuple):
    """The continued line of a bifurcation diagram: slice ``s`` of ``res`` (offset axes
    fixed by ``at``), the continued ``axis`` and the ``other`` gain at its index ``j``."""

    res: Any
    s: int
    at: dict[str, float] | None
    axis: str
    other: str
    j: int


def _line(cut: _Cut, arr: np.ndarray, d: int) -> np.ndarray:
    """Values of ``arr`` along the continued axis in direction ``d``."""
    plane = _select(cut.res, arr, cut.s, cut.at)[d]
    return plane[cut.j, :] if cut.other == "kd" else plane[:, cut.j]


def _normal_form(ax: Any, cut: _Cut) -> None:
    """The small-amplitude branch ``A = sqrt(-mu / ell)`` of docs/model.md section 11 next to each
    super-critical crossing of the continued line by a boundary (``ell`` of the nearest
    boundary sample, ``mu`` the spectral abscissa along the line); nothing for sub-critical
    crossings, which have no small stable branch."""
    res, axis, other, j = cut.res, cut.axis, cut.other, cut.j
    sl = _slice(res, cut.s, cut.at)
    ells, b = sl.ell, sl.boundary
    if ells is None or not b.size:
        return
    fixed = float(res.axes[other][j])
    col = 0 if other == "kp" else 1  # boundary column of the fixed gain
    g = b[:, col] - fixed
    cross = np.nonzero(np.isfinite(g[:-1]) & np.isfinite(g[1:]) & (np.sign(g[:-1]) != np.sign(g[1:])))[0]
    sa = res.spectral_abscissa[sl.outer]
    mu = sa[:, j] if axis == "kd" else sa[j, :]
    x = res.axes[axis]
    drawn = False
    for k in cross:
        ell = float(ells[k]) if np.isfinite(ells[k]) else np.nan
        if not ell < 0:
            continue
        t = g[k] / (g[k] - g[k + 1])
        xh = b[k, 1 - col] + t * (b[k + 1, 1 - col] - b[k, 1 - col])
        near = (np.abs(x - xh) <= 0.15 * (x[-1] - x[0] + 1e-300)) & (mu > 0)
        if near.any():
            amp = np.sqrt(-mu[near] / ell)
            ax.plot(x[near] / 1e3, amp * 1e3, color="0.3", ls="-.", lw=1,
                    label=None if drawn else "sqrt(-mu/ell) (Hopf normal form)")
            drawn = True


def _bifurcation(res: Any, s: int, at: dict[str, float] | None) -> Figure:
    axis = str(res.continued_dim)
    other = "kd" if axis == "kp" else "kp"
    fig = Figure(figsize=(7, 6), layout="constrained")
    a1, a2 = fig.subplots(2, 1, sharex=True)
    x = res.axes[axis] / 1e3
    j_other = int(np.argmin(np.abs(res.axes[other] - at[other]))) if at and other in at else 0
    cut = _Cut(res, s, at, axis, other, j_other)
    for d, (name, style) in enumerate(zip(("up", "down"), ("o-", "s--"), strict=True)):
        out = _line(cut, res.outcome, d)
        amp = np.where(out == _code(res, "limit_cycle"), _line(cut, res.figures["amplitude"], d), np.nan)
        amp = np.where(out == _code(res, "decays"), 0.0, amp)
        gmin = _line(cut, res.figures["min_gap"], d)
        a1.plot(x, amp * 1e3, style, ms=3, label=f"{name}")
        a2.plot(x, gmin * 1e3, style, ms=3, label=f"{name}")
        col = out == _code(res, "collision")
        if col.any():
            a1.plot(x[col], np.zeros(col.sum()), "x", color=COLLISION, label=f"collision ({name})")
    # the linear Hopf point(s) on this line, of this slice: where n_unstable changes along the axis
    nplane = res.n_unstable[_slice(res, s, at).outer]
    line = nplane[:, j_other] if axis == "kd" else nplane[j_other, :]
    for k in np.nonzero(np.diff(np.sign(line)) != 0)[0]:
        xh = 0.5 * (x[k] + x[k + 1])
        for a in (a1, a2):
            a.axvline(xh, color="k", ls=":", lw=1)
    _normal_form(a1, cut)
    a1.set_ylabel("cycle amplitude (mm)")
    a2.set_ylabel("minimum gap (mm)")
    label = {"kp": ("Kp", "kV/m"), "kd": ("Kd", "kV s/m")}
    a2.set_xlabel(f"{label[axis][0]} ({label[axis][1]})")
    oth = res.axes[other][j_other] / 1e3
    a1.set_title(f"continuation in {label[axis][0]} at {label[other][0]} = {oth:.3g} "
                 f"{label[other][1]}, {_title(res, s, at)} (dotted: linear stability change)",
                 fontsize=9)
    a1.legend(fontsize=8)
    return fig


def plot_atlas(res: Any, speeds: list[float] | None = None,
               at: dict[str, float] | None = None) -> Figure:
    """The chart of the atlas result ``res`` (module docstring) at the speeds ``speeds``
    (v/c_cr, nearest; default all) and the other axes fixed by ``at`` (``{dim: value}``,
    SI, nearest; default their first values)."""
    idx = _nearest(res.axes["v_ratio"], speeds)
    if res.continuation:
        return _bifurcation(res, idx[0], at)
    ncol = min(3, len(idx))
    nrow = -(-len(idx) // ncol)
    fig = Figure(figsize=(5.6 * ncol, 4.6 * nrow + 0.8), layout="constrained")
    axs = fig.subplots(nrow, ncol, squeeze=False)
    mesh = None
    for k, s in enumerate(idx):
        mesh = _map_panel(axs.flat[k], res, s, at) or mesh
    for k in range(len(idx), axs.size):
        axs.flat[k].set_visible(False)
    if mesh is not None:
        fig.colorbar(mesh, ax=list(axs.flat[: len(idx)]), label="limit-cycle amplitude (mm)")
    _legend(fig, any(c is not None for c in res.criticality) or int(getattr(res, "n_magnets", 1)) == 1)
    return fig


def atlas_figure(res: Any, speeds: list[float | str] | float | str | None = None,
                 at: dict[str, float | str] | None = None) -> Figure:
    """The chart of an atlas result (``hlstab plot``, ``AtlasResult.plot``): ``speeds`` by
    v/c_cr (nearest), ``at`` ``{NAME: VALUE}`` fixes any other axis (SI, nearest: a
    parameter axis, an offset or, for a continuation, the other gain).  Wrong options raise
    `OptionError` naming them."""
    fixed: dict[str, float] = {}
    for name, value in (at or {}).items():
        key = {"Kp": "kp", "Kd": "kd"}.get(name, name)
        if key not in res.dims or key in ("v_ratio", "direction"):
            hint = f"; choose speeds with {opt('speeds')}" if key == "v_ratio" else ""
            raise OptionError(f"{opt('at')}: {name!r} is not an axis to fix of "
                              f"{res.path or 'this atlas'} ({', '.join(res.dims)}){hint}")
        if key in ("kp", "kd") and (not res.continuation or key == res.continued_dim):
            raise OptionError(f"{opt('at')}: {name}: this chart draws every {key} (an outcome "
                              "map spans both gains; a continuation fixes the other gain only)")
        try:
            fixed[key] = float(value)
        except (TypeError, ValueError):
            raise OptionError(f"{opt('at')}: {name}={value!r} is not a number (SI, as in the "
                              "file)") from None
    if speeds is not None and not isinstance(speeds, list | tuple):
        speeds = [speeds]
    try:
        wanted = [float(v) for item in speeds for v in str(item).split(",")] if speeds else None
    except ValueError:
        raise OptionError(f"{opt('speeds')}: {speeds!r} are not numbers (v/c_cr)") from None
    return plot_atlas(res, speeds=wanted, at=fixed)
