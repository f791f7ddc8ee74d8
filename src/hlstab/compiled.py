"""Calling numba-compiled kernels so that Ctrl-C and SIGTERM stay interrupts.

A signal that arrives while a compiled kernel runs makes numba's dispatcher return with
the pending ``KeyboardInterrupt`` set, which Python reports as ``SystemError: ...
returned a result with an exception set``. The runs (sweep, atlas) end an interrupted run
with the resume hint only on ``KeyboardInterrupt``, so kernels are called inside
`interruptible`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

__all__ = ["interruptible"]


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Re-raise an interrupt that arrived inside compiled code as ``KeyboardInterrupt``."""
    try:
        yield
    except SystemError as exc:
        cause: BaseException | None = exc
        while isinstance(cause, SystemError):  # numba may nest one SystemError per frame
            cause = cause.__cause__ or cause.__context__
        if isinstance(cause, KeyboardInterrupt):  # the same one (SIGTERM's keeps its signal)
            raise cause.with_traceback(None) from None
        raise
