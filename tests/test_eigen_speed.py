"""Accuracy of the fast (compiled) eigenvalue search (docs/model.md sections 5-7, issue 13).

Three independent references:

* the pre-move published chart set (a file of `hlstab sweep`), of which a small subset is
  stored in tests/data/chartset-eigenvalues-subset.npz (every 10th Kp and Kd at
  0.7, 1.3 and 2.0 c_cr): same NaN pattern, every eigenvalue within 1e-10 relative;
* the vectorised numpy iteration (the pre-move algorithm, the fallback without numba)
  run at a tighter Newton tolerance: same roots located at every point, within 1e-10;
* one Newton correction computed by the model's own numpy code (fresh wavenumbers on
  the physical sheet, `Characteristic.parts_and_derivatives`): every located
  eigenvalue is a zero of chi to better than 1e-11 relative (but for a few zeros of the
  continuation a hair across a cut, accepted by the 1e-9 residual rule as before).

And the guarantees: verdicts untouched, located unstable eigenvalues equal the count at
every point, no NaN where the reference has a value.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import hlstab.linear.eigenvalues as eigmod
from hlstab.config.schema import Config
from hlstab.linear.counting import GainPlane, count_gain_plane
from hlstab.linear.eigenvalues import ZERO_RESIDUAL, eigenvalues_gain_plane, sheet_residual
from hlstab.model.bridge import build_model
from hlstab.model.characteristic import Characteristic

DATA = Path(__file__).parent / "data" / "chartset-eigenvalues-subset.npz"
MODEL = build_model(Config())
NUM = Config().numerics.to_numerics()


def _located_unstable(eig: np.ndarray) -> np.ndarray:
    return np.sum(np.isfinite(eig) & (eig.real > 0), axis=-1)


def _relative_error(a: np.ndarray, b: np.ndarray) -> float:
    both = np.isfinite(a) & np.isfinite(b)
    if not both.any():
        return 0.0
    return float(np.max(np.abs(a[both] - b[both]) / np.abs(b[both])))


def _newton_correction(char: Characteristic, s: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> np.ndarray:
    """|chi / chi'| / |s| by the model's numpy code on the physical sheet."""
    A, dA, B, dB = char.parts_and_derivatives(s)
    p = kp - char.p_offset
    chi = A + (p + kd * s) * B
    dchi = dA + kd * B + (p + kd * s) * dB
    return np.abs(chi / dchi) / np.abs(s)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_chart_planes_match_the_pre_move_chart_set(k: int) -> None:
    ref = np.load(DATA)
    stride = int(ref["stride"])
    v = float(ref["v_ratio"][k])
    plane = GainPlane(ref["kp"], ref["kd"])
    char = MODEL.characteristic(v)
    count = count_gain_plane(char, plane, NUM)
    eig, agree = eigenvalues_gain_plane(char, plane, NUM, n_unstable=count.n_unstable, count=count)
    sub = eig[::stride, ::stride]
    np.testing.assert_array_equal(count.n_unstable[::stride, ::stride], ref["n_unstable"][k])
    np.testing.assert_array_equal(np.isfinite(sub), np.isfinite(ref["eigenvalues"][k]))
    assert _relative_error(sub, ref["eigenvalues"][k]) < 1e-10
    np.testing.assert_array_equal(_located_unstable(sub), ref["n_located_unstable"][k])
    # the guarantee on the whole plane: every unstable eigenvalue the count reports is located
    assert agree.all()
    np.testing.assert_array_equal(_located_unstable(eig), count.n_unstable)
    # every located eigenvalue is a zero of chi (independent numpy evaluation)
    KP, KD = np.meshgrid(plane.kp, plane.kd)
    fin = np.isfinite(eig)
    kp = np.broadcast_to(KP[..., None], eig.shape)[fin]
    kd = np.broadcast_to(KD[..., None], eig.shape)[fin]
    corr = _newton_correction(char, eig[fin], kp, kd)
    backward = sheet_residual(char, eig[fin], kp, kd)
    assert backward.max() <= ZERO_RESIDUAL  # the acceptance rule
    # a few zeros of the continuation lie a hair across a cut, where the two sheets differ
    # by < 1e-9 (8 points at 2.0 c_cr, as before the move); all others are zeros of chi on
    # the physical sheet to round-off
    clean = backward < 1e-13
    assert clean.mean() > 0.999
    assert corr[clean].max() < 1e-11


@pytest.mark.parametrize("v_ratio", [0.6, 0.9, 1.3])
def test_compiled_search_equals_the_numpy_iteration_at_tighter_tolerance(
    v_ratio: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Same roots at every point of a 41 x 41 plane (coarse-to-fine path) as the pre-move
    vectorised iteration run with a 100x tighter step tolerance."""
    plane = GainPlane(np.linspace(0.0, 6e4, 41), np.linspace(0.0, 1e5, 41))
    char = MODEL.characteristic(v_ratio)
    count = count_gain_plane(char, plane, NUM)
    fast, agree = eigenvalues_gain_plane(char, plane, NUM, n_unstable=count.n_unstable, count=count)
    tight = type(NUM)(**{**NUM.__dict__, "newton_tol": NUM.newton_tol / 100})
    monkeypatch.setattr(eigmod, "USE_COMPILED", False)
    ref, agree_ref = eigenvalues_gain_plane(char, plane, tight, n_unstable=count.n_unstable,
                                            count=count)
    np.testing.assert_array_equal(np.isfinite(fast), np.isfinite(ref))
    assert _relative_error(fast, ref) < 1e-10
    assert agree.all() and agree_ref.all()
    np.testing.assert_array_equal(_located_unstable(fast), count.n_unstable)


