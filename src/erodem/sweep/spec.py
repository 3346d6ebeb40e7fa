"""The sweep file (TOML) and its expansion into points and runs, validated up front.

::

    base = "base.toml"          # a scenario file, path relative to the sweep file
    replicates = 5              # seeds base.seed + 0 .. replicates-1 (packing and tracked grains)
    threads_per_run = 1         # Numba threads of each run (sets dem.threads)
    [grid]                      # dotted scenario keys -> lists; the sweep is their product
    "sample.porosity" = [0.36, 0.40]
    "dem.friction" = [0.3, 0.5]

or, instead of ``[grid]``, explicit points::

    [[points]]
    "sample.porosity" = 0.36
    [[points]]
    "sample.porosity" = 0.40
    "loading.gradient" = { kind = "steps", start = 0.2, step = 0.2, period = 0.01 }

With neither, the sweep is one point (the base scenario) and its replicates: an ensemble.

:func:`load_sweep` checks every key against the scenario model (the nearest valid key
is named), applies the overrides to the base, and validates every expanded scenario
(and its specimen request) before anything runs. All problems are reported at once.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from erodem import __version__
from erodem.sweep import keys as K
from erodem.sweep.errors import SweepError
from erodem.sweep.packing import specimen_hash
from erodem.sweep.tomlw import dumps as toml_dumps

#: keys of the sweep file and what each must be
SWEEP_KEYS = {
    "base": "a scenario file (string), relative to the sweep file",
    "replicates": "an integer >= 1",
    "threads_per_run": "an integer >= 1",
    "grid": "a table of dotted scenario keys -> lists of values",
    "points": "an array of tables [[points]] of dotted scenario keys -> values",
}
DEFAULT_REPLICATES = 1
DEFAULT_THREADS_PER_RUN = 1
#: scenario keys a sweep sets itself, and who sets them
RESERVED_KEYS = {
    ("seed",): "the seed is set by 'replicates' (base.seed + 0 .. replicates-1)",
    ("dem", "threads"): "dem.threads is set by 'threads_per_run'",
}
#: at most this many points' validation errors are listed (the rest are counted)
MAX_REPORTED_POINTS = 10


@dataclass(frozen=True)
class Point:
    """One point of the sweep: its overrides of the base scenario.

    Attributes
    ----------
    id : str
        ``p000``, ``p001``, ... in sweep order.
    overrides : tuple of (str, object)
        Dotted key -> value, as given.
    values : dict
        Swept key -> the value this point runs with (the base's where the point does
        not set it), for the results table.
    doc : dict
        The expanded scenario document (base + overrides), before the seed is set.
    """

    id: str
    overrides: tuple
    values: dict
    doc: dict


@dataclass(frozen=True)
class Task:
    """One run: a point at one seed."""

    point: str
    seed: int
    doc: dict  # the scenario document of the run (seed and dem.threads set)
    canonical: dict  # the validated, default-filled scenario (for hashes)
    specimen_hash: str | None  # None: the scenario loads a specimen file (nothing to pack)

    @property
    def run_id(self) -> str:
        return f"{self.point}-{self.seed}"

    @property
    def scenario_text(self) -> str:
        return toml_dumps(self.doc)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: its points and runs.

    Attributes
    ----------
    path : Path
        The sweep file.
    base_path : Path
        The base scenario file (relative paths inside it are relative to its folder).
    replicates, threads_per_run : int
    keys : tuple of str
        The swept keys (grid keys, or the union of the points' keys), in file order.
    points : tuple of Point
    tasks : tuple of Task
        Replicate-major: every point's first seed, then every point's second, ... so
        that a sweep stopped half way has covered every point.
    text : str
        The sweep file as given.
    """

    path: Path
    base_path: Path
    replicates: int
    threads_per_run: int
    keys: tuple
    points: tuple
    tasks: tuple
    text: str = ""
    base_seed: int = 0
    mode: str = "ensemble"  # "grid" | "points" | "ensemble"
    _by_point: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def base_dir(self) -> Path:
        return self.base_path.parent

    @property
    def seeds(self) -> list[int]:
        return [self.base_seed + r for r in range(self.replicates)]

    def point(self, pid: str) -> Point:
        return self._by_point[pid]

    def fingerprint(self) -> str:
        """Hash of every run's validated scenario: a resumed sweep must be the same sweep."""
        blob = json.dumps([[t.run_id, t.canonical] for t in self.tasks], sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()

    def describe(self) -> dict:
        """JSON-ready description (written to ``DIR/sweep.json``)."""
        return {
            "sweep_file": str(self.path), "base": str(self.base_path), "mode": self.mode,
            "replicates": self.replicates, "threads_per_run": self.threads_per_run,
            "seeds": self.seeds, "keys": list(self.keys), "fingerprint": self.fingerprint(),
            "erodem_version": __version__,
            "points": [{"id": p.id, "overrides": {k: v for k, v in p.overrides}, "values": p.values}
                       for p in self.points],
        }


# ------------------------------------------------------------------ loading
def load_sweep(path: str | Path) -> SweepSpec:
    """Read, expand and validate a sweep file; raises :class:`SweepError` listing every problem."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise SweepError(f"{path}: cannot read the sweep file: {err.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"{path}: not valid TOML: {err}") from None
    return sweep_from_dict(data, path=path, text=text)


def sweep_from_dict(data: dict, *, path: Path, text: str = "") -> SweepSpec:
    """Build the :class:`SweepSpec` of a parsed sweep file at ``path``."""
    where = str(path)
    unknown = [k for k in data if k not in SWEEP_KEYS]
    if unknown:
        lines = [f"{where}: unknown key(s):"]
        for k in unknown:
            close = difflib.get_close_matches(k, list(SWEEP_KEYS), n=1, cutoff=K.SUGGESTION_CUTOFF)
            hint = f"did you mean {close[0]!r}?" if close else f"allowed keys: {', '.join(SWEEP_KEYS)}"
            lines.append(f"  {k} = {data[k]!r}: unknown key; {hint}")
        raise SweepError("\n".join(lines))
    if "base" not in data:
        raise SweepError(f"{where}: base: required key is missing ({SWEEP_KEYS['base']})")
    if not isinstance(data["base"], str) or not data["base"]:
        raise SweepError(f"{where}: base = {data['base']!r}: must be {SWEEP_KEYS['base']}")
    replicates = _positive_int(data, "replicates", DEFAULT_REPLICATES, where)
    threads = _positive_int(data, "threads_per_run", DEFAULT_THREADS_PER_RUN, where)
    if "grid" in data and "points" in data:
        raise SweepError(f"{where}: give either [grid] (a product of values) or [[points]] "
                         f"(explicit overrides), not both")
    base_path = Path(data["base"])
    if not base_path.is_absolute():
        base_path = (path.parent / base_path).resolve()
    base_doc = _read_base(base_path, where)

    if "grid" in data:
        mode = "grid"
        keys, overrides = _grid(data["grid"], where)
    elif "points" in data:
        mode = "points"
        keys, overrides = _points(data["points"], where)
    else:
        mode, keys, overrides = "ensemble", [], [()]
    for path_ in keys:
        if path_ in RESERVED_KEYS:
            raise SweepError(f"{where}: {K.format_key(path_)!r} cannot be swept: {RESERVED_KEYS[path_]}")

    from erodem.config.scenario import load_scenario

    base_seed = int(base_doc.get("seed", _default_seed()))
    width = max(3, len(str(len(overrides) - 1)))
    points, problems = [], []
    for i, ov in enumerate(overrides):
        pid = f"p{i:0{width}d}"
        doc = copy.deepcopy(base_doc)
        try:
            for p, v in ov:
                K.apply(doc, p, v)
        except SweepError as err:
            problems.append(f"point {pid}: {err}")
            continue
        doc.setdefault("dem", {})["threads"] = threads
        doc["seed"] = base_seed
        error = _check_point(doc, base_path)
        if error:
            problems.append(f"point {pid} ({_label(ov) or 'the base scenario'}): {error}")
            continue
        canonical = load_scenario(doc).model_dump(mode="json")
        values = {K.format_key(p): K.lookup(canonical, p) for p in keys}
        points.append(Point(pid, tuple((K.format_key(p), v) for p, v in ov), values, doc))
    if problems:
        shown = problems[:MAX_REPORTED_POINTS]
        more = len(problems) - len(shown)
        tail = [f"... and {more} more point(s) with problems"] if more else []
        raise SweepError("\n".join([f"{where}: {len(problems)} of {len(overrides)} point(s) are "
                                    f"not valid scenarios (nothing was run):"] + shown + tail))

    tasks = []
    for r in range(replicates):
        for pt in points:
            doc = copy.deepcopy(pt.doc)
            doc["seed"] = base_seed + r
            sc = load_scenario(doc)
            tasks.append(Task(pt.id, base_seed + r, doc, sc.model_dump(mode="json"),
                              specimen_hash(sc, base_path.parent)))
    return SweepSpec(path=path, base_path=base_path, replicates=replicates, threads_per_run=threads,
                     keys=tuple(K.format_key(p) for p in keys), points=tuple(points),
                     tasks=tuple(tasks), text=text, base_seed=base_seed, mode=mode,
                     _by_point={p.id: p for p in points})


# ------------------------------------------------------------------ helpers
def _default_seed() -> int:
    from erodem.config.scenario import Scenario

    return Scenario.model_fields["seed"].default


def _positive_int(data: dict, key: str, default: int, where: str) -> int:
    v = data.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise SweepError(f"{where}: {key} = {v!r}: must be {SWEEP_KEYS[key]}")
    return v


def _read_base(path: Path, where: str) -> dict:
    if not path.exists():
        raise SweepError(f"{where}: base = {str(path)!r}: no such scenario file")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise SweepError(f"{where}: base = {str(path)!r}: not valid TOML: {err}") from None
    except OSError as err:
        raise SweepError(f"{where}: base = {str(path)!r}: cannot read it: {err.strerror}") from None


def _grid(grid, where: str):
    if not isinstance(grid, dict):
        raise SweepError(f"{where}: grid must be {SWEEP_KEYS['grid']}")
    if not grid:
        raise SweepError(f"{where}: [grid] is empty: give at least one key = [values], "
                         f"or leave [grid] out for an ensemble of the base scenario")
    try:
        pairs = K.flatten(grid, leaf_lists=True)
    except SweepError as err:
        raise SweepError(f"{where}: [grid]: {err}") from None
    for p, v in pairs:
        if not isinstance(v, list) or not v:
            raise SweepError(f"{where}: grid.{K.format_key(p)} = {v!r}: must be a non-empty list "
                             f"of values, e.g. [0.3, 0.5]")
    paths = [p for p, _ in pairs]
    try:
        K.check_disjoint(paths, f"{where}: [grid]")
    except SweepError as err:
        raise SweepError(str(err)) from None
    combos = itertools.product(*[v for _, v in pairs])
    return paths, [tuple(zip(paths, combo)) for combo in combos]


def _points(points, where: str):
    if not isinstance(points, list) or not points or not all(isinstance(p, dict) for p in points):
        raise SweepError(f"{where}: points must be {SWEEP_KEYS['points']}, at least one")
    keys: list = []
    out = []
    for i, table in enumerate(points):
        try:
            pairs = K.flatten(table, leaf_lists=False)
            K.check_disjoint([p for p, _ in pairs], f"points[{i}]")
        except SweepError as err:
            raise SweepError(f"{where}: points[{i}]: {err}") from None
        for p, _ in pairs:
            if p not in keys:
                keys.append(p)
        out.append(tuple(pairs))
    try:
        K.check_disjoint(keys, f"{where}: [[points]] (across points)")
    except SweepError as err:
        raise SweepError(str(err)) from None
    return keys, out


def _check_point(doc: dict, base_path: Path) -> str | None:
    """The validation error of one expanded scenario (and its specimen request), or None."""
    from erodem.config.scenario import ScenarioError, load_scenario
    from erodem.specimen import SampleSpec, SpecimenError

    try:
        sc = load_scenario(doc)
    except ScenarioError as err:
        return "\n    ".join(str(err).splitlines()[1:]).strip() or str(err)
    if sc.sample.file is None:
        try:
            SampleSpec.from_scenario(sc.to_toml_dict())
        except SpecimenError as err:
            return str(err)
    else:
        f = Path(sc.sample.file)
        if not f.is_absolute():
            f = base_path.parent / f
        if not f.exists():
            return f"sample.file = {sc.sample.file!r}: no such file (looked for {f})"
    return None


def _label(overrides) -> str:
    return ", ".join(f"{K.format_key(p)} = {_short(v)}" for p, v in overrides)


def _short(v, limit: int = 60) -> str:
    s = json.dumps(v) if not isinstance(v, str) else repr(v)
    return s if len(s) <= limit else s[: limit - 3] + "..."
