"""The certified count of zeros of several magnets' ``chi`` in ``Re s > 0`` (docs/model.md
sections 7 and 14).

`count_array` counts the zeros of ``chi`` (`hlstab.model.magnets.ArrayCharacteristic`) in
``Re s > 0`` by the argument principle on ``chi / (s + s_ref)^order`` along the imaginary
axis, batched over any number of gain pairs.  ``chi`` is expanded in the gains once per
frequency (``chi = sum_T c_T(s) prod_{n in T} k_n``, `ArrayCharacteristic.coefficients`),
so the frequency samples and the gains are one array operation.

The samples (shared by a batch) start at 0 and 0.5 % apart between 0.1 and 3000 rad/s,
and are refined by bisection until every phase step of every gain pair is below
``max_phase_step`` and no step differs from its neighbours' mean by more than half that
(a kink: a cluster of zeros near the axis whose turns could add up to ``2 pi``).  The upper
end is extended until ``chi`` is within ``pi/8`` of its leading term ``s^order``.

A gain pair is marginal (``MARGINAL``) where a step stays unresolved at the refinement
limit; where the phase turns faster than ``1 / marginal_rtol`` per relative frequency (a
zero within about ``marginal_rtol`` of the axis); where ``|chi|`` is below ``1e-12`` of
the size of its terms (its phase is rounding noise); where ``chi(0)`` is within
``marginal_rtol`` of zero or ``Kp = Kp_min,n`` (a real zero at the origin); or where the
count is not an integer to 0.1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ParameterError
from ..model.magnets import ArrayCharacteristic, combine
from .counting import MARGINAL
from .numerics import Numerics

__all__ = ["ArrayCount", "count_array"]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]

#: initial samples between 0.1 and 3000 rad/s (where the vehicle modes live): a step of 0.5 %
#: (two zeros near the axis closer than about one step could cancel in the phase)
BAND = 2001
#: relative |chi| below which its phase is rounding noise (the point is marginal)
ROUNDING = 1e-12
#: gain pairs x frequency samples evaluated at once by the count (memory bound)
CHUNK = 2_000_000


# --------------------------------------------------------------------------- counting


@dataclass(frozen=True)
class ArrayCount:
    """Counts at a batch of gain pairs (shape of the broadcast gains).

    ``n_unstable`` is ``MARGINAL`` (-1) where marginal; ``residual`` is the distance of the
    raw winding count from an integer, ``min_residual`` the smallest relative ``|chi|`` on
    the sampled axis, ``samples`` the largest number of frequency samples a chunk used.
    """

    n_unstable: NDArray[np.int8]
    marginal: NDArray[np.bool_]
    residual: Float
    min_residual: Float
    samples: int


def count_array(
    char: ArrayCharacteristic, Kp: ArrayLike, Kd: ArrayLike, numerics: Numerics | None = None,
    extra: ArrayLike | None = None,
) -> ArrayCount:
    """Certified number of zeros of ``chi`` in ``Re s > 0`` at every gain pair ``(Kp, Kd)``
    (V/m, V s/m; broadcast), see the module docstring; ``extra`` frequencies (rad/s) join
    the initial samples (e.g. beside zeros known to lie near the axis)."""
    if not char.array.guideway.poles_stable:
        raise ParameterError("guideway", "the count needs every pole of the guideway's "
                             "receptance in Re s < 0 (a damped lumped guideway)")
    num = numerics or Numerics()
    kp, kd = np.broadcast_arrays(np.asarray(Kp, dtype=float), np.asarray(Kd, dtype=float))
    shape = kp.shape
    kp, kd = kp.ravel(), kd.ravel()
    omega = _extend_tail(char, kp, kd)
    if extra is not None:
        more = np.abs(np.asarray(extra, dtype=float).ravel())
        omega = np.unique(np.concatenate([omega, more[np.isfinite(more) & (more < omega[-1])]]))
    chunk = max(1, CHUNK // (4 * omega.size))
    parts = [_count_chunk(char, kp[i:i + chunk], kd[i:i + chunk], (omega, num))
             for i in range(0, kp.size, chunk)]
    n = np.concatenate([p[0] for p in parts]).reshape(shape)
    marg = np.concatenate([p[1] for p in parts]).reshape(shape)
    res = np.concatenate([p[2] for p in parts]).reshape(shape)
    mres = np.concatenate([p[3] for p in parts]).reshape(shape)
    return ArrayCount(n_unstable=n, marginal=marg, residual=res, min_residual=mres,
                      samples=max(p[4] for p in parts))


def _asymptotic_phase(char: ArrayCharacteristic, omega: Float, kp: Float, kd: Float) -> Float:
    """``arg(chi / (i omega)^order)`` at the gains (rows) and frequencies (columns)."""
    s = 1j * omega
    c = char.coefficients(s)
    k = char.gains(s[None, :], kp[:, None], kd[:, None])
    chi = combine(c[None], k, char.n)
    return np.angle(chi / s[None, :] ** char.order)


def _extend_tail(char: ArrayCharacteristic, kp: Float, kd: Float) -> Float:
    """The initial frequencies, the upper end extended by decades until ``chi`` is within
    ``pi/8`` of ``s^order`` over the last decade for the extreme gains of the batch."""
    omega = np.concatenate([[0.0], np.geomspace(1e-3, 0.1, 41)[:-1], np.geomspace(0.1, 3e3, BAND)[:-1],
                            np.geomspace(3e3, 1e5, 101)])
    probe_kp = np.array([kp.min(), kp.max(), kp.min(), kp.max()])
    probe_kd = np.array([kd.min(), kd.min(), kd.max(), kd.max()])
    while omega[-1] < 1e12:
        tail = np.geomspace(omega[-1] / 10.0, omega[-1], 9)
        if np.all(np.abs(_asymptotic_phase(char, tail, probe_kp, probe_kd)) < np.pi / 8):
            break
        omega = np.concatenate([omega, np.geomspace(omega[-1], omega[-1] * 10.0, 41)[1:]])
    return omega


def _count_chunk(
    char: ArrayCharacteristic, kp: Float, kd: Float, setup: tuple[Float, Numerics],
) -> tuple[NDArray[np.int8], NDArray[np.bool_], Float, Float, int]:
    """The count of one batch of gain pairs on shared frequency samples. The phase is
    carried as its wrapped steps between neighbouring samples (their sum is the unwrapped
    change); a bisected segment's step is replaced by its two halves' steps."""
    omega, num = setup
    n = char.n
    kabs_fixed = char.steady.b * (np.abs(kp)[:, None] + char.steady.Kp_min)  # (g, N)

    def evaluate(w: Float) -> tuple[Complex, Float]:
        s = 1j * w
        cw = char.coefficients(s)
        k = char.gains(s[None, :], kp[:, None], kd[:, None])
        chi = combine(cw[None], k, n)
        kabs = kabs_fixed[:, None, :] + char.steady.b * np.abs(kd[:, None, None] * s[None, :, None])
        scale = combine(np.abs(cw)[None], kabs, n)
        return chi, np.abs(chi) / scale

    chi, rel = evaluate(omega)
    rel_min, rel_0 = rel.min(axis=-1), rel[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):  # chi = 0: marginal (rel = 0)
        steps = np.angle(chi[:, 1:] / chi[:, :-1])
    # points whose chi is rounding noise somewhere are marginal whatever the sampling:
    # they do not drive the refinement of the batch
    bad = _refine_segments(steps, num.max_phase_step)
    for _ in range(num.max_refinements):
        seg = np.nonzero(bad[rel_min >= ROUNDING].any(axis=0))[0]
        lo, hi = omega[seg], omega[seg + 1]
        mid = np.where(lo > 0, np.sqrt(lo * np.where(lo > 0, hi, 1.0)), 0.5 * hi)
        fine = (mid > lo) & (mid < hi)
        seg, mid = seg[fine], mid[fine]
        if seg.size == 0:
            break
        chi_mid, rel_mid = evaluate(mid)
        rel_min = np.minimum(rel_min, rel_mid.min(axis=-1))
        with np.errstate(divide="ignore", invalid="ignore"):
            left = np.angle(chi_mid / chi[:, seg])
            right = np.angle(chi[:, seg + 1] / chi_mid)
        steps[:, seg] = left
        steps = np.insert(steps, seg + 1, right, axis=1)
        chi = np.insert(chi, seg + 1, chi_mid, axis=1)
        omega = np.insert(omega, seg + 1, mid)
        bad = _refine_segments(steps, num.max_phase_step)
    psi = np.angle(chi[:, -1] / (1j * omega[-1]) ** char.order)
    z = -(steps.sum(axis=-1) + np.angle(chi[:, 0]) - np.where(chi[:, 0].real > 0, 0.0, np.pi)
          - psi - char.order * np.pi / 2) / np.pi
    zr = np.rint(z)
    residual = np.abs(z - zr)
    near_kp_min = (np.abs(kp[:, None] - char.steady.Kp_min)
                   <= num.marginal_rtol * char.steady.Kp_min).any(axis=-1)
    # a zero at relative distance delta from the axis turns the phase at a rate of about
    # (multiplicity / delta) per relative frequency: above 1 / marginal_rtol it is marginal
    width = np.diff(omega) / (0.5 * (omega[:-1] + omega[1:]))
    rate = (np.abs(steps) / width).max(axis=-1)
    marginal = (bad.any(axis=-1) | ~np.isfinite(z) | (rate > 1.0 / num.marginal_rtol) | (rel_min < ROUNDING)
                | (rel_0 < num.marginal_rtol) | (residual > 0.1) | (np.abs(psi) > np.pi / 4)
                | near_kp_min)
    out = np.where(marginal, MARGINAL, zr).astype(np.int8)
    return out, marginal, residual, rel_min, int(omega.size)


def _refine_segments(steps: Float, max_step: float) -> NDArray[np.bool_]:
    """Segments to bisect: a phase step above ``max_step``, or one that differs from the
    mean of its neighbours by more than ``max_step / 2`` (the phase turning fast nearby: a
    cluster of zeros near the axis whose steps could add up to a multiple of ``2 pi``)."""
    bad = np.abs(steps) > max_step
    if steps.shape[-1] >= 3:
        mean = 0.5 * (steps[..., :-2] + steps[..., 2:])
        kink = np.abs(steps[..., 1:-1] - mean) > 0.5 * max_step
        bad[..., 1:-1] |= kink
        bad[..., :-2] |= kink
        bad[..., 2:] |= kink
    return bad
