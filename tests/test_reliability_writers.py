"""Every writer goes through `hlstab.results.files.write_safely`: each one refuses an output
whose lock another process holds (one line naming that PID, the old file untouched) and an
output that is one of its inputs (symbolic links followed); a full disk and overlong paths
are one line, exit 2, with no partial file.

The independent reference of each check is the file system itself: the bytes of the old
file, the directory listing (no temporaries), the lock holder's PID as the test started it.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from clihelp import assert_user_error, cli_invoke

import hlstab
from hlstab.errors import UserError
from hlstab.results.files import OutputLocked, check_output_path

SIM = '[simulation]\nduration = "0.05 s"\nv_ratio = 0.5\n'
SWEEP = """
[sweep]
v_ratio = [1.3]
Kp = { start = "10 kV/m", stop = "50 kV/m", num = 5 }
Kd = { start = "10 kV*s/m", stop = "60 kV*s/m", num = 4 }
"""
ATLAS = """
[guideway]
model = "lumped"
[atlas]
v_ratio = [1.3]
Kp = { start = "10 kV/m", stop = "50 kV/m", num = 3 }
Kd = { start = "10 kV*s/m", stop = "60 kV*s/m", num = 2 }
duration = "1 s"
"""
OLD = b"the previous result"


@contextmanager
def locked_by_another_process(path: Path) -> Iterator[int]:
    """Hold the lock of the output ``path`` in a child process; yields its PID."""
    code = ("import sys; from hlstab.results.files import output_lock\n"
            f"with output_lock({str(path)!r}):\n    print('held', flush=True); sys.stdin.read()\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
        yield proc.pid
    finally:
        assert proc.stdin is not None
        proc.stdin.close()
        proc.wait(timeout=30)


def leftovers(directory: Path) -> list[str]:
    """Hidden temporaries hlstab could have left in ``directory`` (lock files excepted)."""
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".tmp"))


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A config of each kind, a sweep, a simulation and an atlas file."""
    d = tmp_path_factory.mktemp("writers")
    out = {name: d / f"{name}.toml" for name in ("sim", "sweep", "atlas")}
    for name, text in (("sim", SIM), ("sweep", SWEEP), ("atlas", ATLAS)):
        out[name].write_text(text)
    hlstab.stability_map(out["sweep"], verdicts_only=True, path=d / "sweep.h5")
    hlstab.simulate(out["sim"]).to_hdf5(d / "sim.h5")
    from hlstab.runs.atlas import run_atlas

    run_atlas(hlstab.load_config(out["atlas"]), d / "atlas.h5")
    return {**out, "sweep_h5": d / "sweep.h5", "sim_h5": d / "sim.h5", "atlas_h5": d / "atlas.h5"}


def _writers(files: dict[str, Path]) -> dict[str, Callable[[Path], object]]:
    from hlstab.results.atlas import AtlasResult
    from hlstab.results.charts import plot_file
    from hlstab.runs.atlas import run_atlas
    from hlstab.runs.sweep import run_sweep

    sweep = hlstab.open_result(files["sweep_h5"])
    sim = hlstab.open_result(files["sim_h5"])
    return {
        "SweepResult.to_hdf5": sweep.to_hdf5,
        "stability_map(path=)": lambda p: hlstab.stability_map(files["sweep"], path=p,
                                                               verdicts_only=True),
        "SimulationResult.to_hdf5": sim.to_hdf5,
        "SimulationResult.to_csv": sim.to_csv,  # type: ignore[attr-defined]
        "plot_file": lambda p: plot_file(files["sweep_h5"], p.with_suffix(".png")),
        "AtlasResult.plot": lambda p: AtlasResult.from_hdf5(files["atlas_h5"]).plot(
            p.with_suffix(".png")),
        "run_sweep": lambda p: run_sweep(hlstab.load_config(files["sweep"]), p,
                                         verdicts_only=True),
        "run_atlas": lambda p: run_atlas(hlstab.load_config(files["atlas"]), p),
    }


WRITERS = ["SweepResult.to_hdf5", "stability_map(path=)", "SimulationResult.to_hdf5",
           "SimulationResult.to_csv", "plot_file", "AtlasResult.plot", "run_sweep", "run_atlas"]


