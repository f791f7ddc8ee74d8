"""Charts over the speed axis: eigenvalues versus ``v/c_cr`` at one gain pair."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from numpy.typing import NDArray

from .data import SweepData
from .derived import Crossing, axis_crossings, crossing_criticality, find_jumps, mode_roles, runs_of
from .draw import cell_edges, parameter_line
from .options import OptionError, opt
from .style import BLUE, GREEN, V_LABEL, VERMILION, legend_columns, new_figure, shown_axis

__all__ = ["array_eigenvalue_figure", "eigenvalue_figure"]

Float = NDArray[np.float64]


def _broken_line(
    x: Float, y: Float, breaks: NDArray[np.bool_]
) -> tuple[Float, Float]:
    """``x, y`` with NaN inserted after every ``i`` where ``breaks[i]``."""
    idx = np.flatnonzero(breaks) + 1
    xs, ys = np.asarray(x, float), np.asarray(y, float)
    return np.insert(xs, idx, np.nan), np.insert(ys, idx, np.nan)


def _cluster(values: Sequence[float], gap: float) -> list[float]:
    """Means of groups of sorted values closer than ``gap``."""
    out: list[list[float]] = []
    for x in sorted(values):
        if out and x - out[-1][-1] <= gap:
            out[-1].append(x)
        else:
            out.append([x])
    return [float(np.mean(g)) for g in out]


def eigenvalue_figure(data: SweepData) -> Figure:
    """Eigenvalues versus ``v/c_cr`` at one gain pair (a speed sweep).

    Three panels sharing the speed axis: (a) real parts, (b) imaginary parts
    of the complex pair (its conjugate is not drawn), (c) the real eigenvalue
    zoomed (its change from the lowest speed).  ``c_cr`` is marked, speeds
    where the file reports ``n_unstable > 0`` shaded, Hopf crossings
    annotated; jumps (cut crossings) are not joined by lines.  If the file's
    first three modes are not one real eigenvalue and a complex pair, every
    mode is drawn as it is.
    """
    if data.eigenvalues is None:
        raise OptionError(
            f"{data.source}: no eigenvalues in this file (a verdicts-only sweep); "
            f"rerun the sweep without {opt('verdicts_only')}"
        )
    if getattr(data, "n_magnets", 1) > 1:
        return array_eigenvalue_figure(data)
    modes = _Modes(data.v_ratio, data.eigenvalues[:, 0, 0, :])
    v = modes.v
    fig = new_figure(6.8, 7.6)
    gs = fig.add_gridspec(3, 1, height_ratios=[1.3, 0.9, 0.8])
    ax_re = fig.add_subplot(gs[0])
    ax_im = fig.add_subplot(gs[1], sharex=ax_re)
    ax_zoom = fig.add_subplot(gs[2], sharex=ax_re)
    panels = (ax_re, ax_im, ax_zoom)
    _shade_unstable(panels, v, data.n_unstable[:, 0, 0])
    crossings: list[Crossing] = []
    jump_at: list[tuple[float, float]] = []
    zoom_ref_v = float(v[0])
    for m in modes.drawn:
        z = modes.ev[:, m]
        if np.isfinite(z).any():
            ref_v = _draw_mode(panels, modes, m, crossings, jump_at)
            zoom_ref_v = zoom_ref_v if ref_v is None else ref_v
    _draw_further_zeros(ax_re, ax_im, modes)
    _annotate_crossings(ax_re, crossings, data)
    _annotate_jumps(ax_re, v, jump_at)
    _label_panels(panels, v, modes.structured, zoom_ref_v)
    _eigenvalue_legend(fig, data, modes)
    return fig


@dataclass(frozen=True)
class _Modes:
    """The eigenvalues of a speed sweep at one gain pair and the roles of its modes."""

    v: Float
    ev: NDArray[np.complex128]  #: (speeds, modes)

    @property
    def roles(self) -> tuple[int | None, int | None]:
        return mode_roles(self.ev)

    @property
    def structured(self) -> bool:
        return self.roles[0] is not None

    @property
    def n_vehicle(self) -> int:
        return min(3, self.ev.shape[1])

    @property
    def drawn(self) -> list[int]:
        real_mode, upper = self.roles
        if self.structured:
            return [m for m in (upper, real_mode) if m is not None]
        return list(range(self.n_vehicle))

    def colour(self, m: int) -> Any:
        if m == self.roles[0]:
            return VERMILION
        return BLUE if self.structured else (BLUE, VERMILION, GREEN)[m % 3]

    @property
    def extra(self) -> NDArray[np.complex128]:
        """The further zeros (beyond the vehicle modes)."""
        return self.ev[:, self.n_vehicle:]


_LINE: dict[str, Any] = dict(lw=1.3, marker="o", ms=1.8, mew=0, zorder=3)


def _shade_unstable(panels: Sequence[Axes], v: Float, n_unst: NDArray[np.int8]) -> None:
    """Unstable speeds from the file's verdicts (run edges at the sample midpoints), c_cr."""
    edges = cell_edges(v)
    for first, last in runs_of(n_unst > 0):
        for ax in panels:
            ax.axvspan(edges[first], edges[last + 1], color="#e8e8e8", lw=0, zorder=0)
    for ax in panels:
        ax.axvline(1.0, color="0.35", ls=(0, (1, 1.5)), lw=1.0, zorder=1)
    panels[0].axhline(0.0, color="black", lw=0.7, zorder=1)


