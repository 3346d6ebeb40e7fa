"""State files: nested mappings of arrays and scalars in HDF5, written so that a kill never
leaves a half-written file.

A mapping becomes a group, an array (or a list of numbers) a dataset, a list of strings a
string dataset, a scalar or string an attribute; ``None`` is not written. The file is
written beside its destination, flushed to disk and renamed into place, so a kill (even
``kill -9``) or a crash during the write leaves the previous file whole. The run's
checkpoints (:mod:`erodem.simulation.checkpoint`) and the packing's
(:mod:`erodem.specimen.resume`) are such files; each checks its own header.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from erodem.io.outputs import atomic_path

__all__ = ["read_state_file", "read_tree", "write_state_file", "write_tree"]


#: arrays of at least this many bytes are compressed when a file asks for it (smaller ones
#: cost more in filter overhead than they save)
COMPRESS_MIN_BYTES = 4096


def write_state_file(path: str | Path, parts: Mapping[str, Mapping[str, Any]],
                     attrs: Mapping[str, Any], *, compress: bool = False) -> None:
    """Write ``parts`` (one group each) and the file attributes ``attrs`` into ``path``:
    beside it first, flushed to disk, then renamed into place. ``compress``: the larger
    arrays byte-shuffled and deflated (gzip level 1: a file kept between sessions, e.g. a
    packing checkpoint committed with a study, at about half the size)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            for key, value in attrs.items():
                f.attrs[key] = value
            for name, state in parts.items():
                write_tree(f.create_group(name), state, compress=compress)
        _fsync(tmp)
    _fsync_folder(path.parent)


def read_state_file(path: str | Path) -> tuple[dict, dict]:
    """(file attributes, {part: nested mapping}) of ``path``; raises ``OSError`` when it
    is not a readable HDF5 file."""
    with h5py.File(Path(path), "r") as f:
        attrs = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items()}
        return attrs, {name: read_tree(f[name]) for name in f}


def write_tree(group: h5py.Group, state: Mapping[str, Any], *, compress: bool = False) -> None:
    """Write the nested mapping ``state`` into ``group`` (module docstring)."""
    for key, value in state.items():
        if value is None:
            continue
        if isinstance(value, Mapping):
            write_tree(group.create_group(key), value, compress=compress)
        elif isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
            group.create_dataset(key, data=np.array(value, dtype=h5py.string_dtype()))
        elif isinstance(value, np.ndarray) or isinstance(value, (list, tuple)):
            data = np.asarray(value)
            if compress and data.nbytes >= COMPRESS_MIN_BYTES:
                group.create_dataset(key, data=data, compression="gzip", compression_opts=1, shuffle=True)
            else:
                group.create_dataset(key, data=data)
        else:
            group.attrs[key] = value


def read_tree(group: h5py.Group) -> dict:
    """The nested mapping :func:`write_tree` wrote into ``group``."""
    out: dict[str, Any] = {}
    for key, value in group.attrs.items():
        out[key] = value.item() if isinstance(value, np.generic) else value
    for key, item in group.items():
        if isinstance(item, h5py.Group):
            out[key] = read_tree(item)
        elif h5py.check_string_dtype(item.dtype) is not None:
            out[key] = [v.decode() if isinstance(v, bytes) else v for v in item[()]]
        else:
            out[key] = np.ascontiguousarray(item[()])
    return out


def _fsync(path: Path) -> None:
    with open(path, "rb+") as fh:
        os.fsync(fh.fileno())


def _fsync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable (POSIX; nothing where folders cannot be opened)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
