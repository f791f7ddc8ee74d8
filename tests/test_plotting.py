"""Charts (hlstab.plot): every chart type renders headless from real result files;
the rendered gain-plane map shows exactly the verdicts the file reports; plotting
reads the file only (it never recomputes physics)."""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from matplotlib.image import AxesImage
from pixelhelp import (
    assert_charts_without_physics,
    distance_to_polyline,
    render,
    to_pixels,
)

from hlstab.config.schema import config_from_dict
from hlstab.errors import UserError
from hlstab.plot import gain_plane
from hlstab.plot.derived import find_jumps
from hlstab.plot.draw import clip_polyline
from hlstab.plot.options import select_speeds
from hlstab.plot.style import GREY, style
from hlstab.results.charts import build_figure, plot_file
from hlstab.results.io import DatasetMeta, write_dataset, write_provenance
from hlstab.results.sweep import SweepResult

GREY_RGB = np.array(matplotlib.colors.to_rgb(GREY))


# --------------------------------------------------------------------------- result files


def real_sweep(path: Path, v_ratio: list[float] | dict, kp: object, kd: object,
               verdicts_only: bool = False) -> Path:
    """A real sweep file computed by the engine (hlstab.sweep.run_sweep)."""
    from hlstab.runs.sweep import run_sweep

    cfg = config_from_dict({"sweep": {"v_ratio": v_ratio, "Kp": kp, "Kd": kd}})
    return run_sweep(cfg, path, jobs=1, verdicts_only=verdicts_only, quiet=True)


