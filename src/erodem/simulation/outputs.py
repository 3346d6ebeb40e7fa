"""Output writing of a run: the series, snapshots (HDF5 and VTK), the summary and run.h5.

:class:`RunOutputs` owns the files of a run folder (docs/outputs.md) and what it has
written so far (the snapshot list, the VTK collection), which it keeps in checkpoints,
so that a resumed run goes on with the same files. The file formats are those of
:mod:`erodem.io.outputs`.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from erodem import __version__
from erodem.io import outputs as io
from erodem.monitors import unwrapped_positions

log = logging.getLogger("erodem")

#: files of a run folder (docs/outputs.md)
SERIES_FILE = "timeseries.csv"
SUMMARY_FILE = "summary.json"
RUN_FILE = "run.h5"
#: the scenario as the user gave it, and as it ran (every default filled in)
SCENARIO_FILE = "scenario.toml"
RESOLVED_SCENARIO_FILE = "scenario.resolved.toml"


class RunOutputs:
    """The files of one run folder.

    Parameters
    ----------
    run_dir : Path
        The run folder (created).
    columns : list of str
        Columns of the series.
    """

    def __init__(self, run_dir: Path, columns: list[str]):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.columns = list(columns)
        #: (time [s], path) of every snapshot written
        self.snapshots: list[tuple[float, Path]] = []
        #: (time [s], kind, path) of every VTK file, for the .pvd collections
        self.vtk_entries: list[tuple[float, str, Path]] = []
        #: snapshot files a resumed run's checkpoint listed but the folder lacked (names)
        self.missing_snapshots: list[str] = []
        self._series: io.TimeSeriesWriter | None = None

    # ------------------------------------------------------------ scenario
    def write_scenario(self, text: str, resolved_toml: str) -> None:
        """The scenario text as given and the resolved scenario (TOML)."""
        (self.run_dir / SCENARIO_FILE).write_text(text)
        with io.atomic_path(self.run_dir / RESOLVED_SCENARIO_FILE) as tmp:
            tmp.write_text(resolved_toml)

    # ------------------------------------------------------------ series
    def open_series(self, resume_time: float | None = None) -> None:
        """Start the series (``resume_time``: keep the rows up to it, append after)."""
        self._series = io.TimeSeriesWriter(self.run_dir / SERIES_FILE, self.columns,
                                           resume_time=resume_time)

    def write_row(self, row: dict) -> None:
        self._series.write(row)

    def close_series(self) -> None:
        if self._series is not None:
            self._series.close()
            self._series = None

    # ------------------------------------------------------------ snapshots
    def snapshot(self, model) -> None:
        """Grains, contacts and fluid cells of the model now: HDF5 and VTK, and the .pvd
        collections."""
        eng, s = model.engine, model.engine.state
        k = self._next_snapshot_index()
        nb = eng.neighbors
        i, j = nb.contacts()
        active = nb.half_overlap > 0
        grains = {"id": s.ids, "position": s.x, "velocity": s.v, "radius": s.radius,
                  "fraction": s.fraction, "displacement": s.x - s.x_ref}
        if eng.walls.cell is not None:
            # the periodic cell: positions are in the cell (wrapped), the displacement is the
            # real one (x_ref moves with each wrap); the real paths are x + image * period
            grains["image"] = s.image
            grains["position_unwrapped"] = unwrapped_positions(s.x, s.image, eng.walls.period)
        contacts = {"id_pair": np.column_stack([s.ids[i], s.ids[j]]) if len(i) else np.zeros((0, 2), np.int64),
                    "normal_force": nb.normal_force[active]}
        f = model.fields
        fluid = {"porosity": model.porosity,
                 "velocity": f.velocity if f is not None else np.zeros(model.grid.shape + (3,)),
                 "pressure": f.pressure if f is not None else np.zeros(model.grid.shape)}
        path = self.run_dir / "snapshots" / f"snapshot_{k:05d}.h5"
        io.write_snapshot_h5(path, eng.time, grains, contacts, fluid)
        self.snapshots.append((eng.time, path))
        g = model.grid
        edges = (g.x0 + g.cell_size * np.arange(g.nx + 1), g.y0 + g.cell_size * np.arange(g.ny + 1),
                 g.z0 + g.cell_size * np.arange(g.nz + 1))
        cells = {"porosity": fluid["porosity"], "pressure": fluid["pressure"],
                 "velocity_z": fluid["velocity"][..., 2]}
        written = io.write_vtk_snapshot(self.run_dir / "vtk", k, grains,
                                        (s.x[i], s.x[j], nb.normal_force[active]),
                                        {"edges": edges, "cells": cells})
        self.vtk_entries += [(eng.time, kind, p) for kind, p in written]
        io.write_pvd(self.run_dir / "vtk", self.vtk_entries)

    def _next_snapshot_index(self) -> int:
        """One past the highest snapshot number written (``snapshot_00003.h5`` -> 4), the
        missing ones counted: a resumed run's new snapshots never take an old one's name."""
        names = [p.name for _, p in self.snapshots] + list(self.missing_snapshots)
        numbers = [int(n[len("snapshot_"):-len(".h5")]) for n in names
                   if n.startswith("snapshot_") and n.endswith(".h5") and n[len("snapshot_"):-len(".h5")].isdigit()]
        return max(numbers) + 1 if numbers else len(self.snapshots)

    # ------------------------------------------------------------ the end
    def finish(self, summary: dict, scenario_text: str, resolved_toml: str) -> dict:
        """Write ``summary.json`` (``summary`` plus the final mass loss) and ``run.h5``
        (the series, every snapshot, both scenarios); returns the summary."""
        series = io.read_series(self.run_dir / SERIES_FILE)
        summary = dict(summary)
        summary["final_mass_loss_percent"] = (float(series["mass_loss_percent"][-1])
                                              if len(series["time"]) else 0.0)
        io.write_json(self.run_dir / SUMMARY_FILE, summary)
        io.assemble_run_h5(self.run_dir / RUN_FILE, series, [p for _, p in self.snapshots],
                           scenario_text, {"status": summary["status"], "erodem version": __version__,
                                           "scenario_resolved": resolved_toml})
        return summary

    def series(self) -> dict[str, np.ndarray]:
        """The series written so far, by column."""
        return io.read_series(self.run_dir / SERIES_FILE)

    # ------------------------------------------------------------ checkpoint protocol
    def checkpoint_state(self) -> dict:
        """What has been written: the snapshots and the VTK files (by name and time)."""
        return {
            "snapshot_times": np.array([t for t, _ in self.snapshots], dtype=np.float64),
            "snapshot_files": [p.name for _, p in self.snapshots],
            "vtk_times": np.array([t for t, _, _ in self.vtk_entries], dtype=np.float64),
            "vtk_kinds": [k for _, k, _ in self.vtk_entries],
            "vtk_files": [p.name for _, _, p in self.vtk_entries],
        }

    def restore_state(self, saved) -> None:
        snap_dir, vtk_dir = self.run_dir / "snapshots", self.run_dir / "vtk"
        self.snapshots = [(float(t), snap_dir / name)
                          for t, name in zip(saved["snapshot_times"], saved["snapshot_files"])]
        # a run resumed elsewhere from its checkpoint and series alone (a study's state kept
        # between sessions holds no snapshots): the snapshots written before are not here.
        # The run goes on; run.h5 holds the snapshots there are, and the log names the rest.
        missing = [p.name for _, p in self.snapshots if not p.exists()]
        if missing:
            log.warning("%d snapshot file(s) written before the checkpoint are not in %s (%s): the "
                        "run goes on, and run.h5 holds only the snapshots there are", len(missing),
                        snap_dir, ", ".join(missing))
            self.snapshots = [(t, p) for t, p in self.snapshots if p.exists()]
        self.missing_snapshots = missing
        self.vtk_entries = [(float(t), str(k), vtk_dir / name) for t, k, name in
                            zip(saved["vtk_times"], saved["vtk_kinds"], saved["vtk_files"])
                            if (vtk_dir / name).exists()]
