"""A small TOML writer for resolved configs (the standard library only reads TOML)."""

from __future__ import annotations

import math
from typing import Any


def value(v: Any) -> str:
    """One TOML value, as it would appear after `key = `."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        escaped = v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{escaped}"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
    if v is None:
        raise ValueError("TOML has no null value")
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def dumps(document: dict[str, Any]) -> str:
    """Top-level scalars first, then one ``[section]`` per table; ``None`` values are left out."""
    lines = [
        f"{k} = {value(v)}"
        for k, v in document.items()
        if not isinstance(v, dict) and v is not None
    ]
    for section, table in document.items():
        if isinstance(table, dict):
            lines.append("")
            lines.append(f"[{section}]")
            lines.extend(f"{k} = {value(v)}" for k, v in table.items() if v is not None)
    return "\n".join(lines) + "\n"
