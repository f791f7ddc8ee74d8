"""Starting and correcting shooting orbits (docs/model.md sections 11, 13).

`correct` is Newton at a fixed parameter for any `CycleProblem`;
`guess_from_hopf` starts from the Hopf normal form (`hlstab.linear.hopf`),
`guess_from_trajectory` from a settled run of the fast solver (``hlstab
simulate``: the last period), and `orbit_from_trajectory` runs the whole chain;
`branch_from_hopf` and `branches_from_trajectory` continue branches by shooting with
the shared driver (`hlstab.nonlinear.cycles.continuation`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .continuation import Branch, Continuation, ContinuationOptions, SpecialPoint
from .shooting import ShootingError, ShootingProblem

if TYPE_CHECKING:
    from ...linear.hopf import HopfPoints
    from ..plant import Trajectory
    from .orbit import PeriodicOrbit
    from .protocol import CycleProblem

__all__ = ["branch_from_hopf", "branches_from_trajectory", "correct",
           "guess_from_hopf", "guess_from_samples", "guess_from_trajectory", "orbit_from_trajectory",
           "shooting_continuation", "shooting_options"]

Float = NDArray[np.float64]


def correct(problem: CycleProblem, y: Float, p: float, tol: float = 1e-8,
            max_iter: int = 25) -> tuple[Float, int]:
    """Newton on ``problem.residual(., p) = 0`` from ``y`` with the parameter fixed: the
    solution and the number of iterations.  A step is halved (up to 8 times) while the
    residual does not decrease; converged when the residual's 2-norm is at most ``tol``
    (shooting's default: the scaled residual, whose floor is the integration accuracy,
    about 1e-10).  A `ShootingError` says where and why when it does not converge."""
    y = np.asarray(y, dtype=float).copy()
    r = problem.residual(y, p)
    norm = float(np.linalg.norm(r))
    for it in range(1, max_iter + 1):
        J, _ = problem.jacobian(y, p)
        step = np.linalg.solve(J, -r)
        lam = 1.0
        for _ in range(9):
            trial = y + lam * step
            try:
                r_new = problem.residual(trial, p)
            except ShootingError:
                r_new = np.full_like(r, np.inf)
            if float(np.linalg.norm(r_new)) < norm or lam < 1e-2:
                break
            lam *= 0.5
        if not np.all(np.isfinite(r_new)):
            raise ShootingError(f"Newton left the orbits at iteration {it} (p = {p:.6g}): every "
                                "trial step collides or is lost")
        y, r, norm = trial, r_new, float(np.linalg.norm(r_new))
        if norm <= tol:
            return y, it
    raise ShootingError(f"Newton did not converge in {max_iter} iterations at p = {p:.6g} "
                        f"(residual {norm:.3g} > {tol:.3g})")


def guess_from_hopf(problem: ShootingProblem, p: float, omega: float, amplitude: float) -> Float:
    """A start ``y`` near a Hopf point: the equilibrium plus the linear mode of the eigenvalue
    nearest ``i omega`` (of the Jacobian at ``p``), scaled to the gap amplitude ``amplitude``
    (m; from the normal form, ``sqrt(-mu / ell)``, `hlstab.linear.hopf`) with the gap at its
    maximum at ``t = 0``; the period ``2 pi / omega``."""
    fs = problem.system(p).fast
    lam, vec = np.linalg.eig(fs.linearisation())
    k = int(np.argmin(np.abs(lam - 1j * omega)))
    v = vec[:, k]
    gap_v = complex(fs.guideway.C @ v[: fs.n] - v[fs.iz])
    x0 = np.real(amplitude / gap_v * v)
    return problem.unknowns(x0, 2.0 * math.pi / omega)


def guess_from_trajectory(problem: ShootingProblem, trajectory: Trajectory,
                          settle: float = 0.5) -> Float:
    """A start ``y`` from a settled run of the fast solver (``hlstab simulate``): the state at
    the last gap maximum with the current on, and the period between the last two upward
    crossings of the mean gap of the last ``settle`` share of the run.

    The run records the gap, current, beam and vehicle, not the guideway's states: those
    are rebuilt exactly for the force interpolated linearly between the samples, from the
    beam at rest at ``t = 0`` (the simulation's start), ``x(t) = int_0^t exp(A (t - s)) B
    f(s) ds`` in the modal form of ``A``.
    """
    fs, p = problem.system(problem.parameter_value()).fast, problem.plant
    t, gap = trajectory.time, trajectory.gap
    late = t >= t[-1] - settle * (t[-1] - t[0])
    level = float(gap[late].mean())
    sgn = gap - level
    up = np.nonzero(late[:-1] & (sgn[:-1] < 0) & (sgn[1:] >= 0))[0]
    if up.size < 3:
        raise ShootingError("the run has not settled on a cycle (fewer than 3 periods at its end)",
                            parameter="trajectory")
    cross = t[up] - sgn[up] * (t[up + 1] - t[up]) / (sgn[up + 1] - sgn[up])
    period = float(cross[-1] - cross[-2])
    span = (t >= cross[-2]) & (t < cross[-1]) & (trajectory.current > 0)
    j = int(np.nonzero(span)[0][np.argmax(gap[span])])
    # the guideway states at t[j]: modal convolution of the recorded force on the beam
    f = p.weight - trajectory.force[: j + 1]
    h = np.diff(t[: j + 1])
    lam, V = np.linalg.eig(fs.guideway.A)
    beta = np.linalg.solve(V, fs.guideway.B.astype(complex))
    z = lam[None, :] * h[:, None]
    e = np.exp(z)
    w1 = (e - 1.0 - z) / (lam[None, :] ** 2 * h[:, None])  # weight of f at the right end
    w0 = (e - 1.0) / lam[None, :] - w1
    decay = np.exp(lam[None, :] * (t[j] - t[1 : j + 1])[:, None])
    xi = beta * (decay * (w0 * f[:-1, None] + w1 * f[1:, None])).sum(axis=0)
    x = np.zeros(fs.size)
    x[: fs.n] = np.real(V @ xi)
    x[fs.iz] = trajectory.u[j] - p.u_ss
    w0_rate = float(fs.guideway.CA @ x[: fs.n]) + fs.guideway.direct_derivative * f[-1]
    x[fs.iv] = w0_rate - trajectory.gap_rate[j]
    x[fs.iq] = trajectory.current[j] / gap[j] - p.b
    return problem.unknowns(x, period)


def guess_from_samples(problem: ShootingProblem, p: float, gap: Float, current: Float,  # noqa: PLR0913
                       period: float, harmonics: int = 64) -> Float:
    """A start ``y`` from one period of the gap and the current (uniform in time, endpoint
    excluded: a harmonic-balance orbit or a settled simulation's last period), at the gap
    maximum with the current on.

    The guideway's states are those of the periodic response of the fit to the periodic
    beam force ``f = M g - F`` (``F = C (I / Delta)^2``): harmonic ``k`` of the state is
    ``(i k omega - A)^-1 B f_k`` (the first ``harmonics`` harmonics), exact for the fit and
    a band-limited force; the vehicle's position and velocity then follow from the gap and
    its rate (spectral derivative), ``q`` from the current."""
    fs, pl = problem.system(p).fast, problem.plant
    gap, current = np.asarray(gap, dtype=float), np.asarray(current, dtype=float)
    n = gap.size
    on = current > 0
    if n < 8 or not on.any():
        raise ShootingError("samples: need at least 8 samples of a period with the current on",
                            parameter="samples")
    j = int(np.argmax(np.where(on, gap, -np.inf)))
    gap, current = np.roll(gap, -j), np.roll(current, -j)
    omega = 2.0 * math.pi / period
    q = current / gap
    f = pl.weight - pl.C * q * q
    m = min(harmonics, (n - 1) // 2)
    k = np.arange(m + 1)
    fk = np.fft.rfft(f)[: m + 1] / n
    gk = np.fft.rfft(gap)[: m + 1] / n
    A, B = fs.guideway.A, fs.guideway.B
    eye = np.eye(A.shape[0])
    xk = np.linalg.solve(1j * omega * k[:, None, None] * eye[None] - A[None],
                         (B[None, :] * fk[:, None])[..., None])[..., 0]
    weights = np.where(k == 0, 1.0, 2.0)
    xg = np.real((weights[:, None] * xk).sum(axis=0))
    gap_rate = float(np.real((weights * 1j * omega * k * gk).sum()))
    x = np.zeros(fs.size)
    x[: fs.n] = xg
    x[fs.iz] = pl.gap + float(fs.guideway.C @ xg) - gap[0]
    x[fs.iv] = float(fs.guideway.CA @ xg) + fs.guideway.direct_derivative * f[0] - gap_rate
    x[fs.iq] = q[0] - pl.b
    return problem.unknowns(x, period)


def orbit_from_trajectory(problem: ShootingProblem, trajectory: Trajectory,
                          tol: float | None = None) -> tuple[PeriodicOrbit, Float]:
    """The orbit Newton finds from the last period of a settled run of the fast solver at the
    problem's own gains (``hlstab simulate`` -> the last period -> Newton) and its unknowns."""
    p = problem.parameter_value()
    y, _ = correct(problem, guess_from_trajectory(problem, trajectory), p,
                   problem.options.tol if tol is None else tol, problem.options.max_iter)
    return problem.orbit(y, p), y


def shooting_options(opts: ContinuationOptions | None = None,
                     step_scale: float = 1.0) -> ContinuationOptions:
    """``opts`` (default `ContinuationOptions`) with what shooting needs: a corrector tolerance
    of 1e-8 (the residual's floor is the integration accuracy, 1e-9 to 1e-8 scaled), the
    quasi-Newton corrector (one set of variational equations a point), the corner at a clamp
    onset; ``max_step`` times ``step_scale``."""
    o = opts or ContinuationOptions()
    return replace(o, tol=1e-8, reuse_jacobian=True, clamp_corner=True, easy_iterations=5,
                   max_step=o.max_step * step_scale)


def shooting_continuation(problem: ShootingProblem,
                          opts: ContinuationOptions | None = None) -> Continuation:
    """The shared driver on ``problem`` with the gain's natural scale (``Kp_min`` for ``Kp``,
    ``Kp_min / a`` for ``Kd``) and `shooting_options` (unless ``opts`` is given whole)."""
    return Continuation(problem, problem.p_scale, opts or shooting_options())


def branch_from_hopf(problem: ShootingProblem, hopf: HopfPoints, index: int = 0,
                     distance: float = 100.0, opts: ContinuationOptions | None = None) -> Branch:
    """The branch of cycles born at Hopf point ``index`` of ``hopf`` (on the problem's
    parameter line), by shooting: the first cycle ``distance`` (V/m or V s/m) into the side
    where the normal form puts it, its amplitude ``sqrt(-mu/ell)``, then the shared
    continuation (the Hopf point recorded as the branch's first special point)."""
    gain = problem.parameter.lower()
    p0 = float(getattr(hopf, gain)[index])
    dmu = float((hopf.dmu_dkd if gain == "kd" else hopf.dmu_dkp)[index])
    ell, omega = float(hopf.ell[index]), float(hopf.omega[index])
    if not (np.isfinite(dmu) and np.isfinite(ell) and dmu != 0 and ell != 0):
        raise ShootingError(f"the Hopf point at {problem.parameter} = {p0:.6g} has no normal form "
                            "(criticality undetermined): no first cycle", parameter="hopf")
    side = -np.sign(ell / dmu)  # mu / ell < 0: the cycle exists where mu has the sign of -ell
    p1 = p0 + side * abs(distance)
    amplitude = math.sqrt(abs(dmu * distance / ell))
    y, _ = correct(problem, guess_from_hopf(problem, p1, omega, amplitude), p1,
                   problem.options.tol, problem.options.max_iter)
    cont = shooting_continuation(problem, opts)
    t0 = np.zeros(y.size + 1)
    t0[-1] = side  # away from the Hopf point
    first = cont.point(np.concatenate([y, [p1 / cont.p_scale]]), t0)
    hopf_point = SpecialPoint("hopf", p0, 0.0, 2 * math.pi / omega, 0, None)
    return cont.run(first, special=[hopf_point])


def branches_from_trajectory(problem: ShootingProblem, trajectory: Trajectory,
                             opts: ContinuationOptions | None = None) -> list[Branch]:
    """The cycle of a settled run at the problem's own gains, continued both ways (two
    branches, up and down the parameter)."""
    _, y = orbit_from_trajectory(problem, trajectory)
    cont = shooting_continuation(problem, opts)
    z = np.concatenate([y, [problem.parameter_value() / cont.p_scale]])
    out = []
    for sign in (1.0, -1.0):
        t0 = np.zeros(z.size)
        t0[-1] = sign
        out.append(cont.run(cont.point(z, t0)))
    return out
