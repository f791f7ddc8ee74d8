"""The outcomes of an atlas point and the figures stored per point (docs/model.md section 12).

Pure constants (no numpy, no numba): the batched integrator (`hlstab.nonlinear.batch`)
computes them, `hlstab.results.atlas` writes and reads them and hands the names on to the
charts, which draw what they are handed.
"""

from __future__ import annotations

__all__ = ["FIGURES", "OUTCOMES", "OUTCOME_CODES"]

#: outcome names (docs/model.md section 12) and their int8 codes (index)
OUTCOMES: tuple[str, ...] = ("decays", "limit_cycle", "collision", "lost", "unsettled")
OUTCOME_CODES: dict[str, int] = {name: i for i, name in enumerate(OUTCOMES)}

#: per-point figures of a batch (name, units, description)
FIGURES: tuple[tuple[str, str, str], ...] = (
    ("amplitude", "m", "half the gap's peak-to-peak over the final cycle (limit cycles)"),
    ("period", "s", "period of the final cycle (limit cycles)"),
    ("mean_gap", "m", "gap averaged over the final cycle (limit cycles)"),
    ("min_gap", "m", "smallest gap: over the final cycle for a limit cycle, else over the run"),
    ("max_force", "N", "largest magnet force: over the final cycle for a limit cycle, else over the run"),
    ("current_off_fraction", "1", "share of the final cycle with the current at zero (limit cycles)"),
    ("collision_time", "s", "time of the collision (gap reaching 0)"),
    ("impact_speed", "m/s", "closing speed -dDelta/dt at the collision"),
    ("stop_time", "s", "time at which the run stopped (outcome certain, or the end of the run)"),
    ("settle_change", "1", "relative change of the cycle amplitude over the classification window"),
)
