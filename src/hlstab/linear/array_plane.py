"""The gain plane of several magnets at one speed (docs/model.md sections 7 and 14): what
`hlstab.linear.plane.evaluate_slice` computes for a model of ``N > 1`` magnets.

* The count and the boundary from one sampling of the ``N`` D-decomposition curves (the
  roots of a degree-``N`` polynomial in ``zeta = Kp + i omega Kd``,
  `hlstab.linear.array_count.count_array_plane`): the count from their row crossings
  (certified: each crossing refined on its own curve, or the points beside it counted by
  the argument principle), the marginal points recounted by the argument principle at the
  point (`count_and_boundary`); the boundary rows ``[Kp, Kd, omega]`` of all curves clipped to the
  chart in one ``(n, 3)`` array, NaN rows between pieces and between curves, and ``curve``
  (one int8 per row: which root ``0..N-1``; -1 on the NaN rows) so that a chart can style
  the curve families.
* The eigenvalues (`plane_eigenvalues`): the zeros of ``chi_N`` at every grid point
  (`locate_plane`: `hlstab.linear.array_eigen.array_eigenvalues_plane`, told the count);
  where the located
  right-half-plane zeros disagree with the count the point is redone by
  `hlstab.linear.magnets.array_verdict` (the count resampled beside the located zeros,
  the deflated search, marginal where they still disagree), so that every counted unstable
  zero is located or reported as not located (``n_located < n_unstable``).
* Per magnet: ``Kp_min,n`` (the slice's ``kp_min`` is the largest: below it some magnet
  is unstable at ``omega = 0``), the steady forces and currents.

* The Hopf criticality along the curves (section 11 with the matrix null vectors of
  ``chi_N``): `hlstab.linear.array_hopf.array_boundary_criticality` on the boundary rows,
  the same ``(ell, criticality, bautin)`` as the single magnet's.

`count_and_boundary` and `locate_plane` are the one call site each of the count and of
the eigenvalue search.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..model.bridge import Model
from ..model.guideway import MAX_BRANCH_POINTS
from ..model.magnets import ArrayCharacteristic
from .array_count import count_array, count_array_plane
from .array_eigen import array_eigenvalues_plane
from .array_hopf import array_boundary_criticality
from .counting import MARGINAL, GainPlane
from .magnets import array_verdict
from .numerics import Numerics

__all__ = ["ArraySlice", "beside_changes", "count_and_boundary", "count_plane", "evaluate_array_slice",
           "locate_plane", "plane_eigenvalues"]

Float = NDArray[np.float64]
Complex = NDArray[np.complex128]



@dataclass
class ArraySlice:
    """The several-magnet parts of a slice: the curve index of each boundary row and the
    per-magnet steady state (``Kp_min,n`` V/m, forces N, currents A)."""

    curve: NDArray[np.int8]
    magnet_kp_min: Float
    magnet_force: Float
    magnet_current: Float


def count_plane(char: ArrayCharacteristic, kp: Float, kd: Float, numerics: Numerics) -> NDArray[np.int8]:
    """Certified counts on the grid ``kp`` x ``kd``, shape ``(kd.size, kp.size)``, ``MARGINAL``
    where marginal (`count_and_boundary`)."""
    return count_and_boundary(char, kp, kd, numerics)[0]


def count_and_boundary(char: ArrayCharacteristic, kp: Float, kd: Float, numerics: Numerics,
                       ) -> tuple[NDArray[np.int8], Float, NDArray[np.int8]]:
    """The certified counts (``(kd.size, kp.size)``, ``MARGINAL`` where marginal), the
    boundary rows ``[Kp, Kd, omega]`` clipped to the chart (NaN rows between pieces and
    curves) and the curve of each row (-1 on the NaN rows), from one sampling of the ``N``
    zeta-root curves: their row crossings per curve
    (`hlstab.linear.array_count.count_array_plane`, certified: docs/model.md section 14),
    then every marginal point counted again by the argument principle at the point
    (`count_array`), which decides.

    Until the crossings were refined about the mean root (as the curves are labelled), two
    curves a few tens of V/m apart crossing a row between the same two samples could both
    be refined onto one curve (two modules 12.5 m apart, 0.5 c_cr, Kp 7.5 kV/m, Kd 4.17 kV
    s/m: 0 instead of 2), and every point beside a change of the count (`beside_changes`)
    was recounted; now a crossing whose curve is not certain has the points beside it
    counted by the argument principle inside `count_array_plane`."""
    plane = count_array_plane(char, kp, kd, numerics)
    counts = np.asarray(plane.n_unstable, dtype=np.int8).copy()
    redo = counts == MARGINAL
    if redo.any():
        KP, KD = np.meshgrid(kp, kd)
        counts[redo] = count_array(char, KP[redo], KD[redo], numerics).n_unstable
    return counts, plane.boundary, np.asarray(plane.boundary_curve, dtype=np.int8)


def beside_changes(counts: NDArray[np.int8]) -> NDArray[np.bool_]:
    """Grid points with a 4-neighbour of another count, and the marginal ones (what the
    sweep recounted before the crossings were certain: `scripts/bench_magnets.py --check`
    counts them by the argument principle too)."""
    edge = counts == MARGINAL
    dv = counts[1:, :] != counts[:-1, :]
    dh = counts[:, 1:] != counts[:, :-1]
    edge[1:, :] |= dv
    edge[:-1, :] |= dv
    edge[:, 1:] |= dh
    edge[:, :-1] |= dh
    return edge


def locate_plane(
    char: ArrayCharacteristic, kp: Float, kd: Float, numerics: Numerics, n_unstable: NDArray[np.int8],
) -> Complex:
    """Zeros of ``chi_N`` at every grid point, ``(kd.size, kp.size, modes)`` NaN-padded,
    told the counts: `hlstab.linear.array_eigen.array_eigenvalues_plane` (continued across
    the grid from coarse points; `hlstab.linear.magnets.array_eigenvalues` is the per-point
    search it falls back on)."""
    return array_eigenvalues_plane(char, kp, kd, numerics, n_unstable)


def _padded(found: list[Complex], shape: tuple[int, int]) -> Complex:
    modes = max(1, max(r.size for r in found))
    out = np.full((len(found), modes), np.nan + 0j)
    for flat, roots in enumerate(found):
        out[flat, : roots.size] = roots
    return out.reshape(*shape, modes)


def plane_eigenvalues(
    char: ArrayCharacteristic, kp: Float, kd: Float, numerics: Numerics, n_unstable: NDArray[np.int8],
) -> tuple[Complex, NDArray[np.int8]]:
    """The zeros of every grid point (`locate_plane`) and the counts, revised where the
    located right-half-plane zeros disagree with a count that is not marginal: there the
    point is redone by `array_verdict` (its count resampled beside the located zeros, the
    deflated search; ``MARGINAL`` where they still disagree)."""
    eig = locate_plane(char, kp, kd, numerics, n_unstable)
    counts = n_unstable.copy()
    located = np.sum(np.isfinite(eig) & (eig.real > 0), axis=-1)
    redo = np.argwhere((counts != MARGINAL) & (located != counts))
    if redo.size == 0:
        return eig, counts
    found = [eig[i, j][np.isfinite(eig[i, j])] for i in range(eig.shape[0]) for j in range(eig.shape[1])]
    for i, j in redo.tolist():  # the few points whose zeros contradict their count
        verdict = array_verdict(char, float(kp[j]), float(kd[i]), numerics)
        found[i * eig.shape[1] + j], counts[i, j] = verdict.eigenvalues, verdict.n_unstable
    return _padded(found, counts.shape), counts


def evaluate_array_slice(
    model: Model, v_ratio: float, plane: GainPlane, numerics: Numerics, verdicts_only: bool,
) -> tuple[dict[str, NDArray], ArraySlice]:
    """The slice of ``model`` (``N > 1`` magnets) at ``v_ratio``: the arrays of
    `hlstab.linear.plane.SliceResult` (``n_unstable``, ``boundary``, ``branch_points``,
    ``kp_min`` and, unless ``verdicts_only``, ``eigenvalues``, ``n_located``) and the
    several-magnet parts (`ArraySlice`)."""
    steady = model.array_steady_state(v_ratio)
    char = ArrayCharacteristic(model.magnet_array(), steady)
    kp, kd = np.asarray(plane.kp, dtype=float), np.asarray(plane.kd, dtype=float)
    counts, boundary, curve = count_and_boundary(char, kp, kd, numerics)
    bp = np.full(MAX_BRANCH_POINTS, np.nan + 0j)
    pts = model.guideway.branch_points(char.v)
    bp[: pts.size] = pts
    out: dict[str, NDArray] = {"boundary": boundary, "branch_points": bp,
                               "kp_min": np.array(float(np.max(steady.Kp_min)))}
    # the Hopf criticality along the curves (docs/model.md sections 11 and 14)
    out["boundary_ell"], out["boundary_criticality"], out["bautin"] = array_boundary_criticality(
        char.array, char.v, boundary)
    if not verdicts_only:
        eig, counts = plane_eigenvalues(char, kp, kd, numerics, counts)
        out["eigenvalues"] = eig
        out["n_located"] = np.sum(np.isfinite(eig) & (eig.real > 0), axis=-1).astype(np.int8)
    out["n_unstable"] = counts
    extra = ArraySlice(curve=curve, magnet_kp_min=np.asarray(steady.Kp_min, dtype=float),
                       magnet_force=np.asarray(steady.forces, dtype=float),
                       magnet_current=np.asarray(steady.currents, dtype=float))
    return out, extra
