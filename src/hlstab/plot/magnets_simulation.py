"""The chart of a simulation with several magnets: one line per magnet in every panel.

Drawn by `hlstab.plot.simulation.simulation_figure` when the result's series are
``time x magnet`` (docs/model.md section 14): the six time histories, a phase portrait
per magnet, the forces at the end of the history, and the outcome naming the magnet that
decided it (the one that hit the rail, or the worst one).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .data import SimulationData
from .derived import current_zero_intervals, cycle_bounds, cycle_ranges
from .style import (
    BLUE,
    CURRENT_ZERO,
    GREEN,
    MAX_DRAWN_CYCLES,
    MAX_SHADED_INTERVALS,
    ORANGE,
    PURPLE,
    SKY,
    VERMILION,
    legend_columns,
    new_figure,
)

__all__ = ["MAGNET_COLOURS", "magnets_figure"]

#: one colour per magnet (in the order of the layout), repeated past six
MAGNET_COLOURS = (BLUE, VERMILION, GREEN, PURPLE, ORANGE, SKY)


def _colour(k: int) -> str:
    return MAGNET_COLOURS[k % len(MAGNET_COLOURS)]


def _name(positions: Any, k: int) -> str:
    return f"magnet {k + 1} (x = {float(positions[k]):g} m)"


def magnets_figure(sim: SimulationData, title: str) -> Figure:
    """Time histories of every magnet's gap, force, current, voltage, the beam under it and
    the vehicle there (a band per cycle when there are more than ``MAX_DRAWN_CYCLES``), the
    phase portraits, the forces over the end, and the outcome."""
    t = np.asarray(sim.time)
    pos = np.asarray(sim.positions)
    n = pos.size
    gap_rate = np.asarray(sim.gap_rate) if sim.gap_rate is not None else np.gradient(sim.gap, t, axis=0)
    outcome = str(sim.attr("outcome", default="?"))
    stop_magnet = int(sim.attr("stop_magnet", default=-1))
    t_coll = float(sim.attr("stop_time", default=t[-1])) if outcome == "collision" else None
    off = current_zero_intervals(sim)
    fig = new_figure(10.5, 7.4)
    left, right = fig.subfigures(1, 2, width_ratios=[2.0, 1.0], wspace=0.0)  # type: ignore[misc]
    series = [
        (np.asarray(sim.gap) * 1e3, r"air gap $\Delta_n$ (mm)"),
        (np.asarray(sim.force) / 1e3, r"magnet force $F_n$ (kN)"),
        (np.asarray(sim.current), r"current $I_n$ (A)"),
        (np.asarray(sim.voltage), r"voltage $U_n$ (V)"),
        (np.asarray(sim.w0) * 1e3, r"beam under magnet $w_n$ (mm)"),
        (np.asarray(sim.u) * 1e3, r"vehicle at magnet $u_n$ (mm)"),
    ]
    axes = left.subplots(3, 2, sharex=True)
    for ax, (y, label) in zip(axes.flat, series, strict=True):
        for a, b in off[:MAX_SHADED_INTERVALS]:
            ax.axvspan(a, b, color=CURRENT_ZERO, lw=0, zorder=0)
        for k in range(n):
            bounds = cycle_bounds(gap_rate[:, k])
            if bounds.size > MAX_DRAWN_CYCLES:
                tm, lo, hi = cycle_ranges(t, y[:, k], bounds)
                ax.fill_between(tm, lo, hi, color=_colour(k), alpha=0.6, lw=0.4, zorder=2)
            else:
                ax.plot(t, y[:, k], color=_colour(k), lw=0.9, zorder=2)
        ax.set_ylabel(label)
        if t_coll is not None:
            ax.axvline(t_coll, color="black", lw=0.9, ls=(0, (4, 2)), zorder=3)
    for ax in axes[-1]:
        ax.set_xlabel("time $t$ (s)")
    axes[0, 0].set_xlim(float(t[0]), float(t[-1]))
    if t_coll is not None:
        axes[0, 0].axhline(0.0, color="black", lw=0.7, zorder=1)
    ax_ph, ax_zoom, ax_txt = right.subplots(3, 1, gridspec_kw=dict(height_ratios=[1.45, 0.85, 0.55]))
    end = t >= t[0] + 0.8 * (t[-1] - t[0])
    for k in range(n):
        ax_ph.plot(series[0][0][:, k], gap_rate[:, k] * 1e3, color=_colour(k), lw=0.5, alpha=0.5)
        ax_ph.plot(series[0][0][end, k], gap_rate[end, k] * 1e3, color=_colour(k), lw=1.4)
        ax_ph.plot(series[0][0][0, k], gap_rate[0, k] * 1e3, "o", color="black", ms=3.5)
        ax_zoom.plot(t[end], series[1][0][end, k], color=_colour(k), lw=1.0)
    if t_coll is not None and stop_magnet >= 0:
        ax_ph.plot(series[0][0][-1, stop_magnet], gap_rate[-1, stop_magnet] * 1e3, "X",
                   color="black", ms=7)
    ax_ph.set_xlabel(r"air gap $\Delta_n$ (mm)")
    ax_ph.set_ylabel(r"gap rate $\dot\Delta_n$ (mm/s)")
    ax_ph.set_title("phase portraits (the last fifth in bold)", pad=4)
    ax_zoom.set_xlabel("time $t$ (s)")
    ax_zoom.set_ylabel(r"$F_n$ (kN)")
    ax_zoom.set_title("forces, end of the history", pad=3)
    ax_txt.axis("off")
    ax_txt.text(0.0, 1.0, "\n".join(_summary(sim, outcome, stop_magnet, off)), va="top",
                ha="left", fontsize=8.5, transform=ax_txt.transAxes, linespacing=1.45)
    handles: list[Any] = [Line2D([], [], color=_colour(k), lw=1.4, label=_name(pos, k))
                          for k in range(n)]
    handles.append(Patch(facecolor=CURRENT_ZERO, label="a current at zero"))
    if t_coll is not None:
        handles.append(Line2D([], [], color="black", marker="X", ls=(0, (4, 2)), ms=6,
                              label="collision"))
    left.legend(handles=handles, loc="outside lower center", ncols=legend_columns(handles, 7.0))
    body = str(sim.attr("body", default="?"))
    fig.suptitle(f"{title}\n{n} magnets ({body})")
    return fig


def _summary(sim: SimulationData, outcome: str, stop_magnet: int,
             off: list[tuple[float, float]]) -> list[str]:
    pos = np.asarray(sim.positions)
    lines = [f"outcome: {outcome.replace('_', ' ')}"]
    if outcome == "collision" and stop_magnet >= 0:
        lines.append(f"collision at {_name(pos, stop_magnet)}")
        lines.append(f"  at t = {float(sim.attr('stop_time')):.4g} s, impact "
                     f"{abs(float(sim.attr('impact_speed', default=np.nan))):.3g} m/s")
    else:
        worst = sim.attr("verdict_magnet")
        if worst is not None:
            lines.append(f"decided by {_name(pos, int(worst))}")
        amp = sim.attr("amplitude")
        if amp is not None and np.isfinite(float(amp)):
            lines.append(f"gap amplitude: {float(amp) * 1e3:.3g} mm, period "
                         f"{float(sim.attr('period')) * 1e3:.3g} ms")
    if str(sim.attr("stop_reason", default="")) == "lost" and stop_magnet >= 0:
        lines.append(f"lost at {_name(pos, stop_magnet)}")
    if off:
        lines.append(f"a current at zero: {len(off)} intervals")
    lines.append(f"duration: {sim.time[-1] - sim.time[0]:.3g} s")
    return lines
