"""Monitor-row assembly: one row of ``timeseries.csv`` from the coupled model's state.

:class:`SeriesRows` holds what the rows are measured against (the initial masses, the
fine fraction, the tracked grains, the measurement spheres, the chosen fluid cells) and
turns the model's state into a row of :data:`COLUMNS` (SI units; docs/outputs.md) with
the monitors of :mod:`erodem.monitors`. The bookkeeping is fixed at the start of a run
and kept in its checkpoints.
"""

from __future__ import annotations

import math

import numpy as np

from erodem.monitors import (MeasurementSlabs, MeasurementSpheres, contact_statistics, fine_fraction_of,
                             pick_tracked_grains)
from erodem.simulation.errors import RunError

#: columns of timeseries.csv (SI units; docs/outputs.md)
BASE_COLUMNS = [
    "time", "gradient", "outlet_velocity", "inlet_velocity",
    "porosity_region_1", "porosity_region_2", "porosity_region_3", "porosity_mean",
    "skeleton_porosity_mean", "porosity_middle_cells", "cell_porosity_1", "cell_porosity_2", "cell_porosity_3",
    "seepage_velocity_1", "seepage_velocity_2", "seepage_velocity_3",
    "mass_loss_percent", "mass_loss_coarse_percent", "mass_loss_fine_percent",
    "n_grains", "n_eroded", "n_contacts", "coordination_number", "mean_normal_force", "max_normal_force",
    "n_contacts_coarse_coarse", "n_contacts_coarse_fine", "n_contacts_fine_fine", "n_contacts_grain_wall",
    "mean_normal_force_coarse_coarse", "mean_normal_force_coarse_fine",
    "mean_normal_force_fine_fine", "mean_normal_force_grain_wall",
    "max_normal_force_coarse_coarse", "max_normal_force_coarse_fine",
    "max_normal_force_fine_fine", "max_normal_force_grain_wall",
    "fines_mean_vertical_velocity", "fines_rising_percent", "coarse_mean_vertical_velocity",
]
#: labels of the tracked grains: six coarse, six fine (SPEC section 7)
TRACKED = [f"C{k}" for k in range(1, 7)] + [f"F{k}" for k in range(1, 7)]
COLUMNS = BASE_COLUMNS + [f"speed_{lab}" for lab in TRACKED]
#: columns whose non-finite value stops the run (a blow-up the kernels did not catch)
FINITE_COLUMNS = ("outlet_velocity", "porosity_mean", "mass_loss_percent")


