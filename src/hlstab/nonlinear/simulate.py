"""Nonlinear time-domain simulation: limit cycles and collisions (MODEL.md sections 2, 4, 8).

The model (MODEL.md section 2), with ``Delta = w0 - u`` the air gap:

    M u''  = F - M g,                 F = C I^2 / Delta^2
    dI/dt  = (Delta / 2C) (U - R I + (2 C I / Delta^2) dDelta/dt)
    U      = Kp (Delta - Delta_ss) + Kd dDelta/dt + U_ss       (optionally |U| <= U_max)
    w0(t)  = w0_ss - int_0^t G0(t - tau) (F(tau) - M g) dtau   (MODEL.md section 8)

from the steady state of section 4 at the speed ``v``, perturbed by the
initial offsets.  Both solvers carry the current through the variable
``q = I / Delta`` (A/m): the current equation is Kirchhoff's law for the flux
linkage ``L I = 2 C q``, so ``2 C q' = U - R q Delta`` and ``F = C q^2``; the force
is a function of the state and stays finite as the gap closes.  Physical limits
(section 8): the power stage is unidirectional, ``I >= 0`` - when ``q`` reaches
0 while ``U < 0`` the current stays at zero (``F = 0``: free fall) until ``U``
turns positive; a gap reaching 0 is a collision, which stops the run and is
reported with its time and impact speed.

* :func:`simulate_fast` (the default): the guideway is a stable rational fit
  (:mod:`hlstab.rational`) realised as a linear state space, so the whole model
  is one ODE, integrated by ``scipy.integrate.solve_ivp`` (LSODA with the
  analytic Jacobian: the fit's fast real poles make it stiff) with events for
  the current switching off and on, the collision and a lost vehicle.
* :func:`simulate_reference`: the published discretised convolution with the
  exact kernel (:mod:`hlstab.kernel`): ``F`` linear inside each step, the
  history part of the convolution (a dot product with the hat weights) and the
  instantaneous part ``W_0 F_n``; the vehicle and the flux by the trapezoidal
  rule (the ``Kd`` term integrated exactly, ``int Kd Delta' dt = Kd (Delta_n -
  Delta_{n-1})``, while ``U`` is inside its limit); the gap from the cubic
  ``Delta^3 - alpha Delta^2 + gamma C I^2 = 0`` (its admissible root: the
  largest, continuous in time), iterated with the current equation.  Second
  order in the step.

:func:`classify` turns a gap history into ``decays | limit_cycle | grows |
collision`` with the final cycle's amplitude and period;
:func:`run_simulation` does everything from a :class:`hlstab.config.Config`
and returns a :class:`SimulationResult` (``.save`` writes the HDF5 file,
``.to_csv`` a table).
"""

from __future__ import annotations

import csv
import functools
import json
import math
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import UserError
from ..model.suspension import MagnetSuspension

if TYPE_CHECKING:
    from ..config.schema import Config
    from ..model.bridge import Model
    from ..model.guideway import Guideway
    from ..nonlinear.kernel import ConvolutionWeights
    from ..nonlinear.rational import RationalFit, StateSpaceGuideway

__all__ = [
    "OUTCOMES",
    "Cycle",
    "FastSystem",
    "InitialState",
    "Plant",
    "SimulationError",
    "SimulationResult",
    "Trajectory",
    "automatic_band",
    "classify",
    "run_simulation",
    "simulate_fast",
    "simulate_reference",
]

Float = NDArray[np.float64]

OUTCOMES = ("decays", "limit_cycle", "grows", "collision")


class SimulationError(UserError):
    """A simulation that cannot be run as configured (one line for the user)."""


# --------------------------------------------------------------------------- model


