"""Scenario -> specimen -> coupled model: what a run is made of, before it runs.

:func:`obtain_specimen` finds the run's specimen (a ready one, the run folder's cached
``specimen.h5``, a sample file, or a fresh packing of the scenario's ``[sample]``);
:func:`build_model` puts the DEM engine, the fluid grid and solver and the coupled model
together from a validated :class:`~erodem.config.scenario.Scenario`.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from erodem.config.scenario import Scenario, ScenarioError
from erodem.simulation.errors import RunError, RunFolderError
from erodem.threads import RUN_PARALLEL_MIN_GRAINS

log = logging.getLogger("erodem")


@dataclass(frozen=True)
class RunGeometry:
    """Where the sample stands (all in m): the container's axis and radius (``None`` in
    the periodic cell), its bottom, the sample height, and the periodic cell
    (``walls.cell``, a :class:`~erodem.domain.periodic.PeriodicCell`; ``None`` for the
    cylinder)."""

    center: tuple[float, float]
    container_radius: float | None
    z_bottom: float
    sample_height: float
    cell: object | None = None

    @property
    def periodic(self) -> bool:
        """Whether the sample is the periodic cell."""
        return self.cell is not None

    @property
    def area(self) -> float:
        """Cross-section [m^2]: the cell's W D, or the cylinder's pi R^2."""
        return self.cell.area if self.cell is not None else float(np.pi * self.container_radius ** 2)

    @property
    def period(self) -> np.ndarray:
        """(W, D, 0) [m] of the periodic cell, zeros for the cylinder (unwrapped
        positions: ``x + image * period``)."""
        return self.cell.period if self.cell is not None else np.zeros(3)


#: the checkpoint of a packing in progress in a run folder (:mod:`erodem.specimen.resume`):
#: a run killed while it packs resumes its packing from here
PACKING_CHECKPOINT_FILE = "packing.checkpoint.h5"


def obtain_specimen(scenario: Scenario, run_dir: Path, base_dir: Path, given=None):
    """The run's specimen (``state``, ``walls``, ``report.sample_height``).

    In order: a copy of ``given``; the run folder's ``specimen.h5`` (a resumed or repeated
    run); the scenario's ``sample.file``; a packing of ``[sample]`` (written to the run
    folder so that a resumed run starts from the same grains).
    """
    if given is not None:
        return copy.deepcopy(given)
    from erodem.specimen import generate, specimen_request
    from erodem.specimen.io import load_specimen, save_specimen

    cached = run_dir / "specimen.h5"
    if cached.exists():
        return load_specimen(cached)
    if scenario.sample.file is not None:
        path = scenario.sample.resolved_file(base_dir)
        if path.suffix.lower() not in (".h5", ".hdf5"):
            raise ScenarioError(
                f"sample.file = {str(path)!r}: a grain CSV must be packed first: `erodem pack` "
                "settles the grains and writes the specimen HDF5; then load that"
            )
        specimen = load_specimen(path)
    else:
        from erodem.engine import BlowUpError, TimestepError
        from erodem.simulation.errors import RunInterrupted
        from erodem.specimen.resume import (
            PackingCheckpoint,
            PackingInterrupted,
            PackingResumeError,
        )

        request = specimen_request(scenario, base_dir)
        checkpoint = PackingCheckpoint(run_dir / PACKING_CHECKPOINT_FILE)
        if checkpoint.path.exists():
            log.info("resuming the packing from %s", checkpoint.path)
        else:
            log.info("packing the specimen (%d grains expected)", request.estimate.grains)
        try:
            specimen = generate(request.spec, dem=request.dem, threads=scenario.dem.threads,
                                checkpoint=checkpoint)
        except (BlowUpError, TimestepError) as err:
            raise RunError(f"packing the specimen failed: {err}") from None
        except PackingResumeError as err:
            raise RunFolderError(f"{err} (or give --overwrite)") from None
        except PackingInterrupted as err:
            raise RunInterrupted(f"packing the specimen {err}: --resume continues the packing, then the run",
                                 err.signum, 0.0) from None
        log.info("%s", specimen.report.table())
        save_specimen(specimen, cached)
        checkpoint.discard()
        return specimen
    save_specimen(specimen, cached)
    return specimen


def specimen_rest_record(specimen) -> dict:
    """Whether the run's specimen reached the packing's equilibrium criterion (summary.json
    ``specimen``): ``at_rest``, the unbalanced-force ratio and its measure, the largest
    overlap, and the packer's note when it did not."""
    report = getattr(specimen, "report", None)
    if report is None or not hasattr(report, "converged"):
        return {"at_rest": None, "note": "a specimen without a packing report"}
    record = {
        "at_rest": bool(report.converged),
        "unbalanced_force_ratio": float(report.unbalanced_force_ratio),
        "max_overlap_ratio": float(report.max_overlap_ratio),
    }
    spec = getattr(specimen, "spec", None)
    if spec is not None:
        record["unbalanced_force_measure"] = spec.packing.unbalanced_force_measure
        record["unbalanced_force_tol"] = float(spec.packing.unbalanced_force_tol)
    if not report.converged:
        record["note"] = str(report.note)
    return record


