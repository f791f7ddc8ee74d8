#!/usr/bin/env python3
"""Benchmark of `hlstab sweep` on the published chart set, against the literature's way.

Prints:
- the machine (processor, cores, load average: the figures are inflated on a shared box);
- the compiled eigenvalue kernel (numba): first call in a fresh environment (cold: JIT
  compile into an empty cache) and from the cache (warm), each in a fresh process;
- the chart set (20 speeds x 201 x 201 gains) as a user runs it, `hlstab sweep --jobs N`
  in a fresh process (interpreter start-up included), with eigenvalues and verdicts-only,
  ``--repeat`` times each (5; this machine's speed drifts by 10-30 % from minute to
  minute, so one run says little): every run's wall time, the median, CPU time (user +
  sys of every process) and peak memory (largest process);
- the same in-process with `run_sweep` (no interpreter start-up), wall and CPU;
- per plane on one core: the count (verdicts + boundaries) and the eigenvalues, CPU s;
- on a small grid, the per-point cost of a complex root search with
  scipy.optimize.fsolve from a spread of initial guesses (how stability maps are
  usually drawn), with how often it misses an unstable root that the certified count
  reports, and the ratio to hlstab's per-point cost of the full chart set.

Usage: python scripts/bench_sweep.py [--jobs 2] [--repeat 5] [--skip-full] [--skip-fsolve]
       [--reference CHARTSET.h5]   (a file of `hlstab sweep -o CHARTSET.h5`: also times the Hopf step)
"""

from __future__ import annotations

import argparse
import os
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
from hlstab.linear.eigenvalues import eigenvalues_gain_plane, refine_roots
from hlstab.model.bridge import build_model
from hlstab.model.characteristic import Characteristic
from hlstab.results.io import machine_description
from hlstab.runs.pages import small_pages
from hlstab.runs.sweep import local_backend, plan_sweep, run_sweep

POINTS = 20 * 201 * 201