@pytest.mark.parametrize("writer", WRITERS)
def test_every_writer_refuses_a_locked_output(files: dict[str, Path], tmp_path: Path,
                                              writer: str) -> None:
    out = tmp_path / ("out.png" if writer in ("plot_file", "AtlasResult.plot") else "out.h5")
    out.write_bytes(OLD)
    with locked_by_another_process(out) as pid, pytest.raises(OutputLocked) as err:
        _writers(files)[writer](out)
    assert err.value.pid == pid and f"PID {pid}" in str(err.value) and "\n" not in str(err.value)
    assert out.read_bytes() == OLD
    assert leftovers(tmp_path) == []


def test_every_chart_writer_refuses_its_own_result_file(files: dict[str, Path],
                                                        tmp_path: Path) -> None:
    from hlstab.results.atlas import AtlasResult
    from hlstab.results.charts import plot_file

    # an atlas file named like a chart: plotting it "to itself" must not replace the HDF5
    chart_named = tmp_path / "r.pdf"
    chart_named.write_bytes(files["atlas_h5"].read_bytes())
    before = chart_named.read_bytes()
    with pytest.raises(UserError, match="result file"):
        AtlasResult.from_hdf5(chart_named).plot(chart_named)
    link = tmp_path / "link.png"
    sweep_copy = tmp_path / "s.png"  # a sweep file with a chart's name, reached by a link
    sweep_copy.write_bytes(files["sweep_h5"].read_bytes())
    link.symlink_to(sweep_copy)
    with pytest.raises(UserError, match="result file"):
        plot_file(sweep_copy, link)
    assert chart_named.read_bytes() == before
    assert sweep_copy.read_bytes() == files["sweep_h5"].read_bytes()
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("spelling", ["same", "symlink"])
def test_runs_refuse_to_overwrite_their_config(files: dict[str, Path], tmp_path: Path,
                                               spelling: str) -> None:
    from hlstab.runs.atlas import run_atlas
    from hlstab.runs.sweep import run_sweep

    for kind in ("atlas", "sweep"):
        cfg = tmp_path / f"{kind}.toml"
        cfg.write_text(files[kind].read_text())
        out = cfg
        if spelling == "symlink":
            out = tmp_path / f"{kind}-out.h5"
            out.unlink(missing_ok=True)
            out.symlink_to(cfg)
        inputs = {"the config file": cfg}
        config = hlstab.load_config(cfg)
        with pytest.raises(UserError, match="config file"):
            if kind == "atlas":
                run_atlas(config, out, inputs=inputs)
            else:
                run_sweep(config, out, inputs=inputs)
        if kind == "atlas":
            with pytest.raises(UserError, match="config file"):
                hlstab.atlas(cfg, path=out)
        assert cfg.read_text() == files[kind].read_text()
        for command in ("atlas", "sweep"):
            if command != kind:
                continue
            code, stdout, err = cli_invoke(command, cfg, "-o", out)
            assert_user_error(code, stdout, err, "config file")
            assert cfg.read_text() == files[kind].read_text()


