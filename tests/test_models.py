"""Comparison models (rigid, lumped, spring contact, moving mass), parameter axes, dask."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from clihelp import cli_process as hlstab  # the one CLI helper

from hlstab.config.schema import config_from_dict
from hlstab.linear.counting import GainPlane, count_direct, count_gain_plane
from hlstab.model.bridge import build_model, lumped_equivalent
from hlstab.model.guideway import Beam, LumpedGuideway, RigidGuideway
from hlstab.runs.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]
ONE = GainPlane(np.array([1.0]), np.array([0.0]))  # the fixed point of the moving mass


def model(**sections: dict) -> object:
    return build_model(config_from_dict(sections))


# --------------------------------------------------------------------------- guideway models


def test_config_selects_the_guideway_model() -> None:
    assert isinstance(model(guideway={"model": "rigid"}).guideway, RigidGuideway)
    lumped = model(guideway={"model": "lumped", "k_g": "300 MN/m"}).guideway
    assert isinstance(lumped, LumpedGuideway) and lumped.k_g == 3e8
    assert isinstance(model().guideway, Beam)


def test_lumped_default_is_the_beams_one_dof_equivalent() -> None:
    beam = model().beam
    eq = lumped_equivalent(beam)
    assert eq.k_g == pytest.approx(1.0 / beam.static_receptance(), rel=1e-12)  # same static receptance
    assert np.sqrt(eq.k_g / eq.m_g) == pytest.approx(np.sqrt(beam.k_d / beam.rho), rel=1e-12)  # cut-on
    assert eq.c_g / eq.m_g == pytest.approx(beam.c_d / beam.rho, rel=1e-12)


@pytest.mark.parametrize("kind", ["ems", "spring", "mass"])
@pytest.mark.parametrize("gw", ["beam", "rigid", "lumped"])
def test_counting_stays_certified_for_every_variant(kind: str, gw: str) -> None:
    m = model(guideway={"model": gw}, suspension={"kind": kind})
    if kind == "ems":
        points = [(2e4, 4e4), (2e4, 2e4), (5e3, 5e4), (4e4, 1e4)]
    elif kind == "spring":
        points = [(1e7, 0.0), (1e8, 2e4), (1e6, 1e5)]
    else:
        points = [(1.0, 0.0)]
    for v in (0.5, 1.3, 2.5):
        char = m.characteristic(v)
        for p, d in points:
            n = count_gain_plane(char, GainPlane(np.array([p]), np.array([d]))).n_unstable[0, 0]
            z, frac = count_direct(char, p, d)
            assert frac < 0.05 and n == z, (kind, gw, v, p, d)


def test_rigid_and_lumped_models_do_not_depend_on_speed() -> None:
    plane = GainPlane(np.linspace(0, 6e4, 41), np.linspace(0, 1e5, 41))
    for gw in ("rigid", "lumped"):
        m = model(guideway={"model": gw})
        base = count_gain_plane(m.characteristic(0.1), plane).n_unstable
        for v in (0.9, 1.3, 2.0):
            assert np.array_equal(count_gain_plane(m.characteristic(v), plane).n_unstable, base)


@pytest.mark.slow
def test_lumped_guideway_adds_two_eigenvalues(tmp_path: Path) -> None:
    cfg = tmp_path / "l.toml"
    cfg.write_text('[guideway]\nmodel = "lumped"\n[sweep]\nv_ratio = 1.3\nKp = "20 kV/m"\nKd = "40 kV*s/m"\n')
    assert hlstab("sweep", str(cfg), "-o", str(tmp_path / "l.h5"), "-q").returncode == 0
    with h5py.File(tmp_path / "l.h5") as f:
        eig = f["stability/eigenvalues"][0, 0, 0]
        assert f.attrs["guideway_model"] == "lumped"
    assert np.isfinite(eig).sum() == 5


@pytest.mark.slow
def test_beam_misses_nothing_the_simple_models_see_but_they_miss_the_wave_instability(tmp_path: Path) -> None:
    """The published claim: rigid and one-DOF guideways miss the wave-induced instability."""
    out = tmp_path / "cmp.h5"
    res = hlstab("sweep", str(ROOT / "configs/compare-guideways.toml"), "-o", str(out), "-q",
                 "--verdicts-only")
    assert res.returncode == 0, res.stderr
    with h5py.File(out) as f:
        n = f["stability/n_unstable"][...]
        models = [m.decode() if isinstance(m, bytes) else m for m in f["grid/guideway_model"][...]]
        v = f["grid/v_ratio"][...]
        kp, kd = f["grid/kp"][...], f["grid/kd"][...]
        assert f["stability/n_unstable"].attrs["dims"] == "v_ratio,guideway_model,kd,kp"
        assert f.attrs["guideway_model"] == "beam,lumped,rigid"  # provenance names every model
    beam, lumped, rigid = (n[:, models.index(m)] for m in ("beam", "lumped", "rigid"))
    hi = int(np.argmin(abs(v - 1.3)))
    i20, i20d = np.argmin(abs(kp - 2e4)), np.argmin(abs(kd - 2e4))
    assert beam[hi, i20d, i20] > 0 and rigid[hi, i20d, i20] == 0 and lumped[hi, i20d, i20] == 0
    # where the beam is unstable but the rigid guideway is stable: the wave-induced instability
    assert np.sum((beam[hi] > 0) & (rigid[hi] == 0)) > 500


# --------------------------------------------------------------------------- moving oscillator / mass


def instability_speed(m: object, p: float, d: float, lo: float = 0.5, hi: float = 6.0) -> float:
    def unstable(v: float) -> bool:
        return count_gain_plane(m.characteristic(v), GainPlane(np.array([p]), np.array([d]))).n_unstable[0, 0] > 0

    assert not unstable(lo) and unstable(hi)
    for _ in range(25):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return hi


def test_moving_oscillator_is_never_unstable_below_c_cr() -> None:
    m = model(suspension={"kind": "spring"})
    plane = GainPlane(np.geomspace(1e5, 1e10, 26), np.linspace(0.0, 2e5, 11))
    for v in np.linspace(0.0, 0.99, 12):
        n = count_gain_plane(m.characteristic(v), plane).n_unstable
        assert (n == 0).all(), v
    assert (count_gain_plane(m.characteristic(1.5), plane).n_unstable > 0).any()


def test_moving_mass_is_stable_below_c_cr_and_becomes_unstable_above() -> None:
    m = model(suspension={"kind": "mass"})
    for v in np.linspace(0.0, 0.99, 12):
        assert count_gain_plane(m.characteristic(v), ONE).n_unstable[0, 0] == 0
    assert instability_speed(m, 1.0, 0.0) > 1.0


@pytest.mark.slow
def test_instability_speed_rises_with_foundation_damping() -> None:
    speeds = [instability_speed(model(suspension={"kind": "mass"}, guideway={"c_d": cd}), 1.0, 0.0)
              for cd in (2e2, 2e3, 2e4, 6e4)]
    assert np.all(np.diff(speeds) > 0), speeds
    # a stiff contact spring (k_c >= 1e9 N/m, towards the moving mass) behaves alike; for soft
    # springs (k_c <= 1e8 N/m, oscillator below the beam's cut-on frequency) the instability
    # speed is nearly independent of c_d and even falls slightly at high damping (checked
    # with the brute-force count; see the README)
    for kc in (1e9, 1e10):
        osc = [instability_speed(model(suspension={"kind": "spring"}, guideway={"c_d": cd}), kc, 0.0)
               for cd in (2e2, 2e3, 2e4, 6e4)]
        assert np.all(np.diff(osc) > 0), (kc, osc)


@pytest.mark.slow
def test_spring_sweep_file_names_its_gain_axes(tmp_path: Path) -> None:
    cfg = tmp_path / "s.toml"
    cfg.write_text('[suspension]\nkind = "spring"\n[sweep]\nv_ratio = [0.5, 1.5]\n'
                   'k_c = { start = "1 MN/m", stop = "1 GN/m", num = 7, spacing = "log" }\n'
                   'c_c = { start = 0, stop = "100 kN*s/m", num = 5 }\n')
    assert hlstab("sweep", str(cfg), "-o", str(tmp_path / "s.h5"), "-q").returncode == 0
    with h5py.File(tmp_path / "s.h5") as f:
        assert f["stability/n_unstable"].attrs["dims"] == "v_ratio,c_c,k_c"
        assert f["grid/k_c"].attrs["units"] == "N/m" and f["grid/c_c"].attrs["units"] == "N*s/m"
        assert np.allclose(f["grid/k_c"][...], np.geomspace(1e6, 1e9, 7))
        n = f["stability/n_unstable"][...]
        loc = f["stability/n_located_unstable"][...]
    assert (n[0] == 0).all() and (n[1] > 0).any()
    assert np.array_equal(n, loc)


@pytest.mark.slow
def test_moving_mass_sweep_locates_its_unstable_pair(tmp_path: Path) -> None:
    cfg = tmp_path / "m.toml"
    cfg.write_text('[suspension]\nkind = "mass"\n[sweep]\nv_ratio = { start = 0.5, stop = 4.0, num = 8 }\n')
    assert hlstab("sweep", str(cfg), "-o", str(tmp_path / "m.h5"), "-q").returncode == 0
    with h5py.File(tmp_path / "m.h5") as f:
        n = f["stability/n_unstable"][:, 0, 0]
        loc = f["stability/n_located_unstable"][:, 0, 0]
        assert np.isinf(f["grid/k_c"][0])
    assert np.array_equal(n, loc) and n[0] == 0 and n[-1] == 2


# --------------------------------------------------------------------------- any parameter as an axis


@pytest.mark.slow
def test_parameter_axis_slices_equal_single_runs(tmp_path: Path) -> None:
    text = ('[sweep]\nv_ratio = [0.5, 1.3]\nk_d = ["14e3 kN/m^2", "28e3 kN/m^2", "56e3 kN/m^2"]\n'
            'R = ["4 ohm", "6 ohm"]\n'
            'Kp = { start = "0 kV/m", stop = "60 kV/m", num = 21 }\nKd = { start = 0, stop = "100 kV*s/m", num = 21 }\n')
    (tmp_path / "p.toml").write_text(text)
    out = tmp_path / "p.h5"
    assert hlstab("sweep", str(tmp_path / "p.toml"), "-o", str(out), "-q").returncode == 0
    with h5py.File(out) as f:
        assert f["stability/n_unstable"].attrs["dims"] == "v_ratio,k_d,R,kd,kp"
        assert f["grid/k_d"].attrs["units"] == "N/m^2" and f["grid/R"].attrs["units"] == "ohm"
        n = f["stability/n_unstable"][...]
        kp_min = f["stability/kp_min"][...]
        assert f["stability/kp_min"].attrs["dims"] == "v_ratio,k_d,R"
    for k, kd_val in enumerate((1.4e7, 2.8e7, 5.6e7)):
        for r, R in enumerate((4.0, 6.0)):
            m = model(guideway={"k_d": kd_val}, magnet={"R": R})
            plane = GainPlane(np.linspace(0, 6e4, 21), np.linspace(0, 1e5, 21))
            ref = count_gain_plane(m.characteristic(1.3), plane).n_unstable
            assert np.array_equal(n[1, k, r], ref)
            assert kp_min[1, k, r] == pytest.approx(m.suspension.Kp_min)
    # the critical speed is that of each slice's beam: v_ratio means the same everywhere
    assert not np.array_equal(n[1, 0, 0], n[1, 2, 0])


@pytest.mark.slow
def test_bad_parameter_axis_values(tmp_path: Path) -> None:
    for text, field in (('[sweep]\nk_d = ["-5 kN/m^2"]\n', "k_d"), ('[sweep]\nR = ["5 kg"]\n', "R"),
                        ('[sweep]\nguideway_model = ["beam", "beam"]\n', "guideway_model"),
                        ('[sweep]\nguideway_model = ["plate"]\n', "guideway_model")):
        (tmp_path / "b.toml").write_text(text)
        res = hlstab("sweep", str(tmp_path / "b.toml"), "-o", str(tmp_path / "b.h5"))
        assert res.returncode == 2 and field in res.stderr and "Traceback" not in res.stderr
        assert len(res.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_info_works_for_each_model(tmp_path: Path) -> None:
    for gw in ("beam", "rigid", "lumped"):
        (tmp_path / "g.toml").write_text(f'[guideway]\nmodel = "{gw}"\n')
        res = hlstab("info", str(tmp_path / "g.toml"), "--json")
        assert res.returncode == 0, res.stderr
        out = json.loads(res.stdout)
        expected = {"beam": 2.30994e-9, "rigid": 0.0, "lumped": 2.30994e-9}[gw]
        assert out["G0hat_0"] == pytest.approx(expected, rel=1e-5, abs=1e-20)


# --------------------------------------------------------------------------- dask


@pytest.mark.slow
def test_dask_backend_equals_the_local_run_bit_for_bit(tmp_path: Path) -> None:
    import distributed
    cfg = config_from_dict({"sweep": {"v_ratio": {"start": 0.2, "stop": 1.8, "num": 4},
                                      "Kp": {"start": 0, "stop": 6e4, "num": 65},
                                      "Kd": {"start": 0, "stop": 1e5, "num": 65}}})
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        run_sweep(cfg, tmp_path / "dask.h5", backend="dask", scheduler=cluster.scheduler_address)
    run_sweep(cfg, tmp_path / "local.h5", jobs=2)
    with h5py.File(tmp_path / "dask.h5") as a, h5py.File(tmp_path / "local.h5") as b:
        assert a.attrs["config"] == b.attrs["config"]
        for name in ("n_unstable", "eigenvalues", "spectral_abscissa", "branch_points", "kp_min"):
            assert np.array_equal(a[f"stability/{name}"][...], b[f"stability/{name}"][...],
                                  equal_nan=True), name
        for i in range(4):
            assert np.array_equal(a[f"boundaries/{i}/kd"][...], b[f"boundaries/{i}/kd"][...],
                                  equal_nan=True)


@pytest.mark.slow
def test_dask_backend_needs_a_reachable_scheduler(tmp_path: Path) -> None:
    res = hlstab("sweep", "--backend", "dask", "-o", str(tmp_path / "x.h5"))
    assert res.returncode == 2 and "--scheduler" in res.stderr
    res = hlstab("sweep", "--backend", "spark", "-o", str(tmp_path / "x.h5"))
    assert res.returncode == 2 and "--backend" in res.stderr


def test_vehicle_eigenvalues_has_one_mode_per_rigid_seed() -> None:
    from hlstab.linear.eigenvalues import sheet_residual, vehicle_eigenvalues

    cases = ((model(suspension={"kind": "spring"}), 1e7, 2e3, 2),
             (model(), 2e4, 4e4, 3), (model(guideway={"model": "lumped"}), 2e4, 4e4, 5))
    for m, p, d, n in cases:
        char = m.characteristic(0.5)
        eig = vehicle_eigenvalues(char, p, d)
        assert eig.shape == (n,) and np.isfinite(eig).all()
        assert sheet_residual(char, eig, p, d).max() < 1e-9


def test_interface_kinds_are_classes() -> None:
    """Model.coupling is the interface kind as an object; chi is built by it."""
    from hlstab.model import GAIN_AXES, INTERFACES, ContactSpring, Magnet, RigidContact

    assert set(INTERFACES) == {"ems", "spring", "mass"} == set(GAIN_AXES)
    for kind, cls in (("ems", Magnet), ("spring", ContactSpring), ("mass", RigidContact)):
        m = model(suspension={"kind": kind})
        assert isinstance(m.coupling, cls) and m.coupling.name == kind
        assert GAIN_AXES[kind] == cls.gain_axes
    assert Magnet.nonlinear and not ContactSpring.nonlinear and not RigidContact.nonlinear
