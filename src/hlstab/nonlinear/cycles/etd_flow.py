"""Shooting's compiled flow: the fast solver's equations on a fixed grid of exponential
Runge-Kutta steps (stiff order 4) with the exact derivative of the discrete flow (docs/model.md
section 13; the kernel is `hlstab.nonlinear.cycles.etd_kernel`, its docstring states the
scheme).

Why (docs/cycles-methods.md, speed): LSODA at ``rtol`` 1e-10 takes about 550 steps a period
through ``solve_ivp``'s Python loop (about 0.1 ms a step), and the variational equations then
cost one batched Magnus integration along its dense output.  Here the guideway's modes are
integrated exactly (diagonal: the fit's fast poles cost neither accuracy nor stability), the
magnet by fourth-order stages, ``grid`` steps a period (``h = T / grid``, so the map is a
smooth function of ``T``), compiled; the monodromy and the parameter sensitivity are the
derivative of that same map (forward mode through the stages), so Newton's Jacobian is exact
for the residual it solves, and the residual has no integration noise (its floor is rounding).
Events are located inside the step on the step's own fraction, and the saltation matrices of
`hlstab.nonlinear.cycles.saltation` are applied there (`ShootingSystem.saltation`).  The
first steps from ``t = 0`` are substeps growing by ``SUB_RATIO`` from ``|p| h = SUB_START``
for the fastest mode: a perturbation of a fast mode at the start decays within a fraction of a
grid step, and without them the derivative gets that initial layer's effect on the magnet
wrong (the monodromy's column of the -1.2e5 1/s mode off by 0.6 of its norm; with them 6e-7).

The orbit then differs from the exact flow's by the scheme's error (``O(h^4)``; 1.9e-9 of the
scaled state over a period at 1024 steps, LSODA at ``rtol`` 1e-10: 1.5e-8): measured in
`tests/test_cycles_fast_flow.py` and docs/cycles-methods.md.  Only for the clamp ``I >= 0``:
with a voltage limit (a kink of the field inside the steps) `ShootingSystem.flow` keeps LSODA.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ...compiled import interruptible
from . import etd_kernel as ek

if TYPE_CHECKING:
    from ..rational import StateSpaceGuideway
    from .shooting import Flight, ShootingSystem

__all__ = ["ETD_METHOD", "GridRun", "GridSolution", "ModalForm", "etd_applies", "etd_flow", "packed",
           "state_of"]

#: the `ShootingOptions.method` of this flow
ETD_METHOD = "ETD4"

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

#: the derivative's first step: substeps from ``|p| h = SUB_START`` for the fastest mode,
#: growing by ``SUB_RATIO`` (module docstring: the initial layer of a perturbed fast mode)
SUB_START, SUB_RATIO = 0.02, 1.1
#: the most grid steps one flow takes (its dense output: about 350 bytes a step)
MAX_STEPS = 2_000_000


@dataclass(frozen=True)
class ModalForm:
    """The block-diagonal ``A`` of a `StateSpaceGuideway` as complex modes (`etd_kernel`):
    ``first[j]`` the state of mode ``j``'s real part, ``second[j]`` that of minus its imaginary
    part (-1 for a real pole)."""

    p: Complex
    bz: Complex
    c: Complex
    first: NDArray[np.intp]
    second: NDArray[np.intp]

    @classmethod
    def of(cls, guideway: StateSpaceGuideway) -> ModalForm | None:
        """The modes, or None when ``A`` is not block-diagonal with 1x1 and rotation blocks."""
        A, B, C = np.asarray(guideway.A), np.asarray(guideway.B), np.asarray(guideway.C)
        n = A.shape[0]
        p, bz, c, first, second = [], [], [], [], []
        k = 0
        covered = np.zeros_like(A, dtype=bool)
        while k < n:
            if k + 1 < n and A[k, k + 1] != 0.0:
                s, w = A[k, k], A[k, k + 1]
                if A[k + 1, k] != -w or A[k + 1, k + 1] != s:
                    return None
                p.append(complex(s, w))
                bz.append(complex(B[k], -B[k + 1]))
                c.append(complex(C[k], C[k + 1]))
                first.append(k)
                second.append(k + 1)
                covered[k : k + 2, k : k + 2] = True
                k += 2
            else:
                p.append(complex(A[k, k]))
                bz.append(complex(B[k]))
                c.append(complex(C[k]))
                first.append(k)
                second.append(-1)
                covered[k, k] = True
                k += 1
        if np.any(A[~covered] != 0.0):
            return None
        return cls(np.array(p, dtype=np.complex128), np.array(bz, dtype=np.complex128),
                   np.array(c, dtype=np.complex128), np.array(first, dtype=np.intp),
                   np.array(second, dtype=np.intp))

    def to_modes(self, X: Float) -> Complex:
        """Modes (``m x k``) of guideway states ``X`` (``n x k``)."""
        Z = X[self.first].astype(np.complex128)
        pair = self.second >= 0
        Z[pair] -= 1j * X[self.second[pair]]
        return Z

    def from_modes(self, Z: Complex, n: int) -> Float:
        """Guideway states (``n x k``) of modes ``Z`` (``m x k``)."""
        X = np.zeros((n,) + Z.shape[1:])
        X[self.first] = Z.real
        pair = self.second >= 0
        X[self.second[pair]] = -Z[pair].imag
        return X


def etd_applies(system: ShootingSystem) -> bool:
    """The compiled flow applies: no voltage limit and a block-diagonal fit."""
    return not math.isfinite(system.plant.U_max) and system.modal is not None


def packed(system: ShootingSystem) -> Float:
    """The kernel's plant vector (`etd_kernel` ``P_*``)."""
    p = system.plant
    prm = np.empty(ek.N_PRM)
    prm[ek.P_M], prm[ek.P_CM], prm[ek.P_R], prm[ek.P_GAP] = p.M, p.C, p.R, p.gap
    prm[ek.P_MG], prm[ek.P_B], prm[ek.P_USS], prm[ek.P_GMAX] = p.weight, p.b, p.U_ss, system.max_gap
    prm[ek.P_SR], prm[ek.P_KP], prm[ek.P_KD] = system.fast.guideway.direct_derivative, p.Kp, p.Kd
    return prm