@dataclass(frozen=True)
class Plant:
    """Vehicle, magnet and controller around the steady state (MODEL.md sections 2, 4), SI.

    ``w0_ss`` and ``u_ss`` are the steady beam deflection and vehicle position
    at the simulated speed; ``U_max = inf`` means no voltage limit.
    """

    M: float
    C: float
    R: float
    gap: float
    g: float
    Kp: float
    Kd: float
    w0_ss: float
    u_ss: float
    U_max: float = math.inf

    @property
    def weight(self) -> float:
        """``M g`` (N)."""
        return self.M * self.g

    @functools.cached_property
    def suspension(self) -> MagnetSuspension:
        """The magnet's steady state and derived constants (one place for their formulas)."""
        return MagnetSuspension(M=self.M, C=self.C, R=self.R, gap=self.gap, g=self.g)

    @property
    def b(self) -> float:
        """``b = I_ss / Delta_ss = sqrt(M g / C)``: the steady value of ``q = I/Delta`` (A/m)."""
        return self.suspension.b

    @property
    def I_ss(self) -> float:
        return self.suspension.I_ss

    @property
    def U_ss(self) -> float:
        return self.suspension.U_ss

    def voltage(self, gap: Any, gap_rate: Any) -> Any:
        """``U = Kp (Delta - Delta_ss) + Kd dDelta/dt + U_ss``, clipped to ``|U| <= U_max`` (V)."""
        U = self.Kp * (np.asarray(gap) - self.gap) + self.Kd * np.asarray(gap_rate) + self.U_ss
        return np.clip(U, -self.U_max, self.U_max) if math.isfinite(self.U_max) else U

    @classmethod
    def from_model(cls, model: Model, Kp: float, Kd: float, v_ratio: float,
                   U_max: float | None = None) -> Plant:
        sus = model.suspension
        ss = model.steady_state(v_ratio)
        return cls(M=sus.M, C=sus.C, R=sus.R, gap=sus.gap, g=sus.g, Kp=float(Kp), Kd=float(Kd),
                   w0_ss=ss.w0_ss, u_ss=ss.u_ss,
                   U_max=math.inf if U_max is None else float(U_max))


@dataclass(frozen=True)
class InitialState:
    """Offsets from the steady state at ``t = 0``; the beam starts at its steady state.

    ``gap_offset`` (m): the vehicle starts ``gap_offset`` lower (larger gap);
    ``velocity_offset`` (m/s): vehicle velocity, up positive; ``current_offset`` (A).
    """

    gap_offset: float = 0.0
    velocity_offset: float = 0.0
    current_offset: float = 0.0

    def check(self, plant: Plant) -> None:
        if plant.gap + self.gap_offset <= 0:
            raise SimulationError(
                f"[simulation] gap_offset = {self.gap_offset:g} m closes the gap "
                f"(nominal {plant.gap:g} m) before the run starts"
            )
        if plant.I_ss + self.current_offset < 0:
            raise SimulationError(
                f"[simulation] current_offset = {self.current_offset:g} A would reverse the current "
                f"(I_ss = {plant.I_ss:.6g} A); the power stage is unidirectional"
            )


@dataclass
class Trajectory:
    """Raw output of a solver, SI: samples plus how and when the run stopped.

    ``stop`` is ``None`` (ran to the end), ``"collision"`` (gap reached 0 at
    ``stop_time`` with closing speed ``impact_speed`` > 0) or ``"lost"`` (gap
    above ``max_gap``).  When the run stopped early the last sample is the
    stop event itself.  ``current_off`` lists the ``[start, end]`` intervals
    with the current at zero (end ``nan`` if it never came back).
    """

    time: Float
    gap: Float
    gap_rate: Float
    u: Float
    w0: Float
    current: Float
    voltage: Float
    force: Float
    stop: str | None = None
    stop_time: float = math.nan
    impact_speed: float = math.nan
    current_off: Float = field(default_factory=lambda: np.zeros((0, 2)))
    stats: dict[str, Any] = field(default_factory=dict)


def _output_times(duration: float, step: float) -> Float:
    n = int(math.floor(duration / step * (1 + 1e-12)))
    return step * np.arange(n + 1)


def _max_gap(plant: Plant, max_gap: float | None) -> float:
    return 20.0 * plant.gap if max_gap is None else float(max_gap)


