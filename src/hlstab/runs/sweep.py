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
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from numpy.typing import NDArray

from .. import __version__
from ..config.schema import Config
from ..errors import UserError
from ..linear.counting import GainPlane
from ..linear.plane import SliceResult, evaluate_slice
from ..model.bridge import GAIN_AXES, Model, build_model
from ..results.hopf import boundary_arrays
from ..results.io import atomic_output, check_output_path, write_dataset, write_provenance

__all__ = ["SweepPlan", "plan_sweep", "run_sweep"]

PARTS_FORMAT = 1


# --------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class Axis:
    """One axis of a sweep file: its name (HDF5 dimension), SI values, unit and description."""

    name: str
    values: NDArray  # float64, or object (strings) for a categorical axis
    units: str
    description: str


@dataclass(frozen=True)
class SweepPlan:
    """The grids of a sweep: outer axes (``v_ratio`` first, then swept parameters) and the
    gain plane of the configured interface (``Kp``/``Kd``, or ``k_c``/``c_c``)."""

    outer: tuple[Axis, ...]
    gain_p: Axis  # first gain (columns): kp or k_c
    gain_d: Axis  # second gain (rows): kd or c_c
    plane: GainPlane  # the values the engine evaluates

    @property
    def outer_shape(self) -> tuple[int, ...]:
        return tuple(ax.values.size for ax in self.outer)

    @property
    def n_slices(self) -> int:
        return int(np.prod(self.outer_shape))

    def point(self, i: int) -> tuple[float, dict[str, float]]:
        """``(v_ratio, {parameter: value})`` of slice ``i`` (C order over the outer axes)."""
        idx = np.unravel_index(i, self.outer_shape)
        values = {ax.name: ax.values[k] if ax.values.dtype == object else float(ax.values[k])
                  for ax, k in zip(self.outer, idx, strict=True)}
        return float(values.pop("v_ratio")), values

    def order(self) -> list[int]:
        """Slice indices with ``v_ratio`` varying fastest (for continuation in speed)."""
        grid = np.arange(self.n_slices).reshape(self.outer_shape)
        return [int(i) for i in np.moveaxis(grid, 0, -1).ravel()]

    def chunks(self, jobs: int, todo: list[int]) -> list[list[int]]:
        """``todo`` (in :meth:`order`) cut into pieces, about two per worker."""
        if not todo:
            return []
        target = max(1, -(-len(todo) // max(1, 2 * jobs)))
        return [todo[k : k + target] for k in range(0, len(todo), target)]


def plan_sweep(config: Config) -> SweepPlan:
    """The axes of ``config``'s sweep."""
    sw = config.sweep
    outer = [Axis("v_ratio", sw.v_ratio.array, "1", "vehicle speed v / c_cr")]
    if sw.guideway_model is not None:
        outer.append(Axis("guideway_model", np.array(sw.guideway_model, dtype=object), "1",
                          "guideway model (beam: MODEL.md; rigid: G0hat = 0; lumped: 1 DOF)"))
    for name, grid in sw.parameter_axes():
        unit = type(sw).model_fields[name].json_schema_extra["unit"]  # type: ignore[index]
        outer.append(Axis(name, grid.array, unit, f"swept parameter {name}"))
    kind = config.suspension.kind
    (p_name, p_unit), (d_name, d_unit) = GAIN_AXES[kind]
    if kind == "ems":
        gp, gd = sw.Kp.array, sw.Kd.array
        plane = GainPlane(gp, gd)
        desc = ("proportional gain Kp", "derivative gain Kd")
    elif kind == "spring":
        gp, gd = sw.k_c.array, sw.c_c.array
        plane = GainPlane(gp, gd)
        desc = ("contact stiffness k_c", "contact damping c_c")
    else:  # rigid contact: one point, k_c = infinity (the engine evaluates chi = den_G H)
        gp, gd = np.array([np.inf]), np.array([0.0])
        plane = GainPlane(np.array([1.0]), np.array([0.0]))
        desc = ("contact stiffness k_c (rigid contact)", "contact damping c_c")
    return SweepPlan(
        outer=tuple(outer),
        gain_p=Axis(p_name, gp, p_unit, desc[0]),
        gain_d=Axis(d_name, gd, d_unit, desc[1]),
        plane=plane,
    )


def _run_chunk(
    config: Config, indices: list[int], verdicts_only: bool
) -> list[tuple[int, dict[str, NDArray]]]:
    """Worker: evaluate slices in order, continuing eigenvalues in speed."""
    plan = plan_sweep(config)
    models: dict[tuple[tuple[str, float | str], ...], Model] = {}
    out = []
    previous = None
    last_params = None
    for i in indices:
        v_ratio, params = plan.point(i)
        key = tuple(sorted(params.items()))
        if key not in models:
            models[key] = build_model(config.with_parameters(params) if params else config)
        if key != last_params:
            previous = None
        res = evaluate_slice(
            models[key], v_ratio, plan.plane, config.numerics.to_numerics(), verdicts_only, previous
        )
        previous, last_params = res.eigenvalues, key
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
    outer_shape = plan.outer_shape
    outer_dims = tuple(ax.name for ax in plan.outer)
    nkd, nkp = plan.gain_d.values.size, plan.gain_p.values.size
    dims3 = outer_dims + (plan.gain_d.name, plan.gain_p.name)
    shape3 = outer_shape + (nkd, nkp)
    one = (1,) * len(outer_shape)
    first = store.load(0)
    n_modes = 0
    if not verdicts_only:
        n_modes = max(1, *(store.load(i).eigenvalues.shape[-1] for i in range(plan.n_slices)))  # type: ignore[union-attr]
    with h5py.File(path, "w") as f:
        write_provenance(f, config, "sweep")
        f.attrs["c_cr"] = model.critical_speed
        f.attrs["R"] = model.suspension.R
        f.attrs["Kp_min"] = first.kp_min
        f.attrs["verdicts_only"] = bool(verdicts_only)
        f.attrs["v_ratio_count"] = plan.outer[0].values.size
        # the model of every slice: the swept list when guideway_model is an axis
        models = config.sweep.guideway_model or (config.guideway.model,)
        f.attrs["guideway_model"] = ",".join(models)
        f.attrs["interface"] = config.suspension.kind
        f.attrs["axes"] = ",".join(dims3)
        st = f.create_group("stability")
        grid = f.create_group("grid")
        scales = {}
        for ax in (*plan.outer, plan.gain_d, plan.gain_p):
            values = ax.values
            if values.dtype == object:
                values = np.array(values.tolist(), dtype=h5py.string_dtype())
            ds = write_dataset(st, ax.name, values, ax.units, (ax.name,), ax.description)
            ds.make_scale(ax.name)
            grid[ax.name] = ds  # hard link: /grid/<name> is the same dataset
            scales[ax.name] = ds
        bp_scale = write_dataset(st, "branch", np.arange(6), "1", ("branch",), "branch point index")
        bp_scale.make_scale("branch")
        scales["branch"] = bp_scale
        n_ds = write_dataset(
            st, "n_unstable", np.zeros(shape3, np.int8), "1", dims3,
            "number of eigenvalues with Re s > 0 (argument principle); -1 = marginal",
            chunks=one + (nkd, nkp),
        )
        n_ds.attrs["marginal_value"] = -1
        bp_ds = write_dataset(
            st, "branch_points", np.full(outer_shape + (6,), np.nan + 0j), "1/s",
            outer_dims + ("branch",),
            "s where the dispersion quartic has a double root (not eigenvalues; NaN: none)",
        )
        kpm_ds = write_dataset(
            st, "kp_min", np.zeros(outer_shape), plan.gain_p.units, outer_dims,
            "the omega = 0 boundary: Kp_min = R I_ss / gap (0 for a contact spring)",
        )
        datasets = [(n_ds, dims3), (bp_ds, outer_dims + ("branch",)), (kpm_ds, outer_dims)]
        if not verdicts_only:
            mode = write_dataset(st, "mode", np.arange(n_modes), "1", ("mode",), "eigenvalue slot")
            mode.make_scale("mode")
            scales["mode"] = mode
            eig_ds = write_dataset(
                st, "eigenvalues", np.full(shape3 + (n_modes,), np.nan + 0j), "1/s",
                dims3 + ("mode",),
                "zeros of chi on the physical sheet: vehicle modes sorted by Im s, then further "
                "zeros; NaN-padded", chunks=one + (nkd, nkp, n_modes),
            )
            sa_ds = write_dataset(
                st, "spectral_abscissa", np.full(shape3, np.nan), "1/s", dims3,
                "largest real part of the located eigenvalues", chunks=one + (nkd, nkp),
            )
            loc_ds = write_dataset(
                st, "n_located_unstable", np.zeros(shape3, np.int8), "1", dims3,
                "located eigenvalues with Re s > 0 (equals n_unstable where not marginal)",
            )
            datasets += [(eig_ds, dims3 + ("mode",)), (sa_ds, dims3), (loc_ds, dims3)]
        for ds, dims in datasets:
            for k, name in enumerate(dims):
                ds.dims[k].attach_scale(scales[name])
        bgroup = f.create_group("boundaries")
        bgroup.attrs["description"] = (
            "D-decomposition curves chi(i omega) = 0 per slice (flat index over the outer axes, "
            "C order); NaN rows separate pieces; the line at kp_min (omega = 0) is not included"
        )
        for i in range(plan.n_slices):
            res = store.load(i)
            idx = np.unravel_index(i, outer_shape)
            n_ds[idx] = res.n_unstable
            bp_ds[idx] = res.branch_points
            kpm_ds[idx] = res.kp_min
            g = bgroup.create_group(str(i))
            for ax, k in zip(plan.outer, idx, strict=True):
                g.attrs[ax.name] = ax.values[k] if ax.values.dtype == object else float(ax.values[k])
            g.attrs["kp_min"] = res.kp_min
            names = (("kp", plan.gain_p.units), ("kd", plan.gain_d.units), ("omega", "rad/s"))
            for col, (name, units) in enumerate(names):
                write_dataset(g, name, res.boundary[:, col], units, ("sample",))
            if res.boundary_ell is not None:  # Hopf criticality (results/hopf.py)
                for name, arr in boundary_arrays(res.boundary_ell, res.boundary_criticality,
                                                 res.bautin).items():
                    write_dataset(g, name, *arr)
            if not verdicts_only and res.eigenvalues is not None:
                e = np.full((nkd, nkp, n_modes), np.nan + 0j)
                e[..., : res.eigenvalues.shape[-1]] = res.eigenvalues
                eig_ds[idx] = e
                with np.errstate(invalid="ignore"):
                    re = np.where(np.isfinite(e), e.real, -np.inf).max(axis=-1)
                sa_ds[idx] = np.where(np.isfinite(re), re, np.nan)
                loc_ds[idx] = res.n_located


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
    backend: str = "loky",
    scheduler: str | None = None,
) -> Path:
    """Run the sweep of ``config`` and write the HDF5 file ``path``.

    ``jobs`` parallel workers (joblib; ``-1`` = all cores).  With
    ``backend="dask"`` the slices run on the dask.distributed cluster whose
    scheduler is at ``scheduler``, through joblib's dask backend; the file,
    resume and progress behaviour are the same.  Raises :class:`UserError` for
    unusable input; on ``KeyboardInterrupt`` the finished slices stay in
    ``PATH.parts`` for ``resume=True``.
    """
    if backend not in ("loky", "dask"):
        raise UserError(f"--backend: must be 'loky' or 'dask', got {backend!r}")
    with contextlib.ExitStack() as stack:
        if backend == "dask":
            jobs = stack.enter_context(dask_client(scheduler))
        return _run(config, Path(path), jobs, verdicts_only, resume, quiet, source, backend)


def _run(
    config: Config, path: Path, jobs: int, verdicts_only: bool, resume: bool, quiet: bool,
    source: str, backend: str,
) -> Path:
    path = check_output_path(Path(path))
    c_d_grid = config.sweep.c_d.values if config.sweep.c_d is not None else ()
    if config.guideway.model == "beam" and (config.guideway.c_d == 0 or 0.0 in c_d_grid):
        raise UserError(
            f"{source}: [guideway] c_d: the stability engine needs c_d > 0 (with c_d = 0 the "
            "beam's continuous spectrum lies on the imaginary axis: every point is marginal)"
        )
    model = build_model(config)
    plan = plan_sweep(config)
    store = PartsStore(parts_dir(path))
    store.start(config_digest(config, verdicts_only), config, resume, source)
    done = store.done()
    todo = [i for i in plan.order() if i not in done]
    jobs = (os.cpu_count() or 1) if jobs == -1 else max(1, jobs)
    bar = _progress_bar(plan.n_slices, plan.n_slices - len(todo), quiet)
    try:
        for i, arrays in _execute(config, plan.chunks(jobs, todo), jobs, verdicts_only, backend):
            store.save(i, arrays)
            bar.update(1)
    finally:
        bar.close()
    with atomic_output(path) as tmp:
        _write_file(tmp, config, plan, store, verdicts_only, model)
    shutil.rmtree(store.dir, ignore_errors=True)
    return path


def _execute(
    config: Config, chunks: list[list[int]], jobs: int, verdicts_only: bool,
    backend: str = "loky",
) -> Iterator[tuple[int, dict[str, NDArray]]]:
    """Run the chunks: in-process, on local joblib workers, or on a dask cluster (the
    caller has connected a ``distributed.Client``); results stream back as they finish."""
    if not chunks:
        return
    if backend == "loky" and (jobs == 1 or len(chunks) == 1):
        for chunk in chunks:
            yield from _run_chunk(config, chunk, verdicts_only)
        return
    from joblib import Parallel, delayed, parallel_config

    with parallel_config(backend=backend):
        parallel = Parallel(n_jobs=jobs if backend == "loky" else -1, return_as="generator_unordered")
        for result in parallel(delayed(_run_chunk)(config, c, verdicts_only) for c in chunks):
            yield from result


@contextlib.contextmanager
def dask_client(scheduler: str | None) -> Iterator[int]:
    """Connect to the dask scheduler at ``scheduler``; yields the number of worker threads."""
    if not scheduler:
        raise UserError("--backend dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")
    try:
        from distributed import Client
    except ImportError:
        raise UserError("--backend dask needs dask.distributed: pip install 'hlstab[dask]'") from None
    try:
        client = Client(scheduler, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise UserError(f"--scheduler {scheduler}: cannot connect to a dask scheduler ({exc})") from None
    try:
        workers = client.scheduler_info().get("workers", {})
        yield max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))
    finally:
        client.close()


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
