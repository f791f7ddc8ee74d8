"""Charts of periodic-orbit branches (docs/model.md section 13): the bifurcation diagram
(amplitude and minimum gap against the continued parameter, stable solid, unstable
dashed, special points marked and named, the linear Hopf points, optionally the atlas'
settled cycles on top), the multipliers of one point in the complex plane with the unit
circle, and one period of the orbit (gap, current, force) at that point.

With fold curves (``hlstab cycles --fold-curve``) a third column: the fold curve in the
gain plane with the Hopf boundary under it and the bistable band hatched, and the cycle's
amplitude along it.

Draws what it is handed: a result with the attributes of `hlstab.results.cycles`
(``dim``, ``branches`` with ``columns``, ``stability``, ``multipliers``, ``orbit_*``,
``special``, ``hopf``; ``fold_curves`` and ``fold_lines()``); no physics, no pyplot.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

__all__ = ["AXIS_LABELS", "axis_label", "cycles_figure", "fold_overlay", "fold_panels"]

AXIS_LABELS = {"kd": ("Kd [kV s/m]", 1e-3), "kp": ("Kp [kV/m]", 1e-3), "v_ratio": ("v / c_cr", 1.0)}


def axis_label(dim: str) -> tuple[str, float]:
    """The label and the factor from SI of the continued parameter (a gain, the speed or a
    physical [sweep] axis from the parameter table)."""
    from ..config.parameters import find

    if dim in AXIS_LABELS:
        return AXIS_LABELS[dim]
    row = find(dim)
    unit = (row.user_unit or row.unit).replace("*", " ") if row is not None else ""
    return (f"{dim} [{unit}]" if unit not in ("", "1") else dim), (row.user_factor if row else 1.0)


#: line style by stability (1 stable, 0 unstable, -1 marginal: not decided by the multipliers)
LINES = {1: "-", 0: "--", -1: ":"}
MARKERS = {"hopf": ("o", "black"), "fold": ("s", "tab:red"), "period_doubling": ("D", "tab:purple"),
           "neimark_sacker": ("^", "tab:orange"), "branch_point": ("x", "tab:brown"),
           "clamp_onset": ("v", "tab:blue"), "grazing": ("*", "tab:red")}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of the runs of equal values of ``mask``."""
    if mask.size == 0:
        return []
    cut = np.nonzero(np.diff(mask.astype(int)))[0] + 1
    edges = np.concatenate([[0], cut, [mask.size]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def _diagram(ax: Any, res: Any, key: str, label: str, atlas: dict[str, Any] | None) -> None:
    dim = res.dim
    xl, xs = axis_label(dim)
    for i, b in enumerate(res.branches):
        x = b.columns[dim] * xs
        y = b.columns[key] * 1e3
        st = np.asarray(b.stability)
        for a, e in _runs(st):
            # overlap one point so that the line is continuous across a change
            sl = slice(max(a - 1, 0), e)
            ax.plot(x[sl], y[sl], LINES[int(st[a])], color=f"C{i % 10}", lw=1.6)
        placed: list[float] = []
        span = float(np.ptp(x)) if x.size else 1.0
        for s in b.special:
            mk, col = MARKERS.get(s["kind"], ("o", "grey"))
            near = sum(abs(s[dim] * xs - p0) < 0.02 * max(span, 1e-12) for p0 in placed)
            placed.append(s[dim] * xs)
            j = int(np.clip(s.get("index", 0), 0, max(len(b) - 1, 0)))
            if key == "amplitude":
                yv = s["amplitude"] * 1e3
            elif s["kind"] == "hopf":
                yv = b.columns["mean_gap"][0] * 1e3 if len(b) else np.nan
            else:  # the branch point just before it (the file keeps the special point's A, T)
                yv = b.columns[key][j] * 1e3 if len(b) else np.nan
            ax.plot([s[dim] * xs], [yv], mk, color=col, ms=7, mfc="none" if mk != "x" else col)
            ax.annotate(s["kind"].replace("_", " "), (s[dim] * xs, yv), textcoords="offset points",
                        xytext=(4, 4 + 9 * near), fontsize=7, color=col)
    if atlas is not None and key in atlas:
        ax.plot(np.asarray(atlas[dim]) * xs, np.asarray(atlas[key]) * 1e3, ".", color="0.3",
                ms=5, label="atlas: settled cycles")
        ax.legend(loc="best", fontsize=7)
    ax.set_xlabel(xl)
    ax.set_ylabel(label)
    ax.grid(True, alpha=0.3)


def cycles_figure(res: Any, branch: int = 0, point: int | None = None,
                  atlas: dict[str, Any] | None = None) -> Figure:
    """Bifurcation diagram (amplitude, minimum gap), the multipliers and one period of the
    orbit at ``point`` of ``branch`` (default: the branch's last point). ``atlas``: arrays
    ``{dim, "amplitude", "min_gap"}`` of settled cycles to draw on top."""
    folds = bool(getattr(res, "fold_curves", None))
    fig = Figure(figsize=(16, 7.5) if folds else (11, 7.5), layout="constrained")
    axs = fig.subplots(2, 3 if folds else 2)
    if folds:  # the fold curve in its own panels (right column)
        fold_panels(axs[:, 2], res)
    _diagram(axs[0, 0], res, "amplitude", "gap amplitude [mm]", atlas)
    _diagram(axs[1, 0], res, "min_gap", "minimum gap [mm]", atlas)
    axs[0, 0].set_title("periodic orbits: stable solid, unstable dashed, marginal dotted",
                        fontsize=9)
    if not res.branches or len(res.branches[min(branch, len(res.branches) - 1)]) == 0:
        for a in axs[:, 1]:
            a.text(0.5, 0.5, "no branch point", ha="center", transform=a.transAxes)
        return fig
    b = res.branches[min(branch, len(res.branches) - 1)]
    k = len(b) - 1 if point is None else int(np.clip(point, 0, len(b) - 1))
    dim = res.dim
    xl, xs = axis_label(dim)
    for a in axs[:, 0]:
        a.axvline(b.columns[dim][k] * xs, color="0.6", lw=0.8, ls=":")
    mu = b.multipliers[k][np.isfinite(b.multipliers[k])]
    ax = axs[0, 1]
    th = np.linspace(0, 2 * np.pi, 361)
    ax.plot(np.cos(th), np.sin(th), color="0.5", lw=0.8)
    ax.plot(mu.real, mu.imag, "o", color="C3", mfc="none")
    r = max(1.2, float(np.max(np.abs(mu))) * 1.1 if mu.size else 1.2)
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_aspect("equal")
    ax.set_title(f"Floquet multipliers at {xl.split(' ')[0]} = {b.columns[dim][k] * xs:.4g} "
                 f"({ {1: 'stable', 0: 'unstable', -1: 'marginal'}[int(b.stability[k])]})",
                 fontsize=9)
    ax.grid(True, alpha=0.3)
    ax = axs[1, 1]
    T = b.columns["period"][k]
    t = np.arange(b.orbit_gap.shape[1]) / b.orbit_gap.shape[1] * T * 1e3
    ax.plot(t, b.orbit_gap[k] * 1e3, color="C0", label="gap [mm]")
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("gap [mm]", color="C0")
    ax2 = ax.twinx()
    ax2.plot(t, b.orbit_force[k] * 1e-3, color="C1", label="force [kN]")
    ax2.plot(t, b.orbit_current[k], color="C2", label="current [A]")
    ax2.set_ylabel("force [kN], current [A]")
    ax2.legend(loc="upper right", fontsize=7)
    ax.set_title(f"one period: A = {b.columns['amplitude'][k] * 1e3:.3f} mm, T = {T * 1e3:.2f} ms",
                 fontsize=9)
    return fig


def fold_overlay(ax: Any, kp: np.ndarray, kd: np.ndarray, label: str = "fold of cycles",
                 kd_hopf: np.ndarray | None = None) -> None:
    """Draw a fold curve (V/m, V s/m) on a gain-plane axes in kV/m and kV s/m (its points
    marked, so that a single fold shows too); with ``kd_hopf`` (the Hopf boundary's ``Kd``
    at each ``kp``) the bistable band between them hatched."""
    kp, kd = np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)
    ax.plot(kp * 1e-3, kd * 1e-3, "-o", color="tab:red", lw=1.5, ms=3.5 if kp.size < 30 else 1.5,
            label=label)
    if kd_hopf is not None and np.isfinite(kd_hopf).any():
        h = np.asarray(kd_hopf, dtype=float)
        ax.fill_between(kp * 1e-3, h * 1e-3, kd * 1e-3, where=np.isfinite(h), facecolor="none",
                        edgecolor="tab:red", hatch="////", lw=0.0, alpha=0.6,
                        label="bistable: stable, not safe", gid="bistable band")


def fold_panels(axs: Any, res: Any) -> None:
    """The fold curves of ``res`` (``fold_lines()``, ``fold_curves``): in ``axs[0]`` in the
    gain plane with the Hopf boundary under them and the band, in ``axs[1]`` the cycle's
    amplitude at the fold against ``Kp``."""
    ax, ax2 = axs
    for v, kp, kd, kd_hopf in res.fold_lines():
        fold_overlay(ax, kp, kd, label=f"fold of cycles, v/c_cr = {v:.4g}", kd_hopf=kd_hopf)
        ax.plot(kp * 1e-3, kd_hopf * 1e-3, color="k", lw=1.2, label="Hopf boundary (linear)")
    for i, c in enumerate(res.fold_curves):
        col = c.columns
        ax2.plot(col["kp"] * 1e-3, col["amplitude"] * 1e3, "-", color="tab:red", lw=1.4,
                 label="cycle at the fold" if i == 0 else None)
        if len(c):
            ax.annotate(f"end: {c.status}", (col["kp"][-1] * 1e-3, col["kd"][-1] * 1e-3),
                        textcoords="offset points", xytext=(4, -10), fontsize=7, color="tab:red")
    ax.set_xlabel("Kp [kV/m]")
    ax.set_ylabel("Kd [kV s/m]")
    ax.set_title("fold curve: between it and the Hopf boundary the equilibrium is stable "
                 "but not safe", fontsize=8)
    ax.legend(fontsize=7, loc="best")
    ax.grid(True, alpha=0.3)
    ax2.set_xlabel("Kp [kV/m]")
    ax2.set_ylabel("gap amplitude at the fold [mm]")
    ax2.grid(True, alpha=0.3)
