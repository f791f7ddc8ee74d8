"""The resumable run: the orchestration shared by `hlstab sweep` and `hlstab atlas`.

A long run is described by

* ``chains``: the slices ``0 .. n-1`` cut into fixed chains (`.plan`); a
  chain's slices run in order, each seeded by the one before;
* ``compute(context, index, seed) -> (arrays, next_seed)``: the pure per-slice
  function (`.backends`), with ``context`` picklable;
* ``seed_of(arrays)``: the seed a finished part hands to the next slice of its
  chain (recomputed from the stored part when a run resumes mid-chain, so the
  seeds -- hence the bits -- never depend on where a run was interrupted);
* ``assemble(tmp_path, load)``: writes the output from ``load(index) -> arrays``;
* ``collect(index, arrays)`` (optional): receives each part this run computes as soon as
  it is saved, so that the output can be built while the workers compute (``assemble``
  then loads only the parts of an earlier run; without it ``load`` serves this run's parts
  from memory).

`run_with_parts` then holds the output's lock for the whole run, removes
stale temporaries, opens (or resumes) the parts store (`.store`), runs the
slices still to do on the backend, saving each part as soon as it is finished,
assembles the output atomically and removes the store.  Ctrl-C (and SIGTERM,
when the caller turns it into ``KeyboardInterrupt``) and a dead worker
(`WorkerLost`) leave the finished parts for a resume.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from numpy.typing import NDArray

from ..errors import UserError
from ..results.files import atomic_output, output_lock, remove_stale_temporaries
from .backends import Backend, Compute, Segment, execute, progress_bar
from .store import DamagedPart, PartsStore

__all__ = ["PartsRun", "RunOptions", "default_notify", "run_with_parts", "segments_to_do"]

Arrays = dict[str, NDArray]


def default_notify(message: str) -> None:
    """Tell the user something on stderr (one line)."""
    print(f"hlstab: {message}", file=sys.stderr)


@dataclass(frozen=True)
class PartsRun:
    """A resumable computation (see the module docstring)."""

    kind: str  # "sweep", "atlas": the store's manifest and the messages
    digest: str  # identity of the computation: a resume must match it
    chains: Sequence[Sequence[int]]
    compute: Compute
    context: Any
    seed_of: Callable[[Arrays], Any]
    assemble: Callable[[Path, Callable[[int], Arrays]], None]
    unit: str = "slice"  # progress bar unit
    collect: Callable[[int, Arrays], None] | None = None


@dataclass(frozen=True)
class RunOptions:
    """How a `PartsRun` runs: the backend, resume, progress, the config's name for
    messages, and where one-line notes go."""

    backend: Backend = Backend()
    resume: bool = False
    quiet: bool = True
    source: str = "<config>"
    notify: Callable[[str], None] = default_notify


def segments_to_do(chains: Sequence[Sequence[int]], done: set[int],
                   seed_from: Callable[[int], Any]) -> list[Segment]:
    """For each chain, the slices from its first unfinished one, seeded by
    ``seed_from(previous index)`` (``None`` at a chain's start)."""
    out: list[Segment] = []
    for chain in chains:
        k = next((k for k, i in enumerate(chain) if i not in done), None)
        if k is not None:
            out.append((list(chain[k:]), None if k == 0 else seed_from(chain[k - 1])))
    return out


def run_with_parts(run: PartsRun, output: Path, options: RunOptions = RunOptions()) -> Path:
    """Compute ``run`` into ``output`` through the parts store (see the module docstring)."""
    output = Path(output)
    with output_lock(output):
        remove_stale_temporaries(output)
        store = PartsStore(output, run.kind, run.digest)
        done = store.open(options.resume, options.source, options.notify)

        fresh: dict[int, Arrays] = {}  # the parts computed by this run, as saved

        def load(i: int) -> Arrays:
            if i in fresh:  # the same arrays the part holds: no need to read them back
                return fresh[i]
            try:
                return store.load(i)
            except DamagedPart as exc:
                raise UserError(f"{store.dir}: {exc} (changed while this run held the lock); "
                                "run again to recompute it") from None

        n = sum(len(c) for c in run.chains)
        todo = segments_to_do(run.chains, done, lambda i: run.seed_of(load(i)))
        bar = progress_bar(n, len(done), options.quiet, unit=run.unit, desc=run.kind)
        try:
            for i, arrays in execute(run.compute, run.context, todo, options.backend):
                store.save(i, arrays)
                if run.collect is not None:
                    run.collect(i, arrays)
                else:
                    fresh[i] = arrays
                if i not in done:
                    done.add(i)
                    bar.update(1)
        finally:
            bar.close()
        with atomic_output(output) as tmp:
            run.assemble(tmp, load)
        store.remove()
    return output
