"""The published chart set and the limit-cycle run are bit-identical to the reference
digests in tests/data (made by scripts/make_reference_digests.py before the package was
reorganised): a refactoring must not change one stored bit. Datasets and attributes
added later (for example the Hopf criticality along the boundaries) are allowed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from h5digest import digests

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = json.loads((ROOT / "tests" / "data" / "reference-digests.json").read_text())


def _differences(expected: dict[str, str], got: dict[str, str]) -> list[str]:
    """Reference entries that are missing or changed (new datasets may be added)."""
    return [k for k in sorted(expected) if expected[k] != got.get(k)]


@pytest.mark.slow
def test_chart_set_bit_identical_to_reference(chart_set: Path) -> None:
    """The session's chart set (tests/conftest.py: ``hlstab sweep -o ... --jobs 2``)."""
    assert _differences(REFERENCE["chart-set"], digests(chart_set)) == []


@pytest.mark.slow
def test_limit_cycle_bit_identical_to_reference(tmp_path: Path) -> None:
    out = tmp_path / "limit-cycle.h5"
    subprocess.run([sys.executable, "-m", "hlstab", "simulate", str(ROOT / "configs" / "limit-cycle.toml"),
                    "-o", str(out)], check=True, cwd=tmp_path)
    assert _differences(REFERENCE["limit-cycle"], digests(out)) == []
