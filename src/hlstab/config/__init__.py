"""The validated configuration: schema, units and the TOML writer (docs/model.md section 3)."""

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .schema import (
        SWEEPABLE,
        Config,
        ConfigError,
        ControlConfig,
        GridAxis,
        GuidewayConfig,
        MagnetConfig,
        NumericsConfig,
        SimulationConfig,
        SuspensionConfig,
        SweepConfig,
        VehicleConfig,
        config_from_dict,
        load_config,
        parse_grid,
        read_config_file,
        reference_table,
    )
    from .units import UnitError, format_quantity, registry, to_si

_UNITS = ("UnitError", "format_quantity", "registry", "to_si")


def __getattr__(name: str) -> Any:
    """The schema and the units on first use, so that the pure-data parameter table
    (`hlstab.config.parameters`, imported by the plot package) loads no pydantic."""
    if name in __all__:
        module = importlib.import_module(".units" if name in _UNITS else ".schema", __name__)
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "SWEEPABLE",
    "Config",
    "ConfigError",
    "ControlConfig",
    "GridAxis",
    "GuidewayConfig",
    "MagnetConfig",
    "NumericsConfig",
    "SimulationConfig",
    "SuspensionConfig",
    "SweepConfig",
    "UnitError",
    "VehicleConfig",
    "config_from_dict",
    "format_quantity",
    "load_config",
    "parse_grid",
    "read_config_file",
    "reference_table",
    "registry",
    "to_si",
]
