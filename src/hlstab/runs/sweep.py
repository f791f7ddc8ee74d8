"""Stability sweeps (`hlstab sweep`, ``hlstab.stability_map``) and their HDF5 files.

A sweep is a set of *slices*: one gain plane ``(Kd, Kp)`` at each point of the
outer axes (:mod:`.plan`).  Each slice is evaluated by :func:`compute_slice`, a
pure function of the config, the slice index and (along a fixed chain of
speeds) the previous slice's eigenvalues, so a file's bits never depend on the
number of workers, the backend, or where a run was interrupted.

:func:`run_sweep` writes a file through the generic resumable run
(:mod:`.engine`): the output is locked for the whole run, every finished slice is
saved at once as a checksummed part in ``OUT.parts/``, and the HDF5 file is
assembled into a temporary file and renamed only when complete.
:func:`compute_sweep` computes the same slices in memory (no file, no parts).
Both estimate the memory first and refuse what would not fit (:mod:`.budget`).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import NDArray

from ..config.schema import Config
from ..errors import UserError
from ..linear.plane import SliceResult, evaluate_slice
from ..model.bridge import Model, build_model
from ..results.files import atomic_output, check_output_path, output_lock
from ..results.io import write_dataset, write_provenance
from . import budget
from .backends import BACKENDS, dask_client, execute
from .engine import PartsRun, default_notify, run_with_parts, segments_to_do
from .plan import Axis, SweepPlan, plan_sweep
from .store import parts_dir

__all__ = ["Axis", "SweepPlan", "SweepSlices", "compute_slice", "compute_sweep", "parts_dir",
           "plan_sweep", "run_sweep", "write_sweep_file"]

PARTS_FORMAT = 2


# --------------------------------------------------------------------------- one slice


@dataclass(frozen=True)
class SliceJob:
    """The context of :func:`compute_slice` (sent to every worker)."""

    config: Config
    verdicts_only: bool
    key: str  # config_digest: the workers' cache key


_CACHE: dict[str, tuple[SweepPlan, dict[tuple[tuple[str, Any], ...], Model]]] = {}


def compute_slice(job: SliceJob, i: int, previous: NDArray | None) -> tuple[dict[str, NDArray], Any]:
    """The arrays of slice ``i`` and the seed of the next slice of its chain (the
    eigenvalues where they are continued, else ``None``)."""
    if job.key not in _CACHE:
        _CACHE.clear()
        _CACHE[job.key] = (plan_sweep(job.config), {})
    plan, models = _CACHE[job.key]
    v_ratio, params = plan.point(i)
    key = tuple(sorted(params.items()))
    if key not in models:
        models[key] = build_model(job.config.with_parameters(params) if params else job.config)
    res = evaluate_slice(models[key], v_ratio, plan.plane, job.config.numerics.to_numerics(),
                         job.verdicts_only, previous)
    seed = res.eigenvalues if plan.continues(not job.verdicts_only) else None
    return res.arrays(), seed


def _seed_of(continues: bool) -> Callable[[dict[str, NDArray]], Any]:
    return (lambda a: a.get("eigenvalues")) if continues else (lambda a: None)


def config_digest(config: Config, verdicts_only: bool) -> str:
    text = config.to_toml() + f"\nverdicts_only={verdicts_only}\nformat={PARTS_FORMAT}\n"
    return hashlib.sha256(text.encode()).hexdigest()


# --------------------------------------------------------------------------- checks


def _check_inputs(config: Config, source: str, backend: str) -> None:
    if backend not in BACKENDS:
        raise UserError(f"--backend: must be 'loky' or 'dask', got {backend!r}")
    c_d_grid = config.sweep.c_d.values if config.sweep.c_d is not None else ()
    models = config.sweep.guideway_model or (config.guideway.model,)
    if "beam" in models and (config.guideway.c_d == 0 or 0.0 in c_d_grid):
        raise UserError(
            f"{source}: [guideway] c_d: the stability engine needs c_d > 0 (with c_d = 0 the "
            "beam's continuous spectrum lies on the imaginary axis: every point is marginal)"
        )


def check_budget(plan: SweepPlan, verdicts_only: bool, workers: int, source: str,
                 output: Path | None = None) -> budget.Estimate:
    """Refuse (one line, with the estimate and how to split the run) a sweep whose memory
    (or, writing ``output``, disk) would not fit in what the machine has available."""
    eig = not verdicts_only
    est = budget.estimate_sweep(plan.plane_points, plan.n_slices, eig, workers, output is None)
    avail = budget.available_memory()
    nkd, nkp = plan.plane.kd.size, plan.plane.kp.size
    fmt = budget.format_bytes
    if avail is not None and est.memory > avail:
        one = budget.estimate_sweep(plan.plane_points, plan.n_slices, eig, 1, output is None)
        if one.memory > avail or output is None and est.stored > avail // 2:
            if output is None and est.stored > avail // 2:
                raise UserError(
                    f"{source}: [sweep] v_ratio: {plan.n_slices} gain planes of {nkd} x {nkp} "
                    f"points held in memory need about {fmt(est.memory)}, more than the "
                    f"{fmt(avail)} available; write them to a file, or split the speeds (and "
                    "other swept axes) over several runs")
            fit = max(1, int(plan.plane_points * avail / max(one.memory, 1)))
            raise UserError(
                f"{source}: [sweep] Kp, Kd: one gain plane of {nkd} x {nkp} points needs about "
                f"{fmt(one.memory)} of memory, more than the {fmt(avail)} available; split the "
                f"Kp or Kd range over several sweeps of at most about {fit:,} points per plane"
                + ("" if verdicts_only else ", or compute verdicts only"))
        fit_workers = max(1, int((avail - est.main) // max(est.per_worker, 1)))
        raise UserError(
            f"{source}: [sweep] {workers} workers on gain planes of {nkd} x {nkp} points need "
            f"about {fmt(est.memory)} of memory, more than the {fmt(avail)} available; use at "
            f"most {fit_workers} workers")
    free = budget.available_disk(output) if output is not None else None
    if free is not None and 2 * est.stored > free:
        raise UserError(
            f"{output}: the sweep's results need about {fmt(2 * est.stored)} of disk (parts and "
            f"file), more than the {fmt(free)} free there; split the speeds (and other swept "
            "axes) over several runs")
    return est


# --------------------------------------------------------------------------- in memory


@dataclass
class SweepSlices:
    """A computed sweep in memory: the plan and one :class:`SliceResult` per slice."""

    config: Config
    plan: SweepPlan
    slices: list[SliceResult]
    verdicts_only: bool
    c_cr: float  # critical speed of the configured model (m/s)
    R: float  # coil resistance (ohm)


def _resolve_jobs(jobs: int) -> int:
    return (os.cpu_count() or 1) if jobs == -1 else max(1, jobs)


def compute_sweep(
    config: Config, jobs: int = 1, verdicts_only: bool = False, source: str = "<config>",
    backend: str = "loky", scheduler: str | None = None,
) -> SweepSlices:
    """Compute every slice of ``config``'s sweep in memory (no file, nothing on disk).

    The arrays are bit-identical to those :func:`run_sweep` writes."""
    _check_inputs(config, source, backend)
    plan = plan_sweep(config)
    jobs = _resolve_jobs(jobs)
    check_budget(plan, verdicts_only, jobs if backend == "loky" else 1, source)
    model = build_model(config)
    job = SliceJob(config, verdicts_only, config_digest(config, verdicts_only))
    segments = segments_to_do(plan.chains(not verdicts_only), set(), lambda i: None)
    found: dict[int, SliceResult] = {}
    with contextlib.ExitStack() as stack:
        client = None
        if backend == "dask":
            client, jobs = stack.enter_context(dask_client(scheduler))
        for i, arrays in execute(compute_slice, job, segments, jobs, backend, client):
            found[i] = SliceResult.from_arrays(arrays)
    return SweepSlices(config, plan, [found[i] for i in range(plan.n_slices)], verdicts_only,
                       model.critical_speed, model.suspension.R)


def write_sweep_file(path: Path | str, data: SweepSlices) -> Path:
    """Write an in-memory sweep to the HDF5 file ``path`` (atomically, under its lock)."""
    path = check_output_path(Path(path))
    with output_lock(path), atomic_output(path) as tmp:
        _write_file(tmp, data.config, data.plan, data.slices.__getitem__, data.verdicts_only,
                    (data.c_cr, data.R))
    return path


# --------------------------------------------------------------------------- to a file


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
    notify: Callable[[str], None] = default_notify,
) -> Path:
    """Run the sweep of ``config`` and write the HDF5 file ``path``.

    ``jobs`` parallel workers (local processes; ``-1`` = all cores).  With
    ``backend="dask"`` the slices run on the dask.distributed cluster whose
    scheduler is at ``scheduler``; the file, resume and progress behaviour are the
    same.  Raises :class:`UserError` for unusable input (and for an output another
    run is writing: :class:`~hlstab.results.files.OutputLocked`); on
    ``KeyboardInterrupt`` or :class:`~hlstab.runs.backends.WorkerLost` the
    finished slices stay in ``PATH.parts`` for ``resume=True``.  ``notify``
    receives one-line notes (damaged parts recomputed on resume).
    """
    _check_inputs(config, source, backend)
    path = check_output_path(Path(path))
    plan = plan_sweep(config)
    jobs = _resolve_jobs(jobs)
    check_budget(plan, verdicts_only, jobs if backend == "loky" else 1, source, path)
    model = build_model(config)
    continues = plan.continues(not verdicts_only)
    digest = config_digest(config, verdicts_only)

    def assemble(tmp: Path, load: Callable[[int], dict[str, NDArray]]) -> None:
        _write_file(tmp, config, plan, lambda i: SliceResult.from_arrays(load(i)), verdicts_only,
                    (model.critical_speed, model.suspension.R))

    run = PartsRun("sweep", digest, plan.chains(not verdicts_only), compute_slice,
                   SliceJob(config, verdicts_only, digest), _seed_of(continues), assemble, "speed")
    with contextlib.ExitStack() as stack:
        client = None
        if backend == "dask":
            client, jobs = stack.enter_context(dask_client(scheduler))
        return run_with_parts(run, path, jobs=jobs, backend=backend, client=client,
                              resume=resume, quiet=quiet, source=source, notify=notify)


# --------------------------------------------------------------------------- HDF5


def _empty(group: h5py.Group, name: str, shape: tuple[int, ...], dtype: Any, fill: Any,
           units: str, dims: tuple[str, ...], description: str, **kw: Any) -> h5py.Dataset:
    """A dataset created empty (filled with ``fill``), so assembling never holds it whole."""
    return write_dataset(group, name, None, units, dims, description, shape=shape, dtype=dtype,
                         fillvalue=fill, **kw)


def _write_axes(st: h5py.Group, grid: h5py.Group, plan: SweepPlan) -> dict[str, h5py.Dataset]:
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
    return scales


def _create_datasets(st: h5py.Group, plan: SweepPlan, n_modes: int | None,
                     scales: dict[str, h5py.Dataset]) -> dict[str, h5py.Dataset]:
    outer_shape = plan.outer_shape
    outer_dims = tuple(ax.name for ax in plan.outer)
    nkd, nkp = plan.gain_d.values.size, plan.gain_p.values.size
    dims3 = outer_dims + (plan.gain_d.name, plan.gain_p.name)
    shape3 = outer_shape + (nkd, nkp)
    one = (1,) * len(outer_shape)
    out = {
        "n_unstable": _empty(st, "n_unstable", shape3, np.int8, 0, "1", dims3,
                             "number of eigenvalues with Re s > 0 (argument principle); "
                             "-1 = marginal", chunks=one + (nkd, nkp)),
        "branch_points": _empty(st, "branch_points", outer_shape + (6,), np.complex128,
                                np.nan + 0j, "1/s", outer_dims + ("branch",),
                                "s where the dispersion quartic has a double root (not "
                                "eigenvalues; NaN: none)"),
        "kp_min": _empty(st, "kp_min", outer_shape, np.float64, 0.0, plan.gain_p.units,
                         outer_dims, "the omega = 0 boundary: Kp_min = R I_ss / gap (0 for a "
                         "contact spring)"),
    }
    out["n_unstable"].attrs["marginal_value"] = -1
    dims = {"n_unstable": dims3, "branch_points": outer_dims + ("branch",), "kp_min": outer_dims}
    if n_modes is not None:
        mode = write_dataset(st, "mode", np.arange(n_modes), "1", ("mode",), "eigenvalue slot")
        mode.make_scale("mode")
        scales["mode"] = mode
        out["eigenvalues"] = _empty(
            st, "eigenvalues", shape3 + (n_modes,), np.complex128, np.nan + 0j, "1/s",
            dims3 + ("mode",), "zeros of chi on the physical sheet: vehicle modes sorted by Im "
            "s, then further zeros; NaN-padded", chunks=one + (nkd, nkp, n_modes))
        out["spectral_abscissa"] = _empty(
            st, "spectral_abscissa", shape3, np.float64, np.nan, "1/s", dims3,
            "largest real part of the located eigenvalues", chunks=one + (nkd, nkp))
        out["n_located_unstable"] = _empty(
            st, "n_located_unstable", shape3, np.int8, 0, "1", dims3,
            "located eigenvalues with Re s > 0 (equals n_unstable where not marginal)")
        dims |= {"eigenvalues": dims3 + ("mode",), "spectral_abscissa": dims3,
                 "n_located_unstable": dims3}
    for name, ds in out.items():
        for k, dim in enumerate(dims[name]):
            ds.dims[k].attach_scale(scales[dim])
    return out


def _write_slice(bgroup: h5py.Group, ds: dict[str, h5py.Dataset], plan: SweepPlan, i: int,
                 res: SliceResult, n_modes: int | None) -> None:
    idx = np.unravel_index(i, plan.outer_shape)
    ds["n_unstable"][idx] = res.n_unstable
    ds["branch_points"][idx] = res.branch_points
    ds["kp_min"][idx] = res.kp_min
    g = bgroup.create_group(str(i))
    for ax, k in zip(plan.outer, idx, strict=True):
        g.attrs[ax.name] = ax.values[k] if ax.values.dtype == object else float(ax.values[k])
    g.attrs["kp_min"] = res.kp_min
    names = (("kp", plan.gain_p.units), ("kd", plan.gain_d.units), ("omega", "rad/s"))
    for col, (name, units) in enumerate(names):
        write_dataset(g, name, res.boundary[:, col], units, ("sample",))
    if n_modes is not None and res.eigenvalues is not None:
        e = np.full(res.n_unstable.shape + (n_modes,), np.nan + 0j)
        e[..., : res.eigenvalues.shape[-1]] = res.eigenvalues
        ds["eigenvalues"][idx] = e
        with np.errstate(invalid="ignore"):
            re = np.where(np.isfinite(e), e.real, -np.inf).max(axis=-1)
        ds["spectral_abscissa"][idx] = np.where(np.isfinite(re), re, np.nan)
        ds["n_located_unstable"][idx] = res.n_located


def _write_file(path: Path, config: Config, plan: SweepPlan, get: Callable[[int], SliceResult],
                verdicts_only: bool, model_attrs: tuple[float, float]) -> None:
    """Write the sweep file (layout unchanged since the first hlstab) from ``get(i)``."""
    first = get(0)
    n_modes = None
    if not verdicts_only:
        n_modes = max(1, *(get(i).eigenvalues.shape[-1] for i in range(plan.n_slices)))  # type: ignore[union-attr]
    with h5py.File(path, "w") as f:
        write_provenance(f, config, "sweep")
        f.attrs["c_cr"], f.attrs["R"] = model_attrs
        f.attrs["Kp_min"] = first.kp_min
        f.attrs["verdicts_only"] = bool(verdicts_only)
        f.attrs["v_ratio_count"] = plan.outer[0].values.size
        # the model of every slice: the swept list when guideway_model is an axis
        models = config.sweep.guideway_model or (config.guideway.model,)
        f.attrs["guideway_model"] = ",".join(models)
        f.attrs["interface"] = config.suspension.kind
        outer_dims = tuple(ax.name for ax in plan.outer)
        f.attrs["axes"] = ",".join(outer_dims + (plan.gain_d.name, plan.gain_p.name))
        st = f.create_group("stability")
        scales = _write_axes(st, f.create_group("grid"), plan)
        datasets = _create_datasets(st, plan, n_modes, scales)
        bgroup = f.create_group("boundaries")
        bgroup.attrs["description"] = (
            "D-decomposition curves chi(i omega) = 0 per slice (flat index over the outer axes, "
            "C order); NaN rows separate pieces; the line at kp_min (omega = 0) is not included"
        )
        for i in range(plan.n_slices):
            _write_slice(bgroup, datasets, plan, i, get(i), n_modes)
