"""The Python API: compute from Python, plot what you computed.

    import hlstab
    cfg = hlstab.load_config("configs/limit-cycle.toml")
    run = hlstab.simulate(cfg, v_ratio=1.3, Kd="20 kV*s/m")     # a SimulationResult
    fig = run.plot()                                            # a matplotlib Figure
    chart = hlstab.stability_map(cfg, v_ratio=[1.3])            # a SweepResult, in memory
    ds = chart.to_xarray()
    hlstab.eigenvalues(cfg, v_ratio=1.3, Kp="20 kV/m", Kd="40 kV*s/m")
    res = hlstab.open_result("results.h5")                      # what the CLI wrote

Keyword overrides take SI numbers or strings with units; they replace the config's
value of that name (``v_ratio``, ``Kp``, ``Kd`` of [control] or [simulation] for
`simulate`, the [sweep] grids for `stability_map`, and any other key of a
section: ``R``, ``EI``, ``duration`` ...).  Problems raise `ParameterError` (a
``ValueError``) naming the parameter.

Cheap to import: the physics, matplotlib and h5py load on first use.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import UserError

if TYPE_CHECKING:  # pragma: no cover - typing only
    from numpy.typing import NDArray

    from .config.schema import Config
    from .results.atlas import AtlasResult
    from .results.basin import BasinResult
    from .results.design import DesignResult
    from .results.hopf import HopfResult
    from .results.simulation import SimulationResult
    from .results.sweep import SweepResult

__all__ = ["ParameterError", "atlas", "basin", "cycles", "design", "eigenvalues", "hopf_points",
           "load_config", "open_result", "simulate", "stability_map"]


class ParameterError(UserError, ValueError):
    """A parameter of an `hlstab` call is wrong; the message names it and the problem."""


#: where an override name is looked for, by call (first section that has the key wins)
_SIMULATE_SECTIONS = ("simulation", "control", "magnet", "vehicle", "guideway", "suspension",
                      "numerics")
_SWEEP_SECTIONS = ("sweep", "control", "magnet", "vehicle", "guideway", "suspension",
                   "numerics")


#: the [sweep] keys that are the sweep's own grids (a scalar stays a one-value grid)
_GRID_NAMES = ("v_ratio", "Kp", "Kd", "k_c", "c_c", "guideway_model")


def _is_scalar(value: Any) -> bool:
    return isinstance(value, str | int | float | np.integer | np.floating) and not isinstance(
        value, bool)


def load_config(config: str | Path | Mapping[str, Any] | Config | None = None) -> Config:
    """A validated `hlstab.Config` from a TOML/YAML file, a mapping of sections
    (``{"magnet": {"R": "4 ohm"}}``) or ``None`` (the published case)."""
    from .config.schema import Config, config_from_dict
    from .config.schema import load_config as _load

    if isinstance(config, Config):
        return config
    if not (config is None or isinstance(config, str | Path | Mapping)):
        raise ParameterError(f"config: must be a file path, a mapping of sections, a Config or "
                             f"None, got {config!r}")
    try:
        if isinstance(config, Mapping):
            return config_from_dict(dict(config), source="config")
        return _load(config)
    except UserError as exc:
        raise ParameterError(str(exc)) from None


def with_overrides(config: Config | str | Path | Mapping[str, Any] | None,
                   overrides: Mapping[str, Any], sections: tuple[str, ...]) -> Config:
    """``config`` with each override ``name=value`` put into the first of ``sections``
    that has the key ``name`` (values: SI numbers or strings with units)."""
    from .config.schema import config_from_dict

    cfg = load_config(config)
    if not overrides:
        return cfg
    data = cfg.table()
    for name, value in overrides.items():
        if name == "guideway_model" and isinstance(value, str):  # one model: [guideway] model
            data.setdefault("guideway", {})["model"] = value
            continue
        order = sections
        if sections and sections[0] == "sweep" and name not in _GRID_NAMES and _is_scalar(value):
            order = (*sections[1:], "sweep")  # one value of a physical parameter: the physics
        section = next((s for s in order if name in type(getattr(cfg, s)).model_fields), None)
        if section is None:
            raise ParameterError(f"{name}: not a parameter of the config (see `hlstab info`)")
        if isinstance(value, np.ndarray):
            value = value.tolist()
        data.setdefault(section, {})[name] = list(value) if isinstance(value, tuple) else value
    try:
        return config_from_dict(data, source="overrides")
    except UserError as exc:
        message = str(exc).removeprefix("overrides: ")
        raise ParameterError(message) from None


def stability_map(config: Config | str | Path | Mapping[str, Any] | None = None, *,
                  path: str | Path | None = None, jobs: int = 1, verdicts_only: bool = False,
                  **overrides: Any) -> SweepResult:
    """The certified stability sweep of ``config`` (its [sweep] grids, with overrides such as
    ``v_ratio=[1.3]``, ``Kp={"start": 0, "stop": "60 kV/m", "num": 61}``), in memory.
    One value of a physical parameter (``R=8``) replaces the config's value (the result's
    ``R``, summary and attributes say 8 ohm); a list (``R=[5, 8]``) makes it an axis.
    The overrides are recorded in the result (attribute ``overrides``, JSON).

    Returns a `SweepResult`; with ``path`` it is also
    written there (the file ``hlstab sweep`` writes).  ``jobs`` parallel workers."""
    cfg = with_overrides(config, overrides, _SWEEP_SECTIONS)
    check_jobs(jobs)
    check_flag("verdicts_only", verdicts_only)
    from .runs import sweep as runs

    # the engine checks the c_d > 0 rule (once, a ConfigError naming [section] c_d), however
    # a beam enters the sweep
    result = _compute_sweep(cfg, runs, jobs, verdicts_only)
    if overrides:
        import json

        from .results.io import override_text

        result.attrs["overrides"] = json.dumps({k: override_text(v) for k, v in overrides.items()})
    if path is not None:
        result.to_hdf5(path)
    return result


def check_jobs(jobs: Any) -> None:
    """``jobs``: a positive number of workers or -1 (all cores); else `ParameterError`."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ParameterError(f"jobs: must be a positive number of workers or -1, got {jobs!r}")


