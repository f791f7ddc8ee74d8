"""The chart of a simulation: time histories, phase portrait, zoom and outcome."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from numpy.typing import NDArray

from .data import SimulationData
from .derived import config_value, current_zero_intervals, cycle_bounds, cycle_ranges
from .style import (
    BLUE,
    CURRENT_ZERO,
    CURRENT_ZERO_BAR,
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

__all__ = ["simulation_figure"]


def _zoom_window(sim: SimulationData) -> tuple[float, float]:
    """The last three periods (or the last tenth of the history without a period)."""
    t0, t1 = float(sim.time[0]), float(sim.time[-1])
    period = sim.attr("period")
    width = 0.1 * (t1 - t0)
    if period is not None and np.isfinite(float(period)) and float(period) > 0:
        width = min(3.0 * float(period), 0.5 * (t1 - t0))
    return max(t0, t1 - width), t1


def simulation_figure(sim: SimulationData) -> Figure:
    """Time histories of gap, force, current, voltage, w0 and u, and a phase portrait.

    With more than ``MAX_DRAWN_CYCLES`` cycles the full histories show the range of
    each cycle as a band (`cycle_ranges`); the zoom shows the cycles themselves.
    Current-zero intervals (no magnet force: free fall) are shaded (a bar at
    the foot of each panel when there are too many to shade); a collision is
    marked where the history ends.  The right column adds the phase portrait
    (gap versus gap rate: the whole history, and its end in bold), a zoom on
    the last periods of force and current, and the outcome stored in the file.  Several
    magnets (the series ``time x magnet``): `hlstab.plot.magnets_simulation.magnets_figure`.
    """
    if getattr(sim, "positions", None) is not None:  # several magnets: one line each
        from .magnets_simulation import magnets_figure

        return magnets_figure(sim, _simulation_title(sim))
    st = _story(sim)
    fig = new_figure(10.5, 7.4)
    left, right = fig.subfigures(1, 2, width_ratios=[2.0, 1.0], wspace=0.0)  # type: ignore[misc]
    axes = _histories(left, sim, st)
    ax_ph, ax_zoom, ax_txt = right.subplots(
        3, 1, gridspec_kw=dict(height_ratios=[1.45, 0.85, 0.55])
    )
    window = _zoom_window(sim)
    _phase_portrait(ax_ph, axes[0, 0], sim, st, window)
    _zoom(ax_zoom, sim, st, window)
    ax_txt.axis("off")
    lines = _simulation_summary(sim, st.outcome, st.t_coll, st.off)
    ax_txt.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", fontsize=8.5,
                transform=ax_txt.transAxes, linespacing=1.45)
    _legend(left, st)
    fig.suptitle(_simulation_title(sim))
    return fig


@dataclass(frozen=True)
class _Story:
    """What the simulation chart shows besides the series: gap rate, outcome, collision
    time, current-zero intervals and the cycles (read from the result, not recomputed)."""

    rate: NDArray[np.float64]
    outcome: str
    t_coll: float | None
    off: list[tuple[float, float]]
    bounds: NDArray[np.intp]

    @property
    def rug(self) -> bool:
        """Too many current-zero intervals to shade: a bar at each panel's foot."""
        return len(self.off) > MAX_SHADED_INTERVALS

    @property
    def dense(self) -> bool:
        """Too many cycles to draw one by one: one band per cycle."""
        return self.bounds.size > MAX_DRAWN_CYCLES


def _story(sim: SimulationData) -> _Story:
    t = sim.time
    rate = sim.gap_rate if sim.gap_rate is not None else np.gradient(sim.gap, t)
    outcome = str(sim.attr("outcome", default="?"))
    t_coll = sim.attr("collision_time", "t_collision", "collision_t")
    if t_coll is not None and not np.isfinite(float(t_coll)):
        t_coll = None
    if outcome == "collision" and t_coll is None:
        t_coll = float(t[-1])
    return _Story(rate, outcome, None if t_coll is None else float(t_coll),
                  current_zero_intervals(sim), cycle_bounds(rate))


