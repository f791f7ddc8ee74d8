"""The config reference (README and docs): every key with its SI unit, default, valid range
and meaning, generated from the schema and the parameter table."""

from __future__ import annotations

from typing import Any

from pydantic.fields import FieldInfo

from .grids import GridAxis
from .parameters import V_RATIO_RANGE, parameter
from .schema import SWEEPABLE, Config

__all__ = ["reference_table"]


def _format_default(value: Any) -> str:
    if value is None:
        return "none"
    if isinstance(value, GridAxis):
        tab = value.table()
        if isinstance(tab, dict):
            inner = ", ".join(f"{k} = {_format_default(v)}" for k, v in tab.items())
            return "{ " + inner + " }"
        return str(tab)
    if isinstance(value, tuple):  # a list of quantities ([vehicle] magnets)
        return "[" + ", ".join(_format_default(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, str):
        return f'"{value}"'
    return str(value)


def _row_of(section: str, name: str) -> Any:
    if section == "sweep":
        if name == "v_ratio":
            return None
        owner = {"Kp": "control", "Kd": "control", "k_c": "suspension", "c_c": "suspension"}
        where = owner.get(name) or SWEEPABLE.get(name)
        return parameter(where, name) if where else None
    try:
        return parameter(section, name)
    except KeyError:
        return None


def _bounds(info: FieldInfo) -> str:
    parts = []
    for item in info.metadata:
        for attr, sign in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
            value = getattr(item, attr, None)
            if value is not None:
                parts.append(f"{sign} {value:g}" if isinstance(value, float) else f"{sign} {value}")
    return ", ".join(parts)


def _valid(section: str, name: str, info: FieldInfo) -> str:
    row = _row_of(section, name)
    if row is not None:
        return row.valid.text(row.unit).replace("between ", "").replace(" and ", " .. ")
    if name == "v_ratio":
        return V_RATIO_RANGE.text("").replace("between ", "").replace(" and ", " .. ")
    return _bounds(info) or "-"


def reference_table() -> str:
    """The config reference as a Markdown table (key, SI unit, default, valid range, meaning)."""
    rows = ["| key | unit (SI) | default | valid | meaning |", "| --- | --- | --- | --- | --- |"]
    defaults = Config()
    for section in Config.model_fields:
        model = getattr(defaults, section)
        for name, info in type(model).model_fields.items():
            extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
            unit = str(extra.get("unit", "")) or "-"
            desc = (info.description or "").replace("|", "\\|")
            valid = _valid(section, name, info).replace("|", "\\|")
            default = _format_default(getattr(model, name))
            rows.append(f"| `[{section}] {name}` | {unit} | `{default}` | {valid} | {desc} |")
    return "\n".join(rows)
