r"""Resumable packing: a packing that is killed or cut off continues from its last checkpoint
and ends with the specimen the uninterrupted packing makes, bit for bit (same machine and
thread count).

**How.** A preparation (:mod:`erodem.specimen.settled`, ``confined``, ``layered``) is
straight-line Python around *operations*, the parts that step the engine: the stage
runner's ``settle`` and ``hold``, the piston, the radius growth (each marked
:func:`journaled`), and *recorded values* (:meth:`Journal.record`): whatever that Python
reads from the grains between operations and keeps. The runner's :class:`Journal` notes
each operation's result, the stage records it logged and the clock after it, and each
recorded value with the random generator's state after it.

A checkpoint is taken inside an operation's loop, at one of its checks, every
``every_s`` seconds of wall time (:data:`PACKING_CHECKPOINT_S`): the journal so far, the
operation in progress with its loop's state, and an exact snapshot of the engine
(:meth:`~erodem.engine.DEMEngine.snapshot`, which does not disturb the run, so that a
packing that takes checkpoints and one that does not stay bitwise equal). It is written as
the run's checkpoints are (:func:`erodem.io.statefile.write_state_file`: beside the old one,
then renamed into place, so a kill during the write leaves the old one whole).

**Resuming** runs the preparation again from its start. The operations already done
return their journaled results without stepping and recorded values their journaled
values; the Python between them re-creates the engine's structure (grains added, walls
removed, gravity, friction and stiffness set) as it did the first time. At the operation
in progress the snapshot is restored and its loop goes on from its saved state.

A SIGTERM or SIGINT (:data:`erodem.interrupts.INTERRUPTS`) stops a checkpointed packing at
its next check, with a checkpoint there (:class:`PackingInterrupted`); a second signal ends
the process at once.

A checkpoint written for another request (sample, grading, packing, DEM settings) is
refused, naming the file; one from another erodem version is resumed with a warning
(the trajectory may then differ in round-off from an uninterrupted packing).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import logging
import pickle
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel

from erodem import __version__
from erodem.interrupts import INTERRUPTS
from erodem.io.statefile import read_state_file, write_state_file

log = logging.getLogger(__name__)

__all__ = ["PACKING_CHECKPOINT_S", "Journal", "PackingCheckpoint", "PackingInterrupted", "PackingResumeError",
           "journaled", "request_fingerprint"]

#: wall time [s] between two packing checkpoints: what an interruption costs at most, against
#: the write (30k grains: ~20 MB, under a second; a specimen of 1k grains packs in a minute
#: or two and is not checkpointed at all)
PACKING_CHECKPOINT_S = 300.0
#: the packing checkpoint's header: its format name and version (bumped when its layout changes)
PACKING_FORMAT_NAME = "erodem-packing-checkpoint"
PACKING_FORMAT = 1


class PackingResumeError(ValueError):
    """A packing checkpoint that does not fit the request, or a replay that left its path."""


class PackingInterrupted(RuntimeError):
    """A signal (SIGTERM, SIGINT: :data:`erodem.interrupts.INTERRUPTS`) stopped a
    checkpointed packing at its next check, after a checkpoint there: resuming continues it.

    Attributes
    ----------
    signum : int
        The signal.
    path : Path
        The checkpoint written.
    """

    def __init__(self, signum: int, path: Path):
        import signal

        self.signum = int(signum)
        self.path = Path(path)
        name = signal.Signals(self.signum).name
        super().__init__(f"interrupted by {name}; the packing's checkpoint is in {self.path}")

    @property
    def exit_code(self) -> int:
        """The shell's code of a process ended by the signal: 128 + its number."""
        return 128 + self.signum


