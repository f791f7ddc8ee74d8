#!/usr/bin/env python3
"""The figures of docs/cycles.md: bifurcation diagrams of periodic orbits
(docs/model.md section 13), computed with `hlstab.cycles` and drawn by `hlstab.plot.cycles`.

* cycles-kd-1p3.png: along Kd at 1.3 c_cr, Kp = 20 kV/m, from the Hopf point (the
  unstable branch) and from the published stable cycle at Kd = 20 kV s/m (both ways);
* cycles-kd-0p5.png: along Kd at 0.5 c_cr, Kp = 20 kV/m, from the Hopf point;
* cycles-speed.png: along v/c_cr at Kp = 20 kV/m, Kd = 40 kV s/m, from the Hopf points;
* cycles-folds-1p3.png: the fold of cycles at 1.3 c_cr, sampled over Kp (one branch per
  Kp along Kd, `hlstab.nonlinear.cycles.folds`), on the gain plane with the Hopf boundary.

Prints each branch's summary. Usage: python scripts/make_cycles_figures.py [OUTDIR]
(default docs/figures); about a minute on a quiet machine.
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
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("docs/figures")
    n = 16
    hopf = hlstab.cycles(v_ratio=1.3, kp="20 kV/m", along="Kd", to="60 kV*s/m", harmonics=n,
                         max_points=200)
    big = hlstab.cycles("configs/limit-cycle.toml", v_ratio=1.3, kp="20 kV/m", kd="20 kV*s/m",
                        along="Kd", start="cycle", harmonics=24, max_points=200)
    hopf.branches += big.branches
    print(hopf.summary())
    save(hopf, out / "cycles-kd-1p3.png", branch=0, point=None)
    low = hlstab.cycles(v_ratio=0.5, kp="20 kV/m", along="Kd", to="0 kV*s/m", harmonics=n,
                        max_points=200)
    print(low.summary())
    save(low, out / "cycles-kd-0p5.png")
    speed = hlstab.cycles(kp="20 kV/m", kd="40 kV*s/m", along="v_ratio", harmonics=n,
                          max_points=200)
    print(speed.summary())
    save(speed, out / "cycles-speed.png")
    folds(out / "cycles-folds-1p3.png")


def folds(path: Path) -> None:
    import numpy as np
    from matplotlib.figure import Figure

    from hlstab.linear.hopf import MagnetOnGuideway
    from hlstab.model import build_model
    from hlstab.nonlinear.cycles.folds import fold_curve
    from hlstab.plot.cycles import fold_overlay

    model = build_model(hlstab.load_config(None))
    v = model.speed(1.3)
    kp = np.array([12e3, 16e3, 20e3, 24e3, 28e3, 32e3])
    fc = fold_curve(model.suspension, model.guideway, v, kp)
    for k, kdh, kdf, amp, st in zip(fc.kp, fc.kd_hopf, fc.kd, fc.amplitude, fc.status, strict=True):
        print(f"fold sample: Kp {k:.0f} V/m, Hopf Kd {kdh:.0f}, fold Kd {kdf:.0f} V s/m, "
              f"A {amp:.4g} m, {st}")
    w = np.geomspace(1.0, 2e3, 4000)
    kpb, kdb = MagnetOnGuideway(model.suspension, model.guideway, v).characteristic().boundary(w)
    with style():
        fig = Figure(figsize=(6.5, 5), layout="constrained")
        ax = fig.subplots()
        ok = (kpb > 0) & (kpb < 6e4) & (kdb > 0) & (kdb < 1e5)
        ax.plot(np.where(ok, kpb, np.nan) * 1e-3, np.where(ok, kdb, np.nan) * 1e-3, color="k",
                lw=1.2, label="Hopf boundary (linear)")
        ax.axvline(model.suspension.Kp_min * 1e-3, color="k", ls=":", lw=1, label="Kp_min")
        good = np.isfinite(fc.kd)
        fold_overlay(ax, fc.kp[good], fc.kd[good], label="fold of cycles (sampled)")
        ax.plot(fc.kp[good] * 1e-3, fc.kd[good] * 1e-3, "s", color="tab:red", mfc="none")
        ax.set_xlabel("Kp [kV/m]")
        ax.set_ylabel("Kd [kV s/m]")
        ax.set_title("1.3 c_cr: between the sub-critical Hopf boundary and the fold the "
                     "equilibrium is stable but not safe", fontsize=8)
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
        fig.savefig(path, dpi=SAVE_DPI)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