# --------------------------------------------------------------------------- fast solver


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
    output_step: float,
    rtol: float = 1e-8,
    atol: float = 1e-11,
    max_gap: float | None = None,
    method: str = "LSODA",
) -> Trajectory:
    """Integrate :class:`FastSystem` with ``solve_ivp`` and events (module docstring).

    The current switches off at the event ``q = 0`` (decreasing) and on again
    at ``U = 0`` (increasing); collision (``Delta = 0``) and ``Delta = max_gap``
    stop the run.  ``atol`` is the absolute tolerance on displacements (m),
    ``100 atol`` on the velocity and ``atol b / Delta_ss`` on ``q``.
    """
    from scipy.integrate import solve_ivp

    initial.check(plant)
    sysm = FastSystem(plant, guideway)
    b = plant.b
    gmax = _max_gap(plant, max_gap)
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

    t_out = _output_times(duration, output_step)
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
        time=np.concatenate(ts), **out, stop=stop, stop_time=stop_time, impact_speed=impact,
        current_off=np.column_stack([off_start, off_end]) if off_start else np.zeros((0, 2)),
        stats={"nfev": int(nfev), "njev": int(njev), "segments": segments,
               "wall_time": wall, "method": method},
    )


# --------------------------------------------------------------------------- reference solver


def _admissible_gap(alpha: float, eps: float) -> float:
    """Largest real root of ``D^3 - alpha D^2 + eps = 0`` (``eps >= 0``), or ``nan`` if none > 0.

    The cubic ``f`` is convex for ``D > alpha/3`` with ``f(alpha) = eps >= 0`` and its minimum at
    ``2 alpha/3``; a positive root exists iff ``eps <= 4 alpha^3 / 27``.  Newton from
    the first-order root ``alpha - eps/alpha^2`` converges onto it in a few steps.
    """
    if alpha <= 0.0 or eps > 4.0 * alpha**3 / 27.0:
        return math.nan
    if eps == 0.0:
        return alpha
    D = alpha - eps / (alpha * alpha)  # first-order root, then Newton
    for _ in range(30):
        f = (D - alpha) * D * D + eps
        df = (3.0 * D - 2.0 * alpha) * D
        if df <= 0.0:
            return math.nan
        step = f / df
        D -= step
        if abs(step) <= 1e-15 * D:
            break
    return D


