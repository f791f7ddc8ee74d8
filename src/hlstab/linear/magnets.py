"""Linear analysis of several magnets on one guideway (docs/model.md sections 7 and 14).

* `count_array` (`hlstab.linear.array_count`, re-exported): the certified count, batched
  over gain pairs.
* `array_eigenvalues`: zeros of ``chi`` on the physical sheet by Newton with the analytic
  derivative (``chi'/chi = tr(A^-1 A')``) from `seed_roots`, then deflated
  Newton from seeds beside the axis and in ``Re s > 0`` until the located right-half-plane
  zeros agree with the count; the ones not located are reported (``unlocated``).
* `boundary_curves`: the D-decomposition, ``N`` curves per speed for any forces: on ``s = i
  omega`` the gains enter only through ``zeta = Kp + i omega Kd``, and ``chi(i omega)`` is a
  polynomial of degree ``N`` in ``zeta`` whose roots are the boundary.  Where every magnet
  has the same ``b`` and ``Kp_min``, ``chi = prod_j (s^2 (s + a) + k(s) lambda_j(s))`` and
  the roots are the factors' ``Kp = Kp_min + Re Z_j``, ``Kd = Im Z_j / omega``, ``Z_j =
  -s^2 (s + a) / (b lambda_j)`` (`factor_curves`, the cross-check).
* The Python API: a `Layout` (positions, body, ``J``) on a `hlstab.model.Model`
  (`magnet_array`; both live in the model layer, `hlstab.model.magnets` and
  `hlstab.model.bridge`, and are re-exported here), `magnet_array_verdict` (count,
  eigenvalues, marginal, unlocated) and `magnet_array_gain_plane` (the count of a grid
  from the boundary curves, `hlstab.linear.array_count.count_array_plane`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..model.bridge import Model, magnet_array
from ..model.magnets import ArrayCharacteristic, Layout
from .array_count import ArrayCount, count_array, count_array_plane
from .array_curves import zeta_polynomial
from .counting import MARGINAL
from .numerics import Numerics

__all__ = [
    "ArrayCount",
    "ArrayVerdict",
    "Layout",
    "array_eigenvalues",
    "array_verdict",
    "beside_axis",
    "boundary_curves",
    "count_array",
    "factor_curves",
    "magnet_array",
    "magnet_array_gain_plane",
    "magnet_array_verdict",
    "multiplicities",
    "refine_array_roots",
    "seed_roots",
    "state_matrix",
]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

#: the most gain pairs `magnet_array_gain_plane` takes (a 201 x 201 chart is 40,401)
MAX_PLANE_POINTS = 250_000
#: relative residual (`ArrayCharacteristic.relative_residual`) below which a point is a zero
ZERO_RESIDUAL = 1e-9


# --------------------------------------------------------------------------- eigenvalues


def refine_array_roots(
    char: ArrayCharacteristic, s0: ArrayLike, gains: tuple[float, float],
    known: Complex | None = None, numerics: Numerics | None = None,
) -> tuple[Complex, NDArray[np.bool_]]:
    """Newton on ``chi`` from the seeds ``s0`` (vectorised) at ``gains = (Kp, Kd)``.

    For the beam the iteration runs on the analytic continuation of ``chi`` from each seed
    (the wavenumbers are carried along, `hlstab.model.magnets.track_wavenumbers`), smooth
    across the cuts; a converged point is accepted only if it is a zero of the physical
    sheet (relative residual below ``ZERO_RESIDUAL`` with freshly solved wavenumbers) and
    not one of the ``known`` roots, which are deflated while fewer than ``char.order``.
    """
    num = numerics or Numerics()
    Kp, Kd = gains
    s = np.array(np.atleast_1d(s0), dtype=np.complex128).ravel()
    kn = np.zeros(0, dtype=np.complex128) if known is None else np.asarray(known).ravel()
    kn = kn[np.isfinite(kn)]
    deflate = kn if kn.size < char.order else kn[:0]
    gw = char.array.guideway
    state = gw.start(s, char.v)
    done = ~np.isfinite(s)
    for _ in range(num.newton_maxiter):
        live = np.nonzero(~done)[0]
        if live.size == 0:
            break
        sl = s[live]
        st = None if state is None else (state[0][live], state[1][live])
        _, ratio = char.log_derivative(sl, Kp, Kd, continuation=st)
        with np.errstate(all="ignore"):  # a failed step is NaN: that seed stops
            if deflate.size:
                ratio = ratio - (1.0 / (sl[:, None] - deflate[None, :])).sum(axis=-1)
            step = 1.0 / ratio
            step = np.where(np.isfinite(step), step, np.nan)
            limit = 0.3 * (np.abs(sl) + 10.0)
            step = np.where(np.abs(step) > limit, step * limit / np.abs(step), step)
        s[live] = sl - step
        if state is not None:
            moved = gw.follow(st, s[live], char.v)
            assert moved is not None
            state[0][live] = moved[0]
        small = np.abs(step) <= num.newton_tol * np.maximum(np.abs(sl), 1e-3)
        done[live[small | ~np.isfinite(s[live])]] = True
    ok = done & np.isfinite(s)
    if ok.any():
        io = np.nonzero(ok)[0]
        good = char.relative_residual(s[io], Kp, Kd) <= ZERO_RESIDUAL
        if kn.size:
            dist = np.abs(s[io][:, None] - kn[None, :]) / (np.abs(s[io])[:, None] + 1e-9)
            good &= dist.min(axis=-1) > 1e-7
        ok[io[~good]] = False
    return np.where(ok, s, np.nan), ok


def _duplicates(s: Complex) -> NDArray[np.bool_]:
    """Entries of ``s`` equal (to 1e-7) to an earlier entry or to an earlier one's conjugate."""
    both = np.concatenate([s, s.conj()])
    dist = np.abs(s[:, None] - both[None, :]) / (np.abs(s)[:, None] + 1e-9)
    n = s.size
    earlier = np.arange(2 * n)[None, :] % n < np.arange(n)[:, None]
    with np.errstate(invalid="ignore"):
        return np.any(earlier & (dist < 1e-7), axis=1)


