"""The figures of docs/basin.md: the critical-disturbance maps at 1.3 and 0.5 c_cr
(configs/basin-1p3.toml, basin-0p5.toml), the critical offsets along Kd at Kp = 20 kV/m at
both speeds, and the gain designs over 0.1-2.0 c_cr (configs/design.toml, 2 mm, 0.05 1/s)
and 0.1-1.3 c_cr (configs/design-1p3.toml, 2 mm, 0.5 1/s).

    PYTHONPATH=src python scripts/make_basin_figures.py [--jobs 2] [OUT]

Writes OUT/basin-1p3.h5, basin-0p5.h5 (kept: the numbers the page quotes are printed from
them), the PNGs into docs/figures/basin/ and the figures the page quotes to stdout.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from hlstab.config.schema import config_from_dict, load_config
from hlstab.results.basin import BasinResult
from hlstab.runs.basin import run_basin
from hlstab.runs.design import run_design

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures" / "basin"  # not yet in the manifest of make_figures.py


def at(res: BasinResult, kp: float, kd: float) -> str:
    j = int(np.argmin(np.abs(res.axes["kd"] - kd)))
    i = int(np.argmin(np.abs(res.axes["kp"] - kp)))
    c, o = res.arrays["critical_closing"][0, j, i], res.arrays["critical_opening"][0, j, i]
    oc, oo = res.arrays["outcome_closing"][0, j, i], res.arrays["outcome_opening"][0, j, i]
    return (f"Kp {res.axes['kp'][i] / 1e3:g} kV/m, Kd {res.axes['kd'][j] / 1e3:g} kV s/m: "
            f"n_unstable {int(res.n_unstable[0, j, i])}, closing {c * 1e3:.2f} mm (outcome {oc}), "
            f"opening {o * 1e3:.2f} mm (outcome {oo})")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("out", nargs="?", default=".")
    args = ap.parse_args()
    out = Path(args.out)
    for tag in ("1p3", "0p5"):
        t0 = time.perf_counter()
        path = run_basin(load_config(ROOT / "configs" / f"basin-{tag}.toml"), out / f"basin-{tag}.h5",
                         jobs=args.jobs)
        res = BasinResult.from_hdf5(path)
        print(f"basin {tag}: {time.perf_counter() - t0:.0f} s; {res.summary()}", flush=True)
        for kp, kd in ((20e3, 20e3), (20e3, 40e3), (20e3, 60e3), (40e3, 60e3)):
            print("  ", at(res, kp, kd))
        res.plot().savefig(FIGURES / f"basin-{tag}.png", dpi=110)
    # critical offsets along Kd at Kp = 20 kV/m (fine line)
    for tag, v, lo in (("1p3", 1.3, 30e3), ("0p5", 0.5, 10e3)):
        cfg = config_from_dict({"basin": {"v_ratio": [v], "Kp": [20e3],
                                          "Kd": {"start": lo, "stop": lo + 40e3, "num": 41}}})
        path = run_basin(cfg, out / f"line-{tag}.h5", jobs=args.jobs)
        res = BasinResult.from_hdf5(path)
        res.plot().savefig(FIGURES / f"basin-line-{tag}.png", dpi=110)
        kd, c = res.axes["kd"], res.arrays["critical_closing"][0, :, 0]
        first = int(np.argmax(res.n_unstable[0, :, 0] == 0))
        print(f"line {tag}: first stable Kd {kd[first] / 1e3:.1f} kV s/m; closing (mm) at +0, +1, "
              f"+2, +5, +10 kV s/m:", [f"{c[min(first + k, kd.size - 1)] * 1e3:.2f}"
                                       for k in (0, 1, 2, 5, 10)], flush=True)
    for name, margin in (("design", 0.05), ("design-1p3", 0.5)):
        t0 = time.perf_counter()
        des = run_design(load_config(ROOT / "configs" / f"{name}.toml"), 2e-3, margin, jobs=args.jobs)
        print(f"{name}: {time.perf_counter() - t0:.0f} s\n{des.summary()}")
        print(json.dumps({k: v for k, v in des.to_dict().items()
                          if k not in ("critical_closing", "critical_opening", "decay_rate")}))
        des.plot().savefig(FIGURES / f"basin-{name}.png", dpi=100)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
