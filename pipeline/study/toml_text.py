"""Write TOML: the small subset that resolved study files use (tables, arrays of tables,
strings, numbers, booleans, inline arrays). The standard library only reads TOML."""

from __future__ import annotations

import json
import math
from typing import Any


def dumps(doc: dict[str, Any]) -> str:
    """TOML text of `doc`: top-level tables, arrays of tables, and one level of sub-tables in
    each. Key order is kept, so equal documents give equal text (the study hash relies on it)."""
    out: list[str] = []
    for name, value in doc.items():
        for table in value if isinstance(value, list) else [value]:
            header = f"[[{name}]]" if isinstance(value, list) else f"[{name}]"
            _table(out, header, name, table)
    return "\n".join(out).strip() + "\n"


def _table(out: list[str], header: str, name: str, table: dict[str, Any]) -> None:
    out.append(header)
    subtables = {k: v for k, v in table.items() if isinstance(v, dict)}
    out.extend(f"{_key(k)} = {_value(v)}" for k, v in table.items() if k not in subtables)
    out.append("")
    for key, sub in subtables.items():
        out.append(f"[{name}.{_key(key)}]")
        out.extend(f"{_key(k)} = {_value(v)}" for k, v in sub.items())
        out.append("")


def _key(key: str) -> str:
    bare = key and all(c.isascii() and (c.isalnum() or c in "-_") for c in key)
    return key if bare else json.dumps(key)


def _value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")