def simulate_reference(
    plant: Plant,
    weights: ConvolutionWeights,
    initial: InitialState,
    duration: float,
    output_step: float,
    max_gap: float | None = None,
) -> Trajectory:
    """The published discretised convolution (MODEL.md section 8) with exact kernel weights.

    ``weights.h`` is the step; ``output_step`` must be a whole number of steps.
    At node ``n``: the history ``H_n = -(F_0 - M g) P_n - sum_{k<n} (F_k - M g) W_{n-k}``
    (one dot product); ``Delta_n = alpha_n - gamma F_n`` with ``gamma = W_0 + h^2/(4M)``
    (beam instantaneous part plus the trapezoidal vehicle); with ``F_n = C I_n^2 /
    Delta_n^2`` that is the cubic ``Delta^3 - alpha Delta^2 + gamma C I^2 = 0``.  The
    current follows from the trapezoidal flux equation, the pair is iterated to
    convergence (the coupling per step is weak: a few iterations).
    """
    initial.check(plant)
    h = weights.h
    stride = output_step / h
    if abs(stride - round(stride)) > 1e-9 * stride:
        raise ValueError("output_step must be a whole number of reference steps")
    stride_i = int(round(stride))
    N = int(math.floor(duration / h * (1 + 1e-12)))
    L = len(weights)
    if not weights.complete and L < N + 1:
        raise ValueError("kernel weights shorter than the run")
    M, Cm, R, gap, g, Kp, Kd = plant.M, plant.C, plant.R, plant.gap, plant.g, plant.Kp, plant.Kd
    Mg, Uss, Umax = plant.weight, plant.U_ss, plant.U_max
    limited = math.isfinite(Umax)
    gmax = _max_gap(plant, max_gap)
    W = weights.W
    dW = weights.dW
    Wr = W[::-1].copy()  # Wr[L-1-m] = W[m]
    dWr = dW[::-1].copy()
    P, dP = weights.P, weights.dP
    W0, dW0 = float(W[0]), float(dW[0])
    gam = W0 + h * h / (4.0 * M)
    two_c = 2.0 * Cm
    hR2 = 0.5 * h * R

    Fd = np.zeros(N + 1)  # F_k - M g
    out_n = np.arange(0, N + 1, stride_i)
    n_out = len(out_n)
    rec = {k: np.zeros(n_out) for k in ("z", "w", "D", "Dp", "I", "F", "U")}

    def clip(U: float) -> float:
        return min(max(U, -Umax), Umax) if limited else U

    # node 0: steady beam (w = w' = 0), displaced vehicle
    z = -initial.gap_offset
    v = initial.velocity_offset
    D = gap + initial.gap_offset
    I = plant.I_ss + initial.current_offset
    q = I / D
    F = Cm * q * q
    Fd[0] = F - Mg
    Dp = -v
    U_raw = Kp * (D - gap) + Kd * Dp + Uss
    off_start: list[float] = [0.0] if I <= 0 else []
    off_end: list[float] = []
    on = I > 0
    stop: str | None = None
    stop_time = impact = math.nan
    j = 0
    w = 0.0

    def record(j: int) -> None:
        rec["z"][j], rec["w"][j], rec["D"][j], rec["Dp"][j] = z, w, D, Dp
        rec["I"][j], rec["F"][j], rec["U"][j] = I, F, clip(U_raw)

    record(0)
    j = 1
    iters = 0
    wall = _time.perf_counter()
    n_last = 0
    for n in range(1, N + 1):
        k0 = max(1, n - L + 1)
        # history: lags m = n - k for k = k0 .. n - 1 -> W[n - k0] ... W[1]
        seg = Fd[k0:n]
        lo = L - 1 - (n - k0)
        # einsum, not np.dot: no BLAS threads spinning between the steps of this loop
        H = -float(np.einsum("i,i->", seg, Wr[lo : L - 1])) if n > k0 else 0.0
        Hp = -float(np.einsum("i,i->", seg, dWr[lo : L - 1])) if n > k0 else 0.0
        if n < L:
            H -= Fd[0] * P[n]
            Hp -= Fd[0] * dP[n]
        z_prev, v_prev, D_prev, q_prev, F_prev, U_prev = z, v, D, q, F, U_raw
        I_prev = q_prev * D_prev
        alpha = gap + H + W0 * Mg - z_prev - h * v_prev - h * h / (4.0 * M) * F_prev + 0.5 * h * h * g
        # fixed point: I -> Delta (cubic) -> F, u', Delta', U -> q (flux) -> I
        I_it = I_prev
        collided = False
        for _ in range(50):
            iters += 1
            D = _admissible_gap(alpha, gam * Cm * I_it * I_it)
            if not D > 0:
                collided = True
                break
            F = Cm * I_it * I_it / (D * D)
            v = v_prev + 0.5 * h / M * (F_prev + F) - h * g
            Dp = Hp - dW0 * (F - Mg) - v
            U_raw = Kp * (D - gap) + Kd * Dp + Uss
            if limited and (abs(U_raw) > Umax or abs(U_prev) > Umax):
                IU = 0.5 * h * (clip(U_prev) + clip(U_raw))
            else:
                IU = 0.5 * h * Kp * (D_prev + D - 2.0 * gap) + Kd * (D - D_prev) + h * Uss
            q = (two_c * q_prev + IU - hR2 * I_prev) / (two_c + hR2 * D)
            if q <= 0.0:
                q = 0.0
            I_new = q * D
            if abs(I_new - I_it) <= 1e-13 * plant.I_ss:
                I_it = I_new
                break
            I_it = I_new
        if collided or not D > 0:
            # contact inside the step: interpolate the gap predicted with the force of t_{n-1}
            D_lin = alpha - gam * F_prev
            frac = min(max(D_prev / max(D_prev - D_lin, 1e-300), 0.0), 1.0)
            stop, stop_time = "collision", (n - 1 + frac) * h
            impact = (D_prev - D_lin) / h
            w += frac * (H - W0 * (F_prev - Mg) - w)  # w: still w_{n-1} here
            z, D, Dp, I, F = gap + w, 0.0, -impact, I_prev, F_prev
            U_raw = Kp * (D - gap) + Kd * Dp + Uss
            n_last = n
            break
        I = I_it
        F = Cm * q * q
        Fd[n] = F - Mg
        v = v_prev + 0.5 * h / M * (F_prev + F) - h * g
        z = z_prev + 0.5 * h * (v_prev + v)
        w = H - W0 * (F - Mg)
        D = gap + w - z
        Dp = Hp - dW0 * (F - Mg) - v
        U_raw = Kp * (D - gap) + Kd * Dp + Uss
        if on and q == 0.0:
            off_start.append(n * h)
            on = False
        elif not on and q > 0.0:
            off_end.append(n * h)
            on = True
        if D > gmax:
            stop, stop_time = "lost", n * h
            n_last = n
            break
        if n % stride_i == 0:
            record(j)
            j += 1
        n_last = n
    wall = _time.perf_counter() - wall
    t = output_step * np.arange(j)  # the same sample times as the fast solver's
    arrays = {k: a[:j] for k, a in rec.items()}
    if stop is not None:  # the stop event is the last sample
        t = np.append(t, stop_time)
        for key, val in (("z", z), ("w", w), ("D", D), ("Dp", Dp), ("I", I), ("F", F),
                         ("U", clip(U_raw))):
            arrays[key] = np.append(arrays[key], val)
    if len(off_end) < len(off_start):
        off_end.append(math.nan)
    return Trajectory(
        time=t, gap=arrays["D"], gap_rate=arrays["Dp"], u=plant.u_ss + arrays["z"],
        w0=plant.w0_ss + arrays["w"], current=arrays["I"], voltage=arrays["U"],
        force=arrays["F"], stop=stop, stop_time=stop_time, impact_speed=impact,
        current_off=np.column_stack([off_start, off_end]) if off_start else np.zeros((0, 2)),
        stats={"steps": n_last, "iterations": iters, "wall_time": wall, "time_step": h,
               "memory_steps": L if weights.complete else n_last + 1},
    )