KERNEL_PROBE = """
import time
t0 = time.perf_counter()
import numpy as np
from hlstab.config.schema import Config
from hlstab.linear.eigenvalues import refine_roots
from hlstab.model.bridge import build_model
from hlstab.model.characteristic import Characteristic
char = build_model(Config()).characteristic(1.3)
t1, c1 = time.perf_counter(), time.process_time()
refine_roots(char, np.array([-5.0 + 66.0j]), 2e4, 4e4)
t2, c2 = time.perf_counter(), time.process_time()
print(f"{t2 - t1:.3f} {c2 - c1:.3f}")
"""


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def timed_cli(args: list[str]) -> tuple[float, float, float]:
    """Wall time (s), CPU time (s, all processes) and peak RSS (MB, largest process) of
    `hlstab sweep` in a fresh process."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.h5"
        cmd = [sys.executable, "-m", "hlstab", "sweep", "-o", str(out), "--quiet", *args]
        cpu0 = _children_cpu()
        start = time.perf_counter()
        subprocess.run(cmd, check=True)
        wall = time.perf_counter() - start
        cpu = _children_cpu() - cpu0
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return wall, cpu, peak


def timed_in_process(jobs: int, verdicts_only: bool) -> tuple[float, float]:
    """Wall and CPU time (s, this process and its workers) of `run_sweep` in-process."""
    with tempfile.TemporaryDirectory() as tmp:
        cpu0 = time.process_time() + _children_cpu()
        start = time.perf_counter()
        run_sweep(Config(), Path(tmp) / "bench.h5", jobs=jobs, verdicts_only=verdicts_only)
        wall = time.perf_counter() - start
        cpu = time.process_time() + _children_cpu() - cpu0
    return wall, cpu


def kernel_first_call(cache_dir: str | None) -> tuple[float, float]:
    """Wall and CPU seconds of the first kernel call in a fresh process with numba's cache in
    ``cache_dir`` (None: the default cache, beside the sources, as `hlstab sweep` uses it)."""
    env = dict(os.environ) if cache_dir is None else {**os.environ, "NUMBA_CACHE_DIR": cache_dir}
    out = subprocess.run([sys.executable, "-c", KERNEL_PROBE], env=env, check=True,
                         capture_output=True, text=True)
    wall, cpu = out.stdout.split()[-2:]
    return float(wall), float(cpu)


def per_plane() -> list[tuple[float, float, float]]:
    """(v_ratio, count CPU s, eigenvalues CPU s) of every plane of the chart set, one core
    (with numpy's huge-page advice off, as in a sweep: `hlstab.runs.pages`)."""
    cfg = Config()
    model, plan, num = build_model(cfg), plan_sweep(cfg), cfg.numerics.to_numerics()
    # load the compiled kernel first (~0.5 s CPU from the cache), not inside the first plane
    refine_roots(model.characteristic(1.3), np.array([-5.0 + 66.0j]), 2e4, 4e4)
    rows = []
    with small_pages():
        for i in range(plan.n_slices):
            v = plan.point(i)[0]
            char = model.characteristic(v)
            t0 = time.process_time()
            count = count_gain_plane(char, plan.plane, num)
            t1 = time.process_time()
            eigenvalues_gain_plane(char, plan.plane, num, n_unstable=count.n_unstable,
                                   count=count)
            rows.append((v, t1 - t0, time.process_time() - t1))
    return rows


def fsolve_verdicts(char: Characteristic, kp: np.ndarray, kd: np.ndarray, guesses: np.ndarray) -> np.ndarray:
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


def fsolve_baseline() -> tuple[float, float]:
    """Per-point wall and CPU seconds of fsolve with 12 guesses (printing every guess set's
    figures)."""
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
    fs_pp = fs_cpu = float("nan")
    for label, guesses in sets.items():
        total_t, total_c, misses, false_alarms = 0.0, 0.0, 0, 0
        for v in speeds:
            t1, c1 = time.perf_counter(), time.process_time()
            fs = fsolve_verdicts(model.characteristic(v), kp, kd, guesses)
            total_t += time.perf_counter() - t1
            total_c += time.process_time() - c1
            misses += int(((counts[v] > 0) & ~fs).sum())
            false_alarms += int(((counts[v] == 0) & fs).sum())
        fs_pp, fs_cpu = total_t / points, total_c / points
        print(f"fsolve, {label} per point, {points} points: {fs_pp * 1e3:.1f} ms per point "
              f"({fs_cpu * 1e3:.1f} ms CPU); missed "
              f"{misses} of {unstable} unstable points ({misses / max(unstable, 1):.1%}), "
              f"false alarms {false_alarms}")
    print(f"hlstab count on the same grid: {t_count / points * 1e3:.3f} ms per point (small planes)")
    return fs_pp, fs_cpu


def hopf_time(path: Path) -> float:
    """CPU time (s) of the Hopf criticality (ell, criticality, Bautin points) on every boundary
    of a chart-set file: the part of the sweep that docs/model.md section 11 adds."""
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


def repeated_cli(args: list[str], repeat: int) -> tuple[list[float], float, float]:
    """Every run's wall time, the median CPU time and the largest peak RSS of ``repeat``
    runs of `hlstab sweep ARGS`."""
    runs = [timed_cli(args) for _ in range(repeat)]
    return ([r[0] for r in runs], float(np.median([r[1] for r in runs])),
            max(r[2] for r in runs))


def _walls(walls: list[float], limit: float | None = None) -> str:
    """The median and every run's wall time (and how many were under ``limit`` s)."""
    under = "" if limit is None else f"; {sum(w < limit for w in walls)} of {len(walls)} under {limit:g} s"
    return f"median {np.median(walls):.2f} s wall (runs: {', '.join(f'{w:.2f}' for w in walls)}{under})"


def full_chart_set(jobs: int, repeat: int, reference: Path | None = None,
                   ) -> tuple[float, float, dict[str, float]]:
    """Print the chart-set figures; return hlstab's per-point wall time (in-process) and
    CPU time (count + eigenvalues, one core, no start-up), and the issue's targets as
    measured (``cli``: the CLI's median with eigenvalues; ``verdicts``: the slower
    in-process verdicts-only run)."""
    with tempfile.TemporaryDirectory() as cache:
        cold = kernel_first_call(cache)
        warm = kernel_first_call(cache)
    print(f"eigenvalue kernel (numba), first call in a fresh process: cold (JIT compile, empty "
          f"cache) {cold[0]:.2f} s wall, {cold[1]:.2f} s CPU; warm (from the cache) {warm[0]:.2f} s "
          f"wall, {warm[1]:.2f} s CPU")
    kernel_first_call(None)  # the default cache is filled before the timed runs
    walls, cpu, peak = repeated_cli(["--jobs", str(jobs)], repeat)
    wall = float(np.median(walls))
    print(f"published chart set, verdicts + eigenvalues, `hlstab sweep --jobs {jobs}` (fresh "
          f"process, warm cache), {repeat} runs: {_walls(walls, 5.0)}, {cpu:.2f} s CPU, peak "
          f"{peak:.0f} MB (largest process)")
    walls_v, cpu_v, _ = repeated_cli(["--jobs", str(jobs), "--verdicts-only"], repeat)
    print(f"published chart set, verdicts only, `hlstab sweep --jobs {jobs} --verdicts-only`, "
          f"{repeat} runs: {_walls(walls_v)}, {cpu_v:.2f} s CPU")
    ref = reference
    if ref is not None and ref.exists():  # a stored chart-set file (`hlstab sweep -o FILE`)
        t_hopf = hopf_time(ref)
        print(f"Hopf criticality on its boundaries (20 slices, 1 process): {t_hopf:.2f} s CPU "
              f"= {t_hopf / (wall * jobs):.1%} of the full run's {jobs}-job CPU budget")
    w_in, c_in = timed_in_process(jobs, verdicts_only=False)
    print(f"in-process run_sweep(jobs={jobs}), verdicts + eigenvalues (no interpreter start-up; "
          f"workers started inside): {w_in:.2f} s wall, {c_in:.2f} s CPU")
    verdicts = []
    for j in sorted({1, jobs}):
        w_v, c_v = timed_in_process(j, verdicts_only=True)
        verdicts.append(w_v)
        print(f"in-process run_sweep(jobs={j}), verdicts only: {w_v:.2f} s wall, {c_v:.2f} s CPU")
    plan = plan_sweep(Config())
    for vo in (False, True):
        kind, n = local_backend(plan, verdicts_only=vo, jobs=jobs)
        workers = "threads" if kind == "threads" else "processes"
        how = "in the calling process" if n == 1 else f"on {n} {workers}"
        print(f"--backend auto with --jobs {jobs}, {'verdicts only' if vo else 'with eigenvalues'}: "
              f"{how}")
    rows = per_plane()
    counts, eigs = np.array([r[1] for r in rows]), np.array([r[2] for r in rows])
    print(f"per plane, one core (CPU s), count + boundaries: median {np.median(counts):.3f}, max "
          f"{counts.max():.3f}, total {counts.sum():.2f}; eigenvalues: median {np.median(eigs):.3f}, "
          f"max {eigs.max():.3f} (v/c_cr = {rows[int(eigs.argmax())][0]:.1f}), total {eigs.sum():.2f}")
    return (w_in / POINTS, float(counts.sum() + eigs.sum()) / POINTS,
            {"cli": wall, "verdicts": max(verdicts)})


def _met(ok: bool) -> str:
    return "met" if ok else "NOT met"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5, help="CLI runs of each kind (median)")
    ap.add_argument("--skip-full", action="store_true", help="only the fsolve comparison")
    ap.add_argument("--skip-fsolve", action="store_true", help="only the chart-set figures")
    ap.add_argument("--reference", type=Path, default=None, metavar="FILE",
                    help="a chart-set file written by `hlstab sweep` (the default grids): also time "
                         "the Hopf criticality on its boundaries")
    args = ap.parse_args()
    print(f"machine: {machine_description()}")
    targets: dict[str, float] = {}
    per_point = per_point_cpu = float("nan")
    if not args.skip_full:
        per_point, per_point_cpu, targets = full_chart_set(args.jobs, args.repeat, args.reference)
    ratio = float("nan")
    if not args.skip_fsolve:
        fs_pp, fs_cpu = fsolve_baseline()
        if np.isfinite(per_point):
            ratio = fs_pp / per_point
            print(f"hlstab full chart set (in-process, {args.jobs} jobs): {per_point * 1e6:.2f} us "
                  f"per point incl. eigenvalues -> {ratio:,.0f}x faster than fsolve with 12 "
                  f"guesses (wall), and certified")
            print(f"per point CPU (load-independent): hlstab {per_point_cpu * 1e6:.2f} us (count + "
                  f"eigenvalues) vs fsolve {fs_cpu * 1e3:.1f} ms -> {fs_cpu / per_point_cpu:,.0f}x")
    if targets:  # the three targets, as measured above
        line = (f"targets: chart set with eigenvalues {targets['cli']:.2f} s wall through the CLI "
                f"(median of {args.repeat} runs; < 5 s: {_met(targets['cli'] < 5.0)}); "
                f"verdicts only {targets['verdicts']:.2f} s "
                f"in-process, the slower run (< 1 s: {_met(targets['verdicts'] < 1.0)})")
        if np.isfinite(ratio):
            line += f"; {ratio:,.0f}x fsolve (>= 10,000x: {_met(ratio >= 1e4)})"
        print(line)
    print(f"machine at the end: load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
