"""The figures of docs/magnets.md: two magnet modules (M/2 each) 5, 12.5 and 25 m apart at
0.5 and 1.3 c_cr against the single module alone (one magnet of M/2, the far-apart limit),
and the charts of configs/two-modules.toml, rigid-pair.toml and four-magnets.toml.

    PYTHONPATH=src python scripts/make_magnet_figures.py [--num 61] [OUT]

Computes the verdicts (certified counts and the boundary curves; no eigenvalues) on a
``num`` x ``num`` gain plane (0-60 kV/m, 0-100 kV s/m) per layout, writes the PNGs into
docs/figures/magnets/ (through `hlstab.results.charts.save_chart`), the sweeps into OUT
(kept: ``hlstab plot`` draws them again) and the numbers the page quotes to stdout: the
unstable share of each chart and the certified verdicts with eigenvalues at the issue's
points.  About a minute on the 2-core project machine.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from hlstab.config.schema import Config, config_from_dict, load_config
from hlstab.linear.magnets import magnet_array_verdict
from hlstab.model.bridge import build_model
from hlstab.plot.draw import curve_style
from hlstab.results.charts import save_chart
from hlstab.results.sweep import SweepResult
from hlstab.runs.sweep import compute_sweep

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures" / "magnets"  # not in the manifest of make_figures.py
SPACINGS = (5.0, 12.5, 25.0)
SPEEDS = (0.5, 1.3)
M = 7650.0
#: the issue's points: (v_ratio, Kp, Kd)
POINTS = ((0.5, 40e3, 30e3), (1.3, 20e3, 20e3))


def grids(num: int) -> dict[str, Any]:
    return {"v_ratio": list(SPEEDS), "Kp": {"start": 0.0, "stop": 6e4, "num": num},
            "Kd": {"start": 0.0, "stop": 1e5, "num": num}}


def sweep(config: Config, name: str, out: Path) -> SweepResult:
    t0 = time.perf_counter()
    res = compute_sweep(config, verdicts_only=True)
    res.to_hdf5(out / f"{name}.h5")
    share = ", ".join(f"{v:g} c_cr {np.mean(res.n_unstable[i] > 0):.1%}"
                      for i, v in enumerate(res.v_ratio))
    print(f"{name}: {time.perf_counter() - t0:.1f} s; unstable {share}; marginal "
          f"{np.mean(res.n_unstable < 0):.2%}", flush=True)
    return res


def _cells(ax: Any, res: SweepResult, i: int) -> None:
    kp, kd = res.kp / 1e3, res.kd / 1e3
    hp, hd = (kp[1] - kp[0]) / 2, (kd[1] - kd[0]) / 2
    n = res.n_unstable[i]
    rgba = np.ones(n.shape + (4,))
    rgba[n > 0, :3] = 0.72
    rgba[n < 0, :3] = (0.9, 0.6, 0.0)
    ax.imshow(rgba, origin="lower", extent=(kp[0] - hp, kp[-1] + hp, kd[0] - hd, kd[-1] + hd),
              aspect="auto", interpolation="nearest", zorder=0)


def comparison_figure(pairs: dict[float, SweepResult], single: SweepResult) -> Figure:
    """Rows: the speeds; columns: the spacings.  Grey: the pair is unstable; the pair's two
    curves in their styles; the single module's boundary dotted red; its Kp_min dashed."""
    fig = Figure(figsize=(10.5, 7.4), layout="constrained")
    axes = fig.subplots(len(SPEEDS), len(SPACINGS), sharex=True, sharey=True, squeeze=False)
    for r, v in enumerate(SPEEDS):
        for c, gap in enumerate(SPACINGS):
            ax, res = axes[r, c], pairs[gap]
            i = int(np.argmin(np.abs(res.v_ratio - v)))
            _cells(ax, res, i)
            b = res.boundaries[i]
            curve = np.asarray(b.extra["curve"].data)
            for j in (0, 1):
                keep = curve == j
                ax.plot(np.where(keep, b.kp, np.nan) / 1e3, np.where(keep, b.kd, np.nan) / 1e3,
                        zorder=3, **curve_style(j))
            s = single.boundaries[int(np.argmin(np.abs(single.v_ratio - v)))]
            ax.plot(s.kp / 1e3, s.kd / 1e3, color="#d62728", ls=(0, (1.0, 1.6)), lw=1.6, zorder=4)
            ax.axvline(res.kp_min[i] / 1e3, color="black", ls=(0, (4, 2.5)), lw=1.0, zorder=2)
            ax.set_xlim(res.kp[0] / 1e3, res.kp[-1] / 1e3)
            ax.set_ylim(res.kd[0] / 1e3, res.kd[-1] / 1e3)
            ax.set_title(rf"{gap:g} m apart, $v/c_\mathrm{{cr}}$ = {v:g}", fontsize=10)
            if r == len(SPEEDS) - 1:
                ax.set_xlabel(r"$K_p$ (kV/m)")
            if c == 0:
                ax.set_ylabel(r"$K_d$ (kV s/m)")
    handles = [Patch(facecolor="0.72", label="pair unstable"),
               Patch(facecolor="white", edgecolor="0.4", label="pair stable"),
               Line2D([], [], label="pair: boundary 1 of 2", **curve_style(0)),
               Line2D([], [], label="pair: boundary 2 of 2", **curve_style(1)),
               Line2D([], [], color="#d62728", ls=(0, (1.0, 1.6)), lw=1.6,
                      label="one module alone (M/2): boundary"),
               Line2D([], [], color="black", ls=(0, (4, 2.5)), lw=1.0, label=r"$K_p = K_{p,\min}$")]
    fig.legend(handles=handles, loc="outside lower center", ncols=3)
    fig.suptitle("Two magnet modules (M/2 each) on the beam against one module alone\n"
                 "beam guideway, R = 5 ohm, the published magnet and beam")
    return fig


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--num", type=int, default=61, help="gains per axis")
    ap.add_argument("out", nargs="?", default=".")
    args = ap.parse_args()
    out = Path(args.out)
    FIGURES.mkdir(parents=True, exist_ok=True)
    single = sweep(config_from_dict({"vehicle": {"M": M / 2}, "sweep": grids(args.num)}),
                   "module-alone", out)
    pairs = {}
    for gap in SPACINGS:
        cfg = config_from_dict({"vehicle": {"magnets": [-gap / 2, gap / 2]}, "sweep": grids(args.num)})
        pairs[gap] = sweep(cfg, f"pair-{gap:g}m", out)
    save_chart(comparison_figure(pairs, single), FIGURES / "spacings.png", None)
    for name in ("two-modules", "rigid-pair", "four-magnets"):
        cfg = load_config(ROOT / "configs" / f"{name}.toml")
        cfg = cfg.model_copy(update={"sweep": config_from_dict({"sweep": grids(args.num)}).sweep})
        save_chart(sweep(cfg, name, out).plot(), FIGURES / f"{name}.png", None)
    print("certified verdicts (count and eigenvalues) at the issue's points:")
    model = build_model(Config())
    from hlstab.model.magnets import Layout

    layouts = {f"{g:g} m apart": Layout((-g / 2, g / 2)) for g in SPACINGS}
    layouts["rigid 12 m, J = M (6 m)^2/3"] = Layout((-6.0, 6.0), "rigid", M * 36.0 / 3.0)
    for v, kp, kd in POINTS:
        for name, layout in layouts.items():
            ver = magnet_array_verdict(model, layout, v, kp, kd)
            right = ver.eigenvalues[ver.eigenvalues.real > -0.5]
            print(f"  {v:g} c_cr, {kp / 1e3:g}/{kd / 1e3:g} kV: {name}: n_unstable {ver.n_unstable}; "
                  f"rightmost {np.round(right[right.imag >= 0], 3).tolist()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
