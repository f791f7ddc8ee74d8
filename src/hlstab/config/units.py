"""Unit parsing at the edge of the program.

Every physical value in a config may be a plain number (read as SI) or a string
with units (``"25e6 kN*m^2"``).  `to_si` turns either into a float in the
SI unit the field expects; nothing inside the physics ever sees a unit again.
"""

from __future__ import annotations

import functools
import math
import re
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pint

__all__ = ["UnitError", "registry", "to_si", "format_quantity"]


class UnitError(ValueError):
    """A value whose unit is unknown or of the wrong dimension."""


@functools.cache
def registry() -> pint.UnitRegistry:
    """The one unit registry of the program (imported and created on first use: pint is
    slow to load, and a plain number in a config never needs it)."""
    import pint

    return pint.UnitRegistry(autoconvert_offset_to_baseunit=True)


#: a number: a decimal literal, optionally times a power of ten (``2*10**3``, ``10^-3``)
_NUMBER = re.compile(
    r"\s*(?:(?P<ten>[+-]?10)\s*(?:\*\*|\^)\s*(?P<exp2>[+-]?\d{1,4})"
    r"|(?P<mant>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"(?:\s*\*\s*10\s*(?:\*\*|\^)\s*(?P<exp1>[+-]?\d{1,4}))?)"
)
#: the tokens of a unit expression: names, products, quotients, small integer powers, brackets
_TOKEN = re.compile(r"\s*(?:(?P<name>[^\W\d]\w*)|(?P<pow>\*\*|\^)|(?P<op>[*/])|(?P<paren>[()])"
                    r"|(?P<int>[+-]?\d+))")
_MAX_POWER = 12
_MAX_TEXT = 200


def _number(match: re.Match[str]) -> float:
    """The value of a `_NUMBER` match (``OverflowError`` beyond the float range)."""
    if match.group("ten") is not None:
        sign = -1.0 if match.group("ten").startswith("-") else 1.0
        mantissa, exponent = sign, int(match.group("exp2"))
    else:
        mantissa, exponent = float(match.group("mant")), int(match.group("exp1") or 0)
    if not math.isfinite(mantissa) or abs(exponent) > 400:
        raise OverflowError("beyond the range of a float")
    try:
        value = mantissa * 10.0**exponent
    except OverflowError:
        value = math.inf
    if not math.isfinite(value):
        raise OverflowError("beyond the range of a float")
    return value


def _check_unit_expression(text: str) -> None:
    """Refuse anything but names joined by ``*``, ``/``, spaces and brackets with small
    integer powers (``kN*m^2``, ``N*s/m^2``, ``V/(m*s)``): no arithmetic on numbers, so no
    power towers and nothing that takes pint long to evaluate."""
    pos, previous, depth = 0, "start", 0
    while pos < len(text):
        match = _TOKEN.match(text, pos)
        if match is None or match.end() == pos:
            if text[pos:].strip() == "":
                break
            raise ValueError(f"unexpected {text[pos:].strip()[:12]!r} in the unit")
        kind = match.lastgroup or ""
        token = match.group(kind)
        if kind == "int":
            if previous != "pow":
                raise ValueError("a number inside the unit (write powers as m^2)")
            if abs(int(token)) > _MAX_POWER:
                raise ValueError(f"power {token} too large (at most {_MAX_POWER})")
        elif kind == "pow" and previous == "start":
            raise ValueError("a number may be raised to a power only as 10**N")
        elif kind == "pow" and previous not in ("name", ")"):
            raise ValueError("a power must follow a unit name or a bracket")
        elif kind == "paren":
            depth += 1 if token == "(" else -1
            if depth < 0:
                raise ValueError("unbalanced brackets")
            kind = token
        previous = kind
        pos = match.end()
    if depth != 0:
        raise ValueError("unbalanced brackets")
    if previous == "pow":
        raise ValueError("a power needs an exponent")


def _parse(text: str, unit: str) -> tuple[float, str]:
    """``(number, unit expression)`` of ``text``; the number is read here, never by pint."""
    if len(text) > _MAX_TEXT:
        raise UnitError(f"expected a quantity in {unit}, got a text of {len(text)} characters")
    match = _NUMBER.match(text)
    rest = text[match.end():] if match else text
    try:
        number = _number(match) if match else 1.0
        _check_unit_expression(rest)
    except OverflowError as exc:
        raise UnitError(f"cannot read {text!r} as a quantity in {unit} (the number is {exc})") from None
    except ValueError as exc:
        raise UnitError(f"cannot read {text!r} as a quantity in {unit} ({exc})") from None
    if match is None and not rest.strip():
        raise UnitError(f"expected a quantity in {unit}, got {text!r}")
    return number, rest.strip()


def _string_to_si(value: str, unit: str) -> float:
    text = value.strip()
    if not text:
        raise UnitError(f"expected a quantity in {unit}, got an empty string")
    if text.lower().lstrip("+-") in ("nan", "inf", "infinity"):
        raise UnitError(f"expected a finite value in {unit}, got {value!r}")
    number, expression = _parse(text, unit)
    if expression.split(" ", 1)[0].lower().lstrip("+-") in ("nan", "inf", "infinity"):
        raise UnitError(f"expected a finite value in {unit}, got {value!r}")
    if not expression:  # a bare number in a string
        return number
    ureg = registry()
    try:
        quantity: Any = ureg.Quantity(number, expression)
    except Exception as exc:  # pint raises several unrelated types for bad text
        raise UnitError(f"cannot read {value!r} as a quantity in {unit} ({exc})") from None
    target = ureg.Quantity(1.0, unit)
    if quantity.dimensionality != target.dimensionality:
        found = "dimensionless" if quantity.dimensionless else str(quantity.dimensionality)
        raise UnitError(f"expected a quantity in {unit}, got {value!r} (dimension {found})")
    try:
        return float(quantity.to(unit).magnitude)
    except (ArithmeticError, ValueError) as exc:
        raise UnitError(f"cannot convert {value!r} to {unit} ({exc})") from None


def to_si(value: object, unit: str) -> float:
    """Convert ``value`` to a float in ``unit`` (an SI unit expression).

    ``value`` is a number (taken to be in ``unit`` already) or a string such as
    ``"20 kV/m"``, ``"2.5e10 N*m^2"`` or ``"2*10^3 kg"``.  The number is read
    here and the unit must be names with small integer powers (no arithmetic
    for pint to evaluate, so no power towers or overflow).  Raises
    `UnitError` with a message that names the expected unit and, for a
    wrong dimension, the dimension that was found.
    """
    if isinstance(value, bool):
        raise UnitError(f"expected a number or a quantity in {unit}, got a boolean")
    if isinstance(value, int | float):
        try:
            result = float(value)
        except OverflowError:  # an int beyond the float range
            raise UnitError(f"expected a finite value in {unit}, got an integer of "
                            f"{len(str(abs(value)))} digits") from None
    elif isinstance(value, str):
        result = _string_to_si(value, unit)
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
