"""`hlstab sweep` with several magnets (docs/model.md section 14): a tiny two-magnet sweep
against the per-point verdicts, its boundary rows against chi(i omega) = 0, the per-magnet
steady state, the file (attributes, validation, xarray), resume, --jobs 2 and dask identical,
the time refusal, and one magnet unchanged."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest

from hlstab.config.schema import Config, config_from_dict
from hlstab.errors import UserError
from hlstab.linear.magnets import magnet_array_verdict
from hlstab.model.bridge import build_model
from hlstab.model.magnets import ArrayCharacteristic
from hlstab.results.sweep import SweepResult
from hlstab.runs import sweep as sweep_module
from hlstab.runs.sweep import compute_sweep, run_sweep

M, G = 7650.0, 9.81
#: two modules 5 m apart at two speeds (the issue's 0.5 c_cr finding: 2 unstable at 40/30 kV)
TWO = {"vehicle": {"magnets": ["-2.5 m", "2.5 m"]},
       "sweep": {"v_ratio": [0.5, 1.3], "Kp": ["10 kV/m", "25 kV/m", "40 kV/m", "55 kV/m"],
                 "Kd": ["10 kV*s/m", "30 kV*s/m", "50 kV*s/m"]}}


@pytest.fixture(scope="module")
def two(tmp_path_factory: pytest.TempPathFactory) -> tuple[Config, Path]:
    cfg = config_from_dict(TWO)
    out = tmp_path_factory.mktemp("two") / "two.h5"
    run_sweep(cfg, out)
    return cfg, out


def _contents(path: Path) -> dict[str, Any]:
    """Every dataset (values and attributes) and attribute of a file, but its creation time."""
    out: dict[str, Any] = {k: v for k, v in h5py.File(path).attrs.items() if k != "created"}

    def visit(name: str, obj: Any) -> None:
        if isinstance(obj, h5py.Dataset):
            out[name] = (obj.dtype, obj[()])
        out.update({f"{name}@{k}": v for k, v in obj.attrs.items() if k != "DIMENSION_LIST"
                    and k != "REFERENCE_LIST"})

    with h5py.File(path) as f:
        f.visititems(visit)
    return out


def assert_same_file(a: Path, b: Path) -> None:
    ca, cb = _contents(a), _contents(b)
    assert ca.keys() == cb.keys()
    for key, value in ca.items():
        other = cb[key]
        if isinstance(value, tuple):
            assert value[0] == other[0], key
            assert np.array_equal(value[1], other[1], equal_nan=value[0].kind in "fc"), key
        else:
            assert np.array_equal(np.asarray(value), np.asarray(other),
                                  equal_nan=np.asarray(value).dtype.kind in "fc"), key


# --------------------------------------------------------------------------- the physics


def test_counts_equal_the_per_point_verdicts(two: tuple[Config, Path]) -> None:
    cfg, path = two
    res = SweepResult.from_hdf5(path)
    model = build_model(cfg, several_magnets=True)
    layout = model.layout
    for i, v in enumerate(res.v_ratio):
        for r, kd in enumerate(res.kd):
            for c, kp in enumerate(res.kp):
                verdict = magnet_array_verdict(model, layout, v, kp, kd)
                assert res.n_unstable[i, r, c] == verdict.n_unstable, (v, kp, kd)
    # the finding: 5 m apart at 0.5 c_cr, 40 kV/m, 30 kV s/m: two unstable eigenvalues
    assert res.n_unstable[0, 1, 2] == 2
    assert 0 < (res.n_unstable == 0).sum() < res.n_unstable.size  # the grid has both verdicts


def test_eigenvalues_are_located_zeros_and_agree_with_the_count(two: tuple[Config, Path]) -> None:
    cfg, path = two
    res = SweepResult.from_hdf5(path)
    assert res.eigenvalues is not None and res.n_located_unstable is not None
    model = build_model(cfg, several_magnets=True)
    ok = res.n_unstable >= 0
    np.testing.assert_array_equal(res.n_located_unstable[ok], res.n_unstable[ok])
    for i, v in enumerate(res.v_ratio):
        char = ArrayCharacteristic(model.magnet_array(), model.array_steady_state(v))
        KP, KD = np.meshgrid(res.kp, res.kd)
        ev = res.eigenvalues[i]
        fin = np.isfinite(ev)
        kp = np.broadcast_to(KP[..., None], ev.shape)[fin]
        kd = np.broadcast_to(KD[..., None], ev.shape)[fin]
        assert np.all(char.relative_residual(ev[fin], kp, kd) < 1e-8)


def test_boundary_rows_are_zeros_of_chi_on_the_axis(two: tuple[Config, Path]) -> None:
    cfg, path = two
    res = SweepResult.from_hdf5(path)
    model = build_model(cfg, several_magnets=True)
    for i, v in enumerate(res.v_ratio):
        b = res.boundaries[i]
        curve = np.asarray(b.extra["curve"].data)
        gap = np.isnan(b.kp)
        np.testing.assert_array_equal(curve == -1, gap)
        assert set(np.unique(curve[~gap])) == {0, 1}  # both curves cross the chart
        char = ArrayCharacteristic(model.magnet_array(), model.array_steady_state(v))
        rel = char.relative_residual(1j * b.omega[~gap], b.kp[~gap], b.kd[~gap])
        assert rel.max() < 1e-9, rel.max()
        assert b.kp[~gap].min() < res.kp.max() and b.kd[~gap].max() > res.kd.min()


def test_per_magnet_steady_state_and_layout_in_the_file(two: tuple[Config, Path]) -> None:
    cfg, path = two
    res = SweepResult.from_hdf5(path)
    assert res.n_magnets == 2 and res.body == "modules"
    np.testing.assert_array_equal(res.magnet_positions, [-2.5, 2.5])
    assert res.layout_text() == "magnets: 2 modules at -2.5 m, 2.5 m"
    assert "magnets: 2 modules" in res.summary()
    assert "magnets = [-2.5, 2.5]" in res.config_text  # provenance: the resolved config
    with h5py.File(path) as f:  # the file says what the boundary rows carry
        assert "curve index" in f["boundaries"].attrs["description"]
    # the Hopf criticality along the rows is array_hopf's on the file's own rows
    from hlstab.linear.array_hopf import array_boundary_criticality

    model = build_model(cfg, several_magnets=True)

    for i, v in enumerate(res.v_ratio):
        b = res.boundaries[i]
        ell, crit, _ = array_boundary_criticality(model.magnet_array(), model.speed(v),
                                                  np.column_stack([b.kp, b.kd, b.omega]))
        np.testing.assert_array_equal(b.extra["criticality"].data, crit)
        np.testing.assert_array_equal(b.extra["ell"].data, ell)
        assert {-1, 1} <= set(np.unique(crit).tolist())
    model = build_model(cfg, several_magnets=True)
    for i, v in enumerate(res.v_ratio):
        ss = model.magnet_array().steady_state(model.speed(v))
        np.testing.assert_array_equal(res.extra["magnet_kp_min"].data[i], ss.Kp_min)
        np.testing.assert_array_equal(res.extra["magnet_force"].data[i], ss.forces)
        np.testing.assert_array_equal(res.extra["magnet_current"].data[i], ss.currents)
        assert res.kp_min is not None and res.kp_min[i] == ss.Kp_min.max()
    np.testing.assert_allclose(res.extra["magnet_force"].data, M * G / 2, rtol=1e-15)
    ds = res.to_xarray()
    assert ds["magnet_kp_min"].dims == ("v_ratio", "magnet")
    np.testing.assert_array_equal(ds["magnet_position"].values, [-2.5, 2.5])
    assert set(np.unique(ds["boundary_curve"].values)) == {-1, 0, 1}


def test_a_rigid_pair_writes_its_inertia(tmp_path: Path) -> None:
    J = M * 36.0 / 3.0
    cfg = config_from_dict({"vehicle": {"magnets": ["-6 m", "6 m"], "body": "rigid", "J": J},
                            "sweep": {"v_ratio": 1.3, "Kp": ["20 kV/m", "40 kV/m"], "Kd": "20 kV*s/m"}})
    res = compute_sweep(cfg, verdicts_only=True)
    assert res.body == "rigid" and res.attrs["J"] == J
    # the finding: the rigid 12 m body with J = M (6 m)^2 / 3 is stable at 20/20 kV
    assert res.n_unstable[0, 0, 0] == 0
    assert res.layout_text().startswith("magnets: rigid body, J = 9.18e+04 kg m^2, at -6 m, 6 m")


# --------------------------------------------------------------------------- the file


def test_the_reader_validates_the_layout(two: tuple[Config, Path], tmp_path: Path) -> None:
    _, path = two
    cases = {
        "n_magnets": lambda f: f.attrs.__setitem__("n_magnets", 11),
        "magnet_positions": lambda f: f.attrs.__setitem__("magnet_positions", [0.0]),
        "body": lambda f: f.attrs.__setitem__("body", "stiff"),
        "/stability/magnet_force": lambda f: f["stability"].__delitem__("magnet_force"),
        "/boundaries/0/curve": lambda f: f["boundaries/0"].__delitem__("curve"),
    }
    for words, damage in cases.items():
        bad = tmp_path / "bad.h5"
        bad.write_bytes(path.read_bytes())
        with h5py.File(bad, "r+") as f:
            damage(f)
        with pytest.raises(UserError, match=words.replace("/", ".")):
            SweepResult.from_hdf5(bad)
    # what was read writes the same file back
    again = tmp_path / "again.h5"
    SweepResult.from_hdf5(path).to_hdf5(again)
    assert_same_file(path, again)


def test_one_magnet_files_have_no_layout(tmp_path: Path) -> None:
    cfg = config_from_dict({"sweep": {"v_ratio": 0.5, "Kp": ["20 kV/m", "40 kV/m"],
                                      "Kd": ["20 kV*s/m", "40 kV*s/m"]}})
    out = run_sweep(cfg, tmp_path / "one.h5")
    with h5py.File(out) as f:
        assert not {"n_magnets", "magnet_positions", "body", "J"} & set(f.attrs)
        assert "magnet" not in f["stability"] and "curve" not in f["boundaries/0"]
    assert SweepResult.from_hdf5(out).n_magnets == 1


# --------------------------------------------------------------------------- runs


def test_resume_after_an_interruption_is_bit_identical(two: tuple[Config, Path], tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    cfg, reference = two
    out = tmp_path / "resumed.h5"
    real = sweep_module.evaluate_slice
    calls = []

    def interrupted(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(sweep_module, "evaluate_slice", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(cfg, out, jobs=1)
    assert not out.exists() and len(list((tmp_path / "resumed.h5.parts").glob("part-*"))) == 1
    monkeypatch.setattr(sweep_module, "evaluate_slice", real)
    run_sweep(cfg, out, resume=True)
    assert_same_file(reference, out)


def test_two_jobs_give_the_same_file(two: tuple[Config, Path], tmp_path: Path) -> None:
    cfg, reference = two
    out = run_sweep(cfg, tmp_path / "jobs.h5", jobs=2, backend="loky")
    assert_same_file(reference, out)


@pytest.mark.slow
def test_the_dask_backend_gives_the_same_file(two: tuple[Config, Path], tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    cfg, reference = two
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        out = run_sweep(cfg, tmp_path / "dask.h5", backend="dask", scheduler=cluster.scheduler_address)
    assert_same_file(reference, out)


def test_a_sweep_too_long_for_several_magnets_is_refused_before_it_starts() -> None:
    # 500 speeds x 201 x 201 gains, verdicts only: about 20 million points of 1.5 ms
    cfg = config_from_dict({"vehicle": {"magnets": ["-6 m", "6 m"]},
                            "sweep": {"v_ratio": {"start": 0.1, "stop": 2.0, "num": 500}}})
    with pytest.raises(UserError, match=r"\[sweep\] Kp, Kd, v_ratio: 500 gain planes of 40,401 points "
                       r"with 2 magnets would take"):
        compute_sweep(cfg, verdicts_only=True)
    # a plane small enough to finish is started
    small = config_from_dict({**TWO, "sweep": {**TWO["sweep"], "v_ratio": 0.5}})
    assert compute_sweep(small, verdicts_only=True).n_unstable.shape == (1, 3, 4)


# --------------------------------------------------------------------------- charts


def test_the_chart_draws_the_curves_of_each_speed_in_their_styles(two: tuple[Config, Path],
                                                                 tmp_path: Path) -> None:
    from clihelp import cli_invoke

    from hlstab.plot.draw import CURVE_STYLES

    _, path = two
    res = SweepResult.from_hdf5(path)
    fig = res.plot()
    for i, v in enumerate(res.v_ratio):
        ax = next(a for a in fig.axes if a.get_label() == f"v_ratio={v:.12g}")
        b = res.boundaries[i]
        curve = np.asarray(b.extra["curve"].data)
        for j in (0, 1):
            lines = [ln for ln in ax.get_lines() if ln.get_gid() == f"boundary-{j}"]
            assert len(lines) == 1, (v, j)
            assert lines[0].get_color() == CURVE_STYLES[j]["color"]
            # the drawn points are the file's rows of curve j inside the chart (kV units)
            x = np.asarray(lines[0].get_xdata(), dtype=float)
            inside = (curve == j) & (b.kp >= res.kp[0]) & (b.kp <= res.kp[-1]) & \
                (b.kd >= res.kd[0]) & (b.kd <= res.kd[-1])
            assert np.isin(np.round(b.kp[inside] / 1e3, 9), np.round(x, 9)).all()
    legend = fig.legends[0]
    assert legend.get_title().get_text() == "magnets: 2 modules at -2.5 m, 2.5 m"
    assert {"boundary 1 of 2", "boundary 2 of 2"} <= {t.get_text() for t in legend.get_texts()}
    overlay = res.plot(layout="overlay")
    gids = {ln.get_gid() for ax in overlay.axes for ln in ax.get_lines()}
    assert {"boundary-0", "boundary-1"} <= gids
    code, out, err = cli_invoke("plot", path, "-o", tmp_path / "two.png")
    assert code == 0 and (tmp_path / "two.png").stat().st_size > 0, err


def test_the_speed_chart_of_several_magnets_draws_every_located_zero() -> None:
    cfg = config_from_dict({"vehicle": {"magnets": ["-2.5 m", "2.5 m"]},
                            "sweep": {"v_ratio": [0.5, 1.0, 1.3], "Kp": "40 kV/m", "Kd": "30 kV*s/m"}})
    res = compute_sweep(cfg)
    assert res.is_speed_sweep
    fig = res.plot()
    ax_re = fig.axes[0]
    ev = res.eigenvalues[:, 0, 0, :]
    upper = np.isfinite(ev) & (ev.imag >= 0)
    drawn = np.concatenate([np.asarray(ln.get_ydata(), dtype=float) for ln in ax_re.get_lines()
                            if ln.get_marker() == "o"])
    np.testing.assert_array_equal(np.sort(drawn), np.sort(ev.real[upper]))
    # the unstable ones (vermilion) are the counted ones: 2 at 0.5 c_cr (5 m apart), as above
    assert (ev[0].real > 0).sum() == res.n_unstable[0, 0, 0] == 2
    assert fig.legends[0].get_title().get_text() == "magnets: 2 modules at -2.5 m, 2.5 m"


def test_four_magnets_on_a_rigid_body_count_as_the_per_point_verdicts() -> None:
    """Rank S = 2 < N: the count runs on chi_N / s^4 (docs/model.md section 14 note); its
    forces differ per magnet, so the boundary is the general degree-4 polynomial's roots."""
    cfg = config_from_dict({"vehicle": {"magnets": ["-12 m", "-4 m", "4 m", "12 m"], "body": "rigid",
                                        "J": "367200 kg*m^2"},
                            "sweep": {"v_ratio": 1.3, "Kp": ["10 kV/m", "40 kV/m"],
                                      "Kd": ["10 kV*s/m", "40 kV*s/m"]}})
    res = compute_sweep(cfg, verdicts_only=True)
    model = build_model(cfg, several_magnets=True)
    for r, kd in enumerate(res.kd):
        for c, kp in enumerate(res.kp):
            assert res.n_unstable[0, r, c] == magnet_array_verdict(model, model.layout, 1.3, kp, kd).n_unstable
    assert np.ptp(res.magnet_kp_mins(0)) > 0  # the magnets carry different forces
    b = res.boundaries[0]
    gap = np.isnan(b.kp)
    char = ArrayCharacteristic(model.magnet_array(), model.array_steady_state(1.3))
    assert char.relative_residual(1j * b.omega[~gap], b.kp[~gap], b.kd[~gap]).max() < 1e-9


