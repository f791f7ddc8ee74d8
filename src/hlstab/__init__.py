"""hlstab: certified stability of electromagnetically suspended vehicles on flexible guideways.

The physics is specified in docs/model.md. The subpackages follow the flow of data:

* `hlstab.config` - the validated configuration (schema, units);
* `hlstab.model` - pure physics: guideway receptance, magnet, ``chi(s)``;
* `hlstab.linear` - certified counts, eigenvalues, D-decomposition boundaries;
* `hlstab.nonlinear` - kernel, rational fit, time-domain solvers, classification;
* `hlstab.runs` - parallel sweeps, parts store, resume;
* `hlstab.results` - one class per result kind (computed or read), HDF5, provenance;
* `hlstab.plot` - charts of results;
* `hlstab.cli` - the ``hlstab`` command line.

The Python API (`hlstab.api`), imported on first use so that ``import hlstab``
stays light:

    import hlstab
    cfg = hlstab.load_config("configs/limit-cycle.toml")
    hlstab.simulate(cfg, v_ratio=1.3, Kd="20 kV*s/m").plot()
    hlstab.stability_map(cfg, v_ratio=[1.3]).to_xarray()
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ._version import __version__

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .api import (
        ParameterError,
        atlas,
        basin,
        design,
        eigenvalues,
        hopf_points,
        load_config,
        open_result,
        simulate,
        stability_map,
    )
    from .config.schema import Config
    from .results.atlas import AtlasResult
    from .results.basin import BasinResult
    from .results.cycles import CyclesResult
    from .results.design import DesignResult
    from .results.hopf import HopfResult
    from .results.simulation import SimulationResult
    from .results.sweep import SweepResult

#: public name -> (module, attribute), imported on first access
_LAZY = {
    "load_config": ("hlstab.api", "load_config"),
    "eigenvalues": ("hlstab.api", "eigenvalues"),
    "stability_map": ("hlstab.api", "stability_map"),
    "simulate": ("hlstab.api", "simulate"),
    "open_result": ("hlstab.api", "open_result"),
    "ParameterError": ("hlstab.api", "ParameterError"),
    "Config": ("hlstab.config.schema", "Config"),
    "SweepResult": ("hlstab.results.sweep", "SweepResult"),
    "hopf_points": ("hlstab.api", "hopf_points"),
    "HopfResult": ("hlstab.results.hopf", "HopfResult"),
    "SimulationResult": ("hlstab.results.simulation", "SimulationResult"),
    "atlas": ("hlstab.api", "atlas"),
    "AtlasResult": ("hlstab.results.atlas", "AtlasResult"),
    "cycles": ("hlstab.api", "cycles"),  # issue 20: periodic orbits
    "basin": ("hlstab.api", "basin"),  # issue 21: critical disturbances
    "design": ("hlstab.api", "design"),  # issue 21: gain design
    "BasinResult": ("hlstab.results.basin", "BasinResult"),
    "CyclesResult": ("hlstab.results.cycles", "CyclesResult"),
    "DesignResult": ("hlstab.results.design", "DesignResult"),
}

__all__ = ["AtlasResult", "BasinResult", "Config", "CyclesResult", "DesignResult", "HopfResult",
           "ParameterError", "SimulationResult", "SweepResult", "__version__", "atlas", "basin",
           "cycles", "design", "eigenvalues", "hopf_points", "load_config", "open_result", "simulate",
           "stability_map"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'hlstab' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