def specimen_stress_record(specimen, *, drag: str = "di_felice", pressure_gradient_force: bool = True) -> dict:
    """The specimen's effective stress by fraction, alpha and the critical gradients
    (summary.json ``stress_partition``; :func:`erodem.specimen.stress.stress_partition`):
    the packing report's, or evaluated on the specimen if its report has none; with
    ``free_fines``, where its fines touching nothing float under the run's coupling (``drag``,
    ``pressure_gradient_force``; :func:`erodem.coupling.flotation.specimen_free_fines`, as ``erodem assess``
    gives it)."""
    report = getattr(specimen, "report", None)
    record = getattr(report, "stress_partition", None)
    if not record:
        from erodem.specimen.stress import stress_partition

        try:
            record = stress_partition(specimen).to_dict()
        except (ValueError, ZeroDivisionError, AttributeError, TypeError) as err:
            return {"note": f"not evaluated: {err}"}
    from types import SimpleNamespace

    from erodem.coupling.flotation import specimen_free_fines

    try:
        stress = SimpleNamespace(fines=record["fines"], porosity=record["porosity"],
                                 specific_gravity=record["specific_gravity"])
        free = specimen_free_fines(specimen, stress, drag=drag, pressure_gradient_force=pressure_gradient_force)
    except (KeyError, ValueError, ZeroDivisionError, AttributeError, TypeError, RuntimeError) as err:
        free = {"note": f"not evaluated: {err}"}
    return {**record, "free_fines": free}


def warn_if_not_at_rest(specimen, rest: float = 0.0) -> None:
    """Say on the console when the run starts from a specimen that is not at rest: its first
    ramp step then reads the packing's unfinished settling, not the soil's response, unless
    a rest (``loading.gradient.rest`` = ``rest`` [s] > 0) settles it under water first."""
    record = specimen_rest_record(specimen)
    if record["at_rest"] is False:
        if rest > 0.0:
            log.warning("the specimen is NOT at rest (%s): it settles under water in the rest of "
                        "%g s at i = 0 before the ramp (loading.gradient.rest); summary.json's \"rest\" "
                        "says how far (its fines' speed and the outlet velocity at its end)",
                        record.get("note", ""), rest)
            return
        log.warning("the specimen is NOT at rest (%s): the run starts from a packing that did not "
                    "reach its equilibrium criterion, so its first gradient step reads the settling "
                    "still under way; pack it again with a larger sample.packing.max_steps (see "
                    "docs/specimen.md, \"Stage log\"), or let it settle under water first "
                    "(loading.gradient.rest, docs/outputs.md). summary.json records this under \"specimen\"",
                    record.get("note", ""))


