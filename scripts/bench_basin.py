"""Benchmark of `hlstab basin` (issue 21): a 41 x 41 critical-disturbance map at 1.3 c_cr
over the published window (30 s per run, tolerance 0.05 mm, up to 0.9 of the gap), wall
time on this machine, next to a baseline measured in the same run: `hlstab atlas` at one
offset (1 mm) over the same grid and jobs.  The target is under 2 minutes on 2 cores.

    PYTHONPATH=src python scripts/bench_basin.py [--jobs 2] [--n 41]

Prints the machine (processor, cores, load) first: figures from a loaded machine are upper
bounds.  The numba kernel's compile is cached on disk (first run: add its time).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from hlstab.config.schema import Config, config_from_dict
from hlstab.results.io import machine_description


def grids(n: int) -> dict[str, object]:
    return {"v_ratio": 1.3, "Kp": {"start": 0.0, "stop": 6e4, "num": n},
            "Kd": {"start": 0.0, "stop": 1e5, "num": n}, "duration": 30.0}


def time_basin(n: int, jobs: int) -> tuple[float, object]:
    from hlstab.results.basin import BasinResult
    from hlstab.runs.basin import run_basin

    cfg: Config = config_from_dict({"basin": grids(n)})
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        path = run_basin(cfg, Path(tmp) / "b.h5", jobs=jobs)
        wall = time.perf_counter() - t0
        return wall, BasinResult.from_hdf5(path)


def time_atlas(n: int, jobs: int) -> float:
    from hlstab.runs.atlas import run_atlas

    cfg = config_from_dict({"simulation": {"gap_offset": 1e-3}, "atlas": grids(n)})
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_atlas(cfg, Path(tmp) / "a.h5", jobs=jobs)
        return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--n", type=int, default=41)
    args = ap.parse_args()
    print(machine_description(), f"load {os.getloadavg()[0]:.1f}", flush=True)
    wall_a = time_atlas(args.n, args.jobs)
    print(f"baseline: atlas {args.n} x {args.n} at 1 mm, --jobs {args.jobs}: {wall_a:.1f} s "
          f"(load {os.getloadavg()[0]:.1f})", flush=True)
    wall_b, res = time_basin(args.n, args.jobs)
    runs = sum(np.asarray(res.arrays[f"runs_{d}"]).sum() for d in ("closing", "opening"))  # type: ignore[attr-defined]
    searched = int((np.asarray(res.n_unstable) == 0).sum())  # type: ignore[attr-defined]
    print(f"basin {args.n} x {args.n}, --jobs {args.jobs}: {wall_b:.1f} s (load "
          f"{os.getloadavg()[0]:.1f}); {searched} stable points searched, {runs} runs "
          f"({runs / max(searched, 1):.1f} per point), {wall_b / wall_a:.1f} x the atlas; "
          f"target 120 s", flush=True)
    print(res.summary())  # type: ignore[attr-defined]
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
