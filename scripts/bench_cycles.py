#!/usr/bin/env python3
"""Benchmark of `hlstab cycles` (docs/model.md section 13): one branch of periodic orbits
with multipliers, against baselines measured in the same run.

1. Harmonic balance alone: 1.3 c_cr, Kp = 20 kV/m, from the sub-critical Hopf point at
   Kd = 36.41 kV s/m along Kd (12 harmonics, Floquet multipliers by Hill's method at every
   point), for --points points.
2. The default command's branch (issue 20's "done when": ``--method auto``, harmonic balance
   to the clamp onset, shooting past it to grazing; at most --points points) with shooting's
   compiled grid flow (the default, `hlstab.nonlinear.cycles.etd_flow`) and, as its
   baseline in the same run, with the old flow (LSODA through ``solve_ivp`` and Magnus steps:
   ``ShootingOptions(method="LSODA")``).
3. A shooting-only branch of --shooting-points points with both flows (the cost of a
   shooting point: the fit, about three flows and one set of variational equations).

Each prints points, wall time, ms a point and the time scaled to 200 points. Then the
sampled fold curve at 1.3 c_cr (`hlstab.nonlinear.cycles.folds`) for --fold-samples values
of Kp, scaled to 50 samples, and what a time-domain survey of the branch costs: one `hlstab
simulate` run (fast solver, 10 s simulated) per point at --baseline-points of the branch's Kd
values (it sees only stable cycles, so it cannot trace this unstable branch at all: its time
is the cost of merely visiting the points). Prints the machine and its load (the box is
shared: figures are under that load).

Usage: python scripts/bench_cycles.py [--points 200] [--shooting-points 20] [--baseline-points 3]
       [--fold-samples 3] [--no-old]
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import os
import time
from collections.abc import Iterator

import numpy as np

import hlstab
from hlstab.results.io import machine_description


@contextlib.contextmanager
def shooting_flow(method: str) -> Iterator[None]:
    """Shooting inside `hlstab.cycles` with the flow ``method`` (``ShootingOptions.method``)."""
    import hlstab.nonlinear.cycles.shooting_branch as sb
    from hlstab.nonlinear.cycles.shooting import ShootingOptions

    original = sb.ShootingProblem
    sb.ShootingProblem = functools.partial(original, options=ShootingOptions(method=method))  # type: ignore[misc]
    try:
        yield
    finally:
        sb.ShootingProblem = original  # type: ignore[misc]


def scaled(wall: float, n: int) -> str:
    """``wall`` for ``n`` points, per point and scaled to 200 points against the 20 s target."""
    s200 = wall * 200 / max(n, 1)
    return (f"{n} points in {wall:.2f} s, {1e3 * wall / max(n, 1):.0f} ms a point, scaled to 200 "
            f"points {s200:.1f} s ({'met' if s200 < 20 else 'NOT met'})")


def auto_branch(args: argparse.Namespace, label: str) -> tuple[int, int, float]:
    """The default command's branch: its points by harmonic balance and by shooting, the wall."""
    t0 = time.perf_counter()
    auto = hlstab.cycles(v_ratio=1.3, kp=2e4, along="Kd", harmonics=args.harmonics,
                         max_points=args.points)
    wall = time.perf_counter() - t0
    methods = [m for b in auto.branches for m in b.methods]
    n_hb, n_sh = methods.count("harmonic_balance"), methods.count("shooting")
    special = [f"{s['kind']} {s['kd'] / 1e3:.4f}" for b in auto.branches for s in b.special]
    print(f"auto (the default), {label}: {scaled(wall, len(methods))}; {n_hb} by harmonic "
          f"balance, {n_sh} by shooting; special points (kV s/m) {special}; end: "
          f"{[b.status for b in auto.branches]}")
    return n_hb, n_sh, wall


def shooting_branch(args: argparse.Namespace, label: str) -> tuple[int, float]:
    """A shooting-only branch from the Hopf point: its points and wall time."""
    t0 = time.perf_counter()
    sh = hlstab.cycles(v_ratio=1.3, kp=2e4, along="Kd", max_points=args.shooting_points,
                       method="shooting")
    wall = time.perf_counter() - t0
    n = sum(len(b) for b in sh.branches)
    print(f"shooting only, {label}: {scaled(wall, n)} (the fit and the Hopf points included)")
    return n, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=200)
    ap.add_argument("--baseline-points", type=int, default=3)
    ap.add_argument("--harmonics", type=int, default=12)
    ap.add_argument("--fold-samples", type=int, default=3)
    ap.add_argument("--shooting-points", type=int, default=20)
    ap.add_argument("--no-old", action="store_true", help="skip the old flow's baselines")
    args = ap.parse_args()
    print(machine_description())
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")

    hlstab.cycles(v_ratio=1.3, kp=2e4, along="Kd", to=3.65e4, harmonics=args.harmonics,
                  max_points=3)  # warm-up: imports, first calls
    hlstab.cycles(v_ratio=1.3, kp=2e4, along="Kd", max_points=3, method="shooting")  # and the kernels
    t0 = time.perf_counter()
    res = hlstab.cycles(v_ratio=1.3, kp=2e4, along="Kd", to=6e4, harmonics=args.harmonics,
                        max_points=args.points, method="harmonic_balance")
    wall = time.perf_counter() - t0
    n = sum(len(b) for b in res.branches)
    specials = [s["kind"] for b in res.branches for s in b.special]
    print(f"harmonic balance: {scaled(wall, n)}; special points {specials}; end: "
          f"{[b.status for b in res.branches]} (the branch itself ends after {n} points)")

    n_hb, n_sh, awall = auto_branch(args, "grid flow")
    if not args.no_old:
        with shooting_flow("LSODA"):
            _, _, old = auto_branch(args, "old flow (LSODA + Magnus), the baseline")
        print(f"  the default branch: {old / awall:.1f} times faster than with the old flow")
    ns, swall = shooting_branch(args, "grid flow")
    if not args.no_old:
        with shooting_flow("LSODA"):
            ns_old, swall_old = shooting_branch(args, "old flow (LSODA + Magnus)")
        print(f"  a shooting point: {swall_old / max(ns_old, 1) / (swall / max(ns, 1)):.1f} times "
              "faster with the grid flow")
    print(f"  auto's estimate from the two: {n_hb * wall / max(n, 1) + n_sh * swall / max(ns, 1):.1f} s "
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
