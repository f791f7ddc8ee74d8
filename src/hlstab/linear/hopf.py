"""Hopf criticality on the D-decomposition boundaries (docs/model.md section 11).

Where a complex pair crosses the imaginary axis at ``s0 = i omega`` (a boundary
point with ``omega > 0``) the gap amplitude ``A`` of the small oscillation obeys

    dA/dt = mu A + ell A^3,   mu = Re lambda,   ell = Re(c1) / 4   (1/(s m^2))

``ell < 0``: super-critical (a small stable cycle of amplitude ``sqrt(-mu/ell)``
grows out of the boundary on its unstable side); ``ell > 0``: sub-critical
(the bifurcating cycle is unstable and lies on the stable side).

Everything here is exact (no rational fit) and vectorised over many Hopf
points of one speed: with ``q = I/Delta`` the model is ``D(d/dt) z = N(z)``
for ``z = (delta, eta)`` with only quadratic nonlinearities and

    D(s) = [[ -(p + Kd s),  2C (s + a)   ],
            [  M s^2,       2C b H(s)    ]],   H = 1 + M s^2 G0hat(s),  p = Kp - Kp_min.

The right null vector is ``r = (1, re)`` (so the gap is ``2 Re(w e^{i omega t})``),
the left one ``l = (M s0^2, p + Kd s0)``; ``h20``, ``h11``, ``N3`` and
``c1 = l^T N3 / (l^T D'(s0) r)`` are the formulas of section 11.

The transversality comes from the affine form ``chi = A + (p + Kd s) B``:
``dlambda/dKp = -B(s0) / chi'(s0)`` and ``dlambda/dKd = s0 dlambda/dKp``.

Criticality is undetermined (``0``) where the normal form says nothing:
``ell`` not finite, ``|Re c1|`` at the level of rounding against ``|c1|``, or
near a zero-Hopf point (the Hopf curve meeting ``Kp = Kp_min``), where the real
eigenvalue ``lambda_r ~ -p den_G(0) / (Kd den_G(0) + p den_G'(0))`` is within
``zero_hopf_tol * a`` of the axis (``a`` the coil's inverse time constant, the
real mode's own rate: on a rigid guideway ``lambda_r = -a`` all along the Hopf
line).  ``D(0)`` is singular at ``p = 0``, ``ell ~ 1/p`` changes sign through
infinity there (not a Bautin point), and the Hopf normal form only holds for
growth rates ``mu << |lambda_r|``.

Only the PD-controlled magnet has a nonlinearity; the linear spring-dashpot and
rigid contact interfaces have none, and `require_magnet` says so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model.bridge import Model
from ..model.characteristic import Characteristic
from ..model.guideway import Guideway
from ..model.interface import INTERFACES
from ..model.suspension import MagnetSuspension
from .numerics import illinois_log

__all__ = [
    "CRITICALITY_NAMES",
    "SUB",
    "SUPER",
    "UNDETERMINED",
    "ZERO_HOPF_TOL",
    "HopfPoints",
    "MagnetOnGuideway",
    "NotApplicableError",
    "bautin_points",
    "boundary_criticality",
    "criticality",
    "hopf_on_curve",
    "hopf_on_line",
    "hopf_points",
    "level_crossings",
    "require_magnet",
    "speed_crossings",
]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

SUPER, SUB, UNDETERMINED = -1, 1, 0
CRITICALITY_NAMES = {SUPER: "super", SUB: "sub", UNDETERMINED: "undetermined"}
#: the real eigenvalue within this fraction of ``a`` of the axis: zero-Hopf, undetermined
ZERO_HOPF_TOL = 1e-2
#: |Re c1| below this fraction of |c1|: rounding level, undetermined
ROUNDING_TOL = 1e-9


class NotApplicableError(ValueError):
    """The interface has no nonlinearity: Hopf criticality is not defined for it."""


def require_magnet(interface: str) -> None:
    """Raise `NotApplicableError` unless the interface kind has a nonlinearity.

    The linear spring-dashpot (``"spring"``) and the rigid contact (``"mass"``)
    are linear models: a Hopf bifurcation of them has no cubic coefficient.
    Only the magnet (``"ems"``) has one.
    """
    kind = INTERFACES.get(interface)
    if kind is None:
        raise ValueError(f"interface: unknown kind {interface!r}; known: {', '.join(INTERFACES)}")
    if not kind.nonlinear:
        raise NotApplicableError(
            f"interface {interface!r}: Hopf criticality is not applicable, the model is linear "
            "(only the PD-controlled magnet, 'ems', has a nonlinearity)"
        )


# --------------------------------------------------------------------------- model


@dataclass(frozen=True)
class MagnetOnGuideway:
    """The PD-controlled magnet ``suspension`` on ``guideway`` at speed ``v`` (m/s).

    ``zero_hopf_tol``: the tolerance of the zero-Hopf test (module docstring).
    """

    suspension: MagnetSuspension
    guideway: Guideway
    v: float = 0.0
    zero_hopf_tol: float = ZERO_HOPF_TOL

    def characteristic(self) -> Characteristic:
        """``chi`` in its affine form at this speed."""
        return Characteristic.magnet(self.suspension, self.guideway, self.v)

    def at_speed(self, v: float) -> MagnetOnGuideway:
        return MagnetOnGuideway(self.suspension, self.guideway, float(v), self.zero_hopf_tol)

    @classmethod
    def from_model(cls, model: Model, v_ratio: float = 0.0) -> MagnetOnGuideway:
        """The model's magnet and guideway at ``v = v_ratio c_cr``; `NotApplicableError`
        for an interface without nonlinearity."""
        require_magnet(model.interface)
        return cls(model.suspension, model.guideway, model.speed(v_ratio))


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class HopfPoints:
    """Hopf points (all arrays of shape ``(n,)``), SI units.

    ``kp`` (V/m), ``kd`` (V s/m), ``omega`` (rad/s), ``v`` (m/s); ``c1``
    (1/(s m^2), normalised by ``r_delta = 1``), ``ell = Re(c1)/4`` (1/(s m^2));
    ``dlam_dkp`` (1/s per V/m) and ``dlam_dkd`` (1/s per V s/m) the derivatives of
    the crossing eigenvalue; ``lambda_real`` the first-order estimate of the real
    eigenvalue near 0 (1/s); ``criticality`` int8 (-1 super, +1 sub, 0 undetermined).
    """

    kp: Float
    kd: Float
    omega: Float
    v: Float
    c1: Complex
    ell: Float
    dlam_dkp: Complex
    dlam_dkd: Complex
    lambda_real: Float
    criticality: NDArray[np.int8]

    def __len__(self) -> int:
        return int(self.omega.size)

    @property
    def dmu_dkp(self) -> Float:
        """``d(Re lambda)/dKp`` (1/s per V/m)."""
        return self.dlam_dkp.real

    @property
    def dmu_dkd(self) -> Float:
        """``d(Re lambda)/dKd`` (1/s per V s/m)."""
        return self.dlam_dkd.real

    def amplitude(self, dkp: ArrayLike = 0.0, dkd: ArrayLike = 0.0) -> Float:
        """Predicted gap amplitude ``A = sqrt(-mu/ell)`` (m) at gains ``(kp + dkp, kd + dkd)``.

        ``mu = dmu_dkp dkp + dmu_dkd dkd``; NaN where no cycle exists there
        (``mu/ell >= 0``) or the criticality is undetermined.
        """
        mu = self.dmu_dkp * np.asarray(dkp, dtype=float) + self.dmu_dkd * np.asarray(dkd, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            a2 = -mu / self.ell
        ok = (self.criticality != UNDETERMINED) & np.isfinite(a2) & (a2 > 0)
        return np.where(ok, np.sqrt(np.where(ok, a2, 0.0)), np.nan)

    def amplitude_into_cycle(self, step: float, gain: str) -> Float:
        """Predicted amplitude (m) ``|step|`` along ``gain`` (``"kp"`` or ``"kd"``) into the side
        where the cycle exists (the unstable side if super-, the stable side if sub-critical).

        NaN at a degenerate point (criticality undetermined or no transversality).
        """
        if gain not in ("kp", "kd"):
            raise ValueError(f"gain: must be 'kp' or 'kd', got {gain!r}")
        dmu = np.abs(self.dmu_dkp if gain == "kp" else self.dmu_dkd)
        with np.errstate(divide="ignore", invalid="ignore"):
            a2 = dmu * abs(step) / np.abs(self.ell)
        ok = (self.criticality != UNDETERMINED) & np.isfinite(a2) & (a2 > 0)
        return np.where(ok, np.sqrt(np.where(ok, a2, 0.0)), np.nan)

    def take(self, index: ArrayLike) -> HopfPoints:
        """A subset (index array or boolean mask)."""
        return HopfPoints(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    @classmethod
    def concatenate(cls, parts: list[HopfPoints]) -> HopfPoints:
        if not parts:
            return cls.empty()
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)})

    @classmethod
    def empty(cls) -> HopfPoints:
        z = np.zeros(0)
        zc = np.zeros(0, dtype=np.complex128)
        return cls(kp=z, kd=z, omega=z, v=z, c1=zc, ell=z, dlam_dkp=zc, dlam_dkd=zc,
                   lambda_real=z, criticality=np.zeros(0, dtype=np.int8))


# --------------------------------------------------------------------------- the coefficient


def _first_lyapunov(m: MagnetOnGuideway, kp: Float, kd: Float, omega: Float) -> Complex:
    """``c1 = l^T N3 / (l^T D'(s0) r)`` of docs/model.md section 11 at ``s0 = i omega`` (``r_delta = 1``)."""
    sus, guideway, v = m.suspension, m.guideway, m.v
    M, C, R, a, b = sus.M, sus.C, sus.R, sus.a, sus.b
    p = kp - sus.Kp_min
    s0 = 1j * omega
    s2 = 2.0 * s0
    G, dG = guideway.receptance_and_derivative(s0, v)
    G2 = guideway.receptance(s2, v)
    H1 = 1.0 + M * s0 * s0 * G
    dH1 = M * (2.0 * s0 * G + s0 * s0 * dG)
    H2 = 1.0 + M * s2 * s2 * G2
    # null vectors of D(s0): r = (1, re) from row 1, l = (d21, -d11)
    re = (p + kd * s0) / (2.0 * C * (s0 + a))
    l1, l2 = M * s0 * s0, p + kd * s0
    # D(2 s0) h20 = [-R re, -C H(2 s0) re^2]  (Cramer)
    a11, a12, a21, a22 = -(p + kd * s2), 2.0 * C * (s2 + a), M * s2 * s2, 2.0 * C * b * H2
    f1, f2 = -R * re, -C * H2 * re * re
    det2 = a11 * a22 - a12 * a21
    h20d = (f1 * a22 - a12 * f2) / det2
    h20e = (a11 * f2 - a21 * f1) / det2
    # D(0) h11 = [-R (re + conj re), -2 C |re|^2],  D(0) = [[-p, 2 C a], [0, 2 C b]]
    h11e = -np.abs(re) ** 2 / b
    with np.errstate(divide="ignore", invalid="ignore"):
        h11d = (-2.0 * R * re.real - 2.0 * C * a * h11e) / (-p)
    n1 = -R * (re * h11d + h11e + np.conj(re) * h20d + h20e)
    n2 = -2.0 * C * H1 * (re * h11e + np.conj(re) * h20e)
    den = l1 * (-kd + 2.0 * C * re) + l2 * (2.0 * M * s0 + 2.0 * C * b * dH1 * re)  # l^T D' r
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray((l1 * n1 + l2 * n2) / den, dtype=np.complex128)


def criticality(
    ell: ArrayLike, c1: ArrayLike, lambda_real: ArrayLike, rate: float,
    zero_hopf_tol: float = ZERO_HOPF_TOL,
) -> NDArray[np.int8]:
    """-1 super (``ell < 0``), +1 sub (``ell > 0``), 0 undetermined (module docstring).

    Undetermined: ``ell`` or ``c1`` not finite (e.g. ``omega <= 0``), ``|Re c1| <= 1e-9 |c1|``,
    or ``|lambda_real| <= zero_hopf_tol * rate`` (``rate``: the coil's ``a``, 1/s).
    """
    ell = np.asarray(ell, dtype=float)
    c1 = np.asarray(c1, dtype=np.complex128)
    lam = np.asarray(lambda_real, dtype=float)
    out = np.where(ell < 0, SUPER, SUB).astype(np.int8)
    bad = ~np.isfinite(ell) | ~np.isfinite(c1.imag)
    with np.errstate(invalid="ignore"):
        bad |= np.abs(c1.real) <= ROUNDING_TOL * np.abs(c1)
        bad |= ~(np.abs(lam) > zero_hopf_tol * rate)
    out[bad] = UNDETERMINED
    return out


def hopf_points(m: MagnetOnGuideway, kp: ArrayLike, kd: ArrayLike, omega: ArrayLike) -> HopfPoints:
    """Hopf coefficients at boundary points ``(kp, kd, omega)`` (``chi(i omega) = 0``) of ``m``.

    ``kp`` (V/m), ``kd`` (V s/m), ``omega`` (rad/s) broadcast to one shape (flattened);
    points with ``omega <= 0`` or NaN get NaN coefficients and criticality 0.
    """
    sus, guideway, v = m.suspension, m.guideway, m.v
    kp, kd, omega = (np.ravel(x).astype(float) for x in np.broadcast_arrays(kp, kd, omega))
    ok = np.isfinite(kp) & np.isfinite(kd) & np.isfinite(omega) & (omega > 0)
    n = omega.size
    c1 = np.full(n, np.nan + 0j)
    dlp = np.full(n, np.nan + 0j)
    if ok.any():
        w, pk, dk = omega[ok], kp[ok], kd[ok]
        c1[ok] = _first_lyapunov(m, pk, dk, w)
        char = m.characteristic()
        s0 = 1j * w
        _, dA, B, dB = char.parts_and_derivatives(s0)
        chi_d = dA + dk * B + (pk - sus.Kp_min + dk * s0) * dB
        dlp[ok] = -B / chi_d
    den = np.atleast_1d(np.asarray(guideway.denominator, dtype=float))
    d0 = float(np.polyval(den, 0.0))
    dd0 = float(np.polyval(np.polyder(den), 0.0)) if den.size > 1 else 0.0
    p = kp - sus.Kp_min
    with np.errstate(divide="ignore", invalid="ignore"):
        lam_r = -p * d0 / (kd * d0 + p * dd0)
    ell = c1.real / 4.0
    return HopfPoints(
        kp=kp, kd=kd, omega=omega, v=np.full(n, float(v)), c1=c1, ell=ell,
        dlam_dkp=dlp, dlam_dkd=1j * omega * dlp, lambda_real=lam_r,
        criticality=criticality(ell, c1, lam_r, sus.a, m.zero_hopf_tol),
    )


def hopf_on_curve(m: MagnetOnGuideway, omega: ArrayLike) -> HopfPoints:
    """Hopf points at frequencies ``omega`` of the exact D-decomposition curve of ``m``."""
    omega = np.ravel(np.asarray(omega, dtype=float))
    kp, kd = m.characteristic().boundary(omega)
    return hopf_points(m, kp, kd, omega)


# --------------------------------------------------------------------------- root finding


def _illinois(func: Callable[[Float], Float], lo: Float, hi: Float, f_lo: Float, f_hi: Float) -> Float:
    """Roots of ``func`` (a function of omega alone) in the brackets ``[lo, hi]``
    (`illinois_log`)."""
    return illinois_log(lambda w, _which: func(w), (lo, hi), (f_lo, f_hi))


def bautin_points(m: MagnetOnGuideway, points: HopfPoints) -> HopfPoints:
    """Bautin points: where ``ell`` changes sign between consecutive points of a curve.

    ``points`` are Hopf points along boundary curves in sampling order (pieces
    separated by NaN rows, as in a slice's ``boundary``).  A bracket needs both
    ends determined (criticality nonzero), opposite signs and the same sign of
    ``p = Kp - Kp_min`` (a sign change through infinity at a zero-Hopf point is
    not a Bautin point).  Each is root-refined in ``omega`` along the exact curve.
    The returned points have ``ell`` ~ 0 and criticality 0.
    """
    c = points.criticality
    p = points.kp - m.suspension.Kp_min
    j = np.nonzero((c[:-1] != UNDETERMINED) & (c[1:] != UNDETERMINED) & (c[:-1] != c[1:])
                   & (np.sign(p[:-1]) == np.sign(p[1:])))[0]
    if j.size == 0:
        return HopfPoints.empty()
    char = m.characteristic()

    def ell_at(w: Float) -> Float:
        kp, kd = char.boundary(w)
        return _first_lyapunov(m, kp, kd, w).real

    w0, w1 = points.omega[j], points.omega[j + 1]
    root = _illinois(ell_at, w0, w1, ell_at(w0), ell_at(w1))
    out = hopf_on_curve(m, root)
    return HopfPoints(**{**{f.name: getattr(out, f.name) for f in fields(out)},
                         "criticality": np.zeros(root.size, dtype=np.int8)})


def _omega_grid(n: int = 6001) -> Float:
    return np.geomspace(1e-3, 1e7, n)


def hopf_on_line(m: MagnetOnGuideway, kp: float | None = None, kd: float | None = None) -> HopfPoints:
    """Every Hopf point (``omega > 0``) of ``m`` on the line ``Kp = kp`` or ``Kd = kd``.

    The curve is sampled on 6001 log-spaced frequencies over 1e-3..1e7 rad/s
    (steps of 0.4 %), every sign change of ``Kp_b - kp`` (or ``Kd_b - kd``) is
    root-refined, and the points are returned in increasing ``omega``.
    """
    if (kp is None) == (kd is None):
        raise ValueError("give exactly one of kp (a line of fixed Kp) and kd (fixed Kd)")
    char = m.characteristic()
    level = float(kp if kp is not None else kd)  # type: ignore[arg-type]
    index = 0 if kp is not None else 1

    def f(w: Float) -> Float:
        return char.boundary(w)[index] - level

    w = _omega_grid()
    fw = f(w)
    j = np.nonzero(np.isfinite(fw[:-1]) & np.isfinite(fw[1:]) & (np.sign(fw[:-1]) != np.sign(fw[1:])))[0]
    if j.size == 0:
        return HopfPoints.empty()
    root = _illinois(f, w[j], w[j + 1], fw[j], fw[j + 1])
    pts = hopf_on_curve(m, root)
    # the root is exact on the curve; pin the fixed gain to the requested value
    if kp is not None:
        pts = HopfPoints(**{**{g.name: getattr(pts, g.name) for g in fields(pts)},
                            "kp": np.full(root.size, level)})
    else:
        pts = HopfPoints(**{**{g.name: getattr(pts, g.name) for g in fields(pts)},
                            "kd": np.full(root.size, level)})
    return pts


def level_crossings(char: Characteristic, kp: float, kd: float, w: Float) -> tuple[Float, Float]:
    """Frequencies (rad/s) where the curve's ``Kd_b`` equals ``kd`` (root-refined on the grid
    ``w``) and ``g = Kp_b - kp`` there: the row ``Kd = kd`` of one model, whose sign changes
    of ``g`` between neighbouring models (speeds, parameter values) bracket Hopf points."""
    def f(x: Float) -> Float:
        return char.boundary(x)[1] - kd

    fw = f(w)
    j = np.nonzero(np.isfinite(fw[:-1]) & np.isfinite(fw[1:]) & (np.sign(fw[:-1]) != np.sign(fw[1:])))[0]
    if j.size == 0:
        return np.zeros(0), np.zeros(0)
    root = _illinois(f, w[j], w[j + 1], fw[j], fw[j + 1])
    return root, char.boundary(root)[0] - kp


def speed_crossings(m: MagnetOnGuideway, speeds: ArrayLike, kp: float, kd: float) -> HopfPoints:
    """Every Hopf crossing of the gains ``(kp, kd)`` along speed over the grid ``speeds`` (m/s)
    (``m.v`` is not used).

    At each speed the crossings ``omega_j`` of the curve with the row ``Kd = kd``
    are found; a crossing whose ``Kp_b(omega_j) - kp`` changes sign between
    neighbouring speeds (matched by nearest ``log omega``) brackets a Hopf
    speed, which is solved exactly from ``chi(i omega; v) = 0`` in ``(v, omega)``.
    The grid must resolve the speed dependence (use a fine one).
    """
    speeds = np.asarray(speeds, dtype=float)
    w = _omega_grid(3001)
    found: list[tuple[float, float]] = []
    prev: tuple[Float, Float] | None = None
    for k, v in enumerate(speeds):
        cur = level_crossings(m.at_speed(float(v)).characteristic(), kp, kd, w)
        if prev is not None and prev[0].size and cur[0].size:
            for wo, go in zip(*prev, strict=True):
                i = int(np.argmin(np.abs(np.log(cur[0] / wo))))
                if abs(np.log(cur[0][i] / wo)) > 0.5 or np.sign(cur[1][i]) == np.sign(go):
                    continue
                t = go / (go - cur[1][i])
                guess = (speeds[k - 1] + t * (v - speeds[k - 1]),
                         float(np.log(wo) + t * np.log(cur[0][i] / wo)))
                found.append(_solve_crossing(m, (kp, kd), guess, (speeds[k - 1], v)))
        prev = cur
    parts = [hopf_points(m.at_speed(vv), kp, kd, ww) for vv, ww in found if np.isfinite(vv)]
    return HopfPoints.concatenate(parts)


def _solve_crossing(
    m: MagnetOnGuideway, gains: tuple[float, float], guess: tuple[float, float],
    bracket: tuple[float, float],
) -> tuple[float, float]:
    """``(v, omega)`` with ``Kp_b = kp``, ``Kd_b = kd`` near ``guess = (v, log omega)``."""
    from scipy.optimize import root as solve

    kp, kd = gains
    sus = m.suspension
    scale = (max(abs(kp), sus.Kp_min), max(abs(kd), sus.Kp_min / sus.a))

    def residual(x: Float) -> Float:
        kpb, kdb = m.at_speed(float(x[0])).characteristic().boundary(np.exp(x[1:2]))
        return np.array([(kpb[0] - kp) / scale[0], (kdb[0] - kd) / scale[1]])

    sol = solve(residual, np.array(guess), method="hybr", tol=1e-14)
    v, lw = float(sol.x[0]), float(sol.x[1])
    span = bracket[1] - bracket[0]
    if not (np.all(np.abs(residual(sol.x)) < 1e-9)
            and bracket[0] - 0.5 * span <= v <= bracket[1] + 0.5 * span):
        return float("nan"), float("nan")
    return v, float(np.exp(lw))


def boundary_criticality(m: MagnetOnGuideway, boundary: Float) -> tuple[Float, NDArray[np.int8], Float]:
    """``ell``, criticality and Bautin points along a slice's boundary (docs/model.md section 11).

    ``boundary`` is the ``(n, 3)`` array ``(Kp, Kd, omega)`` of D-decomposition samples
    (NaN rows separate pieces, as `hlstab.linear.boundaries.boundary_pieces` gives).
    Returns ``ell`` ``(n,)`` (NaN where ``omega <= 0`` or undefined), criticality ``(n,)``
    int8 and the Bautin points ``(m, 3)`` ``(Kp, Kd, omega)``.
    """
    b = np.asarray(boundary, dtype=float).reshape(-1, 3)
    pts = hopf_points(m, b[:, 0], b[:, 1], b[:, 2])
    bp = bautin_points(m, pts)
    return pts.ell, pts.criticality, np.column_stack([bp.kp, bp.kd, bp.omega]).reshape(-1, 3)


# --------------------------------------------------------------------------- the other modes

#: relative gain step to the side where the crossing pair is stable, for `other_unstable`
OTHER_STEP = 1e-6
#: a winding count farther than this from an integer is not trusted
COUNT_TOL = 0.1


def other_unstable(m: MagnetOnGuideway, points: HopfPoints, gain: str = "kd",
                   rel_step: float = OTHER_STEP) -> NDArray[np.int8]:
    """The number of eigenvalues in ``Re s > 0`` at each Hopf point besides the crossing
    pair (docs/model.md sections 7 and 11): the winding count (argument principle,
    `hlstab.linear.counting.count_direct`) at the gains moved by ``rel_step`` (relative)
    along ``gain`` to the side where the crossing pair has ``Re lambda < 0``.  ``-1`` where
    the count is not settled (not an integer to within ``COUNT_TOL``, no transversality):
    reported as such, never guessed.

    Where this is positive the equilibrium is unstable on both sides of the crossing: the
    bifurcating cycle is unstable whatever ``ell`` says (a super-critical crossing gives no
    stable cycle there).  One count per point (a handful per query), not per sample.
    """
    from .counting import count_direct

    if gain not in ("kp", "kd"):
        raise ValueError(f"gain: must be 'kp' or 'kd', got {gain!r}")
    dmu = points.dmu_dkp if gain == "kp" else points.dmu_dkd
    out = np.full(len(points), -1, dtype=np.int8)
    for k in range(len(points)):  # one count per Hopf point
        if not (np.isfinite(dmu[k]) and dmu[k] != 0 and np.isfinite(points.omega[k])):
            continue
        base = points.kp[k] if gain == "kp" else points.kd[k]
        step = -np.sign(dmu[k]) * rel_step * max(abs(base), 1.0)
        kp = points.kp[k] + (step if gain == "kp" else 0.0)
        kd = points.kd[k] + (step if gain == "kd" else 0.0)
        char = m.at_speed(points.v[k]).characteristic()
        z, residual = count_direct(char, float(kp), float(kd))
        if residual <= COUNT_TOL and z >= 0:
            out[k] = z
    return out
