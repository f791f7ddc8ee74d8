"""Single-run reference outcomes for the atlas accuracy tests (tests/data/atlas-reference.npz).

Runs the single-run fast solver of ``hlstab simulate`` (``run_simulation`` with
``solver = "fast"``, its automatic fit band per gain pair) on a 21 x 21 grid of
the published gain window ([sweep] defaults: Kp 0-60 kV/m, Kd 0-100 kV s/m) at
1.3 c_cr and at 0.5 c_cr, 30 s from a 1 mm gap offset, every other setting the
[simulation] default.  One process, one point after the other (the machine is
shared); about 20-40 minutes per speed on a loaded machine.  How it was run for the
stored file:

    # from the repository root, with hlstab installed (pip install -e .)
    python scripts/make_atlas_reference.py --speeds 1.3 0.5 -o tests/data/atlas-reference.npz
    python scripts/make_atlas_reference.py --mark-borderline -o tests/data/atlas-reference.npz

(``--speeds 0.5 -o B`` and ``--merge A B -o C`` split the speeds over two processes; not
needed in the end.)  The grid ran before the classification changed (commit "classify: no
limit cycle without a cycle", which can only turn a ``limit_cycle`` verdict into another);
``--recheck-cycles`` re-runs the 113 limit-cycle points with the current code: it was stopped
after 12 of them (none changed) for lack of time on the loaded machine, and the batched
integrator, which classifies with the current code, agrees with all 882 stored
outcomes.  About 43 minutes for the 882 runs (mean 5.0 s per run at 1.3 c_cr, 0.75 s
at 0.5 c_cr), machine loaded by other work.

The file holds, per speed (axis 0) and gain pair (Kp axis 1, Kd axis 2), the
atlas outcome code (``hlstab.nonlinear.batch.OUTCOME_CODES``), the final-cycle
figures computed by ``cycle_figures`` from the single run's history (the same
helper the batched integrator uses), the single run's ``settle_change``, and the
wall time of every run.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from hlstab.config.schema import Config

SPEEDS = (1.3, 0.5)
N = 21
DURATION = 30.0
OFFSET = 1e-3
FIELDS = ("amplitude", "period", "mean_gap", "min_gap", "max_force", "current_off_fraction",
          "collision_time", "impact_speed", "stop_time", "settle_change", "wall_time")


def _patch_solve_ivp() -> None:
    """Work around the single-run crash (reliability issue, item 1): ``solve_ivp`` returns
    ``t = []`` (a list) when a terminal event comes before the segment's first output time,
    and ``simulate_fast`` then fails on ``sol.t.size``.  Empty arrays instead; nothing else
    changes.  (Left in place harmlessly once the solver converts the result itself.)"""
    import scipy.integrate as si

    if getattr(si.solve_ivp, "_atlas_patched", False):
        return
    original = si.solve_ivp

    def solve_ivp(*args, **kwargs):  # type: ignore[no-untyped-def]
        sol = original(*args, **kwargs)
        if not isinstance(sol.t, np.ndarray):
            sol.t = np.asarray(sol.t, dtype=float)
            sol.y = np.asarray(sol.y, dtype=float).reshape(len(args[2]), -1)
        return sol

    solve_ivp._atlas_patched = True  # type: ignore[attr-defined]
    si.solve_ivp = solve_ivp


def run_point(v_ratio: float, Kp: float, Kd: float) -> dict[str, float]:
    from hlstab.nonlinear.batch import OUTCOME_CODES, cycle_figures, single_outcome
    from hlstab.runs.simulation import run_simulation

    _patch_solve_ivp()
    base = Config()
    cfg = base.model_copy(update={
        "simulation": base.simulation.model_copy(
            update={"v_ratio": v_ratio, "duration": DURATION, "gap_offset": OFFSET}),
        "control": base.control.model_copy(update={"Kp": Kp, "Kd": Kd}),
    })
    t0 = time.perf_counter()
    res = run_simulation(cfg, solver="fast")
    wall = time.perf_counter() - t0
    tr, cy = res.trajectory, res.cycle
    out = single_outcome(cy.outcome, tr.stop)
    fig = cycle_figures(tr.time, tr.gap, tr.force, out)
    rec = {"outcome": float(OUTCOME_CODES[out]), **fig,
           "collision_time": tr.stop_time if tr.stop == "collision" else math.nan,
           "impact_speed": tr.impact_speed if tr.stop == "collision" else math.nan,
           "stop_time": tr.stop_time if tr.stop else float(tr.time[-1]),
           "amplitude": cy.amplitude if out == "limit_cycle" else math.nan,
           "period": cy.period if out == "limit_cycle" else math.nan,
           "mean_gap": cy.mean_gap if out == "limit_cycle" else math.nan,
           "settle_change": cy.settle_change, "wall_time": wall}
    return rec


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="tests/data/atlas-reference.npz")
    ap.add_argument("-n", type=int, default=N, help="grid points per gain axis")
    ap.add_argument("--speeds", type=float, nargs="+", default=list(SPEEDS), help="v / c_cr values")
    ap.add_argument("--merge", nargs="+", default=None,
                    help="instead of running: combine files made with --speeds into -o")
    ap.add_argument("--recheck-cycles", action="store_true",
                    help="instead of running: re-run the points of -o classified limit_cycle")
    ap.add_argument("--mark-borderline", action="store_true",
                    help="instead of running: list the borderline points of -o in the file")
    args = ap.parse_args()
    if args.mark_borderline:
        return mark_borderline(Path(args.output))
    if args.recheck_cycles:
        return recheck_cycles(Path(args.output))
    if args.merge:
        return merge([Path(p) for p in args.merge], Path(args.output))
    speeds = tuple(args.speeds)
    sw = Config().sweep
    Kp = np.linspace(sw.Kp.values[0], sw.Kp.values[-1], args.n)
    Kd = np.linspace(sw.Kd.values[0], sw.Kd.values[-1], args.n)
    shape = (len(speeds), len(Kp), len(Kd))
    data = {k: np.full(shape, np.nan) for k in ("outcome", *FIELDS)}
    data["done"] = np.zeros(shape)
    t_start = time.perf_counter()
    for i, v in enumerate(speeds):
        for j, kp in enumerate(Kp):
            for k, kd in enumerate(Kd):
                try:
                    rec = run_point(v, float(kp), float(kd))
                except Exception as exc:  # a failing single run is recorded, not fatal
                    print(f"v_ratio {v}, Kp {kp:g}, Kd {kd:g}: {exc!r}", file=sys.stderr, flush=True)
                    rec = {"outcome": -2.0}
                for key, val in rec.items():
                    data[key][i, j, k] = val
            done = i * len(Kp) + j + 1
            data["done"][i, j, :] = 1.0
            save(Path(args.output), speeds, Kp, Kd, data)
            print(f"{done}/{len(speeds) * len(Kp)} rows, {time.perf_counter() - t_start:.0f} s",
                  file=sys.stderr, flush=True)
    print(f"wrote {args.output} in {time.perf_counter() - t_start:.0f} s", file=sys.stderr)
    return 0


def save(out: Path, speeds: tuple[float, ...], Kp: np.ndarray, Kd: np.ndarray,
         data: dict[str, np.ndarray]) -> None:
    """Write the file (after every row: an interrupted run keeps its finished rows, ``done``)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp.npz")
    outcome = np.where(data["done"] > 0, data["outcome"], -1).astype(np.int8)
    np.savez_compressed(tmp, v_ratio=np.array(speeds), Kp=Kp, Kd=Kd, duration=DURATION,
                        gap_offset=OFFSET, outcome=outcome, done=data["done"] > 0,
                        **{k: data[k] for k in FIELDS}, how=np.array(__doc__))
    tmp.replace(out)