def _merge(found: list[complex], new: Complex) -> list[complex]:
    """``found`` with the distinct finite roots of ``new`` (and their conjugates) added."""
    out = list(found)
    for z in new[np.isfinite(new)]:
        for cand in ((z, np.conj(z)) if abs(z.imag) > 1e-9 * abs(z) else (complex(z.real),)):
            if all(abs(cand - f) > 1e-7 * (abs(cand) + 1e-9) for f in out):
                out.append(complex(cand))
    return out


def seed_roots(char: ArrayCharacteristic, Kp: float, Kd: float) -> Complex:
    """The seeds of the vehicle modes: the eigenvalues of `state_matrix`."""
    return np.asarray(np.linalg.eigvals(state_matrix(char, Kp, Kd)), dtype=np.complex128)


def state_matrix(char: ArrayCharacteristic, Kp: ArrayLike, Kd: ArrayLike) -> Float:
    """The state matrix of the linear model on a rational guideway, the same steady state,
    shape ``broadcast(Kp, Kd) + (size, size)`` (affine in the gains).  Where ``G_nm =
    G0hat`` is rational (lumped, rigid guideway) its eigenvalues are the exact zeros of
    ``chi``; for the beam they are those of the rigid guideway (``G = 0``).

    States: the body coordinates ``q`` and ``q'`` (``u = B q``), the force perturbations
    ``F_n``, and the guideway's controllable realisation ``x`` of ``w = -G0hat sum F``:
    ``q'' = diag(w_b) B^T F``, ``F_n' = -a F_n + b_n ((Kp - Kp_min,n) d_n + Kd d_n')`` with
    ``d = w 1 - B q`` (docs/model.md sections 6 and 14).  An eigenvalue problem, which keeps
    the multiple zeros of identical magnets accurate (a polynomial's would scatter them).
    """
    arr, st = char.array, char.steady
    B, wb = arr.body_coordinates()
    r, n = B.shape[1], arr.n
    rational = arr.guideway.rational
    Ag = Bg = Cg = np.zeros((0, 0))
    Dg = 0.0
    if rational is not None and np.any(rational[0]):
        num, den = np.trim_zeros(rational[0], "f"), np.trim_zeros(rational[1], "f")
        num, den = num / den[0], den / den[0]
        m = den.size - 1
        Ag = np.zeros((m, m))
        Ag[:-1, 1:] = np.eye(m - 1)
        Ag[-1] = -den[:0:-1]
        Bg = np.zeros((m, 1))
        Bg[-1, 0] = 1.0
        Cg = np.zeros((1, m))
        Cg[0, : num.size] = num[::-1]
        Dg = float((Cg @ Bg)[0, 0])  # w' = Cg Ag x + Dg f (0 for relative degree 2)
    m = Ag.shape[0]
    ones = np.ones((n, 1))
    size = 2 * r + n + m
    iq, iv, iF, ix = slice(0, r), slice(r, 2 * r), slice(2 * r, 2 * r + n), slice(2 * r + n, size)

    def build(kp: float, kd: float) -> Float:
        bp = st.b * (kp - st.Kp_min)
        bd = st.b * kd
        A = np.zeros((size, size))
        A[iq, iv] = np.eye(r)
        A[iv, iF] = wb[:, None] * B.T
        A[iF, iq] = -bp[:, None] * B
        A[iF, iv] = -bd[:, None] * B
        A[iF, iF] = -arr.a * np.eye(n) - Dg * bd[:, None] * ones.T
        if m:
            A[iF, ix] = bp[:, None] * Cg + bd[:, None] * (Cg @ Ag)
            A[ix, iF] = -Bg @ ones.T
            A[ix, ix] = Ag
        return A

    kp_a, kd_a = np.broadcast_arrays(np.asarray(Kp, dtype=float), np.asarray(Kd, dtype=float))
    if kp_a.ndim == 0:
        return build(float(kp_a), float(kd_a))
    A0, Ap, Ad = build(0.0, 0.0), build(1.0, 0.0), build(0.0, 1.0)
    return np.asarray(A0 + kp_a[..., None, None] * (Ap - A0) + kd_a[..., None, None] * (Ad - A0))


