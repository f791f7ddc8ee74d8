"""What the charts are handed: result objects, read through the attributes that the result
protocol documents (`hlstab.results.protocol`), never imported from `hlstab.results`
(the plot layer sits below the results layer; docs/development.md)."""

from __future__ import annotations

from typing import Any, TypeAlias

__all__ = ["SimulationData", "SweepData"]

#: a `hlstab.results.sweep.SweepResult` (its ``kp``, ``kd``, ``speeds``, ``n_unstable``,
#: ``boundaries``, ``take`` ... as the protocol documents them)
SweepData: TypeAlias = Any
#: a `hlstab.results.simulation.SimulationResult` (``t``, ``gap``, ``current`` ...)
SimulationData: TypeAlias = Any