def check_flag(name: str, value: Any) -> None:
    """A flag must be ``True`` or ``False`` (``"no"`` is not ``False``); else `ParameterError`."""
    if not isinstance(value, bool | np.bool_):
        raise ParameterError(f"{name}: must be True or False, got {value!r}")


def _compute_sweep(cfg: Config, runs: Any, jobs: int, verdicts_only: bool) -> SweepResult:
    """The slices of ``cfg``'s sweep by the engine of `hlstab.runs.sweep`, in memory."""
    result: SweepResult = runs.compute_sweep(cfg, jobs=jobs, verdicts_only=verdicts_only)
    return result


def eigenvalues(config: Config | str | Path | Mapping[str, Any] | None = None, *,
                v_ratio: float | str, Kp: float | str, Kd: float | str,
                **overrides: Any) -> NDArray[np.complex128]:
    """The eigenvalues (1/s) of the vehicle on the guideway at one speed and gain pair:
    the vehicle modes sorted by imaginary part, then the further zeros of ``chi`` on the
    physical sheet that the sweep locates (docs/model.md sections 5-6); NaN where a mode was
    not located is dropped."""
    for name, value in (("v_ratio", v_ratio), ("Kp", Kp), ("Kd", Kd)):
        if isinstance(value, list | tuple | np.ndarray | Mapping):
            raise ParameterError(f"{name}: one value, got {value!r} (stability_map takes grids)")
    res = stability_map(config, v_ratio=[v_ratio], Kp=[Kp], Kd=[Kd], **overrides)
    assert res.eigenvalues is not None
    ev = res.eigenvalues[0, 0, 0]
    return ev[np.isfinite(ev)]


