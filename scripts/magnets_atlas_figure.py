"""The figure of docs/magnets-simulation.md "Atlas with several magnets": the outcome map of
two magnet modules 12.5 m apart at 1.3 c_cr beside the single magnet's on the same grid.

    python scripts/magnets_atlas_figure.py [--jobs 2] [--out docs/figures/magnets]

Writes ``atlas-two-modules.png`` and ``atlas-one-magnet.png`` (and prints each atlas's
summary and wall time).  The two-magnet atlas takes minutes (one whole run of the N-magnet
fast solver per point); the single magnet's seconds.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import tomllib
from pathlib import Path

from hlstab.config.schema import config_from_dict
from hlstab.results.atlas import AtlasResult
from hlstab.runs.atlas import run_atlas

GRID = """
[simulation]
gap_offset = "1 mm"

[atlas]
v_ratio = 1.3
Kp = { start = "5 kV/m", stop = "60 kV/m", num = 12 }
Kd = { start = "5 kV*s/m", stop = "100 kV*s/m", num = 12 }
duration = "2 s"
"""

PAIR = """
[vehicle]
magnets = ["-6.25 m", "6.25 m"]
body = "modules"
""" + GRID


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("docs/figures/magnets"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name, text in (("atlas-one-magnet", GRID), ("atlas-two-modules", PAIR)):
            start = time.perf_counter()
            path = run_atlas(config_from_dict(tomllib.loads(text)), Path(tmp) / f"{name}.h5",
                             jobs=args.jobs, quiet=False)
            wall = time.perf_counter() - start
            res = AtlasResult.from_hdf5(path)
            res.plot(args.out / f"{name}.png")
            print(f"{name}: {wall:.0f} s wall; {res.summary()}; fit {res.fits}")


if __name__ == "__main__":
    main()