# --------------------------------------------------------------------------- outcome


@dataclass(frozen=True)
class Cycle:
    """The verdict on a gap history and its final cycle (SI).

    ``amplitude`` is half the gap's peak-to-peak over the final cycle,
    ``period`` its duration (between the last two upward crossings of the mean
    gap of the end of the run), ``mean_gap`` the gap averaged over it;
    ``nan`` when there is no complete cycle.  ``settle_change`` is the relative
    change of the half peak-to-peak between the two last windows compared.
    """

    outcome: str
    amplitude: float
    period: float
    mean_gap: float
    settle_change: float
    window: float


def _half_range(y: Float) -> float:
    return 0.5 * float(y.max() - y.min()) if y.size else math.nan


def classify(time: Float, gap: Float, gap_ss: float, stop: str | None = None,
             settle_tolerance: float = 0.01) -> Cycle:
    """Outcome of a run: ``collision`` | ``grows`` | ``limit_cycle`` | ``decays``.

    * ``collision`` if the run stopped on one; ``grows`` if the vehicle was lost
      (gap above its maximum);
    * an oscillating end (at least three cycles, i.e. upward crossings of the
      mean gap of the last 20 % of the run, in the last ``max(20 % of the run,
      4 periods)``): the amplitude (half the peak-to-peak) of the last cycle is
      compared with that of the first cycle of that stretch: within
      ``settle_tolerance`` it is a ``limit_cycle``, otherwise it ``decays`` or
      ``grows``.  Cycle by cycle, so a drifting mean gap does not count;
    * otherwise the half peak-to-peak of the gap over the last 10 % of the run
      against the 10 % before: ``decays`` if smaller, ``grows`` if larger (by
      more than ``settle_tolerance``), ``limit_cycle`` in between.

    A motion that has died out (below ``1e-9`` of the gap, or ``1e-6`` of the
    first window's) ``decays``.
    """
    t = np.asarray(time, dtype=float)
    y = np.asarray(gap, dtype=float)
    T = float(t[-1] - t[0]) if t.size > 1 else 0.0
    tail = t >= t[-1] - 0.2 * T
    level = float(y[tail].mean()) if tail.any() else float(y[-1])
    s = y - level
    up = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    tc = t[up] + (t[up + 1] - t[up]) * (-s[up]) / (s[up + 1] - s[up])
    amps: list[float] = []
    for i0, i1 in zip(up[:-1], up[1:], strict=True):
        amps.append(_half_range(y[i0 : i1 + 2]))
    amplitude = period = mean_gap = math.nan
    if len(amps) >= 1:
        i0, i1 = up[-2], up[-1]
        amplitude = amps[-1]
        period = float(tc[-1] - tc[-2])
        seg = slice(i0, i1 + 2)
        mean_gap = float(np.trapezoid(y[seg], t[seg]) / (t[seg][-1] - t[seg][0]))
    if stop == "collision":  # a history cut short by the contact has no final cycle
        return Cycle("collision", math.nan, math.nan, math.nan, math.nan, math.nan)
    if stop == "lost":
        return Cycle("grows", amplitude, period, mean_gap, math.nan, math.nan)
    first = t <= t[0] + 0.1 * T
    A_first = _half_range(y[first])
    if len(amps) >= 2:
        win = max(0.2 * T, 4.0 * period)
        starts = tc[:-1]
        recent = np.nonzero(starts >= t[-1] - win)[0]
        if len(recent) >= 3:
            A_old, A_end = amps[recent[0]], amps[recent[-1]]
            change = (A_end - A_old) / max(A_end, A_old, 1e-300)
            if A_end <= 1e-9 * gap_ss or A_end <= 1e-6 * A_first:
                verdict = "decays"
            elif abs(change) <= settle_tolerance:
                verdict = "limit_cycle"
            else:
                verdict = "decays" if change < 0 else "grows"
            return Cycle(verdict, amplitude, period, mean_gap, float(change), float(win))
    # no oscillation to speak of at the end: compare the spread of two windows
    win = 0.1 * T
    end = t >= t[-1] - win
    prev = (t >= t[-1] - 2.0 * win) & ~end
    A_end, A_prev = _half_range(y[end]), _half_range(y[prev])
    if not (A_prev > 0):
        A_prev = A_first
    change = (A_end - A_prev) / max(A_end, A_prev, 1e-300)
    if A_end <= 1e-9 * gap_ss or A_end <= 1e-6 * A_first:
        verdict = "decays"
    elif abs(change) <= settle_tolerance:
        verdict = "limit_cycle"
    else:
        verdict = "decays" if change < 0 else "grows"
    return Cycle(verdict, amplitude, period, mean_gap, float(change), float(win))


