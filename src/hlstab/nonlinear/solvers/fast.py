"""The fast solver: the whole model as one stiff ODE with a rational guideway (docs/model.md sections 2, 8).

The guideway's receptance ``G0hat(s; v)`` is replaced by a validated stable
rational fit (`hlstab.nonlinear.rational`) realised as a linear state
space ``(A, B, C)``; with the vehicle, the magnet and the controller of
`hlstab.nonlinear.plant` the whole model is one ODE, the right-hand side
of `FastSystem` (its docstring is the one statement of the state vector
and the equations; the batched integrator `hlstab.nonlinear.batch`
mirrors it).  `simulate_fast` integrates it with
``scipy.integrate.solve_ivp`` (LSODA with the analytic Jacobian: the fit's fast
real poles make it stiff) with events for the current switching off and on,
the collision and a lost vehicle.  `solve` is the registry's entry
(`hlstab.nonlinear.solvers`): it fits the guideway, then integrates.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..plant import (
    Float,
    InitialState,
    Plant,
    SimulationError,
    Trajectory,
    output_times,
    require_finite,
    resolve_max_gap,
)

if TYPE_CHECKING:
    from ...model.guideway import Guideway
    from ..rational import StateSpaceGuideway

__all__ = [
    "FastOptions",
    "FastSystem",
    "automatic_band",
    "check_options",
    "evaluation_budget",
    "simulate_fast",
    "solve",
]


@dataclass(frozen=True)
class FastOptions:
    """Settings of the fast solver (SI).

    ``output_step``: spacing of the samples (s); ``rtol``, ``atol``: the
    integrator's tolerances (``atol`` on displacements, m); ``max_gap``: the
    gap above which the vehicle is lost (``None``: 20 x the nominal gap);
    ``method``: the ``solve_ivp`` integrator; ``fit_band`` (rad/s, ``None``:
    `automatic_band`) and ``fit_tolerance``: the rational fit's band and
    error bound; ``max_evaluations``: the work budget (``None``:
    `evaluation_budget`).
    """

    output_step: float = 1e-3
    rtol: float = 1e-8
    atol: float = 1e-11
    max_gap: float | None = None
    method: str = "LSODA"
    fit_band: float | None = None
    fit_tolerance: float = 1e-4
    max_evaluations: int | None = None


class FastSystem:
    """The whole model as one ODE with a state-space guideway: the fast solver's equations.

    This docstring is the one statement of the fast model (docs/model.md section 2
    for the vehicle, magnet and controller, section 8 for the guideway
    convolution, here realised by the state space ``G0hat(s) = C (sI - A)^-1 B``
    of `hlstab.nonlinear.rational.StateSpaceGuideway`); the batched
    integrator `hlstab.nonlinear.batch` mirrors it.

    State (``n`` guideway states, size ``n + 3``), every entry a deviation from
    the steady state at the speed ``v`` (docs/model.md section 4):

        y = [x (n guideway states), z = u - u_ss (m), u' (m/s), q - b (A/m)]
        index   0 .. n-1            iz = n          iv = n+1   iq = n+2

    with ``q = I / Delta`` (A/m) and ``b = I_ss / Delta_ss = sqrt(M g / C_m)``.
    Equations, mode ``on`` (current flowing):

        F     = C_m q^2                        magnet force (N)
        f     = M g - F                        force on the guideway, down positive
        x'    = A x + B f                      guideway; w0 = w0_ss + C x
        z'    = u'
        u''   = -f / M = (F - M g) / M         vehicle, up positive
        Delta = Delta_ss + C x - z             air gap
        Delta'= C A x + C B f - u'             (C B = guideway.direct_derivative)
        U     = Kp (Delta - Delta_ss) + Kd Delta' + U_ss,  clipped to |U| <= U_max
        q'    = (U - R q Delta) / (2 C_m)      flux linkage L I = 2 C_m q (Kirchhoff)

    Mode off (current at zero, the unidirectional power stage): ``F = 0`` and
    ``q' = 0``.  ``y = 0`` in mode on is the equilibrium.  The Jacobian is
    analytic, with ``dU = 0`` while the voltage limit is active.  The switching
    events (`_Events`): off at ``q = 0`` (decreasing), on again at ``U = 0``
    (increasing, evaluated with zero current: `voltage_off`); collision at
    ``Delta = 0``; lost at ``Delta = max_gap``.

    Deterministic arithmetic: ``A x``, ``C x`` and ``C A x`` come from one
    ``einsum`` over the stacked matrix ``[A; C; CA]`` (numpy's own loop, a
    summation order fixed by the shapes), not from BLAS products whose order
    can depend on the thread count, the CPU kernel or the memory alignment;
    the outputs use row sums (`outputs`).
    """

    def __init__(self, plant: Plant, guideway: StateSpaceGuideway) -> None:
        self.plant = plant
        self.guideway = guideway
        self.n = n = guideway.n_states
        self.size = n + 3
        self.iz, self.iv, self.iq = n, n + 1, n + 2
        self._CB = guideway.direct_derivative
        # [A; C; CA] stacked ((n + 2) x n): one einsum gives A x, C x and C A x
        self._G = np.ascontiguousarray(np.vstack([guideway.A.reshape(n, n), guideway.C.reshape(1, n),
                                                  guideway.CA.reshape(1, n)]))
        self._G_out = self._G[n:]  # [C; CA]
        self.rhs = self._make_rhs()
        """``dy/dt`` in mode ``on`` (current flowing) or off (current at zero)."""
        self.jac = self._make_jac()
        """Analytic Jacobian ``d rhs / d y`` (``dU = 0`` while the voltage limit is active)."""

    def _make_rhs(self) -> Callable[[float, Float, bool], Float]:
        # plain floats and arrays bound once: the right-hand side is the hot path
        n, iz, iv, iq, G, B, CB = self.n, self.iz, self.iv, self.iq, self._G, self.guideway.B, self._CB
        p = self.plant
        M, Cm, R, gap, Kp, Kd, Uss, Umax = p.M, p.C, p.R, p.gap, p.Kp, p.Kd, p.U_ss, p.U_max
        Mg, b, two_c = p.weight, p.b, 2.0 * p.C

        def rhs(t: float, y: Float, on: bool) -> Float:
            x = y[:n]
            q = b + y[iq]
            F = Cm * q * q if on else 0.0
            f = Mg - F
            r = np.einsum("ij,j->i", G, x)
            D = gap + r[n] - y[iz]
            Dp = r[n + 1] + CB * f - y[iv]
            out = np.empty(n + 3)
            out[:n] = r[:n] + B * f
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

        return rhs

    def _make_jac(self) -> Callable[[float, Float, bool], Float]:
        n, iz, iv, iq, G_out, CB = self.n, self.iz, self.iv, self.iq, self._G_out, self._CB
        A, B, Cg, CA = self.guideway.A, self.guideway.B, self.guideway.C, self.guideway.CA
        p = self.plant
        M, Cm, R, gap, Kp, Kd, Uss, Umax = p.M, p.C, p.R, p.gap, p.Kp, p.Kd, p.U_ss, p.U_max
        Mg, b, two_c = p.weight, p.b, 2.0 * p.C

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
            r = np.einsum("ij,j->i", G_out, x)
            D = gap + r[0] - y[iz]
            Dp = r[1] + CB * (Mg - Cm * q * q) - y[iv]
            U = Kp * (D - gap) + Kd * Dp + Uss
            k = 0.0 if abs(U) > Umax else 1.0
            J[iq, :n] = (k * (Kp * Cg + Kd * CA) - R * q * Cg) / two_c
            J[iq, iz] = (-k * Kp + R * q) / two_c
            J[iq, iv] = -k * Kd / two_c
            J[iq, iq] = (k * Kd * CB * dfq - R * D) / two_c
            return J

        return jac

    def gap(self, y: Float) -> float:
        """``Delta`` (m) of the state ``y``."""
        w = np.einsum("i,i->", self._G_out[0], y[: self.n])
        return float(self.plant.gap + w - y[self.iz])

    def gap_rate(self, y: Float, on: bool) -> float:
        """``Delta'`` (m/s) of the state ``y`` in mode ``on``."""
        p = self.plant
        F = p.C * (p.b + y[self.iq]) ** 2 if on else 0.0
        rate = np.einsum("i,i->", self._G_out[1], y[: self.n])
        return float(rate + self._CB * (p.weight - F) - y[self.iv])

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


class _Events:
    """The terminal events of one segment (``solve_ivp`` event functions, ``args = (on,)``).

    The current switches off at ``q = 0`` (decreasing; mode on) and on again at
    ``U = 0`` (increasing; mode off); the collision ``Delta = 0`` (decreasing)
    and the lost vehicle ``Delta = max_gap`` (increasing) stop the run.
    """

    def __init__(self, sysm: FastSystem, gmax: float) -> None:
        b, iq = sysm.plant.b, sysm.iq

        def current_zero(t: float, y: Float, on: bool) -> float:
            return float(b + y[iq])

        def voltage_up(t: float, y: Float, on: bool) -> float:
            return sysm.voltage_off(y)

        def collision(t: float, y: Float, on: bool) -> float:
            return sysm.gap(y)

        def lost(t: float, y: Float, on: bool) -> float:
            return sysm.gap(y) - gmax

        for fun, direction in ((current_zero, -1), (voltage_up, 1), (collision, -1), (lost, 1)):
            fun.terminal, fun.direction = True, direction  # type: ignore[attr-defined]
        self.on = [current_zero, collision, lost]
        self.off = [voltage_up, collision, lost]


class _Budget(Exception):
    """Raised inside the right-hand side when the evaluation budget is spent."""

    def __init__(self, t: float) -> None:
        super().__init__(t)
        self.t = t


#: calls in a row at one time after which the integrator counts as stalled (its step underflowed)
STALL_CALLS = 5000


def evaluation_budget(duration: float) -> int:
    """Default cap on right-hand-side evaluations: ``200,000 + 20,000`` per simulated second.

    The published limit cycle needs about 2,800 per second; the cap stops
    tolerances so tight that the integrator would run without end.
    """
    return int(200_000 + 20_000 * min(duration, 1e9))


@dataclass
class _Run:
    """The state of one integration: the samples so far, the mode and the switching record."""

    sysm: FastSystem
    on: bool
    ts: list[Float] = field(default_factory=list)
    ys: list[Float] = field(default_factory=list)
    modes: list[NDArray[np.bool_]] = field(default_factory=list)
    off_start: list[float] = field(default_factory=list)
    off_end: list[float] = field(default_factory=list)
    stop: str | None = None
    stop_time: float = math.nan
    impact: float = math.nan

    def add(self, t: Any, y: Any) -> None:
        """Append samples (``solve_ivp`` gives plain lists when no output time fell in a segment)."""
        t = np.asarray(t, dtype=float).reshape(-1)
        self.ts.append(t)
        self.ys.append(np.asarray(y, dtype=float).reshape(self.sysm.size, t.size))
        self.modes.append(np.full(t.size, self.on))

    def event(self, k: int, te: float, ye: Float) -> bool:
        """Handle the first event of a segment; ``True`` when it stops the run."""
        if k > 0:  # collision or lost vehicle: stop, with the event as the last sample
            self.stop = "collision" if k == 1 else "lost"
            self.stop_time = te
            self.impact = -self.sysm.gap_rate(ye, self.on) if k == 1 else math.nan
            self.add([te], ye[:, None])
            return True
        ye[self.sysm.iq] = -self.sysm.plant.b  # the current sits exactly at zero at a switch
        if self.on:
            if self.sysm.voltage_off(ye) >= 0:  # touches zero with U >= 0: it does not reverse
                return False
            self.off_start.append(te)
        else:
            self.off_end.append(te)
        self.on = not self.on
        return False

    def trajectory(self, stats: dict[str, Any]) -> Trajectory:
        out = self.sysm.outputs(np.concatenate(self.ys, axis=1), np.concatenate(self.modes))
        off_end = self.off_end + [math.nan] * (len(self.off_start) - len(self.off_end))
        return Trajectory(
            time=np.concatenate(self.ts), gap=out["gap"], gap_rate=out["gap_rate"], u=out["u"],
            w0=out["w0"], current=out["current"], voltage=out["voltage"], force=out["force"],
            stop=self.stop, stop_time=self.stop_time, impact_speed=self.impact,
            current_off=(np.column_stack([self.off_start, off_end]) if self.off_start
                         else np.zeros((0, 2))),
            stats=stats,
        )


def _tolerances(sysm: FastSystem, atol: float) -> Float:
    """Absolute tolerances per state: ``atol`` (m), ``100 atol`` (m/s), ``atol b / Delta_ss`` (A/m)."""
    atol_v = np.full(sysm.size, atol)
    atol_v[sysm.iv] = 100.0 * atol
    atol_v[sysm.iq] = atol * sysm.plant.b / sysm.plant.gap
    return atol_v


def _counted(sysm: FastSystem, budget: int) -> tuple[Any, Any, list[int]]:
    """``rhs`` and ``jac`` that count their calls and raise `_Budget` past ``budget``
    (or past `STALL_CALLS` calls in a row at one time: a step that no longer advances)."""
    rhs, jac = sysm.rhs, sysm.jac
    calls = [0]
    last = [math.nan, 0]  # the time of the last call and how many calls in a row had it

    def rhs_counted(t: float, y: Float, on: bool) -> Float:
        calls[0] += 1
        if t == last[0]:
            last[1] += 1
        else:
            last[0], last[1] = t, 0
        if calls[0] > budget or last[1] > STALL_CALLS:
            raise _Budget(t)
        return rhs(t, y, on)

    def jac_counted(t: float, y: Float, on: bool) -> Float:
        calls[0] += 1
        return jac(t, y, on)

    return rhs_counted, jac_counted, calls


def check_options(duration: float, options: FastOptions) -> None:
    """Refuse settings that are not finite and positive (a `SimulationError` naming them)."""
    checks = (("duration", duration), ("output_step", options.output_step),
              ("rtol", options.rtol), ("atol", options.atol))
    for name, value in checks:
        if not (math.isfinite(value) and value > 0):
            raise SimulationError(f"{name} = {value!r}: must be a finite number > 0", parameter=name)
    if options.rtol >= 1:
        raise SimulationError(f"rtol = {options.rtol!r}: must be below 1", parameter="rtol")
    if options.max_evaluations is not None and options.max_evaluations < 1:
        raise SimulationError(f"max_evaluations = {options.max_evaluations!r}: must be >= 1",
                              parameter="max_evaluations")


def simulate_fast(
    plant: Plant,
    guideway: StateSpaceGuideway,
    initial: InitialState,
    duration: float,
    options: FastOptions | None = None,
) -> Trajectory:
    """Integrate `FastSystem` with ``solve_ivp`` and events (`_Events`).

    Segment by segment between the current's switching events; collision and
    a lost vehicle stop the run, with the event as the last sample.
    ``options.atol`` is the absolute tolerance on displacements (m), ``100
    atol`` on the velocity and ``atol b / Delta_ss`` on ``q``.  The work is
    bounded: past ``options.max_evaluations`` right-hand-side and Jacobian
    evaluations (default `evaluation_budget`) the run ends with a
    `SimulationError` naming ``atol``.
    """
    from scipy.integrate import solve_ivp

    opts = options or FastOptions()
    check_options(duration, opts)
    initial.check(plant, opts.max_gap)
    sysm = FastSystem(plant, guideway)
    events = _Events(sysm, resolve_max_gap(plant, opts.max_gap))
    budget = opts.max_evaluations or evaluation_budget(duration)
    rhs, jac, calls = _counted(sysm, budget)
    atol_v = _tolerances(sysm, opts.atol)
    y, on = sysm.initial_state(initial)
    run = _Run(sysm, on, off_start=[] if on else [0.0])
    t_out = output_times(duration, opts.output_step)
    t0 = 0.0
    nfev = njev = segments = tiny = 0
    wall = _time.perf_counter()
    while True:
        sel = t_out[t_out > t0] if segments else t_out
        try:
            sol = solve_ivp(rhs, (t0, duration), y, method=opts.method, t_eval=sel,
                            events=events.on if run.on else events.off, rtol=opts.rtol, atol=atol_v,
                            jac=jac, args=(run.on,))
        except _Budget as exc:
            raise SimulationError(
                f"atol = {opts.atol:g} (rtol = {opts.rtol:g}): the integrator stalled or spent its "
                f"budget of {budget} evaluations by t = {exc.t:.6g} s of {duration:g} s; the "
                "tolerances are too tight for this case", parameter="atol") from None
        segments += 1
        nfev += sol.nfev
        njev += getattr(sol, "njev", 0)
        if sol.status == -1:
            raise SimulationError(f"the ODE integrator failed at t = {t0:.6g} s: {sol.message}")
        run.add(sol.t, sol.y)
        if sol.status == 0:
            break
        k = int(np.argmin([te[0] if len(te) else np.inf for te in sol.t_events]))
        te = float(sol.t_events[k][0])
        ye = np.array(sol.y_events[k][0], dtype=float)
        if run.event(k, te, ye):
            break
        tiny = tiny + 1 if te - t0 < 1e-9 else 0
        if tiny > 50:
            raise SimulationError(f"the current switches on and off without end at t = {te:.6g} s")
        t0, y = te, ye
    wall = _time.perf_counter() - wall
    return run.trajectory({"nfev": int(nfev), "njev": int(njev), "segments": segments,
                           "wall_time": wall, "method": opts.method, "evaluations": calls[0]})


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
    """Fit ``guideway`` at ``plant.v`` (band `automatic_band` unless given), then integrate."""
    from ..rational import state_space_guideway

    require_finite("v", plant.v, 0.0)
    check_options(duration, options)
    band = options.fit_band if options.fit_band is not None else automatic_band(guideway, plant.v, plant)
    fit = state_space_guideway(guideway, plant.v, band, options.fit_tolerance)
    traj = simulate_fast(plant, fit.model, initial, duration, options)
    traj.fit = fit
    return traj
