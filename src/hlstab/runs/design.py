"""Gain design (`hlstab design`): the PD gains that keep a margin over a speed range
(docs/model.md section 13, "the design question").

Over the speeds of ``[sweep] v_ratio`` and its gain grid ``[sweep] Kp x Kd``, a pair
qualifies when at every speed

1. it is linearly stable with the spectral abscissa below ``-decay_margin`` (1/s): the
   linear test (`hlstab.runs.basin.linear_slice`, every speed first, no integration);
2. its smaller critical offset (closing, opening) is above the required ``disturbance``
   (every offset up to it returns, the disturbance itself included): the nonlinear test,
   computed only for the pairs that pass the linear test at every speed (bounded cost),
   speed by speed; a pair that fails at one speed is
   not integrated at the next ones, and a pair is not bisected below the disturbance
   (`hlstab.runs.basin.BasinPlan.screen`: its value there is an upper bound).

The recommended pair has the largest worst-case (over the speeds) critical offset; values
within the bisection's tolerance tie, and ties go to the larger worst-case decay rate.
The run settings and the search (``tolerance``, ``max_offset``, ``scan_steps``) are
``[basin]``'s.

**Files, parts and resume.**  With an output ``OUT`` (``OUT.h5``: the result file,
`hlstab.results.design.DesignResult`; ``.png``/``.pdf``/``.svg``: the chart only) the
design holds ``OUT``'s lock for its whole length (a second run is refused at once), refuses
an output that is one of its inputs, and keeps its work in the parts store ``OUT.parts/``
(`hlstab.runs.store.PartsStore`, ``kind = "design"``, the digest of the resolved config,
the disturbance and the margin): the linear arrays of every speed (parts ``LINEAR_PART +
s``) and the critical offsets of every finished speed (part ``s``), each with its checksum,
saved as soon as it is computed; the speed being computed is an ordinary `run_basin` into
``OUT.parts/speed-NNN.h5``, with its own parts in ``OUT.parts/speed-NNN.h5.parts/``.  With
``resume=True`` an interrupted design continues from its finished speeds and from the
interrupted speed's finished parts, bit-identically (every input of a speed -- its linear
arrays, the mask of pairs still qualifying -- comes from the stored parts); a store of a
design with other settings is refused in one line, before any work.  Without ``resume`` an
interrupted design's parts are discarded with a one-line note.  The output is written
atomically (`hlstab.results.files.write_safely`) and the store removed after success.

Why the design is not itself one `hlstab.runs.engine.PartsRun`: its speeds form one
chain whose every link (the pairs still qualifying) depends on the one before, and each
link fans out over the backend as a basin run of its own (`run_with_parts`, with its
watchdog, progress and parts); so the design drives the engine speed by speed and uses the
engine's pieces -- the lock, the parts store with its manifest, digest and checksums, the
atomic writer -- for its own level.
"""

from __future__ import annotations

import hashlib
import math
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypedDict, Unpack

import numpy as np
from numpy.typing import NDArray

from ..config.schema import Config
from ..errors import UserError
from ..results.design import DesignResult
from .basin import linear_slice, plan_basin, run_basin
from .engine import default_notify
from .store import DamagedPart, PartsStore, parts_dir

__all__ = ["CHART_SUFFIXES", "LINEAR_PART", "RESULT_SUFFIXES", "DesignOptions",
           "design_digest", "run_design", "speed_config"]

Float = NDArray[np.float64]
Arrays = dict[str, NDArray]
#: simulations (one point, one direction, one offset, the whole run) above which a design
#: is refused before it starts
MAX_RUNS = 2_000_000
#: the part index of speed ``s``'s linear arrays is ``LINEAR_PART + s`` (speed ``s``'s
#: critical offsets: part ``s``)
LINEAR_PART = 1_000_000
#: the layout of the design's parts (a change makes older stores unresumable)
PARTS_FORMAT = 1
RESULT_SUFFIXES = (".h5", ".hdf5")
CHART_SUFFIXES = (".png", ".pdf", ".svg")


