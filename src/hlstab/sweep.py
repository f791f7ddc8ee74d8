"""Parallel stability sweeps (`hlstab sweep`) and their HDF5 files.

A sweep is a set of *slices*: one gain plane ``(Kd, Kp)`` at each point of the
outer axes (the speeds ``v/c_cr``).  Each slice is evaluated by
:func:`evaluate_slice` (certified count, eigenvalues, D-decomposition curve,
branch points).  Slices run in parallel (joblib) in chunks of consecutive
speeds so that eigenvalues are continued in speed within a chunk.

Every finished slice is saved at once, atomically, to ``OUT.parts/`` beside
the result, which bounds memory and makes a killed sweep resumable
(``--resume``).  The HDF5 file is assembled from the parts into a temporary
file and renamed only when complete.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from numpy.typing import NDArray

from . import __version__
from .config import Config, NumericsConfig
from .errors import UserError
from .guideway import Beam
from .model import Model, build_model
from .results import atomic_output, check_output_path, write_dataset, write_provenance
from .stability import GainPlane, count_gain_plane, eigenvalues_gain_plane

__all__ = ["SliceResult", "SweepPlan", "evaluate_slice", "plan_sweep", "run_sweep"]

PARTS_FORMAT = 1
#: largest gain plane for which eigenvalues are continued from the previous speed
CONTINUATION_MAX_POINTS = 4096


# --------------------------------------------------------------------------- one slice


@dataclass
class SliceResult:
    """Everything computed for one gain plane at one speed."""

    n_unstable: NDArray[np.int8]  # (nkd, nkp), -1 marginal
    boundary: NDArray[np.float64]  # (n, 3): Kp (V/m), Kd (V s/m), omega (rad/s); NaN rows split
    branch_points: NDArray[np.complex128]  # (6,) 1/s, NaN-padded
    kp_min: float
    eigenvalues: NDArray[np.complex128] | None = None  # (nkd, nkp, modes)
    n_located: NDArray[np.int8] | None = None  # located eigenvalues with Re s > 0

    def arrays(self) -> dict[str, NDArray]:
        out: dict[str, NDArray] = {
            "n_unstable": self.n_unstable,
            "boundary": self.boundary,
            "branch_points": self.branch_points,
            "kp_min": np.array(self.kp_min),
        }
        if self.eigenvalues is not None and self.n_located is not None:
            out["eigenvalues"] = self.eigenvalues
            out["n_located"] = self.n_located
        return out

    @classmethod
    def from_arrays(cls, data: dict[str, NDArray]) -> SliceResult:
        return cls(
            n_unstable=data["n_unstable"],
            boundary=data["boundary"],
            branch_points=data["branch_points"],
            kp_min=float(data["kp_min"]),
            eigenvalues=data.get("eigenvalues"),
            n_located=data.get("n_located"),
        )


def _boundary_pieces(kp: NDArray, kd: NDArray, omega: NDArray, plane: GainPlane) -> NDArray:
    """The D-decomposition samples near the chart, pieces separated by NaN rows."""
    lo_p, hi_p = plane.kp.min(), plane.kp.max()
    lo_d, hi_d = plane.kd.min(), plane.kd.max()
    wp = max(hi_p - lo_p, abs(hi_p), 1.0)
    wd = max(hi_d - lo_d, abs(hi_d), 1.0)
    near = (kp > lo_p - wp) & (kp < hi_p + wp) & (kd > lo_d - wd) & (kd < hi_d + wd)
    keep = near.copy()
    keep[:-1] |= near[1:]  # keep one sample beyond each end so lines reach the frame
    keep[1:] |= near[:-1]
    rows = []
    prev = -2
    for j in np.nonzero(keep)[0]:
        if j != prev + 1 and rows:
            rows.append((np.nan, np.nan, np.nan))
        rows.append((kp[j], kd[j], omega[j]))
        prev = j
    return np.array(rows, dtype=float).reshape(-1, 3)


def evaluate_slice(
    model: Model,
    v_ratio: float,
    plane: GainPlane,
    numerics: NumericsConfig,
    verdicts_only: bool = False,
    previous: NDArray[np.complex128] | None = None,
) -> SliceResult:
    """Count, boundary, branch points (and eigenvalues) of one gain plane at ``v_ratio``."""
    char = model.characteristic(v_ratio)
    count = count_gain_plane(char, plane, numerics)
    smp = count.sampling
    boundary = _boundary_pieces(smp.kp, smp.kd, smp.omega, plane)
    bp = np.full(6, np.nan + 0j)
    if isinstance(model.guideway, Beam):
        pts = model.guideway.branch_points(char.v)
        bp[: pts.size] = pts
    result = SliceResult(
        n_unstable=count.n_unstable, boundary=boundary, branch_points=bp, kp_min=char.p_offset
    )
    if not verdicts_only:
        # continuation in speed: worth its cost on small planes (speed sweeps), where
        # the speed steps are fine; large planes are seeded well enough coarse-to-fine
        prev = None
        if (previous is not None and previous.shape[:2] == count.n_unstable.shape
                and count.n_unstable.size <= CONTINUATION_MAX_POINTS):
            prev = previous
        eig, _ = eigenvalues_gain_plane(
            char, plane, numerics, n_unstable=count.n_unstable, previous=prev, count=count
        )
        result.eigenvalues = eig
        result.n_located = np.sum(np.isfinite(eig) & (eig.real > 0), axis=-1).astype(np.int8)
    return result


# --------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class SweepPlan:
    """The grids of a sweep: outer axis ``v_ratio`` and the gain plane."""

    v_ratio: NDArray[np.float64]
    plane: GainPlane

    @property
    def n_slices(self) -> int:
        return int(self.v_ratio.size)

    def chunks(self, jobs: int, todo: list[int]) -> list[list[int]]:
        """Runs of consecutive slice indices (for continuation), about 2 per worker."""
        if not todo:
            return []
        runs: list[list[int]] = [[todo[0]]]
        for i in todo[1:]:
            if i == runs[-1][-1] + 1:
                runs[-1].append(i)
            else:
                runs.append([i])
        target = max(1, -(-len(todo) // max(1, 2 * jobs)))
        out: list[list[int]] = []
        for run in runs:
            out.extend(run[k : k + target] for k in range(0, len(run), target))
        return out


def plan_sweep(config: Config) -> SweepPlan:
    sw = config.sweep
    return SweepPlan(v_ratio=sw.v_ratio.array, plane=GainPlane(sw.Kp.array, sw.Kd.array))


def _run_chunk(
    config: Config, indices: list[int], verdicts_only: bool
) -> list[tuple[int, dict[str, NDArray]]]:
    """Worker: evaluate consecutive slices, continuing eigenvalues in speed."""
    model = build_model(config)
    plan = plan_sweep(config)
    out = []
    previous = None
    for i in indices:
        res = evaluate_slice(
            model, float(plan.v_ratio[i]), plan.plane, config.numerics, verdicts_only, previous
        )
        previous = res.eigenvalues
        out.append((i, res.arrays()))
    return out


# --------------------------------------------------------------------------- parts on disk


def config_digest(config: Config, verdicts_only: bool) -> str:
    text = config.to_toml() + f"\nverdicts_only={verdicts_only}\nformat={PARTS_FORMAT}\n"
    return hashlib.sha256(text.encode()).hexdigest()


class PartsStore:
    """Finished slices of one sweep, one ``.npz`` file each, written atomically."""

    def __init__(self, directory: Path) -> None:
        self.dir = directory

    def path(self, i: int) -> Path:
        return self.dir / f"slice-{i:06d}.npz"

    def start(self, digest: str, config: Config, resume: bool, source: str) -> None:
        manifest = self.dir / "manifest.json"
        if resume:
            if not manifest.is_file():
                raise UserError(f"{self.dir}: no interrupted sweep to resume here")
            info = json.loads(manifest.read_text())
            if info.get("digest") != digest:
                raise UserError(
                    f"{source}: --resume: the interrupted sweep in {self.dir} was started with a "
                    "different config (or --verdicts-only setting); nothing was changed"
                )
            return
        if self.dir.exists():
            shutil.rmtree(self.dir)
        self.dir.mkdir()
        tmp = manifest.with_suffix(".tmp")
        tmp.write_text(json.dumps({"digest": digest, "hlstab_version": __version__}))
        os.replace(tmp, manifest)

    def done(self) -> set[int]:
        found = set()
        for p in self.dir.glob("slice-*.npz"):
            with contextlib.suppress(ValueError):
                found.add(int(p.stem.split("-")[1]))
        return found

    def save(self, i: int, arrays: dict[str, NDArray]) -> None:
        tmp = self.dir / f".slice-{i:06d}.tmp.npz"
        np.savez(tmp, **arrays)
        os.replace(tmp, self.path(i))

    def load(self, i: int) -> SliceResult:
        with np.load(self.path(i)) as data:
            return SliceResult.from_arrays({k: data[k] for k in data.files})


# --------------------------------------------------------------------------- HDF5


def _write_file(path: Path, config: Config, plan: SweepPlan, store: PartsStore,
                verdicts_only: bool, model: Model) -> None:
    nv, nkd, nkp = plan.v_ratio.size, plan.plane.kd.size, plan.plane.kp.size
    first = store.load(0)
    n_modes = 0
    if not verdicts_only:
        n_modes = max(store.load(i).eigenvalues.shape[-1] for i in range(nv))  # type: ignore[union-attr]
    with h5py.File(path, "w") as f:
        write_provenance(f, config, "sweep")
        f.attrs["c_cr"] = model.critical_speed
        f.attrs["R"] = model.suspension.R
        f.attrs["Kp_min"] = first.kp_min
        f.attrs["verdicts_only"] = bool(verdicts_only)
        f.attrs["v_ratio_count"] = nv
        f.attrs["guideway_model"] = type(model.guideway).__name__.lower()
        st = f.create_group("stability")
        grid = f.create_group("grid")
        scales = {}
        for name, values, units, desc in (
            ("v_ratio", plan.v_ratio, "1", "vehicle speed v / c_cr"),
            ("kd", plan.plane.kd, "V*s/m", "derivative gain Kd"),
            ("kp", plan.plane.kp, "V/m", "proportional gain Kp"),
        ):
            ds = write_dataset(st, name, values, units, (name,), desc)
            ds.make_scale(name)
            grid[name] = ds  # hard link: /grid/<name> is the same dataset
            scales[name] = ds
        dims3 = ("v_ratio", "kd", "kp")
        n_ds = write_dataset(
            st, "n_unstable", np.zeros((nv, nkd, nkp), np.int8), "1", dims3,
            "number of eigenvalues with Re s > 0 (argument principle); -1 = marginal",
            chunks=(1, nkd, nkp),
        )
        n_ds.attrs["marginal_value"] = -1
        bp_scale = write_dataset(st, "branch", np.arange(6), "1", ("branch",), "branch point index")
        bp_scale.make_scale("branch")
        bp_ds = write_dataset(
            st, "branch_points", np.full((nv, 6), np.nan + 0j), "1/s", ("v_ratio", "branch"),
            "s where the dispersion quartic has a double root (not eigenvalues)",
        )
        datasets = [(n_ds, dims3), (bp_ds, ("v_ratio", "branch"))]
        if not verdicts_only:
            mode = write_dataset(st, "mode", np.arange(n_modes), "1", ("mode",), "eigenvalue slot")
            mode.make_scale("mode")
            scales["mode"] = mode
            scales["branch"] = bp_scale
            eig_ds = write_dataset(
                st, "eigenvalues", np.full((nv, nkd, nkp, n_modes), np.nan + 0j), "1/s",
                dims3 + ("mode",),
                "zeros of chi on the physical sheet: vehicle modes sorted by Im s, then further "
                "zeros; NaN-padded", chunks=(1, nkd, nkp, n_modes),
            )
            sa_ds = write_dataset(
                st, "spectral_abscissa", np.full((nv, nkd, nkp), np.nan), "1/s", dims3,
                "largest real part of the located eigenvalues", chunks=(1, nkd, nkp),
            )
            loc_ds = write_dataset(
                st, "n_located_unstable", np.zeros((nv, nkd, nkp), np.int8), "1", dims3,
                "located eigenvalues with Re s > 0 (equals n_unstable where not marginal)",
            )
            datasets += [(eig_ds, dims3 + ("mode",)), (sa_ds, dims3), (loc_ds, dims3)]
        scales["branch"] = bp_scale
        for ds, dims in datasets:
            for k, name in enumerate(dims):
                ds.dims[k].attach_scale(scales[name])
        bgroup = f.create_group("boundaries")
        bgroup.attrs["description"] = (
            "D-decomposition curves chi(i omega) = 0 per speed index; NaN rows separate pieces; "
            "the line Kp = kp_min (omega = 0) is not included"
        )
        for i in range(nv):
            res = store.load(i)
            n_ds[i] = res.n_unstable
            bp_ds[i] = res.branch_points
            g = bgroup.create_group(str(i))
            g.attrs["v_ratio"] = float(plan.v_ratio[i])
            g.attrs["kp_min"] = res.kp_min
            for col, (name, units) in enumerate((("kp", "V/m"), ("kd", "V*s/m"), ("omega", "rad/s"))):
                write_dataset(g, name, res.boundary[:, col], units, ("sample",))
            if not verdicts_only and res.eigenvalues is not None:
                e = np.full((nkd, nkp, n_modes), np.nan + 0j)
                e[..., : res.eigenvalues.shape[-1]] = res.eigenvalues
                eig_ds[i] = e
                with np.errstate(invalid="ignore"):
                    re = np.where(np.isfinite(e), e.real, -np.inf).max(axis=-1)
                sa_ds[i] = np.where(np.isfinite(re), re, np.nan)
                loc_ds[i] = res.n_located


# --------------------------------------------------------------------------- driver


def parts_dir(path: Path) -> Path:
    return path.with_name(path.name + ".parts")


def run_sweep(
    config: Config,
    path: Path | str,
    jobs: int = 1,
    verdicts_only: bool = False,
    resume: bool = False,
    quiet: bool = True,
    source: str = "<config>",
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Run the sweep of ``config`` and write the HDF5 file ``path``.

    ``jobs`` parallel workers (joblib; ``-1`` = all cores).  Raises
    :class:`UserError` for unusable input; on ``KeyboardInterrupt`` the
    finished slices stay in ``PATH.parts`` for ``resume=True``.
    """
    path = check_output_path(Path(path))
    if config.guideway.c_d == 0:
        raise UserError(
            f"{source}: [guideway] c_d: the stability engine needs c_d > 0 (with c_d = 0 the "
            "beam's continuous spectrum lies on the imaginary axis: every point is marginal)"
        )
    model = build_model(config)
    plan = plan_sweep(config)
    store = PartsStore(parts_dir(path))
    store.start(config_digest(config, verdicts_only), config, resume, source)
    todo = sorted(set(range(plan.n_slices)) - store.done())
    jobs = (os.cpu_count() or 1) if jobs == -1 else max(1, jobs)
    bar = _progress_bar(plan.n_slices, plan.n_slices - len(todo), quiet)
    try:
        for i, arrays in _execute(config, plan.chunks(jobs, todo), jobs, verdicts_only):
            store.save(i, arrays)
            bar.update(1)
            if progress is not None:
                progress(plan.n_slices - len(todo), plan.n_slices)
    finally:
        bar.close()
    with atomic_output(path) as tmp:
        _write_file(tmp, config, plan, store, verdicts_only, model)
    shutil.rmtree(store.dir, ignore_errors=True)
    return path


def _execute(
    config: Config, chunks: list[list[int]], jobs: int, verdicts_only: bool
) -> Iterator[tuple[int, dict[str, NDArray]]]:
    if not chunks:
        return
    if jobs == 1 or len(chunks) == 1:
        for chunk in chunks:
            yield from _run_chunk(config, chunk, verdicts_only)
        return
    from joblib import Parallel, delayed

    parallel = Parallel(n_jobs=jobs, return_as="generator_unordered")
    for result in parallel(delayed(_run_chunk)(config, c, verdicts_only) for c in chunks):
        yield from result


class _NoBar:
    def update(self, n: int) -> None:  # noqa: D401 - trivial
        pass

    def close(self) -> None:
        pass


def _progress_bar(total: int, initial: int, quiet: bool) -> object:
    if quiet or not sys.stderr.isatty():
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="speed", desc="sweep", file=sys.stderr)