def simulate(config: Config | str | Path | Mapping[str, Any] | None = None, *,
             solver: str | None = None, **overrides: Any) -> SimulationResult:
    """The nonlinear time history of ``config``'s [simulation] case (overrides such as
    ``v_ratio=1.3``, ``Kd="20 kV*s/m"``, ``duration="2 s"``), as a
    `SimulationResult` (``.plot()``, ``.to_hdf5(path)``,
    ``.to_xarray()``, ``.summary()``).  A vehicle of several magnets (``[vehicle] magnets``,
    or ``magnets=["-6 m", "6 m"], body="rigid", J="91800 kg*m^2"``) gives series over
    ``(time, magnet)`` and ``.positions`` (docs/model.md section 14)."""
    if solver is not None and solver not in ("fast", "reference"):
        raise ParameterError(f"solver: must be 'fast' or 'reference', got {solver!r}")
    cfg = with_overrides(config, overrides, _SIMULATE_SECTIONS)
    from .results.io import provenance
    from .runs.simulation import run_simulation

    try:
        result = run_simulation(cfg, solver)
    except UserError as exc:  # e.g. an initial state outside the admissible gap
        raise ParameterError(str(exc)) from None
    result.provenance = provenance(cfg, "simulation", overrides)  # to_hdf5 needs no config
    return result


def open_result(path: str | Path) -> SweepResult | SimulationResult | HopfResult | Any:
    """Read (and validate) the hlstab result file at ``path``: a `SweepResult`, a
    `SimulationResult`, a `HopfResult` or an atlas result, by the file's ``kind`` (SI units
    throughout).  Its
    ``.plot(**options)`` returns a `matplotlib.figure.Figure`, drawn as
    ``hlstab plot`` draws it and with the same options: ``speeds``, ``layout``,
    ``field``, ``axes`` and ``at``:

        import hlstab
        res = hlstab.open_result("compare.h5")
        fig = res.plot(speeds=[1.3])                          # the guideway comparison
        fig = res.plot(axes="v_ratio,guideway_model", at={"kp": 20e3, "kd": 20e3})
        fig.savefig("chart.png", dpi=200)

    A file that is not an hlstab result raises `hlstab.errors.UserError`.
    """
    from .results.read import open_result as _open

    if isinstance(path, bool) or not isinstance(path, str | Path):
        raise ParameterError(f"path: must be a file path (str or pathlib.Path), got {path!r}")
    return _open(path)


# --------------------------------------------------------------------------- Hopf points
# (docs/model.md section 11; the result class is `hlstab.results.hopf.HopfResult`)

#: where a keyword override of `hopf_points` is looked for (scalar parameters first; [sweep]
#: last, for v_ratio)
_HOPF_SECTIONS = ("magnet", "vehicle", "guideway", "suspension", "control", "numerics", "sweep")
#: speed step (v/c_cr) of the along-speed scan before root refinement in v (161 samples
#: over the published 0.1-2.0)
SPEED_STEP = 1.9 / 160


def _gain(name: str, value: Any, unit: str) -> float:
    import math

    from .config.parameters import find
    from .config.units import UnitError, to_si

    if isinstance(value, bool) or isinstance(value, list | tuple | np.ndarray | Mapping):
        raise ParameterError(f"{name}: one value, got {value!r}")
    try:
        si = to_si(value, unit)
    except UnitError as exc:
        raise ParameterError(f"{name}: {exc}") from None
    row = find(name)
    assert row is not None  # Kp, Kd: rows of the parameter table
    valid = row.valid
    if not (math.isfinite(si) and valid.low <= si <= valid.high):
        raise ParameterError(f"{name}: must be within {valid.low:g} to {valid.high:g} {unit}, "
                             f"got {si:g}")
    return si


def _speed(name: str, value: Any) -> float:
    from .config.parameters import V_RATIO_RANGE

    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ParameterError(f"{name}: must be a number, got {value!r}")
    v = float(value)
    if not v >= 0:
        raise ParameterError(f"{name}: speeds must be >= 0, got {v:g}")
    if not v <= V_RATIO_RANGE.high:
        raise ParameterError(f"{name}: speeds must be <= {V_RATIO_RANGE.high:g} c_cr, got {v:g}")
    return v


