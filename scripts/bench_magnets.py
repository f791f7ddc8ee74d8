"""Cost of the chart set of several magnets against the single magnet's, in one run
(docs/speed.md, several magnets).

The chart set is what `hlstab sweep` computes per speed: the certified count of the gain
plane, its boundaries and every eigenvalue.  For each speed of the published sweep this
times, on one core and in this process,

* one magnet: `hlstab.linear.counting.count_gain_plane`, the boundary pieces and
  `hlstab.linear.eigenvalues.eigenvalues_gain_plane` (what `hlstab.linear.plane` runs);
* two magnets (two modules 5 m apart; a rigid 12 m pair): `count_array_plane` (the row
  crossings of the N boundary curves) and `array_eigenvalues_plane`;

and prints the totals and their ratio to the single magnet's; then the same for what
`hlstab sweep` runs per speed (`hlstab.linear.plane.evaluate_slice`: for several magnets
the certified curve count with its marginal points recounted, and the Hopf criticality of
the boundary, for both).  ``--check`` also counts the points of every ``check``-th grid
line in both gains and every point beside a change of the count (where a crossing put on
the wrong curve would show: `beside_changes`) by the brute-force argument principle
(`count_array`) and reports mismatches (0 expected); every line checks that the located
unstable eigenvalues equal the count.  ``--points`` adds the one-point verdicts of
`magnet_array_verdict`::

    python scripts/bench_magnets.py [--speeds 20] [--grid 201] [--check] [--points] [--rounds 1]

Timings depend on the machine and its load: compare lines of one run only.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable
from functools import partial

import numpy as np

import hlstab
from hlstab.linear.array_count import count_array, count_array_plane
from hlstab.linear.array_eigen import array_eigenvalues_plane, located_unstable
from hlstab.linear.array_plane import beside_changes
from hlstab.linear.boundaries import boundary_pieces
from hlstab.linear.counting import GainPlane, count_gain_plane
from hlstab.linear.eigenvalues import eigenvalues_gain_plane, vehicle_eigenvalues
from hlstab.linear.magnets import Layout, magnet_array, magnet_array_verdict
from hlstab.linear.numerics import Numerics
from hlstab.linear.plane import evaluate_slice
from hlstab.model import build_model
from hlstab.model.bridge import Model
from hlstab.model.characteristic import Characteristic

POINTS = ((0.5, 4e4, 3e4), (1.3, 2e4, 2e4))


def single_plane(model: Model, v_ratio: float, plane: GainPlane) -> int:
    """The one-magnet chart of one speed; returns the points whose located unstable
    eigenvalues differ from the count."""
    char = model.characteristic(v_ratio)
    cnt = count_gain_plane(char, plane)
    boundary_pieces(cnt.sampling.kp, cnt.sampling.kd, cnt.sampling.omega, plane)
    _, agree = eigenvalues_gain_plane(char, plane, n_unstable=cnt.n_unstable, count=cnt)
    return int(np.sum(~agree))


def array_plane(model: Model, layout: Layout, v_ratio: float, plane: GainPlane,
                check: int) -> tuple[int, int]:
    """The several-magnet chart of one speed; returns (points whose located unstable
    eigenvalues differ from a certain count, mismatches against the brute-force count on
    points of every ``check``-th grid line in both gains and beside every change of the
    count, 0 without)."""
    char = magnet_array(model, layout).characteristic(model.speed(v_ratio))
    cnt = count_array_plane(char, plane.kp, plane.kd)
    eig = array_eigenvalues_plane(char, plane.kp, plane.kd, None, cnt.n_unstable)
    ok = cnt.n_unstable >= 0
    differ = int(np.sum(located_unstable(eig)[ok] != cnt.n_unstable[ok]))
    bad = 0
    if check:
        sub = np.zeros(cnt.n_unstable.shape, dtype=bool)
        sub[::check, ::check] = True
        sub |= beside_changes(cnt.n_unstable)
        KP, KD = np.meshgrid(plane.kp, plane.kd)
        ref = count_array(char, KP[sub], KD[sub]).n_unstable
        both = (ref >= 0) & (cnt.n_unstable[sub] >= 0)
        bad = int(np.sum(ref[both] != cnt.n_unstable[sub][both]))
    return differ, bad


def single_magnet(char: Characteristic, plane: GainPlane) -> object:
    count_gain_plane(char, plane)
    return vehicle_eigenvalues(char, float(plane.kp[0]), float(plane.kd[0]))


def median_time(func: Callable[[], object], repeat: int) -> float:
    func()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        func()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def machine() -> str:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}, "
            f"Python {platform.python_version()}, numpy {np.__version__}")


def sweep_slices(model: Model, layouts: dict[str, Layout], speeds: np.ndarray,
                 plane: GainPlane, rounds: int = 1) -> None:
    """What hlstab sweep runs per speed (`evaluate_slice`): for several magnets the certified
    count (curve crossings, the marginal points recounted), the boundary, the eigenvalues
    and the Hopf criticality; the same for one magnet.  With ``rounds > 1`` the models take
    turns that many times and each prints its least CPU time (a busy neighbour core only
    ever adds time; taking turns spreads a change of load over all of them)."""
    print("as hlstab sweep runs it (evaluate_slice: count, boundary, eigenvalues, criticality)"
          + (f", least of {rounds} rounds" if rounds > 1 else ""))
    numerics = Numerics()
    models = {"one magnet": model}
    for name, layout in layouts.items():
        veh: dict[str, object] = {"magnets": [f"{x} m" for x in layout.positions], "body": layout.body}
        if layout.J is not None:
            veh["J"] = layout.J
        models[name] = build_model(hlstab.load_config({"vehicle": veh}), several_magnets=True)
    best = dict.fromkeys(models, np.inf)
    for _ in range(rounds):
        for name, m in models.items():
            t0 = time.process_time()
            for v in speeds:
                evaluate_slice(m, float(v), plane, numerics)
            best[name] = min(best[name], time.process_time() - t0)
    for name, t in best.items():
        ratio = "" if name == "one magnet" else f"   ({t / best['one magnet']:.2f} x one magnet)"
        print(f"  {name:28s} {t:8.2f} s CPU{ratio}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--speeds", type=int, default=20, help="speeds of 0.1 .. 2.0 c_cr")
    parser.add_argument("--grid", type=int, default=201, help="grid points per gain axis")
    parser.add_argument("--check", type=int, nargs="?", const=20, default=0,
                        help="brute-force count on every N-th grid line (default 20)")
    parser.add_argument("--points", action="store_true", help="also the one-point verdicts")
    parser.add_argument("--rounds", type=int, default=1,
                        help="the sweep lines' models take turns this many times (least time)")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print(machine())
    model = build_model(hlstab.load_config())
    M = model.suspension.M
    layouts = {"two modules, 5 m": Layout((-2.5, 2.5)),
               "rigid pair, 12 m": Layout((-6.0, 6.0), "rigid", M * 12.0)}
    speeds = np.linspace(0.1, 2.0, 20)[:: max(1, 20 // args.speeds)][: args.speeds]
    n = args.grid
    plane = GainPlane(np.linspace(0.0, 6e4, n), np.linspace(0.0, 1e5, n))
    small = GainPlane(plane.kp[:5], plane.kd[:5])
    # warm-up: numba's kernels loaded (or compiled) once, outside the timings
    single_plane(model, 1.0, small)
    array_plane(model, layouts["two modules, 5 m"], 1.0, small, 0)
    print(f"chart set: {speeds.size} speeds ({speeds[0]:.1f} .. {speeds[-1]:.1f} c_cr) x "
          f"{n} x {n} gain pairs, count + boundaries + eigenvalues, one core")
    t0 = time.process_time()
    differ1 = sum(single_plane(model, float(v), plane) for v in speeds)
    t_single = time.process_time() - t0
    print(f"  {'one magnet (hlstab.linear)':28s} {t_single:8.2f} s CPU   "
          f"(located != count at {differ1} points)")
    for name, layout in layouts.items():
        t0 = time.process_time()
        differ = bad = 0
        for v in speeds:
            d, b = array_plane(model, layout, float(v), plane, 0)
            differ, bad = differ + d, bad + b
        t = time.process_time() - t0
        print(f"  {name:28s} {t:8.2f} s CPU   ({t / t_single:.2f} x one magnet; "
              f"located != count at {differ} points)")
        if args.check:
            bad = sum(array_plane(model, layout, float(v), plane, args.check)[1] for v in speeds)
            print(f"  {'':28s} brute-force check (every {args.check}th point in both gains, every "
                  f"point beside a change): {bad} mismatches")
    sweep_slices(model, layouts, speeds, plane, args.rounds)
    if args.points:
        one = {"N = 1": Layout((0.0,)), **layouts}
        for v_ratio, kp, kd in POINTS:
            print(f"v = {v_ratio} c_cr, Kp = {kp / 1e3:g} kV/m, Kd = {kd / 1e3:g} kV s/m")
            char = model.characteristic(v_ratio)
            t_ref = median_time(partial(single_magnet, char, GainPlane(np.array([kp]), np.array([kd]))),
                                args.repeat)
            print(f"  {'hlstab.linear (one magnet)':28s} {1e3 * t_ref:8.1f} ms")
            for name, layout in one.items():
                t = median_time(partial(magnet_array_verdict, model, layout, v_ratio, kp, kd), args.repeat)
                print(f"  {name:28s} {1e3 * t:8.1f} ms")


if __name__ == "__main__":
    main()