def test_simulate_refuses_csv_on_its_hdf5(files: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "run.h5"
    code, stdout, err = cli_invoke("simulate", files["sim"], "-o", out, "--csv", out)
    assert_user_error(code, stdout, err, "--csv")
    assert not out.exists()


# --------------------------------------------------------------------------- long paths


def test_check_output_path_names_an_overlong_name_in_one_line(tmp_path: Path) -> None:
    with pytest.raises(UserError, match="too long") as err:
        check_output_path(tmp_path / ("x" * 300 + ".h5"))
    assert "\n" not in str(err.value) and len(str(err.value)) < 400
    with pytest.raises(UserError, match="too long|cannot be used"):
        check_output_path(tmp_path / ("d" * 300) / "out.h5")
    # the longest name hlstab takes still leaves room for its temporary and lock files
    ok = tmp_path / ("y" * 236 + ".h5")
    assert check_output_path(ok) == ok


@pytest.mark.parametrize("command", ["sweep", "simulate", "atlas", "plot"])
@pytest.mark.parametrize("where", ["name", "directory"])
def test_overlong_output_paths_are_one_line(files: dict[str, Path], tmp_path: Path,
                                            command: str, where: str) -> None:
    long = "z" * 300
    out = tmp_path / (f"{long}.h5" if where == "name" else f"{long}/out.h5")
    if command == "plot":
        args: tuple[str | Path, ...] = (files["sweep_h5"], "-o", out.with_suffix(".png"))
    else:
        args = (files["sim" if command == "simulate" else command], "-o", out)
    code, stdout, err = cli_invoke(command, *args)
    assert_user_error(code, stdout, err)
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("command", ["sweep", "simulate", "atlas"])
def test_an_overlong_config_path_is_one_line(tmp_path: Path, command: str) -> None:
    code, stdout, err = cli_invoke(command, tmp_path / ("c" * 300 + ".toml"), "-o",
                                   tmp_path / "out.h5")
    assert_user_error(code, stdout, err)


# --------------------------------------------------------------------------- a full disk


def _limit_file_size(limit: int) -> Callable[[], None]:
    def set_limit() -> None:  # in the child, before exec: SIGXFSZ ignored, writes fail EFBIG
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return set_limit


@pytest.mark.parametrize("command", ["sweep", "simulate", "atlas", "plot"])
def test_a_full_disk_is_one_line_and_leaves_no_partial_file(files: dict[str, Path],
                                                            tmp_path: Path, command: str) -> None:
    """The process may write no file larger than half the output (``RLIMIT_FSIZE``, as a
    full disk: the write fails with an errno): one line, exit 2, no output, no temporary."""
    if command == "plot":
        reference, args = files["sweep_h5"].with_suffix(".png"), [str(files["sweep_h5"])]
        from hlstab.results.charts import plot_file

        plot_file(files["sweep_h5"], reference)  # what the full size is
        out = tmp_path / "chart.png"
    else:
        reference = files[{"sweep": "sweep_h5", "simulate": "sim_h5", "atlas": "atlas_h5"}[command]]
        args = [str(files["sim" if command == "simulate" else command])]
        out = tmp_path / "out.h5"
    limit = reference.stat().st_size // 2
    proc = subprocess.run([sys.executable, "-m", "hlstab", command, *args, "-o", str(out),
                           *(["--jobs", "1"] if command in ("sweep", "atlas") else [])],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path,
                          preexec_fn=_limit_file_size(limit))
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hlstab: error: "), proc.stderr[-2000:]
    assert "no space left on device" in lines[0] and str(out.name) in lines[0]
    assert not out.exists() and leftovers(tmp_path) == []


def test_a_full_disk_keeps_the_finished_parts_for_a_resume(files: dict[str, Path],
                                                           tmp_path: Path) -> None:
    out = tmp_path / "atlas.h5"
    limit = files["atlas_h5"].stat().st_size // 2
    proc = subprocess.run([sys.executable, "-m", "hlstab", "atlas", str(files["atlas"]), "-o",
                           str(out), "--jobs", "1"], capture_output=True, text=True,
                          timeout=300, preexec_fn=_limit_file_size(limit))
    assert proc.returncode == 2 and "parts are kept" in proc.stderr, proc.stderr[-2000:]
    res = subprocess.run([sys.executable, "-m", "hlstab", "atlas", str(files["atlas"]), "-o",
                          str(out), "--jobs", "1", "--resume", "--quiet"], capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert out.read_bytes() != b"" and not out.with_name("atlas.h5.parts").exists()


def test_lock_passes_only_the_writers_of_its_own_run(tmp_path: Path) -> None:
    from hlstab.results.files import output_lock, write_safely

    out = tmp_path / "r.h5"
    with output_lock(out, run=True), output_lock(out):  # a run writing its own output
        write_safely(out, lambda tmp: tmp.write_bytes(OLD))
    with output_lock(out), pytest.raises(OutputLocked):  # any other holder: refused
        write_safely(out, lambda tmp: tmp.write_bytes(b"new"))
    assert out.read_bytes() == OLD
    with locked_by_another_process(out) as pid, pytest.raises(OutputLocked) as err:
        with output_lock(out):
            pass
    assert err.value.pid == pid
    os.stat(tmp_path)  # the directory is still there; the lock was released by both
    with output_lock(out):
        pass
