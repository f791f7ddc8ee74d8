"""Batched outcomes against the stored single runs of the fast solver (issue 12 acceptance).

tests/data/atlas-reference.npz (scripts/make_atlas_reference.py): 21 x 21 gain pairs over
the published window at 1.3 and 0.5 c_cr, 30 s from a 1 mm offset, each run by
``hlstab simulate``'s fast solver.  The batched outcome must equal the single-run outcome
at every point except those the file lists as borderline (at most 2 %, each with its
reason), with amplitudes, periods and collision times within 1 %.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hlstab.config.schema import Config
from hlstab.model.bridge import build_model
from hlstab.nonlinear.batch import OUTCOMES, BatchPoints, BatchSettings, shared_band, simulate_batch
from hlstab.nonlinear.plant import Plant
from hlstab.nonlinear.rational import state_space_guideway

DATA = Path(__file__).parent / "data" / "atlas-reference.npz"


@pytest.fixture(scope="module")
def ref() -> dict[str, np.ndarray]:
    with np.load(DATA) as d:
        return {k: d[k] for k in d.files}


def _batch(ref: dict[str, np.ndarray], iv: int, mask: np.ndarray | None = None) -> tuple[np.ndarray, object]:
    model = build_model(Config())
    KP, KD = np.meshgrid(ref["Kp"], ref["Kd"], indexing="ij")
    plant = Plant.from_model(model, 0.0, 0.0, float(ref["v_ratio"][iv]))
    band = shared_band(model.guideway, plant, KP, KD)
    fit = state_space_guideway(model.guideway, plant.v, band, 1e-4)
    sel = np.ones(KP.shape, bool) if mask is None else mask
    res = simulate_batch(plant, fit.model, BatchPoints(KP[sel], KD[sel], float(ref["gap_offset"]), 0.0),
                         BatchSettings(duration=float(ref["duration"])))
    return sel, res


def test_reference_file_is_complete_and_borderline_is_rare(ref: dict[str, np.ndarray]) -> None:
    assert ref["done"].all()
    assert ref["outcome"].shape == (2, 21, 21)
    assert set(np.unique(ref["outcome"])) <= set(range(len(OUTCOMES)))
    assert list(ref["v_ratio"]) == [1.3, 0.5]
    b = ref["borderline"]
    assert b.sum() <= 0.02 * b.size
    assert all(r for r in ref["borderline_reason"][b]) and not any(ref["borderline_reason"][~b])
    # the window holds every outcome the atlas distinguishes (a test that can fail)
    for name in ("decays", "limit_cycle", "collision", "lost"):
        assert np.any(ref["outcome"] == OUTCOMES.index(name)), name


def _compare(ref: dict[str, np.ndarray], iv: int, sel: np.ndarray, res: object) -> None:
    want = ref["outcome"][iv][sel]
    ok = ~ref["borderline"][iv][sel]
    got = res.outcome  # type: ignore[attr-defined]
    bad = np.nonzero(ok & (got != want))[0]
    assert bad.size == 0, [(OUTCOMES[want[i]], OUTCOMES[got[i]]) for i in bad]
    same = ok & (got == want)
    for name in ("amplitude", "period", "collision_time"):
        a = ref[name][iv][sel][same]
        b = res.figures[name][same]  # type: ignore[attr-defined]
        fin = np.isfinite(a)
        np.testing.assert_array_equal(fin, np.isfinite(b), err_msg=name)
        np.testing.assert_allclose(b[fin], a[fin], rtol=1e-2, err_msg=name)


def test_random_reference_points_at_1p3(ref: dict[str, np.ndarray]) -> None:
    """A quick subset: 40 random points of the 1.3 c_cr grid."""
    rng = np.random.default_rng(12)
    mask = np.zeros((21, 21), bool)
    mask.ravel()[rng.choice(441, 40, replace=False)] = True
    sel, res = _batch(ref, 0, mask)
    _compare(ref, 0, sel, res)


@pytest.mark.slow
@pytest.mark.parametrize("iv", [0, 1], ids=["1.3c_cr", "0.5c_cr"])
def test_every_reference_point(ref: dict[str, np.ndarray], iv: int) -> None:
    sel, res = _batch(ref, iv)
    _compare(ref, iv, sel, res)
