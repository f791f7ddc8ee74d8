"""Periodic orbits by shooting on the fast solver's ODE (docs/model.md section 13, method 2).

The model is the fast solver's ODE `hlstab.nonlinear.solvers.fast.FastSystem`
(its docstring states the state ``x = [guideway states, z, u', q - b]`` and the
equations; the guideway is the stable rational fit of
`hlstab.nonlinear.rational`).  A periodic orbit through ``x0`` with period ``T``
solves

    phi_T(x0) - x0 = 0,     Delta'(x0) = 0      (phase condition: x0 at a gap extremum)

for the ``N + 1`` unknowns ``(x0, T)`` by Newton.  The Jacobian needs the
monodromy matrix ``M = d phi_T / d x0`` and the parameter sensitivity
``d phi_T / dp`` (``p`` = ``Kp`` or ``Kd``): both come from the variational
equations ``Phi' = J(x) Phi``, ``X_p' = J(x) X_p + df/dp`` integrated along
the orbit (``J`` the fast solver's analytic Jacobian), with the saltation
matrices of `hlstab.nonlinear.cycles.saltation` applied where the current
switches off and on again.  The Floquet multipliers are the eigenvalues of
``M``; the trivial one (eigenvector along ``f(x0)``) is 1 to the integration
accuracy, and on a clipping cycle one multiplier is 0 to rounding (the
current-off saltation erases the perturbation of ``q``).

The orbit and its variational equations are integrated by the compiled grid
flow of `hlstab.nonlinear.cycles.etd_flow` (the default ``method="ETD4"``: an
exponential Runge-Kutta method of stiff order 4 on 1024 steps a period, the
fit's modes exact, the events located inside the steps; the monodromy is the
exact derivative of that map).  With a voltage limit, or ``method="LSODA"``,
by ``solve_ivp`` (LSODA with the analytic Jacobian, as the fast solver; the
fit's fast real poles make it stiff) segment by segment between the switching
events, with dense output; a dip of the current below 0 shorter than one
integrator step (just past a clamp onset), which the events do not see, is
found on the dense output and made a switch (`ShootingSystem.missed_switch`).
At a clamp onset itself (the current touching 0)
`ShootingProblem.clipping_jacobian` gives the Jacobian's limit from the
clipping side, which the continuation needs to turn the corner there
(`hlstab.nonlinear.cycles.continuation`).  With LSODA the variational
equations are then integrated along it by the fourth-order Magnus method
(`ShootingSystem.variational`: exponential, so stiffness costs no stability;
all steps of a segment in one batch).  The unknowns and equations are scaled
(`ShootingProblem.scale`): displacements in mm, the velocity in 0.1 m/s, ``q``
in the change that 1 mm of gap makes at the steady state, the period in 0.1 s.

Continuation parameters: ``Kp`` and ``Kd`` (`SHOOTING_PARAMETERS`; the fit does
not depend on the gains).  ``v_ratio`` is refused: the rational fit changes
with the speed and so may its number of states, so a branch in speed is not
one system of equations (harmonic balance, with the exact receptance at each
speed, continues in speed).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..plant import Plant, SimulationError, resolve_max_gap
from ..solvers.fast import FastSystem
from .continuation import CorrectorError
from .etd_flow import ETD_METHOD, ModalForm, etd_applies, etd_flow, packed
from .magnus import expm_batch, ordered_product
from .orbit import UNIT_CIRCLE_TOL, PeriodicOrbit
from .saltation import saltation_jump, saltation_matrix

if TYPE_CHECKING:
    from scipy.integrate import OdeSolution

    from ..rational import StateSpaceGuideway

__all__ = [
    "SHOOTING_PARAMETERS",
    "Flight",
    "NoOrbitError",
    "ShootingError",
    "ShootingOrbit",
    "ShootingOptions",
    "ShootingProblem",
    "ShootingSystem",
    "count_tiny_segments",
    "off_intervals",
    "state_scale",
    "stop_error",
]

Float = NDArray[np.float64]

#: the continuation parameters shooting supports (the gains: the fit does not depend on them)
SHOOTING_PARAMETERS = ("Kp", "Kd")
#: scales of the unknowns: displacement (m), velocity (m/s), period (s)
SCALE_DISPLACEMENT, SCALE_VELOCITY, SCALE_PERIOD = 1e-3, 0.1, 0.1


class ShootingError(SimulationError):
    """Shooting cannot go on as asked (one line: where and why); names the parameter if one is at fault."""


class NoOrbitError(ShootingError, CorrectorError):
    """No periodic orbit through this guess: the trajectory collides, is lost or the integrator
    fails on the way.  Also a `CorrectorError`, so the continuation halves its step (or, with
    ``collision``, looks for grazing)."""

    def __init__(self, message: str, collision: bool = False) -> None:
        super().__init__(message)
        self.collision = collision


def stop_error(collision: bool, te: float, T: float) -> NoOrbitError:
    """The `NoOrbitError` of a flight that collides (or, not ``collision``, loses the
    vehicle) at ``te`` of the period ``T``: both flows (LSODA's and the grid's) say it so."""
    what = "the gap closes (collision)" if collision else "the vehicle is lost"
    return NoOrbitError(f"{what} at t = {te:.6g} s of the period {T:.6g} s: no periodic "
                        "orbit through this guess", collision=collision)


def count_tiny_segments(tiny: int, t0: float, te: float) -> int:
    """``tiny`` (the run of segments shorter than 1e-9 s) after the segment ``[t0, te]``; a
    `NoOrbitError` once the current has switched on and off more than 50 times in a row
    without time passing (both flows)."""
    tiny = tiny + 1 if te - t0 < 1e-9 else 0
    if tiny > 50:
        raise NoOrbitError(f"the current switches on and off without end at t = {te:.6g} s")
    return tiny


@dataclass(frozen=True)
class ShootingOptions:
    """Settings of shooting (SI).

    ``method``: ``"ETD4"`` (the default) the compiled fixed-grid flow of
    `hlstab.nonlinear.cycles.etd_flow`, ``grid`` steps over the integrated time ``T`` (at
    least ``T / grid_step``: a long direct run keeps its resolution), the monodromy the
    exact derivative of that map; it needs no voltage limit (with one the flow falls back to
    LSODA). Else a ``solve_ivp`` method (stiff: ``LSODA``, ``Radau``, ``BDF``) with
    ``rtol``, ``atol``: its tolerances (``atol`` on displacements, m, scaled for the other
    states as in the fast solver) and the variational equations by Magnus steps,
    ``steps_per_period`` a period (`ShootingSystem.variational`);
    ``samples``: the orbit's time grid; ``tol``: Newton's
    bound on the scaled residual; ``max_iter``: Newton iterations; ``max_gap``:
    the gap at which an orbit counts as lost (``None``: 20 x the nominal gap).
    """

    rtol: float = 1e-10
    atol: float = 1e-13
    method: str = "ETD4"
    steps_per_period: int = 300
    grid: int = 1024
    grid_step: float = 2e-4
    samples: int = 512
    tol: float = 1e-8
    max_iter: int = 25
    max_gap: float | None = None


@dataclass
class Flight:
    """One integration of ``phi_t(x0)`` over ``[0, T]`` and what shooting needs from it.

    ``state``: ``phi_T(x0)``; ``on``: the mode at ``T``; ``monodromy`` (``N x N``) and
    ``sensitivity`` (``N x 2``: ``d phi_T / dKp``, ``d phi_T / dKd``), ``None`` without the
    variational equations; ``switches``: ``(time, "off" | "on")``; ``segments``: ``(t0, t1,
    on, dense output)`` between the switches.
    """

    state: Float
    on: bool
    monodromy: Float | None
    sensitivity: Float | None
    switches: list[tuple[float, str]] = field(default_factory=list)
    segments: list[tuple[float, float, bool, OdeSolution]] = field(default_factory=list)
    #: times of zero-length off-intervals (the current touching 0): the variational equations
    #: apply the current-off saltation there (the clipping side's limit, `clipping_side`)
    touches: list[float] = field(default_factory=list)
    #: ``x0`` of a flight of the compiled grid flow (`etd_flow`; None for LSODA's): its
    #: variational equations are the same flow again with the derivative carried
    start: Float | None = None

    def sample(self, times: Float) -> tuple[Float, NDArray[np.bool_]]:
        """States (``N x len(times)``) and modes at ``times`` (in ``[0, T]``), from the dense output."""
        n = self.state.size
        Y = np.empty((n, times.size))
        on = np.empty(times.size, dtype=bool)
        for i, (t0, t1, mode, sol) in enumerate(self.segments):
            last = i == len(self.segments) - 1
            sel = (times >= t0) & ((times <= t1) if last else (times < t1))
            if sel.any():
                Y[:, sel] = np.asarray(sol(times[sel]))[:n].reshape(n, -1)
                on[sel] = mode
        return Y, on


class ShootingSystem:
    """The fast model (`FastSystem`) with what shooting adds: parameter derivatives of the field,
    the switching surfaces and the flow with its variational equations (module docstring)."""

    def __init__(self, plant: Plant, guideway: StateSpaceGuideway,
                 options: ShootingOptions | None = None) -> None:
        self.plant = plant
        self.fast = FastSystem(plant, guideway)
        self.options = options or ShootingOptions()
        self.size = self.fast.size
        self.max_gap = resolve_max_gap(plant, self.options.max_gap)
        self.modal = ModalForm.of(guideway) if self.options.method == ETD_METHOD else None
        if self.modal is not None:
            self.modal_arrays = (self.modal.p, self.modal.bz, self.modal.c)
            self.packed = packed(self)

    # ---------------------------------------------------------------- the field
    def field(self, x: Float, on: bool) -> Float:
        return self.fast.rhs(0.0, x, on)

    def jacobian(self, x: Float, on: bool) -> Float:
        return self.fast.jac(0.0, x, on)

    def parameter_field(self, x: Float, on: bool) -> Float:
        """``df/dKp`` and ``df/dKd`` (``N x 2``): only ``q'`` depends on the gains, and only while
        the current flows and the voltage limit is not active."""
        out = np.zeros((self.size, 2))
        if on:
            p, fs = self.plant, self.fast
            D, Dp = fs.gap(x), fs.gap_rate(x, True)
            U = p.Kp * (D - p.gap) + p.Kd * Dp + p.U_ss
            if abs(U) <= p.U_max:
                out[fs.iq] = ((D - p.gap) / (2.0 * p.C), Dp / (2.0 * p.C))
        return out

    def phase(self, x: Float) -> float:
        """The phase condition ``Delta'(x)`` (m/s, current on)."""
        return self.fast.gap_rate(x, True)

    def phase_gradient(self, x: Float) -> Float:
        fs, p = self.fast, self.plant
        g = np.zeros(self.size)
        g[: fs.n] = fs.guideway.CA
        g[fs.iv] = -1.0
        g[fs.iq] = -fs.guideway.direct_derivative * 2.0 * p.C * (p.b + x[fs.iq])
        return g

    def voltage_gradient(self) -> Float:
        """``grad_x U`` at zero current (the current-on surface's normal)."""
        fs, p = self.fast, self.plant
        g = np.zeros(self.size)
        g[: fs.n] = p.Kp * fs.guideway.C + p.Kd * fs.guideway.CA
        g[fs.iz] = -p.Kp
        g[fs.iv] = -p.Kd
        return g

    def tolerances(self) -> Float:
        """Absolute tolerances per state, as the fast solver's."""
        a = np.full(self.size, self.options.atol)
        a[self.fast.iv] = 100.0 * self.options.atol
        a[self.fast.iq] = self.options.atol * self.plant.b / self.plant.gap
        return a

    # ---------------------------------------------------------------- events
    def _events(self) -> tuple[list[Any], list[Any]]:
        fs, b, iq, gmax = self.fast, self.plant.b, self.fast.iq, self.max_gap

        def current_zero(t: float, y: Float, on: bool) -> float:
            return float(b + y[iq])

        def voltage_up(t: float, y: Float, on: bool) -> float:
            return fs.voltage_off(y)

        def collision(t: float, y: Float, on: bool) -> float:
            return fs.gap(y)

        def lost(t: float, y: Float, on: bool) -> float:
            return fs.gap(y) - gmax

        for fun, direction in ((current_zero, -1), (voltage_up, 1), (collision, -1), (lost, 1)):
            fun.terminal, fun.direction = True, direction  # type: ignore[attr-defined]
        return [current_zero, collision, lost], [voltage_up, collision, lost]

    def jacobians(self, X: Float, on: bool) -> Float:
        """The augmented Jacobians ``[[J, df/dKp, df/dKd], [0, 0, 0]]`` (``k x (N+2) x (N+2)``) at
        the states ``X`` (``N x k``) of one mode: `FastSystem.jac` and `parameter_field`,
        vectorised over the samples."""
        fs, p = self.fast, self.plant
        n, iz, iv, iq, N = fs.n, fs.iz, fs.iv, fs.iq, self.size
        g = fs.guideway
        k = X.shape[1]
        out = np.zeros((k, N + 2, N + 2))
        out[:, :n, :n] = g.A
        out[:, iz, iv] = 1.0
        if not on:
            return out
        two_c = 2.0 * p.C
        q = p.b + X[iq]
        dfq = -2.0 * p.C * q
        D = p.gap + g.C @ X[:n] - X[iz]
        Dp = g.CA @ X[:n] + g.direct_derivative * (p.weight - p.C * q * q) - X[iv]
        U = p.Kp * (D - p.gap) + p.Kd * Dp + p.U_ss
        lin = (np.abs(U) <= p.U_max).astype(float)  # 0 while the voltage limit is active
        out[:, :n, iq] = g.B[None, :] * dfq[:, None]
        out[:, iv, iq] = -dfq / p.M
        out[:, iq, :n] = (lin[:, None] * (p.Kp * g.C + p.Kd * g.CA)[None, :]
                          - (p.R * q)[:, None] * g.C[None, :]) / two_c
        out[:, iq, iz] = (-lin * p.Kp + p.R * q) / two_c
        out[:, iq, iv] = -lin * p.Kd / two_c
        out[:, iq, iq] = (lin * p.Kd * g.direct_derivative * dfq - p.R * D) / two_c
        out[:, iq, N] = lin * (D - p.gap) / two_c
        out[:, iq, N + 1] = lin * Dp / two_c
        return out

    def flow(self, x0: Float, T: float, on: bool = True, variational: bool = True) -> Flight:
        """``phi_T(x0)`` from mode ``on`` (``solve_ivp`` between the switching events, dense
        output), with the monodromy and the parameter sensitivity if ``variational``
        (`variational`); a `ShootingError` if the gap closes or the vehicle is lost."""
        from scipy.integrate import solve_ivp

        if not (math.isfinite(T) and T > 0):
            raise NoOrbitError(f"period = {T!r}: must be a finite number > 0")
        if etd_applies(self):
            return etd_flow(self, x0, T, on, variational)
        fs, opts = self.fast, self.options
        method = "LSODA" if opts.method == ETD_METHOD else opts.method  # the grid does not apply
        atol = self.tolerances()
        ev_on, ev_off = self._events()
        y = np.array(x0, dtype=float)
        flight = Flight(state=y, on=on, monodromy=None, sensitivity=None)
        t0, mode, tiny = 0.0, on, 0
        while True:
            sol = solve_ivp(fs.rhs, (t0, T), y, method=method, events=ev_on if mode else ev_off,
                            rtol=opts.rtol, atol=atol, jac=fs.jac, dense_output=True, args=(mode,))
            if sol.status == -1:
                raise NoOrbitError(f"the integrator failed at t = {t0:.6g} s: {sol.message}")
            missed = self.missed_switch(sol, t0) if mode else None
            if missed is not None:  # the current dipped below 0 within one step: switch there
                flight.segments.append((t0, missed, mode, sol.sol))
                y = np.asarray(sol.sol(missed), dtype=float)[: y.size].copy()
                y[fs.iq] = -self.plant.b
                flight.switches.append((missed, "off"))
                mode, t0 = False, missed
                continue
            if sol.status == 0:
                flight.segments.append((t0, T, mode, sol.sol))
                y = sol.y[:, -1].copy()
                break
            k = int(np.argmin([te[0] if len(te) else np.inf for te in sol.t_events]))
            te, y = float(sol.t_events[k][0]), np.array(sol.y_events[k][0], dtype=float)
            flight.segments.append((t0, te, mode, sol.sol))
            if k > 0:
                raise stop_error(k == 1, te, T)
            y[fs.iq] = -self.plant.b  # the current sits exactly at zero at a switch
            if not (mode and fs.voltage_off(y) >= 0):  # else: touches zero with U >= 0, no switch
                flight.switches.append((te, "off" if mode else "on"))
                mode = not mode
            tiny = count_tiny_segments(tiny, t0, te)
            t0 = te
        flight.state, flight.on = y, mode
        if variational:
            flight.monodromy, flight.sensitivity = self.variational(flight)
        return flight

    def clipping_side(self, flight: Flight) -> Flight:
        """``flight`` with a zero-length off-interval at the current's smallest value (the
        clipping side's limit at a clamp onset, where the orbit only touches 0): the segment
        there split, the time in ``touches``, no variational equations yet."""
        b, iq = self.plant.b, self.fast.iq
        best = (np.inf, -1, 0.0)
        for i, (t0, t1, mode, sol) in enumerate(flight.segments):
            if not mode or t1 <= t0:
                continue
            ts = np.linspace(t0, t1, 257)[1:-1]
            cur = b + np.asarray(sol(ts))[iq]
            k = int(np.argmin(cur))
            if cur[k] < best[0]:
                lo, hi = ts[max(k - 1, 0)], ts[min(k + 1, ts.size - 1)]
                for _ in range(60):  # golden-free ternary search on the smooth minimum
                    m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
                    if b + float(np.asarray(sol(m1))[iq]) < b + float(np.asarray(sol(m2))[iq]):
                        hi = m2
                    else:
                        lo = m1
                best = (float(cur[k]), i, 0.5 * (lo + hi))
        if best[1] < 0:
            raise ShootingError("no interval with the current on: no clamp onset to touch")
        i, tm = best[1], best[2]
        t0, t1, mode, sol = flight.segments[i]
        segs = flight.segments[:i] + [(t0, tm, mode, sol), (tm, t1, mode, sol)] + flight.segments[i + 1:]
        return Flight(state=flight.state, on=flight.on, monodromy=None, sensitivity=None,
                      switches=list(flight.switches), segments=segs, touches=[tm], start=flight.start)

    def missed_switch(self, sol: Any, t0: float) -> float | None:
        """The first time in the segment ``sol`` (mode on, from ``t0``) where the current
        crosses 0 without the event seeing it (a dip shorter than one integrator step, just
        past the clamp onset), or None: the dense output sampled 8 times a step, the crossing
        bisected (60 halvings)."""
        b, iq = self.plant.b, self.fast.iq
        ts = np.asarray(sol.t, dtype=float)
        if ts.size < 2:
            return None
        frac = np.arange(1, 9) / 8.0
        times = (ts[:-1, None] + frac[None, :] * np.diff(ts)[:, None]).ravel()
        times = times[times < ts[-1]]
        if not times.size:
            return None
        cur = b + np.asarray(sol.sol(times))[iq]
        neg = np.nonzero(cur < 0)[0]
        if not neg.size:
            return None
        k = int(neg[0])
        hi = float(times[k])
        lo = float(times[k - 1]) if k > 0 else t0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if b + float(np.asarray(sol.sol(mid))[iq]) < 0:
                hi = mid
            else:
                lo = mid
        return lo

    def variational(self, flight: Flight) -> tuple[Float, Float]:
        """Monodromy (``N x N``) and parameter sensitivity (``N x 2``) along ``flight``.

        A flight of the compiled grid flow (``flight.start`` set) is flown again from its
        start with the derivative carried (`etd_flow`; its touches honoured): the same map.
        For LSODA's: on each segment the augmented variational equation ``W' = J_aug(x(t)) W`` is
        integrated by the fourth-order Magnus method on uniform steps of at most
        ``period / steps_per_period``, split where the voltage limit starts or stops acting
        (`limit_kinks`) (``Omega = h/2 (J1 + J2) + sqrt(3)/12 h^2 [J2, J1]`` at
        the two Gauss points, ``W <- exp(Omega) W``: exponential, so the fit's fast poles
        cost no stability); between segments the saltation matrix of the switch
        (`hlstab.nonlinear.cycles.saltation`).  All steps of a segment at once: one batch
        of Jacobians, one batched matrix exponential, a pairwise product.
        """
        N, fs = self.size, self.fast
        T = flight.segments[-1][1]
        if flight.start is not None:  # the compiled flow: again, with its derivative
            again = etd_flow(self, flight.start, T, flight.segments[0][2], True, tuple(flight.touches))
            assert again.monodromy is not None and again.sensitivity is not None
            return again.monodromy, again.sensitivity
        h_max = T / self.options.steps_per_period
        c = math.sqrt(3.0) / 6.0
        W = np.eye(N + 2)
        switches = dict(flight.switches)
        for t0, t1, mode, sol in flight.segments:
            if t1 > t0:
                steps = max(1, math.ceil((t1 - t0) / h_max * (1 - 1e-12)))
                edges = np.linspace(t0, t1, steps + 1)
                if mode and math.isfinite(self.plant.U_max):
                    edges = np.union1d(edges, self.limit_kinks(sol, edges))
                h = np.diff(edges)[:, None, None]
                left = edges[:-1, None, None]
                ta, tb = (left + (0.5 - c) * h).ravel(), (left + (0.5 + c) * h).ravel()
                X = np.asarray(sol(np.concatenate([ta, tb])))[:N]
                k = ta.size
                Ja, Jb = self.jacobians(X[:, :k], mode), self.jacobians(X[:, k:], mode)
                omega = 0.5 * h * (Ja + Jb) + (math.sqrt(3.0) / 12.0) * h * h * (Jb @ Ja - Ja @ Jb)
                W = ordered_product(expm_batch(omega)) @ W
            if t1 in flight.touches:
                W[fs.iq, :] = 0.0  # S = I - e_q e_q^T: a zero-length off-interval
            if t1 in switches and t1 < T:
                x = np.asarray(sol(t1))[:N].reshape(N)
                x[fs.iq] = -self.plant.b
                W = self.saltation(x, switches[t1] == "off") @ W
        return W[:N, :N].copy(), W[:N, N:].copy()

    def limit_kinks(self, sol: OdeSolution, edges: Float) -> Float:
        """Times in ``(edges[0], edges[-1])`` where ``|U|`` crosses the voltage limit (mode on):
        the field is continuous there but its Jacobian is not, so a Magnus step must not
        straddle one.  Bracketed on ``edges`` and bisected on the dense output (60 halvings,
        all brackets at once)."""
        fs, p, N = self.fast, self.plant, self.size

        def excess(t: Float) -> Float:
            X = np.asarray(sol(t))[:N].reshape(N, -1)
            D = p.gap + fs.guideway.C @ X[: fs.n] - X[fs.iz]
            q = p.b + X[fs.iq]
            Dp = fs.guideway.CA @ X[: fs.n] + fs.guideway.direct_derivative * (p.weight - p.C * q * q) \
                - X[fs.iv]
            return np.abs(p.Kp * (D - p.gap) + p.Kd * Dp + p.U_ss) - p.U_max

        g = excess(edges)
        j = np.nonzero(np.sign(g[:-1]) != np.sign(g[1:]))[0]
        lo, hi, g_lo = edges[j], edges[j + 1], g[j]
        for _ in range(60):
            if not lo.size:
                break
            mid = 0.5 * (lo + hi)
            g_mid = excess(mid)
            left = np.sign(g_mid) == np.sign(g_lo)
            lo, g_lo = np.where(left, mid, lo), np.where(left, g_mid, g_lo)
            hi = np.where(left, hi, mid)
        return np.asarray(0.5 * (lo + hi), dtype=np.float64)

    def saltation(self, x: Float, on: bool) -> Float:
        """The augmented saltation matrix ``[[S, jump], [0, I]]`` of a switch from mode ``on``
        at the state ``x`` (current at zero), `saltation_matrix` and `saltation_jump`."""
        fs, N = self.fast, self.size
        f_minus, f_plus = self.field(x, on), self.field(x, not on)
        if on:  # current off: h = q
            normal, dh_dp = np.zeros(N), np.zeros(2)
            normal[fs.iq] = 1.0
        else:  # current on: h = U(x; Kp, Kd) at zero current
            normal = self.voltage_gradient()
            dh_dp = np.array([fs.gap(x) - self.plant.gap, fs.gap_rate(x, False)])
        reset = np.eye(N)
        reset[fs.iq, fs.iq] = 0.0  # q set exactly to 0 at the switch (not a state in mode off)
        out = np.eye(N + 2)
        out[:N, :N] = saltation_matrix(f_minus, f_plus, normal, reset)
        out[:N, N:] = saltation_jump(f_minus, f_plus, normal, dh_dp, reset)
        return out


