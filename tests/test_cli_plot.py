"""`hlstab plot`: default output beside the results, formats, options, and one-line
errors with exit code 2 (nothing written on error)."""

from __future__ import annotations

from pathlib import Path

import h5py
import matplotlib
import pytest

matplotlib.use("Agg")

from clihelp import cli_invoke, cli_user_error

from hlstab.config.schema import config_from_dict


def invoke(*args: str | Path) -> tuple[int, str, str]:
    return cli_invoke("plot", *args)


def assert_user_error(args: tuple[str | Path, ...], *words: str) -> None:
    cli_user_error("plot", args, *words)


@pytest.fixture(scope="module")
def plane(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small real gain-plane sweep (3 speeds x 11 x 11 gains)."""
    from hlstab.runs.sweep import run_sweep

    cfg = config_from_dict({"sweep": {
        "v_ratio": [0.5, 1.0, 1.5],
        "Kp": {"start": "0 kV/m", "stop": "60 kV/m", "num": 11},
        "Kd": {"start": "0 kV*s/m", "stop": "100 kV*s/m", "num": 11},
    }})
    return run_sweep(cfg, tmp_path_factory.mktemp("cli") / "plane.h5", jobs=1, quiet=True)


def test_default_output_beside_results(plane: Path, tmp_path: Path) -> None:
    results = tmp_path / "my results.h5"
    results.write_bytes(plane.read_bytes())
    code, out, err = invoke(results)
    assert code == 0, err
    chart = tmp_path / "my results.png"
    assert out.strip() == f"wrote {chart}"
    assert chart.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # no temporary files left beside it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["my results.h5", "my results.png"]


@pytest.mark.parametrize("suffix,magic", [(".pdf", b"%PDF"), (".svg", b"<?xml")])
def test_output_formats_and_options(plane: Path, tmp_path: Path, suffix: str, magic: bytes) -> None:
    out = tmp_path / f"chart{suffix}"
    code, stdout, err = invoke(plane, "-o", out, "--speeds", "1.5,0.5", "--layout", "overlay")
    assert code == 0, err
    assert out.read_bytes()[: len(magic)] == magic


def test_field_abscissa_and_repeated_speeds(plane: Path, tmp_path: Path) -> None:
    out = tmp_path / "a.png"
    code, _, err = invoke(plane, "-o", out, "--field", "abscissa", "--speeds", "0.5",
                          "--speeds", "1")
    assert code == 0, err
    assert out.stat().st_size > 10_000


def test_not_an_hlstab_file(tmp_path: Path) -> None:
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5\n")
    assert_user_error((text,), "notes.h5", "not an HDF5 file")
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f["x"] = [1, 2, 3]
    assert_user_error((plain,), "plain.h5", "not an hlstab result")
    assert_user_error((tmp_path / "missing.h5",), "missing.h5", "does not exist")
    assert not (tmp_path / "notes.png").exists() and not (tmp_path / "plain.png").exists()


@pytest.mark.parametrize(
    "options,words",
    [
        (("--layout", "grid"), ("--layout", "'grid'", "panels, overlay")),
        (("--field", "colour"), ("--field", "verdict, abscissa")),
        (("--speeds", "1.25"), ("--speeds", "1.25", "not a speed of the file")),
        (("--speeds", "fast"), ("--speeds", "'fast'", "not a number")),
        (("-o", "chart.jpg"), ("chart.jpg", ".png, .pdf or .svg")),
        (("-o", "no/such/dir/c.png"), ("does not exist",)),
        (("--layout", "overlay", "--field", "abscissa"), ("--layout panels",)),
    ],
)
def test_bad_options(plane: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                     options: tuple[str, ...], words: tuple[str, ...]) -> None:
    monkeypatch.chdir(tmp_path)
    assert_user_error((plane, *options), *words)
    assert list(tmp_path.iterdir()) == []


def test_output_must_not_overwrite_results(plane: Path, tmp_path: Path) -> None:
    copy = tmp_path / "r.png"
    copy.write_bytes(plane.read_bytes())
    before = copy.read_bytes()
    assert_user_error((copy, "-o", copy), "overwrite the result file")
    assert copy.read_bytes() == before