@pytest.fixture(scope="module")
def plane(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """2 speeds x 21 x 21 gains over the published window (about a second)."""
    path = tmp_path_factory.mktemp("plane") / "plane.h5"
    return real_sweep(
        path, [0.5, 1.5],
        {"start": "0 kV/m", "stop": "60 kV/m", "num": 21},
        {"start": "0 kV*s/m", "stop": "100 kV*s/m", "num": 21},
    )


@pytest.fixture(scope="module")
def speed_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A speed sweep at the published gains through the jump (0.6-0.72 c_cr) and the
    Hopf crossing (1.26-1.36 c_cr)."""
    path = tmp_path_factory.mktemp("speed") / "speed.h5"
    v = [0.6, 0.62, 0.64, 0.66, 0.68, 0.7, 0.72, 1.26, 1.28, 1.3, 1.32, 1.34, 1.36]
    return real_sweep(path, v, "20 kV/m", "40 kV*s/m")


def write_simulation(path: Path, collision: bool = False, duration: float = 2.0) -> Path:
    """A simulation file in the issue-5 layout (kind = "simulation", /time, /gap, ...).

    The values are a made-up oscillation with the current clipped at zero:
    plotting must draw what the file holds, whatever produced it.
    """
    t = np.arange(0.0, duration, 1e-3)
    amp = 3e-3 * (1.0 - np.exp(-t / 0.4))
    gap = 0.015 + amp * np.sin(75.0 * t)
    current = np.maximum(18.4 * (1.0 + 1.5 * (amp / 3e-3) * np.sin(75.0 * t + 0.6)), 0.0)
    if collision:
        n = 1500
        gap = gap[:n].copy()
        gap[-100:] = np.linspace(gap[-100], 0.0, 100)
        t, current = t[:n], current[:n]
    force = 0.05 * current**2 / np.maximum(gap, 1e-4) ** 2
    voltage = 92.0 + 3e4 * (gap - 0.015)
    w0 = -1.3e-3 - 2e-5 * np.sin(75.0 * t)
    u = w0 - gap
    with h5py.File(path, "w") as f:
        write_provenance(f, config_from_dict({}), "simulation")
        f.attrs["outcome"] = "collision" if collision else "limit_cycle"
        f.attrs["amplitude"] = 3e-3
        f.attrs["period"] = 2 * np.pi / 75.0
        if collision:
            f.attrs["collision_time"] = float(t[-1])
        for name, data, unit in (("time", t, "s"), ("gap", gap, "m"), ("u", u, "m"),
                                 ("w0", w0, "m"), ("current", current, "A"),
                                 ("voltage", voltage, "V"), ("force", force, "N")):
            write_dataset(f, name, data, DatasetMeta(unit, ["time"]))
    return path


# --------------------------------------------------------------------------- rendering helpers


def axes_by_label(fig: matplotlib.figure.Figure, v: float) -> matplotlib.axes.Axes:
    hits = [ax for ax in fig.axes if ax.get_label() == f"v_ratio={v:.12g}"]
    assert len(hits) == 1, [ax.get_label() for ax in fig.axes]
    return hits[0]


def deep_cells(n: np.ndarray, unstable: bool) -> list[tuple[int, int]]:
    """(kd, kp) indices whose 3x3 neighbourhood all has the same verdict."""
    want = (n > 0) if unstable else (n == 0)
    out = []
    for j in range(1, n.shape[0] - 1):
        for k in range(1, n.shape[1] - 1):
            if want[j - 1 : j + 2, k - 1 : k + 2].all():
                out.append((j, k))
    return out


# --------------------------------------------------------------------------- the pixel test


def test_rendered_map_is_grey_exactly_where_the_file_reports_unstable(plane: Path) -> None:
    with style():
        fig = build_figure(plane)
    pixels = render(fig)
    height = pixels.shape[0]
    with h5py.File(plane, "r") as f:
        v = f["stability/v_ratio"][()]
        kp = f["stability/kp"][()]
        kd = f["stability/kd"][()]
        n_all = f["stability/n_unstable"][()]
        lines = {i: np.column_stack([f[f"boundaries/{i}/kp"][()], f[f"boundaries/{i}/kd"][()]])
                 for i in range(len(v))}
        kp_min = {i: float(f[f"boundaries/{i}"].attrs["kp_min"]) for i in range(len(v))}
    checked = {True: 0, False: 0}
    for i, speed in enumerate(v):
        ax = axes_by_label(fig, speed)
        n = n_all[i]
        for unstable in (True, False):
            cells = deep_cells(n, unstable)
            if not cells:
                continue
            jj, kk = np.array(cells).T
            px = to_pixels(ax, kp[kk] / 1e3, kd[jj] / 1e3, height)
            # keep clear of the boundary curve and the Kp_min line drawn on top
            curve = to_pixels(ax, lines[i][:, 0] / 1e3, lines[i][:, 1] / 1e3, height)
            xmin = to_pixels(ax, np.array([kp_min[i] / 1e3]), np.array([0.0]), height)[0, 0]
            clear = (distance_to_polyline(px, curve) > 5) & (np.abs(px[:, 0] - xmin) > 5)
            for (col, row) in px[clear]:
                rgb = pixels[int(round(row)), int(round(col))]
                if unstable:
                    assert np.allclose(rgb, GREY_RGB, atol=0.02), (speed, col, row, rgb)
                else:
                    assert np.all(rgb > 0.97), (speed, col, row, rgb)
                checked[unstable] += 1
    # the check must have bitten: many cells of each verdict
    assert checked[True] >= 20 and checked[False] >= 20, checked


def test_chart_shows_the_file_not_a_recomputation(plane: Path, tmp_path: Path) -> None:
    """Overwrite the verdicts of a real file with an unphysical pattern: the chart follows,
    cell by cell (a shift or transposition of the map would fail)."""
    fake = tmp_path / "fake.h5"
    shutil.copy(plane, fake)
    with h5py.File(fake, "r+") as f:
        n = f["stability/n_unstable"]
        jj, kk = np.meshgrid(np.arange(n.shape[1]), np.arange(n.shape[2]), indexing="ij")
        unstable = (jj + 3 * kk) % 5 < 2  # oblique stripes, not symmetric under transposition
        n[...] = np.where(unstable, 3, 0).astype(np.int8)[None]
        for i in range(n.shape[0]):
            del f[f"boundaries/{i}"]  # nothing drawn on top
        v = f["stability/v_ratio"][()]
        kp = f["stability/kp"][()]
        kd = f["stability/kd"][()]
        kp_min = float(f.attrs["Kp_min"])
    with style():
        fig = build_figure(fake)
    pixels = render(fig)
    ax = axes_by_label(fig, v[0])
    for j in range(1, len(kd) - 1):
        for k in range(1, len(kp) - 1):
            if abs(kp[k] - kp_min) < 2e3:
                continue
            col, row = to_pixels(ax, np.array([kp[k] / 1e3]), np.array([kd[j] / 1e3]),
                                 pixels.shape[0])[0]
            rgb = pixels[int(round(row)), int(round(col))]
            if unstable[j, k]:
                assert np.allclose(rgb, GREY_RGB, atol=0.02), (j, k, rgb)
            else:
                assert np.all(rgb > 0.97), (j, k, rgb)


@pytest.mark.slow
def test_plotting_imports_no_physics(plane: Path, tmp_path: Path) -> None:
    """In a fresh interpreter, charting a file loads none of the physics modules."""
    out = tmp_path / "chart.png"
    assert_charts_without_physics(f"""
        from hlstab.results.charts import plot_file
        plot_file({str(plane)!r}, {str(out)!r})
        plot_file({str(plane)!r}, {str(out)!r}, field="abscissa")
    """, out)


# --------------------------------------------------------------------------- gain plane


def test_gain_plane_panels_titles_units_and_kp_min(plane: Path) -> None:
    data = SweepResult.from_hdf5(plane)
    with style():
        fig = gain_plane.gain_plane_figure(data)
    for v in data.v_ratio:
        ax = axes_by_label(fig, v)
        title = ax.get_title()
        assert "c_\\mathrm{cr}" in title
        assert float(title.rsplit("=", 1)[1]) == pytest.approx(v, abs=1e-9)
        assert ax.get_xlim() == pytest.approx((data.kp[0] / 1e3, data.kp[-1] / 1e3))
        assert ax.get_ylim() == pytest.approx((data.kd[0] / 1e3, data.kd[-1] / 1e3))
        # Kp_min: a dashed vertical line at the file's value, in kV/m
        kp_min = data.boundaries[list(data.v_ratio).index(v)].kp_min / 1e3
        dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() not in ("-", "None")
                  and ln.get_gid() != "boundary"]  # not the sub-critical boundary parts
        assert any(np.allclose(ln.get_xdata(), kp_min) for ln in dashed)
    labelled = [ax for ax in fig.axes if ax.get_visible() and ax.get_label().startswith("v_ratio")]
    assert any("(kV/m)" in ax.get_xlabel() for ax in labelled)
    assert any("(kV s/m)" in ax.get_ylabel() for ax in labelled)
    for ax in labelled:  # every label that is shown carries its unit
        for text in (ax.get_xlabel(), ax.get_ylabel()):
            assert text == "" or "(kV" in text


def test_boundary_drawn_is_the_file_curve_clipped(plane: Path) -> None:
    data = SweepResult.from_hdf5(plane)
    with style():
        fig = gain_plane.gain_plane_figure(data)
    for i, v in enumerate(data.v_ratio):
        ax = axes_by_label(fig, v)
        # drawn by Hopf criticality: several lines with gid "boundary" (else one solid line)
        solid = [ln for ln in ax.get_lines() if ln.get_gid() == "boundary"] or [
            ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
        assert len(solid) == 1 or all(ln.get_gid() == "boundary" for ln in solid)
        x, y = (np.concatenate([np.asarray(ln.get_data()[k], float) for ln in solid])
                for k in (0, 1))
        b = data.boundaries[i]
        inside = ((b.kp / 1e3 > 1) & (b.kp / 1e3 < 59) & (b.kd / 1e3 > 1) & (b.kd / 1e3 < 99))
        assert inside.sum() > 10
        # every sample of the file inside the window is a vertex of the drawn line
        drawn = {(round(a, 9), round(c, 9)) for a, c in zip(x, y, strict=True)}
        for a, c in zip(b.kp[inside] / 1e3, b.kd[inside] / 1e3, strict=True):
            assert (round(a, 9), round(c, 9)) in drawn
        finite = np.isfinite(x)
        assert np.all((x[finite] > -3.1) & (x[finite] < 63.1))


def test_marginal_cells_are_marked(plane: Path, tmp_path: Path) -> None:
    fake = tmp_path / "marginal.h5"
    shutil.copy(plane, fake)
    with h5py.File(fake, "r+") as f:
        n = f["stability/n_unstable"][()]
        n[0, 5, 7] = -1
        n[0, 12, 3] = -1
        f["stability/n_unstable"][...] = n
        kp = f["stability/kp"][()]
        kd = f["stability/kd"][()]
        v = f["stability/v_ratio"][()]
    data = SweepResult.from_hdf5(fake)
    with style():
        fig = gain_plane.gain_plane_figure(data)
    ax = axes_by_label(fig, v[0])
    marks = [ln for ln in ax.get_lines() if ln.get_marker() == "x"]
    assert len(marks) == 1
    got = np.array(sorted(zip(marks[0].get_xdata(), marks[0].get_ydata(), strict=True)))
    want = np.array(sorted([(kp[7] / 1e3, kd[5] / 1e3), (kp[3] / 1e3, kd[12] / 1e3)]))
    np.testing.assert_allclose(got, want)
    assert not [ln for ln in axes_by_label(fig, v[1]).get_lines() if ln.get_marker() == "x"]
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("marginal" in t for t in legend)


def test_abscissa_field_diverging_centred_on_zero(plane: Path) -> None:
    data = SweepResult.from_hdf5(plane)
    with style():
        fig = gain_plane.gain_plane_figure(data, field="abscissa")
    render(fig)
    seen = {"pos": 0, "neg": 0}
    for i, v in enumerate(data.v_ratio):
        ax = axes_by_label(fig, v)
        images = [im for im in ax.get_images() if isinstance(im, AxesImage)]
        assert len(images) == 1
        im = images[0]
        assert im.norm.vcenter == 0.0
        sigma = data.spectral_abscissa[i]
        np.testing.assert_array_equal(np.ma.filled(im.get_array(), np.nan), sigma)
        # red where the abscissa is positive, blue where negative
        rgba = im.to_rgba(np.ma.masked_invalid(sigma))
        pos, neg = sigma > 0.5 * im.norm.vmax, sigma < 0.5 * im.norm.vmin
        seen["pos"] += pos.sum()
        seen["neg"] += neg.sum()
        assert np.all(rgba[pos][:, 0] > rgba[pos][:, 2])
        assert np.all(rgba[neg][:, 2] > rgba[neg][:, 0])
        assert ax.collections, "the zero contour"
        levels = [getattr(c, "levels", None) for c in ax.collections]
        assert any(lv is not None and list(lv) == [0.0] for lv in levels)
    assert seen["pos"] > 10 and seen["neg"] > 10, seen


def test_overlay_grey_share_and_speed_colours(plane: Path) -> None:
    data = SweepResult.from_hdf5(plane)
    with style():
        fig = gain_plane.gain_plane_overlay_figure(data)
    render(fig)
    panels = [ax for ax in fig.axes if ax.get_label().startswith("v_ratio=")]
    assert len(panels) == 2  # 0.5 (<= 1.1 c_cr) and 1.5 (above): the published split
    for ax, i in zip(panels, (0, 1), strict=True):
        img = ax.get_images()[0].get_array()
        n = data.n_unstable[i]
        white = np.all(np.asarray(img)[..., :3] > 0.99, axis=-1)
        np.testing.assert_array_equal(white, n <= 0)
        assert "kV/m" in ax.get_xlabel()
    assert "kV s/m" in panels[0].get_ylabel()
    colorbars = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert len(colorbars) == 2
    assert all("c_\\mathrm{cr}" in cb.get_ylabel() for cb in colorbars)


def test_speed_selection() -> None:
    grid = np.round(np.linspace(0.1, 2.0, 20), 12)
    assert select_speeds(None, grid) == list(range(20))
    assert select_speeds(["1.3"], grid) == [12]
    assert select_speeds(["0.51,1.29", "2"], grid) == [4, 12, 19]
    assert select_speeds(["1.2:2"], grid) == list(range(11, 20))
    assert select_speeds([0.1, 0.1], grid) == [0]
    for bad in (["1.35"], ["5"], ["x"], ["2:1"], ["2.5:3"], [","]):
        with pytest.raises(UserError, match="speeds"):
            select_speeds(bad, grid)


@pytest.mark.slow
def test_plot_file_speeds_and_formats(plane: Path, tmp_path: Path) -> None:
    for suffix, magic in ((".png", b"\x89PNG"), (".pdf", b"%PDF"), (".svg", b"<?xml")):
        out = plot_file(plane, tmp_path / f"one{suffix}", speeds=["1.5"])
        assert out.read_bytes()[:4] == magic[:4]
    with pytest.raises(UserError, match="not a speed of the file"):
        plot_file(plane, tmp_path / "x.png", speeds=["1.0"])
    with pytest.raises(UserError, match="abscissa needs layout panels"):
        plot_file(plane, tmp_path / "x.png", layout="overlay", field="abscissa")
    assert not (tmp_path / "x.png").exists()


def test_verdicts_only_file(tmp_path: Path) -> None:
    path = real_sweep(tmp_path / "v.h5", [0.5], {"start": "0 kV/m", "stop": "60 kV/m", "num": 6},
                      {"start": "0 kV*s/m", "stop": "100 kV*s/m", "num": 6}, verdicts_only=True)
    assert plot_file(path).exists()  # the verdict chart needs no eigenvalues
    with pytest.raises(UserError, match="verdicts-only"):
        plot_file(path, tmp_path / "a.png", field="abscissa")


# --------------------------------------------------------------------------- clipping, jumps


def test_clip_polyline_matches_dense_sampling() -> None:
    rng = np.random.default_rng(1)
    x = rng.uniform(-3, 4, 60)
    y = rng.uniform(-5, 6, 60)
    x[[10, 30]] = np.nan
    x[20] = 1e12  # far outside, as D-decomposition curves can be
    cx, cy = clip_polyline(x, y, (0.0, 1.0), (0.0, 1.0))
    finite = np.isfinite(cx)
    assert np.all((cx[finite] >= -1e-12) & (cx[finite] <= 1 + 1e-12))
    assert np.all((cy[finite] >= -1e-12) & (cy[finite] <= 1 + 1e-12))
    # dense samples of every input segment that lie inside the box lie on the output
    t = np.linspace(0, 1, 401)[:, None]
    px = (x[:-1] + t * (x[1:] - x[:-1])).ravel()
    py = (y[:-1] + t * (y[1:] - y[:-1])).ravel()
    inside = (px > 0) & (px < 1) & (py > 0) & (py < 1)
    assert inside.sum() > 50
    d = distance_to_polyline(np.column_stack([px[inside], py[inside]]), np.column_stack([cx, cy]))
    assert np.max(d) < 1e-9
    # and the output has no stray vertices: each lies on an input segment
    d_back = distance_to_polyline(np.column_stack([cx[finite], cy[finite]]),
                                  np.column_stack([x, y]))
    assert np.max(d_back) < 1e-6
    # a chord right through the box
    cx, cy = clip_polyline(np.array([-1.0, 2.0]), np.array([0.5, 0.5]), (0, 1), (0, 1))
    assert np.allclose(cx, [0, 1]) and np.allclose(cy, [0.5, 0.5])


def test_find_jumps() -> None:
    x = np.linspace(0, 1, 30)
    z = (1 + x) * np.exp(1j * x)
    assert not find_jumps(z, x).any()
    z2 = z.copy()
    z2[17:] += 0.8j
    assert np.flatnonzero(find_jumps(z2, x)).tolist() == [16]
    # a non-uniform speed grid is not a jump
    xs = np.concatenate([np.linspace(0, 0.3, 10), np.linspace(0.9, 1.0, 10)])
    assert not find_jumps((1 + xs) * np.exp(1j * xs), xs).any()


# --------------------------------------------------------------------------- eigenvalues


def file_crossings(path: Path) -> list[float]:
    """Speeds where the file's eigenvalues cross Re s = 0 (upper member, interpolated)."""
    with h5py.File(path, "r") as f:
        v = f["stability/v_ratio"][()]
        ev = f["stability/eigenvalues"][:, 0, 0, :3]
    re = ev[:, 2].real
    out = []
    for i in range(len(v) - 1):
        if np.sign(re[i]) != np.sign(re[i + 1]):
            out.append(v[i] + re[i] / (re[i] - re[i + 1]) * (v[i + 1] - v[i]))
    return out


def test_eigenvalue_chart(speed_sweep: Path) -> None:
    data = SweepResult.from_hdf5(speed_sweep, eigenvalues=True)
    assert data.is_speed_sweep
    with style():
        fig = build_figure(speed_sweep)
    render(fig)
    ax_re, ax_im, ax_zoom = fig.axes[:3]
    assert "(1/s)" in ax_re.get_ylabel() and "(rad/s)" in ax_im.get_ylabel()
    assert "/s)" in ax_zoom.get_ylabel() and "c_\\mathrm{cr}" in ax_zoom.get_xlabel()
    # c_cr marked on every panel
    for ax in (ax_re, ax_im, ax_zoom):
        assert any(np.allclose(ln.get_xdata(), 1.0) for ln in ax.get_lines())
    # Hopf crossing annotated where the file's eigenvalues cross the axis
    crossings = file_crossings(speed_sweep)
    assert len(crossings) == 1
    notes = [t.get_text() for t in ax_re.texts if "Hopf" in t.get_text()]
    assert len(notes) == 1 and "loss of stability" in notes[0]
    assert f"{crossings[0]:.3g}" in notes[0]
    # drawn curves are the file's values; lines are broken exactly at the jumps
    ev = data.eigenvalues[:, 0, 0, 2]
    jumps = find_jumps(ev, data.v_ratio)
    assert jumps.sum() >= 1  # the cut crossing near 0.65 c_cr is in this speed range
    im_line = next(ln for ln in ax_im.get_lines() if len(ln.get_xdata()) > 5)
    x, y = (np.asarray(a, float) for a in im_line.get_data())
    assert np.isnan(y).sum() == jumps.sum()
    np.testing.assert_allclose(y[np.isfinite(y)], ev.imag)
    gaps = np.flatnonzero(np.isnan(y))
    for g in gaps:
        i = int(np.flatnonzero(data.v_ratio == x[g - 1])[0])
        assert jumps[i]


def test_eigenvalue_chart_needs_eigenvalues(tmp_path: Path) -> None:
    path = real_sweep(tmp_path / "v.h5", [0.5, 0.6], "20 kV/m", "40 kV*s/m", verdicts_only=True)
    with pytest.raises(UserError, match="no eigenvalues"):
        plot_file(path)


# --------------------------------------------------------------------------- simulation


def real_simulation(path: Path, kp: str, kd: str, duration: str = "1.5 s") -> Path:
    """A real nonlinear run (hlstab.simulate.run_simulation) at 1.3 c_cr."""
    from hlstab.runs.simulation import run_simulation

    cfg = config_from_dict({"control": {"Kp": kp, "Kd": kd},
                            "simulation": {"v_ratio": 1.3, "duration": duration}})
    result = run_simulation(cfg)
    return result.save(path, cfg)


def check_simulation_chart(path: Path) -> tuple[matplotlib.figure.Figure, list, str]:
    with style():
        fig = build_figure(path)
    render(fig)
    with h5py.File(path, "r") as f:
        t = f["time"][()]
        gap = f["gap"][()]
    axes = [ax for ax in fig.axes if ax.get_ylabel()]
    labels = " ".join(ax.get_ylabel() for ax in axes)
    for word in ("gap", "force", "current", "voltage", "w_0", "vehicle", "gap rate"):
        assert word in labels, word
    for ax in axes:  # every axis carries its unit
        assert ax.get_ylabel().rstrip().endswith(")"), ax.get_ylabel()
        if ax.get_xlabel():
            assert ax.get_xlabel().rstrip().endswith(")"), ax.get_xlabel()
    gap_ax = next(ax for ax in axes if ax.get_ylabel().startswith("air gap"))
    drawn = next(ln for ln in gap_ax.get_lines() if len(ln.get_xdata()) == len(t))
    np.testing.assert_allclose(drawn.get_ydata(), gap * 1e3)
    texts = " ".join(t.get_text() for ax in fig.axes for t in ax.texts)
    return fig, gap_ax, texts


@pytest.mark.slow
@pytest.mark.parametrize("gains", [("60 kV/m", "10 kV*s/m"), ("20 kV/m", "20 kV*s/m")])
def test_simulation_chart_from_real_runs(tmp_path: Path, gains: tuple[str, str]) -> None:
    path = real_simulation(tmp_path / "sim.h5", *gains)
    fig, gap_ax, texts = check_simulation_chart(path)
    with h5py.File(path, "r") as f:
        outcome = str(f.attrs["outcome"])
        t_end = float(f["time"][-1])
        off = f["current_off"][()]
        t_coll = float(f.attrs["collision_time"])
    assert f"outcome: {outcome.replace('_', ' ')}" in texts
    # one shaded span per current-zero interval of the file, at the file's times
    spans = [p.get_x() for p in gap_ax.patches]
    np.testing.assert_allclose(sorted(spans), sorted(off[:, 0]))
    if outcome == "collision":
        assert f"collision at t = {t_coll:.4g} s" in texts
        assert any(np.allclose(ln.get_xdata(), t_coll) for ln in gap_ax.get_lines())
        assert t_end == pytest.approx(t_coll, abs=2e-3)
    else:
        assert "collision" not in texts


@pytest.mark.slow
@pytest.mark.parametrize("collision", [False, True])
def test_simulation_chart_without_current_intervals(tmp_path: Path, collision: bool) -> None:
    """Files without /current_off and /gap_rate: intervals from the current samples."""
    path = write_simulation(tmp_path / "sim.h5", collision=collision)
    fig, gap_ax, texts = check_simulation_chart(path)
    with h5py.File(path, "r") as f:
        t = f["time"][()]
        current = f["current"][()]
    zero = current <= 0.0
    starts = np.flatnonzero(np.diff(np.concatenate([[0], zero.astype(int)])) == 1)
    assert len(starts) > 3
    np.testing.assert_allclose(sorted(p.get_x() for p in gap_ax.patches), t[starts])
    if collision:
        assert "collision at t" in texts
        assert any(np.allclose(ln.get_xdata(), t[-1]) for ln in gap_ax.get_lines())
    else:
        assert "limit cycle" in texts


@pytest.mark.slow
def test_long_simulation_drawn_as_cycle_ranges(tmp_path: Path) -> None:
    """Too many cycles to draw one by one: each panel shows every cycle's range."""
    path = write_simulation(tmp_path / "long.h5", duration=8.0)  # about 95 cycles
    with style():
        fig = build_figure(path)
    render(fig)
    with h5py.File(path, "r") as f:
        t = f["time"][()]
        gap = f["gap"][()] * 1e3
    rate = np.gradient(gap, t)
    minima = np.flatnonzero((rate[:-1] < 0) & (rate[1:] >= 0)) + 1
    assert len(minima) > 60
    gap_ax = next(ax for ax in fig.axes if ax.get_ylabel().startswith("air gap"))
    band = gap_ax.collections[0].get_paths()[0].vertices
    # the band spans exactly the data's range, cycle by cycle
    assert band[:, 1].max() == pytest.approx(gap.max())
    assert band[:, 1].min() == pytest.approx(gap.min())
    k = len(minima) // 2
    a, b = minima[k], minima[k + 1]
    mid = 0.5 * (t[a] + t[b - 1])
    at_mid = band[np.isclose(band[:, 0], mid), 1]
    np.testing.assert_allclose(sorted(at_mid), [gap[a:b].min(), gap[a:b].max()])
    legends = [*fig.legends, *(leg for sub in fig.subfigs for leg in sub.legends)]
    legend = " ".join(t.get_text() for leg in legends for t in leg.get_texts())
    assert f"range of each of the {len(minima)} cycles" in legend


def test_lost_vehicle_reported(tmp_path: Path) -> None:
    path = write_simulation(tmp_path / "lost.h5")
    with h5py.File(path, "r+") as f:
        f.attrs["outcome"] = "grows"
        f.attrs["stop_reason"] = "lost"
        f.attrs["stop_time"] = 1.25
    with style():
        fig = build_figure(path)
    texts = " ".join(t.get_text() for ax in fig.axes for t in ax.texts)
    assert "outcome: grows" in texts and "vehicle lost (gap above the limit) at t = 1.25 s" in texts


def test_simulation_rejects_sweep_options(tmp_path: Path) -> None:
    path = write_simulation(tmp_path / "sim.h5")
    with pytest.raises(UserError, match="layout applies to gain-plane sweeps"):
        plot_file(path, layout="overlay")


# --------------------------------------------------------------------------- other sweep layouts


def test_swept_parameter_gives_one_chart_per_slice(tmp_path: Path) -> None:
    """A sweep over R as well as the speed: one chart per (v, R), each with its own Kp_min."""
    from hlstab.runs.sweep import run_sweep

    cfg = config_from_dict({"sweep": {
        "v_ratio": [0.5, 1.3], "R": ["5 ohm", "8 ohm"],
        "Kp": {"start": "0 kV/m", "stop": "60 kV/m", "num": 11},
        "Kd": {"start": "0 kV*s/m", "stop": "100 kV*s/m", "num": 11},
    }})
    path = run_sweep(cfg, tmp_path / "r.h5", jobs=1, quiet=True)
    with h5py.File(path, "r") as f:
        n = f["stability/n_unstable"][()]  # (v_ratio, R, kd, kp)
        kp_min = f["stability/kp_min"][()]
        v = f["stability/v_ratio"][()]
        r = f["stability/R"][()]
    assert n.shape[:2] == (2, 2)
    with style():
        fig = build_figure(path, speeds=["1.3"])
    pixels = render(fig)
    kp = np.linspace(0, 60e3, 11)
    kd = np.linspace(0, 100e3, 11)
    for k, resistance in enumerate(r):
        ax = next(a for a in fig.axes if a.get_label() == f"v_ratio={v[1]:.12g},R={resistance:.12g}")
        assert f"{resistance:g}" in ax.get_title()
        dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() not in ("-", "None")
                  and ln.get_gid() != "boundary"]  # not the sub-critical boundary parts
        assert len(dashed) == 1 and np.allclose(dashed[0].get_xdata(), kp_min[1, k] / 1e3)
        # every grid point clear of the lines shows this slice's verdict
        with h5py.File(path, "r") as f:
            g = f[f"boundaries/{2 + k}"]  # flat slice index over (v_ratio, R)
            assert g.attrs["R"] == resistance
            curve = np.column_stack([g["kp"][()], g["kd"][()]]) / 1e3
        jj, ii = (a.ravel() for a in np.meshgrid(np.arange(11), np.arange(11), indexing="ij"))
        px = to_pixels(ax, kp[ii] / 1e3, kd[jj] / 1e3, pixels.shape[0])
        xmin = to_pixels(ax, np.array([kp_min[1, k] / 1e3]), np.array([0.0]), pixels.shape[0])
        line_px = to_pixels(ax, curve[:, 0], curve[:, 1], pixels.shape[0])
        inside = (ii > 0) & (ii < 10) & (jj > 0) & (jj < 10)
        clear = inside & (distance_to_polyline(px, line_px) > 5) & (np.abs(px[:, 0] - xmin[0, 0]) > 5)
        assert clear.sum() > 30
        for (col, row), j, i in zip(px[clear], jj[clear], ii[clear], strict=True):
            rgb = pixels[int(round(row)), int(round(col))]
            if n[1, k, j, i] > 0:
                assert np.allclose(rgb, GREY_RGB, atol=0.02), (resistance, i, j, rgb)
            else:
                assert np.all(rgb > 0.97), (resistance, i, j, rgb)
    assert "R = 5" not in fig.get_suptitle() and "Omega" not in fig.get_suptitle()
    with pytest.raises(UserError, match="layout overlay needs one value"):
        build_figure(path, layout="overlay")


def test_contact_spring_axes(tmp_path: Path) -> None:
    from hlstab.runs.sweep import run_sweep

    cfg = config_from_dict({"suspension": {"kind": "spring"}, "sweep": {
        "v_ratio": [1.3],
        "k_c": {"start": "1e6 N/m", "stop": "1e8 N/m", "num": 11},
        "c_c": {"start": "0 N*s/m", "stop": "1e5 N*s/m", "num": 11},
    }})
    path = run_sweep(cfg, tmp_path / "s.h5", jobs=1, quiet=True)
    with style():
        fig = build_figure(path)
    render(fig)
    ax = axes_by_label(fig, 1.3)
    assert ax.get_xlabel() == "$k_c$ (MN/m)" and ax.get_ylabel() == "$c_c$ (kN s/m)"
    assert ax.get_xlim() == pytest.approx((1.0, 100.0))
    assert not [ln for ln in ax.get_lines() if ln.get_linestyle() not in ("-", "None")]
    assert "K_{p" not in fig.get_suptitle()