def hopf_points(config: Config | str | Path | Mapping[str, Any] | None = None, *,
                v_ratio: float | None = None, Kp: Any = None, Kd: Any = None,
                v_range: tuple[float, float] | None = None, **overrides: Any) -> HopfResult:
    """Every Hopf point of a line of the gain plane, or of one gain pair along speed
    (docs/model.md section 11), as a `hlstab.results.hopf.HopfResult`.

    ``v_ratio`` with one of ``Kp`` (V/m or a string with units) or ``Kd``: the line at that
    speed.  ``Kp`` and ``Kd`` without ``v_ratio``: along speed over the range of
    ``[sweep] v_ratio``.  Other keyword overrides as in `stability_map`
    (``R=8``, ``EI="30e6 kN*m^2"``, ``guideway_model="lumped"`` ...).  ``v_range=(lo, hi)``
    replaces the range of the scan along speed.  Each point carries the count of the other
    unstable eigenvalues (``n_other_unstable``): where it is positive the cycle is not
    stable whatever its criticality.  A vehicle of several magnets ([vehicle] magnets,
    docs/model.md section 14) gets the points of its ``N`` curves, ``ell`` for the largest gap
    amplitude and each point's gap pattern (``gap_shape``).  Raises `ParameterError`.
    """
    from .linear.hopf import MagnetOnGuideway, NotApplicableError
    from .model.bridge import build_model
    from .results.io import override_text, provenance

    cfg = with_overrides(config, overrides, _HOPF_SECTIONS)
    kp = None if Kp is None else _gain("Kp", Kp, "V/m")
    kd = None if Kd is None else _gain("Kd", Kd, "V*s/m")
    model = build_model(cfg, several_magnets=True)
    try:
        m = MagnetOnGuideway.from_model(model, 0.0)
    except NotApplicableError as exc:
        raise ParameterError(f"[suspension] kind: {exc}") from None
    common: dict[str, Any] = {
        "c_cr": model.critical_speed, "R": model.suspension.R, "kp_min": model.suspension.Kp_min,
        "guideway_model": cfg.guideway.model,
        "overrides": {k: override_text(v) for k, v in overrides.items()},
        "provenance": provenance(cfg, "hopf", overrides),
    }
    several = model.n_magnets > 1
    if several:  # N magnets (docs/model.md section 14): matrix null vectors
        array = model.magnet_array()
        common.update(magnets=array.positions, body=array.body)
    if v_ratio is not None:
        v = _speed("v_ratio", v_ratio)
        if v_range is not None:
            raise ParameterError("v_range: applies along speed (Kp and Kd without v_ratio)")
        if (kp is None) == (kd is None):
            raise ParameterError("Kp, Kd: with v_ratio give exactly one of them (the line of "
                                 "fixed Kp or of fixed Kd)")
        if several:
            common["kp_min"] = float(np.max(model.array_steady_state(v).Kp_min))
            return _hopf_array_line(array.characteristic(model.speed(v)), v, (kp, kd), common)
        return _hopf_line(m.at_speed(model.speed(v)), v, kp, kd, common)
    if kp is None or kd is None:
        raise ParameterError("v_ratio: give v_ratio with Kp or Kd (a line of the gain plane), "
                             "or both Kp and Kd without v_ratio (along speed)")
    if v_range is None:
        speeds = cfg.sweep.v_ratio.array
    else:
        if not isinstance(v_range, list | tuple | np.ndarray) or len(v_range) != 2:
            raise ParameterError(f"v_range: must be (low, high), got {v_range!r}")
        speeds = np.array([_speed("v_range", x) for x in v_range])
    lo, hi = float(speeds.min()), float(speeds.max())
    if not hi > lo:
        raise ParameterError(f"[sweep] v_ratio: (or v_range) is the single speed {lo:g}; "
                             "the scan along speed needs a range")
    if several:
        common["kp_min"] = float(np.max(model.array_steady_state(lo).Kp_min))
        return _hopf_array_speed(array, model.critical_speed, (lo, hi), (kp, kd), common)
    return _hopf_along_speed(m, model.critical_speed, (lo, hi), (kp, kd), common)


