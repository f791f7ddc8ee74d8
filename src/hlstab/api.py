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
    from .results.simulation import SimulationResult
    from .results.sweep import SweepResult
    from .runs.design import DesignResult

__all__ = ["ParameterError", "atlas", "basin", "design", "eigenvalues", "load_config", "open_result",
           "simulate", "stability_map"]


class ParameterError(UserError, ValueError):
    """A parameter of an `hlstab` call is wrong; the message names it and the problem."""


#: where an override name is looked for, by call (first section that has the key wins)
_SIMULATE_SECTIONS = ("simulation", "control", "magnet", "vehicle", "guideway", "suspension",
                      "numerics")
_SWEEP_SECTIONS = ("sweep", "control", "magnet", "vehicle", "guideway", "suspension",
                   "numerics")


def load_config(config: str | Path | Mapping[str, Any] | Config | None = None) -> Config:
    """A validated `hlstab.Config` from a TOML/YAML file, a mapping of sections
    (``{"magnet": {"R": "4 ohm"}}``) or ``None`` (the published case)."""
    from .config.schema import Config, config_from_dict
    from .config.schema import load_config as _load

    if isinstance(config, Config):
        return config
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
        section = next((s for s in sections if name in type(getattr(cfg, s)).model_fields), None)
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

    Returns a `SweepResult`; with ``path`` it is also
    written there (the file ``hlstab sweep`` writes).  ``jobs`` parallel workers."""
    cfg = with_overrides(config, overrides, _SWEEP_SECTIONS)
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ParameterError(f"jobs: must be a positive number of workers or -1, got {jobs!r}")
    from .runs import sweep as runs

    cfg.check_sweep()  # the c_d > 0 rule, however a beam enters the sweep
    result = _compute_sweep(cfg, runs, jobs, verdicts_only)
    if path is not None:
        result.to_hdf5(path)
    return result


def _compute_sweep(cfg: Config, runs: Any, jobs: int, verdicts_only: bool) -> SweepResult:
    """The slices of ``cfg``'s sweep by the engine of `hlstab.runs.sweep`, in memory."""
    result: SweepResult = runs.compute_sweep(cfg, jobs=jobs, verdicts_only=verdicts_only)
    return result


def eigenvalues(config: Config | str | Path | Mapping[str, Any] | None = None, *,
                v_ratio: float | str, Kp: float | str, Kd: float | str,  # noqa: N803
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
    ``.to_xarray()``, ``.summary()``)."""
    if solver is not None and solver not in ("fast", "reference"):
        raise ParameterError(f"solver: must be 'fast' or 'reference', got {solver!r}")
    cfg = with_overrides(config, overrides, _SIMULATE_SECTIONS)
    from .results.io import provenance
    from .runs.simulation import run_simulation

    try:
        result = run_simulation(cfg, solver)
    except UserError as exc:  # e.g. an initial state outside the admissible gap
        raise ParameterError(str(exc)) from None
    result.provenance = provenance(cfg, "simulation")  # so that to_hdf5 needs no config
    return result


def open_result(path: str | Path) -> SweepResult | SimulationResult:
    """Read the hlstab result file at ``path``: a
    `SweepResult` or a
    `SimulationResult` (SI units throughout).  Its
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

    return _open(path)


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
            return AtlasResult.from_hdf5(run_atlas(cfg, path, jobs=jobs))
        with tempfile.TemporaryDirectory() as tmp:
            res = AtlasResult.from_hdf5(run_atlas(cfg, Path(tmp) / "atlas.h5", jobs=jobs))
    except UserError as exc:
        if isinstance(exc, ParameterError):
            raise
        raise ParameterError(str(exc).removeprefix("<config>: ")) from None
    res.path = None
    return res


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


def design(config: Config | str | Path | Mapping[str, Any] | None = None, *,
           disturbance: float | str, decay_margin: float | str = 0.5, jobs: int = 1,
           **overrides: Any) -> DesignResult:
    """The gain design over ``config``'s [sweep] speeds and gain grid (overrides of [sweep]
    and [basin] keys such as ``v_ratio={"start": 0.1, "stop": 2.0, "num": 20}``,
    ``duration="10 s"``): the pairs linearly stable with a decay rate above
    ``decay_margin`` (1/s) at every speed whose critical offsets exceed ``disturbance``
    (m, or a string with units: ``"3 mm"``) at every speed, and the recommended pair, as a
    `hlstab.runs.design.DesignResult` (``.to_dict()``, ``.summary()``, ``.plot()``)."""
    from .config.units import to_si
    from .runs.design import run_design

    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ParameterError(f"jobs: must be a positive number of workers or -1, got {jobs!r}")
    try:
        dist, margin = to_si(disturbance, "m"), to_si(decay_margin, "1/s")
    except ValueError as exc:
        raise ParameterError(f"disturbance / decay_margin: {exc}") from None
    sweep_keys = {k: v for k, v in overrides.items() if k in ("v_ratio", "Kp", "Kd")}
    cfg = with_overrides(config, sweep_keys, _SWEEP_SECTIONS)
    cfg = with_overrides(cfg, {k: v for k, v in overrides.items() if k not in sweep_keys},
                         _BASIN_SECTIONS)
    try:
        return run_design(cfg, float(dist), float(margin), jobs=jobs)
    except UserError as exc:
        message = str(exc).replace("--disturbance", "disturbance").replace("--decay-margin",
                                                                             "decay_margin")
        raise ParameterError(message) from None