@dataclass(frozen=True)
class ShootingOrbit(PeriodicOrbit):
    """A `PeriodicOrbit` found by shooting, with the intervals of the period with the current
    at zero from the switching events (``off_intervals``, ``k x 2``, s): its `min_current` and
    `current_off_fraction` are exact, not read off the time grid (an off-interval shorter
    than the grid spacing, just past the clamp onset, would otherwise be missed)."""

    off_intervals: Float = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def min_current(self) -> float:
        """0 when the current switches off during the period, else the grid's minimum (A)."""
        return 0.0 if len(self.off_intervals) else float(np.min(self.current))

    @property
    def current_off_fraction(self) -> float:
        """The summed length of the off-intervals over the period."""
        if not len(self.off_intervals):
            return 0.0
        return float(np.sum(self.off_intervals[:, 1] - self.off_intervals[:, 0]) / self.period)


def off_intervals(flight: Flight, period: float) -> Float:
    """``[start, end]`` of each interval of ``[0, period]`` with the current at zero."""
    out, start = [], None if flight.segments[0][2] else 0.0
    for t, kind in flight.switches:
        if kind == "off":
            start = t
        elif start is not None:
            out.append((start, t))
            start = None
    if start is not None:
        out.append((start, period))
    return np.array(out, dtype=float).reshape(-1, 2)