def _hopf_line(m: Any, v_ratio: float, kp: float | None, kd: float | None,
               common: dict[str, Any]) -> HopfResult:
    from .linear.hopf import hopf_on_line, other_unstable
    from .results.hopf import HopfResult

    pts = hopf_on_line(m, kp=kp, kd=kd)
    query = "kp" if kp is not None else "kd"
    fixed = {"v_ratio": v_ratio, query: float(kp if kp is not None else kd)}  # type: ignore[arg-type]
    others = other_unstable(m, pts, "kd" if query == "kp" else "kp")
    return HopfResult(query=query, points=pts, v_ratio=np.full(len(pts), v_ratio), fixed=fixed,
                      n_other_unstable=others, **common)


def _hopf_along_speed(m: Any, c_cr: float, span: tuple[float, float], gains: tuple[float, float],
                      common: dict[str, Any]) -> HopfResult:
    from .linear.hopf import other_unstable, speed_crossings
    from .results.hopf import HopfResult

    n = max(11, int(np.ceil((span[1] - span[0]) / SPEED_STEP)) + 1)
    grid = np.linspace(span[0], span[1], n) * c_cr
    pts = speed_crossings(m, grid, gains[0], gains[1])
    pts = pts.take(np.argsort(pts.v))
    others = other_unstable(m, pts, "kd")
    return HopfResult(query="speed", points=pts, v_ratio=pts.v / c_cr,
                      fixed={"kp": gains[0], "kd": gains[1]}, speed_range=span,
                      n_other_unstable=others, **common)


def _hopf_array_line(char: Any, v_ratio: float, gains: tuple[float | None, float | None],
                     common: dict[str, Any]) -> HopfResult:
    """`_hopf_line` for ``N`` magnets (`hlstab.linear.array_hopf`)."""
    from .linear.array_hopf import array_hopf_on_line, array_other_unstable
    from .results.hopf import HopfResult

    kp, kd = gains
    got = array_hopf_on_line(char, kp=kp, kd=kd)
    query = "kp" if kp is not None else "kd"
    fixed = {"v_ratio": v_ratio, query: float(kp if kp is not None else kd)}  # type: ignore[arg-type]
    others = array_other_unstable(char, got.points, "kd" if query == "kp" else "kp")
    return HopfResult(query=query, points=got.points, v_ratio=np.full(len(got), v_ratio),
                      fixed=fixed, n_other_unstable=others, gap_shape=got.shape, **common)


def _hopf_array_speed(array: Any, c_cr: float, span: tuple[float, float],
                      gains: tuple[float, float], common: dict[str, Any]) -> HopfResult:
    """`_hopf_along_speed` for ``N`` magnets (one certified count per point, at its speed)."""
    from .linear.array_hopf import array_other_unstable, array_speed_crossings
    from .results.hopf import HopfResult

    n = max(11, int(np.ceil((span[1] - span[0]) / SPEED_STEP)) + 1)
    grid = np.linspace(span[0], span[1], n) * c_cr
    got = array_speed_crossings(array, grid, gains[0], gains[1])
    got = got.take(np.argsort(got.points.v))
    others = np.array([array_other_unstable(array.characteristic(float(v)),
                                            got.points.take(np.array([k])), "kd")[0]
                       for k, v in enumerate(got.points.v)], dtype=np.int8)  # one per point
    return HopfResult(query="speed", points=got.points, v_ratio=got.points.v / c_cr,
                      fixed={"kp": gains[0], "kd": gains[1]}, speed_range=span,
                      n_other_unstable=others, gap_shape=got.shape, **common)


# --------------------------------------------------------------------------- atlas
# (block of house-atlas: the compute entry of `hlstab atlas`, docs/model.md section 12)

#: where an `atlas` override is looked for ([atlas] first: its grids and run settings)
_ATLAS_SECTIONS = ("atlas", "control", "magnet", "vehicle", "guideway", "suspension", "numerics")


