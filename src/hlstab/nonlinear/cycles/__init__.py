"""Periodic orbits of the nonlinear model (docs/model.md section 13).

* `.orbit` - `PeriodicOrbit`, what every method returns;
* `.protocol` / `.continuation` - `CycleProblem`, the corrector interface, and
  the pseudo-arclength continuation shared by all methods;
* `.harmonic` - harmonic balance with the exact receptance;
* `.hill` - Floquet multipliers by Hill's method;
* `.shooting` - shooting on the state-space guideway (time domain).
"""

from hlstab.nonlinear.cycles.orbit import PeriodicOrbit
from hlstab.nonlinear.cycles.protocol import CycleProblem

__all__ = ["CycleProblem", "PeriodicOrbit"]
