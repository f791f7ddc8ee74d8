#!/usr/bin/env python3
"""Benchmark of `hlstab sweep` on the published chart set, against the literature's way.

Prints: the machine; wall time and peak memory of the full chart set (20 speeds x
201 x 201 gains, verdicts + eigenvalues) and of the verdicts-only run; and, on a
small grid, the per-point cost of a complex root search with scipy.optimize.fsolve
from a spread of initial guesses (how stability maps are usually drawn), with how
often it misses an unstable root that the certified count reports.

Usage: python scripts/bench_sweep.py [--jobs 2] [--skip-full]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.optimize import fsolve

from hlstab.config.schema import Config
from hlstab.linear.counting import GainPlane, count_gain_plane
from hlstab.model.bridge import build_model
from hlstab.results.io import machine_description


def timed_sweep(args: list[str]) -> tuple[float, float]:
    """Wall time (s) and peak RSS (MB) of the largest process of an `hlstab sweep` run."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.h5"
        cmd = [sys.executable, "-m", "hlstab", "sweep", "-o", str(out), "--quiet", *args]
        start = time.perf_counter()
        subprocess.run(cmd, check=True)
        wall = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return wall, peak


def fsolve_verdicts(char, kp: np.ndarray, kd: np.ndarray, guesses: np.ndarray) -> np.ndarray:
    """Literature method: per point, fsolve on (Re chi, Im chi) from every guess; unstable
    if any converged root has Re s > 0."""
    out = np.zeros((kd.size, kp.size), dtype=bool)
    for j, d in enumerate(kd):
        for i, p in enumerate(kp):
            def f(x: np.ndarray, p: float = p, d: float = d) -> list[float]:
                c = complex(char(complex(x[0], x[1]), p, d))
                return [c.real, c.imag]

            for g in guesses:
                x, info, ier, _ = fsolve(f, [g.real, g.imag], full_output=True)
                if ier == 1:
                    s = complex(x[0], x[1])
                    scale = abs(complex(char(s, 0.0, 0.0))) + 1.0
                    if abs(complex(char(s, p, d))) < 1e-8 * scale and s.real > 1e-9:
                        out[j, i] = True
                        break
    return out


def hopf_time(path: Path) -> float:
    """CPU time (s) of the Hopf criticality (ell, criticality, Bautin points) on every boundary
    of a chart-set file: the part of the sweep that MODEL.md section 11 adds."""
    import h5py

    from hlstab.linear.hopf import MagnetOnGuideway, boundary_criticality

    model = build_model(Config())
    with h5py.File(path, "r") as f:
        slices = [(float(f[f"boundaries/{i}"].attrs["v_ratio"]),
                   np.column_stack([f[f"boundaries/{i}/{c}"][()] for c in ("kp", "kd", "omega")]))
                  for i in range(len(f["boundaries"]))]
    start = time.process_time()
    for v, b in slices:
        boundary_criticality(MagnetOnGuideway.from_model(model, v), b)
    return time.process_time() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--skip-full", action="store_true", help="only the fsolve comparison")
    args = ap.parse_args()
    print(f"machine: {machine_description()}")
    if not args.skip_full:
        wall, peak = timed_sweep(["--jobs", str(args.jobs)])
        print(f"published chart set, verdicts + eigenvalues ({args.jobs} jobs): {wall:.1f} s wall, "
              f"peak {peak:.0f} MB (largest process)")
        wall_v, _ = timed_sweep(["--jobs", str(args.jobs), "--verdicts-only"])
        print(f"published chart set, verdicts only ({args.jobs} jobs): {wall_v:.1f} s wall")
        per_point = wall / (20 * 201 * 201)
        ref = Path("/work/ref/chartset.h5")
        if ref.exists():  # the published chart set's boundaries, stored before this addition
            t_hopf = hopf_time(ref)
            print(f"Hopf criticality on its boundaries (20 slices, 1 process): {t_hopf:.2f} s CPU "
                  f"= {t_hopf / (wall * args.jobs):.1%} of the full run's {args.jobs}-job CPU budget")
    else:
        per_point = float("nan")

    model = build_model(Config())
    kp = np.linspace(0.0, 6e4, 11)
    kd = np.linspace(0.0, 1e5, 11)
    sets = {
        "2 guesses": np.array([0.5 + 1.0j, 0.5 + 80.0j]),
        "4 guesses": np.array([-2.0 + 1.0j, 0.5 + 40.0j, 0.5 + 80.0j, 0.5 + 120.0j]),
        "12 guesses": np.array([complex(re, im) for re in (-5.0, 0.5, 5.0)
                                for im in (1.0, 40.0, 80.0, 120.0)]),
    }
    speeds = (0.5, 1.3, 1.8)
    counts = {}
    t0 = time.perf_counter()
    for v in speeds:
        counts[v] = count_gain_plane(model.characteristic(v), GainPlane(kp, kd)).n_unstable
    t_count = time.perf_counter() - t0
    points = len(speeds) * kp.size * kd.size
    unstable = sum(int((n > 0).sum()) for n in counts.values())
    fs_pp = float("nan")
    for label, guesses in sets.items():
        total_t, misses, false_alarms = 0.0, 0, 0
        for v in speeds:
            t1 = time.perf_counter()
            fs = fsolve_verdicts(model.characteristic(v), kp, kd, guesses)
            total_t += time.perf_counter() - t1
            misses += int(((counts[v] > 0) & ~fs).sum())
            false_alarms += int(((counts[v] == 0) & fs).sum())
        fs_pp = total_t / points
        print(f"fsolve, {label} per point, {points} points: {fs_pp * 1e3:.1f} ms per point; missed "
              f"{misses} of {unstable} unstable points ({misses / max(unstable, 1):.1%}), "
              f"false alarms {false_alarms}")
    print(f"hlstab count on the same grid: {t_count / points * 1e3:.3f} ms per point (small planes)")
    if np.isfinite(per_point):
        print(f"hlstab full chart set: {per_point * 1e6:.1f} us per point incl. eigenvalues -> "
              f"{fs_pp / per_point:.0f}x faster than fsolve with 12 guesses, and certified")


if __name__ == "__main__":
    main()