class DesignOptions(TypedDict, total=False):
    """Keyword options of `run_design`: ``jobs``, ``quiet``, ``source`` (the config's name
    in messages), ``resume`` (continue the interrupted design of the same output),
    ``notify`` (one-line notes), ``inputs`` (``{"the config file": path}``: files the
    outputs must not be), ``overrides`` (recorded in the provenance) and ``chart`` (a
    chart file written besides the output)."""

    jobs: int
    quiet: bool
    source: str
    resume: bool
    notify: Callable[[str], None]
    inputs: Mapping[str, Path | str | None]
    overrides: Mapping[str, Any]
    chart: Path | str | None


def design_digest(config: Config, disturbance: float, decay_margin: float) -> str:
    """The identity of a design (a resume must match it): the resolved config (its
    [sweep] speeds and gains, [basin] run settings and physics), the disturbance and the
    margin."""
    text = (config.to_toml() + f"\nkind=design\nformat={PARTS_FORMAT}\n"
            f"disturbance={float(disturbance)!r}\ndecay_margin={float(decay_margin)!r}\n")
    return hashlib.sha256(text.encode()).hexdigest()


def speed_config(config: Config, v: float) -> Config:
    """``config`` with a one-speed ``[basin]`` over the ``[sweep]`` gain grid."""
    from ..config.basin import BasinConfig

    table = {**config.basin.table(), "v_ratio": [float(v)], "Kp": config.sweep.Kp.table(),
             "Kd": config.sweep.Kd.table()}
    return config.model_copy(update={"basin": BasinConfig.model_validate(table)})


def _linear_failure(ok: NDArray[np.bool_], v: Float, margin: float) -> dict[str, Any]:
    run = np.logical_and.accumulate(ok.reshape(ok.shape[0], -1), axis=0).any(axis=1)
    s = int(np.argmin(run))
    alone = not ok[s].any()
    what = (f"no gain pair of the grid is linearly stable with a decay rate above {margin:g} 1/s "
            f"at v = {v[s]:g} c_cr" if alone else
            f"no gain pair is linearly stable with a decay rate above {margin:g} 1/s at every "
            f"speed: the last ones fail at v = {v[s]:g} c_cr")
    return {"requirement": "linear", "v_ratio": round(float(v[s]), 12), "message": what}


def run_design(config: Config, disturbance: float, decay_margin: float = 0.5,
               path: Path | str | None = None, **options: Unpack[DesignOptions]) -> DesignResult:
    """The gain design of ``config`` (see the module docstring); ``disturbance`` (m, > 0)
    and ``decay_margin`` (1/s, >= 0).  With ``path`` the result is written there (a result
    file by the suffix ``.h5``/``.hdf5``, a chart by ``.png``/``.pdf``/``.svg``) through the
    parts store ``path.parts/`` (``resume=True`` continues an interrupted design); without,
    the work is done in a temporary directory and the result returned only.  `UserError`
    for unusable input, and for a design that would need more than `MAX_RUNS` simulations
    (before any is run)."""
    from ..results.files import check_not_input, check_output_path, output_lock, remove_stale_temporaries

    source = options.get("source", "<config>")
    plans = _check(config, disturbance, decay_margin, source)
    digest = design_digest(config, disturbance, decay_margin)
    notify = options.get("notify", default_notify)
    if path is None:
        if options.get("resume"):
            raise UserError("resume: needs the output path of the interrupted design")
        with tempfile.TemporaryDirectory() as tmp:
            store = PartsStore(Path(tmp) / "design.h5", "design", digest)
            done = store.open(False, source, notify)
            res = _compute(config, (disturbance, decay_margin), plans, (store, done), options)
        res.attrs = _provenance(config, options)
        return res
    path = check_output_path(Path(path))
    if path.suffix.lower() not in RESULT_SUFFIXES + CHART_SUFFIXES:
        raise UserError(f"{path}: the output must be a result file (.h5) or a chart (.png, .pdf, "
                        ".svg)")
    inputs = {k: None if v is None else Path(v) for k, v in (options.get("inputs") or {}).items()}
    check_not_input(path, inputs)
    given = options.get("chart")
    chart = None if given is None else check_output_path(Path(given))
    if chart is not None:
        if chart.suffix.lower() not in CHART_SUFFIXES:
            raise UserError(f"{chart}: the chart must be .png, .pdf or .svg")
        check_not_input(chart, {**inputs, "the design's output": path})
    with output_lock(path, "design", run=True):
        remove_stale_temporaries(path)
        store = PartsStore(path, "design", digest)
        if options.get("resume"):
            _check_resume(store, source)
        done = store.open(bool(options.get("resume", False)), source, notify)
        res = _compute(config, (disturbance, decay_margin), plans, (store, done), options)
        res.attrs = _provenance(config, options)
        _write(res, path, chart)
        store.remove()
    return res