def _draw_mode(panels: Sequence[Axes], modes: _Modes, m: int, crossings: list[Crossing],
               jump_at: list[tuple[float, float]]) -> float | None:
    """Mode ``m`` in the three panels (lines broken at cut jumps); collects its axis
    crossings and jumps; returns the reference speed of the zoom if it drew it."""
    ax_re, ax_im, ax_zoom = panels
    v, z = modes.v, modes.ev[:, m]
    real_mode, upper = modes.roles
    jumps = find_jumps(z, v)
    colour = modes.colour(m)
    xr, yr = _broken_line(v, z.real, jumps)
    ax_re.plot(xr, yr, color=colour, **_LINE)
    if m != real_mode:
        xi, yi = _broken_line(v, z.imag, jumps)
        ax_im.plot(xi, yi, color=colour, **_LINE)
        for i in np.flatnonzero(jumps):
            jump_at.append((0.5 * (v[i] + v[i + 1]), 0.5 * (z.real[i] + z.real[i + 1])))
        if not modes.structured or m == upper:
            crossings += axis_crossings(v, z, jumps)
    if m == real_mode or (not modes.structured and m == 1):
        return _draw_zoom(ax_zoom, v, z, (xr, yr), colour)
    return None


def _draw_zoom(ax: Axes, v: Float, z: NDArray[np.complex128], line: tuple[Float, Float],
               colour: Any) -> float:
    """The real part's change from its first finite value, scaled by a power of ten."""
    xr, yr = line
    ref_i = int(np.flatnonzero(np.isfinite(z))[0])
    ref = float(z.real[ref_i])
    dev = yr - ref
    big = float(np.nanmax(np.abs(dev))) if np.isfinite(dev).any() else 0.0
    e = int(math.floor(math.log10(big))) if big > 0 else 0
    e = e if abs(e) >= 3 else 0
    ax.plot(xr, dev / 10.0**e, color=colour, **_LINE)
    unit = "1/s" if e == 0 else rf"$10^{{{e}}}$ 1/s"
    sign = "+" if ref < 0 else "-"
    ax.set_ylabel(rf"$\mathrm{{Re}}\,s {sign} {abs(ref):.5g}$ ({unit})")
    return float(v[ref_i])


def _draw_further_zeros(ax_re: Axes, ax_im: Axes, modes: _Modes) -> None:
    extra = modes.extra
    if extra.size and np.isfinite(extra).any():
        vv = np.broadcast_to(modes.v[:, None], extra.shape)
        ax_re.plot(vv.ravel(), extra.real.ravel(), ls="none", marker="o", ms=2.5, color=GREEN,
                   zorder=3)
        pos = extra.imag > 0
        ax_im.plot(vv[pos], extra.imag[pos], ls="none", marker="o", ms=2.5, color=GREEN,
                   zorder=3)


