"""The bridge from a `hlstab.config.Config` to one nonlinear simulation (`hlstab simulate`).

`run_simulation` reads ``[simulation]`` (with the ``[control]`` gains),
builds the model (`hlstab.model.bridge.build_model`), the plant and the
initial state (`hlstab.nonlinear.plant`), runs the configured solver
through the registry (`hlstab.nonlinear.solvers.solve`), classifies the
end (`hlstab.nonlinear.classify.classify`) and returns a
`hlstab.results.simulation.SimulationResult`.  The only module of the
simulation that knows the config.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from ..nonlinear.classify import classify
from ..nonlinear.plant import InitialState, Plant, SimulationError
from ..results.simulation import SimulationResult

if TYPE_CHECKING:
    from ..config.schema import Config, SimulationConfig
    from ..model.bridge import Model

__all__ = ["run_simulation", "solver_options"]


def solver_options(sim: SimulationConfig, solver: str) -> dict[str, Any]:
    """The options of ``solver`` (`hlstab.nonlinear.solvers.METHODS`) from ``[simulation]``."""
    if solver == "fast":
        return {"output_step": sim.output_step, "rtol": sim.rtol, "atol": sim.atol,
                "max_gap": sim.max_gap, "fit_band": sim.fit_band, "fit_tolerance": sim.fit_tolerance}
    if solver == "reference":
        return {"output_step": sim.output_step, "time_step": sim.time_step, "max_gap": sim.max_gap}
    raise SimulationError(f"[simulation] solver must be 'fast' or 'reference', got {solver!r}")


#: the config section of each parameter a simulation error can name (default: simulation)
SECTIONS = {"Kp": "control", "Kd": "control"}


def _in_config(exc: SimulationError) -> SimulationError:
    """The error naming the config section of its parameter (``[simulation] gap_offset = ...``)."""
    if exc.parameter is None or exc.parameter not in _CONFIG_FIELDS:
        return exc
    return SimulationError(f"[{SECTIONS.get(exc.parameter, 'simulation')}] {exc}", exc.parameter)


_CONFIG_FIELDS = frozenset({
    "Kp", "Kd", "v_ratio", "duration", "output_step", "gap_offset", "velocity_offset",
    "current_offset", "voltage_limit", "time_step", "rtol", "atol", "fit_tolerance", "fit_band",
    "max_gap",
})


def run_simulation(config: Config, solver: str | None = None) -> SimulationResult:
    """Simulate ``config`` ([simulation], with [control] gains) and classify the outcome.

    Library errors naming a parameter come back naming its config section too.
    """
    try:
        return _run(config, solver)
    except SimulationError as exc:
        raise _in_config(exc) from None


def _run(config: Config, solver: str | None) -> SimulationResult:
    from ..model.bridge import build_model
    from ..nonlinear.solvers import solve
    from .budget import check_simulation

    sim = config.simulation
    solver = solver or sim.solver
    check_simulation(solver, sim.duration, sim.output_step, sim.time_step, source="",
                     magnets=config.vehicle.n_magnets)  # before any work
    model = build_model(config, several_magnets=True)
    if model.interface != "ems":
        raise SimulationError(
            f"[suspension] kind = {model.interface!r}: hlstab simulate models the PD-controlled "
            "electromagnet (kind = 'ems') only"
        )
    if model.n_magnets > 1:
        return _run_array(config, model, solver)
    plant = Plant.from_model(model, config.control.Kp, config.control.Kd, sim.v_ratio,
                             sim.voltage_limit)
    initial = InitialState(sim.gap_offset, sim.velocity_offset, sim.current_offset)
    initial.check(plant, sim.max_gap)
    info: dict[str, Any] = {
        "v_ratio": float(sim.v_ratio), "v": plant.v, "c_cr": model.critical_speed,
        "Kp": plant.Kp, "Kd": plant.Kd, "R": plant.R, "gap_nominal": plant.gap,
        "w0_ss": plant.w0_ss, "u_ss": plant.u_ss, "I_ss": plant.I_ss, "U_ss": plant.U_ss,
        "guideway_model": config.guideway.model,
        "settle_tolerance": sim.settle_tolerance,
    }
    if sim.voltage_limit is not None:
        info["voltage_limit"] = float(sim.voltage_limit)
    options = solver_options(sim, solver)
    if solver == "fast":
        info.update({"rtol": sim.rtol, "atol": sim.atol})
    traj = solve(plant, model.guideway, initial, sim.duration, method=solver, **options)
    cycle = classify(traj.time, traj.gap, plant.gap, traj.stop, sim.settle_tolerance)
    return SimulationResult(trajectory=traj, cycle=cycle, solver=solver, fit=traj.fit, info=info)


def _run_array(config: Config, model: Model, solver: str) -> SimulationResult:
    """`run_simulation` for a vehicle of several magnets (docs/model.md section 14): the
    per-magnet plant, the matrix guideway, the worst magnet's verdict."""
    from ..nonlinear.array_plant import ArrayPlant
    from ..nonlinear.classify import classify_magnets
    from ..nonlinear.solvers.array_fast import solve_array_fast
    from ..nonlinear.solvers.array_reference import solve_array_reference
    from ..nonlinear.solvers.fast import FastOptions
    from ..nonlinear.solvers.reference import ReferenceOptions

    sim = config.simulation
    array = model.magnet_array()
    steady = model.array_steady_state(sim.v_ratio)
    plant = ArrayPlant.from_array(array, steady, config.control.Kp, config.control.Kd,
                                  sim.voltage_limit)
    initial = InitialState(sim.gap_offset, sim.velocity_offset, sim.current_offset)
    gmax = 20.0 * plant.gap if sim.max_gap is None else float(sim.max_gap)
    plant.check(initial, gmax)
    info: dict[str, Any] = {
        "v_ratio": float(sim.v_ratio), "v": plant.v, "c_cr": model.critical_speed,
        "Kp": plant.Kp, "Kd": plant.Kd, "R": plant.R, "gap_nominal": plant.gap,
        "guideway_model": config.guideway.model, "settle_tolerance": sim.settle_tolerance,
        "n_magnets": plant.n, "magnet_positions": plant.positions.copy(), "body": plant.body,
        "J": float(plant.J) if plant.J is not None else float("nan"),
        "magnet_force": plant.forces.copy(), "magnet_I_ss": plant.I_ss.copy(),
        "magnet_w0_ss": plant.w_ss.copy(), "magnet_u_ss": plant.u_ss.copy(),
    }
    if sim.voltage_limit is not None:
        info["voltage_limit"] = float(sim.voltage_limit)
    options = solver_options(sim, solver)
    if solver == "fast":
        info.update({"rtol": sim.rtol, "atol": sim.atol})
        traj = solve_array_fast(plant, model.guideway, initial, sim.duration, FastOptions(**options))
    else:
        traj = solve_array_reference(plant, model.guideway, initial, sim.duration,
                                     ReferenceOptions(**options))
    cycle, worst = classify_magnets(traj.time, traj.gap, plant.gap, traj.stop, sim.settle_tolerance)
    if traj.stop_magnet is not None:
        worst = traj.stop_magnet
    info["verdict_magnet"] = int(worst)
    return SimulationResult(trajectory=traj, cycle=cycle, solver=solver, fit=traj.fit, info=info)