def _check_resume(store: PartsStore, source: str) -> None:
    """Refuse, in one line and before any work, to resume a design of this output that was
    started with other settings (the store's own checks follow in `PartsStore.open`)."""
    import json

    from .store import MANIFEST, STORE_FORMAT

    try:
        manifest = json.loads((store.dir / MANIFEST).read_text())
    except (OSError, ValueError):
        return
    if (isinstance(manifest, dict) and manifest.get("tool") == "hlstab"
            and manifest.get("kind") == "design" and manifest.get("output") == store.output.name
            and manifest.get("format") == STORE_FORMAT and manifest.get("digest") != store.digest):
        raise UserError(f"{source}: --resume: the interrupted design in {store.dir} was started "
                        "with other settings (the config, --disturbance or --decay-margin); "
                        "nothing was changed (run it with those, or without --resume to start "
                        "again)")


def _check(config: Config, disturbance: float, decay_margin: float, source: str) -> list[Any]:
    """The per-speed basin plans, after refusing unusable input (one line each)."""
    if not (math.isfinite(disturbance) and disturbance > 0):
        raise UserError(f"--disturbance: must be a positive length, got {disturbance:g} m")
    if not (math.isfinite(decay_margin) and decay_margin >= 0):
        raise UserError(f"--decay-margin: must be >= 0 (1/s), got {decay_margin:g}")
    for section in (config.sweep, config.basin):
        axes = [name for name, _ in section.parameter_axes()]
        if axes or getattr(section, "guideway_model", None):
            raise UserError(f"{source}: [{section.section_name}] {(axes or ['guideway_model'])[0]}: "
                            "hlstab design runs over the speeds and gains only; give one value "
                            "in its own section instead of a grid")
    v = config.sweep.v_ratio.array
    plans = [plan_basin(speed_config(config, float(x)), source) for x in v]
    top = min(p.max_offset if p.max_offset is not None else 0.9 * config.magnet.gap for p in plans)
    if disturbance >= top:
        raise UserError(f"--disturbance: {disturbance * 1e3:g} mm is not below [basin] max_offset "
                        f"({top * 1e3:g} mm)")
    return plans


def _provenance(config: Config, options: DesignOptions) -> dict[str, Any]:
    from ..results.io import provenance

    return dict(provenance(config, "design", options.get("overrides")))


def _write(res: DesignResult, path: Path, chart: Path | None) -> None:
    """The outputs of a design: the result file or the chart at ``path``, and ``chart``."""
    from ..results.charts import save_chart
    from ..results.files import hdf5_image, write_safely

    if path.suffix.lower() in RESULT_SUFFIXES:
        write_safely(path, hdf5_image(res.fill))
        res.path = path
    else:
        save_chart(res.plot(), path, None)
    if chart is not None:
        save_chart(res.plot(), chart, res.path)


def _stored(store: PartsStore, done: set[int], i: int) -> Arrays | None:
    """Part ``i`` of the store if it is finished and intact, else ``None``."""
    if i not in done:
        return None
    try:
        return store.load(i)
    except DamagedPart:
        done.discard(i)
        return None


