"""Nonlinear outcome maps (`hlstab atlas`): plan, parallel parts, resume, the HDF5 file.

An atlas is a set of *slices* (one per point of the outer axes: ``v_ratio`` and any
parameter axis), each holding the inner grid ``gap_offset x velocity_offset x Kd x Kp``
at one plant and one guideway fit (computed once per slice, in the driver, and shared by
every point: `hlstab.nonlinear.batch.shared_band`).  A slice is cut into fixed
*pieces* of points (independent of ``--jobs``, so a resumed run makes the same parts),
each integrated by `hlstab.nonlinear.batch.simulate_batch`; one more part per slice
holds its linear verdicts (`hlstab.linear.plane.evaluate_slice`).  With
``[atlas] continuation`` a slice is one part: the chain along that axis, up and down.

The atlas is a `hlstab.runs.engine.PartsRun` (`atlas_run`): the one run engine saves
each part at once (``OUT.parts/``, checksummed, with a config digest), so memory is bounded
by a piece and a killed run resumes with ``resume=True``; it refuses work that would not
fit before it starts (`hlstab.runs.budget.check_atlas`), runs the workers under its
watchdog and writes the HDF5 file through `hlstab.results.files.write_safely`.
"""

from __future__ import annotations

import contextlib
import hashlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TypedDict, Unpack

import numpy as np
from numpy.typing import NDArray

from ..config.schema import Config
from ..errors import ConfigError, ParameterError, UserError
from ..nonlinear.batch import (
    FIGURES,
    BatchPoints,
    BatchSettings,
    BatchState,
    GuidewayModes,
    initial_states,
    shared_band,
    simulate_batch,
)
from ..results.sweep import Axis  # one axis type for plans and files
from . import budget
from .backends import Backend, check_jobs, dask_client
from .engine import DriverParts, PartsRun, RunOptions, default_notify, run_with_parts
from .pages import small_pages

__all__ = ["AtlasPlan", "plan_atlas", "run_atlas"]

PARTS_FORMAT = 1
#: points integrated together in one part (bounds a worker's memory: ~12 bytes per sample)
PIECE_POINTS = 256
#: points per part with several magnets (one whole fast-solver run each: about 0.5 s of wall
#: time per simulated second for two magnets, so a part stays minutes, not hours)
ARRAY_PIECE_POINTS = 8
DIRECTIONS = ("up", "down")