def _annotate_jumps(ax: Axes, v: Float, jump_at: list[tuple[float, float]]) -> None:
    step = float(np.median(np.diff(v))) if v.size > 1 else 0.0
    for vj in _cluster([a for a, _ in jump_at], 3.5 * step):
        near = [y for a, y in jump_at if abs(a - vj) <= 3.5 * step]
        ax.annotate("jump (cut crossing)", xy=(vj, float(np.mean(near))), xytext=(-9, -3),
                    textcoords="offset points", ha="right", va="center", fontsize=7.5,
                    color="0.2")


def _label_panels(panels: Sequence[Axes], v: Float, structured: bool, zoom_ref_v: float) -> None:
    ax_re, ax_im, ax_zoom = panels
    ax_re.set_ylabel(r"$\mathrm{Re}\,s$ (1/s)")
    ax_im.set_ylabel(r"$\mathrm{Im}\,s$ (rad/s)")
    ax_zoom.set_xlabel(V_LABEL)
    ax_zoom.ticklabel_format(axis="y", useOffset=False)
    for ax in (ax_re, ax_im):
        ax.tick_params(labelbottom=False)
    ax_re.set_xlim(min(0.0, float(v[0])), float(v[-1]))
    ax_re.set_title("(a) real parts", loc="left", pad=3, fontsize=9)
    if structured:
        ax_im.set_title("(b) imaginary part of the complex pair (its conjugate not drawn)",
                        loc="left", pad=3, fontsize=9)
        ax_zoom.set_title(
            "(c) the real eigenvalue: change from its value at "
            rf"$v/c_\mathrm{{cr}}$ = {zoom_ref_v:.3g}",
            loc="left", pad=3, fontsize=9)
    else:
        ax_im.set_title("(b) imaginary parts", loc="left", pad=3, fontsize=9)
        ax_zoom.set_title("(c) mode 1: change from the lowest speed", loc="left", pad=3,
                          fontsize=9)
    ax_re.annotate(r"$c_\mathrm{cr}$", xy=(1.0, 1.0), xycoords=("data", "axes fraction"),
                   xytext=(0, 2), textcoords="offset points", ha="center", va="bottom",
                   fontsize=8.5, color="0.25")


def _eigenvalue_legend(fig: Figure, data: SweepData, modes: _Modes) -> None:
    handles: list[Any]
    if modes.structured:
        handles = [
            Line2D([], [], color=BLUE, lw=1.3, label="complex pair"),
            Line2D([], [], color=VERMILION, lw=1.3, label="real eigenvalue"),
        ]
    else:
        handles = [Line2D([], [], color=c, lw=1.3, label=f"mode {m}")
                   for m, c in zip(modes.drawn, (BLUE, VERMILION, GREEN), strict=False)]
    if modes.extra.size and np.isfinite(modes.extra).any():
        handles.append(Line2D([], [], color=GREEN, marker="o", ls="none", ms=3,
                              label=r"further zeros of $\chi$"))
    handles.append(Line2D([], [], color="0.35", ls=(0, (1, 1.5)), label=r"$v = c_\mathrm{cr}$"))
    handles.append(Patch(facecolor="#e8e8e8", label=r"unstable ($n_\mathrm{unstable} > 0$)"))
    fig.legend(handles=handles, loc="outside lower center", ncols=legend_columns(handles, 6.8),
               handlelength=2.2, columnspacing=1.4)
    fig.suptitle(
        f"Eigenvalues versus speed at {shown_axis(data.p).text(float(data.kp[0]))}, "
        f"{shown_axis(data.d).text(float(data.kd[0]))}" + "\n" + parameter_line(data)
    )


