#!/usr/bin/env python3
"""The figure of docs/cycles.md that joins two computations (docs/model.md section 13),
computed with `hlstab.cycles` and drawn by `hlstab.plot.cycles`:

* cycles-kd-1p3.png: along Kd at 1.3 c_cr, Kp = 20 kV/m, from the Hopf point (the
  unstable branch) and from the published stable cycle at Kd = 20 kV s/m (both ways,
  configs/limit-cycle.toml).

The other cycles figures (along Kd at 0.5 c_cr, along speed, the fold curve and the
gain-plane chart with it) are drawn by scripts/make_figures.py with the staleness
manifest; this one is not (two runs with different configs on one chart).
Prints the branches' summary. Usage: python scripts/make_cycles_figures.py [OUTDIR]
(default docs/figures/cycles); about 30 s on a quiet machine.
"""

from __future__ import annotations

import sys
from pathlib import Path

import hlstab
from hlstab.plot.cycles import cycles_figure
from hlstab.plot.style import SAVE_DPI, style


def save(res: object, path: Path, **options: object) -> None:
    with style():
        fig = cycles_figure(res, **options)
        fig.savefig(path, dpi=SAVE_DPI)
    print(f"wrote {path}")


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("docs/figures/cycles")
    n = 16
    hopf = hlstab.cycles(v_ratio=1.3, kp="20 kV/m", along="Kd", to="60 kV*s/m", harmonics=n,
                         max_points=200)
    big = hlstab.cycles("configs/limit-cycle.toml", v_ratio=1.3, kp="20 kV/m", kd="20 kV*s/m",
                        along="Kd", start="cycle", harmonics=24, max_points=200)
    hopf.branches += big.branches
    print(hopf.summary())
    save(hopf, out / "cycles-kd-1p3.png", branch=0, point=None)


if __name__ == "__main__":
    main()
