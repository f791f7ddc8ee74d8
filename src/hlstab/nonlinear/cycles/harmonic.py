"""Harmonic balance with the exact receptance (docs/model.md section 13, method 1).

Unknowns (scaled, real): the harmonics ``0..N`` of the gap ``Delta`` and of
``q = I / Delta`` (so ``F = C q^2``, docs/model.md section 11) and ``omega``.
A function ``x`` of the phase ``theta = omega t`` is ``x = a0 + 2 Re sum_k X_k
e^{i k theta}``, stored as ``[a0, Re X_1..X_N, Im X_1..X_N]``.

Equations:

* guideway and vehicle, harmonic ``k >= 1``: the beam ``W_k = -G0hat(i k omega) F_k``
  and the vehicle ``U_k = F_k / (M (i k omega)^2)`` give
  ``Delta_k + Y(i k omega) F_k = 0`` with the compliance ``Y = G0hat + 1/(M s^2)``;
  the mean ``F_0 = M g`` (the vehicle's mean position is free, the mean gap is set
  by the magnet);
* the coil (flux ``2 C q``, Kirchhoff): ``nu = 2 C dq/dt - U + R q Delta = 0``
  with ``U = Kp (Delta - Delta_ss) + Kd dDelta/dt + U_ss``, evaluated on a time
  grid of the period and projected on the harmonics (alternating frequency-time);
* the clamp ``I >= 0`` exactly as a complementarity: ``q >= 0``, ``nu >= 0`` (the
  power stage's reaction that holds the current at 0 while the voltage would
  drive it negative), ``q nu = 0``, i.e. ``min(s_q q, nu) = 0`` on the grid
  (``s_q = R Delta_ss`` puts both in volts) with ``F = C max(q, 0)^2``: the
  residual is semismooth and Newton uses its generalised (active-set) Jacobian;
  without the clamp ``nu = 0`` on the whole grid;
* the phase condition ``Im Delta_1 = 0``.

The Jacobian is the exact AFT Jacobian (pointwise derivatives on the grid,
projected), ``dR/dp`` exact for the gains and by a central difference for the
speed. Floquet multipliers come from `hlstab.nonlinear.cycles.hill`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ...model.guideway import Guideway
from ...model.suspension import MagnetSuspension
from .hill import Floquet, HillCoefficients, floquet
from .orbit import UNIT_CIRCLE_TOL, PeriodicOrbit

__all__ = ["PARAMETERS", "HarmonicBalance", "Harmonics"]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

#: the continuation parameters this corrector knows (SI: V/m, V s/m, m/s)
PARAMETERS = ("kp", "kd", "v")


@dataclass(frozen=True)
class Harmonics:
    """Real trigonometric basis of ``N`` harmonics on ``n_time`` grid points of the phase."""

    N: int
    n_time: int
    theta: Float = field(init=False, repr=False)
    E: Float = field(init=False, repr=False)  # values   (n_time, 2N+1)
    Et: Float = field(init=False, repr=False)  # d/dtheta (n_time, 2N+1)
    P: Float = field(init=False, repr=False)  # projection (2N+1, n_time), P @ E = I

    def __post_init__(self) -> None:
        if self.N < 1:
            raise ValueError(f"harmonics: need at least 1, got {self.N}")
        if self.n_time < 4 * self.N + 2:
            raise ValueError(f"time_samples: need at least 4 N + 2 = {4 * self.N + 2}, got {self.n_time}")
        th = 2.0 * np.pi * np.arange(self.n_time) / self.n_time
        k = np.arange(1, self.N + 1)
        c, s = np.cos(np.outer(th, k)), np.sin(np.outer(th, k))
        one = np.ones((self.n_time, 1))
        object.__setattr__(self, "theta", th)
        object.__setattr__(self, "E", np.hstack([one, 2 * c, -2 * s]))
        object.__setattr__(self, "Et", np.hstack([0 * one, -2 * k * s, -2 * k * c]))
        object.__setattr__(self, "P", np.vstack([one.T, c.T, -s.T]) / self.n_time)

    @property
    def size(self) -> int:
        return 2 * self.N + 1

    def complex_of(self, x: Float) -> Complex:
        """``X_1..X_N`` of real coefficients ``x`` (leading axis)."""
        return x[1:self.N + 1] + 1j * x[self.N + 1:]

    def evaluate(self, x: Float, n: int) -> Float:
        """The function of coefficients ``x`` on ``n`` uniform phases (``n > 2N``)."""
        spec = np.zeros(n // 2 + 1, dtype=np.complex128)
        spec[0] = x[0] * n
        spec[1:self.N + 1] = self.complex_of(x) * n
        return np.fft.irfft(spec, n)


@dataclass
class HarmonicBalance:
    """The harmonic-balance `CycleProblem` of the PD magnet on ``guideway`` (SI).

    ``parameter`` is the continuation parameter (``"kp"``, ``"kd"`` or ``"v"``);
    the other two of ``kp``, ``kd``, ``v`` are fixed at the given values.
    ``omega_ref`` scales the frequency unknown. ``clamp``: the current clamp
    ``I >= 0`` (complementarity, module docstring). ``hill_harmonics``: the Hill
    matrix's truncation (at most ``harmonics``; the exponents of a smooth orbit converge
    much faster than its waveform).
    """

    suspension: MagnetSuspension
    guideway: Guideway
    kp: float
    kd: float
    v: float
    parameter: str
    harmonics: int = 12
    time_samples: int = 0
    omega_ref: float = 50.0
    clamp: bool = True
    hill_harmonics: int = 16
    hill_options: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.parameter not in PARAMETERS:
            raise ValueError(f"parameter: must be one of {PARAMETERS}, got {self.parameter!r}")
        n_t = self.time_samples or int(2 ** np.ceil(np.log2(8 * self.harmonics + 8)))
        self.basis = Harmonics(self.harmonics, n_t)
        self.n = 2 * self.basis.size + 1
        #: the last orbit's Floquet exponents, seeds for the next (a branch moves slowly)
        self.last_exponents: Complex | None = None
        self.last_floquet: Floquet | None = None

    # ---- bookkeeping
    def gains(self, p: float) -> tuple[float, float, float]:
        """``(kp, kd, v)`` at parameter value ``p``."""
        kp, kd, v = self.kp, self.kd, self.v
        if self.parameter == "kp":
            kp = p
        elif self.parameter == "kd":
            kd = p
        else:
            v = p
        return kp, kd, v

    @property
    def p_scale(self) -> float:
        """A natural scale of the parameter (for the arclength norm)."""
        sus = self.suspension
        return {"kp": sus.Kp_min, "kd": sus.Kp_min / sus.a, "v": 100.0}[self.parameter]

    def split(self, y: Float) -> tuple[Float, Float, float]:
        """Gap coefficients (m), ``q`` coefficients (A/m) and ``omega`` (rad/s)."""
        m = self.basis.size
        sus = self.suspension
        return y[:m] * sus.gap, y[m:2 * m] * sus.b, float(y[-1]) * self.omega_ref

    def pack(self, gap: Float, q: Float, omega: float) -> Float:
        sus = self.suspension
        return np.concatenate([gap / sus.gap, q / sus.b, [omega / self.omega_ref]])

    def guess(self, amplitude: float, omega: float, kp: float, kd: float) -> Float:
        """The linear Hopf mode of gap amplitude ``amplitude`` about the equilibrium."""
        sus = self.suspension
        m, N = self.basis.size, self.basis.N
        s0 = 1j * omega
        re = (kp - sus.Kp_min + kd * s0) / (2 * sus.C * (s0 + sus.a))
        gap, q = np.zeros(m), np.zeros(m)
        gap[0], q[0] = sus.gap, sus.b
        gap[1] = 0.5 * amplitude
        q[1], q[N + 1] = 0.5 * amplitude * re.real, 0.5 * amplitude * re.imag
        return self.pack(gap, q, omega)

    # ---- the grid
    def _compliance(self, omega: float, v: float) -> tuple[Complex, Complex]:
        """``Y(i k omega)`` and ``dY/domega`` for ``k = 1..N``."""
        k = np.arange(1, self.basis.N + 1)
        s = 1j * k * omega
        g, dg = self.guideway.receptance_and_derivative(s, v)
        M = self.suspension.M
        return g + 1.0 / (M * s * s), 1j * k * (dg - 2.0 / (M * s**3))

    def _grid(self, y: Float, p: float, active: NDArray[np.bool_] | None = None) -> dict[str, Float]:
        sus = self.suspension
        B = self.basis
        gap_c, q_c, omega = self.split(y)
        kp, kd, _ = self.gains(p)
        d, dt = B.E @ gap_c, omega * (B.Et @ gap_c)
        q, qt = B.E @ q_c, omega * (B.Et @ q_c)
        qp = np.maximum(q, 0.0) if self.clamp else q
        nu = 2 * sus.C * qt - (kp * (d - sus.gap) + kd * dt + sus.U_ss) + sus.R * q * d
        sq = sus.R * sus.gap
        on = (sq * q >= nu) if self.clamp else np.ones(q.shape, dtype=bool)
        if active is not None:
            on = np.asarray(active, dtype=bool)
        return {"d": d, "dt": dt, "q": q, "qt": qt, "qp": qp, "nu": nu,
                "on": on.astype(float), "omega": np.array(omega), "kp": np.array(kp), "kd": np.array(kd)}

    # ---- CycleProblem
    def active_set(self, y: Float, p: float) -> NDArray[np.bool_]:
        """The grid points where the coil equation holds (``nu = 0``; elsewhere the clamp
        holds the current at 0): the piece of the semismooth residual ``y`` lies on."""
        return self._grid(y, p)["on"] > 0.5

    def residual(self, y: Float, p: float, active: NDArray[np.bool_] | None = None) -> Float:
        """The residual; with ``active`` (`active_set`) that of the smooth piece with this
        active set frozen (equal to the residual where ``y`` lies on that piece)."""
        sus = self.suspension
        B = self.basis
        N = B.N
        g = self._grid(y, p, active)
        gap_c, _, omega = self.split(y)
        _, _, v = self.gains(p)
        Fc = B.P @ (sus.C * g["qp"] ** 2)
        Y, _ = self._compliance(omega, v)
        mech_k = (B.complex_of(gap_c) + Y * B.complex_of(Fc)) / sus.gap
        mech0 = (Fc[0] - sus.M * sus.g) / (sus.M * sus.g)
        sq = sus.R * sus.gap
        ncp = np.where(g["on"] > 0.5, g["nu"], sq * g["q"])
        elec = (B.P @ ncp) / sus.U_ss
        return np.concatenate([[mech0], mech_k.real, mech_k.imag, elec, [gap_c[N + 1] / sus.gap]])

    def jacobian(self, y: Float, p: float, active: NDArray[np.bool_] | None = None) -> tuple[Float, Float]:
        """``dR/dy`` (the generalised, active-set Jacobian) and ``dR/dp``; with ``active``
        those of the smooth piece with that active set frozen."""
        sus = self.suspension
        B = self.basis
        N, m = B.N, B.size
        g = self._grid(y, p, active)
        gap_c, q_c, omega = self.split(y)
        kp, kd, v = self.gains(p)
        on = g["on"]
        sq = sus.R * sus.gap
        E, Et = B.E, B.Et
        # force: dF/dq on the grid, projected
        dF = B.P @ ((2 * sus.C * g["qp"])[:, None] * E) * sus.b  # (m, m) per scaled q
        Fc = B.P @ (sus.C * g["qp"] ** 2)
        Y, dY = self._compliance(omega, v)
        J = np.zeros((self.n, self.n))
        J[0, m:2 * m] = dF[0] / (sus.M * sus.g)
        rows_r, rows_i = slice(1, N + 1), slice(N + 1, 2 * N + 1)
        dFk = dF[1:N + 1] + 1j * dF[N + 1:]  # (N, m)
        ymix = Y[:, None] * dFk / sus.gap
        J[rows_r, m:2 * m], J[rows_i, m:2 * m] = ymix.real, ymix.imag
        eye = np.eye(m)
        J[rows_r, :m] += eye[1:N + 1]
        J[rows_i, :m] += eye[N + 1:]
        dmech_w = dY * B.complex_of(Fc) / sus.gap * self.omega_ref
        J[rows_r, -1], J[rows_i, -1] = dmech_w.real, dmech_w.imag
        # coil / complementarity
        d_nu_d = (-kp + sus.R * g["q"])[:, None] * E - (kd * omega) * Et
        d_nu_q = (sus.R * g["d"])[:, None] * E + (2 * sus.C * omega) * Et
        d_nu_w = (2 * sus.C * g["qt"] - kd * g["dt"]) / omega
        er = slice(2 * N + 1, 2 * N + 1 + m)
        J[er, :m] = B.P @ (on[:, None] * d_nu_d) * sus.gap / sus.U_ss
        J[er, m:2 * m] = B.P @ (on[:, None] * d_nu_q + ((1 - on) * sq)[:, None] * E) * sus.b / sus.U_ss
        J[er, -1] = B.P @ (on * d_nu_w) * self.omega_ref / sus.U_ss
        J[-1, N + 1] = 1.0
        # parameter
        if self.parameter in ("kp", "kd"):
            dp = self.gain_derivatives(y, p, active, g)[self.parameter]
        else:
            h = 1e-6 * max(abs(p), 1.0)
            dp = (self.residual(y, p + h, active) - self.residual(y, p - h, active)) / (2 * h)
        return J, dp

    def gain_derivatives(self, y: Float, p: float, active: NDArray[np.bool_] | None = None,
                         grid: dict[str, Float] | None = None) -> dict[str, Float]:
        """``dR/dKp`` and ``dR/dKd`` (exact: the gains enter the coil rows linearly)."""
        sus = self.suspension
        B = self.basis
        g = grid if grid is not None else self._grid(y, p, active)
        er = slice(2 * B.N + 1, 2 * B.N + 1 + B.size)
        out = {}
        for name, signal in (("kp", g["d"] - sus.gap), ("kd", g["dt"])):
            d = np.zeros(self.n)
            d[er] = B.P @ (g["on"] * -signal) / sus.U_ss
            out[name] = d
        return out

    def hill_coefficients(self, y: Float, p: float) -> HillCoefficients:
        """The periodic coefficients of the linearisation about the orbit."""
        sus = self.suspension
        g = self._grid(y, p)
        _, _, omega = self.split(y)
        kp, kd, v = self.gains(p)
        return HillCoefficients(
            suspension=sus, guideway=self.guideway, v=v, kp=kp, kd=kd, omega=omega,
            N=min(self.basis.N, self.hill_harmonics), f_q=2 * sus.C * g["qp"], on=g["on"],
            q=g["q"], d=g["d"],
        )

    def orbit_shape(self, y: Float, p: float) -> PeriodicOrbit:
        """The orbit without its multipliers (the continuation's optional fast path)."""
        return self.orbit(y, p, multipliers=False)

    def orbit(self, y: Float, p: float, multipliers: bool = True, n_time: int = 0) -> PeriodicOrbit:
        """The orbit on ``n_time`` points (default: 8 per highest harmonic, at least 512)
        with its Floquet multipliers by Hill's method."""
        sus = self.suspension
        gap_c, q_c, omega = self.split(y)
        n = n_time or max(512, 16 * self.basis.N)
        theta = 2 * np.pi * np.arange(n) / n
        d = self.basis.evaluate(gap_c, n)
        q = self.basis.evaluate(q_c, n)
        if self.clamp:
            q = np.maximum(q, 0.0)
        if multipliers:
            fl = floquet(self.hill_coefficients(y, p), seeds=self.last_exponents,
                         **self.hill_options)
            mult, trivial = fl.multipliers, fl.trivial
            self.last_exponents = fl.exponents
            self.last_floquet = fl
        else:
            mult, trivial = np.zeros(0, dtype=np.complex128), -1
        res = float(np.linalg.norm(self.residual(y, p), np.inf))
        # the trivial multiplier's error is the truncation's own accuracy: a multiplier
        # closer to the circle than ten times it is "marginal"; an uncertified count
        # (located zeros != winding number) decides nothing
        tol = UNIT_CIRCLE_TOL
        if multipliers:
            tol = max(tol, 10.0 * abs(complex(mult[trivial]) - 1.0)) if trivial >= 0 else np.inf
            tol = tol if fl.certified else np.inf
        return PeriodicOrbit(
            period=2 * np.pi / omega, time=theta / omega, gap=d, current=q * d,
            force=sus.C * q * q, multipliers=mult, trivial=trivial,
            method="harmonic_balance", residual=res, unit_circle_tol=tol,
        )
