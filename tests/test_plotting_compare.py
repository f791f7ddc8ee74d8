"""Issue 6, the charts: the guideway comparison, n_unstable over any two axes of a sweep
(--axes / --at) and the result objects (hlstab.open_result(...).plot()).

The files are real: small sweeps and a short simulation run through the `hlstab`
commands.  The pixel tests read the rendered PNG back and compare cells with the
verdicts the file stores.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from clihelp import cli_invoke as hlstab_cli
from clihelp import cli_user_error
from matplotlib.figure import Figure
from pixelhelp import (
    assert_charts_without_physics,
    distance_to_polyline,
    render,
    to_pixels,
)

import hlstab
from hlstab.errors import UserError
from hlstab.plot import compare as cmp
from hlstab.plot.style import GREY, STABLE, style
from hlstab.results.charts import build_figure

COMPARE_TOML = """\
[sweep]
guideway_model = ["beam", "lumped", "rigid"]
v_ratio = [0.5, 1.3]
Kp = { start = "0 kV/m", stop = "60 kV/m", num = 31 }
Kd = { start = "0 kV*s/m", stop = "100 kV*s/m", num = 31 }
"""

SPRING_TOML = """\
[suspension]
kind = "spring"
[sweep]
v_ratio = { start = 0.9, stop = 2.0, num = 12 }
k_c = { start = "1e6 N/m", stop = "1e10 N/m", num = 9, spacing = "log" }
c_c = 0
"""


def swept(tmp: Path, name: str, toml: str) -> Path:
    """``hlstab sweep CONFIG --verdicts-only`` on ``toml``."""
    config = tmp / f"{name}.toml"
    config.write_text(toml)
    out = tmp / f"{name}.h5"
    code, _, err = hlstab_cli("sweep", config, "-o", out, "--verdicts-only", "--jobs", "1",
                              "--quiet")
    assert code == 0, err
    return out


@pytest.fixture(scope="module")
def compare(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 guideway models x 2 speeds (0.5, 1.3 c_cr) x 31 x 31 gains (about 0.2 s)."""
    return swept(tmp_path_factory.mktemp("compare"), "compare", COMPARE_TOML)


