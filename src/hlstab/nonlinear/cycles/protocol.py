"""The interface every periodic-orbit corrector offers the continuation
(docs/model.md section 13).

See `hlstab.nonlinear.cycles.continuation` for the contract of adding a method.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from hlstab.nonlinear.cycles.orbit import PeriodicOrbit


class CycleProblem(Protocol):
    """A periodic-orbit corrector in one continuation parameter ``p`` (SI)."""

    def residual(self, y: NDArray[np.float64], p: float) -> NDArray[np.float64]:
        """n equations (the phase condition included) in the n unknowns y
        (the period included)."""
        ...

    def jacobian(
        self, y: NDArray[np.float64], p: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """dR/dy (n x n) and dR/dp (n,)."""
        ...

    def orbit(self, y: NDArray[np.float64], p: float) -> PeriodicOrbit:
        """The orbit with its multipliers."""
        ...
