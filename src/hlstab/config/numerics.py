"""The plain numerical controls of the linear engine (docs/model.md section 7), free of the
config schema: `hlstab.config.NumericsConfig` validates the user's ``[numerics]`` section
and turns it into a `Numerics` with ``to_numerics``; `hlstab.linear` takes a `Numerics`."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Numerics"]


@dataclass(frozen=True)
class Numerics:
    """Tolerances and limits of the counting and the eigenvalue search."""

    #: largest allowed change of arg between frequency samples (rad)
    max_phase_step: float = math.pi / 8
    #: largest step of the D-decomposition curve inside the chart, in grid cells
    curve_resolution: float = 0.25
    #: bisection depth limit of the frequency sampling
    max_refinements: int = 40
    #: relative gain distance to a boundary within which a point is marginal
    marginal_rtol: float = 1e-9
    #: relative step tolerance of the eigenvalue Newton iteration
    newton_tol: float = 1e-11
    #: Newton iteration limit
    newton_maxiter: int = 60