def _compute(config: Config, required: tuple[float, float], plans: list[Any],
             parts: tuple[PartsStore, set[int]], options: DesignOptions) -> DesignResult:
    """The design from the store's finished parts and the speeds still to do."""
    disturbance, decay_margin = required
    store, done = parts
    source = options.get("source", "<config>")
    v = config.sweep.v_ratio.array
    kp, kd = config.sweep.Kp.array, config.sweep.Kd.array
    lins = _linear_step(config, plans, store, done)
    rate = np.stack([-lin["spectral_abscissa"] for lin in lins])
    ok_s = np.stack([(lin["n_unstable"] == 0) for lin in lins]) & (rate > decay_margin)
    linear_ok = ok_s.all(axis=0)
    shape = linear_ok.shape
    nan = np.full((v.size, *shape), np.nan)
    crit = {"closing": nan.copy(), "opening": nan.copy()}
    outcome = {d: np.full((v.size, *shape), -1, np.int8) for d in crit}
    res = DesignResult(v, kp, kd, disturbance, decay_margin, linear_ok, np.zeros(shape, bool),
                       np.where(linear_ok, rate.min(axis=0), np.nan), np.full(shape, np.nan),
                       crit, rate, tolerance=plans[0].tolerance, outcome=outcome,
                       n_unstable=np.stack([lin["n_unstable"] for lin in lins]).astype(np.int8))
    if not linear_ok.any():
        res.failure = _linear_failure(ok_s, v, decay_margin)
        return res
    p0 = plans[0]
    top = min(p.max_offset if p.max_offset is not None else 0.9 * config.magnet.gap for p in plans)
    per_run = 2 * (p0.scan_steps + 1 + math.ceil(math.log2(max(top / p0.tolerance, 2.0))))
    n_runs = int(linear_ok.sum()) * v.size * per_run
    if n_runs > MAX_RUNS:
        raise UserError(f"{source}: [sweep] Kp, Kd: the design would need up to {n_runs:,} runs "
                        f"({int(linear_ok.sum())} pairs pass the linear test x {v.size} speeds); "
                        f"the limit is {MAX_RUNS:,}: coarsen the gain grid or narrow it")
    # 2. the critical offsets, speed by speed, of the pairs still qualifying
    alive = linear_ok.copy()
    for s, x in enumerate(v):
        if not alive.any():
            break
        mask = alive.copy()
        part = _stored(store, done, s)
        if part is not None and not np.array_equal(part["mask"].astype(bool), mask):
            part = None  # (cannot happen with an intact store: the parts before it made it)
        if not options.get("quiet", True):
            options.get("notify", default_notify)(
                f"design: speed {s + 1}/{v.size} (v = {x:g} c_cr): {int(mask.sum())} pairs still "
                f"qualify{' (finished before the interruption)' if part is not None else ''}")
        if part is None:
            part = _speed(config, (s, float(x), disturbance), (mask, lins[s]), store.dir, options)
            store.save(s, part)
            done.add(s)
            _remove_speed_file(store.dir, s)
        for d in crit:
            crit[d][s] = part[f"critical_{d}"]
            outcome[d][s] = part[f"outcome_{d}"]
        smaller = np.fmin(crit["closing"][s], crit["opening"][s])
        # the run from the disturbance itself must return: a value equal to it is the
        # screen's rung, from which the run failed
        alive &= smaller > disturbance
        if not alive.any():
            res.failure = {"requirement": "disturbance", "v_ratio": round(float(x), 12), "message": (
                f"of the {int(linear_ok.sum())} pairs that pass the linear test, none keeps the "
                f"critical offset above {disturbance * 1e3:g} mm at every speed: the last ones "
                f"fail at v = {x:g} c_cr")}
    smaller_all = np.fmin(crit["closing"], crit["opening"])
    res.worst_critical = np.where(linear_ok, np.min(np.where(np.isnan(smaller_all), np.inf,
                                                             smaller_all), axis=0), np.nan)
    res.worst_critical[linear_ok & np.isnan(smaller_all).all(axis=0)] = np.nan
    res.region = alive
    if alive.any():
        res.recommended = _recommend(res)
    return res