def array_eigenvalues(
    char: ArrayCharacteristic, Kp: float, Kd: float, n_unstable: int | None = None,
    numerics: Numerics | None = None,
) -> tuple[Complex, int]:
    """Zeros of ``chi`` at one gain pair (1/s), sorted by imaginary then real part, and the
    number of right-half-plane zeros the count (``n_unstable``) reports but that were not
    located (0 when they all were; 0 without a count).

    Newton from the seeds (`seed_roots`), their conjugates
    included, then, while fewer right-half-plane zeros are located than counted, deflated
    Newton from seeds just right of the axis and spread over ``Re s > 0``.
    """
    num = numerics or Numerics()
    seeds = seed_roots(char, Kp, Kd)
    s, _ = refine_array_roots(char, seeds, (Kp, Kd), numerics=num)
    found = _merge([], s)
    # seeds that fell onto a root another seed found (double seeds: magnets alike): again,
    # one at a time, deflating what is known
    for seed in seeds[~np.isfinite(s) | _duplicates(s)]:
        if len(found) >= seeds.size:
            break
        # moved off the root it may sit on exactly (the deflation's pole)
        start = seed + 1e-3 * (abs(seed) + 1e-3) * np.exp(0.25j * np.pi)
        got, ok = refine_array_roots(char, np.array([start]), (Kp, Kd), known=np.array(found),
                                     numerics=num)
        found = _merge(found, got[ok])
    rhp = np.array([z for z in found if z.real > 0], dtype=np.complex128)
    missing = max(0, (n_unstable or 0) - int(multiplicities(char, rhp, Kp, Kd).sum()))
    if missing:
        freqs = np.geomspace(0.5, 3e3, 16)
        spread = [sig + 1j * freqs for sig in (0.02, 0.3, 3.0, 30.0)] + [np.array([0.5, 5.0, 50.0])]
        for seed in itertools.chain.from_iterable(spread):
            got, ok = refine_array_roots(char, np.array([seed]), (Kp, Kd),
                                         known=np.array(found), numerics=num)
            found = _merge(found, got[ok])
            located = np.array(found, dtype=np.complex128)
            located = located[located.real > 0]
            missing = max(0, (n_unstable or 0) - int(multiplicities(char, located, Kp, Kd).sum()))
            if not missing:
                break
    roots = np.array(found, dtype=np.complex128)
    roots = np.repeat(roots, multiplicities(char, roots, Kp, Kd))
    roots = roots[np.lexsort((roots.real, np.round(roots.imag, 9)))]
    missing = max(0, (n_unstable or 0) - int(np.sum(roots.real > 0)))
    return roots, missing