# --------------------------------------------------------------------------- results


#: (name, units, description) of the time series of a simulation file, all with dims ("time",).
SERIES: tuple[tuple[str, str, str], ...] = (
    ("gap", "m", "air gap Delta = w0 - u"),
    ("gap_rate", "m/s", "dDelta/dt"),
    ("u", "m", "vehicle displacement (up positive)"),
    ("w0", "m", "beam displacement under the vehicle (up positive)"),
    ("current", "A", "magnet current I (>= 0: unidirectional power stage)"),
    ("voltage", "V", "controller voltage U (after the voltage limit)"),
    ("force", "N", "magnet force F = C I^2 / Delta^2 (0 while the current is zero)"),
)

#: units of the summary attributes (also written to the file as ``attribute_units``).
ATTRIBUTE_UNITS: dict[str, str] = {
    "amplitude": "m", "period": "s", "mean_gap": "m", "collision_time": "s",
    "impact_speed": "m/s", "stop_time": "s", "v_ratio": "1", "v": "m/s", "c_cr": "m/s",
    "Kp": "V/m", "Kd": "V*s/m", "R": "ohm", "gap_nominal": "m", "w0_ss": "m", "u_ss": "m",
    "I_ss": "A", "U_ss": "V", "voltage_limit": "V", "fit_max_rel_error": "1",
    "fit_band_min": "rad/s", "fit_band_max": "rad/s", "fit_tolerance": "1", "time_step": "s",
    "settle_change": "1", "settle_tolerance": "1", "wall_time": "s", "rtol": "1", "atol": "m",
}