def _histories(left: Any, sim: SimulationData, st: _Story) -> Any:
    """The six time histories (a band per cycle when dense); returns the axes grid."""
    t = sim.time
    series = [
        (sim.gap * 1e3, r"air gap $\Delta$ (mm)", BLUE),
        (sim.force / 1e3, r"magnet force $F$ (kN)", VERMILION),
        (sim.current, r"current $I$ (A)", GREEN),
        (sim.voltage, r"voltage $U$ (V)", PURPLE),
        (sim.w0 * 1e3, r"beam under vehicle $w_0$ (mm)", SKY),
        (sim.u * 1e3, r"vehicle $u$ (mm)", ORANGE),
    ]
    axes = left.subplots(3, 2, sharex=True)
    for ax, (y, label, colour) in zip(axes.flat, series, strict=True):
        _shade_zero_current(ax, st.off, rug=st.rug)
        if st.dense:  # one band per cycle: the cycles are too many to draw one by one
            tm, lo, hi = cycle_ranges(t, y, st.bounds)
            ax.fill_between(tm, lo, hi, color=colour, lw=0.6, ec=colour, zorder=2)
        else:
            ax.plot(t, y, color=colour, lw=0.9, zorder=2)
        ax.set_ylabel(label)
        if st.t_coll is not None:
            ax.axvline(st.t_coll, color=VERMILION, lw=1.0, ls=(0, (4, 2)), zorder=3)
    for ax in axes[-1]:
        ax.set_xlabel("time $t$ (s)")
    axes[0, 0].set_xlim(float(t[0]), float(t[-1]))
    if st.t_coll is not None:
        axes[0, 0].axhline(0.0, color="black", lw=0.7, zorder=1)
    return axes


def _phase_portrait(ax: Axes, gap_ax: Axes, sim: SimulationData, st: _Story,
                    window: tuple[float, float]) -> None:
    """Gap versus gap rate: the whole history, its end in bold, start and collision."""
    t = sim.time
    sel = (t >= window[0]) & (t <= window[1])
    points = np.column_stack([sim.gap * 1e3, st.rate * 1e3])
    ax.plot(points[:, 0], points[:, 1], color="0.62", lw=0.35 if st.dense else 0.8, zorder=2,
            label="whole history")
    ax.plot(points[sel, 0], points[sel, 1], color=BLUE, lw=1.5, zorder=3,
            label="end of the history")
    ax.plot(points[0, 0], points[0, 1], "o", color="black", ms=4, zorder=4)
    if st.t_coll is not None:
        ax.plot(points[-1, 0], points[-1, 1], "X", color=VERMILION, ms=7, zorder=4)
        gap_ax.plot([t[-1]], [points[-1, 0]], "X", color=VERMILION, ms=7, zorder=4,
                    clip_on=False)
    ax.set_xlabel(r"air gap $\Delta$ (mm)")
    ax.set_ylabel(r"gap rate $\dot\Delta$ (mm/s)")
    ax.set_title("phase portrait", pad=16)
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncols=2, borderaxespad=0.2,
              handlelength=1.6, columnspacing=1.2)


def _zoom(ax: Axes, sim: SimulationData, st: _Story, window: tuple[float, float]) -> None:
    """Force and current over the last periods."""
    t = sim.time
    z0, z1 = window
    sel = (t >= z0) & (t <= z1)
    _shade_zero_current(ax, [(a, b) for a, b in st.off if b >= z0])
    ax.plot(t[sel], sim.force[sel] / 1e3, color=VERMILION, lw=1.1, zorder=2)
    ax.set_ylabel(r"$F$ (kN)", color=VERMILION)
    ax.set_xlabel("time $t$ (s)")
    ax.set_xlim(z0, z1)
    ax.tick_params(axis="y", colors=VERMILION, right=False)
    ax_cur = ax.twinx()
    ax_cur.plot(t[sel], sim.current[sel], color=GREEN, lw=1.1, zorder=2)
    ax_cur.set_ylabel(r"$I$ (A)", color=GREEN)
    ax_cur.tick_params(axis="y", colors=GREEN)
    ax.set_title("force and current, end of the history", pad=3)


