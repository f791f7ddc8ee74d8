"""Benchmark of `hlstab atlas` (issue 12): a 41 x 41 map at one speed, 30 s simulated per
point, wall time on this machine; optionally 101 x 101; the per-point cost against the
single-run fast solver (`hlstab simulate --solver fast`) at points of the same grid,
measured in the same run.

    python scripts/bench_atlas.py [--jobs 2] [--big]    # from the repository root, hlstab installed

Prints the machine (processor, cores, load) first: figures from a loaded machine are upper
bounds.  The compile of the numba kernel is cached on disk (first run: add its time).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from hlstab.config.schema import Config, config_from_dict
from hlstab.results.io import machine_description


def atlas_config(n: int) -> Config:
    return config_from_dict({"simulation": {"gap_offset": 1e-3}, "atlas": {
        "v_ratio": 1.3, "Kp": {"start": 0.0, "stop": 6e4, "num": n},
        "Kd": {"start": 0.0, "stop": 1e5, "num": n}, "duration": 30.0}})


def time_atlas(n: int, jobs: int) -> tuple[float, np.ndarray]:
    from hlstab.results.atlas import AtlasResult
    from hlstab.runs.atlas import run_atlas

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        path = run_atlas(atlas_config(n), Path(tmp) / "a.h5", jobs=jobs)
        wall = time.perf_counter() - t0
        return wall, AtlasResult.from_hdf5(path).outcome


def time_single(points: list[tuple[float, float]]) -> list[float]:
    from hlstab.runs.simulation import run_simulation

    base = Config()
    walls = []
    for kp, kd in points:
        cfg = base.model_copy(update={
            "simulation": base.simulation.model_copy(
                update={"v_ratio": 1.3, "duration": 30.0, "gap_offset": 1e-3}),
            "control": base.control.model_copy(update={"Kp": kp, "Kd": kd})})
        t0 = time.perf_counter()
        run_simulation(cfg, solver="fast")
        walls.append(time.perf_counter() - t0)
    return walls


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--big", action="store_true", help="also the 101 x 101 map")
    ap.add_argument("--singles", type=int, default=8, help="single runs for the baseline")
    args = ap.parse_args()
    print(machine_description())
    wall, outcome = time_atlas(41, args.jobs)
    n = outcome.size
    print(f"atlas 41 x 41 at 1.3 c_cr, 30 s per point, --jobs {args.jobs}: {wall:.1f} s wall "
          f"(target 30 s), {wall / n * 1e3:.1f} ms per point (wall x 1 / points)")
    from hlstab.runs.atlas import _stability_part, plan_atlas, slice_fit

    cfg = atlas_config(41)
    plan = plan_atlas(cfg)
    t0 = time.perf_counter()
    slice_fit(cfg, plan, 0)
    t1 = time.perf_counter()
    _stability_part(cfg, plan, 0)
    t2 = time.perf_counter()
    print(f"  of which (measured again, serially): guideway fit {t1 - t0:.1f} s, linear verdicts "
          f"with eigenvalues on the 41 x 41 plane {t2 - t1:.1f} s")
    rng = np.random.default_rng(0)
    grid = np.linspace(0, 6e4, 41), np.linspace(0, 1e5, 41)
    pts = [(float(rng.choice(grid[0])), float(rng.choice(grid[1]))) for _ in range(args.singles)]
    singles = time_single(pts)
    mean = float(np.mean(singles))
    per_point = wall * args.jobs / n
    print(f"single-run fast solver, {len(pts)} random points of the grid: {mean:.2f} s mean "
          f"(min {min(singles):.2f}, max {max(singles):.2f}) on one core")
    print(f"per-point cost (atlas core-seconds per point vs single run): {per_point * 1e3:.1f} ms "
          f"vs {mean * 1e3:.0f} ms: {mean / per_point:.0f}x lower (target >= 50x)")
    if args.big:
        wall_b, out_b = time_atlas(101, args.jobs)
        print(f"atlas 101 x 101: {wall_b:.1f} s wall (target 180 s), "
              f"{wall_b * args.jobs / out_b.size * 1e3:.1f} core-ms per point")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
