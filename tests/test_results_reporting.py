"""Results report what was used: an override of one value (``R=8``) or a parameter axis
(``R=[5, 8]``) in ``.R``, the summary, the xarray attributes and the chart titles; the
overrides recorded; the guideway model named; the boundary curves' Hopf criticality, ``ell``
and Bautin points in the sweep's `to_xarray`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import hlstab

GRID = {"v_ratio": [1.3], "Kp": {"start": 1e4, "stop": 3e4, "num": 3},
        "Kd": {"start": 2e4, "stop": 5e4, "num": 3}}


@pytest.fixture(scope="module")
def at_8() -> hlstab.SweepResult:
    return hlstab.stability_map(R=8, **GRID)


def test_one_value_override_is_what_is_reported(at_8: hlstab.SweepResult) -> None:
    """Computed at 8 ohm, and said so; the same as a config with [magnet] R = 8 (independent
    path), and Kp_min = R I_ss / gap scales with R (docs/model.md section 4)."""
    base = hlstab.stability_map(**GRID)
    given = hlstab.stability_map({"magnet": {"R": 8.0}}, **GRID)
    assert at_8.R == 8.0 and "R = 8 ohm" in at_8.summary()
    assert at_8.to_xarray().attrs["R"] == 8.0
    np.testing.assert_array_equal(at_8.n_unstable, given.n_unstable)
    np.testing.assert_array_equal(at_8.eigenvalues, given.eigenvalues)
    assert at_8.Kp_min == pytest.approx(base.Kp_min * 8 / 5, rel=1e-12)
    assert json.loads(at_8.attrs["overrides"])["R"] == "8"


def test_one_value_override_survives_the_file(at_8: hlstab.SweepResult, tmp_path: Path) -> None:
    back = hlstab.open_result(at_8.to_hdf5(tmp_path / "r8.h5"))
    assert back.R == 8.0 and back.summary() == at_8.summary()


def test_an_axis_of_r_is_reported_as_an_axis() -> None:
    res = hlstab.stability_map(R=[5, 8], **GRID)
    assert res.dims == ("v_ratio", "R", "kd", "kp")
    assert "R = 5-8 ohm" in res.summary() and "R = 5 ohm" not in res.summary()
    with pytest.raises(ValueError, match="R: an axis"):
        _ = res.R
    ds = res.to_xarray()
    assert "R" not in ds.attrs and ds["R"].values.tolist() == [5.0, 8.0]
    kp_min = ds["kp_min"].values.ravel()
    assert kp_min[1] == pytest.approx(kp_min[0] * 8 / 5, rel=1e-12)


def test_summaries_name_the_guideway_model_and_the_overrides() -> None:
    res = hlstab.stability_map(guideway_model="lumped", EI="30e6 kN*m^2", **GRID)
    assert "lumped guideway" in res.summary()
    assert "EI = 30e6 kN*m^2" in res.summary()
    sim = hlstab.simulate(duration="0.05 s", R=8)
    assert "R = 8 ohm, beam guideway" in sim.summary() and "R = 8" in sim.summary().split("overrides")[1]
    hopf = hlstab.hopf_points(v_ratio=1.3, Kp="20 kV/m", EI="30e6 kN*m^2")
    assert "beam guideway" in hopf.summary() and "EI = 30e6 kN*m^2" in hopf.summary()


def test_chart_titles_name_the_guideway_model_and_the_overrides(
    at_8: hlstab.SweepResult,
) -> None:
    title = at_8.plot().get_suptitle()
    assert "beam guideway" in title and "$R$ = 8" in title and "set: R = 8" in title
    lumped = hlstab.stability_map(guideway_model="lumped", **GRID).plot().get_suptitle()
    assert "lumped guideway" in lumped


def test_info_names_the_guideway_model(cli: object) -> None:
    from clihelp import cli_invoke

    code, out, _ = cli_invoke("info")
    assert code == 0 and "Guideway model: beam" in out
    code, out, _ = cli_invoke("info", "--json")
    assert json.loads(out)["guideway_model"] == "beam"


def test_boundaries_criticality_ell_and_bautin_in_xarray() -> None:
    res = hlstab.stability_map(R=[5, 8], **GRID)
    ds = res.to_xarray()
    for name in ("boundary_kp", "boundary_kd", "boundary_omega", "boundary_ell",
                 "boundary_criticality", "bautin_kp", "bautin_kd", "bautin_omega"):
        assert name in ds and "units" in ds[name].attrs, name
        assert all(d in ds.coords for d in ds[name].dims), name
    for i, b in res.boundaries.items():
        j = np.unravel_index(i, res.outer_shape)
        n = int(ds["boundary_length"].values[j])
        assert n == b.kp.size
        np.testing.assert_array_equal(ds["boundary_kp"].values[j][:n], b.kp)
        crit = ds["boundary_criticality"].values[j][:n]
        np.testing.assert_array_equal(crit, b.extra["criticality"].data)
        ell = ds["boundary_ell"].values[j][:n]
        decided = crit != 0  # independent of the coding: the sign of ell decides
        assert decided.any()
        np.testing.assert_array_equal(np.sign(ell[decided]), crit[decided])
        assert np.isnan(ds["boundary_kp"].values[j][n:]).all()
        np.testing.assert_array_equal(ds["bautin_kp"].values[j][: b.extra["bautin_kp"].data.size],
                                      b.extra["bautin_kp"].data)


def test_hopf_point_dimension_has_a_coordinate() -> None:
    ds = hlstab.hopf_points(v_ratio=1.3, Kp="3 kV/m").to_xarray()
    assert ds["point"].values.tolist() == [0, 1]
    assert ds["n_other_unstable"].values.tolist() == [1, 1]
