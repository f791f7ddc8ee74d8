"""``hlstab simulate`` with several magnets (docs/model.md section 14): the simulation file
with a ``magnet`` dim, its reader's refusals, the summary, CSV, xarray and chart; the
collision naming the magnet in both solvers; the atlas refusing a continuation of N > 1
before any work.

References: the steady deflection under each magnet from the exact static cross receptance
(`hlstab.model.cross.cross_receptance` at s = 0); the reference solver for the collision of
the fast one; a file of one magnet keeps its layout (no magnet datasets, the same attribute
units).
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from clihelp import cli_invoke, cli_user_error

import hlstab
from hlstab.errors import UserError
from hlstab.model.cross import cross_receptance
from hlstab.model.guideway import Beam

PAIR = """
[vehicle]
magnets = ["-6 m", "6 m"]
body = "rigid"
J = "91800 kg*m^2"

[control]
Kp = "20 kV/m"
Kd = "20 kV*s/m"

[simulation]
v_ratio = 1.3
duration = "0.2 s"
gap_offset = "1 mm"
"""

COLLISION = """
[guideway]
model = "lumped"

[vehicle]
magnets = ["-4 m", "8 m"]
body = "rigid"
J = "91800 kg*m^2"

[control]
Kp = "100 kV/m"
Kd = "2 kV*s/m"

[simulation]
v_ratio = 0.5
duration = "0.3 s"
gap_offset = "3 mm"
"""


@pytest.fixture(scope="module")
def pair_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("pair")
    cfg = d / "pair.toml"
    cfg.write_text(PAIR)
    code, out, err = cli_invoke("simulate", cfg, "-o", d / "pair.h5", "--csv", d / "pair.csv")
    assert code == 0, err
    return d, out


def test_rigid_pair_file(pair_file):
    """The file: series time x magnet, the layout's attributes, the steady deflection under
    each magnet from the exact static cross receptance, the start at the configured offset."""
    d, out = pair_file
    assert out.startswith("wrote ") and "2 magnets (rigid) at -6, 6 m" in out
    res = hlstab.open_result(d / "pair.h5")
    assert res.n_magnets == 2 and list(res.positions) == [-6.0, 6.0]
    assert res.gap.shape == res.force.shape == (201, 2)
    assert np.allclose(res.gap[0], 0.016, atol=1e-12)
    attrs = res.attrs
    assert attrs["n_magnets"] == 2 and attrs["body"] == "rigid" and attrs["stop_magnet"] == -1
    beam = Beam(EI=2.5e10, rho=1400.0, k_d=2.8e7, c_d=2.0e4)
    v = 1.3 * beam.critical_speed
    x = np.array([-6.0, 6.0])
    G0 = cross_receptance(beam, x[:, None] - x[None, :], 0.0, v).real
    F = np.asarray(attrs["magnet_force"])
    assert F.sum() == pytest.approx(7650 * 9.81, rel=1e-12)
    assert np.allclose(np.asarray(attrs["magnet_w0_ss"]), -G0 @ F, rtol=1e-9, atol=0)
    with h5py.File(d / "pair.h5") as f:
        assert json.loads(f.attrs["attribute_units"])["magnet_positions"] == "m"
        assert f["gap"].attrs["dims"] == "time,magnet"
        assert list(f["magnet"][()]) == [0, 1]
    ds = res.to_xarray()
    assert ds["gap"].dims == ("time", "magnet")
    assert list(ds["magnet_position"].values) == [-6.0, 6.0]
    header = (d / "pair.csv").read_text().splitlines()[0]
    assert header.startswith("time (s),gap[1] (m),gap[2] (m),")
    fig = res.plot()
    assert len(fig.axes[0].get_lines()) == 2  # one line per magnet in the gap panel
    again = res.to_hdf5(d / "again.h5")  # a file read back writes the same file
    back = hlstab.open_result(again)
    assert np.array_equal(back.gap, res.gap) and np.array_equal(back.positions, res.positions)
    assert back.summary() == res.summary()


@pytest.mark.parametrize("tamper, words", [
    (lambda f: f.attrs.__setitem__("n_magnets", 3), "magnet_positions"),
    (lambda f: f.attrs.__setitem__("stop_magnet", 2), "stop_magnet"),
    (lambda f: (f.__delitem__("magnet"), f.create_dataset("magnet", data=[0, 0])), "/magnet"),
    (lambda f: (f.__delitem__("current_off_magnet"),
                f.create_dataset("current_off_magnet", data=[1])), "current_off_magnet"),
    (lambda f: f.attrs.__delitem__("n_magnets"), "n_magnets"),
])
def test_reader_refuses_tampered_magnet_files(pair_file, tmp_path, tamper, words):
    d, _ = pair_file
    bad = tmp_path / "bad.h5"
    bad.write_bytes((d / "pair.h5").read_bytes())
    with h5py.File(bad, "r+") as f:
        tamper(f)
    with pytest.raises(UserError, match=words.replace("/", "")):
        hlstab.open_result(bad)


def test_collision_names_the_magnet_in_both_solvers(tmp_path):
    """Magnets at -4 m and 8 m on a rigid body (unequal forces), far beyond the boundary: the
    rear magnet hits the rail first; the reference solver finds the same magnet and time."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(COLLISION)
    lines = {}
    for solver in ("fast", "reference"):
        code, out, err = cli_invoke("simulate", cfg, "-o", tmp_path / f"{solver}.h5",
                                    "--solver", solver)
        assert code == 0, err
        lines[solver] = out
        assert "collision at magnet 1 (x = -4 m) at t = 0.15" in out, out
    fast = hlstab.open_result(tmp_path / "fast.h5")
    ref = hlstab.open_result(tmp_path / "reference.h5")
    assert fast.outcome == ref.outcome == "collision"
    assert fast.attrs["stop_magnet"] == ref.attrs["stop_magnet"] == 0
    assert fast.gap[-1, 0] == pytest.approx(0.0, abs=1e-12) and fast.gap[-1, 1] > 0
    assert fast.attrs["stop_time"] == pytest.approx(ref.attrs["stop_time"], abs=5e-4)


