#!/usr/bin/env python3
"""Benchmark of `hlstab simulate` on the published limit-cycle case.

v = 1.3 c_cr, Kp = 20 kV/m, Kd = 20 kV s/m, 1 mm gap offset, 10 s of simulated
time. Prints the machine (and its load, which matters on a shared box); the
fast solver's wall time split into the rational fit and the ODE integration
(best and median of --repeat runs, in-process, after one warm-up); the
reference solver's wall time at its default step (2e-4 s) and at half of it;
the `hlstab simulate` command end to end (a fresh process: imports included);
and how closely the solvers agree.

Usage: python scripts/bench_simulate.py [--repeat 3] [--duration 10]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hlstab.config.schema import config_from_dict
from hlstab.results.io import machine_description
from hlstab.runs.simulation import run_simulation


def case(duration: float, **sim: object) -> dict:
    return {"control": {"Kp": "20 kV/m", "Kd": "20 kV*s/m"},
            "simulation": {"v_ratio": 1.3, "duration": duration, "gap_offset": "1 mm",
                           "output_step": "1 ms", **sim}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0, help="simulated time (s)")
    args = ap.parse_args()
    print(f"machine: {machine_description()}")
    print(f"case: v = 1.3 c_cr, Kp = 20 kV/m, Kd = 20 kV s/m, 1 mm offset, {args.duration:g} s")

    cfg = config_from_dict(case(args.duration))
    run_simulation(config_from_dict(case(0.5)))  # warm-up: imports, caches
    walls, integ = [], []
    fast = None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        fast = run_simulation(cfg)
        walls.append(time.perf_counter() - t0)
        integ.append(fast.trajectory.stats["wall_time"])
    assert fast is not None and fast.fit is not None
    st = fast.trajectory.stats
    print(f"fast solver: {min(walls):.2f} s best, {statistics.median(walls):.2f} s median of "
          f"{args.repeat} (fit {min(w - i for w, i in zip(walls, integ, strict=True)):.2f} s, "
          f"ODE {min(integ):.2f} s); {fast.fit.n_states} guideway states, fit error "
          f"{fast.fit.max_rel_error:.2e} over 0-{fast.fit.omega_max:.0f} rad/s; {st['method']}: "
          f"{st['nfev']} evaluations, {st['segments']} segments (current switching)")
    print(f"  {fast.summary_line()}")

    refs = {}
    for h in (2e-4, 1e-4):
        t0 = time.perf_counter()
        refs[h] = run_simulation(config_from_dict(case(args.duration, solver="reference",
                                                       time_step=h)))
        wall = time.perf_counter() - t0
        rs = refs[h].trajectory.stats
        print(f"reference solver, step {h:g} s: {wall:.2f} s ({rs['steps']} steps, "
              f"{rs['iterations'] / rs['steps']:.1f} fixed-point iterations per step, memory "
              f"{rs['memory_steps']} steps = {rs['memory_steps'] * h:.2f} s)")
    ref = refs[2e-4]
    first = fast.time <= 2.0
    p2p = float(np.ptp(ref.gap[first]))
    d = float(np.abs(fast.gap[first] - ref.gap[first]).max())
    print(f"agreement fast vs reference (2e-4 s): gap over the first 2 s within {d:.2e} m = "
          f"{d / p2p:.1e} of its peak-to-peak; final cycle amplitude "
          f"{fast.cycle.amplitude / ref.cycle.amplitude - 1:+.1e}, period "
          f"{fast.cycle.period / ref.cycle.period - 1:+.1e} (relative)")
    dh = float(np.abs(refs[2e-4].gap - refs[1e-4].gap).max())
    print(f"reference step halving 2e-4 -> 1e-4 s changes the gap by at most {dh:.2e} m")

    with tempfile.TemporaryDirectory() as tmp:
        conf = Path(tmp) / "case.toml"
        conf.write_text(
            "[control]\nKp = '20 kV/m'\nKd = '20 kV*s/m'\n[simulation]\nv_ratio = 1.3\n"
            f"duration = {args.duration}\ngap_offset = '1 mm'\n", encoding="utf-8")
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "hlstab", "simulate", str(conf), "-o",
                              str(Path(tmp) / "run.h5")], check=True, capture_output=True,
                             text=True)
        print(f"hlstab simulate end to end (new process, imports, HDF5): "
              f"{time.perf_counter() - t0:.2f} s")
        print(f"  {out.stdout.strip()}")


if __name__ == "__main__":
    main()
