"""A small TOML writer for hlstab's own config tables (nested sections of scalars,
lists and inline tables); Python's standard library reads TOML but cannot write it."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["dumps"]


def _scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{escaped}"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_scalar(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_scalar(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _key(key: str) -> str:
    if key and all(c.isalnum() or c in "_-" for c in key):
        return key
    return _scalar(key)


def dumps(table: dict[str, Any]) -> str:
    """TOML text for ``table``: top-level dicts of dicts become ``[section]`` headers."""
    lines: list[str] = []
    for key, value in table.items():
        if not isinstance(value, dict):
            lines.append(f"{_key(key)} = {_scalar(value)}")
    for key, value in table.items():
        if isinstance(value, dict):
            if lines:
                lines.append("")
            lines.append(f"[{_key(key)}]")
            for k, v in value.items():
                lines.append(f"{_key(k)} = {_scalar(v)}")
    return "\n".join(lines) + "\n"
