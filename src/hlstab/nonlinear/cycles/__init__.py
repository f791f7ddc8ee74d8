"""Periodic orbits of the nonlinear model (docs/model.md section 13).

* `.orbit` - `PeriodicOrbit`, what every method returns;
* `.protocol` / `.continuation` - `CycleProblem`, the corrector interface, and
  the pseudo-arclength continuation shared by all methods;
* `.harmonic` - harmonic balance with the exact receptance;
* `.hill` - Floquet multipliers by Hill's method;
* `.fold_curve` / `.fold_track` - the fold of cycles followed in ``Kp`` (minimally
  augmented system on smooth cycles, turning-point tracker on clipping ones);
* `.onset_curve` - the fold at the clamp onset (a non-smooth fold) continued in ``Kp``,
  with the turn margin that decides it is one;
* `.folds` - the fold sampled, one branch per ``Kp``;
* `.shooting` - shooting on the state-space guideway (time domain).
"""

from hlstab.nonlinear.cycles.orbit import PeriodicOrbit
from hlstab.nonlinear.cycles.protocol import CycleProblem

__all__ = ["CycleProblem", "PeriodicOrbit"]