def test_boundary_samples_are_a_quarter_cell_apart_in_the_chart(two: tuple[Config, Path]) -> None:
    _, path = two
    res = SweepResult.from_hdf5(path)
    hp, hd = np.diff(res.kp).min(), np.diff(res.kd).min()
    for b in res.boundaries.values():
        inside = ((b.kp >= res.kp[0]) & (b.kp <= res.kp[-1]) & (b.kd >= res.kd[0])
                  & (b.kd <= res.kd[-1]))
        both = inside[1:] & inside[:-1]
        step = np.maximum(np.abs(np.diff(b.kp)) / hp, np.abs(np.diff(b.kd)) / hd)[both]
        assert step.size > 20 and step.max() <= 0.25 + 1e-12


def test_a_count_the_located_zeros_contradict_is_redone_by_the_verdict() -> None:
    from hlstab.linear.array_plane import plane_eigenvalues
    from hlstab.linear.numerics import Numerics

    cfg = config_from_dict({"vehicle": {"magnets": ["-2.5 m", "2.5 m"]}})
    model = build_model(cfg, several_magnets=True)
    char = ArrayCharacteristic(model.magnet_array(), model.array_steady_state(0.5))
    kp, kd = np.array([40e3]), np.array([30e3, 60e3])
    wrong = np.zeros((2, 1), dtype=np.int8)  # the first point has two unstable zeros
    eig, counts = plane_eigenvalues(char, kp, kd, Numerics(), wrong)
    assert counts.tolist() == [[2], [0]]
    assert (eig[0, 0].real > 0).sum() == 2 and not (eig[1, 0].real > 0).any()


def test_the_sub_critical_parts_of_the_curves_are_drawn_under_a_halo(two: tuple[Config, Path]) -> None:
    _, path = two
    res = SweepResult.from_hdf5(path)
    fig = res.plot()
    for i, v in enumerate(res.v_ratio):
        ax = next(a for a in fig.axes if a.get_label() == f"v_ratio={v:.12g}")
        b = res.boundaries[i]
        crit = np.asarray(b.extra["criticality"].data)
        halo = [ln for ln in ax.get_lines() if ln.get_gid() == "subcritical"]
        inside = (b.kp >= res.kp[0]) & (b.kp <= res.kp[-1]) & (b.kd >= res.kd[0]) & (b.kd <= res.kd[-1])
        assert bool(halo) == bool((crit[inside] == 1).any())
        if halo:  # the halo runs over the sub-critical rows (kV units)
            x = np.asarray(halo[0].get_xdata(), dtype=float)
            assert np.isin(np.round(b.kp[inside & (crit == 1)] / 1e3, 9), np.round(x, 9)).all()
    labels = {t.get_text() for t in fig.legends[0].get_texts()}
    assert {"boundary 1 of 2", "boundary 2 of 2"} <= labels
