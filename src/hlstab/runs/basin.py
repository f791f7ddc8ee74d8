"""Critical-disturbance maps (`hlstab basin`): plan, parts, resume, the HDF5 file.

A basin is a set of *slices* (one per point of the outer axes: ``v_ratio`` and any
parameter axis), each a gain plane ``Kd x Kp`` at one plant and one guideway fit.  Before
any integration the driver evaluates, per slice, the linear verdicts on the plane
(`hlstab.linear.plane.evaluate_slice`, with eigenvalues: the spectral abscissa, the
boundaries and their Hopf criticality) and fits the guideway once
(`hlstab.runs.atlas.slice_fit`); both are deterministic, so a resumed run recomputes
them bit for bit.  The linearly stable points of each slice (``n_unstable == 0``, in
C order over ``Kd x Kp``) are then cut into fixed *pieces* of `PIECE_POINTS` (independent
of ``--jobs``), and every piece is one part of the run engine
(`hlstab.runs.engine.run_with_parts`): the bracketing scan and the batched bisection of
`hlstab.nonlinear.basin.critical_offsets` for both directions.  Parts are saved as they
finish (``OUT.parts/``, checksummed, with a config digest); the file is assembled
atomically when all are done.

``select`` (`BasinOptions`) restricts the points further (the gain design computes
critical offsets only where its linear test passes at every speed).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypedDict, Unpack

import numpy as np
from numpy.typing import NDArray

from ..config.schema import Config
from ..errors import UserError
from ..nonlinear.basin import DIRECTIONS, NOT_COMPUTED, critical_offsets, scan_ladder
from .atlas import AtlasPlan, plan_atlas, slice_fit
from .backends import Backend
from .budget import available_memory, format_bytes
from .engine import PartsRun, RunOptions, default_notify, run_with_parts
from .pages import small_pages

__all__ = ["PIECE_POINTS", "BasinOptions", "BasinPlan", "SlicePrep", "basin_digest", "plan_basin",
           "prepare_slices", "run_basin"]

PARTS_FORMAT = 1
#: linearly stable points searched together in one part
PIECE_POINTS = 128
#: bytes per history sample of a point in the batched integrator (gap float64, force float32)
SAMPLE_BYTES = 12


@dataclass(frozen=True)
class BasinPlan:
    """The axes and run settings of a basin (those of the equivalent atlas, ``atlas``)
    and its search: ``tolerance`` (m), ``max_offset`` (m, or ``None``: ``0.9`` of each
    slice's nominal gap) and ``scan_steps``."""

    atlas: AtlasPlan
    tolerance: float
    max_offset: float | None
    scan_steps: int
    #: a required disturbance (m): added to the scan, no bisection below it (gain design)
    screen: float | None = None

    def ladder(self, gap: float) -> NDArray[np.float64]:
        """The scan's rungs for a slice of nominal ``gap`` (with the screen's offset)."""
        top = self.max_offset if self.max_offset is not None else 0.9 * gap
        rungs = scan_ladder(top, self.scan_steps)
        if self.screen is not None and self.screen < top:
            rungs = np.unique(np.concatenate([rungs, [self.screen]]))
        return rungs

    @property
    def outer(self) -> tuple[Any, ...]:
        return self.atlas.outer

    @property
    def outer_shape(self) -> tuple[int, ...]:
        return self.atlas.outer_shape

    @property
    def n_slices(self) -> int:
        return self.atlas.n_slices

    @property
    def plane_shape(self) -> tuple[int, int]:
        return (self.atlas.axis("Kd").values.size, self.atlas.axis("Kp").values.size)

    def gains(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Flat ``(Kp, Kd)`` over the plane ``Kd x Kp`` in C order."""
        kd, kp = np.meshgrid(self.atlas.axis("Kd").values, self.atlas.axis("Kp").values, indexing="ij")
        return kp.ravel(), kd.ravel()


def atlas_config(config: Config) -> Config:
    """``config`` with its ``[atlas]`` section replaced by ``[basin]``'s grids and run
    settings (the atlas machinery then plans, fits and integrates the basin's slices)."""
    from ..config.atlas import AtlasConfig

    return config.model_copy(update={"atlas": AtlasConfig.model_validate(config.basin.atlas_table())})


def plan_basin(config: Config, source: str = "<config>") -> BasinPlan:
    """The axes and settings of ``config``'s basin (bad combinations: `UserError`)."""
    b = config.basin
    try:
        plan = plan_atlas(atlas_config(config), source)
    except UserError as exc:
        raise UserError(str(exc).replace("[atlas]", "[basin]").replace("hlstab atlas",
                                                                        "hlstab basin")) from None
    gaps = b.gap.array if b.gap is not None else np.array([config.magnet.gap])
    if b.max_offset is not None and np.any(b.max_offset >= gaps):
        raise UserError(f"{source}: [basin] max_offset: {b.max_offset:g} m closes the gap "
                        f"(nominal {gaps.min():g} m) before the run starts")
    max_gap = plan.settings.max_gap
    for gap in gaps:
        top = b.max_offset if b.max_offset is not None else 0.9 * gap
        limit = 20.0 * gap if max_gap is None else max_gap
        if gap + top >= limit:
            raise UserError(f"{source}: [basin] max_offset: the opened gap {gap + top:g} m is not "
                            f"below max_gap = {limit:g} m")
        if b.tolerance >= top:
            raise UserError(f"{source}: [basin] tolerance: must be below max_offset "
                            f"({b.tolerance:g} m >= {top:g} m)")
    return BasinPlan(plan, b.tolerance, b.max_offset, b.scan_steps)


# --------------------------------------------------------------------------- the driver's part


@dataclass
class SlicePrep:
    """What the driver computes per slice before integrating: the linear arrays
    (``n_unstable``, ``spectral_abscissa`` on ``Kd x Kp``, ``kp_min``, ``boundary`` and
    its criticality), the fit (``poles``, ``residues`` and its summary ``fit``), the nominal
    gap and the flat indices of the points to search."""

    linear: dict[str, NDArray]
    poles: NDArray[np.complex128]
    residues: NDArray[np.complex128]
    fit: dict[str, float]
    gap: float
    points: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp))


def _slice_model(config: Config, params: dict[str, float]) -> Any:
    from ..model.bridge import build_model

    return build_model(config.with_parameters(params) if params else config)  # type: ignore[arg-type]


def linear_slice(config: Config, plan: BasinPlan, s: int) -> dict[str, NDArray]:
    """The linear verdicts of slice ``s`` on its gain plane, with the spectral abscissa
    (1/s: the largest real part of the located eigenvalues; NaN where none is located)."""
    from ..linear.counting import GainPlane
    from ..linear.plane import evaluate_slice

    v_ratio, params = plan.atlas.point(s)
    res = evaluate_slice(_slice_model(config, params), v_ratio,
                         GainPlane(plan.atlas.axis("Kp").values, plan.atlas.axis("Kd").values),
                         config.numerics.to_numerics(), verdicts_only=False, previous=None)
    out = res.arrays()
    e = out.pop("eigenvalues", None)
    assert e is not None
    with np.errstate(invalid="ignore"):
        re = (np.where(np.isfinite(e), e.real, -np.inf).max(axis=-1) if e.shape[-1]
              else np.full(e.shape[:2], -np.inf))
    out["spectral_abscissa"] = np.where(np.isfinite(re), re, np.nan)
    return out


def prepare_slices(config: Config, plan: BasinPlan,
                   select: Callable[[int, dict[str, NDArray]], NDArray[np.bool_]] | None = None,
                   linear: list[dict[str, NDArray]] | None = None) -> list[SlicePrep]:
    """`SlicePrep` of every slice; the points searched are the linearly stable ones
    (``n_unstable == 0``) where ``select(slice, linear arrays)`` (a ``Kd x Kp`` mask) holds;
    ``linear``: the slices' `linear_slice` arrays when the caller has them."""
    acfg = atlas_config(config)
    preps = []
    for s in range(plan.n_slices):
        lin = linear[s] if linear is not None else linear_slice(config, plan, s)
        mask = lin["n_unstable"] == 0
        if select is not None:
            mask &= np.asarray(select(s, lin), dtype=bool)
        _, params = plan.atlas.point(s)
        gap = float(params.get("gap", config.magnet.gap))
        points = np.flatnonzero(mask.ravel())
        if points.size:
            fit = slice_fit(acfg, plan.atlas, s)
            poles, residues = fit.model.poles, fit.model.residues
            info = {"n_states": float(fit.n_states), "max_rel_error": float(fit.max_rel_error),
                    "omega_max": float(fit.omega_max)}
        else:  # nothing to integrate: no fit
            poles = residues = np.zeros(0, np.complex128)
            info = {"n_states": 0.0, "max_rel_error": math.nan, "omega_max": math.nan}
        preps.append(SlicePrep(lin, poles, residues, info, gap, points))
    return preps


# --------------------------------------------------------------------------- per-part work


@dataclass(frozen=True)
class BasinJob:
    """The picklable context of every part: the config, the plan, the slices' preparations
    and the part table ``(slice, first, stop)`` (positions in the slice's ``points``)."""

    config: Config
    plan: BasinPlan
    preps: tuple[SlicePrep, ...]
    pieces: tuple[tuple[int, int, int], ...]


def piece_table(preps: list[SlicePrep]) -> tuple[tuple[int, int, int], ...]:
    """The parts: every slice's searched points in fixed pieces of `PIECE_POINTS`."""
    return tuple((s, lo, min(p.points.size, lo + PIECE_POINTS))
                 for s, p in enumerate(preps) for lo in range(0, p.points.size, PIECE_POINTS))


def compute_piece(job: BasinJob, index: int, seed: Any) -> tuple[dict[str, NDArray], Any]:
    """Part ``index``: the critical offsets of its points in both directions."""
    from ..nonlinear.plant import Plant
    from ..nonlinear.rational import StateSpaceGuideway

    s, lo, hi = job.pieces[index]
    prep, plan = job.preps[s], job.plan
    v_ratio, params = plan.atlas.point(s)
    plant = Plant.from_model(_slice_model(job.config, params), 0.0, 0.0, v_ratio,
                             plan.atlas.voltage_limit)
    guideway = StateSpaceGuideway.from_poles(prep.poles, prep.residues)
    kp, kd = plan.gains()
    pts = prep.points[lo:hi]
    search = (plan.ladder(prep.gap), plan.tolerance,
              plan.screen if plan.screen is not None else -math.inf)
    out: dict[str, NDArray] = {"points": pts.astype(np.int64)}
    # both directions in the same batches: every point twice, closing then opening
    n = pts.size
    signs = np.repeat(np.array(list(DIRECTIONS.values())), n)
    res = critical_offsets((plant, guideway), (np.tile(kp[pts], 2), np.tile(kd[pts], 2)), signs,
                           search, plan.atlas.settings)
    for k, name in enumerate(DIRECTIONS):
        part = slice(k * n, (k + 1) * n)
        out[f"critical_{name}"], out[f"returns_{name}"] = res.value[part], res.lower[part]
        out[f"outcome_{name}"], out[f"runs_{name}"] = res.outcome[part], res.runs[part]
    return out, None


def basin_digest(config: Config, extra: str = "") -> str:
    text = config.to_toml() + f"\nkind=basin\nformat={PARTS_FORMAT}\npiece={PIECE_POINTS}\n{extra}"
    return hashlib.sha256(text.encode()).hexdigest()


def gather(plan: BasinPlan, preps: list[SlicePrep], pieces: tuple[tuple[int, int, int], ...],
           load: Callable[[int], dict[str, NDArray]]) -> dict[str, NDArray]:
    """The basin arrays over ``(outer, Kd, Kp)`` from the parts: critical offsets (0 where
    linearly unstable, NaN where marginal or not selected), the largest returning offsets
    and the outcome codes (`NOT_COMPUTED` where not searched)."""
    shape = plan.outer_shape + plan.plane_shape
    n = int(np.prod(plan.plane_shape))
    data: dict[str, NDArray] = {}
    for name in DIRECTIONS:
        crit = np.full((plan.n_slices, n), np.nan)
        for s, prep in enumerate(preps):
            crit[s, prep.linear["n_unstable"].ravel() > 0] = 0.0
        data[f"critical_{name}"] = crit
        data[f"returns_{name}"] = np.full((plan.n_slices, n), np.nan)
        data[f"outcome_{name}"] = np.full((plan.n_slices, n), NOT_COMPUTED, np.int8)
        data[f"runs_{name}"] = np.zeros((plan.n_slices, n), np.int64)
    for i, (s, _, _) in enumerate(pieces):
        part = load(i)
        pts = part["points"]
        for key in data:
            data[key][s, pts] = part[key]
    return {k: v.reshape(shape) for k, v in data.items()}


#: core-seconds per point and integrator step (docs/atlas.md: about 2 us on this machine)
STEP_COST = 2e-6
#: upper bound of a run's integration (core-hours) above which it is refused before it starts
MAX_CORE_HOURS = 200.0


def worst_case_core_hours(plan: BasinPlan, gap: float) -> float:
    """An upper bound of the integration: every grid point searched, every run to the end."""
    s = plan.atlas.settings
    steps = s.duration / s.output_step * s.steps_per_output
    ladder = plan.ladder(gap)
    iters = math.ceil(math.log2(max(float(ladder[-1]) / plan.tolerance, 2.0)))
    runs = 2 * (ladder.size + iters)
    points = plan.n_slices * int(np.prod(plan.plane_shape))
    return points * runs * steps * STEP_COST / 3600.0


def check_memory(plan: BasinPlan, workers: int, source: str, gap: float = 0.015) -> None:
    """Refuse a run whose pieces would not fit in memory (histories of `PIECE_POINTS`
    points per worker), or whose worst case exceeds `MAX_CORE_HOURS`."""
    hours = worst_case_core_hours(plan, gap)
    if hours > MAX_CORE_HOURS:
        raise UserError(f"{source}: [basin] the search could need up to {hours:.0f} core-hours "
                        f"of integration (limit {MAX_CORE_HOURS:g}): coarsen the grids, shorten "
                        "duration or loosen tolerance")
    n_out = plan.atlas.settings.duration / plan.atlas.settings.output_step
    per_worker = PIECE_POINTS * (n_out + 1) * SAMPLE_BYTES + 150 * 2**20
    need = per_worker * max(1, workers) + 4 * plan.n_slices * int(np.prod(plan.plane_shape)) * 40
    have = available_memory()
    if have is not None and need > have:
        raise UserError(f"{source}: [basin] the run needs about {format_bytes(need)} of memory "
                        f"with {workers} worker(s), {format_bytes(have)} are available: shorten "
                        "duration, coarsen the grids or use fewer --jobs")


# --------------------------------------------------------------------------- to a file


class BasinOptions(TypedDict, total=False):
    """Keyword options of `run_basin`: ``jobs`` (local workers, ``-1`` all cores),
    ``backend`` (``"loky"``, ``"threads"`` or ``"dask"``; with ``client``), ``resume``,
    ``quiet``, ``source`` (the config's name in messages), ``notify`` (one-line notes),
    ``select`` (further restricts the searched points, see `prepare_slices`; part of the
    run's identity through ``select_key``), ``linear`` (the slices' linear arrays, if
    computed already) and ``screen`` (a required disturbance, m: `BasinPlan.screen`)."""

    jobs: int
    backend: str
    client: Any
    resume: bool
    quiet: bool
    source: str
    notify: Callable[[str], None]
    select: Callable[[int, dict[str, NDArray]], NDArray[np.bool_]]
    select_key: str
    linear: list[dict[str, NDArray]]
    screen: float


def run_basin(config: Config, path: Path | str, **options: Unpack[BasinOptions]) -> Path:
    """Run the basin of ``config`` and write the HDF5 file ``path`` (``kind = "basin"``):
    the linear step and the fits in the driver, the searches as parts on the backend
    (``jobs`` workers), resumable with ``resume=True``.  `UserError` for unusable input."""
    import os

    from ..results.basin import write_basin_file
    from ..results.files import check_output_path

    source = options.get("source", "<config>")
    path = check_output_path(Path(path))
    plan = plan_basin(config, source)
    if "screen" in options:
        plan = replace(plan, screen=float(options["screen"]))
    jobs = options.get("jobs", 1)
    jobs = (os.cpu_count() or 1) if jobs == -1 else max(1, jobs)
    check_memory(plan, jobs, source, config.magnet.gap)
    with small_pages():
        preps = prepare_slices(config, plan, options.get("select"), options.get("linear"))
        pieces = piece_table(preps)
        job = BasinJob(config, plan, tuple(preps), pieces)

        def assemble(tmp: Path, load: Callable[[int], dict[str, NDArray]]) -> None:
            write_basin_file(tmp, config, plan, preps, gather(plan, preps, pieces, load))

        key = f"{options.get('select_key', '')}\nscreen={plan.screen!r}"
        run = PartsRun("basin", basin_digest(config, key),
                       [[i] for i in range(len(pieces))], compute_piece, job, lambda arrays: None,
                       assemble, "part")
        backend = Backend(options.get("backend", "loky"), jobs, options.get("client"))
        return run_with_parts(run, path, RunOptions(
            backend, options.get("resume", False), options.get("quiet", True), source,
            options.get("notify", default_notify)))