def multiplicities(char: ArrayCharacteristic, roots: Complex, Kp: float, Kd: float) -> NDArray[np.intp]:
    """How many zeros of ``chi`` (physical sheet) each located root stands for: the winding
    number of ``chi`` on a small circle about it (radius ``1e-6 (|r| + 1)``, at most a third
    of the distance to the nearest other root), 1 where the phase on the circle is not
    resolved.  Magnets far apart have near-double zeros (one per magnet) that Newton and
    the duplicate test cannot tell apart; this counts them."""
    if roots.size == 0:
        return np.zeros(0, dtype=np.intp)
    dist = np.abs(roots[:, None] - roots[None, :]) + np.diag(np.full(roots.size, np.inf))
    radius = np.minimum(1e-6 * (np.abs(roots) + 1.0), dist.min(axis=1) / 3.0)
    theta = np.linspace(0.0, 2.0 * np.pi, 257)[:-1]
    pts = roots[:, None] + radius[:, None] * np.exp(1j * theta)[None, :]
    chi = char(pts, Kp, Kd)
    steps = np.angle(np.roll(chi, -1, axis=1) / chi)
    wind = np.rint(steps.sum(axis=1) / (2.0 * np.pi)).astype(np.intp)
    ok = (np.abs(steps).max(axis=1) < np.pi / 4) & (wind >= 1)
    return np.where(ok, wind, 1)


# --------------------------------------------------------------------------- D-decomposition


