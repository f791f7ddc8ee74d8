"""Charts of atlas files: outcome maps per speed and continuation bifurcation diagrams.

Outcome map (one panel per speed, ``Kp`` in kV/m across, ``Kd`` in kV s/m up): decays
white, limit cycles shaded by amplitude (mm, with a colour bar), collision dark red,
lost purple, unsettled hatched; the linear D-decomposition boundaries of the same file
and the line ``Kp = Kp_min`` on top.  Continuation files: amplitude and minimum gap
against the continued axis, up and down, with the linear Hopf points of that line.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..nonlinear.batch import OUTCOME_CODES

if TYPE_CHECKING:
    from ..results.atlas import AtlasResult

__all__ = ["atlas_figure", "plot_atlas"]

COLLISION = "#7f0000"
LOST = "#6a3d9a"
#: limit-cycle shading: light to dark blue-green, distinct from the collision red and lost purple
AMPLITUDE_CMAP = "YlGnBu"


def _nearest(values: np.ndarray, wanted: list[float] | None) -> list[int]:
    if not wanted:
        return list(range(values.size))
    return sorted({int(np.argmin(np.abs(values - w))) for w in wanted})


def _select(res: AtlasResult, arr: np.ndarray, s: int, at: dict[str, float] | None) -> np.ndarray:
    """The ``(Kd, Kp)`` (or ``(direction, ..., Kd, Kp)``) plane of speed index ``s``: every other
    axis at its first value or at the nearest value given in ``at``."""
    index: list[Any] = []
    for d in res.dims:
        if d == "v_ratio":
            index.append(s)
        elif d in ("Kd", "Kp", "direction"):
            index.append(slice(None))
        else:
            vals = res.axes[d]
            index.append(int(np.argmin(np.abs(vals - at[d]))) if at and d in at else 0)
    return arr[tuple(index)]


def _map_panel(ax: Any, res: AtlasResult, s: int, at: dict[str, float] | None) -> Any:
    import matplotlib.colors as mcolors

    kp = res.axes["Kp"] / 1e3
    kd = res.axes["Kd"] / 1e3
    out = _select(res, res.outcome, s, at)
    amp = _select(res, res.figures["amplitude"], s, at) * 1e3
    ext = _edges(kp), _edges(kd)
    solid = np.full(out.shape + (4,), 1.0)
    solid[out == OUTCOME_CODES["collision"]] = mcolors.to_rgba(COLLISION)
    solid[out == OUTCOME_CODES["lost"]] = mcolors.to_rgba(LOST)
    ax.pcolormesh(*ext, solid[..., 0], shading="flat", alpha=0)  # sets the extent
    ax.imshow(solid, origin="lower", aspect="auto", interpolation="nearest",
              extent=(ext[0][0], ext[0][-1], ext[1][0], ext[1][-1]))
    lc = np.where(out == OUTCOME_CODES["limit_cycle"], amp, np.nan)
    mesh = None
    if np.isfinite(lc).any():
        mesh = ax.pcolormesh(*ext, np.ma.masked_invalid(lc), cmap=_amplitude_cmap(), shading="flat")
    uns = np.where(out == OUTCOME_CODES["unsettled"], 1.0, np.nan)
    if np.isfinite(uns).any():
        ax.pcolor(*ext, np.ma.masked_invalid(uns), hatch="///", facecolor="none",
                  edgecolor="0.4", linewidth=0)
    flat = int(np.ravel_multi_index((s,) + (0,) * (res.kp_min.ndim - 1), res.kp_min.shape))
    _boundary(ax, res.boundaries[flat],
              res.criticality[flat] if flat < len(res.criticality) else None)
    kpm = float(np.ravel(res.kp_min)[s]) / 1e3
    ax.axvline(kpm, color="k", ls="--", lw=1.0, label="Kp = Kp_min")
    ax.set_xlim(ext[0][0], ext[0][-1])
    ax.set_ylim(ext[1][0], ext[1][-1])
    ax.set_xlabel("Kp (kV/m)")
    ax.set_ylabel("Kd (kV s/m)")
    ax.set_title(f"v = {res.axes['v_ratio'][s]:.3g} c_cr")
    return mesh


#: boundary style by Hopf criticality (docs/model.md section 11): super, sub, undetermined
CRITICALITY_STYLE = {-1: ("k", "-"), 1: ("#d62728", "--"), 0: ("0.55", ":")}


def _boundary(ax: Any, b: np.ndarray, crit: np.ndarray | None) -> None:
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


def _legend(fig: Any) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Patch(facecolor="white", edgecolor="k", label="decays"),
               Patch(facecolor="#41b6c4", label="limit cycle"),
               Patch(facecolor=COLLISION, label="collision"), Patch(facecolor=LOST, label="lost"),
               Patch(facecolor="white", edgecolor="0.4", hatch="///", label="unsettled"),
               Line2D([], [], color="k", label="boundary, super-critical Hopf"),
               Line2D([], [], color="#d62728", ls="--", label="boundary, sub-critical Hopf"),
               Line2D([], [], color="0.55", ls=":", label="boundary, criticality undetermined"),
               Line2D([], [], color="k", ls="--", lw=1.0, label="Kp = Kp_min")]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, frameon=False)


class _Cut(NamedTuple):
    """The continued line of a bifurcation diagram: slice ``s`` of ``res`` (offset axes
    fixed by ``at``), the continued ``axis`` and the ``other`` gain at its index ``j``."""

    res: AtlasResult
    s: int
    at: dict[str, float] | None
    axis: str
    other: str
    j: int


def _line(cut: _Cut, arr: np.ndarray, d: int) -> np.ndarray:
    """Values of ``arr`` along the continued axis in direction ``d``."""
    plane = _select(cut.res, arr, cut.s, cut.at)[d]
    return plane[cut.j, :] if cut.other == "Kd" else plane[:, cut.j]


def _normal_form(ax: Any, cut: _Cut) -> None:
    """The small-amplitude branch ``A = sqrt(-mu / ell)`` of docs/model.md section 11 next to each
    super-critical crossing of the continued line by a boundary (``ell`` of the nearest
    boundary sample, ``mu`` the spectral abscissa along the line); nothing for sub-critical
    crossings, which have no small stable branch."""
    res, s, axis, other, j = cut.res, cut.s, cut.axis, cut.other, cut.j
    flat = int(np.ravel_multi_index((s,) + (0,) * (res.kp_min.ndim - 1), res.kp_min.shape))
    ells = res.ell[flat] if flat < len(res.ell) else None
    b = res.boundaries[flat]
    if ells is None or not b.size:
        return
    fixed = float(res.axes[other][j])
    col = 0 if other == "Kp" else 1  # boundary column of the fixed gain
    g = b[:, col] - fixed
    cross = np.nonzero(np.isfinite(g[:-1]) & np.isfinite(g[1:]) & (np.sign(g[:-1]) != np.sign(g[1:])))[0]
    sa = res.spectral_abscissa[(s,) + (0,) * (res.spectral_abscissa.ndim - 3)]
    mu = sa[:, j] if axis == "Kd" else sa[j, :]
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


def _bifurcation(res: AtlasResult, s: int, at: dict[str, float] | None) -> Any:
    import matplotlib.pyplot as plt

    axis = str(res.continuation)
    other = "Kd" if axis == "Kp" else "Kp"
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    x = res.axes[axis] / 1e3
    j_other = int(np.argmin(np.abs(res.axes[other] - at[other]))) if at and other in at else 0
    cut = _Cut(res, s, at, axis, other, j_other)
    for d, (name, style) in enumerate(zip(("up", "down"), ("o-", "s--"), strict=True)):
        out = _line(cut, res.outcome, d)
        amp = np.where(out == OUTCOME_CODES["limit_cycle"],
                       _line(cut, res.figures["amplitude"], d), np.nan)
        amp = np.where(out == OUTCOME_CODES["decays"], 0.0, amp)
        gmin = _line(cut, res.figures["min_gap"], d)
        a1.plot(x, amp * 1e3, style, ms=3, label=f"{name}")
        a2.plot(x, gmin * 1e3, style, ms=3, label=f"{name}")
        col = out == OUTCOME_CODES["collision"]
        if col.any():
            a1.plot(x[col], np.zeros(col.sum()), "x", color=COLLISION, label=f"collision ({name})")
    # the linear Hopf point(s) on this line: where n_unstable changes along the axis
    n = np.ravel(res.n_unstable).reshape(res.n_unstable.shape)
    nplane = n[(s,) + (0,) * (n.ndim - 3)] if n.ndim > 2 else n
    line = nplane[:, j_other] if axis == "Kd" else nplane[j_other, :]
    for k in np.nonzero(np.diff(np.sign(line)) != 0)[0]:
        xh = 0.5 * (x[k] + x[k + 1])
        for a in (a1, a2):
            a.axvline(xh, color="k", ls=":", lw=1)
    _normal_form(a1, cut)
    a1.set_ylabel("cycle amplitude (mm)")
    a2.set_ylabel("minimum gap (mm)")
    unit = "kV s/m" if axis == "Kd" else "kV/m"
    a2.set_xlabel(f"{axis} ({unit})")
    oth = res.axes[other][j_other] / 1e3
    a1.set_title(f"continuation in {axis} at {other} = {oth:.3g}, v = {res.axes['v_ratio'][s]:.3g} c_cr "
                 "(dotted: linear stability change)")
    a1.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_atlas(res: AtlasResult, output: str | Path | None = None,
               speeds: list[float] | None = None, at: dict[str, float] | None = None) -> Any:
    """Draw ``res`` (module docstring); save to ``output`` if given; return the figure."""
    import matplotlib

    if output is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    idx = _nearest(res.axes["v_ratio"], speeds)
    if res.continuation:
        fig = _bifurcation(res, idx[0], at)
    else:
        ncol = min(3, len(idx))
        nrow = -(-len(idx) // ncol)
        fig, axs = plt.subplots(nrow, ncol, figsize=(5.6 * ncol, 4.6 * nrow + 0.8), squeeze=False,
                                layout="constrained")
        mesh = None
        for k, s in enumerate(idx):
            mesh = _map_panel(axs.flat[k], res, s, at) or mesh
        for k in range(len(idx), axs.size):
            axs.flat[k].set_visible(False)
        if mesh is not None:
            fig.colorbar(mesh, ax=list(axs.flat[: len(idx)]), label="limit-cycle amplitude (mm)")
        _legend(fig)
    if output is not None:  # never over its own result file; locked, atomic, full disk
        from ..results.files import write_safely

        fmt = Path(output).suffix.lstrip(".").lower() or "png"
        write_safely(output, lambda tmp: fig.savefig(tmp, format=fmt, dpi=120),
                     inputs={"the result file": res.path}, what="chart")
    return fig


def atlas_figure(path: str | Path, speeds: list[float | str] | None = None,
                 at: dict[str, float | str] | None = None) -> Any:
    """The chart of the atlas file ``path`` (``hlstab plot``): ``--speeds`` by v/c_cr
    (nearest), ``--at NAME=VALUE`` fixes an offset axis or, for a continuation, the other gain."""
    from ..errors import UserError
    from ..results.atlas import AtlasResult

    res = AtlasResult.from_hdf5(path)
    fixed: dict[str, float] = {}
    for name, value in (at or {}).items():
        key = {"kp": "Kp", "kd": "Kd"}.get(name, name)
        if key not in res.dims:
            raise UserError(f"--at: {name!r} is not an axis of {path} ({', '.join(res.dims)})")
        try:
            fixed[key] = float(value)
        except ValueError:
            raise UserError(f"--at: {name}={value!r} is not a number (SI, as in the file)") from None
    try:
        wanted = [float(v) for v in speeds] if speeds else None
    except ValueError:
        raise UserError(f"--speeds: {speeds!r} are not numbers (v/c_cr)") from None
    return plot_atlas(res, None, speeds=wanted, at=fixed)
