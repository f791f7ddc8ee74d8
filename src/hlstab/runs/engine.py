"""The one run engine: every long command (`hlstab sweep`, `hlstab atlas`, and any new one)
is a `PartsRun` handed to `run_with_parts`.

The contract for adding a command (as ``scipy.integrate.solve_ivp`` states what a new
method must provide).  A long run is described by a `PartsRun`:

* ``kind``: a short name (``"sweep"``, ``"atlas"``) for the parts store's manifest, the
  progress bar and the messages;
* ``digest``: the identity of the computation (a hash of the resolved config and every
  option that changes the bits); a resume must match it;
* ``chains``: the slice indices ``0 .. n-1`` cut into fixed chains, defined by the
  config alone (never by ``--jobs``, the backend or an interruption); a chain's
  slices run in order, each seeded by the one before, and chains are independent;
* ``compute(context, index, seed) -> (arrays, next_seed)``: the pure per-slice
  function, top-level (picklable), with ``context`` picklable; ``arrays`` (a
  ``dict`` of numpy arrays, the part) depends only on ``context``, ``index`` and
  ``seed`` -- which is what makes a resumed run and ``--jobs 1/2`` bit-identical;
* ``seed_of(arrays)``: the seed a finished part hands to the next slice of its chain
  (recomputed from the stored part when a run resumes mid-chain);
* ``assemble(tmp_path, load)``: writes the whole output to ``tmp_path`` from
  ``load(index) -> arrays`` (HDF5 writers wrap themselves in
  `hlstab.results.files.hdf5_image`, so a full disk is one line);
* ``unit``: the progress bar's unit;
* ``collect(index, arrays)`` (optional): receives each part this run computes as soon
  as it is saved, so that the output can be built while the workers compute
  (``assemble`` then loads only the parts of an earlier run; without it ``load`` serves
  this run's parts from memory);
* ``chain_seed(first_index, parts)`` (optional): the seed of a chain's first slice,
  computed in the driver when the chain is started (default: ``None``).  What it costs
  to compute may be kept as a *driver part* (indices outside the chains) through
  ``parts`` (`DriverParts`: ``get(i)``, ``put(i, arrays)``), so that a resumed run
  uses the same (the atlas keeps each slice's guideway fit so);
* ``estimate()`` (optional): the `hlstab.runs.budget.Estimate` of the run, checked
  before anything is started (memory, disk, time: `hlstab.runs.budget.check`).

`RunOptions` says how it runs: the `hlstab.runs.backends.Backend`, ``resume``,
``quiet``, ``source`` (the config's name for messages), ``notify`` (one-line notes)
and ``inputs`` (``{"the config file": path}``: outputs that must not be overwritten).

`run_with_parts` then does, for every command alike:

1. refuses an output that is one of the inputs (symbolic links followed), an output
   whose directory is missing or read-only, a name too long for the file system
   (`hlstab.results.files.check_output_path`), and work that would not fit
   (``estimate``) -- before any work starts;
2. holds the output's lock for the whole run (a second run on it is refused at once,
   naming the holder's PID), removes stale temporaries;
3. opens the parts store ``OUT.parts/`` (`hlstab.runs.store`): parts with checksums,
   verified on ``resume``; without ``resume`` an interrupted run's parts are discarded
   with a one-line note ("pass --resume to continue");
4. runs the slices still to do on the backend (`hlstab.runs.backends.execute`: worker
   processes with a parent watchdog, so that no worker outlives a killed run), saving
   each part as soon as it is finished, with the progress bar;
5. assembles the output through `hlstab.results.files.write_safely` (temporary file,
   rename; a full disk is `hlstab.results.files.DiskFull`, one line) and removes the
   store.

SIGINT and SIGTERM (inside `interruptible`, which the CLI enters for the whole command)
raise `hlstab.results.files.Interrupted` (a ``KeyboardInterrupt`` carrying the signal),
and a dead worker raises `hlstab.runs.backends.WorkerLost`: the finished parts stay in
the store for a resume (``hlstab.cli.app.long_run`` prints the one message for it, with
the quoted command to resume).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from numpy.typing import NDArray

from ..errors import UserError
from ..results.files import (
    DiskFull,
    Interrupted,
    check_not_input,
    check_output_path,
    disk_full,
    interruptible,
    output_lock,
    remove_stale_temporaries,
    write_safely,
)
from .backends import Backend, Compute, Deferred, Segment, execute, progress_bar
from .store import DamagedPart, PartsStore

__all__ = ["DriverParts", "Interrupted", "PartsRun", "RunOptions", "default_notify",
           "interruptible", "run_with_parts", "segments_to_do"]

Arrays = dict[str, NDArray]


def default_notify(message: str) -> None:
    """Tell the user something on stderr (one line)."""
    print(f"hlstab: {message}", file=sys.stderr)


class DriverParts:
    """The parts a run's driver computes itself (``chain_seed``): ``get(i)`` the stored
    arrays of part ``i`` (``None`` if not done), ``put(i, arrays)`` saves one."""

    def __init__(self, store: PartsStore, done: set[int]) -> None:
        self._store, self._done = store, done

    def get(self, i: int) -> Arrays | None:
        if i not in self._done:
            return None
        try:
            return self._store.load(i)
        except DamagedPart:
            self._done.discard(i)
            return None

    def put(self, i: int, arrays: Arrays) -> None:
        self._store.save(i, arrays)
        self._done.add(i)


@dataclass(frozen=True)
class PartsRun:
    """A resumable computation (see the module docstring: the contract)."""

    kind: str  # "sweep", "atlas": the store's manifest and the messages
    digest: str  # identity of the computation: a resume must match it
    chains: Sequence[Sequence[int]]
    compute: Compute
    context: Any
    seed_of: Callable[[Arrays], Any]
    assemble: Callable[[Path, Callable[[int], Arrays]], None]
    unit: str = "slice"  # progress bar unit
    collect: Callable[[int, Arrays], None] | None = None
    chain_seed: Callable[[int, DriverParts], Any] | None = None
    estimate: Callable[[], Any] | None = None


@dataclass(frozen=True)
class RunOptions:
    """How a `PartsRun` runs: the backend, resume, progress, the config's name for
    messages, where one-line notes go, and the inputs the output must not be."""

    backend: Backend = Backend()
    resume: bool = False
    quiet: bool = True
    source: str = "<config>"
    notify: Callable[[str], None] = default_notify
    inputs: Mapping[str, Path | str | None] | None = None


def segments_to_do(chains: Sequence[Sequence[int]], done: set[int],
                   seed_from: Callable[[int], Any],
                   first_seed: Callable[[int], Any] | None = None) -> list[Segment]:
    """For each chain, the slices from its first unfinished one, seeded by
    ``seed_from(previous index)`` or, at a chain's start, by ``first_seed(index)``
    evaluated when the chain starts (a `Deferred`; without it ``None``)."""
    out: list[Segment] = []
    for chain in chains:
        k = next((k for k, i in enumerate(chain) if i not in done), None)
        if k is None:
            continue
        if k:
            seed: Any = seed_from(chain[k - 1])
        elif first_seed is not None:
            seed = Deferred(first_seed, chain[0])
        else:
            seed = None
        out.append((list(chain[k:]), seed))
    return out


def run_with_parts(run: PartsRun, output: Path, options: RunOptions = RunOptions()) -> Path:
    """Compute ``run`` into ``output`` through the parts store (see the module docstring)."""
    output = check_output_path(Path(output))
    check_not_input(output, {k: None if v is None else Path(v)
                             for k, v in (options.inputs or {}).items()})
    if run.estimate is not None:
        run.estimate()
    with output_lock(output, run=True):  # this run writes it: write_safely passes
        remove_stale_temporaries(output)
        store = PartsStore(output, run.kind, run.digest)
        try:
            done = store.open(options.resume, options.source, options.notify)
            fresh = _compute(run, store, done, options)
            write_safely(output, lambda tmp: run.assemble(tmp, fresh.load))
            store.remove()
        except (OSError, RuntimeError, DiskFull) as exc:
            reason = exc.reason if isinstance(exc, DiskFull) else disk_full(exc)
            if reason is None:
                raise
            raise DiskFull(f"{output}: no space left on device ({reason}); the finished parts "
                           f"are kept in {store.dir}: free some space and resume", reason) from None
    return output


def _compute(run: PartsRun, store: PartsStore, done: set[int], options: RunOptions) -> _Fresh:
    """Run the slices still to do, saving each part; returns the parts of this run."""
    fresh = _Fresh(store)
    in_chains = {i for c in run.chains for i in c}
    driver = DriverParts(store, done)
    first_seed = None if run.chain_seed is None else (lambda i: run.chain_seed(i, driver))  # type: ignore[misc]
    todo = segments_to_do(run.chains, done, lambda i: run.seed_of(fresh.load(i)), first_seed)
    bar = progress_bar(len(in_chains), len(done & in_chains), options.quiet, unit=run.unit,
                       desc=run.kind)
    try:
        for i, arrays in execute(run.compute, run.context, todo, options.backend):
            store.save(i, arrays)
            if run.collect is not None:
                run.collect(i, arrays)
            else:
                fresh.arrays[i] = arrays
            if i not in done:
                done.add(i)
                bar.update(1)
    finally:
        bar.close()
    return fresh


class _Fresh:
    """The parts computed by this run, as saved (no need to read them back), and the store."""

    def __init__(self, store: PartsStore) -> None:
        self.store = store
        self.arrays: dict[int, Arrays] = {}

    def load(self, i: int) -> Arrays:
        if i in self.arrays:
            return self.arrays[i]
        try:
            return self.store.load(i)
        except DamagedPart as exc:
            raise UserError(f"{self.store.dir}: {exc} (changed while this run held the lock); "
                            "run again to recompute it") from None