def _annotate_crossings(ax: Axes, crossings: list[Crossing], data: SweepData) -> None:

    x0, x1 = ax.get_xlim()
    for c in sorted(crossings, key=lambda c: c.v_ratio):
        kind = "Hopf" if abs(c.omega) > 0 else "real root"
        crit = crossing_criticality(data, c.v_ratio) if abs(c.omega) > 0 else None
        if crit is not None:  # the file's Hopf criticality (issue 10)
            kind = f"{crit}-critical Hopf"
        what = "loss of stability" if c.destabilising else "stability regained"
        text = f"{kind}: {what}\n" + rf"$v/c_\mathrm{{cr}}$ = {c.v_ratio:.3g}"
        if abs(c.omega) > 0:
            text += rf", $\omega$ = {abs(c.omega):.3g} rad/s"
        ax.plot([c.v_ratio], [0.0], "o", mfc="white", mec="black", ms=5, mew=1.0, zorder=5)
        left = (c.v_ratio - x0) / max(x1 - x0, 1e-300) > 0.55
        above = c.destabilising
        ax.annotate(
            text, xy=(c.v_ratio, 0.0), xytext=(-14 if left else 14, 18 if above else -18),
            textcoords="offset points", ha="right" if left else "left",
            va="bottom" if above else "top",
            fontsize=7.5,
            arrowprops=dict(arrowstyle="-", color="black", lw=0.7, shrinkA=0, shrinkB=3),
            bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.85), zorder=6,
        )




def array_eigenvalue_figure(data: SweepData) -> Figure:
    """Eigenvalues versus ``v/c_cr`` at one gain pair for several magnets (docs/model.md
    section 14): every located zero with ``Im s >= 0`` as a point, (a) real and (b)
    imaginary parts, unstable ones in vermilion, speeds where the file reports ``n_unstable >
    0`` shaded.  The zeros of several magnets are not followed from speed to speed (their
    slots are sorted at each speed), so no line joins them and no axis crossing is
    annotated: the counts and the gain-plane boundaries say where stability changes."""
    v = np.asarray(data.v_ratio, dtype=float)
    ev = data.eigenvalues[:, 0, 0, :]
    fig = new_figure(6.8, 6.2)
    ax_re, ax_im = fig.subplots(2, 1, sharex=True, height_ratios=[1.3, 1.0])
    _shade_unstable((ax_re, ax_im), v, data.n_unstable[:, 0, 0])
    vv = np.broadcast_to(v[:, None], ev.shape)
    upper = np.isfinite(ev) & (ev.imag >= 0)
    for unstable, colour in ((False, BLUE), (True, VERMILION)):
        sel = upper & ((ev.real > 0) == unstable)
        for ax, part in ((ax_re, ev.real), (ax_im, ev.imag)):
            ax.plot(vv[sel], part[sel], ls="none", marker="o", ms=3.0, color=colour, zorder=3)
    ax_re.set_ylabel(r"$\mathrm{Re}\,s$ (1/s)")
    ax_im.set_ylabel(r"$\mathrm{Im}\,s$ (rad/s)")
    ax_im.set_xlabel(V_LABEL)
    ax_re.set_xlim(min(0.0, float(v[0])), float(v[-1]))
    ax_re.set_title("(a) real parts of the located zeros (Im s >= 0)", loc="left", pad=3, fontsize=9)
    ax_im.set_title("(b) imaginary parts", loc="left", pad=3, fontsize=9)
    handles: list[Any] = [
        Line2D([], [], color=BLUE, marker="o", ls="none", ms=3, label="zero of $\\chi_N$, Re s < 0"),
        Line2D([], [], color=VERMILION, marker="o", ls="none", ms=3, label="unstable (Re s > 0)"),
        Line2D([], [], color="0.35", ls=(0, (1, 1.5)), label=r"$v = c_\mathrm{cr}$"),
        Patch(facecolor="#e8e8e8", label=r"unstable ($n_\mathrm{unstable} > 0$)"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=legend_columns(handles, 6.8),
               handlelength=2.2, columnspacing=1.4, title=data.layout_text())
    fig.suptitle(
        f"Eigenvalues versus speed at {shown_axis(data.p).text(float(data.kp[0]))}, "
        f"{shown_axis(data.d).text(float(data.kd[0]))}" + "\n" + parameter_line(data)
    )
    return fig