class GridSolution:
    """The dense output of one segment: the states at times inside it (``N`` or ``N x k``),
    each by the scheme's own step from the start of its grid step."""

    def __init__(self, system: ShootingSystem, on: bool, rec: tuple[Float, Complex, Float, int]) -> None:
        self.system, self.on = system, on
        t, z, m, count = rec
        self.t = t[:count].copy()
        self.rec = (self.t, z[:count].copy(), m[:count].copy(), count)

    def __call__(self, t: float | Float) -> Float:
        sysm = self.system
        assert sysm.modal is not None
        times = np.atleast_1d(np.asarray(t, dtype=float))
        with interruptible():
            Z, Mg = ek.evaluate(times, self.on, sysm.packed, sysm.modal_arrays, self.rec)
        fs = sysm.fast
        X = np.empty((sysm.size, times.size))
        X[: fs.n] = sysm.modal.from_modes(Z.T, fs.n)
        X[fs.n :] = Mg.T
        return X[:, 0] if np.ndim(t) == 0 else X


def etd_flow(system: ShootingSystem, x0: Float, T: float, on: bool, variational: bool,  # noqa: PLR0913
             touches: tuple[float, ...] = ()) -> Flight:
    """``phi_T(x0)`` from mode ``on`` on the grid of ``system.options.grid`` steps over ``T``
    (at least ``T / grid_step``; module docstring), with the monodromy and the parameter
    sensitivity if ``variational``; ``touches``: times of zero-length off-intervals (the
    current-off saltation ``I - e_q e_q^T`` applied there: `ShootingSystem.clipping_side`)."""
    from .shooting import Flight, count_tiny_segments, stop_error

    run = GridRun(system, np.asarray(x0, dtype=float), T, variational)
    flight = Flight(state=run.x0, on=on, monodromy=None, sensitivity=None, touches=list(touches),
                    start=run.x0.copy())
    t0, mode, tiny = 0.0, on, 0
    stops = sorted(t for t in touches if 0 < t < T)
    while True:
        t_end = next((t for t in stops if t > t0), T)
        ev, te = run.segment(t0, t_end, mode, flight)
        if ev == ek.EV_NONE:
            if t_end >= T:
                break
            if variational:
                run.Tm[2, :] = 0.0  # a touch: S = I - e_q e_q^T
            t0 = t_end
            continue
        if ev in (ek.EV_COLLISION, ek.EV_LOST):
            raise stop_error(ev == ek.EV_COLLISION, te, T)
        if run.switch(mode):  # else: touches zero with U >= 0, no switch
            flight.switches.append((te, "off" if mode else "on"))
            mode = not mode
        tiny = count_tiny_segments(tiny, t0, te)
        t0 = te
    flight.state, flight.on = state_of(system, run.zeta, run.mag), mode
    if variational:
        flight.monodromy, flight.sensitivity = run.derivative()
    return flight


