"""Starting a branch of periodic orbits (docs/model.md sections 11 and 13).

From a Hopf point ``(p0, omega0)`` the cycle of small gap amplitude ``A`` lies at
``p - p0 = -ell A^2 / (dmu/dp)`` (the normal form of section 11, ``mu = Re lambda``);
the prediction is the linear Hopf mode of that amplitude there, and it is
corrected on the hyperplane orthogonal to the chord from the Hopf point
(amplitude 0), which keeps the corrector off the equilibrium. Without a slope
(for example along the speed) the prediction sits at ``p0`` and the corrector
finds the parameter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .continuation import Branch, Continuation, ContinuationOptions, SpecialPoint
from .harmonic import HarmonicBalance

__all__ = ["HopfStart", "branch_from_hopf", "hopf_prediction"]


@dataclass(frozen=True)
class HopfStart:
    """A Hopf point ``(p0, omega0)`` on the continuation parameter, ``slope = dp/d(A^2) =
    -ell/(dmu/dp)`` (None where unknown) and the first cycle's gap amplitude (m)."""

    p0: float
    omega0: float
    slope: float | None
    amplitude: float = 1e-4


def hopf_prediction(hb: HarmonicBalance, start: HopfStart) -> tuple[np.ndarray, np.ndarray]:
    """``z0`` (the Hopf point, amplitude 0) and ``z1`` (the predicted cycle)."""
    p0, slope, amplitude = start.p0, start.slope, start.amplitude
    p1 = p0 + (slope * amplitude**2 if slope is not None and np.isfinite(slope) else 0.0)
    kp, kd, _ = hb.gains(p1)
    ps = hb.p_scale
    y0 = hb.guess(0.0, start.omega0, *hb.gains(p0)[:2])
    y1 = hb.guess(amplitude, start.omega0, kp, kd)
    return np.concatenate([y0, [p0 / ps]]), np.concatenate([y1, [p1 / ps]])


def branch_from_hopf(hb: HarmonicBalance, start: HopfStart,
                     opts: ContinuationOptions | None = None) -> Branch:
    """The branch of cycles born at the Hopf point of ``start`` (module docstring)."""
    cont = Continuation(hb, hb.p_scale, opts or ContinuationOptions())
    z0, z1 = hopf_prediction(hb, start)
    first = cont.start(z0, z1)
    hopf = SpecialPoint("hopf", start.p0, 0.0, 2 * np.pi / start.omega0, 0, None)
    return cont.run(first, special=[hopf])
