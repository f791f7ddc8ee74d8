"""Saltation matrices of the current clamp (docs/model.md sections 8, 13).

The fast model (`hlstab.nonlinear.solvers.fast.FastSystem`) switches its
vector field where the unidirectional power stage acts: mode ``on`` (current
flowing) ends where ``q = I / Delta`` reaches 0 while the controller voltage is
negative, mode ``off`` (``q`` held at 0, ``F = 0``) ends where the voltage
``U`` computed with zero current turns positive.  Across a switching surface
``h(x, p) = 0`` reached at ``t_e`` with the fields ``f-`` before and ``f+``
after, a perturbation ``dx-`` of the state just before the crossing shifts the
crossing time by ``dt_e = -(n . dx- + h_p dp) / (n . f-)`` (``n = grad_x h``),
and the perturbation just after is (Aizerman & Gantmacher; di Bernardo et al.,
*Piecewise-smooth dynamical systems*, section 2.5)::

    dx+ = S dx- + (f+ - f-) h_p dp / (n . f-),   S = I + (f+ - f-) n^T / (n . f-).

For this model:

* **current off** (``h = q``, ``n = e_q``, ``h_p = 0``): the fields differ only
  in ``q' = U / (2 C)`` (the force is 0 on both sides at ``q = 0``), so
  ``f+ - f- = -(n . f-) e_q`` and ``S = I - e_q e_q^T``: the perturbation of ``q``
  is erased (a multiplier of a clipping cycle is exactly 0);
* **current on** (``h = U(x; Kp, Kd)`` at zero current): at ``U = 0`` with
  ``q = 0`` both fields have ``q' = 0``, so ``f+ = f-`` and ``S = I``, and the jump
  of the parameter sensitivity vanishes too: the field switches there but the
  flow is continuously differentiable across the surface.

While the current is off ``q`` is not a state (it is held at 0; the flow sets
it exactly to 0 at every switch): with that reset, of Jacobian
``R = I - e_q e_q^T``, the general form is ``S = R + (f+ - R f-) n^T / (n . f-)``,
which gives ``S = I - e_q e_q^T`` at both switches (at the current-off switch
the same matrix as without the reset; at the current-on switch it drops the
meaningless ``dq`` of mode off, which no equation of mode off reads).

`saltation_matrix` is the general formula, evaluated with the actual fields
(not the special forms above, which the tests check it against).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["TANGENCY_TOL", "TangentCrossingError", "saltation_jump", "saltation_matrix"]

Float = NDArray[np.float64]

#: ``|n . f-|`` below this fraction of ``|n| |f-|``: the trajectory grazes the surface
TANGENCY_TOL = 1e-10


class TangentCrossingError(ValueError):
    """The trajectory meets a switching surface tangentially: no saltation matrix exists."""


def _crossing_rate(f_minus: Float, normal: Float) -> float:
    rate = float(normal @ f_minus)
    if not abs(rate) > TANGENCY_TOL * float(np.linalg.norm(normal) * np.linalg.norm(f_minus)):
        raise TangentCrossingError(
            f"the trajectory crosses the switching surface tangentially (n . f- = {rate:.3g}): "
            "a grazing crossing, the flow is not differentiable there")
    return rate


def saltation_matrix(f_minus: Float, f_plus: Float, normal: Float,
                     reset: Float | None = None) -> Float:
    """``S = I + (f+ - f-) n^T / (n . f-)`` (module docstring), or with the Jacobian ``R`` of a
    reset map applied at the crossing ``S = R + (f+ - R f-) n^T / (n . f-)``;
    `TangentCrossingError` when ``n . f-`` vanishes (a grazing crossing)."""
    f_minus = np.asarray(f_minus, dtype=float)
    normal = np.asarray(normal, dtype=float)
    rate = _crossing_rate(f_minus, normal)
    R = np.eye(f_minus.size) if reset is None else np.asarray(reset, dtype=float)
    jump = np.asarray(f_plus, dtype=float) - R @ f_minus
    return R + np.outer(jump, normal) / rate


def saltation_jump(f_minus: Float, f_plus: Float, normal: Float, dh_dp: Float,
                   reset: Float | None = None) -> Float:
    """The extra jump ``(f+ - R f-) h_p^T / (n . f-)`` of parameter sensitivities (``len(f) x
    len(dh_dp)``): after the crossing ``x_p+ = S x_p- + saltation_jump(...)``."""
    f_minus = np.asarray(f_minus, dtype=float)
    rate = _crossing_rate(f_minus, np.asarray(normal, dtype=float))
    R = np.eye(f_minus.size) if reset is None else np.asarray(reset, dtype=float)
    jump = np.asarray(f_plus, dtype=float) - R @ f_minus
    return np.outer(jump, np.asarray(dh_dp, dtype=float)) / rate
