"""File safety for every output hlstab writes: atomic writes, one lock per output, stale
temporary files, and output-versus-input checks.

The rules (the sweep, the simulation and the atlas all follow them):

* **Atomic writes.**  A result is written to a hidden temporary file beside it,
  ``.NAME.<pid>.tmp``, and renamed over ``NAME`` only when complete
  (`atomic_output`); a failed or interrupted write leaves ``NAME`` as it was.
* **One writer per output.**  `output_lock` takes an exclusive
  ``fcntl.flock`` on the lock file ``.NAME.lock`` beside the output for the whole
  run (a resumed run included).  A second run on the same output fails at once
  with `OutputLocked`, whose one-line message names the PID of the run
  holding the lock.  The lock belongs to the open file description, so it is
  released by the kernel however the holder dies (SIGKILL included); the lock
  file holds the holder's PID and is removed on a clean release.
* **Stale temporaries.**  A killed run can leave ``.NAME.<pid>.tmp``;
  `remove_stale_temporaries` (called by the lock holder) removes those
  whose process no longer runs.
* **Outputs are never inputs.**  `check_not_input` refuses an output path
  that is the same file as an input (a config, a result to plot, the other
  output of the same command).

This module imports no physics (the plotting side uses it).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import signal
from collections.abc import Iterator
from pathlib import Path
from types import FrameType

from ..errors import UserError

__all__ = [
    "OutputLocked",
    "atomic_output",
    "check_not_input",
    "check_output_path",
    "lock_path",
    "output_lock",
    "pid_alive",
    "remove_stale_temporaries",
    "same_file",
    "sigterm_as_interrupt",
    "temporary_path",
]


class OutputLocked(UserError):
    """Another process holds the lock of the output (``pid``: its PID, 0 if unknown)."""

    def __init__(self, message: str, pid: int) -> None:
        super().__init__(message)
        self.pid = pid


def check_output_path(path: Path) -> Path:
    """Fail with a `UserError` if ``path`` cannot be written (missing directory...)."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{path}: is a directory, not a result file")
    if not path.parent.exists():
        raise UserError(f"{path}: directory {path.parent} does not exist")
    if not os.access(path.parent, os.W_OK):
        raise UserError(f"{path}: directory {path.parent} is not writable")
    return path


def temporary_path(path: Path) -> Path:
    """The hidden temporary file of this process for ``path``: ``.NAME.<pid>.tmp``."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


@contextlib.contextmanager
def atomic_output(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` on success.

    On any exception (``KeyboardInterrupt`` included) the temporary file is
    removed and ``path`` is untouched.
    """
    path = check_output_path(Path(path))
    tmp = temporary_path(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def pid_alive(pid: int) -> bool:
    """Whether a process with this PID exists (a zombie counts as alive)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Remove ``.NAME.<pid>.tmp`` files beside ``path`` left by processes that are gone
    (and this process's own); returns what was removed."""
    path = Path(path)
    pattern = re.compile(rf"^\.{re.escape(path.name)}\.(\d+)\.tmp$")
    removed = []
    with contextlib.suppress(OSError):
        for entry in path.parent.iterdir():
            match = pattern.match(entry.name)
            if not match:
                continue
            pid = int(match.group(1))
            if (pid == os.getpid() or not pid_alive(pid)) and not entry.is_dir():
                with contextlib.suppress(FileNotFoundError):
                    entry.unlink()
                    removed.append(entry)
    return removed


def lock_path(path: Path) -> Path:
    """The lock file of the output ``path``: ``.NAME.lock`` in its (resolved) directory,
    so that every spelling of the same output shares one lock."""
    path = Path(path)
    return path.parent.resolve() / f".{path.name}.lock"


def _read_pid(lock: Path) -> int:
    try:
        return int(lock.read_text().strip() or 0)
    except (OSError, ValueError):
        return 0


@contextlib.contextmanager
def output_lock(path: Path, what: str = "output") -> Iterator[Path]:
    """Hold the exclusive lock of the output ``path`` for the duration of the block.

    Fails at once with `OutputLocked` (one line naming the holder's PID) if
    another process holds it.  Yields the lock file's path.
    """
    lock = lock_path(path)
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise UserError(f"{path}: cannot create the lock file {lock} ({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            pid = _read_pid(lock)
            holder = f"PID {pid}" if pid else "PID unknown"
            raise OutputLocked(
                f"{path}: another hlstab run ({holder}) is writing this {what}; wait for it to "
                f"finish or write to another file", pid) from None
        # the holder before us may have removed the file between our open and our lock
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield lock
    finally:
        with contextlib.suppress(FileNotFoundError):
            lock.unlink()
        os.close(fd)


def same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name the same file (existing or not)."""
    a, b = Path(a), Path(b)
    with contextlib.suppress(OSError):
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    return a.resolve() == b.resolve()


def check_not_input(output: Path, inputs: dict[str, Path | None]) -> None:
    """Refuse an ``output`` that is the same file as one of ``inputs``
    (``{"the config file": path, ...}``) with a one-line `UserError`."""
    for what, path in inputs.items():
        if path is not None and same_file(output, path):
            raise UserError(f"{output}: is {what} ({path}); choose another output file")


def _raise_keyboard_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block SIGTERM raises ``KeyboardInterrupt`` (so ``atomic_output`` and the
    parts store clean up as on Ctrl-C); the previous handler is restored afterwards."""
    try:
        previous = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
