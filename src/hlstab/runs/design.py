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
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypedDict, Unpack

import numpy as np
from numpy.typing import NDArray

from ..config.schema import Config
from ..errors import UserError
from .basin import linear_slice, plan_basin, run_basin

__all__ = ["DesignOptions", "DesignResult", "run_design", "speed_config"]

Float = NDArray[np.float64]
#: simulations (one point, one direction, one offset, the whole run) above which a design
#: is refused before it starts
MAX_RUNS = 2_000_000


@dataclass
class DesignResult:
    """The gain design over ``v_ratio``: per pair (``Kd x Kp``) whether it passes the linear
    test at every speed (``linear_ok``) and all requirements (``region``), its worst-case
    decay rate (1/s) and critical offset (m; NaN where not computed, an upper bound where it
    failed), the recommended pair (SI) or the first requirement that fails (``failure``)."""

    v_ratio: Float
    kp: Float
    kd: Float
    disturbance: float
    decay_margin: float
    linear_ok: NDArray[np.bool_]
    region: NDArray[np.bool_]
    worst_decay_rate: Float
    worst_critical: Float
    critical: dict[str, Float] = field(default_factory=dict)  # (speed, Kd, Kp) per direction
    decay_rate: Float | None = None  # (speed, Kd, Kp)
    recommended: tuple[int, int] | None = None  # (Kd index, Kp index)
    failure: dict[str, Any] | None = None
    tolerance: float = math.nan

    def _pair(self) -> tuple[float, float] | None:
        if self.recommended is None:
            return None
        j, i = self.recommended
        return float(self.kp[i]), float(self.kd[j])

    def to_dict(self) -> dict[str, Any]:
        """The JSON of ``hlstab design --json`` (SI; ``null`` for +inf offsets, with
        ``"beyond_max_offset": true``)."""
        def num(x: float) -> float | None:
            return None if not math.isfinite(x) else float(x)

        out: dict[str, Any] = {
            "disturbance": self.disturbance, "decay_margin": self.decay_margin,
            "v_ratio": [round(float(v), 12) for v in self.v_ratio],
            "n_pairs": int(self.linear_ok.size), "n_linear_pass": int(self.linear_ok.sum()),
            "n_qualifying": int(self.region.sum()), "tolerance": self.tolerance,
            "recommended": None, "failure": self.failure,
        }
        pair = self._pair()
        if pair is not None and self.recommended is not None:
            j, i = self.recommended
            crit = np.fmin(self.critical["closing"][:, j, i], self.critical["opening"][:, j, i])
            s = int(np.argmin(np.where(np.isnan(crit), np.inf, crit)))
            worst = float(self.worst_critical[j, i])
            side = ("closing" if self.critical["closing"][s, j, i] <= self.critical["opening"][s, j, i]
                    else "opening")
            out.update({
                "recommended": {"kp": pair[0], "kd": pair[1]},
                "worst_critical_offset": num(worst), "beyond_max_offset": bool(np.isposinf(worst)),
                "binding_v_ratio": round(float(self.v_ratio[s]), 12), "binding_direction": side,
                "worst_decay_rate": float(self.worst_decay_rate[j, i]),
                "critical_closing": [num(float(x)) for x in self.critical["closing"][:, j, i]],
                "critical_opening": [num(float(x)) for x in self.critical["opening"][:, j, i]],
                "decay_rate": ([float(x) for x in self.decay_rate[:, j, i]]
                               if self.decay_rate is not None else None),
            })
        return out

    def summary(self) -> str:
        """A few lines: the recommended pair and its worst case, or the failing requirement."""
        head = (f"design over {self.v_ratio.size} speeds ({self.v_ratio.min():g}-{self.v_ratio.max():g} "
                f"c_cr), {self.linear_ok.size} gain pairs: {int(self.linear_ok.sum())} pass the "
                f"linear test (decay rate > {self.decay_margin:g} 1/s at every speed), "
                f"{int(self.region.sum())} also keep the critical offset above "
                f"{self.disturbance * 1e3:g} mm")
        if self.failure is not None:
            return f"{head}\nno pair qualifies: {self.failure['message']}"
        d = self.to_dict()
        rec = d["recommended"]
        worst = ("beyond max_offset" if d["beyond_max_offset"]
                 else f"{d['worst_critical_offset'] * 1e3:.2f} mm")
        return (f"{head}\nrecommended Kp = {rec['kp'] / 1e3:.4g} kV/m, Kd = {rec['kd'] / 1e3:.4g} "
                f"kV s/m: worst-case critical offset {worst} ({d['binding_direction']} at "
                f"v = {d['binding_v_ratio']:g} c_cr), worst-case decay rate "
                f"{d['worst_decay_rate']:.3g} 1/s")

    def plot(self, output: str | Path | None = None) -> Any:
        """The region (hatched) over the worst-case critical offset, the recommended pair marked."""
        from ..plot.basin import design_figure

        fig = design_figure((self.kp, self.kd), self.region, self.worst_critical, self._pair(),
                            f"{self.v_ratio.min():g}-{self.v_ratio.max():g} c_cr "
                            f"({self.v_ratio.size} speeds): decay rate > {self.decay_margin:g} 1/s, "
                            f"critical offset > {self.disturbance * 1e3:g} mm (hatched)")
        if output is not None:
            fig.savefig(output)
        return fig


