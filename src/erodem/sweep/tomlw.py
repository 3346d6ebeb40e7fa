"""A small TOML writer for scenario documents (the standard library only reads TOML).

Each expanded sweep scenario is written as ``runs/<point>-<seed>/scenario.toml`` so that a
run folder is self-describing and can be rerun with ``erodem run``. Scenario documents
hold tables, scalars and lists (of numbers or of inline tables), which is all this
writer covers; ``tomllib.loads(dumps(doc)) == doc`` for such documents.
"""

from __future__ import annotations

import json
import math
import re

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def dumps(doc: dict) -> str:
    """TOML text of ``doc``: scalars and lists first, then one ``[table]`` per sub-table."""
    lines: list[str] = []
    _table(doc, (), lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _table(table: dict, prefix: tuple, lines: list[str]) -> None:
    plain = {k: v for k, v in table.items() if not isinstance(v, dict)}
    nested = {k: v for k, v in table.items() if isinstance(v, dict)}
    if prefix and (plain or not nested):
        lines.append("")
        lines.append("[" + ".".join(_key(k) for k in prefix) + "]")
    for k, v in plain.items():
        if v is None:
            continue
        lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in nested.items():
        _table(v, prefix + (k,), lines)


def _key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k)


def _value(v) -> str:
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
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items() if x is not None) + " }"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")
