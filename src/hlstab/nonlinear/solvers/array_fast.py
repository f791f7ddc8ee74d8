"""The fast solver with ``N`` magnets: one stiff ODE with the common-pole state-space
guideway (docs/model.md sections 2, 8 and 14).

`ArraySystem` states the model (its docstring); `simulate_array_fast` integrates it with
``scipy.integrate.solve_ivp`` (LSODA, analytic Jacobian) segment by segment between the
events of every magnet: its current switching off at ``q_n = 0`` and on again at ``U_n =
0``, the collision ``Delta_n = 0`` and the lost vehicle ``Delta_n = max_gap``, either of
which stops the run and names the magnet.  One magnet is `hlstab.nonlinear.solvers.fast`
(the runs dispatch there: its files stay bit for bit).
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..array_plant import ArrayPlant, ArrayTrajectory, body_offsets, offsets_of
from ..plant import Float, InitialState, SimulationError
from .fast import STALL_CALLS, FastOptions, check_options, evaluation_budget

if TYPE_CHECKING:
    from ..array_rational import StateSpaceArray

__all__ = ["ArraySystem", "array_band", "simulate_array_fast", "solve_array_fast"]

Bools = NDArray[np.bool_]


class ArraySystem:
    """``N`` magnets, the body and the guideway ``(A, B, C)`` of
    `hlstab.nonlinear.array_rational.StateSpaceArray` as one ODE.

    State (``n`` guideway states, ``nb`` body coordinates), deviations from the steady state:

        y = [x (n), q (nb), q' (nb), c = q_I - b (N)]

    with ``q_I,n = I_n / Delta_n`` and ``b_n = sqrt(F_ss,n / C_m)``.  With ``on_n`` the mode
    of magnet ``n`` (current flowing):

        F_n    = C_m q_I,n^2 (on_n), 0 (off)     magnet forces
        f      = F_ss - F                        forces on the beam, down positive
        x'     = A x + B f                       guideway: w = w_ss + C x
        q''    = diag(w) B_b^T (F - F_ss)        body (modules: N masses M/N; rigid: z, theta)
        Delta  = Delta_ss + C x - B_b q          gaps
        Delta' = C A x + C B f - B_b q'
        U_n    = Kp (Delta_n - Delta_ss) + Kd Delta_n' + U_ss,n   (clipped to U_max)
        q_I,n' = (U_n - R q_I,n Delta_n) / (2 C_m)  (on_n), 0 (off)
    """

    def __init__(self, plant: ArrayPlant, guideway: StateSpaceArray) -> None:
        if guideway.n_magnets != plant.n:
            raise ValueError("the guideway and the plant have different numbers of magnets")
        self.plant = plant
        self.guideway = guideway
        self.n = n = guideway.n_states
        self.N = N = plant.n
        self.nb = nb = plant.body_B.shape[1]
        self.size = n + 2 * nb + N
        self.sq = slice(n, n + nb)
        self.sp = slice(n + nb, n + 2 * nb)
        self.sc = slice(n + 2 * nb, n + 2 * nb + N)
        # [A; C; CA] stacked: one einsum gives A x, C x, C A x (deterministic order)
        self._G = np.ascontiguousarray(np.vstack([guideway.A.reshape(n, n),
                                                  guideway.C.reshape(N, n),
                                                  guideway.CA.reshape(N, n)]))
        self._Bw = plant.body_B * plant.body_w[None, :]  # rows: the body's response to F_n
        self.rhs = self._make_rhs()
        self.jac = self._make_jac()

    def _make_rhs(self) -> Callable[[float, Float, Bools], Float]:
        n, N, G, Bg, CB = self.n, self.N, self._G, self.guideway.B, self.guideway.CB
        sq, sp, sc = self.sq, self.sp, self.sc
        p = self.plant
        Bb, Bw = p.body_B, self._Bw
        Cm, R, gap, Kp, Kd, Uss, Umax, Fss, b = (p.C, p.R, p.gap, p.Kp, p.Kd, p.U_ss, p.U_max,
                                                 p.forces, p.b)
        limited = math.isfinite(Umax)
        two_c = 2.0 * Cm

        def rhs(t: float, y: Float, on: Bools) -> Float:
            x = y[:n]
            qI = b + y[sc]
            F = np.where(on, Cm * qI * qI, 0.0)
            f = Fss - F
            r = np.einsum("ij,j->i", G, x)
            D = gap + r[n:n + N] - np.einsum("ij,j->i", Bb, y[sq])
            Dp = r[n + N:] + np.einsum("ij,j->i", CB, f) - np.einsum("ij,j->i", Bb, y[sp])
            out = np.empty(self.size)
            out[:n] = r[:n] + np.einsum("ij,j->i", Bg, f)
            out[sq] = y[sp]
            out[sp] = -np.einsum("ji,j->i", Bw, f)
            U = Kp * (D - gap) + Kd * Dp + Uss
            if limited:
                U = np.clip(U, -Umax, Umax)
            out[sc] = np.where(on, (U - R * qI * D) / two_c, 0.0)
            return out

        return rhs

    def _make_jac(self) -> Callable[[float, Float, Bools], Float]:
        n, Bg, CB = self.n, self.guideway.B, self.guideway.CB
        A, Cg, CA = self.guideway.A, self.guideway.C, self.guideway.CA
        sq, sp, sc = self.sq, self.sp, self.sc
        p = self.plant
        Bb, Bw = p.body_B, self._Bw
        Cm, R, gap, Kp, Kd, Uss, Umax, Fss, b = (p.C, p.R, p.gap, p.Kp, p.Kd, p.U_ss, p.U_max,
                                                 p.forces, p.b)
        two_c = 2.0 * Cm

        def jac(t: float, y: Float, on: Bools) -> Float:
            J = np.zeros((self.size, self.size))
            J[:n, :n] = A
            J[sq, sp] = np.eye(self.nb)
            x = y[:n]
            qI = b + y[sc]
            dF = np.where(on, 2.0 * Cm * qI, 0.0)  # dF_n / dc_n
            F = np.where(on, Cm * qI * qI, 0.0)
            J[:n, sc] = -Bg * dF[None, :]
            J[sp, sc] = Bw.T * dF[None, :]
            D = gap + Cg @ x - Bb @ y[sq]
            Dp = CA @ x + CB @ (Fss - F) - Bb @ y[sp]
            U = Kp * (D - gap) + Kd * Dp + Uss
            k = np.where(np.abs(U) > Umax, 0.0, 1.0)
            rows = np.where(on)[0]
            for i in rows:  # N rows at most (the magnets)
                J[sc.start + i, :n] = (k[i] * (Kp * Cg[i] + Kd * CA[i]) - R * qI[i] * Cg[i]) / two_c
                J[sc.start + i, sq] = (-k[i] * Kp + R * qI[i]) * Bb[i] / two_c
                J[sc.start + i, sp] = -k[i] * Kd * Bb[i] / two_c
                row = -k[i] * Kd * CB[i] * dF / two_c
                row[i] -= R * D[i] / two_c
                J[sc.start + i, sc] = row
            return J

        return jac

    def gaps(self, y: Float) -> Float:
        """``Delta_n`` (m) of the state ``y``."""
        w = np.einsum("ij,j->i", self._G[self.n:self.n + self.N], y[:self.n])
        return self.plant.gap + w - np.einsum("ij,j->i", self.plant.body_B, y[self.sq])

    def gap_rates(self, y: Float, on: Bools) -> Float:
        p = self.plant
        qI = p.b + y[self.sc]
        F = np.where(on, p.C * qI * qI, 0.0)
        rate = np.einsum("ij,j->i", self._G[self.n + self.N:], y[:self.n])
        return rate + self.guideway.CB @ (p.forces - F) - p.body_B @ y[self.sp]

    def voltages_off(self, y: Float, on: Bools) -> Float:
        """Each controller's voltage (before the limit) with that magnet's current at zero
        (the others as they are)."""
        p = self.plant
        qI = p.b + y[self.sc]
        F = np.where(on, p.C * qI * qI, 0.0)
        rates = self.gap_rates(y, on) + np.diag(self.guideway.CB) * F
        return p.Kp * (self.gaps(y) - p.gap) + p.Kd * rates + p.U_ss

    def initial_state(self, initial: InitialState) -> tuple[Float, Bools]:
        """The state at ``t = 0`` (beam at rest in its steady state) and every magnet's mode."""
        p = self.plant
        d = offsets_of(initial, self.N)
        y = np.zeros(self.size)
        y[self.sq] = body_offsets(p, d)
        # the velocity offset is a heave of the whole vehicle (every magnet up)
        y[self.sp] = body_offsets(p, -np.full(self.N, initial.velocity_offset))
        q0 = (p.I_ss + initial.current_offset) / (p.gap + d)
        y[self.sc] = q0 - p.b
        on = q0 > 0
        on = on | (self.voltages_off(y, on) > 0)
        return y, on

    def linearisation(self) -> Float:
        """The Jacobian at the equilibrium (every current on)."""
        return self.jac(0.0, np.zeros(self.size), np.ones(self.N, dtype=bool))

    def outputs(self, Y: Float, on: Bools) -> dict[str, Float]:
        """Per-magnet series ``T x N`` from the states ``Y`` (``size x T``) and modes ``on``
        (``T x N``)."""
        p, g = self.plant, self.guideway
        n = self.n
        x = Y[:n]
        qI = np.where(on, p.b[None, :] + Y[self.sc].T, 0.0)
        F = p.C * qI * qI
        w = (g.C[:, :, None] * x[None]).sum(axis=1).T if n else np.zeros((Y.shape[1], self.N))
        rate = (g.CA[:, :, None] * x[None]).sum(axis=1).T if n else 0.0
        uq = (p.body_B[:, :, None] * Y[self.sq][None]).sum(axis=1).T
        vq = (p.body_B[:, :, None] * Y[self.sp][None]).sum(axis=1).T
        D = p.gap + w - uq
        f = p.forces[None, :] - F
        Dp = rate + (g.CB[None, :, :] * f[:, None, :]).sum(axis=2) - vq
        return {"gap": D, "gap_rate": Dp, "u": p.u_ss[None, :] + uq, "w0": p.w_ss[None, :] + w,
                "current": qI * D, "voltage": p.voltage(D, Dp), "force": F}


class _Spent(Exception):
    def __init__(self, t: float) -> None:
        super().__init__(t)
        self.t = t


def _events(sysm: ArraySystem, on: Bools, gmax: float) -> tuple[list[Any], list[tuple[str, int]]]:
    """The terminal events of a segment and what each means: per magnet its current
    switching (off at ``q_I = 0`` when on, on at ``U = 0`` when off), collision and lost."""
    funs: list[Any] = []
    kinds: list[tuple[str, int]] = []
    b, sc = sysm.plant.b, sysm.sc
    for i in range(sysm.N):
        if on[i]:
            def ev(t: float, y: Float, on: Bools, i: int = i) -> float:
                return float(b[i] + y[sc][i])
            ev.direction = -1  # type: ignore[attr-defined]
            kinds.append(("off", i))
        else:
            def ev(t: float, y: Float, on: Bools, i: int = i) -> float:
                return float(sysm.voltages_off(y, on)[i])
            ev.direction = 1  # type: ignore[attr-defined]
            kinds.append(("on", i))
        ev.terminal = True  # type: ignore[attr-defined]
        funs.append(ev)

        def hit(t: float, y: Float, on: Bools, i: int = i) -> float:
            return float(sysm.gaps(y)[i])

        def lost(t: float, y: Float, on: Bools, i: int = i) -> float:
            return float(sysm.gaps(y)[i] - gmax)

        for fun, direction, kind in ((hit, -1, "collision"), (lost, 1, "lost")):
            fun.terminal, fun.direction = True, direction  # type: ignore[attr-defined]
            funs.append(fun)
            kinds.append((kind, i))
    return funs, kinds


@dataclass
class _Run:
    """One integration: the samples so far, every magnet's mode and the switching record."""

    sysm: ArraySystem
    on: Bools
    gmax: float
    budget: int
    ts: list[Float] = field(default_factory=list)
    ys: list[Float] = field(default_factory=list)
    modes: list[Bools] = field(default_factory=list)
    off: list[list[float]] = field(default_factory=list)  # [start, end, magnet]
    stop: str | None = None
    stop_time: float = math.nan
    impact: float = math.nan
    stop_magnet: int | None = None
    calls: list[int] = field(default_factory=lambda: [0])
    last: list[float] = field(default_factory=lambda: [math.nan, 0.0])

    def rhs(self, t: float, y: Float, on: Bools) -> Float:
        """``sysm.rhs`` counting its calls: `_Spent` past the budget or a stalled step."""
        self.calls[0] += 1
        if t == self.last[0]:
            self.last[1] += 1
        else:
            self.last[0], self.last[1] = t, 0
        if self.calls[0] > self.budget or self.last[1] > STALL_CALLS:
            raise _Spent(t)
        return self.sysm.rhs(t, y, on)

    def jac(self, t: float, y: Float, on: Bools) -> Float:
        self.calls[0] += 1
        return self.sysm.jac(t, y, on)

    def add(self, t: Any, y: Any) -> None:
        t = np.asarray(t, dtype=float).reshape(-1)
        self.ts.append(t)
        self.ys.append(np.asarray(y, dtype=float).reshape(self.sysm.size, t.size))
        self.modes.append(np.repeat(self.on[None, :], t.size, axis=0))

    def event(self, kind: str, i: int, te: float, ye: Float) -> bool:
        """Handle the first event of a segment (magnet ``i``); ``True`` when it ends the run."""
        if kind in ("collision", "lost"):
            self.stop, self.stop_time, self.stop_magnet = kind, te, i
            if kind == "collision":
                self.impact = float(-self.sysm.gap_rates(ye, self.on)[i])
            self.add([te], ye[:, None])
            return True
        ye[self.sysm.sc.start + i] = -self.sysm.plant.b[i]  # the current sits at zero exactly
        if kind == "off":
            if self.sysm.voltages_off(ye, self.on)[i] < 0:  # U >= 0 at the touch: no reversal
                self.on = self.on.copy()
                self.on[i] = False
                self.off.append([te, math.nan, float(i)])
            return False
        self.on = self.on.copy()
        self.on[i] = True
        for rec in reversed(self.off):
            if int(rec[2]) == i and math.isnan(rec[1]):
                rec[1] = te
                break
        return False

    def trajectory(self, stats: dict[str, Any]) -> ArrayTrajectory:
        out = self.sysm.outputs(np.concatenate(self.ys, axis=1), np.concatenate(self.modes, axis=0))
        off = np.array([[r[0], r[1]] for r in self.off]) if self.off else np.zeros((0, 2))
        who = np.array([int(r[2]) for r in self.off], dtype=np.int64)
        return ArrayTrajectory(
            time=np.concatenate(self.ts), positions=self.sysm.plant.positions.copy(),
            stop=self.stop, stop_time=self.stop_time, impact_speed=self.impact,
            stop_magnet=self.stop_magnet, current_off=off, current_off_magnet=who,
            stats={**stats, "evaluations": self.calls[0]}, **out)


def _tolerances(sysm: ArraySystem, atol: float) -> Float:
    """``atol`` (m) on displacements, ``100 atol`` on velocities, ``atol b / Delta_ss`` on the
    currents' ``q``; a pitch (rad) over the longest arm."""
    plant = sysm.plant
    atol_v = np.full(sysm.size, atol)
    atol_v[sysm.sp] = 100.0 * atol
    if plant.body == "rigid":
        arm = max(float(np.abs(plant.positions).max()), 1.0)
        atol_v[sysm.sq.start + 1] = atol / arm
        atol_v[sysm.sp.start + 1] = 100.0 * atol / arm
    atol_v[sysm.sc] = atol * plant.b / plant.gap
    return atol_v


def simulate_array_fast(
    plant: ArrayPlant,
    guideway: StateSpaceArray,
    initial: InitialState,
    duration: float,
    options: FastOptions | None = None,
) -> ArrayTrajectory:
    """Integrate `ArraySystem` (``solve_ivp``, events per magnet) from ``initial`` (an
    `hlstab.nonlinear.array_plant.ArrayInitialState` for per-magnet offsets).  Tolerances
    and the work budget as the single magnet's (`hlstab.nonlinear.solvers.fast.simulate_fast`)."""
    from scipy.integrate import solve_ivp

    from ..plant import output_times

    opts = options or FastOptions()
    check_options(duration, opts)
    gmax = 20.0 * plant.gap if opts.max_gap is None else float(opts.max_gap)
    plant.check(initial, gmax)
    sysm = ArraySystem(plant, guideway)
    budget = opts.max_evaluations or evaluation_budget(duration)
    atol = _tolerances(sysm, opts.atol)
    y, on = sysm.initial_state(initial)
    run = _Run(sysm, on.copy(), gmax, budget)
    run.off = [[0.0, math.nan, float(i)] for i in np.nonzero(~on)[0]]
    t_out = output_times(duration, opts.output_step)
    t0 = 0.0
    nfev = segments = tiny = 0
    wall = _time.perf_counter()
    while True:
        sel = t_out[t_out > t0] if segments else t_out
        funs, kinds = _events(sysm, run.on, gmax)
        try:
            sol = solve_ivp(run.rhs, (t0, duration), y, method=opts.method, t_eval=sel,
                            events=funs, rtol=opts.rtol, atol=atol, jac=run.jac,
                            args=(run.on.copy(),))
        except _Spent as exc:
            raise SimulationError(
                f"atol = {opts.atol:g} (rtol = {opts.rtol:g}): the integrator stalled or spent its "
                f"budget of {budget} evaluations by t = {exc.t:.6g} s of {duration:g} s; the "
                "tolerances are too tight for this case", parameter="atol") from None
        segments += 1
        nfev += sol.nfev
        if sol.status == -1:
            raise SimulationError(f"the ODE integrator failed at t = {t0:.6g} s: {sol.message}")
        run.add(sol.t, sol.y)
        if sol.status == 0:
            break
        k = int(np.argmin([te[0] if len(te) else np.inf for te in sol.t_events]))
        te = float(sol.t_events[k][0])
        ye = np.array(sol.y_events[k][0], dtype=float)
        if run.event(*kinds[k], te, ye):
            break
        tiny = tiny + 1 if te - t0 < 1e-9 else 0
        if tiny > 50:
            raise SimulationError(f"the current switches on and off without end at t = {te:.6g} s")
        t0, y = te, ye
    wall = _time.perf_counter() - wall
    return run.trajectory({"nfev": int(nfev), "segments": segments, "wall_time": wall,
                           "method": opts.method})


def array_band(guideway: Any, v: float, plant: ArrayPlant) -> float:
    """Default fit band (rad/s) as the single magnet's (`hlstab.nonlinear.solvers.fast.
    automatic_band`): 10 x the guideway's feature frequency, >= 20 x the vehicle's, >= 1000;
    the vehicle's frequency the largest eigenvalue modulus of the magnets and the body on a
    rigid guideway."""
    from ..array_rational import StateSpaceArray
    from ..rational import feature_frequency

    rigid = ArraySystem(plant, StateSpaceArray.empty(plant.n)).linearisation()
    w_vehicle = float(np.abs(np.linalg.eigvals(rigid)).max())
    return float(max(10.0 * feature_frequency(guideway, v), 20.0 * w_vehicle, 1000.0))


def solve_array_fast(plant: ArrayPlant, guideway: Any, initial: InitialState, duration: float,
                     options: FastOptions) -> ArrayTrajectory:
    """Fit the matrix ``G(x_n - x_m, s)`` of the model guideway ``guideway`` at ``plant.v``
    (band `array_band` unless given; the beam's cross receptance where it has cuts, every
    magnet on one point otherwise, as `hlstab.model.bridge.magnet_array`), then integrate."""
    from ...model.cross import BeamCross, SharedMass
    from ..array_rational import FitRequest, array_guideway

    check_options(duration, options)
    cross = BeamCross(guideway) if guideway.has_cuts else SharedMass(guideway)
    band = options.fit_band if options.fit_band is not None else array_band(guideway, plant.v, plant)
    x = plant.positions
    fit = array_guideway(cross, x[:, None] - x[None, :], plant.v,
                         FitRequest(band, options.fit_tolerance), guideway)
    traj = simulate_array_fast(plant, fit.model, initial, duration, options)
    traj.fit = fit
    return traj