def boundary_curves(char: ArrayCharacteristic, omega: ArrayLike) -> tuple[Float, Float]:
    """D-decomposition curves ``(Kp, Kd)`` (V/m, V s/m), shape ``omega.shape + (N,)``, each
    labelled continuously along ``omega`` (increasing, > 0); NaN where a curve is absent.

    On ``s = i omega`` the gains enter only through ``zeta = Kp + i omega Kd``: every
    ``k_n = b_n (zeta - Kp_min,n)``, so ``chi(i omega) = P_omega(zeta) = sum_T c_T prod_{n in
    T} b_n (zeta - Kp_min,n)`` is a polynomial of degree ``N`` in one complex variable.  Its
    roots ``zeta_r(omega)`` are the boundary: ``Kp = Re zeta_r``, ``Kd = Im zeta_r / omega``
    (any forces: a rigid body with its centre of mass off-centre too).  Where every magnet
    carries the same force the roots are ``Kp_min - s^2 (s + a) / (b lambda_j)``, one per
    factor (`factor_curves`)."""
    omega = np.asarray(omega, dtype=float)
    w = omega.ravel()
    n = char.n
    coef = zeta_polynomial(char, w)  # (m, N + 1), ascending powers of zeta
    lead = coef[:, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        monic = coef[:, :-1] / lead[:, None]
    companion = np.zeros((w.size, n, n), dtype=np.complex128)
    companion[:, 1:, :-1] = np.eye(n - 1) if n > 1 else 0.0
    companion[:, :, -1] = -monic
    ok = (lead != 0) & np.isfinite(monic).all(axis=1)  # lead = 0: fewer curves (NaN)
    roots = np.full((w.size, n), np.nan + 0j)
    if ok.any():
        roots[ok] = np.linalg.eigvals(companion[ok])
    roots = _label_along(roots)
    kp = roots.real
    kd = roots.imag / w[:, None]
    return kp.reshape(omega.shape + (n,)), kd.reshape(omega.shape + (n,))


def factor_curves(char: ArrayCharacteristic, omega: ArrayLike) -> tuple[Float, Float]:
    """The curves of `boundary_curves` from the factorisation where every magnet carries the
    same force (module docstring): ``Z_j = -s^2 (s + a) / (b lambda_j)``, ``Kp = Kp_min +
    Re Z_j``, ``Kd = Im Z_j / omega``, ``lambda_j`` the eigenvalues of ``s^2 G + S``.
    Raises `ParameterError` (``positions``) where the forces differ."""
    if not char.uniform:
        raise ParameterError("positions", "the magnets carry different forces: chi does not "
                             "factor (use boundary_curves)")
    omega = np.asarray(omega, dtype=float)
    lam = _label_along(char.factors(1j * omega.ravel()))
    s = 1j * omega.ravel()[:, None]
    b = float(char.steady.b[0])
    Z = -s * s * (s + char.array.a) / (b * lam)
    kp = float(char.steady.Kp_min[0]) + Z.real
    kd = Z.imag / omega.ravel()[:, None]
    return kp.reshape(omega.shape + (char.n,)), kd.reshape(omega.shape + (char.n,))


def _label_along(values: Complex) -> Complex:
    """Rows of unordered eigenvalues reordered to follow each other continuously (the
    permutation of least total distance to the previous row at each step)."""
    n = values.shape[-1]
    perms = np.array(list(itertools.permutations(range(n))), dtype=np.intp)
    out = values.copy()
    for i in range(1, out.shape[0]):  # one step per frequency sample: labels are sequential
        cand = values[i][perms]
        best = np.argmin(np.abs(cand - out[i - 1]).sum(axis=-1))
        out[i] = cand[best]
    return out


# --------------------------------------------------------------------------- Python API


@dataclass(frozen=True)
class ArrayVerdict:
    """One certified verdict: ``n_unstable`` (``MARGINAL`` = -1 where marginal), the located
    ``eigenvalues`` (1/s), ``marginal``, and ``unlocated``, the number of right-half-plane
    zeros counted but not located (reported, never hidden)."""

    n_unstable: int
    eigenvalues: Complex
    marginal: bool
    unlocated: int

    @property
    def stable(self) -> bool:
        return self.n_unstable == 0


def magnet_array_verdict(
    model: Model, layout: Layout, v_ratio: float, Kp: float, Kd: float,
) -> ArrayVerdict:
    """Certified count and eigenvalues of ``layout`` on ``model`` at ``v = v_ratio c_cr`` and
    the gains ``Kp`` (V/m), ``Kd`` (V s/m), the same for every magnet."""
    char = magnet_array(model, layout).characteristic(model.speed(v_ratio))
    return array_verdict(char, float(Kp), float(Kd))


def array_verdict(
    char: ArrayCharacteristic, Kp: float, Kd: float, numerics: Numerics | None = None,
) -> ArrayVerdict:
    """`magnet_array_verdict` on a characteristic: the count, the eigenvalues, and the check
    that they agree.  The count samples the axis beside every located zero near it (a step
    of a tenth of its distance from the axis: no cluster of located zeros can hide in one
    step); while it reports more right-half-plane zeros than are located, the deflated
    search looks for them and the count is redone beside what it finds.  A count that still
    disagrees with zeros located (certified by their residual) is marginal."""
    num = numerics or Numerics()
    eig, missing = array_eigenvalues(char, Kp, Kd, None, num)
    n, marginal = MARGINAL, True
    for _ in range(3):
        cnt = count_array(char, Kp, Kd, num, extra=beside_axis(eig))
        n, marginal = int(cnt.n_unstable), bool(cnt.marginal)
        located = int(np.sum(eig.real > 0))
        if marginal or located == n:
            break
        if located > n:  # located zeros were sampled beside: the count cannot be trusted
            marginal = True
            break
        more, missing = array_eigenvalues(char, Kp, Kd, n, num)
        if int(np.sum(more.real > 0)) == located:
            break  # the search found nothing new: the rest is reported as not located
        eig = more
    missing = max(0, n - int(np.sum(eig.real > 0))) if not marginal else 0
    return ArrayVerdict(n_unstable=MARGINAL if marginal else n, eigenvalues=eig,
                        marginal=marginal, unlocated=missing)


def beside_axis(roots: Complex) -> Float:
    """Frequencies (rad/s) beside the zeros near the axis (``|Re z| < 0.1 |Im z|``, or real
    ones near 0): 121 samples a tenth of ``|Re z|`` apart about ``|Im z|``."""
    near = roots[np.abs(roots.real) < 0.1 * np.abs(roots) + 1e-300]
    if near.size == 0:
        return np.zeros(0)
    step = np.maximum(np.abs(near.real), 1e-9 * np.abs(near)) / 10.0
    return np.abs(np.abs(near.imag)[:, None] + step[:, None] * np.arange(-60, 61)[None, :]).ravel()


def magnet_array_gain_plane(
    model: Model, layout: Layout, v_ratio: float, kp: ArrayLike, kd: ArrayLike,
) -> NDArray[np.int8]:
    """Certified counts on the grid ``kp`` x ``kd`` (V/m, V s/m, increasing), shape
    ``(len(kd), len(kp))``, ``MARGINAL`` (-1) where marginal: the row crossings of the ``N``
    boundary curves (`hlstab.linear.array_count.count_array_plane`), the argument principle
    point by point only where the curves are not resolved.  Grids of more than
    ``MAX_PLANE_POINTS`` points are refused before any work (``kp``)."""
    kp, kd = np.atleast_1d(np.asarray(kp, dtype=float)), np.atleast_1d(np.asarray(kd, dtype=float))
    if kp.size * kd.size > MAX_PLANE_POINTS:
        raise ParameterError("kp", f"{kp.size} x {kd.size} gain pairs exceed the "
                             f"{MAX_PLANE_POINTS} a several-magnet plane may have")
    for name, axis in (("kp", kp), ("kd", kd)):
        if axis.size > 1 and not np.all(np.diff(axis) > 0):
            raise ParameterError(name, "the gains of a plane must increase")
    char = magnet_array(model, layout).characteristic(model.speed(v_ratio))
    return count_array_plane(char, kp, kd).n_unstable

