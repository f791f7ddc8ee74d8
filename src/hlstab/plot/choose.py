"""Which chart for which result, and the chart files of ``hlstab plot``.

The result's kind decides the chart: a gain-plane sweep gives one stability chart per
speed (:mod:`~hlstab.plot.gain_plane`) or the boundaries of many speeds overlaid; a
sweep over ``guideway_model`` compares the models (:mod:`~hlstab.plot.compare`); a
speed sweep at one gain pair gives eigenvalues versus speed (:mod:`~hlstab.plot.speed`);
a simulation gives time histories and a phase portrait
(:mod:`~hlstab.plot.simulation`).  ``axes="X,Y"`` maps ``n_unstable`` over any two
axes of a sweep.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
from matplotlib.figure import Figure

from .. import __version__
from ..errors import UserError
from ..results.io import atomic_output, read_kind
from ..results.simulation import SimulationResult
from ..results.sweep import SweepResult
from .compare import axes_figure, guideway_comparison_figure
from .gain_plane import gain_plane_figure, gain_plane_overlay_figure
from .options import (
    FIELDS,
    LAYOUTS,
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

__all__ = ["FORMATS", "build_figure", "default_output", "figure_for", "plot_file",
           "simulation_plot", "sweep_figure"]

FORMATS = ("png", "pdf", "svg")


def figure_for(
    data: SweepResult,
    speeds: Sequence[float | str] | float | str | None = None,
    layout: str | None = None,
    field: str | None = None,
    axes: str | Sequence[str] | None = None,
    at: Mapping[str, float | str] | Sequence[str] | None = None,
) -> Figure:
    """The chart of a sweep for the options of ``hlstab plot``.

    * ``axes="X,Y"``: :func:`axes_figure`, ``n_unstable`` over any two
      dimensions, the others fixed by ``at`` (``{name: value}`` or
      ``["name=value", ...]``; SI values as in the file, nearest grid value).
    * otherwise ``at`` selects one value of any outer axis (the speed, a
      swept parameter, the guideway model) and the file's kind decides:
      a sweep with a ``guideway_model`` axis: the guideway comparison
      (:func:`guideway_comparison_figure`, default speeds: those above
      ``c_cr``, else all; ``layout="panels"`` gives one chart per model);
      a gain plane: one chart per speed (``layout="panels"``, ``field``
      verdict or abscissa) or the overlay (``layout="overlay"``); a speed sweep
      at one gain pair: eigenvalues versus speed; any other sweep with exactly
      two axes of several values: the map over those two.
    """
    if layout is not None and layout not in LAYOUTS:
        raise OptionError(f"{opt('layout')}: {layout!r} is not one of {', '.join(LAYOUTS)}")
    if field is not None and field not in FIELDS:
        raise OptionError(f"{opt('field')}: {field!r} is not one of {', '.join(FIELDS)}")
    speeds = _speed_list(speeds)
    fixed = parse_at(at)
    path = data.source
    if axes is not None and axes != "":
        if speeds:
            raise OptionError(f"{opt('speeds')} does not apply with {opt('axes')}; fix the speed with "
                            f"{opt('at')} v_ratio=VALUE")
        if layout:
            raise OptionError(f"{opt('layout')} does not apply with {opt('axes')} (the chart has one axes)")
        x, y = parse_axes(axes, data)
        return axes_figure(data, x, y, resolve_at(data, fixed, (x, y)), field or "verdict")
    if fixed:
        idx = resolve_at(data, fixed)
        gains = [a for a in idx if a in (data.p.name, data.d.name)]
        if gains:
            raise OptionError(f"{opt('at')} {gains[0]}: this chart shows every {gains[0]}; to fix a gain, "
                            f"choose the chart's axes with {opt('axes')} X,Y")
        if "v_ratio" in idx and speeds:
            raise OptionError(f"{opt('speeds')} and {opt('at')} v_ratio both choose speeds; give one of them")
        data = data.take({a: [k] for a, k in idx.items()})
    nv, n_p, n_d = data.speeds.size, data.kp.size, data.kd.size
    params = [a for a in data.outer_axes[1:]]
    multi = _multi_valued(data, params)
    if n_p == 1 and n_d == 1 and nv > 1:
        for name, value in ((opt("speeds"), speeds), (opt("layout"), layout), (opt("field"), field)):
            if value:
                raise OptionError(
                    f"{name} applies to gain-plane sweeps; {path} is a speed sweep at one gain pair"
                )
        if len(multi) == 1:  # the verdicts over speed and that parameter
            return axes_figure(data, "v_ratio", multi[0])
        if multi:
            swept = ", ".join(f"{a} ({data.coord(a).size} values)" for a in multi)
            raise OptionError(
                f"{path}: a speed sweep over several parameter values ({swept}); the eigenvalue "
                f"chart takes one: fix them with {opt('at')} {multi[0]}=VALUE, or chart the verdicts "
                f"with {opt('axes')} v_ratio,{multi[0]} {opt('at')} ..."
            )
        return eigenvalue_figure(data)
    if n_p < 2 or n_d < 2:
        several = _multi_valued(data, data.dims)
        if len(several) == 2 and not speeds and not layout:
            x, y = several if several[0] == "v_ratio" else several[::-1]
            return axes_figure(data, x, y, field=field or "verdict")
        raise OptionError(
            f"{path}: nothing to chart by default: {nv} speed(s) x {n_p} {data.p.name} x {n_d} "
            f"{data.d.name} values; chart two axes of the file with {opt('axes')} X,Y (its axes are "
            f"{', '.join(data.dims)})"
        )
    if len(data.models) > 1 and layout != "panels":
        if field == "abscissa":
            raise OptionError(f"{opt('field')} abscissa: the guideway comparison shows verdicts; use "
                            f"{opt('layout')} panels for one abscissa chart per model")
        others = [a for a in multi if a != "guideway_model"]
        if others:
            raise OptionError(
                f"the guideway comparison takes one value of each other swept parameter; {path} "
                f"sweeps {', '.join(others)} ({_grid_text(data, others[0])}): fix it with {opt('at')} "
                f"{others[0]}=VALUE, or use {opt('layout')} panels"
            )
        grid = data.speeds
        if speeds:
            chosen = select_speeds(speeds, grid)
        else:
            fast = [k for k, v in enumerate(grid) if v > 1.0 + 1e-9]
            chosen = fast or list(range(grid.size))
        return guideway_comparison_figure(data, chosen)
    chosen_v = {float(data.speeds[i]) for i in select_speeds(speeds, data.speeds)}
    idx_slices = [i for i, v in enumerate(data.v_ratio) if float(v) in chosen_v]
    if (layout or "panels") == "overlay":
        if field == "abscissa":
            raise OptionError(f"{opt('field')} abscissa needs {opt('layout')} panels (one colour "
                              "scale per chart)")
        if multi:
            swept = ", ".join(f"{a} ({data.coord(a).size} values)" for a in multi)
            raise OptionError(
                f"{opt('layout')} overlay needs one value of each swept parameter; {path} sweeps "
                f"{swept}: fix them with {opt('at')} {multi[0]}=VALUE, or use {opt('layout')} panels"
            )
        return gain_plane_overlay_figure(data, idx_slices)
    return gain_plane_figure(data, idx_slices, field or "verdict")


def build_figure(
    path: str | Path,
    speeds: Sequence[float | str] | float | str | None = None,
    layout: str | None = None,
    field: str | None = None,
    axes: str | Sequence[str] | None = None,
    at: Mapping[str, float | str] | Sequence[str] | None = None,
) -> Figure:
    """The chart of the result file at ``path`` for the options of ``hlstab plot``
    (see :func:`figure_for`; a simulation takes no options)."""
    path = Path(path)
    kind = read_kind(path)
    _check_options(kind, speeds, layout, field, axes, at)
    if kind == "simulation":
        return simulation_figure(SimulationResult.from_hdf5(path))
    # the eigenvalues (large for gain planes) only for the chart that draws them
    data = SweepResult.from_hdf5(path, eigenvalues=None)
    return figure_for(data, speeds=speeds, layout=layout, field=field, axes=axes, at=at)


_OPTIONS = ("speeds", "layout", "field", "axes", "at")


def sweep_figure(data: SweepResult, **options: Any) -> Figure:
    """:func:`figure_for` in the hlstab chart style (``SweepResult.plot``)."""
    unknown = set(options) - set(_OPTIONS)
    if unknown:
        raise TypeError(f"plot() got unexpected keyword arguments {', '.join(sorted(unknown))}")
    with style():
        return figure_for(data, **options)


def simulation_plot(sim: SimulationResult, **options: Any) -> Figure:
    """:func:`simulation_figure` in the hlstab chart style (``SimulationResult.plot``); the
    sweep options raise :class:`OptionError`."""
    unknown = set(options) - set(_OPTIONS)
    if unknown:
        raise TypeError(f"plot() got unexpected keyword arguments {', '.join(sorted(unknown))}")
    _check_options("simulation", *(options.get(k) for k in _OPTIONS))
    with style():
        return simulation_figure(sim)


def default_output(path: str | Path) -> Path:
    """``RESULTS.h5`` -> ``RESULTS.png`` beside it."""
    return Path(path).with_suffix(".png")


def plot_file(
    path: str | Path,
    out: str | Path | None = None,
    speeds: Sequence[float | str] | float | str | None = None,
    layout: str | None = None,
    field: str | None = None,
    axes: str | Sequence[str] | None = None,
    at: Mapping[str, float | str] | Sequence[str] | None = None,
) -> Path:
    """Chart the hlstab result file ``path`` into ``out`` (.png, .pdf or .svg).

    The file's kind decides the chart: a gain-plane sweep gives one stability
    chart per speed (``layout="panels"``, the default; ``field="verdict"`` or
    ``"abscissa"``) or the boundaries of many speeds overlaid
    (``layout="overlay"``); a sweep over ``guideway_model`` compares the models;
    a speed sweep at one gain pair gives eigenvalues versus speed; a simulation
    gives time histories and a phase portrait.  ``axes="X,Y"`` charts
    ``n_unstable`` over any two axes of a sweep, the others fixed by ``at``.
    ``speeds`` selects speeds of a gain-plane sweep by ``v/c_cr`` (see
    :func:`select_speeds`).  ``out`` defaults to ``path`` with suffix ``.png``.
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
        fig = build_figure(path, speeds=speeds, layout=layout, field=field, axes=axes, at=at)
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
