"""Pseudo-arclength continuation of periodic orbits (docs/model.md section 13).

Contract for adding a method: a periodic-orbit method is a class satisfying
`CycleProblem` (re-exported here from `.protocol`): ``residual(y, p)`` returns
n equations (phase condition included) in n unknowns ``y`` (period included) at
the continuation parameter ``p`` (SI); ``jacobian(y, p)`` returns ``dR/dy``
(n x n) and ``dR/dp`` (n,); ``orbit(y, p)`` returns the `PeriodicOrbit` with
its multipliers. The driver in this module uses nothing else, so harmonic
balance and shooting share it.
"""

from __future__ import annotations

from hlstab.nonlinear.cycles.orbit import PeriodicOrbit
from hlstab.nonlinear.cycles.protocol import CycleProblem

__all__ = ["CycleProblem", "PeriodicOrbit"]