@dataclass
class SimulationResult:
    """A simulated time history with its verdict (SI units throughout).

    ``trajectory`` holds the arrays; ``cycle`` the outcome and the final
    cycle; ``fit`` the rational guideway of the fast solver (``None`` for the
    reference solver); ``info`` the run's parameters (speed, gains, R, ...).
    """

    trajectory: Trajectory
    cycle: Cycle
    solver: str
    fit: RationalFit | None
    info: dict[str, Any]

    # ---- convenient views
    @property
    def outcome(self) -> str:
        return self.cycle.outcome

    @property
    def time(self) -> Float:
        return self.trajectory.time

    @property
    def gap(self) -> Float:
        return self.trajectory.gap

    def summary(self) -> dict[str, Any]:
        """The summary attributes of the HDF5 file (SI; units in :data:`ATTRIBUTE_UNITS`)."""
        tr, cy = self.trajectory, self.cycle
        out: dict[str, Any] = {
            "outcome": cy.outcome,
            "amplitude": cy.amplitude,
            "period": cy.period,
            "mean_gap": cy.mean_gap,
            "settle_change": cy.settle_change,
            "stop_reason": tr.stop or "end",
            "stop_time": tr.stop_time if tr.stop else float(tr.time[-1]),
            "collision_time": tr.stop_time if tr.stop == "collision" else math.nan,
            "impact_speed": tr.impact_speed if tr.stop == "collision" else math.nan,
            "current_off_count": int(len(tr.current_off)),
            "solver": self.solver,
            "wall_time": float(tr.stats.get("wall_time", math.nan)),
        }
        out.update(self.info)
        if self.fit is not None:
            out.update({
                "fit_max_rel_error": self.fit.max_rel_error,
                "fit_band_min": 0.0,
                "fit_band_max": self.fit.omega_max,
                "fit_states": self.fit.n_states,
                "fit_exact": bool(self.fit.exact),
                "fit_tolerance": self.fit.tolerance,
            })
        if "time_step" in tr.stats:
            out["time_step"] = float(tr.stats["time_step"])
        return out

    def summary_line(self) -> str:
        """One line for the terminal: outcome, amplitude, period, fit error, R."""
        cy, tr = self.cycle, self.trajectory
        parts = [f"outcome: {cy.outcome}"]
        if cy.outcome == "collision":
            parts.append(f"at t = {tr.stop_time:.4g} s, impact speed {tr.impact_speed:.3g} m/s")
        if math.isfinite(cy.amplitude):
            parts.append(f"amplitude {cy.amplitude * 1e3:.4g} mm")
            parts.append(f"period {cy.period * 1e3:.4g} ms")
            parts.append(f"mean gap {cy.mean_gap * 1e3:.4g} mm")
        else:
            parts.append("amplitude n/a, period n/a")
        if self.fit is not None:
            if self.fit.exact:
                parts.append("guideway exact state space")
            else:
                parts.append(f"fit error {self.fit.max_rel_error:.2g} (0-{self.fit.omega_max:.4g} rad/s, "
                             f"{self.fit.n_states} states)")
        else:
            parts.append(f"reference solver, step {self.trajectory.stats.get('time_step', math.nan):.3g} s")
        parts.append(f"R = {self.info.get('R', math.nan):g} ohm")
        return "; ".join(parts)

    def save(self, path: str | Path, config: Config) -> Path:
        """Write the HDF5 file (``kind = "simulation"``) atomically, with provenance."""
        import h5py

        from ..results.io import atomic_output, write_dataset, write_provenance

        path = Path(path)
        tr = self.trajectory
        with atomic_output(path) as tmp:
            with h5py.File(tmp, "w") as f:
                write_provenance(f, config, "simulation")
                for key, value in self.summary().items():
                    if value is None:
                        continue
                    f.attrs[key] = value
                f.attrs["attribute_units"] = json.dumps(ATTRIBUTE_UNITS)
                f.attrs["outcomes"] = ", ".join(OUTCOMES)
                write_dataset(f, "time", tr.time, "s", ("time",), "simulated time")
                for name, units, desc in SERIES:
                    write_dataset(f, name, getattr(tr, name), units, ("time",), desc)
                write_dataset(f, "current_off", tr.current_off.reshape(-1, 2), "s",
                              ("interval", "bound"),
                              "[start, end] of each interval with the current at zero "
                              "(end nan: still off at the end)")
        return path

    def to_csv(self, path: str | Path) -> Path:
        """The time series as a CSV table (header row with units), written atomically."""
        from ..results.io import atomic_output

        path = Path(path)
        tr = self.trajectory
        cols = [("time", "s", tr.time)] + [(n, u, getattr(tr, n)) for n, u, _ in SERIES]
        with atomic_output(path) as tmp:
            with open(tmp, "w", newline="", encoding="utf-8") as fh:
                wr = csv.writer(fh)
                wr.writerow([f"{n} ({u})" for n, u, _ in cols])
                data = np.column_stack([c for _, _, c in cols])
                fh.writelines(",".join(f"{x:.10g}" for x in row) + "\n" for row in data)
        return path


