"""SliceStack: a sweep's result filled slice by slice as the slices arrive (any order),
against a plain stacking of the same slices."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from numpy.typing import NDArray

from hlstab.linear.plane import SliceResult as Slice
from hlstab.results.sweep import Axis, SliceStack, SweepResult

OUTER = (Axis("v_ratio", np.array([0.5, 1.0, 1.5, 2.0]), "1"),)
P = Axis("kp", np.linspace(0.0, 1.0, 5), "V/m")
D = Axis("kd", np.linspace(0.0, 2.0, 3), "V*s/m")
AXES = (OUTER, P, D)


def _slices(modes: list[int | None], seed: int = 0) -> list[Slice]:
    rng = np.random.default_rng(seed)
    out = []
    for i, m in enumerate(modes):
        eig = None
        if m is not None:
            eig = rng.normal(size=(3, 5, m)) + 1j * rng.normal(size=(3, 5, m))
            eig[rng.random(eig.shape) < 0.3] = np.nan
        out.append(Slice(
            n_unstable=rng.integers(-1, 3, (3, 5)).astype(np.int8),
            boundary=rng.normal(size=(7, 3)), branch_points=rng.normal(size=6) + 0j,
            kp_min=float(i) + 0.5, eigenvalues=eig,
            n_located=None if eig is None else rng.integers(0, 3, (3, 5)).astype(np.int8)))
    return out


def _reference(slices: list[Slice]) -> tuple[NDArray[np.complex128], NDArray[np.float64]]:
    """Eigenvalues NaN-padded to the most slots, and the largest real part per point."""
    n = max(s.eigenvalues.shape[-1] for s in slices if s.eigenvalues is not None)
    eig = np.full((len(slices), 3, 5, n), np.nan + 0j)
    for i, s in enumerate(slices):
        if s.eigenvalues is not None:
            eig[i, ..., : s.eigenvalues.shape[-1]] = s.eigenvalues
    real = np.where(np.isfinite(eig), eig.real, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN points: NaN
        sa = np.nanmax(real, axis=-1)
    return eig, sa


def _stacked(slices: list[Slice], order: list[int]) -> SweepResult:
    stack = SliceStack(AXES)
    for i in order:
        stack.add(i, slices[i])
    return stack.result({"kind": "sweep"})


@pytest.mark.parametrize("order", [[0, 1, 2, 3], [3, 1, 0, 2], [2, 3, 1, 0]])
def test_any_arrival_order_gives_the_plain_stack(order: list[int]) -> None:
    """Slots grow when a later slice has more (3, then 5); a slice without eigenvalues is
    NaN there, with no located eigenvalue and a NaN spectral abscissa."""
    slices = _slices([3, 5, None, 4])
    got = _stacked(slices, order)
    eig, sa = _reference(slices)
    assert got.eigenvalues is not None and got.spectral_abscissa is not None
    np.testing.assert_array_equal(got.eigenvalues, eig)
    np.testing.assert_array_equal(got.spectral_abscissa, sa)
    np.testing.assert_array_equal(got.n_unstable, np.stack([s.n_unstable for s in slices]))
    assert got.n_located_unstable is not None
    np.testing.assert_array_equal(got.n_located_unstable[2], 0)
    np.testing.assert_array_equal(got.n_located_unstable[[0, 1, 3]],
                                  np.stack([slices[i].n_located for i in (0, 1, 3)]))
    np.testing.assert_array_equal(got.kp_min, [0.5, 1.5, 2.5, 3.5])
    assert list(got.boundaries) == [0, 1, 2, 3]
    np.testing.assert_array_equal(got.boundaries[order[0]].kp, slices[order[0]].boundary[:, 0])
    assert got.boundaries[1].attrs == {"v_ratio": 1.0, "kp_min": 1.5}


def test_from_slices_is_the_stack() -> None:
    slices = _slices([4, 4, 4, 4], seed=3)
    a = SweepResult.from_slices(AXES, slices, {"kind": "sweep"})
    b = _stacked(slices, [1, 0, 3, 2])
    assert a.eigenvalues is not None and b.eigenvalues is not None
    np.testing.assert_array_equal(a.eigenvalues, b.eigenvalues)
    np.testing.assert_array_equal(a.spectral_abscissa, b.spectral_abscissa)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="3 given, the axes have 4"):
        SweepResult.from_slices(AXES, slices[:3], {})


def test_a_missing_slice_is_refused() -> None:
    stack = SliceStack(AXES)
    for i, s in zip((0, 2), _slices([3, 3]), strict=True):
        stack.add(i, s)
    assert 2 in stack and 1 not in stack
    with pytest.raises(ValueError, match=r"slices \[1, 3\] not added"):
        stack.result({})


def test_verdicts_only_has_no_eigenvalue_arrays() -> None:
    stack = SliceStack(AXES, verdicts_only=True)
    for i, s in enumerate(_slices([None] * 4)):
        stack.add(i, s)
    res = stack.result({})
    assert res.eigenvalues is None and res.spectral_abscissa is None
    assert res.n_located_unstable is None