def build_model(scenario: Scenario, specimen):
    """The coupled model of ``scenario`` on ``specimen``; returns (model, geometry).

    The lid is taken off (``sample.lid_at_seepage = "removed"``, the default) or kept
    where the packing left it (``"fixed"``), the scenario's friction set on grains and walls, the
    specimen's contact histories applied, and the fluid grid laid over the sample.
    """
    from erodem.contact.linear import CONTACT_MODELS
    from erodem.coupling.cfddem import CoupledModel
    from erodem.engine import DEMEngine
    from erodem.fluid.grid import FluidGrid
    from erodem.fluid.solver import PorousFlowSolver
    from erodem.schedules import GradientSchedule

    sc = scenario
    state, walls = specimen.state, specimen.walls
    if "lid" in walls.names and sc.sample.lid_at_seepage == "removed":
        walls.remove("lid")  # sample.lid_at_seepage: "removed" (open outlet) or "fixed"
    for w in walls.planes + walls.cylinders:
        w.friction = sc.dem.wall_friction
    state.friction[:] = sc.dem.friction
    if sc.dem.fixed:
        state.fixed[:] = 1
    contact = CONTACT_MODELS[sc.dem.contact_model].from_scenario(sc.dem)
    engine = DEMEngine(state, walls, contact, dt=sc.reference_timestep, local_damping=sc.dem.local_damping,
                       threads=sc.dem.threads, force_timestep=sc.dem.force_timestep,
                       fast_math=sc.dem.fast_math, parallel_min_grains=RUN_PARALLEL_MIN_GRAINS)
    if getattr(specimen, "contacts", None) is not None:
        specimen.contacts.apply(engine)  # the specimen's friction forces (the lid's are gone)
    erosion_height = None
    if "lid" in walls.names and sc.sample.lid_at_seepage == "screen":
        opening = sc.sample.screen_opening or screen_opening_of(state)
        engine.screen_wall("lid", 0.5 * opening)
        erosion_height = float(walls["lid"].point[2])  # what passes the screen has left the sample
    if sc.auto_timestep:  # dt_f / k under the bound of the specimen's contacts (docs/dem.md)
        engine.set_auto_timestep(sc.dem.timestep_safety, quantum=sc.fluid_timestep)
    geometry, grid = _geometry_and_grid(sc, walls, float(specimen.report.sample_height), FluidGrid)
    solver = PorousFlowSolver(grid, density=sc.fluid.density, viscosity=sc.fluid.viscosity,
                              mode=sc.fluid.mode)
    model = CoupledModel(engine, grid, solver, interval=sc.exchange_interval or round(sc.fluid_timestep / engine.dt),
                         gradient=GradientSchedule.from_config(sc.loading.gradient),
                         method=sc.fluid.porosity_method, drag=sc.coupling.drag,
                         drag_update=sc.coupling.drag_update,
                         porosity_rate=sc.coupling.porosity_rate,
                         porosity_filter_time=sc.coupling.porosity_filter_time,
                         pressure_gradient_force=sc.coupling.pressure_gradient_force,
                         erosion_height=erosion_height)
    return model, geometry


def _geometry_and_grid(sc: Scenario, walls, sample_height: float, grid_class):
    """The run's :class:`RunGeometry` and fluid grid: over the cylinder (its axis and
    radius), or covering the periodic cell exactly (``walls.cell``; the fluid cells must
    divide its periods)."""
    z_bottom = float(walls["bottom"].point[2])
    if walls.cell is not None:
        if sc.output.measurement_radius is not None:
            raise ScenarioError(
                f"output.measurement_radius = {sc.output.measurement_radius!r}: the specimen is a "
                f"periodic cell, which measures in three height slabs of its whole cross-section, "
                f"not spheres (docs/periodic.md); remove it")
        geometry = RunGeometry(center=(0.0, 0.0), container_radius=None, z_bottom=z_bottom,
                               sample_height=sample_height, cell=walls.cell)
        try:
            grid = grid_class.periodic_cell(walls.cell, sample_height=sample_height,
                                            cell_size=sc.fluid.cell_size, headroom=sc.fluid.headroom,
                                            z_bottom=z_bottom)
        except ValueError as err:  # the cell size does not divide the periods
            raise ScenarioError(str(err)) from None
        return geometry, grid
    cyl = walls.cylinders[0]
    geometry = RunGeometry(center=(float(cyl.center[0]), float(cyl.center[1])),
                           container_radius=float(cyl.radius), z_bottom=z_bottom,
                           sample_height=sample_height)
    grid = grid_class(radius=cyl.radius, sample_height=geometry.sample_height,
                      cell_size=sc.fluid.cell_size, headroom=sc.fluid.headroom,
                      center_x=geometry.center[0], center_y=geometry.center[1],
                      z_bottom=geometry.z_bottom)
    return geometry, grid


def screen_opening_of(state) -> float:
    """The default screen opening [m]: the geometric mean of the two grain diameters around
    the widest gap between the fractions' sizes (7.5 / 0.75 mm: 2.37 mm), so that the
    finer fractions pass and the coarser rest on the screen."""
    sizes = sorted({float(2.0 * state.radius[state.fraction == f].max()) for f in np.unique(state.fraction)})
    if len(sizes) < 2:
        raise ScenarioError('sample.lid_at_seepage = "screen": the specimen has one fraction, so no '
                            "default opening; give sample.screen_opening [m]")
    ratios = [b / a for a, b in zip(sizes[:-1], sizes[1:])]
    k = int(np.argmax(ratios))
    return float(np.sqrt(sizes[k] * sizes[k + 1]))


def exchange_count(duration: float, fluid_dt: float) -> int:
    """Whole exchanges in ``duration`` [s] (the nearest count: 0.01 s / 2e-5 s = 500)."""
    from erodem.coupling.cfddem import EXCHANGE_COUNT_ROUNDING

    return int(np.floor(duration / fluid_dt + 0.5 + EXCHANGE_COUNT_ROUNDING))
