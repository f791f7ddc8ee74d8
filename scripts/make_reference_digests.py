#!/usr/bin/env python3
"""Write tests/data/reference-digests.json: content digests (tests/h5digest.py) of the
published chart set (`hlstab sweep`, built-in default) and of the published limit-cycle
run (`hlstab simulate configs/limit-cycle.toml`).

tests/test_reference_files.py recomputes both and compares, so a refactoring that
changes a single stored bit fails. Regenerate only for a change that is meant to alter
stored results, and say so in the commit message.

Usage: python scripts/make_reference_digests.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from h5digest import digests  # noqa: E402

RUNS = {
    "chart-set": ["sweep", "--quiet"],
    "limit-cycle": ["simulate", str(ROOT / "configs" / "limit-cycle.toml")],
}


def main() -> None:
    result: dict[str, dict[str, str]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, args in RUNS.items():
            out = Path(tmp) / f"{name}.h5"
            subprocess.run([sys.executable, "-m", "hlstab", *args, "-o", str(out)], check=True)
            result[name] = digests(out)
    target = ROOT / "tests" / "data" / "reference-digests.json"
    target.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
