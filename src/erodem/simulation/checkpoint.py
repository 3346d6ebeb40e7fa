"""Checkpoints: every stateful object saves and restores its own state.

The protocol (:class:`Stateful`) is two methods: ``checkpoint_state()`` returns a
mapping of names to NumPy arrays, scalars, strings, ``None`` (nothing saved) or nested
mappings; ``restore_state(saved)`` takes the same mapping back. The engine, the fluid
solver, the coupled model, the series rows, the output writer and the schedules
implement it; this module only writes such mappings to HDF5 (mappings as groups,
arrays as datasets, scalars as attributes) and reads them back, so that no object sets
another's fields.

Layout of ``checkpoint.h5``: one group per part named by the run driver
(``model/engine/state/x``, ``model/fluid/pressure``, ``schedules/series``, ...), and the
attributes ``format``, ``erodem_version`` and ``time [s]``.

A checkpoint is written beside the old one (a temporary name in the same folder),
flushed to disk and renamed into place, so a kill (even ``kill -9``) or a crash during
the write leaves the previous checkpoint whole. A file that cannot be resumed from
(truncated, not an erodem checkpoint, of another format) is refused with
:class:`~erodem.simulation.errors.CheckpointError`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol

import h5py

from erodem import __version__
from erodem.io.statefile import read_tree, write_state_file
from erodem.simulation.errors import CheckpointError

FORMAT_NAME = "erodem-checkpoint"
#: 2: one group per stateful part, written by the objects themselves (issue 16)
FORMAT_VERSION = 2


class Stateful(Protocol):
    """What a checkpoint asks of an object."""

    def checkpoint_state(self) -> Mapping[str, Any]: ...

    def restore_state(self, saved: Mapping[str, Any]) -> None: ...


def save_checkpoint(path: str | Path, parts: Mapping[str, Stateful], *, time: float) -> None:
    """Write the state of every part into ``path``: beside it first, flushed to disk, then
    renamed into place (a kill or crash during the write leaves the old file whole)."""
    write_state_file(path, {name: part.checkpoint_state() for name, part in parts.items()},
                     {"format": FORMAT_NAME, "format_version": FORMAT_VERSION,
                      "erodem_version": __version__, "time [s]": float(time)})


def check_checkpoint(path: str | Path) -> float:
    """The time [s] of the checkpoint ``path``, read without restoring it; a file that
    cannot be resumed from raises :class:`CheckpointError` saying why."""
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError as err:  # truncated, empty, not HDF5 at all
        raise CheckpointError(f"checkpoint {path}: not a readable HDF5 file ({_first_line(err)}); "
                              f"it may have been cut short. Start the run afresh with --overwrite") from None
    with f:
        return _header_time(f, path)


def _header_time(f: h5py.File, path: Path) -> float:
    if f.attrs.get("format") != FORMAT_NAME:
        raise CheckpointError(f"checkpoint {path}: not an erodem checkpoint (no format = "
                              f"{FORMAT_NAME!r}); start the run afresh with --overwrite")
    version = int(f.attrs.get("format_version", 0))
    if version != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {path}: format {version}, this erodem reads format "
                              f"{FORMAT_VERSION} (written by another version); start the run afresh "
                              f"with --overwrite")
    try:
        return float(f.attrs["time [s]"])
    except KeyError:
        raise CheckpointError(f"checkpoint {path}: no time [s]: not a complete erodem checkpoint") from None


def load_checkpoint(path: str | Path, parts: Mapping[str, Stateful]) -> float:
    """Restore every part from ``path``; returns the checkpoint time [s].

    A file that cannot be read, is not an erodem checkpoint of this format, or whose
    content does not fit the parts, raises :class:`CheckpointError` (a ``RunError`` whose
    message starts ``"checkpoint"``).
    """
    path = Path(path)
    time = check_checkpoint(path)
    saved = _read_parts(path, list(parts))
    for name, part in parts.items():
        try:
            part.restore_state(saved[name])
        except (KeyError, ValueError, TypeError, IndexError) as err:
            raise CheckpointError(f"checkpoint {path}: {name}: {err}") from None
    return time


def read_checkpoint_part(path: str | Path, name: str) -> dict:
    """One part of the checkpoint ``path`` as its object saved it (``"outputs"``: the run's
    snapshot and VTK file lists), without restoring anything; a file that cannot be resumed
    from, or has no such part, raises :class:`CheckpointError`."""
    path = Path(path)
    check_checkpoint(path)
    return _read_parts(path, [name])[name]


def _read_parts(path: Path, names: list[str]) -> dict:
    """The saved mappings of the parts ``names`` of a checked checkpoint; a damaged file or a
    missing part raises :class:`CheckpointError`."""
    try:
        with h5py.File(path, "r") as f:
            saved = {name: read_tree(f[name]) for name in names if name in f}
    except (OSError, KeyError, ValueError) as err:  # a damaged dataset inside
        raise CheckpointError(f"checkpoint {path}: cannot be read ({_first_line(err)})") from None
    missing = [name for name in names if name not in saved]
    if missing:
        raise CheckpointError(f"checkpoint {path}: no {', '.join(missing)} part")
    return saved


def _first_line(err: Exception) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


