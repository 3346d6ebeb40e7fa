"""The layering of docs/architecture.md holds: every erodem import of every module of
src/erodem is one the table allows (module-level and deferred imports alike)."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "src" / "erodem"

#: unit -> the units it may import (docs/architecture.md, bottom up)
ALLOWED = {
    "units": set(), "clock": set(), "threads": set(), "_jit": set(), "interrupts": set(),
    "state": {"units"},
    "domain": {"units"},
    "neighbors": {"_jit"},
    "contact": {"units"},
    "fluid": {"clock", "units"},
    "coupling.drag": set(),
    "integrate": {"_jit", "contact", "coupling.drag", "domain"},
    "engine": {"clock", "contact", "coupling.drag", "domain", "integrate", "neighbors", "state",
               "threads", "units"},
    "coupling": {"_jit", "coupling.drag", "engine", "fluid", "threads", "units"},
    "config": {"units", "contact", "coupling.drag"},
    "monitors": set(),
    "schedules": {"config"},
    "specimen": {"config", "contact", "domain", "engine", "interrupts", "io", "neighbors", "state", "threads",
                 "units"},
    "assess": {"config", "units"},
    "io": set(),
    "report": {"assess", "io"},
    "simulation": {"config", "contact", "coupling", "coupling.drag", "engine", "fluid", "interrupts", "io",
                   "monitors", "report", "schedules", "specimen", "threads", "units"},
}
#: may import everything but the command line
ABOVE_ALL = {"sweep"}
COMMAND_LINE = {"commands", "cli"}


def _unit(parts: tuple[str, ...]) -> str:
    """The unit of a module path below erodem (``("coupling", "drag")`` -> ``coupling.drag``)."""
    if parts[:2] == ("coupling", "drag"):
        return "coupling.drag"
    if len(parts) > 1 and parts[-1] == "cli":  # specimen/cli.py, assess/cli.py, sweep/cli.py
        return "cli"  # the command line of a package (docs/architecture.md): may import everything
    return parts[0]


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("erodem."):
            yield tuple(node.module.split(".")[1:]), node.lineno
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("erodem."):
                    yield tuple(alias.name.split(".")[1:]), node.lineno


def test_every_import_is_one_the_layering_allows():
    wrong = []
    units = set(ALLOWED) | ABOVE_ALL | COMMAND_LINE
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("").parts
        if rel == ("__init__",):
            continue
        mine = _unit(rel)
        assert mine in units, f"{path}: unit {mine!r} is not in docs/architecture.md"
        for target, line in _imports(path):
            theirs = _unit(target)
            if theirs == mine or mine in COMMAND_LINE:
                continue
            if mine in ABOVE_ALL:
                ok = theirs not in COMMAND_LINE
            else:
                ok = theirs in ALLOWED[mine]
            if not ok:
                wrong.append(f"{path.relative_to(ROOT)}:{line} imports erodem.{'.'.join(target)} "
                             f"({mine} may import {sorted(ALLOWED.get(mine, []))})")
    assert not wrong, "\n".join(wrong)


def test_no_module_of_config_imports_one_that_imports_it_back():
    """Issue 25: config/grading.py and config/scenario.py imported each other (a deferred
    import of ``explain``); the messages now live in config/explain.py, below both. No pair
    of config modules imports each other, at module level or deferred."""
    imports = {}
    for path in sorted((ROOT / "config").glob("*.py")):
        name = f"erodem.config.{path.stem}"
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("erodem.config."):
                found.add(node.module)
            elif isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name.startswith("erodem.config.")}
        imports[name] = found
    circles = [(a, b) for a in imports for b in imports[a] if a in imports.get(b, set())]
    assert not circles, circles
