"""The several-magnet plane count of the sweep (`hlstab.linear.array_plane.count_plane`): the
zeta-root curves' row crossings (each crossing refined on its own curve), the marginal points
recounted by the argument principle. Checked against the argument principle at every point
(`count_array`), on the grid where the curve count alone was once wrong (docs/model.md
section 14)."""

from __future__ import annotations

import numpy as np
import pytest

from hlstab.config.schema import config_from_dict
from hlstab.linear.array_count import count_array, count_array_plane
from hlstab.linear.array_plane import beside_changes, count_plane
from hlstab.linear.numerics import Numerics
from hlstab.model.bridge import build_model
from hlstab.model.magnets import ArrayCharacteristic


def characteristic(magnets: list[str], v_ratio: float) -> ArrayCharacteristic:
    model = build_model(config_from_dict({"vehicle": {"magnets": magnets}}), several_magnets=True)
    return ArrayCharacteristic(model.magnet_array(), model.array_steady_state(v_ratio))


@pytest.mark.parametrize(("magnets", "v_ratio"), [(["-6.25 m", "6.25 m"], 0.5),
                                                  (["-12.5 m", "12.5 m"], 0.1)])
def test_recount_beside_changes_equals_the_count_at_every_point(magnets: list[str],
                                                                v_ratio: float) -> None:
    char, num = characteristic(magnets, v_ratio), Numerics()
    kp, kd = np.linspace(0, 6e4, 25), np.linspace(0, 1e5, 25 if v_ratio == 0.5 else 28)
    KP, KD = np.meshgrid(kp, kd)
    every = count_array(char, KP, KD, num).n_unstable
    assert np.array_equal(count_plane(char, kp, kd, num), every)


def test_the_point_the_curve_count_alone_got_wrong() -> None:
    """Two modules 12.5 m apart, 0.5 c_cr: at Kp 7.5 kV/m, Kd 4.17 kV s/m the point lies
    between two curves 45 V/m apart; the curve count alone said 0, the point has 2."""
    char, num = characteristic(["-6.25 m", "6.25 m"], 0.5), Numerics()
    kp, kd = np.linspace(0, 6e4, 25), np.linspace(0, 1e5, 25)
    i, j = 1, 3
    assert kp[j] == 7500.0 and kd[i] == pytest.approx(4166.67, abs=0.01)
    assert int(count_array(char, kp[j], kd[i], num).n_unstable) == 2
    assert count_plane(char, kp, kd, num)[i, j] == 2
    fast = count_array_plane(char, kp, kd, num).n_unstable
    assert beside_changes(fast)[i, j]  # the wrong point is next to a change: it is recounted


def test_beside_changes() -> None:
    c = np.array([[0, 0, 0], [0, 2, 2], [-1, 2, 2]], dtype=np.int8)
    assert beside_changes(c).tolist() == [[False, True, True], [True, True, True],
                                          [True, True, False]]
