#!/usr/bin/env python3
"""Regenerate the figures of the docs from the configs, with a manifest that tells stale ones.

Every figure in ``docs/figures/`` is drawn here from one config of ``configs/`` by the same
calls a user makes (``hlstab.stability_map``, ``hlstab.simulate``, ``hlstab.atlas``, then
the writer of ``hlstab plot``). ``docs/figures/manifest.json`` records, per figure: the
config, the SHA-256 of its text, the plot options, the SHA-256 of the PNG and a *tolerant
fingerprint* of the computed data it was drawn from (per array: shape, the count of each
integer value, the count of finite values and min / max / mean / std of the floats).
``tests/test_figures.py`` checks that the manifest lists exactly the figures in the folder,
that no config or PNG changed since, and recomputes the cheap figures' data and compares
their fingerprints with the tolerances of `compare` (so a change of the code that changes a
figure's data fails CI until the figures are regenerated).

Usage (from the repository root; several minutes for everything on 2 cores):

    python scripts/make_figures.py                      # every figure + the manifest
    python scripts/make_figures.py --only limit-cycle   # some figures (the manifest keeps the rest)
    python scripts/make_figures.py --list               # the figures, cheap ones marked
    python scripts/make_figures.py --check              # recompute the cheap ones, compare only
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
MANIFEST = FIGURES / "manifest.json"
SELECTED = [0.5, 0.8, 1.1, 1.2, 1.3, 2.0]


@dataclass(frozen=True)
class Data:
    """One computation: ``kind`` (``sweep``, ``simulate``, ``atlas``, ``cycles``) of
    ``config``, with ``options`` the keyword arguments of its `hlstab` function."""

    kind: str
    config: str  # path relative to the repository root
    options: dict[str, Any] = field(default_factory=dict)  # e.g. verdicts_only

    @property
    def key(self) -> str:
        return f"{self.kind}:{self.config}:{json.dumps(self.options, sort_keys=True)}"


@dataclass(frozen=True)
class Figure:
    """A figure: the data it is drawn from, the ``.plot()`` options, whether CI recomputes it."""

    name: str  # the PNG below docs/figures (a sub-folder allowed: "cycles/...")
    data: Data
    plot: dict[str, Any] = field(default_factory=dict)
    cheap: bool = False  # recomputed by tests/test_figures.py (a few seconds)
    cycles: Data | None = None  # a cycles file drawn on top (hlstab plot --cycles)


_GAIN_PLANE = Data("sweep", "configs/gain-plane.toml")
_SPEED = Data("sweep", "configs/eigenvalues-vs-speed.toml")
_COMPARE = Data("sweep", "configs/compare-guideways.toml", {"verdicts_only": True})
_FOLD = Data("cycles", "configs/fold-curve-1p3.toml", {"v_ratio": 1.3, "kp": 2e4, "along": "Kd",
                                                         "to": 6e4, "fold_curve": True,
                                                         "fold_points": 60})

ALL: list[Figure] = [
    Figure("eigenvalues-vs-speed", _SPEED, cheap=True),
    Figure("gain-plane", _GAIN_PLANE),
    Figure("gain-plane-overlay", _GAIN_PLANE, {"layout": "overlay"}),
    Figure("gain-plane-selected", _GAIN_PLANE, {"speeds": SELECTED}),
    Figure("gain-plane-abscissa", _GAIN_PLANE, {"field": "abscissa", "speeds": SELECTED}),
    Figure("hopf-criticality", _GAIN_PLANE, {"speeds": [0.5, 0.8, 1.1, 1.3, 1.6, 2.0]}),
    Figure("limit-cycle", Data("simulate", "configs/limit-cycle.toml"), cheap=True),
    Figure("collision", Data("simulate", "configs/collision.toml"), cheap=True),
    Figure("compare-guideways", _COMPARE, {"layout": "overlay", "speeds": [0.5, 1.3]}, cheap=True),
    Figure("atlas-1p3", Data("atlas", "configs/atlas-1p3.toml")),
    Figure("atlas-continuation-kd", Data("atlas", "configs/atlas-continuation-kd.toml")),
    Figure("atlas-continuation-kp8", Data("atlas", "configs/atlas-continuation-kp8.toml")),
    # docs/cycles.md (cycles/cycles-kd-1p3.png joins two computations with different configs:
    # scripts/make_cycles_figures.py draws it; see UNMANAGED). Not cheap: 5-30 s each.
    Figure("cycles/cycles-kd-0p5", Data("cycles", "configs/cycles.toml", {
        "v_ratio": 0.5, "kp": 2e4, "along": "Kd", "to": 0.0})),
    Figure("cycles/cycles-speed", Data("cycles", "configs/cycles.toml", {
        "kp": 2e4, "kd": 4e4, "along": "v_ratio"})),
    Figure("cycles/fold-curve-1p3", _FOLD),
    Figure("cycles/gain-plane-fold-1p3", Data("sweep", "configs/fold-curve-1p3.toml"), cycles=_FOLD),
]
#: PNGs below docs/figures/cycles drawn elsewhere, and why
UNMANAGED = {"cycles/cycles-kd-1p3": "two hlstab.cycles runs with different configs on one "
             "chart (the Hopf branch and the published cycle's): scripts/make_cycles_figures.py"}
BY_NAME = {f.name: f for f in ALL}


# ---------------------------------------------------------------------------- computing


def compute(data: Data, jobs: int = 1, path: Path | None = None) -> Any:
    """The result object of ``data``, computed as the CLI would (and written to ``path``,
    the file ``hlstab plot`` reads, if given)."""
    import hlstab

    config = hlstab.load_config(ROOT / data.config)
    if data.kind == "atlas":  # hlstab atlas writes its file itself
        return hlstab.atlas(config, path=path, jobs=jobs, **data.options)
    if data.kind == "cycles":  # hlstab.cycles writes its file itself
        return hlstab.cycles(config, path=path, **data.options)
    if data.kind == "sweep":
        result = hlstab.stability_map(config, path=path, jobs=jobs, **data.options)
    elif data.kind == "simulate":
        result = hlstab.simulate(config, **data.options)
        if path is not None:
            result.to_hdf5(path)
    else:
        raise ValueError(f"kind: unknown computation {data.kind!r}")
    return result


def draw(figure: Figure, data_file: Path, path: Path, cycles: Path | None = None) -> None:
    """Draw ``figure`` from the result file ``data_file`` into ``path``: exactly what
    ``hlstab plot DATA_FILE -o PATH [--cycles CYCLES]`` with the figure's options writes
    (style, resolution)."""
    import matplotlib

    matplotlib.use("Agg")
    from hlstab.results.charts import plot_file

    extra = {"cycles": cycles} if cycles is not None else {}
    plot_file(data_file, path, **figure.plot, **extra)


# ---------------------------------------------------------------------------- fingerprints


def _arrays(result: Any) -> dict[str, np.ndarray]:
    """Every numeric array a figure can be drawn from: the result's xarray variables and
    coordinates, and (sweeps) the boundary curves with their extra arrays."""
    out: dict[str, np.ndarray] = {}
    ds = result.to_xarray()
    for name in [*ds.coords, *ds.data_vars]:
        values = np.asarray(ds[name].values)
        if values.dtype.kind in "biufc":
            out[str(name)] = values
    boundaries = getattr(result, "boundaries", None)
    if isinstance(boundaries, dict) and boundaries:  # sweeps: every slice's curve, joined
        parts: dict[str, list[np.ndarray]] = {}
        for i in sorted(boundaries):
            b = boundaries[i]
            for part in ("kp", "kd", "omega"):
                parts.setdefault(part, []).append(np.asarray(getattr(b, part)).reshape(-1))
            for extra, variable in sorted(b.extra.items()):
                values = np.asarray(getattr(variable, "values", variable)).reshape(-1)
                if values.dtype.kind in "biufc":
                    parts.setdefault(extra, []).append(values)
        for part, arrays in parts.items():
            out[f"boundaries.{part}"] = np.concatenate(arrays)
    return out


def _print(values: np.ndarray, boundary: bool) -> dict[str, Any]:
    flat = values.reshape(-1)
    entry: dict[str, Any] = {"boundary": True} if boundary else {"shape": list(values.shape)}
    if flat.dtype.kind in "biu":
        uniq, counts = np.unique(flat, return_counts=True)
        entry["counts"] = {str(int(u)): int(c) for u, c in zip(uniq, counts, strict=True)}
        return entry
    mask = np.isfinite(flat)  # for complex values: both parts finite
    parts = {"re": flat.real, "im": flat.imag} if flat.dtype.kind == "c" else {"": flat}
    for label, part in parts.items():
        finite = part[mask].astype(np.float64)
        stats = ([float(finite.min()), float(finite.max()), float(finite.mean()),
                  float(finite.std())] if finite.size else [])
        entry[f"finite{label}"] = int(finite.size)
        entry[f"stats{label}"] = [float(f"{x:.9g}") for x in stats]
    return entry


def fingerprint(result: Any) -> dict[str, Any]:
    """The tolerant fingerprint of a result's data (module docstring). The boundary curves
    (all slices joined, ``boundaries.*``) are sampled adaptively, so for them no shape is
    kept and `compare` is looser (their sample count and extremes)."""
    return {name: _print(values, name.startswith("boundaries."))
            for name, values in sorted(_arrays(result).items())}


def compare(stored: dict[str, Any], fresh: dict[str, Any]) -> list[str]:
    """Differences between two fingerprints beyond the tolerances; an array that is no longer
    in the result counts, one it gained does not (the figure did not draw it). Arrays on the grid:
    counts of each integer value and of finite values within ``max(2, 1e-4 n)``, the
    statistics within ``1e-5`` of the array's largest statistic. Boundary curves (adaptive
    samples): counts within ``max(2, 1e-2 n)``, min and max within ``1e-3``. Rounding and the
    CPU-dependent last bits stay far below these; a change of what a figure shows does not."""
    problems: list[str] = []
    for name in sorted(stored):  # arrays a result gained since do not change the figure
        if name not in fresh:
            problems.append(f"{name}: no longer in the result")
            continue
        a, b = stored[name], fresh[name]
        if a.get("shape") != b.get("shape"):
            problems.append(f"{name}: shape {a.get('shape')} != {b.get('shape')}")
            continue
        curve = bool(a.get("boundary"))
        if "shape" in a:
            n = math.prod(a["shape"])
        else:
            n = sum(a.get("counts", {}).values()) or max(
                [v for k, v in a.items() if k.startswith("finite")] or [0])
        slack = max(2, int((1e-2 if curve else 1e-4) * n))
        if "counts" in a or "counts" in b:
            ca, cb = a.get("counts", {}), b.get("counts", {})
            for value in sorted(set(ca) | set(cb)):
                if abs(ca.get(value, 0) - cb.get(value, 0)) > slack:
                    problems.append(f"{name}: {ca.get(value, 0)} -> {cb.get(value, 0)} values == {value}")
            continue
        for key in sorted(k for k in a if k.startswith("finite")):
            if abs(a[key] - b.get(key, 0)) > slack:
                problems.append(f"{name}: {a[key]} -> {b.get(key, 0)} finite values")
        for key in sorted(k for k in a if k.startswith("stats")):
            sa, sb = np.asarray(a[key]), np.asarray(b.get(key, []))
            if sa.shape != sb.shape:
                problems.append(f"{name}: statistics {a[key]} -> {b.get(key)}")
                continue
            if curve:
                sa, sb = sa[:2], sb[:2]  # min and max
            scale = float(np.max(np.abs(sa))) if sa.size else 0.0
            rel = 1e-3 if curve else 1e-5
            if sa.size and not np.allclose(sa, sb, rtol=0.0, atol=rel * scale + 1e-300):
                problems.append(f"{name}: min/max/mean/std {a[key]} -> {b[key]}")
    return problems


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def entry(figure: Figure, result: Any, png: Path) -> dict[str, Any]:
    """The manifest entry of ``figure`` drawn into ``png`` from ``result``."""
    return {
        "config": figure.data.config,
        "config_sha256": sha256(ROOT / figure.data.config),
        "kind": figure.data.kind,
        "options": figure.data.options,
        "plot": figure.plot,
        **({"cycles": {"config": figure.cycles.config, "kind": figure.cycles.kind,
                       "options": figure.cycles.options}} if figure.cycles else {}),
        "cheap": figure.cheap,
        "png_sha256": sha256(png),
        "data": fingerprint(result),
    }


def load_manifest() -> dict[str, Any]:
    return json.loads(MANIFEST.read_text()) if MANIFEST.exists() else {"figures": {}}


def write_manifest(manifest: dict[str, Any]) -> None:
    import hlstab

    manifest["hlstab_version"] = hlstab.__version__
    manifest["figures"] = dict(sorted(manifest["figures"].items()))
    tmp = MANIFEST.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(manifest, indent=1) + "\n")
    tmp.replace(MANIFEST)


# ---------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="+", metavar="NAME", choices=sorted(BY_NAME),
                        help="draw only these figures")
    parser.add_argument("--jobs", type=int, default=2, help="sweep and atlas workers (2)")
    parser.add_argument("--list", action="store_true", help="list the figures and exit")
    parser.add_argument("--check", action="store_true",
                        help="recompute the cheap figures' data and compare with the manifest")
    args = parser.parse_args(argv)
    if args.list:
        for f in ALL:
            print(f"{f.name:28s} {f.data.kind:8s} {f.data.config}{'  (cheap)' if f.cheap else ''}")
        return 0
    manifest = load_manifest()
    if args.check:
        bad = 0
        for f in (f for f in ALL if f.cheap):
            problems = compare(manifest["figures"][f.name]["data"], fingerprint(compute(f.data)))
            print(f"{f.name}: {'stale: ' + '; '.join(problems) if problems else 'current'}")
            bad += bool(problems)
        return 1 if bad else 0
    chosen = [BY_NAME[n] for n in args.only] if args.only else ALL
    results: dict[str, Any] = {}
    FIGURES.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hlstab-figures-") as tmp:
        for f in chosen:
            t0 = time.perf_counter()
            data_file = Path(tmp) / f"{len(results)}.h5"
            if f.data.key not in results:
                result = compute(f.data, jobs=args.jobs, path=data_file)
                results[f.data.key] = (result, data_file)
            result, data_file = results[f.data.key]
            overlay = None
            if f.cycles is not None:
                if f.cycles.key not in results:
                    cycles_file = Path(tmp) / f"{len(results)}.h5"
                    results[f.cycles.key] = (compute(f.cycles, path=cycles_file), cycles_file)
                overlay = results[f.cycles.key][1]
            png = FIGURES / f"{f.name}.png"
            png.parent.mkdir(parents=True, exist_ok=True)
            draw(f, data_file, png, overlay)
            manifest["figures"][f.name] = entry(f, result, png)
            print(f"{f.name:28s} {time.perf_counter() - t0:7.1f} s  {png.relative_to(ROOT)}",
                  flush=True)
    write_manifest(manifest)
    print(f"total {time.perf_counter() - start:.1f} s; manifest {MANIFEST.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
