"""hlstab.compiled.interruptible: an interrupt inside a numba kernel (reported by Python
as nested SystemErrors caused by the KeyboardInterrupt) stays a KeyboardInterrupt."""

from __future__ import annotations

import pytest

from hlstab.compiled import interruptible


def _nested_system_error() -> None:
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise SystemError("returned a result with an exception set") from ki
    except SystemError as inner:
        raise SystemError("returned a result with an exception set") from inner


def test_interrupt_inside_compiled_code_is_a_keyboard_interrupt() -> None:
    with pytest.raises(KeyboardInterrupt), interruptible():
        _nested_system_error()


def test_other_system_errors_pass_through() -> None:
    with pytest.raises(SystemError), interruptible():
        raise SystemError("something else")
