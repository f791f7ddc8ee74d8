"""The fast solver: the whole model as one stiff ODE with a rational guideway (MODEL.md sections 2, 8).

The guideway's receptance ``G0hat(s; v)`` is replaced by a validated stable
rational fit (:mod:`hlstab.nonlinear.rational`) realised as a linear state
space ``(A, B, C)``; with the vehicle, the magnet and the controller of
:mod:`hlstab.nonlinear.plant` the whole model is one ODE, the right-hand side
of :class:`FastSystem` (its docstring is the one statement of the state vector
and the equations; the batched integrator :mod:`hlstab.nonlinear.batch`
mirrors it).  :func:`simulate_fast` integrates it with
``scipy.integrate.solve_ivp`` (LSODA with the analytic Jacobian: the fit's fast
real poles make it stiff) with events for the current switching off and on,
the collision and a lost vehicle.  :func:`solve` is the registry's entry
(:mod:`hlstab.nonlinear.solvers`): it fits the guideway, then integrates.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..plant import Float, InitialState, Plant, SimulationError, Trajectory, output_times, resolve_max_gap

if TYPE_CHECKING:
    from ...model.guideway import Guideway
    from ..rational import StateSpaceGuideway

__all__ = ["FastOptions", "FastSystem", "automatic_band", "simulate_fast", "solve"]


@dataclass(frozen=True)
class FastOptions:
    """Settings of the fast solver (SI).

    ``output_step``: spacing of the samples (s); ``rtol``, ``atol``: the
    integrator's tolerances (``atol`` on displacements, m); ``max_gap``: the
    gap above which the vehicle is lost (``None``: 20 x the nominal gap);
    ``method``: the ``solve_ivp`` integrator; ``fit_band`` (rad/s, ``None``:
    :func:`automatic_band`) and ``fit_tolerance``: the rational fit's band and
    error bound.
    """

    output_step: float = 1e-3
    rtol: float = 1e-8
    atol: float = 1e-11
    max_gap: float | None = None
    method: str = "LSODA"
    fit_band: float | None = None
    fit_tolerance: float = 1e-4


class FastSystem:
    """The whole model as one ODE with a state-space guideway (the fast solver's right-hand side).

    State ``y = [x (guideway, m), z = u - u_ss (m), u' (m/s), q - b (A/m)]``:

        x' = A x + B f,  f = -(F - M g)          w0 = w0_ss + C x,  w0' = C A x + C B f
        z' = u',  u'' = (F - M g)/M              Delta = Delta_ss + C x - z
        2 C_m q' = U - R q Delta,  F = C_m q^2   (q' = 0 and F = 0 while the current is off)

    ``on`` selects the mode (current flowing or at zero).  Every state is a
    deviation from the steady state, so ``y = 0`` (mode on) is the equilibrium.
    """

    def __init__(self, plant: Plant, guideway: StateSpaceGuideway) -> None:
        self.plant = plant
        self.guideway = guideway
        self.n = n = guideway.n_states
        self.size = n + 3
        self.iz, self.iv, self.iq = iz, iv, iq = n, n + 1, n + 2
        # plain floats and arrays bound once: the right-hand side is the hot path
        A, B, Cg, CA = guideway.A, guideway.B, guideway.C, guideway.CA
        CB = guideway.direct_derivative
        M, Cm, R, gap = plant.M, plant.C, plant.R, plant.gap
        Kp, Kd, Uss, Umax = plant.Kp, plant.Kd, plant.U_ss, plant.U_max
        Mg, b = plant.weight, plant.b
        two_c = 2.0 * Cm
        self._CB = CB

        def rhs(t: float, y: Float, on: bool) -> Float:
            x = y[:n]
            q = b + y[iq]
            F = Cm * q * q if on else 0.0
            f = Mg - F
            D = gap + Cg @ x - y[iz]
            Dp = CA @ x + CB * f - y[iv]
            out = np.empty(n + 3)
            out[:n] = A @ x + B * f
            out[iz] = y[iv]
            out[iv] = -f / M
            if on:
                U = Kp * (D - gap) + Kd * Dp + Uss
                if U > Umax:
                    U = Umax
                elif U < -Umax:
                    U = -Umax
                out[iq] = (U - R * q * D) / two_c
            else:
                out[iq] = 0.0
            return out

        def jac(t: float, y: Float, on: bool) -> Float:
            J = np.zeros((n + 3, n + 3))
            J[:n, :n] = A
            J[iz, iv] = 1.0
            if not on:
                return J
            x = y[:n]
            q = b + y[iq]
            dfq = -2.0 * Cm * q
            J[:n, iq] = B * dfq
            J[iv, iq] = -dfq / M
            D = gap + Cg @ x - y[iz]
            Dp = CA @ x + CB * (Mg - Cm * q * q) - y[iv]
            U = Kp * (D - gap) + Kd * Dp + Uss
            k = 0.0 if abs(U) > Umax else 1.0
            J[iq, :n] = (k * (Kp * Cg + Kd * CA) - R * q * Cg) / two_c
            J[iq, iz] = (-k * Kp + R * q) / two_c
            J[iq, iv] = -k * Kd / two_c
            J[iq, iq] = (k * Kd * CB * dfq - R * D) / two_c
            return J

        self.rhs = rhs
        """``dy/dt`` in mode ``on`` (current flowing) or off (current at zero)."""
        self.jac = jac
        """Analytic Jacobian ``d rhs / d y`` (``dU = 0`` while the voltage limit is active)."""

    def gap(self, y: Float) -> float:
        return float(self.plant.gap + self.guideway.C @ y[: self.n] - y[self.iz])

    def gap_rate(self, y: Float, on: bool) -> float:
        p, g = self.plant, self.guideway
        F = p.C * (p.b + y[self.iq]) ** 2 if on else 0.0
        return float(g.CA @ y[: self.n] + self._CB * (p.weight - F) - y[self.iv])

    def voltage_off(self, y: Float) -> float:
        """The controller's voltage (before the limit, whose sign it keeps) with zero current."""
        p = self.plant
        return p.Kp * (self.gap(y) - p.gap) + p.Kd * self.gap_rate(y, False) + p.U_ss

    def initial_state(self, initial: InitialState) -> tuple[Float, bool]:
        p = self.plant
        y = np.zeros(self.size)
        y[self.iz] = -initial.gap_offset
        y[self.iv] = initial.velocity_offset
        q0 = (p.I_ss + initial.current_offset) / (p.gap + initial.gap_offset)
        y[self.iq] = q0 - p.b
        return y, bool(q0 > 0 or self.voltage_off(y) > 0)

    def linearisation(self) -> Float:
        """The Jacobian at the equilibrium (current on): its eigenvalues are the linear model's."""
        return self.jac(0.0, np.zeros(self.size), True)

    def outputs(self, Y: Float, on: NDArray[np.bool_]) -> dict[str, Float]:
        """Physical time series from states ``Y`` (``size x T``) and the mode of each sample."""
        p, g = self.plant, self.guideway
        n = self.n
        x = Y[:n]
        q = np.where(on, p.b + Y[self.iq], 0.0)
        F = p.C * q * q
        # row sums, not BLAS products: dgemv's summation order depends on memory
        # alignment, and stored results must not change between equal runs
        w = (g.C[:, None] * x).sum(axis=0) if n else np.zeros(Y.shape[1])
        D = p.gap + w - Y[self.iz]
        rate = (g.CA[:, None] * x).sum(axis=0) if n else 0.0
        Dp = rate + g.direct_derivative * (p.weight - F) - Y[self.iv]
        return {"gap": D, "gap_rate": Dp, "u": p.u_ss + Y[self.iz], "w0": p.w0_ss + w,
                "current": q * D, "voltage": p.voltage(D, Dp), "force": F}


def simulate_fast(
    plant: Plant,
    guideway: StateSpaceGuideway,
    initial: InitialState,
    duration: float,
    options: FastOptions | None = None,
) -> Trajectory:
    """Integrate :class:`FastSystem` with ``solve_ivp`` and events (module docstring).

    The current switches off at the event ``q = 0`` (decreasing) and on again
    at ``U = 0`` (increasing); collision (``Delta = 0``) and ``Delta = max_gap``
    stop the run.  ``options.atol`` is the absolute tolerance on displacements
    (m), ``100 atol`` on the velocity and ``atol b / Delta_ss`` on ``q``.
    """
    from scipy.integrate import solve_ivp

    opts = options or FastOptions()
    output_step, rtol, atol, max_gap, method = (opts.output_step, opts.rtol, opts.atol,
                                                opts.max_gap, opts.method)
    initial.check(plant)
    sysm = FastSystem(plant, guideway)
    b = plant.b
    gmax = resolve_max_gap(plant, max_gap)
    iq = sysm.iq

    def ev_current_zero(t: float, y: Float, on: bool) -> float:
        return b + y[iq]

    def ev_voltage_up(t: float, y: Float, on: bool) -> float:
        return sysm.voltage_off(y)

    def ev_collision(t: float, y: Float, on: bool) -> float:
        return sysm.gap(y)

    def ev_lost(t: float, y: Float, on: bool) -> float:
        return sysm.gap(y) - gmax

    ev_current_zero.terminal, ev_current_zero.direction = True, -1  # type: ignore[attr-defined]
    ev_voltage_up.terminal, ev_voltage_up.direction = True, 1  # type: ignore[attr-defined]
    ev_collision.terminal, ev_collision.direction = True, -1  # type: ignore[attr-defined]
    ev_lost.terminal, ev_lost.direction = True, 1  # type: ignore[attr-defined]

    y, on = sysm.initial_state(initial)
    atol_v = np.full(sysm.size, atol)
    atol_v[sysm.iv] = 100.0 * atol
    atol_v[iq] = atol * b / plant.gap

    t_out = output_times(duration, output_step)
    ts: list[Float] = []
    ys: list[Float] = []
    modes: list[NDArray[np.bool_]] = []
    t0 = 0.0
    stop: str | None = None
    stop_time = impact = math.nan
    off_start: list[float] = [] if on else [0.0]
    off_end: list[float] = []
    nfev = njev = segments = tiny = 0
    wall = _time.perf_counter()
    while True:
        sel = t_out[t_out > t0] if segments else t_out
        events = [ev_current_zero if on else ev_voltage_up, ev_collision, ev_lost]
        sol = solve_ivp(sysm.rhs, (t0, duration), y, method=method, t_eval=sel, events=events,
                        rtol=rtol, atol=atol_v, jac=sysm.jac, args=(on,))
        segments += 1
        nfev += sol.nfev
        njev += getattr(sol, "njev", 0)
        if sol.status == -1:
            raise SimulationError(f"the ODE integrator failed at t = {t0:.6g} s: {sol.message}")
        ts.append(sol.t)
        ys.append(sol.y)
        modes.append(np.full(sol.t.size, on))
        if sol.status == 0:
            break
        k = int(np.argmin([te[0] if len(te) else np.inf for te in sol.t_events]))
        te = float(sol.t_events[k][0])
        ye = np.array(sol.y_events[k][0])
        if k > 0:  # collision or lost vehicle: stop, with the event as the last sample
            stop = "collision" if k == 1 else "lost"
            stop_time = te
            impact = -sysm.gap_rate(ye, on) if k == 1 else math.nan
            ts.append(np.array([te]))
            ys.append(ye[:, None])
            modes.append(np.array([on]))
            break
        tiny = tiny + 1 if te - t0 < 1e-9 else 0
        if tiny > 50:
            raise SimulationError(f"the current switches on and off without end at t = {te:.6g} s")
        t0, y = te, ye
        y[iq] = -b  # the current sits exactly at zero at a switch
        if on:
            if sysm.voltage_off(y) >= 0:  # touches zero with U >= 0: it does not reverse
                continue
            off_start.append(te)
        else:
            off_end.append(te)
        on = not on
    wall = _time.perf_counter() - wall

    out = sysm.outputs(np.concatenate(ys, axis=1), np.concatenate(modes))
    if len(off_end) < len(off_start):
        off_end.append(math.nan)
    return Trajectory(
        time=np.concatenate(ts), gap=out["gap"], gap_rate=out["gap_rate"], u=out["u"], w0=out["w0"],
        current=out["current"], voltage=out["voltage"], force=out["force"], stop=stop,
        stop_time=stop_time, impact_speed=impact,
        current_off=np.column_stack([off_start, off_end]) if off_start else np.zeros((0, 2)),
        stats={"nfev": int(nfev), "njev": int(njev), "segments": segments,
               "wall_time": wall, "method": method},
    )


def automatic_band(guideway: Guideway, v: float, plant: Plant) -> float:
    """Default fit band (rad/s): 10 x the guideway's feature frequency, >= 20 x the vehicle's, >= 1000.

    The vehicle's frequency is the largest root modulus of the rigid-guideway
    cubic ``M s^3 + M a s^2 + b Kd s + b (Kp - Kp_min)``.
    """
    from ..rational import feature_frequency

    a = plant.gap * plant.R / (2.0 * plant.C)
    kp_min = plant.R * plant.b
    roots = np.roots([plant.M, plant.M * a, plant.b * plant.Kd, plant.b * (plant.Kp - kp_min)])
    w_vehicle = float(np.abs(roots).max())
    return float(max(10.0 * feature_frequency(guideway, v), 20.0 * w_vehicle, 1000.0))


def solve(plant: Plant, guideway: Guideway, initial: InitialState, duration: float,
          options: FastOptions) -> Trajectory:
    """Fit ``guideway`` at ``plant.v`` (band :func:`automatic_band` unless given), then integrate."""
    from ..rational import state_space_guideway

    band = options.fit_band if options.fit_band is not None else automatic_band(guideway, plant.v, plant)
    fit = state_space_guideway(guideway, plant.v, band, options.fit_tolerance)
    traj = simulate_fast(plant, fit.model, initial, duration, options)
    traj.fit = fit
    return traj
