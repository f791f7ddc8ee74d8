"""`hlstab design` on the result protocol and the run engine (docs/basin.md "Gain design"):
the design file (kind ``design``) read back into the same result, its xarray view and
chart, the validating reader against tampered files, an interrupted design resumed
bit-identically against an uninterrupted run, resume refused for other settings, and the
new options' bad input (one line, exit 2, nothing written)."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from clihelp import assert_user_error, cli_invoke

import hlstab
from hlstab.errors import UserError

#: 2 speeds x 3 x 3 gains, short runs: 8 pairs pass the 0.3 1/s linear test at both speeds
TEXT = """
[sweep]
v_ratio = [0.5, 1.3]
Kp = {start = "30 kV/m", stop = "50 kV/m", num = 3}
Kd = {start = "60 kV*s/m", stop = "80 kV*s/m", num = 3}
[basin]
duration = "4 s"
tolerance = "0.5 mm"
"""
ARGS = ("--disturbance", "2 mm", "--decay-margin", "0.3", "--jobs", "1", "--quiet")
#: points per part of each speed's basin (instead of 128): 4 parts per speed
PIECE = 2


def _cfg() -> Any:
    import tomllib

    from hlstab.config.schema import config_from_dict

    return config_from_dict(tomllib.loads(TEXT))


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted design written by `run_design` (parts of `PIECE` points)."""
    from hlstab.runs.design import run_design

    path = tmp_path_factory.mktemp("design") / "ref.h5"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("hlstab.runs.basin.PIECE_POINTS", PIECE)
        res = run_design(_cfg(), 2e-3, 0.3, path, jobs=1)
    assert res.path == path and res.recommended is not None
    return path