@pytest.fixture(scope="module")
def spring(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The moving oscillator: 12 speeds x 9 contact stiffnesses (log-spaced), c_c = 0."""
    return swept(tmp_path_factory.mktemp("spring"), "spring", SPRING_TOML)


@pytest.fixture(scope="module")
def simulation(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("sim")
    config = tmp / "sim.toml"
    config.write_text('[simulation]\nduration = "0.3 s"\n')
    code, _, err = hlstab_cli("simulate", config, "-o", tmp / "sim.h5")
    assert code == 0, err
    return tmp / "sim.h5"


# --------------------------------------------------------------------------- helpers


def interior(mask: np.ndarray) -> np.ndarray:
    """Cells whose 3x3 neighbourhood is all in ``mask`` (away from every edge)."""
    out = np.zeros_like(mask)
    out[1:-1, 1:-1] = np.all([mask[1 + dj : mask.shape[0] - 1 + dj, 1 + dk : mask.shape[1] - 1 + dk]
                              for dj in (-1, 0, 1) for dk in (-1, 0, 1)], axis=0)
    return out


def rgb(colour: str) -> np.ndarray:
    return np.array(matplotlib.colors.to_rgb(colour))


def assert_one_line_error(args: tuple[str | Path, ...], *words: str) -> None:
    cli_user_error("plot", args, *words)


# --------------------------------------------------------------------------- the comparison


def test_comparison_chart_shows_what_the_beam_alone_makes_unstable(compare: Path) -> None:
    """Cells unstable on the beam but stable on the lumped and rigid models are drawn in
    the "beam only" colour; cells stable on every model white; unstable on all grey."""
    with style():
        fig = build_figure(compare)  # default for a guideway_model file: the comparison
    pixels = render(fig)
    height = pixels.shape[0]
    panels = [ax for ax in fig.axes if ax.get_label().startswith("compare:")]
    assert [ax.get_label() for ax in panels] == ["compare:v_ratio=1.3"]  # super-critical only
    ax = panels[0]
    with h5py.File(compare, "r") as f:
        models = [m.decode() for m in f["stability/guideway_model"][()]]
        assert f["stability/n_unstable"].attrs["dims"] == "v_ratio,guideway_model,kd,kp"
        n = f["stability/n_unstable"][1]  # v = 1.3: (model, kd, kp)
        kp = f["stability/kp"][()] / 1e3
        kd = f["stability/kd"][()] / 1e3
        curves = [np.column_stack([f[f"boundaries/{3 + m}/kp"][()],
                                   f[f"boundaries/{3 + m}/kd"][()]]) / 1e3 for m in range(3)]
        kp_min = float(f["boundaries/3"].attrs["kp_min"]) / 1e3
    assert models == ["beam", "lumped", "rigid"]
    beam, lumped, rigid = n > 0
    expected = {
        cmp.COMPARE_REF_ONLY: beam & ~lumped & ~rigid,
        cmp.COMPARE_STABLE: ~beam & ~lumped & ~rigid,
        cmp.COMPARE_UNSTABLE_ALL: beam & lumped & rigid,
    }
    jj, kk = np.meshgrid(np.arange(kd.size), np.arange(kp.size), indexing="ij")
    px = to_pixels(ax, kp[kk.ravel()], kd[jj.ravel()], height)
    clear = np.abs(px[:, 0] - to_pixels(ax, np.array([kp_min]), np.array([0.0]), height)[0, 0]) > 5
    for c in curves:
        clear &= distance_to_polyline(px, to_pixels(ax, c[:, 0], c[:, 1], height)) > 5
    clear = clear.reshape(kd.size, kp.size)
    for colour, mask in expected.items():
        cells = interior(mask) & clear
        assert cells.sum() >= 8, (colour, cells.sum())  # the check must bite
        for (col, row) in px.reshape(kd.size, kp.size, 2)[cells]:
            got = pixels[int(round(row)), int(round(col))]
            assert np.allclose(got, rgb(colour), atol=0.02), (colour, col, row, got)
    # the cell the README quotes: 20 kV/m, 20 kV s/m at 1.3 c_cr, beam only
    j, k = int(np.argmin(np.abs(kd - 20))), int(np.argmin(np.abs(kp - 20)))
    assert beam[j, k] and not lumped[j, k] and not rigid[j, k]
    # the share of the chart in the title is the file's
    share = np.mean(beam & ~lumped & ~rigid)
    assert f"{100 * share:.1f} % of the chart" in ax.get_title(loc="right")
    assert ax.get_title(loc="left").endswith("= 1.3")
    assert ax.get_xlabel() == "$K_p$ (kV/m)" and ax.get_ylabel() == "$K_d$ (kV s/m)"


def test_comparison_lines_legend_and_speeds(compare: Path) -> None:
    with style():
        fig = build_figure(compare, speeds=["0.5,1.3"], layout="overlay")
    render(fig)
    panels = [ax for ax in fig.axes if ax.get_label().startswith("compare:")]
    assert len(panels) == 2
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    for model in ("beam", "lumped (1 DOF)", "rigid"):
        assert f"boundary, {model}" in legend
    assert any(t.startswith("unstable on the beam only") for t in legend)
    with h5py.File(compare, "r") as f:
        beam_curve = f["boundaries/3/kp"][()] / 1e3
    ax = panels[1]
    solid = [ln for ln in ax.get_lines() if ln.get_linestyle() == "-"]
    colours = {matplotlib.colors.to_hex(ln.get_color()) for ln in solid}
    assert len(colours) == 3  # one colour per model
    beam_line = next(ln for ln in solid if ln.get_color() == "black")
    inside = beam_curve[(beam_curve > 0) & (beam_curve < 60)]
    assert np.isin(np.round(inside, 9), np.round(np.asarray(beam_line.get_xdata(), float), 9)).all()
    dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() not in ("-", "None")]
    assert len(dashed) == 1  # Kp_min, the same for every model


def test_comparison_categories() -> None:
    n = np.array([[[2, 2, 0, 0, 2, -1]],  # beam
                  [[2, 0, 0, 2, 0, 0]],   # lumped
                  [[2, 0, 0, 0, 2, 0]]],  # rigid
                 dtype=np.int8)
    got = cmp.comparison_categories(n, ref=0)[0].tolist()
    assert got == [cmp.CAT_UNSTABLE_ALL, cmp.CAT_REF_ONLY, cmp.CAT_STABLE,
                   cmp.CAT_OTHERS_ONLY, cmp.CAT_REF_SOME, cmp.CAT_MARGINAL]


def test_comparison_from_the_command_line(compare: Path, tmp_path: Path) -> None:
    out = tmp_path / "compare.png"
    code, stdout, err = hlstab_cli("plot", compare, "--layout", "overlay", "-o", out)
    assert code == 0, err
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # panels: one chart per speed and model; --at picks one model's charts
    with style():
        fig = build_figure(compare, layout="panels")
        assert sum(ax.get_label().startswith("v_ratio=") for ax in fig.axes) == 6
        fig = build_figure(compare, at=["guideway_model=rigid"])
        labels = [ax.get_label() for ax in fig.axes if ax.get_label().startswith("v_ratio=")]
        assert labels == ["v_ratio=0.5,guideway_model=rigid", "v_ratio=1.3,guideway_model=rigid"]
    assert_one_line_error((compare, "--field", "abscissa"), "guideway comparison")


# --------------------------------------------------------------------------- any two axes


def test_axes_chart_model_against_kd(compare: Path) -> None:
    """--axes guideway_model,kd at 1.3 c_cr, 20 kV/m: each model's column shows its verdicts."""
    with style():
        fig = build_figure(compare, axes="guideway_model,kd", at=["v_ratio=1.3", "kp=20e3"])
    pixels = render(fig)
    (ax,) = [a for a in fig.axes if a.get_label() == "axes=guideway_model,kd"]
    with h5py.File(compare, "r") as f:
        kp = f["stability/kp"][()]
        kd = f["stability/kd"][()]
        k = int(np.argmin(np.abs(kp - 20e3)))
        n = f["stability/n_unstable"][1, :, :, k]  # (model, kd)
    assert [t.get_text() for t in ax.get_xticklabels()] == ["beam", "lumped (1 DOF)", "rigid"]
    assert ax.get_ylabel() == "$K_d$ (kV s/m)"
    assert f"$K_p$ = {kp[k] / 1e3:.3g} kV/m" in fig.get_suptitle()
    j20 = int(np.argmin(np.abs(kd - 20e3)))
    assert n[0, j20] > 0 and n[1, j20] == 0 and n[2, j20] == 0  # the known cell
    checked = 0
    for m in range(3):
        for j in range(1, kd.size - 1):
            col, row = to_pixels(ax, np.array([float(m)]), np.array([kd[j] / 1e3]),
                                 pixels.shape[0])[0]
            got = pixels[int(round(row)), int(round(col))]
            want = GREY if n[m, j] > 0 else STABLE
            if (n[m, j - 1] > 0) == (n[m, j + 1] > 0) == (n[m, j] > 0):  # not at an edge
                assert np.allclose(got, rgb(want), atol=0.02), (m, j, got)
                checked += 1
    assert checked > 60


def test_axes_chart_contact_spring_speed_sweep(spring: Path, tmp_path: Path) -> None:
    """The moving oscillator: the default chart of a (v_ratio, k_c) speed sweep is the
    verdict map over speed and stiffness, k_c on a log axis in N/m."""
    with style():
        fig = build_figure(spring)
        same = build_figure(spring, axes="v_ratio,k_c")
    pixels = render(fig)
    (ax,) = [a for a in fig.axes if a.get_label() == "axes=v_ratio,k_c"]
    assert [a.get_label() for a in same.axes if a.get_label().startswith("axes=")] == [
        "axes=v_ratio,k_c"]
    assert ax.get_yscale() == "log" and ax.get_ylabel() == "$k_c$ (N/m)"
    assert ax.get_xlabel() == r"$v/c_\mathrm{cr}$"
    assert "$c_c$ = 0 N s/m" in fig.get_suptitle()
    assert any(np.allclose(ln.get_xdata(), 1.0) for ln in ax.get_lines())  # v = c_cr
    with h5py.File(spring, "r") as f:
        v = f["stability/v_ratio"][()]
        kc = f["stability/k_c"][()]
        n = f["stability/n_unstable"][:, 0, :]  # (v_ratio, k_c)
    assert (n > 0).any() and (n == 0).any()
    assert not (n[v < 1] > 0).any()  # never unstable below c_cr (README, tested elsewhere)
    for i in range(v.size):
        for k in range(kc.size):
            col, row = to_pixels(ax, np.array([v[i]]), np.array([kc[k]]), pixels.shape[0])[0]
            if abs(v[i] - 1.0) < 0.02:
                col += 6  # beside the dotted v = c_cr line
            got = pixels[int(round(row)), int(round(col))]
            want = GREY if n[i, k] > 0 else STABLE
            assert np.allclose(got, rgb(want), atol=0.02), (v[i], kc[k], got)
    out = tmp_path / "spring.png"
    code, _, err = hlstab_cli("plot", spring, "--axes", "v_ratio,k_c", "-o", out)
    assert code == 0, err and out.exists()


@pytest.mark.parametrize(
    "options,words",
    [
        (("--axes", "v_ratio"), ("--axes", "two axes")),
        (("--axes", "v_ratio,k_x"), ("--axes", "'k_x'", "v_ratio, guideway_model, kd, kp")),
        (("--axes", "kd,kd"), ("--axes", "twice")),
        (("--axes", "kp,kd"), ("fix v_ratio", "--at v_ratio=VALUE")),
        (("--axes", "kp,kd", "--at", "v_ratio=1.3"), ("fix guideway_model",)),
        (("--axes", "kp,kd", "--at", "v_ratio=1.3", "--at", "guideway_model=steel"),
         ("guideway_model='steel'", "beam, lumped, rigid")),
        (("--axes", "v_ratio,kd", "--at", "kp=2e6", "--at", "guideway_model=beam"),
         ("kp=2e6", "outside the file's grid")),
        (("--axes", "v_ratio,kd", "--at", "kp", "--at", "guideway_model=beam"),
         ("--at", "NAME=VALUE")),
        (("--axes", "v_ratio,kd", "--at", "R=5", "--at", "kp=2e4"), ("'R' is not an axis",)),
        (("--axes", "v_ratio,kd", "--at", "kd=2e4", "--at", "kp=2e4"), ("kd is an axis",)),
        (("--axes", "v_ratio,kd", "--at", "kp=20 kg", "--at", "guideway_model=beam"),
         ("kp", "V/m", "[mass]")),
        (("--axes", "v_ratio,kd", "--speeds", "1.3"), ("--speeds", "--at v_ratio")),
        (("--at", "kp=2e4"), ("--at kp", "--axes")),
    ],
)
def test_bad_axes_and_at(compare: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                         options: tuple[str, ...], words: tuple[str, ...]) -> None:
    monkeypatch.chdir(tmp_path)
    assert_one_line_error((compare, "-o", "chart.png", *options), *words)
    assert list(tmp_path.iterdir()) == []


def test_at_accepts_units_and_nearest_values(compare: Path) -> None:
    with style():
        fig = build_figure(compare, axes="v_ratio,kd", at={"kp": "20 kV/m", "guideway_model": "beam"})
    assert "$K_p$ = 20 kV/m" in fig.get_suptitle()  # 20 kV/m is on the 2 kV/m grid
    with style():
        fig = build_figure(compare, axes="v_ratio,kd", at=["Kp=20.9e3", "guideway_model=beam"])
    assert "$K_p$ = 20 kV/m" in fig.get_suptitle()  # the nearest grid value


# --------------------------------------------------------------------------- result objects


def test_open_result_plot_for_sweep_and_simulation(compare: Path, simulation: Path) -> None:
    res = hlstab.open_result(compare)
    assert isinstance(res, hlstab.SweepResult) and res.models == ["beam", "lumped", "rigid"]
    fig = res.plot()
    assert isinstance(fig, Figure)
    assert [a.get_label() for a in fig.axes if a.get_label().startswith("compare:")] == [
        "compare:v_ratio=1.3"]
    fig = res.plot(speeds=0.5, layout="panels", at={"guideway_model": "lumped"})
    assert [a.get_label() for a in fig.axes if a.get_label().startswith("v_ratio=")] == [
        "v_ratio=0.5,guideway_model=lumped"]
    fig = res.plot(axes=("v_ratio", "guideway_model"), at={"kp": 20e3, "kd": 20e3})
    assert any(a.get_label() == "axes=v_ratio,guideway_model" for a in fig.axes)
    sim = hlstab.open_result(simulation)
    assert isinstance(sim, hlstab.SimulationResult)
    fig = sim.plot()
    assert isinstance(fig, Figure)
    assert any(a.get_ylabel().startswith("air gap") for a in fig.axes)
    with pytest.raises(UserError, match="layout applies"):
        sim.plot(layout="overlay")
    with pytest.raises(UserError, match="not an hlstab result"):
        plain = simulation.with_name("plain.h5")
        with h5py.File(plain, "w") as f:
            f["x"] = [1.0]
        hlstab.open_result(plain)


def test_import_hlstab_is_light_and_charts_import_no_physics(compare: Path, tmp_path: Path) -> None:
    """``import hlstab`` loads no matplotlib; charting the comparison and an --axes map
    loads none of the physics modules."""
    out = tmp_path / "c.png"
    assert_charts_without_physics(f"""
        import hlstab
        assert "matplotlib" not in sys.modules, "import hlstab loaded matplotlib"
        assert "hlstab.plot.choose" not in sys.modules
        assert callable(hlstab.open_result) and "open_result" in hlstab.__all__
        res = hlstab.open_result({str(compare)!r})
        res.plot().savefig({str(out)!r})
        res.plot(axes="guideway_model,kd", at={{"v_ratio": 1.3, "kp": "20 kV/m"}})
    """, out)