class DesignOptions(TypedDict, total=False):
    """Keyword options of `run_design`: ``jobs``, ``quiet``, ``source`` (the config's name
    in messages), ``keep`` (a directory for the per-speed basin files; default: a
    temporary one)."""

    jobs: int
    quiet: bool
    source: str
    keep: Path | str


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
               **options: Unpack[DesignOptions]) -> DesignResult:
    """The gain design of ``config`` (see the module docstring); ``disturbance`` (m, > 0)
    and ``decay_margin`` (1/s, >= 0).  `UserError` for unusable input, and for a design
    that would need more than `MAX_RUNS` simulations (before any is run)."""
    source = options.get("source", "<config>")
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
    kp, kd = config.sweep.Kp.array, config.sweep.Kd.array
    plans = [plan_basin(speed_config(config, float(x)), source) for x in v]
    top = min(p.max_offset if p.max_offset is not None else 0.9 * config.magnet.gap for p in plans)
    if disturbance >= top:
        raise UserError(f"--disturbance: {disturbance * 1e3:g} mm is not below [basin] max_offset "
                        f"({top * 1e3:g} mm)")
    # 1. the linear test at every speed
    lins = [linear_slice(speed_config(config, float(x)), p, 0) for x, p in zip(v, plans, strict=True)]
    rate = np.stack([-lin["spectral_abscissa"] for lin in lins])
    ok_s = np.stack([(lin["n_unstable"] == 0) for lin in lins]) & (rate > decay_margin)
    linear_ok = ok_s.all(axis=0)
    shape = linear_ok.shape
    nan = np.full((v.size, *shape), np.nan)
    crit = {"closing": nan.copy(), "opening": nan.copy()}
    res = DesignResult(v, kp, kd, disturbance, decay_margin, linear_ok, np.zeros(shape, bool),
                       np.where(linear_ok, rate.min(axis=0), np.nan), np.full(shape, np.nan),
                       crit, rate, tolerance=plans[0].tolerance)
    if not linear_ok.any():
        res.failure = _linear_failure(ok_s, v, decay_margin)
        return res
    p0 = plans[0]
    per_run = 2 * (p0.scan_steps + 1 + math.ceil(math.log2(max(top / p0.tolerance, 2.0))))
    n_runs = int(linear_ok.sum()) * v.size * per_run
    if n_runs > MAX_RUNS:
        raise UserError(f"{source}: [sweep] Kp, Kd: the design would need up to {n_runs:,} runs "
                        f"({int(linear_ok.sum())} pairs pass the linear test x {v.size} speeds); "
                        f"the limit is {MAX_RUNS:,}: coarsen the gain grid or narrow it")
    # 2. the critical offsets, speed by speed, of the pairs still qualifying
    alive = linear_ok.copy()
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(options["keep"]) if "keep" in options else Path(tmp)
        for s, x in enumerate(v):
            if not alive.any():
                break
            from ..results.basin import BasinResult

            mask = alive.copy()
            path = run_basin(speed_config(config, float(x)), where / f"basin-{s:02d}.h5",
                             jobs=options.get("jobs", 1), quiet=options.get("quiet", True),
                             source=source, select=_fixed(mask),
                             select_key=np.packbits(mask).tobytes().hex(), linear=[lins[s]],
                             screen=disturbance)
            b = BasinResult.from_hdf5(path)
            for d in crit:
                crit[d][s] = np.where(mask, b.arrays[f"critical_{d}"][0], np.nan)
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