def request_fingerprint(spec, dem) -> str:
    """A digest of the packing request (the sample request and the run's DEM settings): a
    checkpoint resumes only the request that wrote it.

    The digest is taken over what the request says, not over how this erodem spells it:
    a setting at its default is left out (so a key added to a later erodem, at its default,
    keeps an older checkpoint valid), and so are the layered keys of another preparation,
    which it does not read. A setting given a value other than its default, or a default
    that changed, still changes the digest.
    """
    if getattr(spec, "preparation", "layered") != "layered" and hasattr(spec, "layered"):
        spec = dataclasses.replace(spec, layered=type(spec.layered)())
    return hashlib.sha256(repr(_canonical((spec, dem))).encode()).hexdigest()[:16]


def _canonical(value):
    """``value`` as nested tuples of its non-default fields (dataclasses and pydantic models;
    arrays element by element)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        kept = []
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            if f.default is not dataclasses.MISSING:
                default = f.default
            elif f.default_factory is not dataclasses.MISSING:
                default = f.default_factory()
            else:
                default = dataclasses.MISSING
            if default is not dataclasses.MISSING and _same(v, default):
                continue
            kept.append((f.name, _canonical(v)))
        return (type(value).__name__, tuple(kept))
    if isinstance(value, BaseModel):
        kept = []
        for name, info in type(value).model_fields.items():
            v = getattr(value, name)
            if not info.is_required() and _same(v, info.get_default(call_default_factory=True)):
                continue
            kept.append((name, _canonical(v)))
        return (type(value).__name__, tuple(kept))
    if isinstance(value, (tuple, list)):
        return tuple(_canonical(v) for v in value)
    if isinstance(value, dict):
        return tuple(sorted((repr(k), _canonical(v)) for k, v in value.items()))
    if isinstance(value, np.ndarray):
        return ("array", value.dtype.str, value.shape, tuple(value.ravel().tolist()))
    return repr(value)


def _same(a, b) -> bool:
    """Whether a setting equals its default (arrays element by element)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape \
            and bool(np.array_equal(a, b))
    try:
        return type(a) is type(b) and bool(a == b)
    except (TypeError, ValueError):
        return False


@dataclass
class PackingCheckpoint:
    """Where and how often a packing checkpoints itself, and whether it resumes.

    Attributes
    ----------
    path : Path
        The checkpoint file (HDF5).
    every_s : float
        Wall time between two checkpoints [s]; 0: at every check (tests).
    resume : bool
        Continue from ``path`` when it exists (else it is started afresh and overwritten).
    """

    path: Path
    every_s: float = PACKING_CHECKPOINT_S
    resume: bool = True

    def __post_init__(self):
        self.path = Path(self.path)
        if not self.every_s >= 0.0:
            raise ValueError(f"every_s = {self.every_s!r}; must be >= 0 s")

    def discard(self) -> None:
        """Remove the checkpoint (the packing is done and its specimen written)."""
        self.path.unlink(missing_ok=True)


@dataclass
class _Entry:
    """One journaled operation or recorded value."""

    kind: str  # "op" or "value"
    name: str
    result: Any
    stages: list = field(default_factory=list)
    clock: dict | None = None
    runner: dict | None = None
    rng_state: dict | None = None


class _Skipped:
    """An operation's journaled result, returned without stepping."""

    def __init__(self, result):
        self.result = result