def _same(a: Any, b: Any) -> None:
    """Every array, the recommendation, the failure and the JSON of two designs are equal
    (bit for bit: the same machine)."""
    for name, x in a.arrays().items():
        np.testing.assert_array_equal(x, b.arrays()[name], err_msg=name)
    for name in ("v_ratio", "kp", "kd"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.recommended == b.recommended and a.failure == b.failure
    assert a.to_dict() == b.to_dict()


def test_file_reads_back_into_the_same_result(reference: Path, tmp_path: Path) -> None:
    import xarray as xr

    res = hlstab.open_result(reference)
    assert type(res).__name__ == "DesignResult" and res.kind == "design"
    assert len(repr(res)) < 200 and "ref.h5" in repr(res)
    assert res.attrs["kind"] == "design" and "[sweep]" in res.attrs["config"]
    # the design's own consistency, recomputed from the stored per-speed arrays
    smaller = np.fmin(res.critical["closing"], res.critical["opening"])
    assert np.array_equal(res.region, res.linear_ok & (smaller > 2e-3).all(axis=0))
    assert np.array_equal(res.linear_ok, ((res.n_unstable == 0) & (res.decay_rate > 0.3)).all(axis=0))
    searched = ~np.isnan(res.critical["closing"])
    assert np.array_equal(searched, res.outcome["closing"] >= 0)
    again = res.to_hdf5(tmp_path / "again.h5")
    back = hlstab.open_result(again)
    _same(res, back)
    xr.testing.assert_identical(res.to_xarray(), back.to_xarray())
    ds = xr.open_dataset(reference, group="design", engine="h5netcdf")
    assert ds["critical_closing"].dims == ("v_ratio", "kd", "kp")
    assert ds["critical_closing"].attrs["units"] == "m" and ds["kd"].attrs["units"] == "V*s/m"
    np.testing.assert_array_equal(ds["worst_critical"].values, res.worst_critical)
    assert res.summary() == back.summary() and "recommended Kp" in res.summary()
    code, stdout, err = cli_invoke("plot", reference, "-o", tmp_path / "chart.png")
    assert code == 0, err
    assert (tmp_path / "chart.png").stat().st_size > 5_000


def _interrupt_at_part(monkeypatch: pytest.MonkeyPatch, at: int) -> tuple[list[int], list[int]]:
    """Basin parts of `PIECE` points whose ``at``-th computation raises KeyboardInterrupt (a
    Ctrl-C inside the run); the part indices computed and the mutable stop (0: never)."""
    import hlstab.runs.basin as basin

    monkeypatch.setattr(basin, "PIECE_POINTS", PIECE)
    real = basin.compute_piece
    calls: list[int] = []
    stop_at = [at]

    def piece(job: Any, index: int, seed: Any) -> Any:
        calls.append(index)
        if len(calls) == stop_at[0]:
            raise KeyboardInterrupt
        return real(job, index, seed)

    monkeypatch.setattr(basin, "compute_piece", piece)
    return calls, stop_at


def test_interrupted_design_resumes_bit_identically(reference: Path, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """Interrupted in the 2nd part of the 2nd speed (Ctrl-C inside the run), refused with
    other settings, resumed: only the 3 parts still to do are computed and the file equals
    the uninterrupted one."""
    calls, stop_at = _interrupt_at_part(monkeypatch, 6)
    cfg = tmp_path / "d.toml"
    cfg.write_text(TEXT)
    out = tmp_path / "d.h5"
    code, stdout, err = cli_invoke("design", cfg, *ARGS, "-o", out)
    assert code == 130, (stdout, err)
    assert "Resume with:" in err and "--resume" in err and "--disturbance '2 mm'" in err, err
    store = tmp_path / "d.h5.parts"
    assert not out.exists() and store.is_dir()
    assert (store / "part-0000000.npz").is_file()  # speed 0 finished
    assert not (store / "part-0000001.npz").exists()
    assert len(list((store / "speed-001.h5.parts").glob("part-*.npz"))) == 1  # 1 part of 4
    before = sorted((p.name, p.read_bytes()) for p in store.rglob("*") if p.is_file())
    # other settings: refused in one line, the store untouched
    for other in (("--disturbance", "3 mm", "--decay-margin", "0.3"),
                  ("--disturbance", "2 mm", "--decay-margin", "0.4")):
        code, stdout, err = cli_invoke("design", cfg, *other, "--jobs", "1", "-q", "-o", out,
                                       "--resume")
        assert_user_error(code, stdout, err, "--resume", "interrupted design", "other settings")
    assert sorted((p.name, p.read_bytes()) for p in store.rglob("*") if p.is_file()) == before
    calls.clear()
    stop_at[0] = 0
    code, stdout, err = cli_invoke("design", cfg, *ARGS, "-o", out, "--resume")
    assert code == 0, (stdout, err)
    assert len(calls) == 3, calls  # the 2nd speed's 3 unfinished parts, nothing else
    assert not store.exists() and out.is_file()
    _same(hlstab.open_result(out), hlstab.open_result(reference))


def test_damaged_parts_are_recomputed_on_resume(reference: Path, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """A finished speed's part and a linear part damaged on disk between the interruption
    and the resume: both are recomputed (and said so), the rest is used, the file is the
    uninterrupted one."""
    from hlstab.runs.design import LINEAR_PART, run_design

    calls, stop_at = _interrupt_at_part(monkeypatch, 6)
    out = tmp_path / "d.h5"
    with pytest.raises(KeyboardInterrupt):
        run_design(_cfg(), 2e-3, 0.3, out, jobs=1)
    store = tmp_path / "d.h5.parts"
    (store / "part-0000000.npz").write_bytes(b"")  # speed 0's offsets
    lin = store / f"part-{LINEAR_PART + 1:07d}.npz"  # speed 1's linear arrays
    lin.write_bytes(lin.read_bytes()[:-7] + b"garbage")
    notes: list[str] = []
    calls.clear()
    stop_at[0] = 0
    res = run_design(_cfg(), 2e-3, 0.3, out, jobs=1, resume=True, notify=notes.append)
    assert len(calls) == 4 + 3, calls  # speed 0 again, the rest of speed 1
    assert any("2 damaged parts" in n and "empty file" in n and "checksum mismatch" in n
               for n in notes), notes
    _same(res, hlstab.open_result(reference))
    _same(hlstab.open_result(out), res)


def test_resume_after_sigkill_is_bit_identical(tmp_path: Path) -> None:
    """A real kill (no clean-up runs) once the first speed is saved, resumed with --jobs 2:
    the same file as an uninterrupted in-process run."""
    from hlstab.runs.design import run_design

    cfg = tmp_path / "d.toml"
    cfg.write_text(TEXT)
    out = tmp_path / "k.h5"
    proc = subprocess.Popen([sys.executable, "-m", "hlstab", "design", str(cfg), *ARGS, "-o", str(out)])
    first = tmp_path / "k.h5.parts" / "part-0000000.npz"
    deadline = time.monotonic() + 300
    while not first.exists():
        assert proc.poll() is None, "the design finished before it could be killed"
        assert time.monotonic() < deadline, "no speed finished"
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists() and first.exists()
    res = subprocess.run([sys.executable, "-m", "hlstab", "design", str(cfg), *ARGS[:4], "--jobs",
                          "2", "-q", "-o", str(out), "--resume"], capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    assert not (tmp_path / "k.h5.parts").exists()
    fresh = run_design(_cfg(), 2e-3, 0.3, tmp_path / "fresh.h5", jobs=1)
    _same(hlstab.open_result(out), fresh)


def test_existing_output_and_stale_store_without_resume(tmp_path: Path) -> None:
    """Without --resume an existing output is replaced (as by every command) and an
    interrupted design's store is discarded with a note; no pair qualifies: exit 1, the
    failure in the file."""
    cfg = tmp_path / "d.toml"
    cfg.write_text(TEXT)
    out = tmp_path / "d.h5"
    out.write_bytes(b"old")
    store = tmp_path / "d.h5.parts"
    store.mkdir()
    (store / "manifest.json").write_text('{"tool": "hlstab", "kind": "design", "output": "d.h5", '
                                         '"digest": "x", "format": 2}')
    (store / "part-0000000.npz").write_bytes(b"x")
    code, stdout, err = cli_invoke("design", cfg, "--disturbance", "2 mm", "--decay-margin", "1000",
                                   "-q", "-o", out)
    assert code == 1, (stdout, err)
    assert "discarding the 1 finished part" in err and "no pair qualifies" in stdout
    res = hlstab.open_result(out)
    assert res.failure is not None and res.failure["requirement"] == "linear"
    assert res.recommended is None and not res.region.any() and not store.exists()


@pytest.mark.parametrize(("args", "words"), [
    (("-o", "x.txt"), ("-o x.txt", ".h5")),
    (("-o", "x.h5", "--chart", "c.h5"), ("--chart", ".png")),
    (("-o", "x.h5", "--chart", "x.h5"), ("--chart",)),
    (("-o", "x.png", "--chart", "x.png"), ("--chart", "output")),
    (("-o", "d.toml"), ("-o", "config")),
    (("-o", "x.h5", "--resume"), ("x.h5.parts", "no interrupted design")),
])
def test_bad_new_options(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, args: tuple[str, ...],
                         words: tuple[str, ...]) -> None:
    monkeypatch.chdir(tmp_path)
    Path("d.toml").write_text(TEXT)
    Path("x.h5").write_bytes(b"keep")
    code, stdout, err = cli_invoke("design", "d.toml", "--disturbance", "2 mm", "-q", *args)
    assert_user_error(code, stdout, err, *words)
    assert Path("x.h5").read_bytes() == b"keep" and Path("d.toml").read_text() == TEXT
    assert not Path("x.h5.parts").exists() and not Path("c.h5").exists()


def test_a_second_run_on_the_same_output_is_refused(tmp_path: Path) -> None:
    from hlstab.results.files import output_lock

    cfg = tmp_path / "d.toml"
    cfg.write_text(TEXT)
    with output_lock(tmp_path / "d.h5"):
        code, stdout, err = cli_invoke("design", cfg, "--disturbance", "2 mm", "-q", "-o",
                                       tmp_path / "d.h5")
    assert_user_error(code, stdout, err, "another hlstab run")
    assert not (tmp_path / "d.h5").exists() and not (tmp_path / "d.h5.parts").exists()


# ---- tampered files: one line naming the file and the field


def _del(name: str) -> Callable[[h5py.File], None]:
    def f(h: h5py.File) -> None:
        del h[name]
    return f


def _attr(name: str, value: Any = None) -> Callable[[h5py.File], None]:
    def f(h: h5py.File) -> None:
        if value is None:
            del h.attrs[name]
        else:
            h.attrs[name] = value
    return f


def _replace(name: str, make: Callable[[np.ndarray], np.ndarray]) -> Callable[[h5py.File], None]:
    def f(h: h5py.File) -> None:
        old = h[name]
        data, attrs = make(old[()]), {k: v for k, v in old.attrs.items()
                                      if k not in ("DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME")}
        del h[name]
        new = h.create_dataset(name, data=data)
        new.attrs.update(attrs)
    return f


TAMPER: list[tuple[str, Callable[[h5py.File], None], tuple[str, ...]]] = [
    ("kind of another kind", _attr("kind", "basin"), ("basin",)),
    ("dataset removed", _del("design/critical_opening"), ("/design/critical_opening", "missing")),
    ("attribute removed", _attr("disturbance"), ("'disturbance'", "missing")),
    ("wrong shape", _replace("design/region", lambda a: a[:, :2]), ("/design/region", "shape")),
    ("axis not increasing", _replace("design/kp", lambda a: a[::-1].copy()), ("/design/kp",)),
    ("wrong dtype", _replace("design/decay_rate", lambda a: a.astype("S8")), ("/design/decay_rate",
                                                                           "dtype")),
    ("wrong units", lambda h: h["design/critical_closing"].attrs.__setitem__("units", "mm"),
     ("/design/critical_closing", "units")),
    ("codes out of range", _replace("design/outcome_closing", lambda a: a * 0 + 9),
     ("/design/outcome_closing",)),
    ("region outside linear_ok", _replace("design/linear_ok", lambda a: a * 0), ("/design/region",)),
    ("extra dataset", lambda h: h.create_dataset("design/surprise", data=[1]),
     ("unexpected", "/design/surprise")),
    ("recommendation off the region", _attr("recommended_index", np.array([2, 0])),
     ("'recommended_index'",)),
    ("recommendation without its gains", _attr("recommended_kp", 1.0), ("'recommended_kp'",)),
    ("failure not JSON", _attr("failure", "{oops"), ("'failure'",)),
    ("bad disturbance", _attr("disturbance", -1.0), ("'disturbance'",)),
]


@pytest.mark.parametrize("case", TAMPER, ids=[label for label, _, _ in TAMPER])
def test_tampered_files_are_refused_in_one_line(
        case: tuple[str, Callable[[h5py.File], None], tuple[str, ...]], reference: Path,
        tmp_path: Path) -> None:
    from hlstab.results.design import DesignResult

    label, change, words = case
    path = tmp_path / "t.h5"
    shutil.copy(reference, path)
    with h5py.File(path, "r+") as h:
        change(h)
    for read in (DesignResult.from_hdf5, hlstab.open_result):
        if label == "kind of another kind" and read is hlstab.open_result:
            continue  # read as that kind: refused by its reader
        with pytest.raises(UserError) as info:
            read(path)
        text = str(info.value)
        assert text.startswith(f"{path}: ") and "\n" not in text, text
        for word in words:
            assert word in text, (label, word, text)
