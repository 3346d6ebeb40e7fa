"""Reading TOML files with errors that name the file, and writing scenario documents.

The standard library reads TOML only; :func:`dumps` writes what a resolved scenario
holds (tables, scalars, lists of scalars or of inline tables), such that
``tomllib.loads(dumps(doc)) == doc``.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

_BARE = re.compile(r"[A-Za-z0-9_-]+")


def read_toml(path: str | Path, error: type[Exception] = ValueError) -> dict:
    """Parse ``path``; an unreadable file or bad TOML raises ``error`` naming the file."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise error(f"cannot read scenario {path}: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path} is not valid TOML: {exc}") from exc


def dumps(doc: dict) -> str:
    """TOML text of ``doc``: each table's values, then its sub-tables as ``[a.b]`` headers."""
    out: list[str] = []
    pending = [((), doc)]
    while pending:
        path, table = pending.pop(0)
        values = [(k, v) for k, v in table.items() if not isinstance(v, dict) and v is not None]
        subtables = [(path + (k,), v) for k, v in table.items() if isinstance(v, dict)]
        if path and (values or not subtables):
            out.append(f"\n[{'.'.join(_key(p) for p in path)}]")
        out += [f"{_key(k)} = {_literal(v)}" for k, v in values]
        pending[:0] = subtables  # depth first, in document order
    return "\n".join(out).lstrip("\n") + "\n"


def _key(key: str) -> str:
    return key if _BARE.fullmatch(key) else json.dumps(key)


def _literal(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_literal(x) for x in v) + "]"
    if isinstance(v, dict):
        items = ", ".join(f"{_key(k)} = {_literal(x)}" for k, x in v.items() if x is not None)
        return "{ " + items + " }"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")