def atlas(config: Config | str | Path | Mapping[str, Any] | None = None, *,
          path: str | Path | None = None, jobs: int = 1, output: str | Path | None = None,
          **overrides: Any) -> AtlasResult:
    """The nonlinear outcome map of ``config``'s [atlas] grids (overrides such as
    ``Kp={"start": "10 kV/m", "stop": "50 kV/m", "num": 21}``, ``duration="10 s"``,
    ``R=[4, 12]``), as an `AtlasResult` (``.plot()``, ``.to_xarray()``, ``.summary()``).

    With ``path`` it is also written there (the file ``hlstab atlas`` writes; ``output`` is
    a deprecated alias).  ``jobs`` parallel workers (``-1``: all cores).  Problems raise
    `ParameterError` naming the parameter."""
    import warnings

    if output is not None:
        warnings.warn("hlstab.atlas(output=...) is deprecated; use path=...", DeprecationWarning,
                      stacklevel=2)
        if path is not None:
            raise ParameterError("output: give path only (output is its deprecated alias)")
        path = output
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ParameterError(f"jobs: must be a positive number of workers or -1, got {jobs!r}")
    if path is not None and not isinstance(path, str | Path):
        raise ParameterError(f"path: a file name, got {type(path).__name__} {path!r}")
    cfg = with_overrides(config, overrides, _ATLAS_SECTIONS)
    import tempfile

    from .results.atlas import AtlasResult
    from .runs.atlas import run_atlas

    try:
        if path is not None:
            inputs = {"the config file": config if isinstance(config, str | Path) else None}
            return AtlasResult.from_hdf5(run_atlas(cfg, path, jobs=jobs, inputs=inputs))
        with tempfile.TemporaryDirectory() as tmp:
            res = AtlasResult.from_hdf5(run_atlas(cfg, Path(tmp) / "atlas.h5", jobs=jobs))
    except UserError as exc:
        if isinstance(exc, ParameterError):
            raise
        raise ParameterError(str(exc).removeprefix("<config>: ")) from None
    res.path = None
    return res


# --------------------------------------------------------------------------- cycles (issue 20)
# Periodic orbits: branches of cycles from the Hopf points of a line (docs/model.md section 13).


