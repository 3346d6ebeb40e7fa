"""Dotted scenario keys: parsing, checking against the scenario model, applying overrides.

A sweep names scenario keys as dotted paths, exactly as the scenario file nests them::

    "sample.porosity"                    # [sample] porosity
    "dem.friction"                       # [dem] friction
    "loading.gradient.value"             # [loading] gradient = { value = ... }
    "sample.packing.max_steps"           # [sample.packing] max_steps
    "sample.grading[1].mass_fraction"    # the second entry of the grading list

Every path is checked against the scenario model (:class:`erodem.config.scenario.Scenario`,
and the packing parameters of :class:`erodem.specimen.spec.PackingParameters` for
``sample.packing``) before anything runs; an unknown segment is reported with the nearest
valid key. The schema is read from the models themselves, so a key added to the scenario
is sweepable without a change here.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import re
import types
import typing
from dataclasses import dataclass

from pydantic import BaseModel

from erodem.sweep.errors import SweepError

#: difflib similarity above which a valid key is offered as "did you mean"
SUGGESTION_CUTOFF = 0.6

#: one segment of a dotted key: a name and optional list indices, ``grading[1]``
_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_\-]*)((?:\[\d+\])*)$")
_INDEX = re.compile(r"\[(\d+)\]")

Path = tuple  # of str (table keys) and int (list indices)


# ------------------------------------------------------------------ parsing
def parse_key(key: str) -> Path:
    """``"sample.grading[1].mass_fraction"`` -> ``("sample", "grading", 1, "mass_fraction")``."""
    if not isinstance(key, str) or not key:
        raise SweepError(f"{key!r}: a key must be a non-empty dotted name such as 'dem.friction'")
    path: list = []
    for seg in key.split("."):
        m = _SEGMENT.match(seg)
        if m is None:
            raise SweepError(
                f"{key!r}: segment {seg!r} is not a name (letters, digits, '_', '-') "
                f"with optional indices such as 'grading[1]'"
            )
        path.append(m.group(1))
        path.extend(int(i) for i in _INDEX.findall(m.group(2)))
    return tuple(path)


def format_key(path: Path) -> str:
    """Inverse of :func:`parse_key`."""
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + p
    return out


# ------------------------------------------------------------------ schema
@dataclass(frozen=True)
class Node:
    """What sits at a path of the scenario: a table, a list, a tagged union or a value.

    ``children`` maps key -> annotation (tables and unions); ``item`` is the element
    annotation of a list.
    """

    kind: str  # "table" | "union" | "list" | "value"
    children: dict | None = None
    item: object = None


def _strip(annotation):
    """Remove ``Annotated`` and ``None`` from an annotation; a real union stays a tuple."""
    while True:
        origin = typing.get_origin(annotation)
        if origin is typing.Annotated:
            annotation = typing.get_args(annotation)[0]
        elif origin in (typing.Union, types.UnionType):
            args = tuple(a for a in typing.get_args(annotation) if a is not type(None))
            if len(args) == 1:
                annotation = args[0]
            else:
                return tuple(_strip(a) for a in args)
        else:
            return annotation


def node_of(annotation) -> Node:
    """The :class:`Node` of a model field annotation."""
    from erodem.config.scenario import Packing

    a = _strip(annotation)
    if isinstance(a, tuple):
        models = [m for m in a if isinstance(m, type) and issubclass(m, BaseModel)]
        if len(models) == len(a):
            children: dict = {}
            for m in models:
                children.update({k: f.annotation for k, f in m.model_fields.items()})
            return Node("union", children)
        return Node("value")
    if isinstance(a, type) and issubclass(a, Packing):
        # [sample.packing] is passed to the specimen generator as it is: its keys are
        # those of PackingParameters
        from erodem.specimen.spec import PackingParameters

        return Node("table", {f.name: f.type for f in dataclasses.fields(PackingParameters)})
    if isinstance(a, type) and issubclass(a, BaseModel):
        return Node("table", {k: f.annotation for k, f in a.model_fields.items()})
    if typing.get_origin(a) is list:
        (item,) = typing.get_args(a) or (object,)
        return Node("list", item=item)
    return Node("value")


def scenario_root() -> Node:
    from erodem.config.scenario import Scenario

    return node_of(Scenario)


def all_keys(node: Node | None = None, prefix: Path = ()) -> list[str]:
    """Every valid dotted key (list entries written ``[0]``), for suggestions."""
    node = node or scenario_root()
    out = []
    if node.kind in ("table", "union"):
        for k, ann in node.children.items():
            p = prefix + (k,)
            out.append(format_key(p))
            out += all_keys(node_of(ann), p)
    elif node.kind == "list":
        out += all_keys(node_of(node.item), prefix + (0,))
    return out


def resolve(path: Path, key: str | None = None) -> Node:
    """The node at ``path``; an unknown segment raises :class:`SweepError` naming the
    nearest valid key."""
    key = key or format_key(path)
    node = scenario_root()
    for depth, seg in enumerate(path):
        here = format_key(path[:depth]) or "the scenario"
        if isinstance(seg, int):
            if node.kind != "list":
                raise SweepError(f"{key!r}: {here} is not a list, so it has no entry [{seg}]")
            node = node_of(node.item)
            continue
        if node.kind not in ("table", "union"):
            what = "a list (index it: [0], [1], ...)" if node.kind == "list" else "a value"
            raise SweepError(f"{key!r}: {here} is {what}, not a table with key {seg!r}")
        if seg not in node.children:
            raise SweepError(f"{key!r}: unknown key {seg!r} in {here}{_hint(path, depth, node)}")
        node = node_of(node.children[seg])
    return node


def _hint(path: Path, depth: int, node: Node) -> str:
    names = list(node.children)
    close = difflib.get_close_matches(path[depth], names, n=1, cutoff=SUGGESTION_CUTOFF)
    if close:
        fixed = format_key(path[:depth] + (close[0],) + path[depth + 1:])
        return f"; did you mean {fixed!r}?"
    whole = difflib.get_close_matches(format_key(path), all_keys(), n=1, cutoff=SUGGESTION_CUTOFF)
    if whole:
        return f"; did you mean {whole[0]!r}?"
    return f"; allowed keys there: {', '.join(names)}"


# ------------------------------------------------------------------ flattening
def flatten(table: dict, *, leaf_lists: bool, prefix: Path = ()) -> list[tuple[Path, object]]:
    """Dotted (path, value) pairs of a TOML table of overrides.

    Quoted dotted keys (``"dem.friction" = ...``) and nested tables (``dem.friction = ...``
    unquoted, or ``[grid.dem]``) give the same path. With ``leaf_lists`` (a ``[grid]``)
    a table is always a nesting level and every value must be a list of candidates. In
    a ``[[points]]`` entry a table is a nesting level too, except where the scenario has
    a tagged union (``loading.gradient``): there the table is the value, and replaces the
    base's wholesale (its keys depend on its ``kind``).
    """
    out = []
    for k, v in table.items():
        path = prefix + parse_key(k)
        if isinstance(v, dict):
            if not leaf_lists and resolve(path).kind == "union":
                out.append((path, v))
            else:
                out += flatten(v, leaf_lists=leaf_lists, prefix=path)
        else:
            resolve(path)
            out.append((path, v))
    return out


def check_disjoint(paths: list[Path], where: str) -> None:
    """Two keys where one contains the other (``loading.gradient`` and
    ``loading.gradient.value``) would fight: refuse them."""
    for i, a in enumerate(paths):
        for b in paths[i + 1:]:
            if a == b:
                raise SweepError(f"{where}: key {format_key(a)!r} is given twice")
            short, long_ = (a, b) if len(a) < len(b) else (b, a)
            if long_[: len(short)] == short:
                raise SweepError(
                    f"{where}: keys {format_key(short)!r} and {format_key(long_)!r} overlap "
                    f"(the first contains the second); give one of them"
                )


# ------------------------------------------------------------------ applying
def apply(doc: dict, path: Path, value) -> None:
    """Set ``path`` in the scenario document ``doc`` (in place).

    Missing tables are created; a table value at a table key is merged key by key; at a
    union key (``loading.gradient``) or for lists it replaces. A list index must exist
    in the base (the base's list is edited, never extended).
    """
    node = doc
    for depth, seg in enumerate(path[:-1]):
        nxt = path[depth + 1]
        if isinstance(seg, int):
            node = _entry(node, seg, path, depth)
            continue
        if seg not in node or node[seg] is None:
            if isinstance(nxt, int):
                raise SweepError(
                    f"{format_key(path)!r}: the base scenario has no {format_key(path[:depth + 1])!r} "
                    f"list to index"
                )
            node[seg] = {}
        node = node[seg]
    last = path[-1]
    if isinstance(last, int):
        _entry(node, last, path, len(path) - 1)
        node[last] = copy.deepcopy(value)
        return
    if not isinstance(node, dict):
        raise SweepError(f"{format_key(path)!r}: {format_key(path[:-1])!r} in the base scenario is not a table")
    target = resolve(path)
    if isinstance(value, dict) and target.kind == "table" and isinstance(node.get(last), dict):
        for k, v in value.items():
            apply(doc, path + parse_key(k), v)
        return
    node[last] = copy.deepcopy(value)


def _entry(node, index: int, path: Path, depth: int):
    if not isinstance(node, list):
        raise SweepError(f"{format_key(path)!r}: {format_key(path[:depth])!r} in the base scenario is not a list")
    if index >= len(node):
        raise SweepError(
            f"{format_key(path)!r}: the base scenario's {format_key(path[:depth])!r} has {len(node)} "
            f"entries (indices 0..{len(node) - 1}); a sweep edits entries, it does not add them"
        )
    return node[index]


def lookup(doc: dict, path: Path, default=None):
    """The value at ``path`` in a (validated, default-filled) scenario dict, else ``default``."""
    node = doc
    for seg in path:
        try:
            node = node[seg]
        except (KeyError, IndexError, TypeError):
            return default
    return node