class GridRun:
    """The state of one `etd_flow`: the modes, the magnet states and, with ``variational``,
    their derivative (``Tz``, ``Tm``: ``N + 2`` columns, the start and the gains)."""

    def __init__(self, system: ShootingSystem, x0: Float, T: float, variational: bool) -> None:
        modal = system.modal
        assert modal is not None
        self.system, self.modal, self.x0, self.variational = system, modal, x0, variational
        opts, n, N = system.options, system.fast.n, system.size
        steps = max(opts.grid, math.ceil(T / opts.grid_step * (1.0 - 1e-12)))
        if steps > MAX_STEPS:
            from .shooting import ShootingError

            raise ShootingError(f"T = {T:.6g} s: the grid flow would take {steps} steps (at most "
                                f"{MAX_STEPS}, its dense output kept in memory): integrate shorter "
                                "spans", parameter="T")
        self.h = h = T / steps
        p, bz, c = system.modal_arrays
        self.full = ek.coefficients(p, bz, c, h)
        # the first steps in substeps growing by SUB_RATIO from |p| sub = SUB_START (fastest mode)
        fastest = float(np.max(np.abs(modal.p))) if modal.p.size else 0.0
        self.sub = SUB_START / fastest if fastest * h > SUB_START else 0.0
        self.fine = 0 if self.sub == 0 else 2 + math.ceil(math.log(h / self.sub) / math.log(SUB_RATIO))
        self.zeta = modal.to_modes(x0[:n, None])[:, 0].copy()
        self.mag = x0[n:].copy()
        K = N + 2 if variational else 1
        self.Tz = np.zeros((modal.p.size, K), dtype=np.complex128)
        self.Tm = np.zeros((3, K))
        if variational:
            self.Tz[:, :N] = modal.to_modes(np.eye(N)[:n])
            self.Tm[:, :N] = np.eye(N)[n:]

    def segment(self, t0: float, t_end: float, mode: bool, flight: Flight) -> tuple[int, float]:
        """Advance from ``t0`` towards ``t_end`` in ``mode`` to the first event (the kernel's
        ``(event, time)``), the segment and its dense output appended to ``flight``."""
        m = self.modal.p.size
        rows = int(math.ceil((t_end - t0) / self.h)) + 4 + self.fine
        rec = (np.empty(rows), np.empty((rows, m), dtype=np.complex128), np.empty((rows, 3)),
               np.zeros(1, dtype=np.int64))
        sub = self.sub if t0 == 0.0 else 0.0  # the initial layer is at the start only
        plan = (self.full, (t0, t_end, self.h, sub, SUB_RATIO), self.variational, rec)
        with interruptible():
            ev, te = ek.advance((self.zeta, self.mag, self.Tz, self.Tm), mode, self.system.packed,
                                self.system.modal_arrays, plan)
        flight.segments.append((t0, te, mode, GridSolution(self.system, mode,
                                                           (*rec[:3], int(rec[3][0])))))
        return int(ev), float(te)

    def switch(self, mode: bool) -> bool:
        """At the current reaching 0 (mode on) or the voltage turning positive (off): ``q`` set
        to exactly 0; False if the current only touches 0 with ``U >= 0`` (no switch), else
        the saltation matrix of the switch applied to the derivative (`ShootingSystem.saltation`)."""
        sysm, n, N = self.system, self.system.fast.n, self.system.size
        self.mag[2] = -sysm.plant.b
        y = state_of(sysm, self.zeta, self.mag)
        if mode and sysm.fast.voltage_off(y) >= 0:
            return False
        if self.variational:
            W = np.zeros((N + 2, N + 2))
            W[:n] = self.modal.from_modes(self.Tz, n)
            W[n:N] = self.Tm
            W[N:, N:] = np.eye(2)
            W = sysm.saltation(y, mode) @ W
            self.Tz[:] = self.modal.to_modes(W[:n])
            self.Tm[:] = W[n:N]
        return True

    def derivative(self) -> tuple[Float, Float]:
        """The monodromy (``N x N``) and the parameter sensitivity (``N x 2``)."""
        n, N = self.system.fast.n, self.system.size
        S = np.empty((N, N + 2))
        S[:n] = self.modal.from_modes(self.Tz, n)
        S[n:] = self.Tm
        return S[:, :N].copy(), S[:, N:].copy()


def state_of(system: ShootingSystem, zeta: Complex, mag: Float) -> Float:
    """The fast solver's state of modes ``zeta`` and magnet states ``mag``."""
    assert system.modal is not None
    n = system.fast.n
    y = np.empty(system.size)
    y[:n] = system.modal.from_modes(zeta[:, None], n)[:, 0]
    y[n:] = mag
    return y
