"""The reference solver: the published discretised convolution with the exact kernel
(docs/model.md section 8).

With the exact kernel weights (`hlstab.nonlinear.kernel`): ``F`` linear
inside each step, the history part of the convolution (a dot product with the
hat weights) and the instantaneous part ``W_0 F_n``; the vehicle and the flux
by the trapezoidal rule (the ``Kd`` term integrated exactly, ``int Kd Delta' dt
= Kd (Delta_n - Delta_{n-1})``, while ``U`` is inside its limit); the gap from
the cubic ``Delta^3 - alpha Delta^2 + gamma C I^2 = 0`` (its admissible root:
the largest, continuous in time, `admissible_gap`), iterated with the
current equation.  Second order in the step.  `solve` is the registry's
entry (`hlstab.nonlinear.solvers`): it computes the weights at
``plant.v``, then steps.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..plant import (
    Float,
    InitialState,
    Plant,
    SimulationError,
    Trajectory,
    require_finite,
    resolve_max_gap,
)

if TYPE_CHECKING:
    from ...model.guideway import Guideway
    from ..kernel import ConvolutionWeights

__all__ = ["ReferenceOptions", "admissible_gap", "check_options", "simulate_reference", "solve", "step_for"]


@dataclass(frozen=True)
class ReferenceOptions:
    """Settings of the reference solver (SI).

    ``output_step``: spacing of the samples (s); ``time_step``: the largest
    step (s; rounded down to divide ``output_step``, `step_for`);
    ``max_gap``: the gap above which the vehicle is lost (``None``: 20 x the
    nominal gap); ``max_steps``: the work budget (more steps are refused
    before the run starts).
    """

    output_step: float = 1e-3
    time_step: float = 2e-4
    max_gap: float | None = None
    max_steps: int = 50_000_000


def admissible_gap(alpha: float, eps: float) -> float:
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


_admissible_gap = admissible_gap  # the name of earlier versions (tests)


@dataclass
class _Node:
    """The scheme's state at one node (SI): ``z = u - u_ss``, ``v = u'``, the gap ``D`` and its
    rate ``Dp``, ``q = I / Delta``, the current ``I``, the force ``F``, the unclipped voltage
    ``U`` and the beam deflection ``w = w0 - w0_ss`` under the vehicle."""

    z: float
    v: float
    D: float
    Dp: float
    q: float
    I: float
    F: float
    U: float
    w: float


class _Scheme:
    """Constants and the per-step pieces of the discretised convolution (``simulate_reference``)."""

    def __init__(self, plant: Plant, weights: ConvolutionWeights) -> None:
        self.plant = plant
        self.h = h = weights.h
        self.L = len(weights)
        self.Wr = weights.W[::-1].copy()  # Wr[L-1-m] = W[m]
        self.dWr = weights.dW[::-1].copy()
        self.P, self.dP = weights.P, weights.dP
        self.W0, self.dW0 = float(weights.W[0]), float(weights.dW[0])
        self.gam = self.W0 + h * h / (4.0 * plant.M)
        self.two_c = 2.0 * plant.C
        self.hR2 = 0.5 * h * plant.R
        self.limited = math.isfinite(plant.U_max)
        # plain floats bound once (the plant's derived values are properties): the step is hot
        self.M, self.Cm, self.gap, self.g = plant.M, plant.C, plant.gap, plant.g
        self.Kp, self.Kd, self.Umax = plant.Kp, plant.Kd, plant.U_max
        self.Mg, self.Uss, self.Iss = plant.weight, plant.U_ss, plant.I_ss

    def clip(self, U: float) -> float:
        Umax = self.Umax
        return min(max(U, -Umax), Umax) if self.limited else U

    def voltage(self, D: float, Dp: float) -> float:
        return self.Kp * (D - self.gap) + self.Kd * Dp + self.Uss

    def first(self, initial: InitialState) -> _Node:
        """Node 0: steady beam (``w = w' = 0``), displaced vehicle."""
        p = self.plant
        D = p.gap + initial.gap_offset
        I = p.I_ss + initial.current_offset
        q = I / D
        Dp = -initial.velocity_offset
        return _Node(z=-initial.gap_offset, v=initial.velocity_offset, D=D, Dp=Dp, q=q, I=I,
                     F=p.C * q * q, U=self.voltage(D, Dp), w=0.0)

    def history(self, Fd: Float, n: int) -> tuple[float, float]:
        """``H_n`` and its rate: the convolution of the past forces ``Fd[:n]`` (one dot product each)."""
        L = self.L
        k0 = max(1, n - L + 1)
        # history: lags m = n - k for k = k0 .. n - 1 -> W[n - k0] ... W[1]
        seg = Fd[k0:n]
        lo = L - 1 - (n - k0)
        # einsum, not np.dot: no BLAS threads spinning between the steps of this loop, and a
        # summation order that does not depend on the thread count or the alignment
        H = -float(np.einsum("i,i->", seg, self.Wr[lo : L - 1])) if n > k0 else 0.0
        Hp = -float(np.einsum("i,i->", seg, self.dWr[lo : L - 1])) if n > k0 else 0.0
        if n < L:
            H -= Fd[0] * self.P[n]
            Hp -= Fd[0] * self.dP[n]
        return H, Hp

    def alpha(self, prev: _Node, H: float) -> float:
        h = self.h
        return (self.gap + H + self.W0 * self.Mg - prev.z - h * prev.v
                - h * h / (4.0 * self.M) * prev.F + 0.5 * h * h * self.g)

    def iterate(self, prev: _Node, alpha: float, Hp: float) -> tuple[float, float, int]:
        """Fixed point ``I -> Delta (cubic) -> F, u', Delta', U -> q (flux) -> I``.

        Returns ``(q, I, iterations)``; ``q = nan`` when the gap closes (no admissible root).
        """
        h, M, Cm, gap, Kp, Kd = self.h, self.M, self.Cm, self.gap, self.Kp, self.Kd
        Mg, Uss, Umax, g, gam = self.Mg, self.Uss, self.Umax, self.g, self.gam
        two_c, hR2, tol = self.two_c, self.hR2, 1e-13 * self.Iss
        D_prev, q_prev, F_prev, U_prev, v_prev = prev.D, prev.q, prev.F, prev.U, prev.v
        I_prev = q_prev * D_prev
        I_it = I_prev
        q = q_prev
        for it in range(1, 51):
            D = admissible_gap(alpha, gam * Cm * I_it * I_it)
            if not D > 0:
                return math.nan, I_it, it
            F = Cm * I_it * I_it / (D * D)
            v = v_prev + 0.5 * h / M * (F_prev + F) - h * g
            Dp = Hp - self.dW0 * (F - Mg) - v
            U_raw = Kp * (D - gap) + Kd * Dp + Uss
            if self.limited and (abs(U_raw) > Umax or abs(U_prev) > Umax):
                IU = 0.5 * h * (self.clip(U_prev) + self.clip(U_raw))
            else:
                IU = 0.5 * h * Kp * (D_prev + D - 2.0 * gap) + Kd * (D - D_prev) + h * Uss
            q = (two_c * q_prev + IU - hR2 * I_prev) / (two_c + hR2 * D)
            if q <= 0.0:
                q = 0.0
            I_new = q * D
            if abs(I_new - I_it) <= tol:
                return q, I_new, it
            I_it = I_new
        return q, I_it, 50

    def advance(self, prev: _Node, H: float, Hp: float, q: float, I: float) -> _Node:
        """Node ``n`` from node ``n - 1`` and the converged ``q``: trapezoidal vehicle, beam."""
        h, Mg = self.h, self.Mg
        F = self.Cm * q * q
        v = prev.v + 0.5 * h / self.M * (prev.F + F) - h * self.g
        z = prev.z + 0.5 * h * (prev.v + v)
        w = H - self.W0 * (F - Mg)
        D = self.gap + w - z
        Dp = Hp - self.dW0 * (F - Mg) - v
        return _Node(z, v, D, Dp, q, I, F, self.Kp * (D - self.gap) + self.Kd * Dp + self.Uss, w)

    def contact(self, prev: _Node, alpha: float, H: float, n: int) -> tuple[_Node, float, float]:
        """Contact inside step ``n``: the node at the contact, its time and the impact speed.

        The gap predicted with the force of ``t_{n-1}`` is interpolated to zero.
        """
        h = self.h
        D_lin = alpha - self.gam * prev.F
        frac = min(max(prev.D / max(prev.D - D_lin, 1e-300), 0.0), 1.0)
        impact = (prev.D - D_lin) / h
        w = prev.w + frac * (H - self.W0 * (prev.F - self.Mg) - prev.w)
        node = _Node(z=self.gap + w, v=prev.v, D=0.0, Dp=-impact, q=prev.q, I=prev.q * prev.D,
                     F=prev.F, U=self.voltage(0.0, -impact), w=w)
        return node, (n - 1 + frac) * h, impact


class _Record:
    """The samples of the reference run at the output nodes, and the current's off intervals."""

    KEYS = ("z", "w", "D", "Dp", "I", "F", "U")

    def __init__(self, scheme: _Scheme, n_out: int, first: _Node) -> None:
        self.scheme = scheme
        self.rec = {k: np.zeros(n_out) for k in self.KEYS}
        self.j = 0
        self.off_start: list[float] = [0.0] if first.I <= 0 else []
        self.off_end: list[float] = []
        self.on = first.I > 0
        self.add(first)

    def add(self, node: _Node) -> None:
        j, rec = self.j, self.rec
        rec["z"][j], rec["w"][j], rec["D"][j], rec["Dp"][j] = node.z, node.w, node.D, node.Dp
        rec["I"][j], rec["F"][j], rec["U"][j] = node.I, node.F, self.scheme.clip(node.U)
        self.j += 1

    def switch(self, q: float, t: float) -> None:
        if self.on and q == 0.0:
            self.off_start.append(t)
            self.on = False
        elif not self.on and q > 0.0:
            self.off_end.append(t)
            self.on = True

    def arrays(self, stop_node: _Node | None) -> dict[str, Float]:
        arrays = {k: a[: self.j] for k, a in self.rec.items()}
        if stop_node is not None:  # the stop event is the last sample
            n = stop_node
            for key, val in (("z", n.z), ("w", n.w), ("D", n.D), ("Dp", n.Dp), ("I", n.I),
                             ("F", n.F), ("U", self.scheme.clip(n.U))):
                arrays[key] = np.append(arrays[key], val)
        return arrays

    def current_off(self) -> Float:
        if not self.off_start:
            return np.zeros((0, 2))
        off_end = self.off_end + [math.nan] * (len(self.off_start) - len(self.off_end))
        return np.column_stack([self.off_start, off_end])


def _steps(weights: ConvolutionWeights, duration: float, output_step: float) -> tuple[int, int]:
    """``(N, stride)``: the number of steps and the steps per output sample."""
    h = weights.h
    stride = output_step / h
    if abs(stride - round(stride)) > 1e-9 * stride:
        raise ValueError("output_step must be a whole number of reference steps")
    N = int(math.floor(duration / h * (1 + 1e-12)))
    if not weights.complete and len(weights) < N + 1:
        raise ValueError("kernel weights shorter than the run")
    return N, int(round(stride))


def simulate_reference(
    plant: Plant,
    weights: ConvolutionWeights,
    initial: InitialState,
    duration: float,
    options: ReferenceOptions | None = None,
) -> Trajectory:
    """The published discretised convolution (docs/model.md section 8) with exact kernel weights.

    ``weights.h`` is the step (``options.time_step`` is not used); ``options.output_step``
    must be a whole number of steps.
    At node ``n``: the history ``H_n = -(F_0 - M g) P_n - sum_{k<n} (F_k - M g) W_{n-k}``
    (one dot product); ``Delta_n = alpha_n - gamma F_n`` with ``gamma = W_0 + h^2/(4M)``
    (beam instantaneous part plus the trapezoidal vehicle); with ``F_n = C I_n^2 /
    Delta_n^2`` that is the cubic ``Delta^3 - alpha Delta^2 + gamma C I^2 = 0``.  The
    current follows from the trapezoidal flux equation, the pair is iterated to
    convergence (the coupling per step is weak: a few iterations).
    """
    opts = options or ReferenceOptions()
    check_options(duration, opts)
    initial.check(plant, opts.max_gap)
    N, stride = _steps(weights, duration, opts.output_step)
    scheme = _Scheme(plant, weights)
    h, gmax = scheme.h, resolve_max_gap(plant, opts.max_gap)
    Fd = np.zeros(N + 1)  # F_k - M g
    node = scheme.first(initial)
    Mg = scheme.Mg
    Fd[0] = node.F - Mg
    record = _Record(scheme, len(range(0, N + 1, stride)), node)
    stop: str | None = None
    stop_time = impact = math.nan
    iters = n_last = 0
    wall = _time.perf_counter()
    for n in range(1, N + 1):
        n_last = n
        H, Hp = scheme.history(Fd, n)
        alpha = scheme.alpha(node, H)
        q, I, it = scheme.iterate(node, alpha, Hp)
        iters += it
        if not q >= 0.0:  # the gap closed inside the step
            node, stop_time, impact = scheme.contact(node, alpha, H, n)
            stop = "collision"
            break
        node = scheme.advance(node, H, Hp, q, I)
        Fd[n] = node.F - Mg
        record.switch(q, n * h)
        if node.D > gmax:
            stop, stop_time = "lost", n * h
            break
        if n % stride == 0:
            record.add(node)
    wall = _time.perf_counter() - wall
    # the same sample times as the fast solver's
    t: Float = opts.output_step * np.arange(record.j, dtype=np.float64)
    if stop is not None:
        t = np.append(t, stop_time)
    arrays = record.arrays(node if stop is not None else None)
    return Trajectory(
        time=t, gap=arrays["D"], gap_rate=arrays["Dp"], u=plant.u_ss + arrays["z"],
        w0=plant.w0_ss + arrays["w"], current=arrays["I"], voltage=arrays["U"],
        force=arrays["F"], stop=stop, stop_time=stop_time, impact_speed=impact,
        current_off=record.current_off(),
        stats={"steps": n_last, "iterations": iters, "wall_time": wall, "time_step": h,
               "memory_steps": scheme.L if weights.complete else n_last + 1},
    )


def check_options(duration: float, options: ReferenceOptions) -> None:
    """Refuse settings that are not finite and positive, or more than ``max_steps`` steps."""
    checks = (("duration", duration), ("output_step", options.output_step),
              ("time_step", options.time_step))
    for name, value in checks:
        if not (math.isfinite(value) and value > 0):
            raise SimulationError(f"{name} = {value!r}: must be a finite number > 0", parameter=name)
    steps = duration / min(options.time_step, options.output_step)
    if steps > options.max_steps:
        raise SimulationError(
            f"time_step = {options.time_step:g} s: {steps:.3g} steps over {duration:g} s, more than "
            f"the {options.max_steps:.3g} allowed; increase time_step or shorten the run",
            parameter="time_step")


def step_for(options: ReferenceOptions) -> float:
    """The step: ``time_step`` rounded down to divide ``output_step`` (s)."""
    per_out = max(1, int(math.ceil(options.output_step / options.time_step * (1 - 1e-12))))
    return options.output_step / per_out


def solve(plant: Plant, guideway: Guideway, initial: InitialState, duration: float,
          options: ReferenceOptions) -> Trajectory:
    """Kernel weights of ``guideway`` at ``plant.v`` and the step of ``options``, then step."""
    from ..kernel import kernel_weights

    require_finite("v", plant.v, 0.0)
    check_options(duration, options)
    h = step_for(options)
    n_steps = int(math.floor(duration / h * (1 + 1e-12))) + 1
    weights = kernel_weights(guideway, plant.v, h, n_steps + 1)
    return simulate_reference(plant, weights, initial, duration, options)