class Journal:
    """The record of a preparation's operations and values, its checkpoints and its replay
    (module docstring). One per :class:`~erodem.specimen.settling.StageRunner`."""

    def __init__(self, runner, checkpoint: PackingCheckpoint | None, fingerprint: str = ""):
        self.runner = runner
        self.checkpoint = checkpoint
        self.fingerprint = fingerprint
        self.entries: list[_Entry] = []
        self.depth = 0
        #: saved entries still to be replayed, the snapshot and loop state of the operation
        #: that was in progress (None: not resuming)
        self._replay: list[_Entry] | None = None
        self._snapshot: dict | None = None
        self._saved_loop: dict | None = None
        self._saved_runner: dict | None = None
        self.loop: dict | None = None
        #: wall time of the packing before this process [s] (0 unless resumed)
        self.wall_before = 0.0
        self._t0 = time.perf_counter()
        self._last_save = time.perf_counter()
        self._mark = 0
        if checkpoint is not None and checkpoint.resume and checkpoint.path.exists():
            self._load(checkpoint.path)

    # ------------------------------------------------------------------ replay
    @property
    def replaying(self) -> bool:
        """Whether operations are being skipped to reach the saved one."""
        return self._replay is not None

    def enter(self, name: str) -> _Skipped | None:
        """Start operation ``name``: its journaled result when it was done before the
        checkpoint (its stage records and the clock after it applied), else None (run it;
        at the operation that was in progress, the engine is restored first)."""
        r = self.runner
        index = len(self.entries)
        if self._replay is not None:
            if index < len(self._replay):
                entry = self._expect(index, "op", name)
                r.stages.extend(entry.stages)
                r.engine.clock.restore_state(entry.clock)
                self._set_runner(entry.runner)
                self.entries.append(entry)
                return _Skipped(entry.result)
            if index == len(self._replay):  # the operation in progress at the checkpoint
                r.engine.restore_snapshot(self._snapshot)
                self._set_runner(self._saved_runner)
                self.loop = self._saved_loop
                self._replay = self._snapshot = self._saved_loop = None
                log.info("packing resumed in %s (operation %d)", name, index + 1)
        self._mark = len(r.stages)
        return None

    def leave(self, name: str, result) -> None:
        """End operation ``name`` with ``result`` (journaled)."""
        r = self.runner
        self.loop = None
        self.entries.append(_Entry("op", name, result, list(r.stages[self._mark:]),
                                   r.engine.clock.checkpoint_state(), self._runner_state()))

    def record(self, name: str, compute, rng: np.random.Generator | None = None):
        """``compute()``, journaled: on replay its saved value (and ``rng`` put back in the
        state the computation left it). For what a preparation reads from the grains between
        operations and keeps."""
        index = len(self.entries)
        if self._replay is not None and index < len(self._replay):
            entry = self._expect(index, "value", name)
            if rng is not None:
                rng.bit_generator.state = entry.rng_state
            self.entries.append(entry)
            return entry.result
        value = compute()
        self.entries.append(_Entry("value", name, value,
                                   rng_state=None if rng is None else rng.bit_generator.state))
        return value

    def resume_loop(self) -> dict | None:
        """The loop state of the operation that resumes here (once), else None."""
        loop, self.loop = self.loop, None
        return loop

    def _expect(self, index: int, kind: str, name: str) -> _Entry:
        entry = self._replay[index]
        if (entry.kind, entry.name) != (kind, name):
            raise PackingResumeError(
                f"packing checkpoint {self.checkpoint.path}: step {index + 1} of the preparation was "
                f"{entry.kind} {entry.name!r} when it was written and is {kind} {name!r} now (another "
                f"erodem's preparation); pack afresh (erodem pack --overwrite, or remove the file)")
        return entry

    def _runner_state(self) -> dict:
        r = self.runner
        return {"scale": float(r.scale), "gravity_factor": float(r.gravity_factor),
                "stiffness_factor": float(r.stiffness_factor)}

    def _set_runner(self, saved: dict | None) -> None:
        if saved:
            r = self.runner
            r.scale = float(saved["scale"])
            r.gravity_factor = float(saved["gravity_factor"])
            r.stiffness_factor = float(saved["stiffness_factor"])

    # ------------------------------------------------------------------ checkpoints
    def wall_time(self) -> float:
        """Wall time of the packing so far [s], sessions before this one included."""
        return self.wall_before + time.perf_counter() - self._t0

    def maybe_save(self, name: str, loop_state) -> None:
        """At a check of operation ``name``: write a checkpoint when one is due, with
        ``loop_state()`` (a picklable mapping from which the loop goes on)."""
        ck = self.checkpoint
        if ck is None or self.depth != 1:
            return
        stop = INTERRUPTS.signum
        if stop is None and time.perf_counter() - self._last_save < ck.every_s:
            return
        engine = self.runner.engine
        packing = {
            "fingerprint": self.fingerprint,
            "operation": name,
            "operation_index": len(self.entries),
            "wall_time_s": self.wall_time(),
            "journal": _pickled(self.entries),
            "loop": _pickled(loop_state()),
            "runner": self._runner_state(),
            "steps": int(engine.steps),
        }
        write_state_file(ck.path, {"engine": engine.snapshot(), "packing": packing},
                         {"format": PACKING_FORMAT_NAME, "format_version": PACKING_FORMAT,
                          "erodem_version": __version__, "time [s]": float(engine.time)},
                         compress=True)
        self._last_save = time.perf_counter()
        if stop is not None:
            raise PackingInterrupted(stop, ck.path)

    def _load(self, path: Path) -> None:
        try:
            attrs, parts = read_state_file(path)
        except OSError as err:
            raise PackingResumeError(f"packing checkpoint {path}: not a readable HDF5 file ({err}); it may "
                                     f"have been cut short: pack afresh (--overwrite) or remove it") from None
        if attrs.get("format") != PACKING_FORMAT_NAME or "packing" not in parts or "engine" not in parts:
            raise PackingResumeError(f"packing checkpoint {path}: not an erodem packing checkpoint; pack "
                                     f"afresh (--overwrite) or remove it")
        if int(attrs.get("format_version", 0)) != PACKING_FORMAT:
            raise PackingResumeError(f"packing checkpoint {path}: format {attrs.get('format_version')}, this "
                                     f"erodem reads {PACKING_FORMAT}; pack afresh (--overwrite) or remove it")
        packing, snapshot = parts["packing"], parts["engine"]
        if self.fingerprint and packing.get("fingerprint") != self.fingerprint:
            raise PackingResumeError(
                f"packing checkpoint {path}: written for another request (sample, packing or dem "
                f"settings differ from this scenario's); pack afresh (--overwrite) or remove the file")
        self._replay = _unpickled(packing["journal"])
        self._saved_loop = _unpickled(packing["loop"])
        self._saved_runner = packing["runner"]
        self._snapshot = snapshot
        self.wall_before = float(packing.get("wall_time_s", 0.0))
        written = attrs.get("erodem_version")
        if written is not None and written != __version__:
            log.warning("packing checkpoint %s was written by erodem %s (this is %s)", path, written,
                        __version__)
        log.info("resuming the packing from %s: %d operations done, in %s at step %d", path,
                 len(self._replay), packing.get("operation"), int(packing.get("steps", 0)))


def _pickled(obj) -> np.ndarray:
    return np.frombuffer(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL), dtype=np.uint8)


def _unpickled(data) -> Any:
    # the file is this machine's own packing checkpoint, written by Journal.maybe_save
    return pickle.loads(np.asarray(data, dtype=np.uint8).tobytes())


def journaled(fn):
    """Mark ``fn(runner, ...)`` (a method of the stage runner, or a function taking it
    first) as one operation of the journal: skipped on replay (its journaled result
    returned), its loop resumable through ``runner.journal.resume_loop()`` and
    ``runner.journal.maybe_save``. An operation called inside another is part of it."""

    @functools.wraps(fn)
    def operation(runner, *args, **kwargs):
        journal = runner.journal
        if journal.depth:
            return fn(runner, *args, **kwargs)
        name = f"{fn.__name__.lstrip('_')} {args[0]}" if args and isinstance(args[0], str) else fn.__name__.lstrip("_")
        skipped = journal.enter(name)
        if skipped is not None:
            return skipped.result
        journal.depth += 1
        try:
            result = fn(runner, *args, **kwargs)
        finally:
            journal.depth -= 1
        journal.leave(name, result)
        return result

    return operation