def _linear_step(config: Config, plans: list[Any], store: PartsStore, done: set[int]) -> list[Arrays]:
    """The linear arrays of every speed (`linear_slice`), each kept as the part
    ``LINEAR_PART + s`` (a resumed design uses the stored ones)."""
    lins = []
    for s, (x, p) in enumerate(zip(config.sweep.v_ratio.array, plans, strict=True)):
        lin = _stored(store, done, LINEAR_PART + s)
        if lin is None:
            lin = linear_slice(speed_config(config, float(x)), p, 0)
            store.save(LINEAR_PART + s, lin)
            done.add(LINEAR_PART + s)
        lins.append(lin)
    return lins


def speed_file(work: Path, s: int) -> Path:
    """The basin file of speed ``s`` in the work directory ``work`` (while it runs)."""
    return work / f"speed-{s:03d}.h5"


def _remove_speed_file(work: Path, s: int) -> None:
    import shutil

    speed_file(work, s).unlink(missing_ok=True)
    shutil.rmtree(parts_dir(speed_file(work, s)), ignore_errors=True)


def _speed(config: Config, speed: tuple[int, float, float],
           selection: tuple[NDArray[np.bool_], Arrays], work: Path, options: DesignOptions) -> Arrays:
    """The critical offsets at speed ``speed = (index, v_ratio, disturbance)`` of the pairs
    of ``selection = (mask, linear arrays)`` (NaN and -1 elsewhere): a `run_basin` into the
    work directory, resumed from its parts when an earlier run left them; a finished basin
    file left there is used if it holds exactly these pairs."""
    from ..results.basin import BasinResult

    s, x, disturbance = speed
    mask, lin = selection
    out = speed_file(work, s)
    searched = mask & (lin["n_unstable"] == 0)
    b: BasinResult | None = None
    if out.is_file():  # finished, but its part not saved yet when the design stopped
        try:
            b = BasinResult.from_hdf5(out)
        except UserError:
            b = None
        if b is not None and not np.array_equal(b.arrays["outcome_closing"][0] >= 0, searched):
            b = None
        if b is None:
            out.unlink()
    if b is None:
        run_basin(speed_config(config, x), out, jobs=options.get("jobs", 1),
                  quiet=options.get("quiet", True), source=options.get("source", "<config>"),
                  select=_fixed(mask), select_key=np.packbits(mask).tobytes().hex(), linear=[lin],
                  screen=disturbance, resume=parts_dir(out).is_dir(),
                  notify=options.get("notify", default_notify))
        b = BasinResult.from_hdf5(out)
    part: Arrays = {"mask": mask.astype(np.uint8)}
    for d in ("closing", "opening"):
        part[f"critical_{d}"] = np.where(mask, b.arrays[f"critical_{d}"][0], np.nan)
        part[f"outcome_{d}"] = np.where(mask, b.arrays[f"outcome_{d}"][0], -1).astype(np.int8)
    return part


def _fixed(mask: NDArray[np.bool_]) -> Any:
    """A `run_basin` ``select`` that returns ``mask`` for every slice."""
    def select(s: int, lin: dict[str, NDArray]) -> NDArray[np.bool_]:
        return mask

    return select


def _recommend(res: DesignResult) -> tuple[int, int]:
    """The qualifying pair with the largest worst-case critical offset (values within the
    tolerance tie; ``+inf`` ties with ``+inf``), ties to the larger worst-case decay rate."""
    w = np.where(res.region, res.worst_critical, -np.inf)
    best = float(w.max())
    tie = res.region & ((w >= best - res.tolerance) if math.isfinite(best) else np.isposinf(w))
    rate = np.where(tie, res.worst_decay_rate, -np.inf)
    j, i = np.unravel_index(int(np.argmax(rate)), rate.shape)
    return int(j), int(i)