def test_refine_roots_compiled_and_numpy_agree_with_deflation(monkeypatch: pytest.MonkeyPatch) -> None:
    """The kernel's deflation and duplicate rejection behave as the numpy iteration's."""
    char = MODEL.characteristic(1.3)
    rng = np.random.default_rng(7)
    seeds = rng.uniform(-30, 10, 200) + 1j * rng.uniform(0, 150, 200)
    kp = rng.uniform(0, 6e4, 200)
    kd = rng.uniform(0, 1e5, 200)
    first, ok1 = eigmod.refine_roots(char, seeds, kp, kd)
    known = np.stack([first, np.conj(first)], axis=-1)
    second, ok2 = eigmod.refine_roots(char, seeds + 5.0, kp, kd, known=known)
    monkeypatch.setattr(eigmod, "USE_COMPILED", False)
    first_np, ok1_np = eigmod.refine_roots(char, seeds, kp, kd)
    second_np, ok2_np = eigmod.refine_roots(char, seeds + 5.0, kp, kd, known=known)
    np.testing.assert_array_equal(ok1, ok1_np)
    np.testing.assert_array_equal(ok2, ok2_np)
    assert ok1.sum() > 100 and ok2.sum() > 10
    assert _relative_error(first, first_np) < 1e-10
    assert _relative_error(second, second_np) < 1e-10


@pytest.mark.parametrize("v_ratio", [0.5, 1.3, 2.0])
def test_shared_seed_states_give_the_same_bits(v_ratio: float) -> None:
    """``refine_roots(..., seed_states=(seed_states(seeds), row))``, the fine grid's way
    (each seed's first iteration evaluated once for the many points it seeds), returns the
    same bits and acceptances as Newton from each seed on its own; also with NaN seeds."""
    char = MODEL.characteristic(v_ratio)
    rng = np.random.default_rng(11)
    shared = rng.uniform(-30, 10, 60) + 1j * rng.uniform(0, 150, 60)
    shared[::13] = np.nan
    row = rng.integers(0, shared.size, 3000)
    kp = rng.uniform(0, 6e4, row.size)
    kd = rng.uniform(0, 1e5, row.size)
    states = eigmod.seed_states(char, shared)
    assert states is not None and states.states.shape == (60, 8)
    assert np.isnan(states.states[::13]).all()
    fast, ok_fast = eigmod.refine_roots(char, shared[row], kp, kd, seed_states=(states, row))
    alone, ok_alone = eigmod.refine_roots(char, shared[row], kp, kd)
    np.testing.assert_array_equal(ok_fast, ok_alone)
    np.testing.assert_array_equal(fast, alone)
    assert ok_fast.sum() > 1000  # most runs converge: the comparison is not vacuous


@pytest.mark.parametrize("slots", [None, slice(0, 3), slice(3, 5)])
def test_merge_distinct_compiled_equals_numpy(slots: slice | None,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """The compiled merge fills the same slots with the same roots as the numpy one: NaN
    slots, duplicates within 1e-7 relative (of found roots and of earlier candidates) and
    rows without a free slot included."""
    rng = np.random.default_rng(3)
    n = 500
    base = rng.normal(size=(n, 4)) * 30 + 1j * rng.normal(size=(n, 4)) * 80
    found = np.where(rng.random((n, 5)) < 0.4, np.nan + 0j, np.c_[base, base[:, :1] * 2])
    new = base[:, rng.permutation(4)[:3]] * np.where(rng.random((n, 3)) < 0.5, 1 + 3e-8, 1 + 1e-6)
    new[rng.random((n, 3)) < 0.2] = np.nan
    new[:, 2] = np.where(rng.random(n) < 0.3, new[:, 0] * (1 + 1e-9), new[:, 2])  # repeats
    assert eigmod._compiled_kernels() is not None  # loaded: the merge below is compiled
    fast = eigmod._merge_distinct(found, new, slots)
    monkeypatch.setattr(eigmod, "USE_COMPILED", False)
    monkeypatch.setattr(eigmod, "_KERNELS", [])
    slow = eigmod._merge_distinct(found, new, slots)
    np.testing.assert_array_equal(fast, slow)
    assert np.isfinite(fast).sum() > np.isfinite(found).sum()  # the test merges something
    np.testing.assert_array_equal(found[np.isfinite(found)], fast[np.isfinite(found)])
