"""The outcome of many grid points of a vehicle of ``N`` magnets at one speed (docs/model.md
sections 8, 12 and 14).

Every point is one whole run of the ``N``-magnet fast solver
(`hlstab.nonlinear.solvers.array_fast.simulate_array_fast`: LSODA on the common-pole
state-space fit of ``G(x_n - x_m, s)``, events per magnet) on the one fit of its speed
(shared by every point, as the single-magnet atlas shares its fit), from the uniform heave
``(gap_offset, velocity_offset)`` of every magnet; the verdict is that of
``hlstab simulate``: `hlstab.nonlinear.classify.classify_magnets` (the worst magnet) mapped
to the atlas outcomes by `hlstab.nonlinear.batch.single_outcome`.  The loop over points is a
Python loop over whole simulations (each a compiled-library integration of its own
duration), not over time steps; there is no early stop (the run goes to its end unless a
magnet collides or the vehicle is lost).

A point whose integration fails (the solver's `SimulationError`: its work budget spent, a
current switching without end) is reported as such (``failed``), with outcome
``unsettled`` and NaN figures: never guessed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .batch import BatchPoints, BatchSettings, cycle_figures, single_outcome
from .classify import classify_magnets
from .outcomes import FIGURES, OUTCOME_CODES
from .plant import InitialState, SimulationError

if TYPE_CHECKING:
    from .array_plant import ArrayPlant
    from .array_rational import StateSpaceArray

__all__ = ["ArrayBatchResult", "array_point", "array_shared_band", "simulate_array_batch"]

Float = NDArray[np.float64]


@dataclass
class ArrayBatchResult:
    """Per-point outcome codes (`hlstab.nonlinear.outcomes.OUTCOMES`), figures (`FIGURES`,
    of the magnet that gave the verdict; NaN where they do not apply), ``magnet`` (the index
    of the magnet that collided or was lost, -1 where none), ``failed`` (1 where the
    integration failed) and ``wall`` (s per point)."""

    outcome: NDArray[np.int8]
    figures: dict[str, Float]
    magnet: NDArray[np.int8]
    failed: NDArray[np.int8]
    wall: Float


Point = tuple[str, int, dict[str, float], float]


def array_point(plant: ArrayPlant, guideway: StateSpaceArray, initial: InitialState,
                settings: BatchSettings, tolerances: tuple[float, float]) -> Point:
    """One run: ``(outcome, magnet of the event or -1, figures, wall seconds)`` (module
    docstring); `SimulationError` where the solver fails."""
    from .solvers.array_fast import simulate_array_fast
    from .solvers.fast import FastOptions

    rtol, atol = tolerances
    traj = simulate_array_fast(plant, guideway, initial, settings.duration,
                               FastOptions(output_step=settings.output_step, rtol=rtol, atol=atol,
                                           max_gap=settings.max_gap))
    cycle, worst = classify_magnets(traj.time, traj.gap, plant.gap, traj.stop,
                                    settings.settle_tolerance)
    if traj.stop_magnet is not None:
        worst = traj.stop_magnet
    name = single_outcome(cycle.outcome, traj.stop)
    figs = {key: math.nan for key, _, _ in FIGURES}
    figs.update(cycle_figures(traj.time, traj.gap[:, worst], traj.force[:, worst], name))
    figs["stop_time"] = float(traj.stop_time) if traj.stop else float(traj.time[-1])
    if name == "collision":
        figs["collision_time"] = float(traj.stop_time)
        figs["impact_speed"] = float(traj.impact_speed)
        figs["min_gap"] = 0.0
    else:
        figs["settle_change"] = float(cycle.settle_change)
    if name == "limit_cycle":
        figs["amplitude"], figs["period"], figs["mean_gap"] = (cycle.amplitude, cycle.period,
                                                               cycle.mean_gap)
    event = int(traj.stop_magnet) if traj.stop_magnet is not None else -1
    return name, event, figs, float(traj.stats.get("wall_time", math.nan))


def simulate_array_batch(plant: ArrayPlant, guideway: StateSpaceArray, points: BatchPoints,
                         settings: BatchSettings, tolerances: tuple[float, float]) -> ArrayBatchResult:
    """Run every point ``(Kp[i], Kd[i], gap_offset[i], velocity_offset[i])`` of ``points`` on
    ``plant`` (its gains replaced by the point's) and the shared fit ``guideway``;
    ``tolerances = (rtol, atol)`` of the fast solver; ``settings`` gives ``duration``,
    ``output_step``, ``max_gap``, ``settle_tolerance`` and ``current_offset`` (the batch's
    block and early-stop settings do not apply)."""
    settings.check()
    Kp = np.atleast_1d(np.asarray(points.Kp, dtype=float))
    P = Kp.size
    Kd = np.broadcast_to(np.asarray(points.Kd, dtype=float), (P,))
    g0 = np.broadcast_to(np.asarray(points.gap_offset, dtype=float), (P,))
    v0 = np.broadcast_to(np.asarray(points.velocity_offset, dtype=float), (P,))
    outcome = np.zeros(P, np.int8)
    magnet = np.full(P, -1, np.int8)
    failed = np.zeros(P, np.int8)
    wall = np.full(P, math.nan)
    figures = {name: np.full(P, math.nan) for name, _, _ in FIGURES}
    for i in range(P):  # one whole simulation per point (module docstring)
        point = replace(plant, Kp=float(Kp[i]), Kd=float(Kd[i]))
        initial = InitialState(float(g0[i]), float(v0[i]), settings.current_offset)
        try:
            name, event, figs, wall[i] = array_point(point, guideway, initial, settings, tolerances)
        except SimulationError:
            outcome[i], failed[i] = OUTCOME_CODES["unsettled"], 1
            continue
        outcome[i], magnet[i] = OUTCOME_CODES[name], event
        for key, value in figs.items():
            figures[key][i] = value
    return ArrayBatchResult(outcome, figures, magnet, failed, wall)


def array_shared_band(guideway: object, plant: ArrayPlant, Kp: Float, Kd: Float) -> float:
    """The fit band (rad/s) of one speed shared by every gain pair: the largest of the
    ``N``-magnet fast solver's automatic bands
    (`hlstab.nonlinear.solvers.array_fast.array_band`) over the distinct gain pairs, so every
    point's band is covered (as `hlstab.nonlinear.batch.shared_band` for one magnet)."""
    from .solvers.array_fast import array_band

    pairs = np.unique(np.column_stack([np.ravel(Kp), np.ravel(Kd)]), axis=0)
    return max(array_band(guideway, plant.v, replace(plant, Kp=float(kp), Kd=float(kd)))
               for kp, kd in pairs)
