"""Which chart for which result, and the chart files of ``hlstab plot``.

The result's kind decides the chart: a gain-plane sweep gives one stability chart per
speed (`gain_plane`) or the boundaries of many speeds overlaid; a
sweep over ``guideway_model`` compares the models (`compare`); a
speed sweep at one gain pair gives eigenvalues versus speed (`speed`);
a simulation gives time histories and a phase portrait
(`simulation`).  ``axes="X,Y"`` maps ``n_unstable`` over any two
axes of a sweep.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure

from .. import __version__
from ..errors import UserError
from ..results.io import atomic_output, read_kind
from ..results.simulation import SimulationResult
from ..results.sweep import SweepResult
from .compare import axes_figure, guideway_comparison_figure
from .gain_plane import gain_plane_figure, gain_plane_overlay_figure
from .options import (
    OptionError,
    _check_options,
    _grid_text,
    _multi_valued,
    _speed_list,
    opt,
    parse_at,
    parse_axes,
    resolve_at,
    select_speeds,
)
from .simulation import simulation_figure
from .speed import eigenvalue_figure
from .style import SAVE_DPI, style

__all__ = ["FORMATS", "ChartOptions", "build_figure", "default_output", "figure_for", "plot_file",
           "simulation_plot", "sweep_figure"]

FORMATS = ("png", "pdf", "svg")


@dataclass(frozen=True)
class ChartOptions:
    """The options of ``hlstab plot`` for a sweep (see `figure_for`)."""

    speeds: Sequence[float | str] | float | str | None = None
    layout: str | None = None
    field: str | None = None
    axes: str | Sequence[str] | None = None
    at: Mapping[str, float | str] | Sequence[str] | None = None

    def check(self, kind: str) -> None:
        """Check the choices, and that a ``kind = "simulation"`` result gets no option."""
        _check_options(kind, {"speeds": self.speeds, "layout": self.layout, "field": self.field,
                              "axes": self.axes, "at": self.at})

    @property
    def speed_list(self) -> list[float | str] | None:
        return _speed_list(self.speeds)


def figure_for(data: SweepResult, **options: Any) -> Figure:
    """The chart of a sweep for the options of ``hlstab plot`` (`ChartOptions`).

    * ``axes="X,Y"``: `axes_figure`, ``n_unstable`` over any two
      dimensions, the others fixed by ``at`` (``{name: value}`` or
      ``["name=value", ...]``; SI values as in the file, nearest grid value).
    * otherwise ``at`` selects one value of any outer axis (the speed, a
      swept parameter, the guideway model) and the file's kind decides:
      a sweep with a ``guideway_model`` axis: the guideway comparison
      (`guideway_comparison_figure`, default speeds: those above
      ``c_cr``, else all; ``layout="panels"`` gives one chart per model);
      a gain plane: one chart per speed (``layout="panels"``, ``field``
      verdict or abscissa) or the overlay (``layout="overlay"``); a speed sweep
      at one gain pair: eigenvalues versus speed; any other sweep with exactly
      two axes of several values: the map over those two.
    """
    o = ChartOptions(**options)
    o.check("sweep")
    speeds = o.speed_list
    fixed = parse_at(o.at)
    if o.axes is not None and o.axes != "":
        return _axes_chart(data, o, fixed)
    if fixed:
        data = _fixed(data, fixed, speeds)
    multi = _multi_valued(data, data.outer_axes[1:])
    if data.kp.size == 1 and data.kd.size == 1 and data.speeds.size > 1:
        return _speed_chart(data, o, multi)
    if data.kp.size < 2 or data.kd.size < 2:
        return _two_axes_chart(data, o)
    if len(data.models) > 1 and o.layout != "panels":
        return _comparison_chart(data, o, multi)
    return _gain_plane_chart(data, o, multi)


def _axes_chart(data: SweepResult, o: ChartOptions, fixed: Mapping[str, float | str]) -> Figure:
    if o.speed_list:
        raise OptionError(f"{opt('speeds')} does not apply with {opt('axes')}; fix the speed "
                          f"with {opt('at')} v_ratio=VALUE")
    if o.layout:
        raise OptionError(f"{opt('layout')} does not apply with {opt('axes')} (the chart has "
                          "one axes)")
    x, y = parse_axes(o.axes, data)  # type: ignore[arg-type]
    return axes_figure(data, x, y, resolve_at(data, fixed, (x, y)), o.field or "verdict")


def _fixed(data: SweepResult, fixed: Mapping[str, float | str],
           speeds: list[float | str] | None) -> SweepResult:
    """``data`` at the outer-axis values ``fixed`` (``at`` without ``axes``)."""
    idx = resolve_at(data, fixed)
    gains = [a for a in idx if a in (data.p.name, data.d.name)]
    if gains:
        raise OptionError(f"{opt('at')} {gains[0]}: this chart shows every {gains[0]}; to fix a "
                          f"gain, choose the chart's axes with {opt('axes')} X,Y")
    if "v_ratio" in idx and speeds:
        raise OptionError(f"{opt('speeds')} and {opt('at')} v_ratio both choose speeds; give one "
                          "of them")
    return data.take({a: [k] for a, k in idx.items()})


def _swept_text(data: SweepResult, names: Sequence[str]) -> str:
    return ", ".join(f"{a} ({data.coord(a).size} values)" for a in names)


def _speed_chart(data: SweepResult, o: ChartOptions, multi: list[str]) -> Figure:
    """A speed sweep at one gain pair: eigenvalues versus speed (or the verdicts over the
    speed and one swept parameter)."""
    for name, value in (("speeds", o.speed_list), ("layout", o.layout), ("field", o.field)):
        if value:
            raise OptionError(f"{opt(name)} applies to gain-plane sweeps; {data.source} is a "
                              "speed sweep at one gain pair")
    if len(multi) == 1:  # the verdicts over speed and that parameter
        return axes_figure(data, "v_ratio", multi[0])
    if multi:
        raise OptionError(
            f"{data.source}: a speed sweep over several parameter values "
            f"({_swept_text(data, multi)}); the eigenvalue chart takes one: fix them with "
            f"{opt('at')} {multi[0]}=VALUE, or chart the verdicts with {opt('axes')} "
            f"v_ratio,{multi[0]} {opt('at')} ..."
        )
    return eigenvalue_figure(data)


def _two_axes_chart(data: SweepResult, o: ChartOptions) -> Figure:
    """A sweep that is not a gain plane: the map over its two axes of several values."""
    several = _multi_valued(data, data.dims)
    if len(several) == 2 and not o.speed_list and not o.layout:
        x, y = several if several[0] == "v_ratio" else several[::-1]
        return axes_figure(data, x, y, field=o.field or "verdict")
    raise OptionError(
        f"{data.source}: nothing to chart by default: {data.speeds.size} speed(s) x "
        f"{data.kp.size} {data.p.name} x {data.kd.size} {data.d.name} values; chart two axes "
        f"of the file with {opt('axes')} X,Y (its axes are {', '.join(data.dims)})"
    )


def _comparison_chart(data: SweepResult, o: ChartOptions, multi: list[str]) -> Figure:
    if o.field == "abscissa":
        raise OptionError(f"{opt('field')} abscissa: the guideway comparison shows verdicts; "
                          f"use {opt('layout')} panels for one abscissa chart per model")
    others = [a for a in multi if a != "guideway_model"]
    if others:
        raise OptionError(
            f"the guideway comparison takes one value of each other swept parameter; "
            f"{data.source} sweeps {', '.join(others)} ({_grid_text(data, others[0])}): fix it "
            f"with {opt('at')} {others[0]}=VALUE, or use {opt('layout')} panels"
        )
    grid = data.speeds
    speeds = o.speed_list
    if speeds:
        chosen = select_speeds(speeds, grid)
    else:
        fast = [k for k, v in enumerate(grid) if v > 1.0 + 1e-9]
        chosen = fast or list(range(grid.size))
    return guideway_comparison_figure(data, chosen)


def _gain_plane_chart(data: SweepResult, o: ChartOptions, multi: list[str]) -> Figure:
    chosen_v = {float(data.speeds[i]) for i in select_speeds(o.speed_list, data.speeds)}
    idx_slices = [i for i, v in enumerate(data.v_ratio) if float(v) in chosen_v]
    if (o.layout or "panels") != "overlay":
        return gain_plane_figure(data, idx_slices, o.field or "verdict")
    if o.field == "abscissa":
        raise OptionError(f"{opt('field')} abscissa needs {opt('layout')} panels (one colour "
                          "scale per chart)")
    if multi:
        raise OptionError(
            f"{opt('layout')} overlay needs one value of each swept parameter; {data.source} "
            f"sweeps {_swept_text(data, multi)}: fix them with {opt('at')} {multi[0]}=VALUE, or "
            f"use {opt('layout')} panels"
        )
    return gain_plane_overlay_figure(data, idx_slices)


def build_figure(path: str | Path, **options: Any) -> Figure:
    """The chart of the result file at ``path`` for the options of ``hlstab plot``
    (`ChartOptions`, see `figure_for`; a simulation takes no options)."""
    path = Path(path)
    kind = read_kind(path)
    if kind == "atlas":  # outcome maps and bifurcation diagrams (plot/atlas.py)
        from .atlas import atlas_figure

        for name in ("layout", "field", "axes"):
            if options.get(name):
                raise OptionError(f"{opt(name)} applies to sweeps, not to an atlas file "
                                  f"(an atlas takes {opt('speeds')} and {opt('at')})")

        from ..results.atlas import AtlasResult  # (house-atlas: plot/atlas.py draws a result)

        return atlas_figure(AtlasResult.from_hdf5(path), speeds=_speed_list(options.get("speeds")),
                            at=parse_at(options.get("at")))
    if kind == "basin":  # critical-disturbance maps (plot/basin.py; basin helper)
        return _basin_chart(path, options)
    ChartOptions(**options).check(kind)
    if kind == "simulation":
        return simulation_figure(SimulationResult.from_hdf5(path))
    # the eigenvalues (large for gain planes) only for the chart that draws them
    data = SweepResult.from_hdf5(path, eigenvalues=None)
    return figure_for(data, **options)


def _basin_chart(path: Path, options: dict[str, Any]) -> Figure:
    """A basin file's chart: maps per speed, or with ``axes`` one axis name (``kp``,
    ``kd``, ``v_ratio``) the critical offsets along it (others fixed by ``at``)."""
    from ..results.protocol import result_class
    from .basin import basin_figure

    for name in ("layout", "field"):
        if options.get(name):
            raise OptionError(f"{opt(name)} applies to sweeps, not to a basin file (a basin "
                              f"takes {opt('speeds')}, {opt('at')} and {opt('axes')} = one axis)")
    axes = options.get("axes")
    along = (axes if isinstance(axes, str) else ",".join(axes)) if axes else None
    if along is not None and along not in ("kp", "kd", "v_ratio"):
        raise OptionError(f"{opt('axes')}: a basin file takes one axis, 'kp', 'kd' or 'v_ratio', "
                          f"got {along!r}")
    res = result_class("basin").from_hdf5(path)
    wanted: list[float] = []
    v = np.asarray(res.axes.get("v_ratio", np.zeros(1)), dtype=float)
    for item in _speed_list(options.get("speeds")) or []:
        for part in str(item).split(","):
            try:
                if ":" in part:
                    a, b = (float(x) for x in part.split(":"))
                    wanted += [float(x) for x in v[(v >= a) & (v <= b)]]
                elif part.strip():
                    wanted.append(float(part))
            except ValueError:
                raise OptionError(f"{opt('speeds')}: {part!r} is not a speed or a range A:B") from None
    return basin_figure(res, speeds=wanted or None,
                        at={k: float(x) for k, x in parse_at(options.get("at")).items()}, along=along)


def sweep_figure(data: SweepResult, **options: Any) -> Figure:
    """`figure_for` in the hlstab chart style (``SweepResult.plot``)."""
    with style():
        return figure_for(data, **options)


def simulation_plot(sim: SimulationResult, **options: Any) -> Figure:
    """`simulation_figure` in the hlstab chart style (``SimulationResult.plot``); the
    sweep options raise `OptionError`."""
    ChartOptions(**options).check("simulation")
    with style():
        return simulation_figure(sim)


def default_output(path: str | Path) -> Path:
    """``RESULTS.h5`` -> ``RESULTS.png`` beside it."""
    return Path(path).with_suffix(".png")


def plot_file(path: str | Path, out: str | Path | None = None, **options: Any) -> Path:
    """Chart the hlstab result file ``path`` into ``out`` (.png, .pdf or .svg).

    ``options`` are those of `ChartOptions`.  The file's kind decides the
    chart: a gain-plane sweep gives one stability chart per speed (``layout="panels"``,
    the default; ``field="verdict"`` or ``"abscissa"``) or the boundaries of many speeds overlaid
    (``layout="overlay"``); a sweep over ``guideway_model`` compares the models;
    a speed sweep at one gain pair gives eigenvalues versus speed; a simulation
    gives time histories and a phase portrait.  ``axes="X,Y"`` charts
    ``n_unstable`` over any two axes of a sweep, the others fixed by ``at``.
    ``speeds`` selects speeds of a gain-plane sweep by ``v/c_cr`` (see
    `select_speeds`).  ``out`` defaults to ``path`` with suffix ``.png``.
    The output is written atomically.  Returns the output path.
    """
    path = Path(path)
    out = default_output(path) if out is None else Path(out)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise UserError(f"{out}: unknown chart format {out.suffix or '(none)'!r}; "
                        "use .png, .pdf or .svg")
    if out.exists() and path.exists() and out.resolve() == path.resolve():
        raise UserError(f"{out}: the output would overwrite the result file")
    with style():
        fig = build_figure(path, **options)
        metadata: dict[str, Any] = {"Creator": f"hlstab {__version__}"}
        if fmt == "png":
            metadata = {"Software": f"hlstab {__version__} (matplotlib {mpl.__version__})"}
        elif fmt == "pdf":
            metadata["CreationDate"] = None
        elif fmt == "svg":
            metadata["Date"] = None
        with atomic_output(out) as tmp:
            fig.savefig(tmp, format=fmt, dpi=SAVE_DPI, metadata=metadata)
    return out