def merge(parts: list[Path], out: Path) -> int:
    """One file from several (each speed taken from the first part where it is complete)."""
    loaded = [dict(np.load(p)) for p in parts]
    speeds: list[float] = []
    rows: list[tuple[dict[str, np.ndarray], int]] = []
    for d in loaded:
        for i, v in enumerate(d["v_ratio"]):
            if float(v) not in speeds and bool(d["done"][i].all()):
                speeds.append(float(v))
                rows.append((d, i))
    keys = ("outcome", "done", *FIELDS)
    merged = {k: np.stack([d[k][i] for d, i in rows]) for k in keys}
    first = loaded[0]
    np.savez_compressed(out, v_ratio=np.array(speeds), Kp=first["Kp"], Kd=first["Kd"],
                        duration=first["duration"], gap_offset=first["gap_offset"],
                        how=first["how"], **merged)
    print(f"merged {speeds} into {out}", file=sys.stderr)
    return 0


def recheck_cycles(out: Path) -> int:
    """Re-run, with the current code, the points of ``out`` classified ``limit_cycle`` (the
    classification of a drift without a cycle changed after the grid was run: commit
    "classify: no limit cycle without a cycle"; no other verdict is affected)."""
    from hlstab.nonlinear.batch import OUTCOME_CODES

    d = dict(np.load(out))
    idx = np.argwhere(d["outcome"] == OUTCOME_CODES["limit_cycle"])
    t0 = time.perf_counter()
    changed = 0
    for n, (i, j, k) in enumerate(idx):
        rec = run_point(float(d["v_ratio"][i]), float(d["Kp"][j]), float(d["Kd"][k]))
        changed += int(rec["outcome"] != d["outcome"][i, j, k])
        for key, val in rec.items():
            d[key][i, j, k] = val
        print(f"{n + 1}/{len(idx)} points, {changed} changed, {time.perf_counter() - t0:.0f} s",
              file=sys.stderr, flush=True)
    d["outcome"] = d["outcome"].astype(np.int8)
    tmp = out.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **d)
    tmp.replace(out)
    return 0


#: the single-run verdict hinges on the 1 % settle rule when |settle_change| is this close to it
SETTLE_BAND = (0.8, 1.25)
#: a collision this late (share of the run) ends an irregular transient: its time is sensitive
LATE_COLLISION = 2.0 / 3.0


def mark_borderline(out: Path, settle_tolerance: float = 0.01) -> int:
    """Write ``borderline`` (bool per point) and ``borderline_reason`` (text) into ``out``.

    Judged from the single run alone: (1) ``|settle_change|`` within ``SETTLE_BAND`` times
    the settle tolerance (decays / limit_cycle / unsettled is decided by a 1 % rule that the
    run only just meets or misses); (2) a collision after ``LATE_COLLISION`` of the run,
    at the end of a long irregular transient whose length any perturbation changes.
    """
    d = dict(np.load(out))
    sc = np.abs(d["settle_change"])
    lo, hi = SETTLE_BAND
    near = (sc >= lo * settle_tolerance) & (sc <= hi * settle_tolerance)
    late = d["collision_time"] > LATE_COLLISION * float(d["duration"])
    reason = np.full(d["outcome"].shape, "", dtype=object)
    reason[near] = "settle_change within 0.8-1.25 x the 1 % settle tolerance"
    reason[late] = "collision after 2/3 of the run, at the end of an irregular transient"
    d["borderline"] = near | late
    d["borderline_reason"] = reason.astype(str)
    tmp = out.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **d)
    tmp.replace(out)
    n = int(d["borderline"].sum())
    print(f"{n} borderline points of {d['outcome'].size} ({n / d['outcome'].size:.1%})",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
