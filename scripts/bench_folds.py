#!/usr/bin/env python3
"""Benchmark of the fold curve of cycles (docs/model.md section 13,
`hlstab.nonlinear.cycles.onset_curve`, `.fold_track`): 50 points of the fold curve at
1.3 c_cr from the Kp = 20 kV/m branch (12 harmonics), by the clamp-onset curve (what
``--fold-curve`` computes there) and by the harmonic-balance clipping-fold tracker, against
a baseline measured in
the same run: one sampled fold (`hlstab.nonlinear.cycles.folds.fold_curve`, a whole branch
from the Hopf point along Kd, its fold located), which is what each point of the sampled
curve costs. Prints the machine and its load (the box is shared: figures are under load).

Usage: python scripts/bench_folds.py [--points 50] [--harmonics 12]
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

import numpy as np

import hlstab
from hlstab.model import build_model
from hlstab.nonlinear.cycles.branches import BranchQuery, hopf_branches
from hlstab.nonlinear.cycles.continuation import ContinuationOptions
from hlstab.nonlinear.cycles.fold_curve import FoldCurveOptions
from hlstab.nonlinear.cycles.fold_track import fold_curves
from hlstab.nonlinear.cycles.folds import fold_curve
from hlstab.nonlinear.cycles.onset_curve import OnsetCurveOptions, continue_onset, onset_start
from hlstab.results.io import machine_description


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=50)
    ap.add_argument("--harmonics", type=int, default=12)
    args = ap.parse_args()
    print(machine_description())
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    model = build_model(hlstab.load_config(None))
    v = model.speed(1.3)
    copts = ContinuationOptions(max_points=120, step=0.05, max_step=0.2)

    t0 = time.perf_counter()  # baseline: one sampled fold = one branch from the Hopf point
    fc = fold_curve(model.suspension, model.guideway, v, np.array([2e4]), (copts, args.harmonics, 1.2e5))
    base = time.perf_counter() - t0
    print(f"baseline: one sampled fold (one branch) {base:.2f} s; Kd = {np.nanmin(fc.kd):.1f} V s/m; "
          f"50 samples would take {50 * base:.0f} s")

    q = BranchQuery(parameter="kd", kp=2e4, kd=0.0, v=v, to=1.2e5, harmonics=args.harmonics)
    hbr = hopf_branches(model.suspension, model.guideway, q, copts)[0]
    fold = next(s for s in hbr.branch.special if s.kind == "fold")
    bp = hbr.branch.points[fold.index]
    o = FoldCurveOptions()
    o = replace(o, continuation=replace(o.continuation, max_points=args.points, p_min=1e3, p_max=1e6))
    t0 = time.perf_counter()
    (curve,) = fold_curves(hbr.problem, (bp.y, bp.p), 1.0, (1.0,), o)
    wall = time.perf_counter() - t0
    n = len(curve.points)
    kp = [p.kp for p in curve.points]
    print(f"fold curve (tracked, Kp up): {n} points in {wall:.1f} s ({1e3 * wall / max(n, 1):.0f} ms a "
          f"point), Kp {kp[0] / 1e3:.2f}..{kp[-1] / 1e3:.2f} kV/m, Kd {curve.points[0].kd:.1f}.."
          f"{curve.points[-1].kd:.1f} V s/m, end: {curve.status} ({curve.message}); "
          f"{sum(p.turns for p in curve.points)} checked turns")
    scaled = wall * 50 / max(n, 1)
    print(f"  target: 50 points in < 120 s on 2 cores: {scaled:.1f} s for 50, "
          f"{'met' if scaled < 120 else 'NOT met'}; a tracked point / a sampled fold: "
          f"{wall / max(n, 1) / base:.3f}")

    # the fold curve --fold-curve computes here: the clamp-onset curve (the branch turns there)
    onset = next(s for s in hbr.branch.special if s.kind == "clamp_onset")
    bo = hbr.branch.points[max(onset.index - 1, 0)]
    oo = OnsetCurveOptions()
    oo = replace(oo, continuation=replace(oo.continuation, max_points=args.points, p_min=1e3, p_max=1e6))
    t0 = time.perf_counter()
    system, first, margin = onset_start(replace(hbr.problem, kp=2e4), bo.y, bo.p, oo)
    on_curve = continue_onset(system, first, 1.0, oo)
    wall = time.perf_counter() - t0
    n = len(on_curve.points)
    print(f"onset curve (Kp up): {n} points in {wall:.2f} s ({1e3 * wall / max(n, 1):.1f} ms a point, "
          f"turn margin {margin:.3g} at the start), Kd {on_curve.points[0].kd:.2f}.."
          f"{on_curve.points[-1].kd:.1f} V s/m, end: {on_curve.status}; the tracked HB fold at its "
          f"start lies {curve.points[0].kd - on_curve.points[0].kd:.1f} V s/m above")
    scaled = wall * 50 / max(n, 1)
    print(f"  target: 50 points in < 120 s on 2 cores: {scaled:.1f} s for 50, "
          f"{'met' if scaled < 120 else 'NOT met'}")


if __name__ == "__main__":
    main()
