"""Run outputs: the time series (CSV), snapshots (HDF5 + VTK), summary and atomic writes.

Every file that is rewritten is written to a temporary name in the same folder
and moved into place with :func:`os.replace`, so a kill never leaves a
half-written file. The CSV series is appended row by row (flushed); on resume
it is cut back to the rows at or before the checkpoint time, so no row is lost
or duplicated.
"""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np

from erodem import __version__


@contextmanager
def atomic_path(path: str | Path):
    """Yield a temporary path next to ``path``; move it onto ``path`` on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_json(path: str | Path, obj) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


class TimeSeriesWriter:
    """Append-only CSV time series with a fixed header (SI units)."""

    def __init__(self, path: str | Path, columns: list[str], *, resume_time: float | None = None):
        self.path = Path(path)
        self.columns = list(columns)
        if resume_time is not None and self.path.exists():
            self._truncate(resume_time)
            self._fh = open(self.path, "a", newline="")
        else:
            self._fh = open(self.path, "w", newline="")
            self._fh.write(",".join(self.columns) + "\n")
            self._fh.flush()
        self._csv = csv.writer(self._fh)

    def _truncate(self, t_max: float) -> None:
        """Keep the complete rows with time <= t_max (drops a torn last line) under this
        writer's header. A series written by a version with other columns (a run resumed
        across an upgrade) keeps its rows, each cell under its column's name: a new column
        is empty up to the resume, a column this version no longer writes is dropped."""
        lines = self.path.read_text().splitlines(keepends=True)
        old = lines[0].rstrip("\n").split(",") if lines else list(self.columns)
        where = {c: k for k, c in enumerate(old)}
        keep = [",".join(self.columns) + "\n"]
        for line in lines[1:]:
            if not line.endswith("\n"):
                break
            cells = line.rstrip("\n").split(",")
            if len(cells) != len(old):
                break
            if float(cells[0]) > t_max * (1 + 1e-12):
                break
            keep.append(",".join(cells[where[c]] if c in where else "" for c in self.columns) + "\n")
        with atomic_path(self.path) as tmp:
            tmp.write_text("".join(keep))

    def write(self, row: dict) -> None:
        self._csv.writerow([_fmt(row.get(c)) for c in self.columns])
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float) and not math.isfinite(v):
        return ""
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


def read_series(path: str | Path) -> dict[str, np.ndarray]:
    """Read ``timeseries.csv`` into columns (empty cells -> NaN)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    out = {}
    for k, name in enumerate(header):
        out[name] = np.array([float(r[k]) if r[k] != "" else np.nan for r in body])
    return out


def write_snapshot_h5(path: str | Path, time: float, grains: dict, contacts: dict, fluid: dict) -> None:
    """One snapshot: grains (position, velocity, radius, fraction, displacement, id),
    contacts (pair ids, normal force) and fluid cells (porosity, velocity, pressure)."""
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["time [s]"] = time
            for group, data in (("grains", grains), ("contacts", contacts), ("fluid", fluid)):
                g = f.create_group(group)
                for k, v in data.items():
                    g.create_dataset(k, data=np.asarray(v))


def assemble_run_h5(path: str | Path, series: dict[str, np.ndarray], snapshot_files: list[Path],
                    scenario_toml: str, extra_attrs: dict | None = None) -> None:
    """``run.h5``: the series, every snapshot, the resolved scenario and the version."""
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["erodem version"] = __version__
            f.attrs["scenario"] = scenario_toml
            for k, v in (extra_attrs or {}).items():
                f.attrs[k] = v
            s = f.create_group("series")
            for k, v in series.items():
                s.create_dataset(k, data=v)
            snaps = f.create_group("snapshots")
            for k, sf in enumerate(snapshot_files):
                with h5py.File(sf, "r") as src:
                    g = snaps.create_group(f"{k:05d}")
                    g.attrs["time [s]"] = src.attrs["time [s]"]
                    for name in src:
                        src.copy(src[name], g, name=name)


def write_vtk_snapshot(vtk_dir: Path, index: int, grains: dict, contact_points: tuple,
                       fluid_grid: dict) -> list[tuple[str, Path]]:
    """ParaView files of one snapshot: grains as points (with radius), the contact
    network as lines (with normal force), the fluid cells as a rectilinear grid.
    Returns [(kind, path)] for the .pvd collections."""
    from pyevtk.hl import gridToVTK, pointsToVTK, linesToVTK

    vtk_dir.mkdir(parents=True, exist_ok=True)
    out = []
    x = np.ascontiguousarray(grains["position"])
    data = {
        "radius": np.ascontiguousarray(grains["radius"]),
        "fraction": np.ascontiguousarray(grains["fraction"].astype(np.float64)),
        "speed": np.ascontiguousarray(np.linalg.norm(grains["velocity"], axis=1)),
        "displacement": np.ascontiguousarray(np.linalg.norm(grains["displacement"], axis=1)),
    }
    if len(x):
        p = pointsToVTK(str(vtk_dir / f"grains_{index:05d}"), np.ascontiguousarray(x[:, 0]),
                        np.ascontiguousarray(x[:, 1]), np.ascontiguousarray(x[:, 2]), data=data)
        out.append(("grains", Path(p)))
    a, b, fn = contact_points
    if len(fn):
        xs = np.empty(2 * len(fn))
        ys = np.empty(2 * len(fn))
        zs = np.empty(2 * len(fn))
        for arr, k in ((xs, 0), (ys, 1), (zs, 2)):
            arr[0::2] = a[:, k]
            arr[1::2] = b[:, k]
        p = linesToVTK(str(vtk_dir / f"contacts_{index:05d}"), xs, ys, zs,
                       cellData={"normal_force": np.ascontiguousarray(fn)})
        out.append(("contacts", Path(p)))
    xe, ye, ze = fluid_grid["edges"]
    cell = {k: np.ascontiguousarray(v) for k, v in fluid_grid["cells"].items()}
    p = gridToVTK(str(vtk_dir / f"fluid_{index:05d}"), xe, ye, ze, cellData=cell)
    out.append(("fluid", Path(p)))
    return out


def write_pvd(vtk_dir: Path, entries: list[tuple[float, str, Path]]) -> None:
    """One ``.pvd`` time collection per kind (grains, contacts, fluid)."""
    kinds = sorted({k for _, k, _ in entries})
    for kind in kinds:
        lines = ['<?xml version="1.0"?>',
                 '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
                 "  <Collection>"]
        for t, k, p in entries:
            if k == kind:
                lines.append(f'    <DataSet timestep="{t:.9g}" group="" part="0" file="{p.name}"/>')
        lines += ["  </Collection>", "</VTKFile>", ""]
        with atomic_path(vtk_dir / f"{kind}.pvd") as tmp:
            tmp.write_text("\n".join(lines))
