"""The several-magnet curve count against the argument principle at every point of many
small gain planes (docs/model.md section 14, docs/speed.md, several magnets).

For each layout and speed, `count_array_plane` (the row crossings of the ``N`` boundary
curves, no recount) and `count_array` (the argument principle at every point) count the
grids 0-60 kV/m x 0-100 kV s/m of the given sizes; every point where both are certain
and differ is printed, and the totals at the end (0 wrong expected).  A layout whose
steady state is refused at a speed (a magnet would have to push) is skipped there::

    python scripts/scan_array_count.py [--grids 25x28 41x44] [--speeds 20] [--offset 0] [--step 2]

The argument principle costs about 1 ms a point: the defaults (four layouts, ten speeds,
two grids: 100,160 points) take a few minutes on one core.
"""

from __future__ import annotations

import argparse

import numpy as np

import hlstab
from hlstab.errors import ConfigError
from hlstab.linear.array_count import count_array, count_array_plane
from hlstab.linear.numerics import Numerics
from hlstab.model import build_model
from hlstab.model.magnets import ArrayCharacteristic


def layouts(M: float) -> dict[str, dict[str, object]]:
    """Two modules 5, 12.5 and 25 m apart and a rigid 12 m pair (vehicle sections)."""
    return {"modules 12.5 m": {"magnets": ["-6.25 m", "6.25 m"]},
            "modules 5 m": {"magnets": ["-2.5 m", "2.5 m"]},
            "modules 25 m": {"magnets": ["-12.5 m", "12.5 m"]},
            "rigid 12 m": {"magnets": ["-6 m", "6 m"], "body": "rigid", "J": M * 12.0}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--grids", nargs="+", default=["25x28", "41x44"], help="KpxKd sizes")
    parser.add_argument("--speeds", type=int, default=20, help="speeds of 0.1 .. 2.0 c_cr")
    parser.add_argument("--offset", type=int, default=0, help="first speed taken")
    parser.add_argument("--step", type=int, default=2, help="every step-th speed")
    args = parser.parse_args()
    grids = [tuple(int(x) for x in g.split("x")) for g in args.grids]
    speeds = np.linspace(0.1, 2.0, args.speeds)[args.offset::args.step]
    num = Numerics()
    M = build_model(hlstab.load_config()).suspension.M
    total = wrong = 0
    for name, vehicle in layouts(M).items():
        model = build_model(hlstab.load_config({"vehicle": vehicle}), several_magnets=True)
        for v in speeds:
            try:
                steady = model.array_steady_state(float(v))
            except ConfigError:
                print(f"{name}: v = {v:.2f} c_cr skipped (the steady state is refused)")
                continue
            char = ArrayCharacteristic(model.magnet_array(), steady)
            for nkp, nkd in grids:
                kp, kd = np.linspace(0.0, 6e4, nkp), np.linspace(0.0, 1e5, nkd)
                fast = count_array_plane(char, kp, kd, num).n_unstable
                KP, KD = np.meshgrid(kp, kd)
                ref = count_array(char, KP, KD, num).n_unstable
                bad = np.argwhere((fast >= 0) & (ref >= 0) & (fast != ref))
                total += fast.size
                wrong += len(bad)
                for j, i in bad:
                    print(f"WRONG {name} v = {v:.2f} c_cr, {nkp} x {nkd}: Kp {kp[i]:.1f} V/m, "
                          f"Kd {kd[j]:.2f} V s/m: curve count {fast[j, i]}, argument principle {ref[j, i]}")
        print(f"{name}: {total} points so far, {wrong} wrong", flush=True)
    print(f"total {total} points, {wrong} where the curve count differs from the argument principle")


if __name__ == "__main__":
    main()
