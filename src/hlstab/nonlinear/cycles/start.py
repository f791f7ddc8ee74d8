"""Starting a branch of periodic orbits (docs/model.md sections 11 and 13).

From a Hopf point ``(p0, omega0)`` the cycle of small gap amplitude ``A`` lies at
``p - p0 = -ell A^2 / (dmu/dp)`` (the normal form of section 11, ``mu = Re lambda``);
the prediction is the linear Hopf mode of that amplitude there, and it is
corrected on the hyperplane orthogonal to the chord from the Hopf point
(amplitude 0), which keeps the corrector off the equilibrium. Without a slope
(for example along the speed) the prediction sits at ``p0`` and the corrector
finds the parameter. A `ParameterBalance` (a physical parameter, its reference value
the Hopf point's) starts the same way: its ``guess`` is the reference model's mode.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .continuation import Branch, Continuation, ContinuationOptions, SpecialPoint
from .harmonic import HarmonicBalance
from .parameter import ParameterBalance

__all__ = ["HopfStart", "branch_from_hopf", "hopf_prediction"]


@dataclass(frozen=True)
class HopfStart:
    """A Hopf point ``(p0, omega0)`` on the continuation parameter, ``slope = dp/d(A^2) =
    -ell/(dmu/dp)`` (None where unknown) and the first cycle's gap amplitude (m)."""

    p0: float
    omega0: float
    slope: float | None
    amplitude: float = 1e-4


def hopf_prediction(hb: HarmonicBalance | ParameterBalance,
                    start: HopfStart) -> tuple[np.ndarray, np.ndarray]:
    """``z0`` (the Hopf point, amplitude 0) and ``z1`` (the predicted cycle)."""
    p0, slope, amplitude = start.p0, start.slope, start.amplitude
    p1 = p0 + (slope * amplitude**2 if slope is not None and np.isfinite(slope) else 0.0)
    kp, kd, _ = hb.gains(p1)
    ps = hb.p_scale
    y0 = hb.guess(0.0, start.omega0, *hb.gains(p0)[:2])
    y1 = hb.guess(amplitude, start.omega0, kp, kd)
    return np.concatenate([y0, [p0 / ps]]), np.concatenate([y1, [p1 / ps]])


def branch_from_hopf(hb: HarmonicBalance | ParameterBalance, start: HopfStart,
                     opts: ContinuationOptions | None = None) -> Branch:
    """The branch of cycles born at the Hopf point of ``start`` (module docstring)."""
    cont = Continuation(hb, hb.p_scale, opts or ContinuationOptions())
    z0, z1 = hopf_prediction(hb, start)
    first = cont.start(z0, z1)
    hopf = SpecialPoint("hopf", start.p0, 0.0, 2 * np.pi / start.omega0, 0, None)
    return cont.run(first, special=[hopf])


def coefficients_from_samples(hb: HarmonicBalance | ParameterBalance, gap: np.ndarray, current: np.ndarray,
                              period: float) -> np.ndarray:
    """The unknowns ``y`` of one period of samples (uniform in time, endpoint excluded) of
    the gap and the current, the time origin shifted so that ``Im Delta_1 = 0``."""
    N = hb.basis.N
    n = gap.size
    if n < 2 * N + 2:
        raise ValueError(f"samples: need more than 2 N + 1 = {2 * N + 1}, got {n}")
    G = np.fft.rfft(gap) / n
    Q = np.fft.rfft(current / gap) / n
    phi = np.angle(G[1])
    k = np.arange(N + 1)
    G, Q = G[:N + 1] * np.exp(-1j * k * phi), Q[:N + 1] * np.exp(-1j * k * phi)

    def real(X: np.ndarray) -> np.ndarray:
        return np.concatenate([[X[0].real], X[1:].real, X[1:].imag])

    return hb.pack(real(G), real(Q), 2 * np.pi / period)


def branches_from_cycle(hb: HarmonicBalance | ParameterBalance, p: float, y_guess: np.ndarray,
                        opts: ContinuationOptions | None = None) -> list[Branch]:
    """The cycle corrected at ``p`` from ``y_guess`` (for example a settled simulation's last
    period, `coefficients_from_samples`) and continued both ways (two branches)."""
    opts = opts or ContinuationOptions()
    ps = hb.p_scale
    cont = Continuation(hb, ps, opts)
    # correct at fixed p (the hyperplane orthogonal to the parameter axis); from a sampled
    # guess the semismooth Newton may need many iterations before it contracts
    e_p = np.zeros(y_guess.size + 1)
    e_p[-1] = 1.0
    first_opts = replace(opts, max_iter=60, divergence=1e6)
    z, _ = Continuation(hb, ps, first_opts).correct(np.concatenate([y_guess, [p / ps]]), e_p)
    out = []
    for sign in (1.0, -1.0):
        first = cont.point(z, sign * e_p)
        out.append(cont.run(first))
    return out