def cycles(config: Config | str | Path | Mapping[str, Any] | None = None, *,  # noqa: PLR0913
           along: str | None = None, v_ratio: float | None = None, kp: float | str | None = None,
           kd: float | str | None = None, start: str | None = None, to: float | str | None = None,
           harmonics: int | None = None, max_points: int | None = None,
           path: str | Path | None = None, method: str | None = None,
           fold_curve: bool = False, fold_to: float | str | None = None,
           fold_points: int = 50) -> Any:
    """Branches of periodic orbits from every Hopf point on a line: ``along="Kd"`` at fixed
    ``v_ratio`` and ``kp``, ``"Kp"`` at fixed ``kd``, ``"v_ratio"`` at fixed gains; or,
    with ``start="cycle"``, from the cycle `simulate` settles on at the point, both ways.
    Gains in SI or with units (``kp="20 kV/m"``); ``to`` ends the branches there. What is
    not given comes from the config: ``[cycles]``, the speed from ``[cycles]`` or
    ``[simulation]`` ``v_ratio``, the gains from ``[control]``. ``method``: ``"auto"``
    (default: harmonic balance with the exact receptance and Hill's multipliers while the
    cycle is smooth, shooting with saltation matrices from the clamp onset on),
    ``"harmonic_balance"`` or ``"shooting"`` (along ``Kp`` or ``Kd`` only); each point
    records the method that made it.
    ``along`` may also be a physical [sweep] axis (``"R"``, ``"M"``, ``"gap"``, ``"EI"`` ...)
    at both gains and ``v_ratio``, by harmonic balance: from a settled cycle, or from every
    Hopf point between the config's value and ``to`` (needed then, in the axis's unit, e.g.
    ``to="7 ohm"``; no Hopf point there is a `ParameterError` naming ``to``)::

        res = hlstab.cycles(v_ratio=1.3, kp="20 kV/m", kd="36 kV*s/m", along="R", to="7 ohm")

    Returns a `hlstab.results.cycles.CyclesResult` (``.summary()``, ``.to_dict()``,
    ``.plot()``, ``.to_hdf5(path)``); with ``path`` it is also written there (the file
    ``hlstab cycles -o`` writes), as `stability_map` and `atlas` do::

        res = hlstab.cycles(v_ratio=1.3, kp="20 kV/m", along="Kd", to="60 kV*s/m")

    ``fold_curve=True`` (along ``Kd``) also follows the first fold of every branch in
    ``Kp`` (`hlstab.runs.fold_curves`): to both sides, or towards ``fold_to`` (V/m or with
    units), at most ``fold_points`` points a direction (``res.fold_curves``).
    """
    from .config.parameters import SWEEPABLE, parameter
    from .config.units import UnitError, to_si
    from .runs.cycles import ALONG, AXES, CyclesQuery, compute_cycles

    def si(name: str, value: float | str | None, unit: str) -> float | None:
        if value is None:
            return None
        try:
            return float(to_si(value, unit))
        except (UnitError, ValueError) as exc:
            raise ParameterError(f"{name}: {exc}") from None

    cfg = load_config(config)
    along = along or cfg.cycles.along
    if along not in ALONG and along not in AXES:
        raise ParameterError(f"along: must be 'Kd', 'Kp', 'v_ratio' or a [sweep] axis "
                             f"({', '.join(AXES)}), got {along!r}")
    to_unit = ({"kd": "V*s/m", "kp": "V/m", "v": "1"}[ALONG[along]] if along in ALONG
               else parameter(SWEEPABLE[along], along).unit)
    q = CyclesQuery.from_config(cfg, along=along, start=start, to=si("to", to, to_unit),
                                v_ratio=v_ratio, kp=si("kp", kp, "V/m"), kd=si("kd", kd, "V*s/m"),
                                harmonics=harmonics, max_points=max_points, method=method)
    fold_to_si = si("fold_to", fold_to, "V/m")
    if fold_curve and ALONG.get(along) != "kd":
        raise ParameterError(f"fold_curve: needs along='Kd', got {along!r}")
    from .runs.fold_curves import MAX_FOLD_POINTS, add_fold_curves

    if fold_curve and not 2 <= fold_points <= MAX_FOLD_POINTS:
        raise ParameterError(f"fold_points: must be in [2, {MAX_FOLD_POINTS}], got {fold_points}")
    try:
        q.check(cfg)
        if q.start == "cycle":  # the settled cycle of a simulation at the point
            q = settled_cycle(cfg, q)
        result = compute_cycles(cfg, q)
        if fold_curve:  # the fold curves in (Kp, Kd) from the branches' folds
            result = add_fold_curves(cfg, result, fold_to_si, fold_points)
    except UserError as exc:
        raise ParameterError(str(exc)) from None
    if path is not None:
        result.to_hdf5(path)
    return result


def settled_cycle(cfg: Config, q: Any) -> Any:
    """``q`` (a `hlstab.runs.cycles.CyclesQuery`) with the last period of `simulate`
    at its point as ``samples``; a `ParameterError` unless the run settles on a cycle."""
    from dataclasses import replace

    sim = simulate(cfg, v_ratio=q.v_ratio, Kp=q.kp, Kd=q.kd)
    if sim.outcome != "limit_cycle":
        raise ParameterError(f"from: the simulation at the point ends in {sim.outcome!r}, not a "
                             "settled limit cycle (start from a Hopf point or another point)")
    tr, period = sim.trajectory, float(sim.cycle.period)
    n = max(8 * q.harmonics + 8, 256)
    t = tr.time[-1] - period + np.arange(n) / n * period
    return replace(q, samples=(np.interp(t, tr.time, tr.gap), np.interp(t, tr.time, tr.current),
                               period))