def test_atlas_refuses_a_continuation_of_several_magnets_before_any_work(tmp_path):
    """The atlas runs several magnets (tests/test_magnets_atlas.py) but not as a continuation."""
    cfg = tmp_path / "a.toml"
    cfg.write_text(PAIR + '\n[atlas]\ncontinuation = "Kd"\n')
    cli_user_error("atlas", (cfg, "-o", tmp_path / "a.h5"), "[atlas] continuation",
                   "not implemented for 2 magnets")
    assert not (tmp_path / "a.h5").exists()


def test_one_magnet_file_has_no_magnet_datasets(tmp_path):
    """N = 1 keeps today's layout: 1-D series, no /magnet, the original attribute units."""
    from hlstab.results.simulation import ATTRIBUTE_UNITS

    res = hlstab.simulate(None, duration="0.05 s")
    res.to_hdf5(tmp_path / "one.h5")
    with h5py.File(tmp_path / "one.h5") as f:
        assert "magnet" not in f and "current_off_magnet" not in f
        assert f["gap"].attrs["dims"] == "time"
        assert json.loads(f.attrs["attribute_units"]) == ATTRIBUTE_UNITS
        assert "n_magnets" not in f.attrs


def test_budget_counts_the_magnets():
    """The reference solver's work grows as the pairs: a run the check starts for one magnet
    is refused for ten before any work, naming the keys."""
    from hlstab.runs.budget import MAX_WALL_SECONDS, check_simulation

    one = check_simulation("reference", 100.0, 1e-3, 2e-4)
    assert one.seconds < MAX_WALL_SECONDS < 100 * one.seconds
    with pytest.raises(UserError, match=r"\[simulation\] time_step, duration"):
        check_simulation("reference", 100.0, 1e-3, 2e-4, magnets=10)
