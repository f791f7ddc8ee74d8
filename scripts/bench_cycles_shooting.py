#!/usr/bin/env python3
"""Benchmark of periodic orbits by shooting (docs/cycles-methods.md).

On the published clipping cycle (v = 1.3 c_cr, Kp = 20 kV/m, Kd = 20 kV s/m) and on a
smooth unstable cycle near the sub-critical Hopf point (Kd = Kd_H + 300 V s/m), all in
one process after a warm-up: the cost of one period with the variational equations
(the monodromy), of one period without them, of a converged orbit with its multipliers
(Newton from the settled run, resp. from the Hopf normal form), with shooting's compiled
grid flow (the default, ``ETD4``) and the old flow (``LSODA`` and Magnus steps), and next to them one
`simulate_fast` run of the same simulated duration (the periods the Newton iterations
integrate) and the 20 s run the settled start needs.  Prints the machine and its load
(the numbers are wall times on a shared box).

Usage: python scripts/bench_cycles_shooting.py [--repeat 3] [--methods ETD4,LSODA]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from dataclasses import dataclass, replace

import numpy as np

from hlstab.config.schema import config_from_dict
from hlstab.linear.hopf import MagnetOnGuideway, hopf_on_line
from hlstab.model.bridge import build_model
from hlstab.nonlinear.cycles.shooting import ShootingOptions, ShootingProblem
from hlstab.nonlinear.cycles.shooting_start import correct, guess_from_hopf, guess_from_trajectory
from hlstab.nonlinear.plant import InitialState, Plant, Trajectory
from hlstab.nonlinear.rational import StateSpaceGuideway, state_space_guideway
from hlstab.nonlinear.solvers.fast import automatic_band, simulate_fast
from hlstab.results.io import machine_description


def timed(fn, repeat: int) -> tuple[float, object]:  # type: ignore[no-untyped-def]
    walls, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t)
    return statistics.median(walls), out


@dataclass(frozen=True)
class Case:
    """What every line of the table shares."""

    plant: Plant
    guideway: StateSpaceGuideway
    run: Trajectory  # the settled 20 s run
    omega: float  # the Hopf frequency (rad/s)
    repeat: int
    options: ShootingOptions


def bench_case(name: str, case: Case, p: float, amplitude: float | None) -> None:
    """One line of the table: the orbit at ``Kd = p`` from the settled run (``amplitude``
    None) or from the Hopf normal form."""
    plant, guideway, run, omega, repeat = case.plant, case.guideway, case.run, case.omega, case.repeat

    def guess(problem: ShootingProblem) -> np.ndarray:
        if amplitude is None:
            return guess_from_trajectory(problem, run)
        return guess_from_hopf(problem, p, omega, amplitude)

    problem = ShootingProblem(plant, guideway, "Kd", case.options)
    y, _ = correct(problem, guess(problem), p)  # warm-up and the solution
    x0, T = problem.split(y)
    sysm = problem.system(p)
    w_flow, _ = timed(lambda: sysm.flow(x0, T, True, False), repeat)
    w_var, _ = timed(lambda: sysm.flow(x0, T, True, True), repeat)

    def solve() -> int:
        fresh = ShootingProblem(plant, guideway, "Kd", case.options)
        y1, n = correct(fresh, guess(fresh), p)
        fresh.orbit(y1, p)
        return n

    w_newton, n_its = timed(solve, repeat)
    duration = (2 * int(n_its) + 1) * T  # residuals and Jacobians integrate a period each
    plant_p = replace(plant, Kd=p)
    w_sim, _ = timed(lambda: simulate_fast(plant_p, guideway, InitialState(gap_offset=1e-3), duration),
                     repeat)
    o = problem.orbit(y, p)
    print(f"{name:36s} {T * 1e3:7.2f}ms {w_flow:7.3f} {w_var:9.3f} {w_newton:7.2f} {n_its:4d} "
          f"{o.amplitude * 1e3:5.3f}mm {w_sim:9.3f}   (sim over {duration:.2f} s)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--methods", default="ETD4,LSODA", help="the flows (ShootingOptions.method)")
    args = ap.parse_args()
    print(machine_description())
    print(f"load average: {os.getloadavg()}")
    model = build_model(config_from_dict({}))
    plant = Plant.from_model(model, 2e4, 2e4, 1.3)
    fit = state_space_guideway(model.guideway, plant.v, automatic_band(model.guideway, plant.v, plant),
                               1e-4)
    print(f"rational fit: {fit.n_states} states, relative error {fit.max_rel_error:.2e}")
    run = simulate_fast(plant, fit.model, InitialState(gap_offset=1e-3), 20.0)
    wall_settle, _ = timed(lambda: simulate_fast(plant, fit.model, InitialState(gap_offset=1e-3), 20.0), 1)
    pts = hopf_on_line(MagnetOnGuideway.from_model(model, 1.3), kp=2e4)
    kd_h, omega = float(pts.kd[0]), float(pts.omega[0])
    cases = {
        "clipping (20/20 kV)": (plant.Kd, None),
        "smooth (Kd_H + 300 V s/m)": (kd_h + 300.0, float(pts.amplitude(dkd=300.0)[0])),
    }
    print(f"\n{'case':36s} {'period':>8s} {'flow':>7s} {'flow+var':>9s} {'Newton':>7s} {'its':>4s} "
          f"{'orbit':>7s} {'sim same':>9s}   (s, medians of {args.repeat})")
    for method in args.methods.split(","):
        for name, (p, amplitude) in cases.items():
            bench_case(f"{name}, {method}", Case(plant, fit.model, run, omega, args.repeat,
                                                 ShootingOptions(method=method)), p, amplitude)
    print(f"\nsimulate_fast over 20 s (what the settled start needs): {wall_settle:.2f} s")


if __name__ == "__main__":
    main()
