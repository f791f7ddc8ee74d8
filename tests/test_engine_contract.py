"""The written contract of `hlstab.runs.engine` on a toy run (no physics): chains seeded in
order, a chain's first seed made in the driver when the chain starts and kept as a driver
part for a resume, the same bits for every backend and after an interruption, the output
written through `write_safely` (inputs refused), the estimate checked before anything.

The reference is arithmetic: part ``i`` of the toy run holds ``seed + i``, so every value
is known in closed form."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from hlstab.errors import UserError
from hlstab.runs.backends import Backend
from hlstab.runs.engine import DriverParts, PartsRun, RunOptions, run_with_parts
from hlstab.runs.store import parts_dir

CHAINS = [[0, 1, 2], [3, 4], [5]]
FIRST = {0: 100.0, 3: 200.0, 5: 300.0}  # the first seed of each chain (by its first index)


def toy_compute(context: float, i: int, seed: float) -> tuple[dict[str, NDArray], float]:
    value = seed + i + context
    return {"value": np.array([value])}, value


class Interrupt(Exception):
    pass


def toy_run(log: list[int], stop_after: int | None = None) -> PartsRun:
    """``log`` records the driver's first-seed computations; ``stop_after``: raise after that
    many parts were collected (an interruption)."""
    collected: list[int] = []

    def chain_seed(first: int, parts: DriverParts) -> float:
        stored = parts.get(1000 + first)
        if stored is None:
            log.append(first)
            parts.put(1000 + first, {"seed": np.array(FIRST[first])})
            return FIRST[first]
        return float(stored["seed"])

    def collect(i: int, arrays: dict[str, NDArray]) -> None:
        collected.append(i)
        if stop_after is not None and len(collected) >= stop_after:
            raise Interrupt

    def assemble(tmp: Path, load: Callable[[int], dict[str, NDArray]]) -> None:
        values = [float(load(i)["value"][0]) for i in range(6)]
        seeds = [float(load(1000 + c[0])["seed"]) for c in CHAINS]
        tmp.write_text(" ".join(f"{v:.17g}" for v in values + seeds))

    return PartsRun("toy", "digest-1", CHAINS, toy_compute, 0.5,
                    lambda arrays: float(arrays["value"][0]), assemble, "part", collect,
                    chain_seed=chain_seed)


def expected() -> str:
    values = []
    for chain in CHAINS:
        seed = FIRST[chain[0]]
        for i in chain:
            seed = seed + i + 0.5
            values.append(seed)
    return " ".join(f"{v:.17g}" for v in values + [100.0, 200.0, 300.0])


@pytest.mark.parametrize("backend", [Backend(), Backend("threads", 2), Backend("loky", 2)])
def test_a_toy_run_gives_the_closed_form_on_every_backend(tmp_path: Path, backend: Backend) -> None:
    log: list[int] = []
    out = run_with_parts(toy_run(log), tmp_path / "toy.txt", RunOptions(backend))
    assert out.read_text() == expected()
    assert sorted(log) == [0, 3, 5]  # each chain's first seed made once, in the driver
    assert not parts_dir(out).exists()


def test_an_interrupted_toy_run_resumes_to_the_same_bits_with_its_driver_parts(
        tmp_path: Path) -> None:
    out = tmp_path / "toy.txt"
    log: list[int] = []
    with pytest.raises(Interrupt):
        run_with_parts(toy_run(log, stop_after=2), out)
    assert not out.exists() and parts_dir(out).is_dir()
    first_log = list(log)
    notes: list[str] = []
    run_with_parts(toy_run(log), out, RunOptions(resume=True, notify=notes.append))
    assert out.read_text() == expected()
    # the chains the interrupted run had started kept their stored first seeds
    assert log[: len(first_log)] == first_log
    assert sorted(set(log)) == [0, 3, 5] and len(log) == 3
    assert notes == []


def test_a_fresh_run_over_interrupted_parts_says_it_discards_them(tmp_path: Path) -> None:
    out = tmp_path / "toy.txt"
    with pytest.raises(Interrupt):
        run_with_parts(toy_run([], stop_after=2), out)
    notes: list[str] = []
    run_with_parts(toy_run([]), out, RunOptions(notify=notes.append))
    assert len(notes) == 1 and "discarding" in notes[0] and "pass --resume" in notes[0]
    assert out.read_text() == expected()


def test_the_output_must_not_be_an_input_and_the_estimate_comes_first(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("x")
    with pytest.raises(UserError, match="config file"):
        run_with_parts(toy_run([]), cfg, RunOptions(inputs={"the config file": cfg}))
    assert cfg.read_text() == "x" and not parts_dir(cfg).exists()

    def refuse() -> Any:
        raise UserError("too big")

    base = toy_run([])
    big = PartsRun(base.kind, base.digest, base.chains, base.compute, base.context, base.seed_of,
                   base.assemble, estimate=refuse)
    with pytest.raises(UserError, match="too big"):
        run_with_parts(big, tmp_path / "big.txt")
    assert not parts_dir(tmp_path / "big.txt").exists()