def state_scale(system: ShootingSystem) -> Float:
    """Scales of the states: ``1 mm`` (displacements), ``0.1 m/s``, and for ``q`` the change
    of ``q`` that 1 mm of gap makes at the steady state (``b / Delta_ss`` per m)."""
    fs, p = system.fast, system.plant
    s = np.full(system.size, SCALE_DISPLACEMENT)
    s[fs.iv] = SCALE_VELOCITY
    s[fs.iq] = SCALE_DISPLACEMENT * p.b / p.gap
    return s


class ShootingProblem:
    """Shooting as a `hlstab.nonlinear.cycles.protocol.CycleProblem` in ``parameter``
    (``"Kp"`` or ``"Kd"``, SI).

    Unknowns ``y = [x0 / scale, T / 0.1 s]`` (``N + 1``; `state_scale`), equations
    ``[(phi_T(x0) - x0) / scale, Delta'(x0) / (0.1 m/s)]``; the orbit starts in mode ``on``
    (current flowing), at the gap extremum the phase condition picks.  The last flights are
    cached, so `jacobian` after `residual` at the same point integrates once.
    """

    def __init__(self, plant: Plant, guideway: StateSpaceGuideway, parameter: str = "Kd",
                 options: ShootingOptions | None = None, on: bool = True) -> None:
        if parameter not in SHOOTING_PARAMETERS:
            raise ShootingError(
                f"parameter = {parameter!r}: shooting continues in Kp or Kd only (the rational fit "
                "changes with v_ratio, and with it the state dimension: use harmonic balance)",
                parameter="parameter")
        self.plant, self.guideway, self.parameter, self.on = plant, guideway, parameter, on
        self.options = options or ShootingOptions()
        base = ShootingSystem(plant, guideway, self.options)
        self.size = base.size + 1
        self.state_scale = state_scale(base)
        self.scale = np.concatenate([self.state_scale, [SCALE_PERIOD]])
        self._systems: OrderedDict[float, ShootingSystem] = OrderedDict()
        self._flights: OrderedDict[tuple[bytes, float, bool], Flight] = OrderedDict()

    # ------------------------------------------------------------ unknowns
    def unknowns(self, x0: Float, period: float) -> Float:
        """``y`` of the state ``x0`` and the period (s)."""
        return np.concatenate([np.asarray(x0, dtype=float), [float(period)]]) / self.scale

    def split(self, y: Float) -> tuple[Float, float]:
        """``(x0, T)`` of ``y``."""
        z = np.asarray(y, dtype=float) * self.scale
        return z[:-1], float(z[-1])

    def parameter_value(self) -> float:
        """The plant's value of the continuation parameter (SI)."""
        return float(getattr(self.plant, self.parameter))

    def gains(self, p: float) -> tuple[float, float, float]:
        """``(Kp, Kd, v)`` at the continuation parameter ``p`` (SI), as
        `hlstab.nonlinear.cycles.harmonic.HarmonicBalance.gains`."""
        plant = self.plant
        kp, kd = (float(p), plant.Kd) if self.parameter == "Kp" else (plant.Kp, float(p))
        return float(kp), float(kd), float(plant.v)

    @property
    def p_scale(self) -> float:
        """The gain's natural scale: ``Kp_min`` for ``Kp``, ``Kp_min / a`` for ``Kd``."""
        sus = self.plant.suspension
        return float(sus.Kp_min if self.parameter == "Kp" else sus.Kp_min / sus.a)

    def system(self, p: float) -> ShootingSystem:
        key = float(p)
        if key not in self._systems:
            plant = replace(self.plant, **{self.parameter: key})
            self._systems[key] = ShootingSystem(plant, self.guideway, self.options)
            while len(self._systems) > 8:
                self._systems.popitem(last=False)
        return self._systems[key]

    def flight(self, y: Float, p: float, variational: bool = True) -> Flight:
        """The (cached) flight of ``y`` at ``p`` (the variational equations added to a cached
        flight without them, on its dense output, rather than integrating the orbit again)."""
        y = np.asarray(y, dtype=float)
        for key in ((y.tobytes(), float(p), True), (y.tobytes(), float(p), variational)):
            if key in self._flights:
                return self._flights[key]
        plain = self._flights.pop((y.tobytes(), float(p), False), None)
        if variational and plain is not None:
            plain.monodromy, plain.sensitivity = self.system(p).variational(plain)
            fl = plain
        else:
            x0, T = self.split(y)
            fl = self.system(p).flow(x0, T, self.on, variational)
        self._flights[(y.tobytes(), float(p), variational)] = fl
        while len(self._flights) > 6:
            self._flights.popitem(last=False)
        return fl

    # ------------------------------------------------------------ the protocol
    def residual(self, y: Float, p: float) -> Float:
        x0, _ = self.split(y)
        fl = self.flight(y, p, variational=False)
        r = np.empty(self.size)
        r[:-1] = (fl.state - x0) / self.state_scale
        r[-1] = self.system(p).phase(x0) / SCALE_VELOCITY
        return r

    def jacobian(self, y: Float, p: float) -> tuple[Float, Float]:
        x0, _ = self.split(y)
        sysm = self.system(p)
        return self._jacobian_of(self.flight(y, p, variational=True), x0, sysm)

    def _jacobian_of(self, fl: Flight, x0: Float, sysm: ShootingSystem) -> tuple[Float, Float]:
        assert fl.monodromy is not None and fl.sensitivity is not None
        s = self.state_scale
        J = np.zeros((self.size, self.size))
        J[:-1, :-1] = (fl.monodromy - np.eye(s.size)) * (s[None, :] / s[:, None])
        J[:-1, -1] = sysm.field(fl.state, fl.on) * SCALE_PERIOD / s
        J[-1, :-1] = sysm.phase_gradient(x0) * s / SCALE_VELOCITY
        dp = np.zeros(self.size)
        dp[:-1] = fl.sensitivity[:, SHOOTING_PARAMETERS.index(self.parameter)] / s
        return J, dp

    def clipping_jacobian(self, y: Float, p: float) -> tuple[Float, Float]:
        """`jacobian` on the clipping side of a clamp onset: the orbit through ``y`` (touching
        ``I = 0``) with a zero-length off-interval where its current is smallest
        (`ShootingSystem.clipping_side`): the monodromy jumps there (the current-off
        saltation does not tend to the identity), and this is the limit from the clipping
        half-branch, whose tangent the continuation needs at the corner."""
        x0, _ = self.split(y)
        sysm = self.system(p)
        fl = sysm.clipping_side(self.flight(y, p, variational=False))
        fl.monodromy, fl.sensitivity = sysm.variational(fl)
        return self._jacobian_of(fl, x0, sysm)

    def orbit(self, y: Float, p: float) -> PeriodicOrbit:
        """The orbit through ``y`` at ``p``: one period sampled on ``options.samples`` points,
        the multipliers by decreasing modulus, the trivial one that whose eigenvector is
        most nearly along ``f(x0)`` (in the scaled coordinates).  ``unit_circle_tol`` (what
        counts as on the unit circle: marginal) is ``max(1e-6, 10 |mu_trivial - 1|)``, the
        orbit's own measure of its multipliers' accuracy."""
        x0, _ = self.split(y)
        sysm = self.system(p)
        fl = self.flight(y, p, variational=True)
        assert fl.monodromy is not None
        s = self.state_scale
        mu, vec = np.linalg.eig(fl.monodromy * (s[None, :] / s[:, None]))
        order = np.argsort(-np.abs(mu), kind="stable")
        mu, vec = mu[order], vec[:, order]
        f0 = sysm.field(x0, self.on) / s
        align = np.abs(f0 @ vec) / (np.linalg.norm(vec, axis=0) * np.linalg.norm(f0))
        trivial = int(np.argmax(align))
        tol = max(UNIT_CIRCLE_TOL, 10.0 * float(abs(mu[trivial] - 1.0)))
        return self._orbit(fl, y, p, (mu.astype(np.complex128), trivial, tol))

    def orbit_shape(self, y: Float, p: float) -> PeriodicOrbit:
        """The orbit without its multipliers (no variational equations): what the continuation
        uses while it locates a special point that does not need them."""
        fl = self.flight(y, p, variational=False)
        return self._orbit(fl, y, p, (np.zeros(0, dtype=np.complex128), -1, UNIT_CIRCLE_TOL))

    def _orbit(self, fl: Flight, y: Float, p: float,
               floquet: tuple[NDArray[np.complex128], int, float]) -> ShootingOrbit:
        """The orbit of ``fl`` with ``floquet = (multipliers, trivial index, unit_circle_tol)``."""
        mu, trivial, tol = floquet
        _, T = self.split(y)
        t = T * np.arange(self.options.samples) / self.options.samples
        X, on = fl.sample(t)
        out = self.system(p).fast.outputs(X, on)
        r = self.residual(y, p)
        return ShootingOrbit(period=T, time=t, gap=out["gap"], current=np.maximum(out["current"], 0.0),
                             force=out["force"], multipliers=mu, trivial=trivial, method="shooting",
                             residual=float(np.linalg.norm(r)) / max(float(np.linalg.norm(y[:-1])), 1.0),
                             unit_circle_tol=tol, off_intervals=off_intervals(fl, T))
