"""The reference solver: the published discretised convolution with the exact kernel (MODEL.md section 8).

With the exact kernel weights (:mod:`hlstab.nonlinear.kernel`): ``F`` linear
inside each step, the history part of the convolution (a dot product with the
hat weights) and the instantaneous part ``W_0 F_n``; the vehicle and the flux
by the trapezoidal rule (the ``Kd`` term integrated exactly, ``int Kd Delta' dt
= Kd (Delta_n - Delta_{n-1})``, while ``U`` is inside its limit); the gap from
the cubic ``Delta^3 - alpha Delta^2 + gamma C I^2 = 0`` (its admissible root:
the largest, continuous in time, :func:`_admissible_gap`), iterated with the
current equation.  Second order in the step.  :func:`solve` is the registry's
entry (:mod:`hlstab.nonlinear.solvers`): it computes the weights at
``plant.v``, then steps.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..plant import InitialState, Plant, SimulationError, Trajectory, require_finite, resolve_max_gap

if TYPE_CHECKING:
    from ...model.guideway import Guideway
    from ..kernel import ConvolutionWeights

__all__ = ["ReferenceOptions", "check_options", "simulate_reference", "solve", "step_for"]


@dataclass(frozen=True)
class ReferenceOptions:
    """Settings of the reference solver (SI).

    ``output_step``: spacing of the samples (s); ``time_step``: the largest
    step (s; rounded down to divide ``output_step``, :func:`step_for`);
    ``max_gap``: the gap above which the vehicle is lost (``None``: 20 x the
    nominal gap); ``max_steps``: the work budget (more steps are refused
    before the run starts).
    """

    output_step: float = 1e-3
    time_step: float = 2e-4
    max_gap: float | None = None
    max_steps: int = 50_000_000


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
    options: ReferenceOptions | None = None,
) -> Trajectory:
    """The published discretised convolution (MODEL.md section 8) with exact kernel weights.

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
    output_step, max_gap = opts.output_step, opts.max_gap
    check_options(duration, opts)
    initial.check(plant, max_gap)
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
    gmax = resolve_max_gap(plant, max_gap)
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
