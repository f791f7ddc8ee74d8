"""File safety for every output hlstab writes: atomic writes, one lock per output, stale
temporary files, output-versus-input checks, a full disk and overlong names.

**Every writer goes through `write_safely`** (result files, CSV tables, charts, the
long runs of `hlstab.runs.engine`)::

    write_safely(path, write, inputs={"the config file": cfg_path})

checks the path (`check_output_path`: a directory, a missing or read-only directory, a
name too long for the file system), refuses an output that is one of ``inputs``
(`check_not_input`, symbolic links followed), takes the output's lock (`output_lock`), removes stale
temporaries, calls ``write(tmp)`` on a temporary file beside the output and renames it
over the output.  A run that writes its own output holds the lock with
``output_lock(path, run=True)`` for its whole length; its writers then pass.  A full
disk (or a file-size limit) becomes `DiskFull`, one line
``PATH: no space left on device (...)``, with no partial file left.  HDF5 writers wrap
their ``write`` in `hdf5_image`: the file is built in memory and written with plain
I/O, so a failing disk never reaches the HDF5 library (which otherwise crashes the
interpreter on a failed close).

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
import errno
import fcntl
import io
import os
import re
import signal
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from types import FrameType
from typing import Any

from ..errors import UserError

__all__ = [
    "DiskFull",
    "Interrupted",
    "OutputLocked",
    "atomic_output",
    "check_not_input",
    "check_output_path",
    "lock_path",
    "output_lock",
    "pid_alive",
    "remove_stale_temporaries",
    "same_file",
    "shown",
    "sigterm_as_interrupt",
    "temporary_path",
    "disk_full",
    "hdf5_image",
    "interruptible",
    "write_safely",
]

#: bytes the hidden files beside an output add to its name (``.NAME.<pid>.tmp``,
#: ``.NAME.lock``, ``NAME.parts``): an output name may use the rest of ``NAME_MAX``
NAME_RESERVE = 16
#: errno values of a full disk, a quota and a file-size limit
DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})


class OutputLocked(UserError):
    """Another process holds the lock of the output (``pid``: its PID, 0 if unknown)."""

    def __init__(self, message: str, pid: int) -> None:
        super().__init__(message)
        self.pid = pid


class DiskFull(UserError):
    """The disk (or a quota, or the process's file-size limit) has no room for the output;
    ``reason``: the system's words (``No space left on device``, ``File too large``)."""

    def __init__(self, message: str, reason: str = "") -> None:
        super().__init__(message)
        self.reason = reason


def disk_full(exc: BaseException) -> str | None:
    """The reason (one line) if ``exc`` says the disk is full, else ``None``; HDF5's errors
    name the errno only in their text (``errno = 28``)."""
    code = getattr(exc, "errno", None)
    if isinstance(exc, OSError) and code in DISK_FULL_ERRNOS:
        return os.strerror(code)
    if isinstance(exc, OSError | RuntimeError):
        found = re.search(r"errno = (\d+)", str(exc))
        if found and int(found.group(1)) in DISK_FULL_ERRNOS:
            return os.strerror(int(found.group(1)))
    return None


def name_max(directory: Path) -> int:
    """The longest file name (bytes) the file system of ``directory`` takes."""
    with contextlib.suppress(OSError, ValueError):
        return int(os.pathconf(directory, "PC_NAME_MAX"))
    return 255


def shown(path: Path | str) -> str:
    """``path`` for a one-line message (an overlong one shortened in the middle)."""
    text = str(path)
    return text if len(text) <= 120 else f"{text[:60]}...{text[-40:]}"


def check_output_path(path: Path) -> Path:
    """Fail with a `UserError` if ``path`` cannot be written (a directory, a missing or
    read-only directory, a name or path too long for the file system)."""
    path = Path(path)
    size = len(os.fsencode(path.name))
    try:
        limit = name_max(path.parent if path.parent.exists() else Path("."))
        if size > limit - NAME_RESERVE:
            raise UserError(f"{shown(path)}: file name of {size} bytes is too long (at most "
                            f"{limit - NAME_RESERVE} here: the file system takes {limit} and hlstab "
                            "adds its temporary and lock files beside it)")
        full = len(os.fsencode(str(path.absolute()))) + NAME_RESERVE
        if full >= 4096:
            raise UserError(f"{shown(path)}: path of {full} bytes is too long for the file system")
        if path.is_dir():
            raise UserError(f"{path}: is a directory, not a result file")
        if not path.parent.exists():
            raise UserError(f"{path}: directory {path.parent} does not exist")
    except OSError as exc:  # ENAMETOOLONG from a directory component, ELOOP...
        raise UserError(f"{shown(path)}: cannot be used as an output ({exc.strerror})") from None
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
    except (OSError, RuntimeError) as exc:
        reason = disk_full(exc)
        if reason is None:
            raise
        raise DiskFull(f"{path}: no space left on device ({reason}); nothing was written, "
                       "free some space and run again", reason) from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def hdf5_image(fill: Callable[[Any], None]) -> Callable[[Path], None]:
    """A ``write`` for `write_safely` from ``fill(target)``, which writes an HDF5 file with
    ``h5py.File(target, "w")``: the file is built in memory (``target`` is a
    ``BytesIO``) and written to the temporary path with plain I/O, so that a full disk
    is an ordinary ``OSError`` (HDF5 itself crashes on a failed close)."""

    def write(tmp: Path) -> None:
        buf = io.BytesIO()
        fill(buf)
        with open(tmp, "wb") as f:
            f.write(buf.getbuffer())

    return write


def write_safely(path: Path | str, write: Callable[[Path], object], *,
                 inputs: Mapping[str, Path | str | None] | None = None,
                 what: str = "output") -> Path:
    """Write an output the one safe way (see the module docstring): ``write(tmp)``
    writes the whole file to the temporary path ``tmp``; the rest -- checks, lock,
    rename, clean-up, one-line errors -- is done here.  Returns ``path``."""
    path = check_output_path(Path(path))
    check_not_input(path, {k: None if v is None else Path(v) for k, v in (inputs or {}).items()})
    with output_lock(path, what):
        remove_stale_temporaries(path)
        with sigterm_as_interrupt(), atomic_output(path) as tmp:
            write(tmp)
    return path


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


#: the locks this process holds for a run that writes its own output (`output_lock` with
#: ``run=True``): lock file -> (pid, depth)
_HELD: dict[Path, tuple[int, int]] = {}


@contextlib.contextmanager
def output_lock(path: Path, what: str = "output", run: bool = False) -> Iterator[Path]:
    """Hold the exclusive lock of the output ``path`` for the duration of the block.

    Fails at once with `OutputLocked` (one line naming the holder's PID) if
    another process -- or another block of this one -- holds it.  With ``run=True`` the
    block is a run that writes the output itself: within it, the writers of this output
    (`write_safely`, nested `output_lock`) pass instead of being refused.  Yields the
    lock file's path.
    """
    lock = lock_path(path)
    held = _HELD.get(lock)
    if held is not None and held[0] == os.getpid():
        _HELD[lock] = (held[0], held[1] + 1)
        try:
            yield lock
        finally:
            _HELD[lock] = held
        return
    with _exclusive(lock, path, what):
        if run:
            _HELD[lock] = (os.getpid(), 1)
        try:
            yield lock
        finally:
            _HELD.pop(lock, None)


@contextlib.contextmanager
def _exclusive(lock: Path, path: Path, what: str) -> Iterator[None]:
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
        with contextlib.suppress(OSError):  # a full disk: the lock holds, without the PID
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        yield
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


class Interrupted(KeyboardInterrupt):
    """SIGINT (Ctrl-C) or SIGTERM (``kill``, a batch scheduler's time limit) during a run;
    ``signum`` says which (the CLI exits with ``128 + signum``: 130, 143)."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


#: packages whose frames must not be unwound by a signal: numba compiles through llvmlite's
#: ctypes callbacks, where an exception is "ignored" and LLVM goes on with a half-set
#: buffer (a SIGINT in a fresh numba cache ended a run with a segmentation fault, not 130)
_COMPILER_DIRS = (f"{os.sep}llvmlite{os.sep}", f"{os.sep}numba{os.sep}")
#: seconds after which a signal deferred out of the compiler is delivered again
DEFER_SIGNAL = 0.05


def in_compiler(frame: FrameType | None) -> bool:
    """Whether ``frame`` or a caller of it runs numba's or llvmlite's code."""
    while frame is not None:
        if any(d in frame.f_code.co_filename for d in _COMPILER_DIRS):
            return True
        frame = frame.f_back
    return False


#: the first signal received inside the innermost `interruptible` block (None: none yet)
_received: int | None = None


def interrupt_received() -> int | None:
    """The first signal received inside the current `interruptible` block (None: none).
    A worker pool that breaks after one was received broke because of it (a Ctrl-C in a
    terminal reaches the workers too, and they may die before this process's handler
    runs): the run was interrupted, not a worker lost."""
    return _received


def _raise_interrupted(signum: int, frame: FrameType | None) -> None:
    """Raise `Interrupted`, unless the signal came in while numba compiles: then the same
    signal is sent again `DEFER_SIGNAL` seconds later (a timer thread), until it lands
    outside the compiler (a compile takes seconds at most)."""
    global _received
    if _received is None:  # a deferred signal comes back: it is still the first
        _received = int(signum)
    if in_compiler(frame):
        import threading

        timer = threading.Timer(DEFER_SIGNAL, os.kill, (os.getpid(), signum))
        timer.daemon = True
        timer.start()
        return
    raise Interrupted(signum)


@contextlib.contextmanager
def interruptible(signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[None]:
    """Within the block each of ``signals`` raises `Interrupted` (so that temporary files,
    the parts store and the workers are cleaned up as on Ctrl-C); the previous handlers
    are restored afterwards.  Outside the main thread signals are left alone."""
    previous: dict[int, Any] = {}
    global _received
    outer, _received = _received, None
    try:
        for sig in signals:
            previous[sig] = signal.signal(sig, _raise_interrupted)
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        _received = outer  # the enclosing block's (an inner one's ended with it)


def sigterm_as_interrupt() -> contextlib.AbstractContextManager[None]:
    """Within the block SIGTERM raises `Interrupted` (a ``KeyboardInterrupt``), so that
    ``atomic_output`` and the parts store clean up as on Ctrl-C."""
    return interruptible((signal.SIGTERM,))