# --------------------------------------------------------------------------- driver


def automatic_band(guideway: Guideway, v: float, plant: Plant) -> float:
    """Default fit band (rad/s): 10 x the guideway's feature frequency, >= 20 x the vehicle's, >= 1000.

    The vehicle's frequency is the largest root modulus of the rigid-guideway
    cubic ``M s^3 + M a s^2 + b Kd s + b (Kp - Kp_min)``.
    """
    from ..nonlinear.rational import feature_frequency

    a = plant.gap * plant.R / (2.0 * plant.C)
    kp_min = plant.R * plant.b
    roots = np.roots([plant.M, plant.M * a, plant.b * plant.Kd, plant.b * (plant.Kp - kp_min)])
    w_vehicle = float(np.abs(roots).max())
    return float(max(10.0 * feature_frequency(guideway, v), 20.0 * w_vehicle, 1000.0))


def run_simulation(config: Config, solver: str | None = None) -> SimulationResult:
    """Simulate ``config`` ([simulation], with [control] gains) and classify the outcome."""
    from ..model.bridge import build_model
    from ..nonlinear.kernel import kernel_weights
    from ..nonlinear.rational import state_space_guideway

    sim = config.simulation
    solver = solver or sim.solver
    model = build_model(config)
    if model.interface != "ems":
        raise SimulationError(
            f"[suspension] kind = {model.interface!r}: hlstab simulate models the PD-controlled "
            "electromagnet (kind = 'ems') only"
        )
    plant = Plant.from_model(model, config.control.Kp, config.control.Kd, sim.v_ratio,
                             sim.voltage_limit)
    initial = InitialState(sim.gap_offset, sim.velocity_offset, sim.current_offset)
    initial.check(plant)
    v = model.speed(sim.v_ratio)
    info: dict[str, Any] = {
        "v_ratio": float(sim.v_ratio), "v": v, "c_cr": model.critical_speed,
        "Kp": plant.Kp, "Kd": plant.Kd, "R": plant.R, "gap_nominal": plant.gap,
        "w0_ss": plant.w0_ss, "u_ss": plant.u_ss, "I_ss": plant.I_ss, "U_ss": plant.U_ss,
        "guideway_model": config.guideway.model,
        "settle_tolerance": sim.settle_tolerance,
    }
    if sim.voltage_limit is not None:
        info["voltage_limit"] = float(sim.voltage_limit)
    fit = None
    if solver == "fast":
        band = sim.fit_band if sim.fit_band is not None else automatic_band(model.guideway, v, plant)
        fit = state_space_guideway(model.guideway, v, band, sim.fit_tolerance)
        info.update({"rtol": sim.rtol, "atol": sim.atol})
        traj = simulate_fast(plant, fit.model, initial, sim.duration, sim.output_step,
                             rtol=sim.rtol, atol=sim.atol, max_gap=sim.max_gap)
    elif solver == "reference":
        per_out = max(1, int(math.ceil(sim.output_step / sim.time_step * (1 - 1e-12))))
        h = sim.output_step / per_out
        n_steps = int(math.floor(sim.duration / h * (1 + 1e-12))) + 1
        weights = kernel_weights(model.guideway, v, h, n_steps + 1)
        traj = simulate_reference(plant, weights, initial, sim.duration, sim.output_step,
                                  max_gap=sim.max_gap)
    else:
        raise SimulationError(f"[simulation] solver must be 'fast' or 'reference', got {solver!r}")
    cycle = classify(traj.time, traj.gap, plant.gap, traj.stop, sim.settle_tolerance)
    return SimulationResult(trajectory=traj, cycle=cycle, solver=solver, fit=fit, info=info)
