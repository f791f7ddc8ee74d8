#!/usr/bin/env python3
"""Write tests/data/reference-fingerprints.json: fingerprints (tests/h5digest.py) of the
published chart set (`hlstab sweep`, built-in default) and of the published limit-cycle
run (`hlstab simulate configs/limit-cycle.toml`): exact digests of what cannot depend on
rounding, group sums and samples of the floats.

tests/test_reference_files.py recomputes both and compares them within the tolerances it
states, so a change that moves a result by more than a CPU's last bits can fails, on any
machine. Regenerate only for a change that is meant to alter stored results, and say so in
the commit message (with the largest change against the old reference).

Usage: python scripts/make_reference_fingerprints.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from h5digest import fingerprint  # noqa: E402

RUNS = {
    "chart-set": ["sweep", "--quiet"],
    "limit-cycle": ["simulate", str(ROOT / "configs" / "limit-cycle.toml")],
}


def main() -> None:
    result: dict[str, dict[str, object]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, args in RUNS.items():
            out = Path(tmp) / f"{name}.h5"
            subprocess.run([sys.executable, "-m", "hlstab", *args, "-o", str(out)], check=True)
            result[name] = fingerprint(out)
    target = ROOT / "tests" / "data" / "reference-fingerprints.json"
    runs = []  # one line per stored entry, so that a regeneration's diff names what changed
    for name in sorted(result):
        rows = [f"  {json.dumps(key)}: {json.dumps(value)}" for key, value in sorted(result[name].items())]
        runs.append(f" {json.dumps(name)}: {{\n" + ",\n".join(rows) + "\n }")
    target.write_text("{\n" + ",\n".join(runs) + "\n}\n")
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
