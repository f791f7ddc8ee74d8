"""The reference solver with ``N`` magnets: the published discretised convolution with one
exact kernel per pair (docs/model.md sections 8 and 14).

The single magnet's scheme (`hlstab.nonlinear.solvers.reference`) with matrices: the beam
under magnet ``i`` is

    w_i(t_n) - w_ss,i = -sum_j [ (F_j,0 - F_ss,j) P_ij[n] + sum_{k=1}^{n} (F_j,k - F_ss,j) W_ij[n-k] ]

with the hat weights ``W_ij`` of ``G(x_i - x_j, t)`` (`hlstab.nonlinear.kernel.cross_weights`,
from the exact cross receptance), the body by the trapezoidal rule in its coordinates
(`hlstab.nonlinear.array_plant`), so that ``Delta = alpha - Gamma F`` with ``Gamma = W_0 +
h^2 S / 4`` (``S`` the inverse-mass matrix).  Each magnet's gap is the admissible root of
its own cubic ``Delta^3 - alpha'_i Delta^2 + Gamma_ii C I_i^2 = 0`` with ``alpha'_i = alpha_i -
sum_{j != i} Gamma_ij F_j``; the magnets' currents, gaps and forces are iterated together
(the coupling within a step is weak, ``Gamma_ij dF/dDelta ~ 1e-5``).  Second order in the
step.  A collision at any magnet stops the run and names it.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..array_plant import ArrayPlant, ArrayTrajectory, body_offsets, offsets_of
from ..plant import Float, InitialState
from .reference import ReferenceOptions, admissible_gap, check_options, step_for

if TYPE_CHECKING:
    from ..kernel import ConvolutionWeights

__all__ = ["PairWeights", "pair_weights", "simulate_array_reference", "solve_array_reference"]


class PairWeights:
    """The hat weights of every pair, ``N x N x L`` (`hlstab.nonlinear.kernel.ConvolutionWeights`
    of ``G(x_i - x_j, t)`` for entry ``(i, j)``)."""

    def __init__(self, table: list[list[ConvolutionWeights]]) -> None:
        self.h = float(table[0][0].h)
        L = min(len(w) for row in table for w in row)
        self.complete = all(w.complete for row in table for w in row)
        self.L = L
        self.W = np.array([[w.W[:L] for w in row] for row in table])
        self.dW = np.array([[w.dW[:L] for w in row] for row in table])
        self.P = np.array([[w.P[:L] for w in row] for row in table])
        self.dP = np.array([[w.dP[:L] for w in row] for row in table])


def pair_weights(guideway: Any, positions: Float, v: float, h: float, n: int) -> PairWeights:
    """`PairWeights` of ``guideway`` (a model guideway) for magnets at ``positions`` (m): the
    beam's cross kernels by `hlstab.nonlinear.kernel.cross_weights` (one per distinct
    offset), one shared kernel for a guideway that is one point (lumped, rigid)."""
    from ..kernel import cross_weights, kernel_weights

    x = np.asarray(positions, dtype=float)
    X = x[:, None] - x[None, :]
    if guideway.has_cuts:  # waves along the guideway (the beam): one kernel per offset
        xs, inv = np.unique(X, return_inverse=True)
        ws = cross_weights(guideway, v, xs, h, n)
        inv = inv.reshape(X.shape)
        return PairWeights([[ws[int(inv[i, j])] for j in range(x.size)] for i in range(x.size)])
    w = kernel_weights(guideway, v, h, n)
    return PairWeights([[w] * x.size for _ in range(x.size)])


@dataclass
class _Node:
    """The scheme's state at one node, per magnet (``N``) and body coordinate (``nb``): body
    ``qb``, ``pb``; gaps ``D``, rates ``Dp``, ``q = I / Delta``, ``I``, ``F``, unclipped ``U``,
    beam deflection ``w = w - w_ss``."""

    qb: Float
    pb: Float
    D: Float
    Dp: Float
    q: Float
    I: Float
    F: Float
    U: Float
    w: Float

    def row(self, scheme: _Scheme) -> dict[str, Float]:
        """The recorded values (``u`` the magnets' displacement deviations)."""
        return {"u": scheme.Bb @ self.qb, "w": self.w, "D": self.D, "Dp": self.Dp, "I": self.I,
                "F": self.F, "U": scheme.clip(self.U)}


class _Scheme:
    """Constants and the per-step pieces of the matrix convolution (`simulate_array_reference`)."""

    def __init__(self, plant: ArrayPlant, weights: PairWeights) -> None:
        self.plant = p = plant
        self.h = h = weights.h
        self.L = weights.L
        self.weights = weights
        self.Bb, self.wb = p.body_B, p.body_w
        S = (self.Bb * self.wb[None, :]) @ self.Bb.T
        self.S = S
        self.W0, self.dW0 = weights.W[:, :, 0], weights.dW[:, :, 0]
        self.Gam = self.W0 + 0.25 * h * h * S
        self.gam_ii = np.diag(self.Gam).copy()
        self.Goff = self.Gam - np.diag(self.gam_ii)
        self.Wr = weights.W[:, :, ::-1].copy()
        self.dWr = weights.dW[:, :, ::-1].copy()
        self.limited = math.isfinite(p.U_max)
        self.tol = 1e-13 * float(p.I_ss.max())

    def clip(self, U: Float) -> Float:
        return np.clip(U, -self.plant.U_max, self.plant.U_max) if self.limited else U

    def first(self, initial: InitialState) -> _Node:
        """Node 0: steady beam, displaced body."""
        p = self.plant
        d0 = offsets_of(initial, p.n)
        qb = body_offsets(p, d0)
        pb = body_offsets(p, -np.full(p.n, initial.velocity_offset))
        D = p.gap + d0
        I = p.I_ss + initial.current_offset
        q = I / D
        Dp = -(self.Bb @ pb)
        return _Node(qb, pb, D, Dp, q, I, p.C * q * q, p.Kp * (D - p.gap) + p.Kd * Dp + p.U_ss,
                     np.zeros(p.n))

    def history(self, Fd: Float, n: int) -> tuple[Float, Float]:
        """``H_n`` and its rate for every magnet: the convolution of the past forces."""
        L, N = self.L, self.plant.n
        k0 = max(1, n - L + 1)
        lo = L - 1 - (n - k0)
        if n > k0:
            seg = Fd[:, k0:n]
            H = -np.einsum("jk,ijk->i", seg, self.Wr[:, :, lo:L - 1])
            Hp = -np.einsum("jk,ijk->i", seg, self.dWr[:, :, lo:L - 1])
        else:
            H, Hp = np.zeros(N), np.zeros(N)
        if n < L:
            H = H - np.einsum("j,ij->i", Fd[:, 0], self.weights.P[:, :, n])
            Hp = Hp - np.einsum("j,ij->i", Fd[:, 0], self.weights.dP[:, :, n])
        return H, Hp

    def base(self, prev: _Node, H: Float) -> Float:
        """``alpha`` of every magnet before the others' instantaneous forces."""
        p, h = self.plant, self.h
        return (p.gap + H + self.Gam @ p.forces - self.Bb @ (prev.qb + h * prev.pb)
                - 0.25 * h * h * (self.S @ (prev.F - p.forces)))

    def iterate(self, prev: _Node, base: Float, Hp: Float) -> tuple[Float, Float, int, int]:
        """Fixed point over every magnet: ``I -> Delta (cubics) -> F, body, Delta', U -> q -> I``.
        Returns ``(q, I, iterations, closed)``; ``closed >= 0`` the magnet whose gap closed."""
        p, h = self.plant, self.h
        Cm, gap, Kp, Kd, Uss, Fss = p.C, p.gap, p.Kp, p.Kd, p.U_ss, p.forces
        two_c, hR2 = 2.0 * Cm, 0.5 * h * p.R
        I_it, F_it = prev.I.copy(), prev.F.copy()
        q = prev.q
        for it in range(1, 51):
            alpha = base - self.Goff @ F_it
            D = np.array([admissible_gap(float(alpha[i]), float(self.gam_ii[i] * Cm * I_it[i] ** 2))
                          for i in range(p.n)])
            if not np.all(D > 0):
                return q, I_it, it, int(np.argmax(~(D > 0)))
            F = Cm * I_it * I_it / (D * D)
            pb = prev.pb + 0.5 * h * self.wb * (self.Bb.T @ (prev.F + F - 2.0 * Fss))
            Dp = Hp - self.dW0 @ (F - Fss) - self.Bb @ pb
            U = Kp * (D - gap) + Kd * Dp + Uss
            if self.limited and (np.any(np.abs(U) > p.U_max) or np.any(np.abs(prev.U) > p.U_max)):
                IU = 0.5 * h * (self.clip(prev.U) + self.clip(U))
            else:
                IU = 0.5 * h * Kp * (prev.D + D - 2.0 * gap) + Kd * (D - prev.D) + h * Uss
            q = np.maximum((two_c * prev.q + IU - hR2 * prev.I) / (two_c + hR2 * D), 0.0)
            I_new = q * D
            F_new = Cm * q * q
            done = (np.abs(I_new - I_it).max() <= self.tol
                    and np.abs(F_new - F_it).max() <= 1e-12 * Fss.max())
            I_it, F_it = I_new, F_new
            if done:
                break
        return q, I_it, it, -1

    def advance(self, prev: _Node, H: Float, Hp: Float, q: Float) -> _Node:
        """Node ``n`` from node ``n - 1`` and the converged ``q``: trapezoidal body, beam."""
        p, h = self.plant, self.h
        F = p.C * q * q
        pb = prev.pb + 0.5 * h * self.wb * (self.Bb.T @ (prev.F + F - 2.0 * p.forces))
        qb = prev.qb + 0.5 * h * (prev.pb + pb)
        w = H - self.W0 @ (F - p.forces)
        D = p.gap + w - self.Bb @ qb
        Dp = Hp - self.dW0 @ (F - p.forces) - self.Bb @ pb
        return _Node(qb, pb, D, Dp, q, q * D, F, p.Kp * (D - p.gap) + p.Kd * Dp + p.U_ss, w)

    def contact(self, prev: _Node, base: Float, H: Float, i: int) -> tuple[_Node, float, float]:
        """Contact of magnet ``i`` inside the step: the node there, the step fraction and the
        impact speed (its gap predicted with the forces of ``t_{n-1}``, interpolated to 0; the
        other magnets keep their values of ``t_{n-1}``)."""
        p = self.plant
        D_lin = base[i] - self.Goff[i] @ prev.F - self.gam_ii[i] * prev.F[i]
        frac = min(max(prev.D[i] / max(prev.D[i] - D_lin, 1e-300), 0.0), 1.0)
        impact = float((prev.D[i] - D_lin) / self.h)
        w = prev.w + frac * (H - self.W0 @ (prev.F - p.forces) - prev.w)
        D, Dp = prev.D.copy(), prev.Dp.copy()
        D[i], Dp[i] = 0.0, -impact
        node = _Node(prev.qb, prev.pb, D, Dp, prev.q, prev.I, prev.F,
                     p.Kp * (D - p.gap) + p.Kd * Dp + p.U_ss, w)
        return node, frac, impact


class _Record:
    """The samples at the output nodes and the currents' off intervals (per magnet)."""

    KEYS = ("u", "w", "D", "Dp", "I", "F", "U")

    def __init__(self, scheme: _Scheme, n_out: int, first: _Node) -> None:
        N = scheme.plant.n
        self.scheme = scheme
        self.rec = {k: np.zeros((n_out, N)) for k in self.KEYS}
        self.j = 0
        self.on = first.I > 0
        self.off: list[list[float]] = [[0.0, math.nan, float(i)] for i in np.nonzero(~self.on)[0]]
        self.add(first)

    def add(self, node: _Node) -> None:
        for key, val in node.row(self.scheme).items():
            self.rec[key][self.j] = val
        self.j += 1

    def switch(self, q: Float, t: float) -> None:
        for i in range(q.size):
            if self.on[i] and q[i] == 0.0:
                self.off.append([t, math.nan, float(i)])
                self.on[i] = False
            elif not self.on[i] and q[i] > 0.0:
                for r in reversed(self.off):
                    if int(r[2]) == i and math.isnan(r[1]):
                        r[1] = t
                        break
                self.on[i] = True


def simulate_array_reference(
    plant: ArrayPlant,
    weights: PairWeights,
    initial: InitialState,
    duration: float,
    options: ReferenceOptions | None = None,
) -> ArrayTrajectory:
    """The discretised convolution of the module docstring; ``weights.h`` is the step,
    ``options.output_step`` a whole number of steps; ``initial`` an
    `hlstab.nonlinear.array_plant.ArrayInitialState` for per-magnet offsets."""
    opts = options or ReferenceOptions()
    check_options(duration, opts)
    gmax = 20.0 * plant.gap if opts.max_gap is None else float(opts.max_gap)
    plant.check(initial, gmax)
    h = weights.h
    stride_f = opts.output_step / h
    if abs(stride_f - round(stride_f)) > 1e-9 * stride_f:
        raise ValueError("output_step must be a whole number of reference steps")
    stride = int(round(stride_f))
    n_steps = int(math.floor(duration / h * (1 + 1e-12)))
    if not weights.complete and weights.L < n_steps + 1:
        raise ValueError("kernel weights shorter than the run")
    scheme = _Scheme(plant, weights)
    node = scheme.first(initial)
    Fd = np.zeros((plant.n, n_steps + 1))
    Fd[:, 0] = node.F - plant.forces
    record = _Record(scheme, len(range(0, n_steps + 1, stride)), node)
    stop: str | None = None
    stop_time = impact = math.nan
    stop_magnet: int | None = None
    stop_node: _Node | None = None
    iters = n_last = 0
    wall = _time.perf_counter()
    for n in range(1, n_steps + 1):
        n_last = n
        H, Hp = scheme.history(Fd, n)
        base = scheme.base(node, H)
        q, _, it, closed = scheme.iterate(node, base, Hp)
        iters += it
        if closed >= 0:
            stop_node, frac, impact = scheme.contact(node, base, H, closed)
            stop, stop_time, stop_magnet = "collision", (n - 1 + frac) * h, closed
            break
        node = scheme.advance(node, H, Hp, q)
        Fd[:, n] = node.F - plant.forces
        record.switch(q, n * h)
        if np.any(node.D > gmax):
            stop, stop_time, stop_magnet, stop_node = "lost", n * h, int(np.argmax(node.D)), node
            break
        if n % stride == 0:
            record.add(node)
    wall = _time.perf_counter() - wall
    t: Float = opts.output_step * np.arange(record.j, dtype=np.float64)
    arrays = {k: a[:record.j] for k, a in record.rec.items()}
    if stop_node is not None:
        t = np.append(t, stop_time)
        row = stop_node.row(scheme)
        arrays = {k: np.vstack([arrays[k], row[k][None, :]]) for k in arrays}
    off = record.off
    return ArrayTrajectory(
        time=t, gap=arrays["D"], gap_rate=arrays["Dp"], u=plant.u_ss[None, :] + arrays["u"],
        w0=plant.w_ss[None, :] + arrays["w"], current=arrays["I"], voltage=arrays["U"],
        force=arrays["F"], positions=plant.positions.copy(), stop=stop, stop_time=stop_time,
        impact_speed=impact, stop_magnet=stop_magnet,
        current_off=np.array([[r[0], r[1]] for r in off]) if off else np.zeros((0, 2)),
        current_off_magnet=np.array([int(r[2]) for r in off], dtype=np.int64),
        stats={"steps": n_last, "iterations": iters, "wall_time": wall, "time_step": h})


def solve_array_reference(plant: ArrayPlant, guideway: Any, initial: InitialState,
                          duration: float, options: ReferenceOptions) -> ArrayTrajectory:
    """Pair weights of ``guideway`` at ``plant.v`` and the step of ``options``, then step."""
    check_options(duration, options)
    h = step_for(options)
    n_steps = int(math.floor(duration / h * (1 + 1e-12))) + 1
    weights = pair_weights(guideway, plant.positions, plant.v, h, n_steps + 1)
    return simulate_array_reference(plant, weights, initial, duration, options)

