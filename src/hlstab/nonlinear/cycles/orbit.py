"""One periodic orbit of the nonlinear model and its stability (docs/model.md section 13).

`PeriodicOrbit` is what every periodic-orbit method returns (harmonic balance,
shooting): one period of the gap, current and force on a uniform time grid,
the Floquet multipliers and the corrector's final residual. The derived
quantities a branch reports (amplitude, mean and minimum gap, maximum force,
minimum current, the share of the period with the current at zero, the number
of unstable multipliers and the stability verdict) are properties computed
from these arrays, so the methods cannot disagree on their definitions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: Default tolerance on ``| |mu| - 1 |`` within which a multiplier counts as on
#: the unit circle ("marginal"): the trivial multiplier is excluded.
UNIT_CIRCLE_TOL = 1e-6

#: A current below this share of the orbit's peak current counts as "off"
#: (the clamp ``I >= 0`` holds it at 0; the grid values are exactly 0 there
#: for harmonic balance, round-off small for shooting).
CURRENT_OFF_TOL = 1e-9


@dataclass(frozen=True)
class PeriodicOrbit:
    """One periodic orbit of the nonlinear model (docs/model.md section 13), SI units."""

    period: float  # s
    time: NDArray[np.float64]  # (n,) one period, time[0] = 0, endpoint excluded
    gap: NDArray[np.float64]  # Delta(t), m
    current: NDArray[np.float64]  # I(t), A  (>= 0: the clamp)
    force: NDArray[np.float64]  # F(t), N
    multipliers: NDArray[np.complex128]  # Floquet multipliers, by decreasing modulus
    trivial: int  # index of the trivial multiplier (phase shift)
    method: str  # "harmonic_balance" or "shooting"
    residual: float  # final relative residual of the corrector
    unit_circle_tol: float = UNIT_CIRCLE_TOL  # | |mu| - 1 | counted as on the circle

    @property
    def amplitude(self) -> float:
        """Half the gap's peak-to-peak, m."""
        return 0.5 * float(np.max(self.gap) - np.min(self.gap))

    @property
    def mean_gap(self) -> float:
        """Time mean of the gap over one period, m (uniform grid)."""
        return float(np.mean(self.gap))

    @property
    def min_gap(self) -> float:
        """Smallest gap on the grid, m."""
        return float(np.min(self.gap))

    @property
    def max_force(self) -> float:
        """Largest magnet force on the grid, N."""
        return float(np.max(self.force))

    @property
    def min_current(self) -> float:
        """Smallest current on the grid, A (0 on a clipping cycle)."""
        return float(np.min(self.current))

    @property
    def current_off_fraction(self) -> float:
        """Share of the period with the current at zero (the clamp active)."""
        peak = float(np.max(np.abs(self.current)))
        if peak == 0.0:
            return 1.0
        return float(np.mean(self.current <= CURRENT_OFF_TOL * peak))

    def _nontrivial(self) -> NDArray[np.complex128]:
        keep = np.ones(self.multipliers.shape, dtype=bool)
        if 0 <= self.trivial < self.multipliers.size:
            keep[self.trivial] = False
        return self.multipliers[keep]

    @property
    def n_unstable(self) -> int:
        """Multipliers outside the unit circle by more than ``unit_circle_tol``
        (the trivial one excluded)."""
        mod = np.abs(self._nontrivial())
        return int(np.count_nonzero(mod > 1.0 + self.unit_circle_tol))

    @property
    def marginal(self) -> bool:
        """A non-trivial multiplier lies within ``unit_circle_tol`` of the unit
        circle: the stability is not decided by this orbit."""
        mod = np.abs(self._nontrivial())
        return bool(np.any(np.abs(mod - 1.0) <= self.unit_circle_tol))

    @property
    def stable(self) -> bool:
        """No unstable multiplier and none on the circle (see ``marginal``)."""
        return self.n_unstable == 0 and not self.marginal

    @property
    def stability(self) -> str:
        """``"stable"``, ``"unstable"`` or ``"marginal"`` (never guessed)."""
        if self.n_unstable > 0:
            return "unstable"
        return "marginal" if self.marginal else "stable"

    def __repr__(self) -> str:
        return (
            f"PeriodicOrbit(method={self.method!r}, period={self.period:.6g} s, "
            f"amplitude={self.amplitude:.4g} m, min_gap={self.min_gap:.4g} m, "
            f"{self.stability})"
        )
