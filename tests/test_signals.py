"""Signals during a run (`hlstab.results.files.interruptible`): SIGINT raises `Interrupted`,
except while numba compiles (llvmlite calls back into Python through ctypes, where an
exception is ignored and LLVM goes on with a half-set buffer: a Ctrl-C into a fresh numba
cache once ended an atlas with a segmentation fault instead of exit 130); there the signal
is delivered again once the compiler has returned."""

from __future__ import annotations

import os
import signal
import time
from types import FrameType

import pytest

from hlstab.results import files
from hlstab.results.files import Interrupted, in_compiler, interruptible

#: a function whose code claims to be llvmlite's (as the object-cache callback is)
_FAKE = compile(
    "def callback(work):\n"
    "    import signal as _s\n"
    "    _s.raise_signal(_s.SIGINT)\n"
    "    return work()\n",
    os.path.join(os.sep, "site-packages", "llvmlite", "binding", "executionengine.py"), "exec")
_NS: dict[str, object] = {}
exec(_FAKE, _NS)  # a fixed snippet: the test's own fake compiler frame


def _frame_here() -> FrameType | None:
    import sys
    return sys._getframe()


def test_in_compiler_looks_at_the_callers() -> None:
    assert not in_compiler(_frame_here())
    seen: list[bool] = []

    def work() -> int:
        seen.append(in_compiler(_frame_here()))
        return 1

    callback = _NS["callback"]
    old = signal.signal(signal.SIGINT, lambda *_: None)
    try:
        assert callback(work) == 1  # type: ignore[operator]
    finally:
        signal.signal(signal.SIGINT, old)
    assert seen == [True]


def test_sigint_inside_the_compiler_is_delivered_after_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """Inside the fake compiler frame the handler does not raise (the callback returns its
    work), and the same signal arrives again and raises once outside it."""
    monkeypatch.setattr(files, "DEFER_SIGNAL", 0.02)
    done: list[str] = []
    callback = _NS["callback"]
    with pytest.raises(Interrupted) as info, interruptible():
        done.append(str(callback(lambda: "compiled")))  # type: ignore[operator]
        time.sleep(5.0)  # the deferred SIGINT interrupts this
        done.append("not interrupted")
    assert done == ["compiled"]
    assert info.value.signum == signal.SIGINT


def test_sigint_outside_the_compiler_raises_at_once() -> None:
    t0 = time.perf_counter()
    with pytest.raises(Interrupted), interruptible():
        signal.raise_signal(signal.SIGINT)
        time.sleep(5.0)
    assert time.perf_counter() - t0 < 1.0