@dataclass(frozen=True)
class AtlasPlan:
    """Axes of an atlas: outer (``v_ratio``, parameters), inner (``gap_offset``,
    ``velocity_offset``, ``Kd``, ``Kp``), the continued axis and the run settings."""

    outer: tuple[Axis, ...]
    inner: tuple[Axis, ...]
    continuation: str | None
    settings: BatchSettings
    voltage_limit: float | None
    fit_band: float | None
    fit_tolerance: float
    #: magnets of the vehicle (several: `hlstab.runs.atlas_array`)
    n_magnets: int = 1

    @property
    def outer_shape(self) -> tuple[int, ...]:
        return tuple(ax.values.size for ax in self.outer)

    @property
    def inner_shape(self) -> tuple[int, ...]:
        return tuple(ax.values.size for ax in self.inner)

    @property
    def n_slices(self) -> int:
        return int(np.prod(self.outer_shape))

    @property
    def n_inner(self) -> int:
        return int(np.prod(self.inner_shape))

    @property
    def piece(self) -> int:
        """Points per part (`PIECE_POINTS`; `ARRAY_PIECE_POINTS` with several magnets)."""
        return PIECE_POINTS if self.n_magnets == 1 else ARRAY_PIECE_POINTS

    @property
    def n_pieces(self) -> int:
        return 1 if self.continuation else -(-self.n_inner // self.piece)

    @property
    def parts_per_slice(self) -> int:
        return 1 + self.n_pieces

    def point(self, s: int) -> tuple[float, dict[str, float]]:
        idx = np.unravel_index(s, self.outer_shape)
        values = {ax.name: float(ax.values[k]) for ax, k in zip(self.outer, idx, strict=True)}
        return values.pop("v_ratio"), values

    def inner_grid(self) -> dict[str, NDArray[np.float64]]:
        """Flat arrays (C order over the inner axes) of every inner coordinate."""
        mesh = np.meshgrid(*(ax.values for ax in self.inner), indexing="ij")
        return {ax.name: m.ravel() for ax, m in zip(self.inner, mesh, strict=True)}

    def axis(self, name: str) -> Axis:
        return next(ax for ax in (*self.outer, *self.inner) if ax.name == name)


def plan_atlas(config: Config, source: str = "<config>") -> AtlasPlan:
    """The axes and settings of ``config``'s atlas (bad combinations: `UserError`)."""
    at, sim = config.atlas, config.simulation
    n_magnets = config.vehicle.n_magnets
    if n_magnets > 1 and at.continuation:  # refused before any work (docs/magnets-simulation.md)
        raise ConfigError(f"a continuation is not implemented for {n_magnets} magnets (one "
                          "magnet only); remove it or use one magnet",
                          source=source, section="atlas", field="continuation")
    if n_magnets > 1 and at.steps_per_output != 1:
        raise ConfigError(f"applies to the one-magnet batched integrator; with {n_magnets} magnets "
                          "each point runs the fast solver, whose accuracy [simulation] rtol and "
                          "atol set", source=source, section="atlas", field="steps_per_output")
    if config.suspension.kind != "ems":
        raise UserError(f"{source}: [suspension] kind = {config.suspension.kind!r}: hlstab atlas "
                        "models the PD-controlled electromagnet (kind = 'ems') only")
    outer = [Axis("v_ratio", at.v_ratio.array, "1", "vehicle speed v / c_cr")]
    for name, grid in at.parameter_axes():
        unit = str(type(at).model_fields[name].json_schema_extra["unit"])  # type: ignore[index]
        outer.append(Axis(name, grid.array, unit, f"swept parameter {name}"))
    g0 = at.gap_offset.array if at.gap_offset is not None else np.array([sim.gap_offset])
    v0 = at.velocity_offset.array if at.velocity_offset is not None else np.array([sim.velocity_offset])
    inner = (Axis("gap_offset", g0, "m", "initial gap perturbation (positive: larger gap)"),
             Axis("velocity_offset", v0, "m/s", "initial vehicle velocity (up positive)"),
             Axis("Kd", at.Kd.array, "V*s/m", "derivative gain Kd"),
             Axis("Kp", at.Kp.array, "V/m", "proportional gain Kp"))
    gaps = at.gap.array if at.gap is not None else np.array([config.magnet.gap])
    max_gap = at.max_gap if at.max_gap is not None else sim.max_gap
    for gap in gaps:
        if np.any(gap + g0 <= 0):
            raise UserError(f"{source}: [atlas] gap_offset: {g0.min():g} m closes the gap "
                            f"(nominal {gap:g} m) before the run starts")
        limit = 20.0 * gap if max_gap is None else max_gap
        if np.any(gap + g0 >= limit):
            raise UserError(f"{source}: [atlas] gap_offset: the initial gap {gap + g0.max():g} m "
                            f"is not below max_gap = {limit:g} m")
    settings = BatchSettings(
        duration=at.duration if at.duration is not None else sim.duration,
        output_step=at.output_step if at.output_step is not None else sim.output_step,
        steps_per_output=at.steps_per_output, max_gap=max_gap,
        settle_tolerance=at.settle_tolerance if at.settle_tolerance is not None else sim.settle_tolerance,
        block=at.block, settle_blocks=at.settle_blocks, early_stop=at.early_stop,
        current_offset=sim.current_offset)
    if settings.output_step > settings.duration:
        raise UserError(f"{source}: [atlas] output_step: must not exceed duration "
                        f"({settings.output_step:g} s > {settings.duration:g} s)")
    return AtlasPlan(tuple(outer), inner, at.continuation, settings,
                     at.voltage_limit if at.voltage_limit is not None else sim.voltage_limit,
                     at.fit_band if at.fit_band is not None else sim.fit_band,
                     at.fit_tolerance if at.fit_tolerance is not None else sim.fit_tolerance,
                     n_magnets)


# --------------------------------------------------------------------------- per-part work


def _slice_model(config: Config, params: dict[str, float]) -> Any:
    from ..model.bridge import build_model

    return build_model(config.with_parameters(params) if params else config)  # type: ignore[arg-type]


def _plant(config: Config, plan: AtlasPlan, s: int) -> Any:
    from ..nonlinear.plant import Plant

    v_ratio, params = plan.point(s)
    return Plant.from_model(_slice_model(config, params), 0.0, 0.0, v_ratio, plan.voltage_limit)


def slice_fit(config: Config, plan: AtlasPlan, s: int) -> Any:
    """The guideway fit of slice ``s`` (one per speed and parameter set, shared by its points)."""
    from ..nonlinear.rational import state_space_guideway

    if plan.n_magnets > 1:
        from .atlas_array import array_slice_fit

        return array_slice_fit(config, plan, s)
    v_ratio, params = plan.point(s)
    model = _slice_model(config, params)
    plant = _plant(config, plan, s)
    grid = plan.inner_grid()
    band = plan.fit_band if plan.fit_band is not None else shared_band(
        model.guideway, plant, grid["Kp"], grid["Kd"])
    return state_space_guideway(model.guideway, plant.v, band, plan.fit_tolerance)


def _stability_part(config: Config, plan: AtlasPlan, s: int) -> dict[str, NDArray]:
    from ..linear.counting import GainPlane
    from ..linear.plane import evaluate_slice

    if plan.n_magnets > 1:
        from .atlas_array import array_stability_part

        return array_stability_part(config, plan, s)
    v_ratio, params = plan.point(s)
    res = evaluate_slice(_slice_model(config, params), v_ratio,
                         GainPlane(plan.axis("Kp").values, plan.axis("Kd").values),
                         config.numerics.to_numerics(), verdicts_only=False, previous=None)
    out = res.arrays()
    e = res.eigenvalues
    assert e is not None
    with np.errstate(invalid="ignore"):
        re = np.where(np.isfinite(e), e.real, -np.inf).max(axis=-1) if e.shape[-1] else \
            np.full(e.shape[:2], -np.inf)
    out["spectral_abscissa"] = np.where(np.isfinite(re), re, np.nan)
    out.pop("eigenvalues", None)
    return out


def _result_arrays(res: Any) -> dict[str, NDArray]:
    return {"outcome": res.outcome, **res.figures}


def _points_part(config: Config, plan: AtlasPlan, s: int, k: int, ss: Any) -> dict[str, NDArray]:
    if plan.n_magnets > 1:
        from .atlas_array import array_points_part

        return array_points_part(config, plan, s, k, ss)
    grid = plan.inner_grid()
    sl = slice(k * PIECE_POINTS, min(plan.n_inner, (k + 1) * PIECE_POINTS))
    res = simulate_batch(_plant(config, plan, s), ss,
                         BatchPoints(grid["Kp"][sl], grid["Kd"][sl], grid["gap_offset"][sl],
                                     grid["velocity_offset"][sl]),
                         plan.settings, threads=1)
    return _result_arrays(res)


def _chain_part(config: Config, plan: AtlasPlan, s: int, ss: Any) -> dict[str, NDArray]:
    """Continuation: every inner point along the continued axis, up and down; each run starts
    from the previous run's end state when that was an oscillation (`_carry`)."""
    plant = _plant(config, plan, s)
    names = [ax.name for ax in plan.inner]
    ax = names.index(str(plan.continuation))
    shape = plan.inner_shape
    n = shape[ax]
    # (other combos, n) index table of flat inner indices along the axis
    flat = np.moveaxis(np.arange(plan.n_inner).reshape(shape), ax, -1).reshape(-1, n)
    order = np.concatenate([flat, flat[:, ::-1]])  # up chains, then down chains
    grid = plan.inner_grid()
    modes = GuidewayModes.from_state_space(ss)
    out = {name: np.full((2, plan.n_inner), np.nan) for name, _, _ in FIGURES}
    outcome = np.zeros((2, plan.n_inner), np.int8)
    half = flat.shape[0]
    state: BatchState | None = None
    last_outcome = np.zeros(order.shape[0], np.int8)
    for step in range(n):
        idx = order[:, step]
        gains = np.column_stack([grid["Kp"][idx], grid["Kd"][idx]])
        fresh = initial_states(plant, modes, gains,
                               (grid["gap_offset"][idx], grid["velocity_offset"][idx]),
                               plan.settings.current_offset)
        if state is not None:
            fresh = _carry(state, fresh, last_outcome)
        res = simulate_batch(plant, ss, BatchPoints(gains[:, 0], gains[:, 1]),
                             settings=plan.settings, start=fresh, threads=1)
        last_outcome = res.outcome
        state = res.end
        for d in range(2):
            rows = slice(d * half, (d + 1) * half)
            outcome[d, idx[rows]] = res.outcome[rows]
            for name in out:
                out[name][d, idx[rows]] = res.figures[name][rows]
    return {"outcome": outcome, **out}


def _carry(end: BatchState, fresh: BatchState, outcome: NDArray[np.int8]) -> BatchState:
    """The previous runs' end states where they ended on an oscillation (a limit cycle, or
    one still unsettled): that branch is followed.  After a collision or a loss there is no
    state to continue from, and after a decay the branch is the equilibrium, whose fate is
    that of the perturbation again (starting from the decayed state instead, 1e-3 of the
    offset, would call an unstable equilibrium stable for want of time): start afresh."""
    from ..nonlinear.batch import OUTCOME_CODES

    keep = (outcome == OUTCOME_CODES["limit_cycle"]) | (outcome == OUTCOME_CODES["unsettled"])
    pick = keep[:, None]
    return BatchState(np.where(pick, end.xi, fresh.xi), np.where(keep, end.z, fresh.z),
                      np.where(keep, end.vz, fresh.vz), np.where(keep, end.eta, fresh.eta),
                      np.where(keep, end.on, fresh.on))


def _run_part(config: Config, part: int, ss: Any) -> tuple[int, dict[str, NDArray]]:
    plan = plan_atlas(config)
    s, k = divmod(part, plan.parts_per_slice)
    if k == 0:
        return part, _stability_part(config, plan, s)
    if plan.continuation:
        return part, _chain_part(config, plan, s, ss)
    return part, _points_part(config, plan, s, k - 1, ss)


# --------------------------------------------------------------------------- driver


def atlas_digest(config: Config) -> str:
    text = config.to_toml() + f"\nkind=atlas\nformat={PARTS_FORMAT}\npiece={PIECE_POINTS}\n"
    if config.vehicle.n_magnets > 1:  # one magnet's digest as before (its parts resume)
        text += f"array_piece={ARRAY_PIECE_POINTS}\n"
    return hashlib.sha256(text.encode()).hexdigest()


def compute_part(config: Config, part: int, ss: Any) -> tuple[dict[str, NDArray], None]:
    """The engine's ``compute`` (`hlstab.runs.engine`): part ``part`` of the atlas of
    ``config`` on the slice's guideway ``ss`` (``None`` for a slice's linear part)."""
    return _run_part(config, part, ss)[1], None


class AtlasOptions(TypedDict, total=False):
    """Keyword options of `run_atlas`: ``jobs`` (local workers, ``-1`` all cores;
    default 1), ``resume`` (default ``False``), ``quiet`` (no progress bar; default
    ``True``), ``source`` (the config's name in messages), ``backend`` (``"loky"`` or
    ``"dask"``), ``scheduler`` (the dask scheduler's address), ``notify`` (where one-line
    notes go) and ``inputs`` (files the output must not be: ``{"the config file": path}``)."""

    jobs: int
    resume: bool
    quiet: bool
    source: str
    backend: str
    scheduler: str | None
    notify: Callable[[str], None]
    inputs: Mapping[str, Path | str | None]


ATLAS_BACKENDS = ("loky", "dask")


def atlas_run(config: Config, plan: AtlasPlan, workers: int, source: str = "<config>",
              notify: Callable[[str], None] = default_notify) -> PartsRun:
    """The atlas of ``config`` as a `PartsRun` of the engine: every part its own chain (the
    linear part of a slice, then its pieces, or its continuation chain); each slice's
    guideway fit is a driver part (index ``slices x parts per slice + s``), made once when
    the slice's first piece starts and kept for a resume."""
    from ..results.atlas import write_atlas_file
    from ..results.files import hdf5_image

    total = plan.n_slices * plan.parts_per_slice
    cache: dict[int, Any] = {}

    def chain_seed(part: int, parts: DriverParts) -> Any:
        s, k = divmod(part, plan.parts_per_slice)
        if k == 0:
            return None
        if s not in cache:
            cache.clear()
            cache[s] = stored_fit(config, plan, parts, s)[0]
        return cache[s]

    def assemble(tmp: Path, load: Callable[[int], dict[str, NDArray]]) -> None:
        fits = [fit_summary(config, plan, load, s) for s in range(plan.n_slices)]
        hdf5_image(lambda target: write_atlas_file(target, config, plan, load, fits))(tmp)

    def estimate() -> Any:
        return budget.check_atlas(plan, workers, source, notify)

    return PartsRun("atlas", atlas_digest(config), [[i] for i in range(total)], compute_part,
                    config, lambda arrays: None, assemble, "part", chain_seed=chain_seed,
                    estimate=estimate)


def run_atlas(config: Config, path: Path | str, **options: Unpack[AtlasOptions]) -> Path:
    """Run the atlas of ``config`` and write the HDF5 file ``path`` (``kind = "atlas"``).

    Through the one run engine (`hlstab.runs.engine.run_with_parts`), as
    `hlstab.runs.sweep.run_sweep`: ``jobs`` workers (loky processes, ``-1`` all cores) or
    a dask cluster (``backend="dask"``, ``scheduler``); finished parts in ``PATH.parts``
    for ``resume=True`` after an interruption; `UserError` for unusable input (and work
    that would not fit, before it starts).  ``options``: `AtlasOptions`.
    """
    source = options.get("source", "<config>")
    kind = options.get("backend", "loky")
    if kind not in ATLAS_BACKENDS:
        raise ParameterError("backend", f"must be 'loky' or 'dask', got {kind!r}")
    jobs = check_jobs(options.get("jobs", 1))
    plan = plan_atlas(config, source)
    with contextlib.ExitStack() as stack:
        stack.enter_context(small_pages())
        if kind == "dask":
            client, threads = stack.enter_context(dask_client(options.get("scheduler")))
            backend = Backend("dask", threads, client)
        else:
            if options.get("scheduler"):
                raise ParameterError("scheduler", "applies only with backend 'dask'")
            backend = Backend("loky", jobs)
        notify = options.get("notify", default_notify)
        run = atlas_run(config, plan, 1 if kind == "dask" else jobs, source, notify)
        return run_with_parts(run, Path(path), RunOptions(
            backend, options.get("resume", False), options.get("quiet", True), source, notify,
            options.get("inputs")))


FIT_KEYS = ("n_states", "max_rel_error", "omega_max")


def fit_index(plan: AtlasPlan, s: int) -> int:
    """The index of slice ``s``'s guideway-fit part (after every computed part)."""
    return plan.n_slices * plan.parts_per_slice + s


def stored_fit(config: Config, plan: AtlasPlan, parts: DriverParts,
               s: int) -> tuple[Any, dict[str, float]]:
    """The guideway of slice ``s`` and its fit summary: fitted once (in the driver) and kept
    as a driver part (`fit_index`), so a resumed run integrates on the same fit."""
    from ..nonlinear.rational import StateSpaceGuideway
    from .atlas_array import fit_model, fit_part

    d = parts.get(fit_index(plan, s))
    if d is None:
        fit = slice_fit(config, plan, s)
        if plan.n_magnets > 1:
            d = fit_part(fit)
        else:
            d = {"poles": fit.model.poles, "residues": fit.model.residues,
                 "n_states": np.array(float(fit.n_states)),
                 "max_rel_error": np.array(fit.max_rel_error), "omega_max": np.array(fit.omega_max)}
        parts.put(fit_index(plan, s), d)
    summary = {k: float(d[k]) for k in FIT_KEYS}
    if plan.n_magnets > 1:
        return fit_model(d), summary
    return StateSpaceGuideway.from_poles(d["poles"], d["residues"]), summary


def fit_summary(config: Config, plan: AtlasPlan, load: Callable[[int], dict[str, NDArray]],
                s: int) -> dict[str, float]:
    """The fit summary of slice ``s`` from its driver part (fitted again if it is missing)."""
    try:
        d = load(fit_index(plan, s))
    except UserError:
        fit = slice_fit(config, plan, s)
        return {"n_states": float(fit.n_states), "max_rel_error": fit.max_rel_error,
                "omega_max": fit.omega_max}
    return {k: float(d[k]) for k in FIT_KEYS}


def replace_settings(plan: AtlasPlan, **changes: Any) -> AtlasPlan:
    """A copy of ``plan`` with run settings changed (tests, benchmarks)."""
    return replace(plan, settings=replace(plan.settings, **changes))
