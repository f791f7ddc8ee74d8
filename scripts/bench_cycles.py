#!/usr/bin/env python3
"""Benchmark of `hlstab cycles` (docs/model.md section 13): one branch of periodic orbits
with multipliers, against a baseline measured in the same run.

The branch: 1.3 c_cr, Kp = 20 kV/m, from the sub-critical Hopf point at Kd = 36.41 kV s/m
along Kd (harmonic balance, 12 harmonics, Floquet multipliers by Hill's method at every
point), for --points points. Then the default command's branch (``--method auto``:
harmonic balance to the clamp onset, shooting past it to grazing) and a shooting-only
branch of --shooting-points points (the cost of a shooting point: the fit, about three
flows and one set of variational equations). The baseline: what a time-domain survey of the same
branch costs, one `hlstab simulate` run (fast solver, 10 s simulated) per point at
--baseline-points of the branch's Kd values (it sees only stable cycles, so it cannot
trace this unstable branch at all: its time is the cost of merely visiting the points).
Prints the machine and its load (the box is shared: figures are under that load).

Also the sampled fold curve at 1.3 c_cr (`hlstab.nonlinear.cycles.folds`) for
--fold-samples values of Kp, scaled to 50 samples.

Usage: python scripts/bench_cycles.py [--points 200] [--shooting-points 20] [--baseline-points 3]
       [--fold-samples 3]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import hlstab
from hlstab.results.io import machine_description


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=200)
    ap.add_argument("--baseline-points", type=int, default=3)
    ap.add_argument("--harmonics", type=int, default=12)
    ap.add_argument("--fold-samples", type=int, default=3)
    ap.add_argument("--shooting-points", type=int, default=20)
    args = ap.parse_args()
    print(machine_description())
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")

    hlstab.cycles(v_ratio=1.3, kp=2e4, along="Kd", to=3.65e4, harmonics=args.harmonics,
                  max_points=3)  # warm-up: imports, first calls
    t0 = time.perf_counter()
    res = hlstab.cycles(v_ratio=1.3, kp=2e4, along="Kd", to=6e4, harmonics=args.harmonics,
                        max_points=args.points, method="harmonic_balance")
    wall = time.perf_counter() - t0
    n = sum(len(b) for b in res.branches)
    specials = [s["kind"] for b in res.branches for s in b.special]
    print(f"branch: {n} points with multipliers in {wall:.1f} s ({1e3 * wall / max(n, 1):.0f} ms a "
          f"point; special points {specials}; end: {[b.status for b in res.branches]})")
    scaled = wall * 200 / max(n, 1)
    print(f"  target: 200 points in < 20 s on 2 cores: scaled to 200 points {scaled:.1f} s, "
          f"{'met' if scaled < 20 else 'NOT met'} (this branch itself ends after {n} points)")

    t0 = time.perf_counter()
    auto = hlstab.cycles(v_ratio=1.3, kp=2e4, along="Kd", harmonics=args.harmonics,
                         max_points=args.points)
    awall = time.perf_counter() - t0
    methods = [m for b in auto.branches for m in b.methods]
    n_hb, n_sh = methods.count("harmonic_balance"), methods.count("shooting")
    print(f"auto (the default): {len(methods)} points in {awall:.1f} s ({n_hb} by harmonic balance, "
          f"{n_sh} by shooting; special points {[s['kind'] for b in auto.branches for s in b.special]}"
          f"; end: {[b.status for b in auto.branches]})")
    t0 = time.perf_counter()
    sh = hlstab.cycles(v_ratio=1.3, kp=2e4, along="Kd", max_points=args.shooting_points,
                       method="shooting")
    swall = time.perf_counter() - t0
    ns = sum(len(b) for b in sh.branches)
    print(f"shooting: {ns} points in {swall:.1f} s ({1e3 * swall / max(ns, 1):.0f} ms a point, the "
          f"fit and the Hopf points included); scaled to 200 points {swall * 200 / max(ns, 1):.0f} s")
    hb_point = wall / max(n, 1)
    sh_point = swall / max(ns, 1)
    print(f"  auto's estimate from the two: {n_hb * hb_point + n_sh * sh_point:.1f} s "
          f"(measured {awall:.1f} s)")

    from hlstab.model import build_model
    from hlstab.nonlinear.cycles.folds import fold_curve

    model = build_model(hlstab.load_config(None))
    kp = np.linspace(16e3, 28e3, args.fold_samples)
    t0 = time.perf_counter()
    fc = fold_curve(model.suspension, model.guideway, model.speed(1.3), kp)
    fwall = time.perf_counter() - t0
    print(f"fold curve (sampled, one branch per Kp): {fc.kp.size} samples in {fwall:.1f} s; "
          f"scaled to 50 samples {fwall * 50 / fc.kp.size:.0f} s (target < 120 s: "
          f"{'met' if fwall * 50 / fc.kp.size < 120 else 'NOT met'})")

    kd = res.branches[0].columns["kd"]
    picks = kd[np.linspace(0, kd.size - 1, args.baseline_points).astype(int)]
    t0 = time.perf_counter()
    for k in picks:
        hlstab.simulate(v_ratio=1.3, Kp=2e4, Kd=float(k), duration="10 s", gap_offset="1 mm")
    per = (time.perf_counter() - t0) / len(picks)
    print(f"baseline: one simulation (10 s simulated) per point: {per:.1f} s a point, "
          f"{per * n:.0f} s for the {n} points (it cannot see the unstable cycles)")
    print(f"  harmonic balance per point / simulation per point: {wall / max(n, 1) / per:.3f}")


if __name__ == "__main__":
    main()
