"""Unit parsing at the edge of the program.

Every physical value in a config may be a plain number (read as SI) or a string
with units (``"25e6 kN*m^2"``).  :func:`to_si` turns either into a float in the
SI unit the field expects; nothing inside the physics ever sees a unit again.
"""

from __future__ import annotations

import functools
import math

import pint

__all__ = ["UnitError", "registry", "to_si", "format_quantity"]


class UnitError(ValueError):
    """A value whose unit is unknown or of the wrong dimension."""


@functools.cache
def registry() -> pint.UnitRegistry:
    """The one unit registry of the program (created on first use: pint is slow to load)."""
    return pint.UnitRegistry(autoconvert_offset_to_baseunit=True)


def to_si(value: object, unit: str) -> float:
    """Convert ``value`` to a float in ``unit`` (an SI unit expression).

    ``value`` is a number (taken to be in ``unit`` already) or a string such as
    ``"20 kV/m"``.  Raises :class:`UnitError` with a message that names the
    expected unit and, for a wrong dimension, the dimension that was found.
    """
    if isinstance(value, bool):
        raise UnitError(f"expected a number or a quantity in {unit}, got a boolean")
    if isinstance(value, int | float):
        result = float(value)
    elif isinstance(value, str):
        text = value.strip()
        if not text:
            raise UnitError(f"expected a quantity in {unit}, got an empty string")
        ureg = registry()
        try:
            quantity: pint.Quantity | float = ureg.Quantity(text)
        except Exception as exc:  # pint raises several unrelated types for bad text
            raise UnitError(f"cannot read {value!r} as a quantity in {unit} ({exc})") from None
        if not isinstance(quantity, pint.Quantity):  # a bare number in a string
            result = float(quantity)
        else:
            target = ureg.Quantity(1.0, unit)
            if quantity.dimensionality != target.dimensionality:
                found = "dimensionless" if quantity.dimensionless else str(quantity.dimensionality)
                raise UnitError(
                    f"expected a quantity in {unit}, got {value!r} (dimension {found})"
                )
            result = float(quantity.to(unit).magnitude)
    else:
        raise UnitError(
            f"expected a number or a quantity in {unit}, got {type(value).__name__} {value!r}"
        )
    if not math.isfinite(result):
        raise UnitError(f"expected a finite value in {unit}, got {value!r}")
    return result


def format_quantity(value: float, unit: str, digits: int = 6) -> str:
    """``value`` (in ``unit``) as a short human-readable string."""
    return f"{value:.{digits}g} {unit}"
