"""The chart files of ``hlstab plot``: read a result file (any kind of
`hlstab.results.protocol.RESULT_KINDS`), draw its chart with `hlstab.plot`, and write it
atomically (the plot layer reads no files; docs/development.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib as mpl
from matplotlib.figure import Figure

from .._version import __version__
from ..errors import UserError
from ..plot.choose import ChartOptions, figure_for
from ..plot.options import OptionError, opt, parse_at, parse_speed_list
from ..plot.simulation import simulation_figure
from ..plot.style import SAVE_DPI, style
from .files import write_safely
from .io import read_kind

__all__ = ["FORMATS", "atlas_cycles_on_line", "basin_chart", "build_figure", "chart_format",
           "cycles_chart", "default_output", "fold_points_of", "folds_of", "overlay_folds",
           "plot_file", "save_chart"]

FORMATS = ("png", "pdf", "svg")


def build_figure(path: str | Path, **options: Any) -> Figure:
    """The chart of the result file at ``path`` for the options of ``hlstab plot``
    (`ChartOptions`, see `figure_for`; a simulation takes no options)."""
    path = Path(path)
    kind = read_kind(path)
    cycles = options.pop("cycles", None)
    if cycles is not None and kind not in ("basin", "sweep"):
        raise OptionError(f"{opt('cycles')} applies to gain-plane sweeps and basin files (their "
                          f"maps), not to a {kind} file")
    atlas = options.pop("atlas", None)
    if kind == "cycles":  # bifurcation diagram, multipliers, one orbit (plot/cycles.py)
        return cycles_chart(path, options, atlas)
    if atlas is not None:
        raise OptionError(f"{opt('atlas')} applies to cycles files (their bifurcation diagram), "
                          f"not to a {kind} file")
    if kind == "atlas":  # outcome maps and bifurcation diagrams (plot/atlas.py)
        from ..plot.atlas import atlas_figure

        for name in ("layout", "field", "axes"):
            if options.get(name):
                raise OptionError(f"{opt(name)} applies to sweeps, not to an atlas file "
                                  f"(an atlas takes {opt('speeds')} and {opt('at')})")

        from .atlas import AtlasResult

        return atlas_figure(AtlasResult.from_hdf5(path), speeds=parse_speed_list(options.get("speeds")),
                            at=parse_at(options.get("at")))
    if kind == "basin":  # critical-disturbance maps (plot/basin.py)
        return basin_chart(path, options, cycles)
    if kind not in ("sweep", "simulation"):  # every other kind draws itself (its .plot())
        from .protocol import result_class

        given = {name: value for name, value in options.items() if value not in (None, False, "", [])}
        for name in given:
            label = {"hopf": "Hopf"}.get(kind, kind)
            raise OptionError(f"{opt(name)} applies to sweeps and atlas files, not to a {label} file")
        figure: Figure = result_class(kind).from_hdf5(path).plot()
        return figure
    ChartOptions(**options).check(kind)
    if kind == "simulation":
        from .simulation import SimulationResult

        return simulation_figure(SimulationResult.from_hdf5(path))
    from .sweep import SweepResult

    # the eigenvalues (large for gain planes) only for the chart that draws them
    data = SweepResult.from_hdf5(path, eigenvalues=None)
    fig = figure_for(data, **options)
    if cycles is not None:
        folds, lines = folds_of(cycles)
        overlay_folds(fig, folds, cycles, lines)
    return fig


def cycles_chart(path: Path, options: dict[str, Any], atlas: str | Path | None = None) -> Figure:
    """A cycles file's chart (`hlstab.plot.cycles.cycles_figure`): ``at`` may fix ``branch``
    and ``point`` (the orbit drawn, indices into the file's branches and that branch's
    points); ``atlas``, an `hlstab atlas` file, adds its settled cycles on the branch's line
    (`atlas_cycles_on_line`)."""
    from .cycles import CyclesResult

    for name, value in options.items():
        if name != "at" and value not in (None, False, "", []):
            raise OptionError(f"{opt(name)} applies to sweeps and atlas files, not to a cycles "
                              f"file (a cycles file takes {opt('at')} branch=B point=K and "
                              f"{opt('atlas')})")
    res = CyclesResult.from_hdf5(path)
    at = parse_at(options.get("at"))
    picks: dict[str, int] = {}
    for name, value in at.items():
        if name not in ("branch", "point"):
            raise OptionError(f"{opt('at')}: a cycles file takes branch=B and point=K, not {name}")
        try:
            picks[name] = int(str(value))
        except ValueError:
            raise OptionError(f"{opt('at')}: {name} must be an integer index, got {value!r}") from None
    branch = picks.get("branch", 0)
    if not 0 <= branch < max(len(res.branches), 1):
        raise OptionError(f"{opt('at')}: branch={branch}: {path} has {len(res.branches)} branches "
                          f"(0 to {len(res.branches) - 1})")
    point = picks.get("point")
    if point is not None and res.branches and not 0 <= point < len(res.branches[branch]):
        raise OptionError(f"{opt('at')}: point={point}: branch {branch} of {path} has "
                          f"{len(res.branches[branch])} points (0 to {len(res.branches[branch]) - 1})")
    extra = None if atlas is None else atlas_cycles_on_line(res, atlas)
    figure: Figure = res.plot(branch=branch, point=point, atlas=extra)
    return figure


def atlas_cycles_on_line(res: Any, atlas: str | Path) -> dict[str, Any]:
    """The settled cycles of the atlas file ``atlas`` on the line of the cycles result ``res``:
    its points at the fixed values of ``res.fixed`` (``v_ratio``, ``kp`` or ``kd``; within
    1e-6 relative of an axis value, or the axis absent because the atlas fixed it there) that
    end in a limit cycle, over every other axis (offsets, directions), as
    ``{dim, "amplitude", "min_gap"}`` (SI); an `OptionError` when the atlas does not have
    the line or no point of it settles on a cycle."""
    import numpy as np

    from .atlas import AtlasResult

    table = AtlasResult.from_hdf5(atlas)
    ds = table.to_xarray()
    dim = res.dim
    if dim not in ds.dims:
        raise OptionError(f"{opt('atlas')}: {atlas} has no {dim} axis (the branch's parameter)")
    for name, value in res.fixed.items():
        if name not in ds.coords:
            raise OptionError(f"{opt('atlas')}: {atlas} has no {name} axis (fixed on the branch)")
        values = np.atleast_1d(np.asarray(ds[name].values, dtype=float))
        hit = np.flatnonzero(np.abs(values - value) <= 1e-6 * max(abs(value), 1.0))
        if hit.size == 0:
            raise OptionError(f"{opt('atlas')}: {atlas} has no {name} = {value:g} (the branch's "
                              f"line); its values: {', '.join(f'{x:g}' for x in values)}")
        if name in ds.dims:
            ds = ds.isel({name: int(hit[0])})
    keep = (ds["outcome"].values == table.outcome_names.index("limit_cycle")) & np.isfinite(
        ds["amplitude"].values)
    if not keep.any():
        raise OptionError(f"{opt('atlas')}: no point of {atlas} on the branch's line settles on "
                          "a limit cycle")
    x = np.broadcast_to(ds[dim].values.reshape([-1 if d == dim else 1 for d in ds["outcome"].dims]),
                        keep.shape)
    return {dim: x[keep], "amplitude": ds["amplitude"].values[keep],
            "min_gap": ds["min_gap"].values[keep]}


def fold_points_of(cycles: str | Path) -> Any:
    """The folds of cycles ``(v_ratio, kp, kd)`` (SI) of the `hlstab cycles` file ``cycles``;
    an `OptionError` if it holds none."""
    return folds_of(cycles)[0]


def folds_of(cycles: str | Path) -> tuple[Any, list[tuple[float, Any, Any, Any]]]:
    """The branch folds ``(n, 3)`` and the fold curves (``CyclesResult.fold_lines``) of the
    `hlstab cycles` file ``cycles``; an `OptionError` if it holds neither."""
    from .cycles import CyclesResult

    res = CyclesResult.from_hdf5(cycles)
    folds, lines = res.fold_points(), res.fold_lines()
    if folds.shape[0] == 0 and not lines:
        raise OptionError(f"{opt('cycles')}: {cycles} holds no fold of cycles")
    return folds, lines


def overlay_folds(fig: Figure, folds: Any, cycles: str | Path,
                  lines: list[tuple[float, Any, Any, Any]] | None = None) -> None:
    """Draw ``folds`` (``(n, 3)``: v_ratio, kp, kd) and the fold curves ``lines``
    (``(v_ratio, kp, kd, kd_hopf)``, with the bistable band down to the Hopf boundary) on the
    gain-plane panels of ``fig`` whose speed they have (the panels are labelled
    ``v_ratio=...``); an `OptionError` when the chart has no such panel or none of their
    speeds has a fold."""
    import numpy as np

    from ..plot.cycles import fold_overlay

    panels = []
    for ax in fig.axes:  # one speed a panel: "v_ratio=1.3" (an overlay's are ranges "A..B")
        label = str(ax.get_label())
        try:
            panels.append((ax, float(label.split(",")[0].removeprefix("v_ratio="))))
        except ValueError:
            continue
    if not panels:
        raise OptionError(f"{opt('cycles')} applies to the gain-plane panels of a sweep "
                          f"(not with {opt('layout')} overlay or {opt('axes')})")
    drawn = 0
    for ax, v in panels:
        near = np.abs(folds[:, 0] - v) <= 1e-6
        if near.any():
            fold_overlay(ax, folds[near, 1], folds[near, 2])
        here = [line for line in lines or [] if abs(line[0] - v) <= 1e-6]
        for _, kp, kd, kd_hopf in here:
            fold_overlay(ax, kp, kd, label="fold curve of cycles", kd_hopf=kd_hopf)
        drawn += bool(near.any() or here)
    if not drawn:
        speeds = {round(float(x), 6) for x in folds[:, 0]} | {round(x[0], 6) for x in lines or []}
        raise OptionError(f"{opt('cycles')}: {cycles} has folds at v/c_cr = "
                          f"{sorted(speeds)}, none at the speeds drawn")


def basin_chart(path: Path, options: dict[str, Any], cycles: str | Path | None = None) -> Figure:
    """A basin file's chart: maps per speed, or with ``axes`` one axis name (``kp``,
    ``kd``, ``v_ratio``) the critical offsets along it (the others fixed by ``at``).
    ``cycles``: an `hlstab cycles` file whose folds of cycles are drawn on the maps (those
    within 1e-6 of each map's speed)."""
    import numpy as np

    from ..plot.basin import basin_figure
    from .basin import BasinResult

    for name in ("layout", "field"):
        if options.get(name):
            raise OptionError(f"{opt(name)} applies to sweeps, not to a basin file (a basin "
                              f"takes {opt('speeds')}, {opt('at')} and {opt('axes')} = one axis)")
    axes = options.get("axes")
    along = (axes if isinstance(axes, str) else ",".join(axes)) if axes else None
    if along is not None and along not in ("kp", "kd", "v_ratio"):
        raise OptionError(f"{opt('axes')}: a basin file takes one axis, 'kp', 'kd' or 'v_ratio', "
                          f"got {along!r}")
    res = BasinResult.from_hdf5(path)
    wanted: list[float] = []
    v = np.asarray(res.axes.get("v_ratio", np.zeros(1)), dtype=float)
    for item in parse_speed_list(options.get("speeds")) or []:
        for part in str(item).split(","):
            try:
                if ":" in part:
                    a, b = (float(x) for x in part.split(":"))
                    wanted += [float(x) for x in v[(v >= a) & (v <= b)]]
                elif part.strip():
                    wanted.append(float(part))
            except ValueError:
                raise OptionError(f"{opt('speeds')}: {part!r} is not a speed or a range A:B") from None
    fold = None
    if cycles is not None:
        folds, lines = folds_of(cycles)
        shown = np.asarray(wanted or [float(x) for x in v])
        # a fold curve at a drawn speed: (kp, kd, kd_hopf) rows, the band drawn too
        here = [line for line in lines if np.isclose(line[0], shown, rtol=0, atol=1e-6).any()]
        near = np.isclose(folds[:, 0][:, None], shown[None, :], rtol=0, atol=1e-6).any(1)
        if here:
            fold = np.column_stack(here[0][1:])
        elif near.any():
            fold = folds[near, 1:]  # (kp, kd); the maps' speeds pick theirs
        else:
            speeds = {round(float(x), 6) for x in folds[:, 0]} | {round(x[0], 6) for x in lines}
            raise OptionError(f"{opt('cycles')}: {cycles} has folds at v/c_cr = "
                              f"{sorted(speeds)}, none at the speeds drawn")
    return basin_figure(res, speeds=wanted or None,
                        at={k: float(x) for k, x in parse_at(options.get("at")).items()}, along=along,
                        fold=fold)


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
    chart_format(out)
    if out.exists() and path.exists() and out.resolve() == path.resolve():
        raise UserError(f"{out}: the output would overwrite the result file")
    with style():
        return save_chart(build_figure(path, **options), out, path)


def chart_format(out: Path) -> str:
    """The chart format of ``out`` by its suffix (png, pdf or svg); else a `UserError`."""
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise UserError(f"{out}: unknown chart format {out.suffix or '(none)'!r}; "
                        "use .png, .pdf or .svg")
    return fmt


def save_chart(fig: Figure, out: str | Path, source: Path | None) -> Path:
    """Write ``fig`` to the chart file ``out`` (png, pdf or svg by its suffix) through
    `hlstab.results.files.write_safely`: never over ``source`` (the result file it was
    drawn from, symlinks followed), locked, atomic; reproducible metadata."""
    out = Path(out)
    fmt = chart_format(out)
    metadata: dict[str, Any] = {"Creator": f"hlstab {__version__}"}
    if fmt == "png":
        metadata = {"Software": f"hlstab {__version__} (matplotlib {mpl.__version__})"}
    elif fmt == "pdf":
        metadata["CreationDate"] = None
    elif fmt == "svg":
        metadata["Date"] = None
    return write_safely(out, lambda tmp: fig.savefig(tmp, format=fmt, dpi=SAVE_DPI, metadata=metadata),
                        inputs={"the result file": source}, what="chart")