def _legend(left: Any, st: _Story) -> None:
    handles: list[Any] = [
        Patch(facecolor=CURRENT_ZERO, label="current at zero (no magnet force)"),
    ]
    if st.rug:
        handles.append(Patch(facecolor=CURRENT_ZERO_BAR, label="the same, in the full histories"))
    if st.dense:
        handles.append(Patch(facecolor="0.55",
                             label=f"range of each of the {st.bounds.size} cycles"))
    handles.append(Line2D([], [], color="black", marker="o", ls="none", ms=4, label="start"))
    if st.t_coll is not None:
        handles.append(Line2D([], [], color=VERMILION, marker="X", ls=(0, (4, 2)), ms=6,
                              label="collision"))
    left.legend(handles=handles, loc="outside lower center", ncols=legend_columns(handles, 7.0))


def _shade_zero_current(
    ax: Axes, intervals: Sequence[tuple[float, float]], rug: bool = False
) -> None:
    """Shade ``intervals`` over the full height, or (``rug``) as a bar at the panel's foot."""
    for a, b in intervals:
        if rug:
            ax.axvspan(a, b, ymin=0.0, ymax=0.045, color=CURRENT_ZERO_BAR, lw=0, zorder=4)
        else:
            ax.axvspan(a, b, color=CURRENT_ZERO, lw=0, zorder=0)



def _simulation_title(sim: SimulationData) -> str:
    v = sim.attr("v_ratio", default=config_value(sim.provenance.get("config", ""), "simulation", "v_ratio"))
    kp = sim.attr("Kp", default=config_value(sim.provenance.get("config", ""), "control", "Kp"))
    kd = sim.attr("Kd", default=config_value(sim.provenance.get("config", ""), "control", "Kd"))
    R = sim.attr("R", default=config_value(sim.provenance.get("config", ""), "magnet", "R"))
    parts = []
    if v is not None:
        parts.append(rf"$v/c_\mathrm{{cr}}$ = {float(v):.3g}")
    if kp is not None:
        parts.append(rf"$K_p$ = {float(kp) / 1e3:.3g} kV/m")
    if kd is not None:
        parts.append(rf"$K_d$ = {float(kd) / 1e3:.3g} kV s/m")
    if R is not None:
        parts.append(rf"$R$ = {float(R):g} $\Omega$")
    return "Nonlinear time history\n" + ",  ".join(parts)


def _simulation_summary(
    sim: SimulationData, outcome: str, t_coll: Any, off: Sequence[tuple[float, float]]
) -> list[str]:
    lines = [f"outcome: {outcome.replace('_', ' ')}"]
    amp = sim.attr("amplitude")
    if amp is not None and np.isfinite(float(amp)):
        lines.append(f"gap amplitude: {float(amp) * 1e3:.3g} mm")
    period = sim.attr("period")
    if period is not None and np.isfinite(float(period)):
        lines.append(f"period: {float(period) * 1e3:.3g} ms")
    mean_gap = sim.attr("mean_gap")
    if mean_gap is not None and np.isfinite(float(mean_gap)):
        lines.append(f"mean gap: {float(mean_gap) * 1e3:.3g} mm")
    if t_coll is not None:
        lines.append(f"collision at t = {float(t_coll):.4g} s")
        impact = sim.attr("impact_speed")
        if impact is not None and np.isfinite(float(impact)):
            lines.append(f"impact speed: {abs(float(impact)):.3g} m/s")
    if str(sim.attr("stop_reason", default="")) == "lost":
        stop = sim.attr("stop_time", default=float(sim.time[-1]))
        lines.append(f"vehicle lost (gap above the limit) at t = {float(stop):.4g} s")
    if off:
        total = sum(b - a for a, b in off)
        lines.append(f"current at zero: {total:.3g} s in {len(off)} intervals")
    lines.append(f"duration: {sim.time[-1] - sim.time[0]:.3g} s")
    return lines


# =========================================================================== entry