# --------------------------------------------------------------------------- basin (basin helper)
# critical disturbances and gain design (docs/model.md section 13)

_BASIN_SECTIONS = ("basin", "simulation", "control", "magnet", "vehicle", "guideway", "suspension",
                   "numerics")


def basin(config: Config | str | Path | Mapping[str, Any] | None = None, *,
          path: str | Path | None = None, jobs: int = 1, **overrides: Any) -> BasinResult:
    """The critical-disturbance map of ``config``'s [basin] grids (overrides such as
    ``Kp={"start": 0, "stop": "60 kV/m", "num": 41}``, ``v_ratio=[1.3]``,
    ``tolerance="0.1 mm"``): per linearly stable point the critical closing and opening
    gap offsets (m), as a `BasinResult` (``.plot()``, ``.to_xarray()``, ``.summary()``);
    written to ``path`` when given (the file ``hlstab basin`` writes), else through a
    temporary file.  ``jobs`` parallel workers."""
    import tempfile

    from .results.basin import BasinResult
    from .runs.basin import run_basin

    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ParameterError(f"jobs: must be a positive number of workers or -1, got {jobs!r}")
    cfg = with_overrides(config, overrides, _BASIN_SECTIONS)
    try:
        if path is not None:
            return BasinResult.from_hdf5(run_basin(cfg, path, jobs=jobs))
        with tempfile.TemporaryDirectory() as tmp:
            res = BasinResult.from_hdf5(run_basin(cfg, Path(tmp) / "basin.h5", jobs=jobs))
            res.path = None
            return res
    except UserError as exc:
        if isinstance(exc, ValueError):
            raise
        raise ParameterError(str(exc)) from None


def design(  # noqa: PLR0913 - keyword options of the command, as in hlstab design
        config: Config | str | Path | Mapping[str, Any] | None = None, *,
           disturbance: float | str, decay_margin: float | str = 0.5, jobs: int = 1,
           path: str | Path | None = None, resume: bool = False,
           **overrides: Any) -> DesignResult:
    """The gain design over ``config``'s [sweep] speeds and gain grid (overrides of [sweep]
    and [basin] keys such as ``v_ratio={"start": 0.1, "stop": 2.0, "num": 20}``,
    ``duration="10 s"``): the pairs linearly stable with a decay rate above
    ``decay_margin`` (1/s) at every speed whose critical offsets exceed ``disturbance``
    (m, or a string with units: ``"3 mm"``) at every speed, and the recommended pair, as a
    `hlstab.results.design.DesignResult` (``.to_dict()``, ``.summary()``, ``.plot()``,
    ``.to_xarray()``, ``.to_hdf5()``).  With ``path`` (``.h5``) the file ``hlstab design``
    writes, its finished speeds kept in ``path.parts/`` while it runs (``resume=True``
    continues an interrupted design bit-identically); without, in memory only."""
    from .config.units import to_si
    from .runs.design import run_design

    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ParameterError(f"jobs: must be a positive number of workers or -1, got {jobs!r}")
    try:
        dist, margin = to_si(disturbance, "m"), to_si(decay_margin, "1/s")
    except ValueError as exc:
        raise ParameterError(f"disturbance / decay_margin: {exc}") from None
    if path is not None and Path(path).suffix.lower() not in (".h5", ".hdf5"):
        raise ParameterError(f"path: {path}: a design file is HDF5 (.h5); a chart: .plot(output)")
    sweep_keys = {k: v for k, v in overrides.items() if k in ("v_ratio", "Kp", "Kd")}
    cfg = with_overrides(config, sweep_keys, _SWEEP_SECTIONS)
    cfg = with_overrides(cfg, {k: v for k, v in overrides.items() if k not in sweep_keys},
                         _BASIN_SECTIONS)
    try:
        return run_design(cfg, float(dist), float(margin), path, jobs=jobs, resume=resume,
                          overrides=overrides)
    except UserError as exc:
        message = str(exc).replace("--disturbance", "disturbance").replace("--decay-margin",
                                                                             "decay_margin")
        raise ParameterError(message) from None
