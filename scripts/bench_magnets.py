"""Cost of one certified verdict (count + eigenvalues) of several magnets (docs/magnets.md).

Times `hlstab.linear.magnets.magnet_array_verdict` for N = 1 and N = 2 (two modules, 5 m
apart; a rigid 12 m pair) at the same points, in the same run, as the median of repeats;
with the single-magnet engine (`hlstab.linear`'s count and vehicle eigenvalues) as the
reference for N = 1, and one batched gain plane per layout::

    python scripts/bench_magnets.py [--repeat 5] [--plane 41]

Timings depend on the machine and its load: compare lines of one run only.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from functools import partial

import numpy as np

import hlstab
from hlstab.linear.counting import GainPlane, count_gain_plane
from hlstab.linear.eigenvalues import vehicle_eigenvalues
from hlstab.linear.magnets import Layout, magnet_array_gain_plane, magnet_array_verdict
from hlstab.model import build_model
from hlstab.model.characteristic import Characteristic

POINTS = ((0.5, 4e4, 3e4), (1.3, 2e4, 2e4))


def single_magnet(char: Characteristic, plane: GainPlane) -> object:
    """The one-magnet engine's verdict: the count and the vehicle eigenvalues."""
    count_gain_plane(char, plane)
    return vehicle_eigenvalues(char, float(plane.kp[0]), float(plane.kd[0]))


def median_time(func: Callable[[], object], repeat: int) -> float:
    func()  # warm-up (imports, numba compilation of the single-magnet kernels)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        func()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--plane", type=int, default=41, help="grid points per gain axis")
    args = parser.parse_args()
    model = build_model(hlstab.load_config())
    M = model.suspension.M
    layouts = {
        "N = 1": Layout((0.0,)),
        "N = 2 modules, 5 m": Layout((-2.5, 2.5)),
        "N = 2 rigid, 12 m": Layout((-6.0, 6.0), "rigid", M * 12.0),
    }
    for v_ratio, kp, kd in POINTS:
        print(f"v = {v_ratio} c_cr, Kp = {kp / 1e3:g} kV/m, Kd = {kd / 1e3:g} kV s/m")
        char = model.characteristic(v_ratio)
        plane = GainPlane(np.array([kp]), np.array([kd]))

        t_ref = median_time(partial(single_magnet, char, plane), args.repeat)
        print(f"  {'hlstab.linear (one magnet)':28s} {1e3 * t_ref:8.1f} ms")
        base = None
        for name, layout in layouts.items():
            t = median_time(partial(magnet_array_verdict, model, layout, v_ratio, kp, kd),
                            args.repeat)
            base = base or t
            print(f"  {name:28s} {1e3 * t:8.1f} ms   ({t / base:.2f} x N = 1)")
    n = args.plane
    kp_axis, kd_axis = np.linspace(0.0, 6e4, n), np.linspace(0.0, 1e5, n)
    print(f"gain plane {n} x {n} at 1.3 c_cr (batched count, one run)")
    for name, layout in layouts.items():
        t0 = time.perf_counter()
        counts = magnet_array_gain_plane(model, layout, 1.3, kp_axis, kd_axis)
        t = time.perf_counter() - t0
        print(f"  {name:28s} {t:8.2f} s   ({1e6 * t / counts.size:.0f} us a point, "
              f"{int(np.sum(counts < 0))} marginal)")


if __name__ == "__main__":
    main()
