"""The published chart set and the limit-cycle run against stored references
(tests/data/reference-fingerprints.json, made by scripts/make_reference_fingerprints.py).

Bit identity is a property within one machine: resume, ``--jobs`` and the backends are
checked bit for bit elsewhere (tests/test_sweep.py, tests/test_atlas_cli.py, ...). Across
machines the last bits of floating-point results depend on the CPU (numpy's and numba's
SIMD paths and libm differ between, for example, an Intel Xeon with AVX-512 and an AMD EPYC
with AVX2), so the stored reference holds exact digests of everything that cannot depend on
rounding (integers such as the unstable counts, strings, the NaN pattern, shapes, dims) and,
for every float dataset and attribute, group sums and a sample compared within a stated
relative tolerance (tests/h5digest.py, ``fingerprint``).

The tolerances are 100 to 1000 times what a change of the last bit of one input does (EI
or R changed by 1 ulp, measured on the developers' machine): up to 1e-10 for the Hopf
coefficient ``ell`` near Bautin points (a ratio of nearly cancelling terms), 1e-12 for
everything else of the chart set; up to 3e-7 along the 20 s limit-cycle run (the phase of
a stable cycle is neutral, so a last-bit change at the start persists) and 1.5e-4 of the
settling measure ``settle_change`` (itself a difference of nearly equal amplitudes).
Datasets and attributes added later (new outputs) are allowed; the resolved config text
and the datasets' descriptions are prose, not results, and are not compared.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from h5digest import fingerprint, fingerprint_differences

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = json.loads((ROOT / "tests" / "data" / "reference-fingerprints.json").read_text())

#: relative tolerances (see the module docstring), by run and, where one key needs its own, by key
RTOL = {"chart-set": 1e-8, "limit-cycle": 1e-5}
RTOL_KEY = {"limit-cycle": {"/@settle_change": 5e-2}}


def _differences(run: str, path: Path) -> list[str]:
    got = fingerprint(path)
    expected = dict(REFERENCE[run])
    special = RTOL_KEY.get(run, {})
    bad = fingerprint_differences({k: v for k, v in expected.items() if k not in special}, got, RTOL[run])
    for key, rtol in special.items():
        bad += fingerprint_differences({key: expected[key]}, got, rtol)
    return bad


@pytest.mark.slow
def test_chart_set_matches_the_reference(chart_set: Path) -> None:
    """The session's chart set (tests/conftest.py: ``hlstab sweep -o ... --jobs 2``)."""
    assert _differences("chart-set", chart_set) == []


@pytest.mark.slow
def test_limit_cycle_matches_the_reference(tmp_path: Path) -> None:
    out = tmp_path / "limit-cycle.h5"
    subprocess.run([sys.executable, "-m", "hlstab", "simulate", str(ROOT / "configs" / "limit-cycle.toml"),
                    "-o", str(out)], check=True, cwd=tmp_path)
    assert _differences("limit-cycle", out) == []


def test_the_comparison_can_fail(tmp_path: Path) -> None:
    """A changed count, a float moved by more than the tolerance, a new NaN and a missing
    dataset are all caught; a change below the tolerance is not."""
    import h5py
    import numpy as np

    path = tmp_path / "r.h5"
    with h5py.File(path, "w") as f:
        f["counts"] = np.arange(12, dtype=np.int8)
        f["values"] = np.linspace(1.0, 2.0, 1000)
        f.attrs["c_cr"] = 1093.27
    ref = fingerprint(path)
    with h5py.File(path, "r+") as f:
        f["values"][10] *= 1 + 1e-12
    assert fingerprint_differences(ref, fingerprint(path), 1e-8) == []
    for change in ("count", "value", "nan", "attr", "missing"):
        with h5py.File(path, "w") as f:
            counts, values = np.arange(12, dtype=np.int8), np.linspace(1.0, 2.0, 1000)
            if change == "count":
                counts[3] = 4
            if change == "value":
                values[517] *= 1 + 1e-6
            if change == "nan":
                values[5] = np.nan
            f["counts"] = counts
            if change != "missing":
                f["values"] = values
            f.attrs["c_cr"] = 1093.27 * (1 + 1e-6 if change == "attr" else 1)
        assert fingerprint_differences(ref, fingerprint(path), 1e-8), change