class SeriesRows:
    """Rows of the time series of one run.

    Parameters
    ----------
    model : CoupledModel
        The run's model at its start (the bookkeeping is taken from its grains).
    geometry : RunGeometry
        The container and sample (:class:`erodem.simulation.build.RunGeometry`).
    seed : int
        Picks the tracked grains.
    measurement_radius : float, optional
        Radius of the three measurement spheres [m] (default: 0.4 x the diameter); the
        periodic cell has none (its regions are three height slabs of the whole cell,
        :class:`~erodem.monitors.MeasurementSlabs`).
    """

    def __init__(self, model, geometry, seed: int, measurement_radius: float | None = None):
        self.regions = measurement_regions(geometry, measurement_radius)
        grid = model.grid
        # the chosen fluid cells: on the axis at the centres of the three regions
        self.chosen_cells = grid.locate(self.regions.centres)
        mid = np.array([[geometry.center[0], geometry.center[1],
                         geometry.z_bottom + 0.5 * geometry.sample_height]])
        self.middle_layer = int(grid.locate(mid)[0, 2])
        s = model.engine.state
        #: fraction index of the fines (the smallest mean radius; -1 for one fraction)
        self.fine_fraction = fine_fraction_of(s.fraction, s.radius)
        is_fine = s.fraction == self.fine_fraction
        m = s.mass
        self.initial_mass = _total(m)
        self.initial_mass_coarse = _total(m[~is_fine])
        self.initial_mass_fine = _total(m[is_fine])
        self.initial_grains = int(s.n)
        #: label -> persistent grain id
        self.tracked = pick_tracked_grains(s.ids, s.x[:, 2], is_fine, seed)

    # ------------------------------------------------------------ a row
    def row(self, model) -> dict:
        """The row of the model's current state (``time`` [s] first; see :data:`COLUMNS`).

        Raises :class:`RunError` when a column of :data:`FINITE_COLUMNS` is not finite.
        """
        eng, s = model.engine, model.engine.state
        is_fine = s.fraction == self.fine_fraction
        m = s.mass
        por = self.regions.porosity(s.x, s.radius)
        fields, grid = model.fields, model.grid
        n_cells = model.porosity if fields is not None else _initial_cell_porosity(model)
        mid = grid.inside_volume[:, :, self.middle_layer]
        row = {
            # the gradient the grains felt up to now: the last exchange's (at the end of a
            # ramp step, the next step's value i(t) has not been applied yet)
            "time": eng.time,
            "gradient": model.last.gradient if model.last is not None else model.gradient_at(eng.time),
            "outlet_velocity": model.outlet_velocity if fields is not None else 0.0,
            "inlet_velocity": (fields.inlet_flux / grid.container_area) if fields is not None else 0.0,
            "porosity_region_1": por[0], "porosity_region_2": por[1], "porosity_region_3": por[2],
            "porosity_mean": float(np.mean(por)),
            # the same regions with the coarse skeleton's solid only: it changes when the
            # skeleton moves, not when fines leave (report/critical.py's expansion measure)
            "skeleton_porosity_mean": float(np.mean(self.regions.porosity(s.x[~is_fine], s.radius[~is_fine]))),
            "porosity_middle_cells": float((n_cells[:, :, self.middle_layer] * mid).sum() / mid.sum()),
            "mass_loss_percent": _loss(_total(m), self.initial_mass),
            "mass_loss_coarse_percent": _loss(_total(m[~is_fine]), self.initial_mass_coarse),
            "mass_loss_fine_percent": _loss(_total(m[is_fine]), self.initial_mass_fine),
            "n_grains": s.n, "n_eroded": model.eroded.count,
        }
        # every fine, not six tracked ones: initiation reads as the fines turning from settling
        # (negative) to rising, and a heave as the coarse grains' mean going up
        vz_fine, vz_coarse = s.v[is_fine, 2], s.v[~is_fine, 2]
        row["fines_mean_vertical_velocity"] = float(vz_fine.mean()) if vz_fine.size else None
        row["fines_rising_percent"] = 100.0 * float(np.mean(vz_fine > 0.0)) if vz_fine.size else None
        row["coarse_mean_vertical_velocity"] = float(vz_coarse.mean()) if vz_coarse.size else None
        for k, (i, j, kk) in enumerate(self.chosen_cells, start=1):
            row[f"cell_porosity_{k}"] = float(n_cells[i, j, kk])
            row[f"seepage_velocity_{k}"] = float(fields.velocity[i, j, kk, 2]) if fields is not None else 0.0
        nb = eng.neighbors
        stats = contact_statistics(nb.first, nb.col, nb.half_overlap, nb.normal_force, is_fine,
                                   np.concatenate([eng.plane_fn, eng.cyl_fn]))
        row["n_contacts"] = stats["all"]["count"]
        row["coordination_number"] = stats["coordination_number"]
        row["mean_normal_force"] = stats["all"]["mean_normal_force"]
        row["max_normal_force"] = stats["all"]["max_normal_force"]
        for pt in ("coarse_coarse", "coarse_fine", "fine_fine", "grain_wall"):
            row[f"n_contacts_{pt}"] = stats[pt]["count"]
            row[f"mean_normal_force_{pt}"] = stats[pt]["mean_normal_force"]
            row[f"max_normal_force_{pt}"] = stats[pt]["max_normal_force"]
        # the ids need not ascend with the slots (dem.grain_order = "spatial"): a tracked grain
        # is found by comparison, O(n) for each of the few tracked labels, no sort
        for lab in TRACKED:
            gid = self.tracked.get(lab)
            slot = np.flatnonzero(s.ids == gid) if gid is not None else ()
            row[f"speed_{lab}"] = float(np.linalg.norm(s.v[slot[0]])) if len(slot) else None  # None: not tracked, or eroded
        for k in FINITE_COLUMNS:
            if not math.isfinite(row[k]):
                raise RunError(f"non-finite {k} = {row[k]} at t = {row['time']:.6g} s")
        return row

    # ------------------------------------------------------------ checkpoint protocol
    def checkpoint_state(self) -> dict:
        """The bookkeeping the rows are measured against."""
        labels = sorted(self.tracked)
        return {"initial_mass": self.initial_mass, "initial_mass_coarse": self.initial_mass_coarse,
                "initial_mass_fine": self.initial_mass_fine, "initial_grains": self.initial_grains,
                "fine_fraction": self.fine_fraction, "tracked_labels": labels,
                "tracked_ids": np.array([self.tracked[k] for k in labels], dtype=np.int64)}

    def restore_state(self, saved) -> None:
        self.initial_mass = float(saved["initial_mass"])
        self.initial_mass_coarse = float(saved["initial_mass_coarse"])
        self.initial_mass_fine = float(saved["initial_mass_fine"])
        self.initial_grains = int(saved["initial_grains"])
        self.fine_fraction = int(saved["fine_fraction"])
        labels = saved.get("tracked_labels", [])
        ids = np.asarray(saved.get("tracked_ids", np.zeros(0, np.int64)))
        self.tracked = {str(k): int(i) for k, i in zip(labels, ids)}


def measurement_regions(geometry, measurement_radius: float | None = None):
    """The three measurement regions of a run (1 = top ... 3 = bottom): spheres on the
    cylinder's axis (:class:`~erodem.monitors.MeasurementSpheres`), or in the periodic cell
    three height slabs of its whole cross-section (:class:`~erodem.monitors.MeasurementSlabs`)."""
    if getattr(geometry, "cell", None) is not None:
        if measurement_radius is not None:
            raise RunError("output.measurement_radius: the periodic cell measures in slabs, not "
                           "spheres (docs/periodic.md); remove it")
        return MeasurementSlabs.for_cell(geometry.area, geometry.z_bottom, geometry.sample_height,
                                         geometry.center)
    return MeasurementSpheres.for_container(
        geometry.center, geometry.container_radius, geometry.z_bottom, geometry.sample_height,
        radius=measurement_radius,
    )


def _total(mass: np.ndarray) -> float:
    """The grains' total mass [kg], exactly rounded (``math.fsum``): the same bits in any
    order of the grains, so a run resumed in another slot order (``dem.grain_order``), or
    with no grain lost, reads a loss of exactly 0, not one ulp of the total (1e-14 %)."""
    return math.fsum(mass.tolist())


def _loss(mass: float, initial: float) -> float:
    """Mass loss [%] of ``initial`` (0 for an empty fraction)."""
    return 100.0 * (1.0 - mass / initial) if initial else 0.0


def _initial_cell_porosity(model) -> np.ndarray:
    """Cell porosity before the first exchange (from the grains, no clamp counted)."""
    from erodem.coupling.mapping import cell_porosity, grain_cell_weights

    s = model.engine.state
    w = grain_cell_weights(model.grid, s.x, s.radius, model.method)
    return cell_porosity(model.grid, w, s.volume, floor=model.porosity_floor, warn=False)[0]
