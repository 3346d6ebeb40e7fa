"""A seepage-erosion run: scenario -> specimen -> coupled model -> monitors -> outputs.

    sim = Simulation.from_config("case.toml", run_dir="run")
    sim.run()
    sim.report()

The loop advances one coupling cycle at a time (exchange + ``interval`` DEM
steps). Series rows, snapshots and checkpoints are written on
:class:`~erodem.schedules.TimeInterval` schedules. A checkpoint rebuilds the
Verlet list first, so that a resumed run continues from exactly the state the
uninterrupted one had (same thread count): its series equals the uninterrupted
one and no row is lost or duplicated.
"""

from __future__ import annotations

import logging
import math
import time as _time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from erodem import __version__
from erodem.config.scenario import Scenario, ScenarioError, load_scenario, parse_scenario_text
from erodem.io import outputs
from erodem.monitors import MeasurementSpheres, contact_statistics, pick_tracked_grains
from erodem.schedules import GradientSchedule, TimeInterval

log = logging.getLogger("erodem")

#: the embedded quick default scenario of ``erodem run`` (a few minutes on 2 cores):
#: a small gap-graded specimen (4 mm / 0.8 mm, 4:1 by mass; the reference 7.5 / 0.75 mm
#: soil jams in so narrow a tube) at a gradient above Terzaghi's i_c, so that the
#: specimen responds within the short run
DEFAULT_SCENARIO = """
name = "quick default: small gap-graded specimen (4 mm / 0.8 mm, 4:1), i = 2"
seed = 1

[sample]
container = { diameter = 0.016, height = 0.016 }
grading = [ { diameter = 4.0e-3, mass_fraction = 0.8 }, { diameter = 0.8e-3, mass_fraction = 0.2 } ]
density = 2650.0
porosity = 0.40
# a short settling budget: the quick run starts from a nearly settled specimen
packing = { max_steps = 60000 }

[dem]
timestep = 2e-7
effective_modulus = 1e8
stiffness_ratio = 1.25
friction = 0.5
wall_friction = 0.5

[fluid]
cell_size = 4e-3
headroom = 0.008
porosity_method = "exact"

[coupling]
interval = 100

[loading]
gradient = { kind = "constant", value = 2.0 }
duration = 0.04

[output]
interval = 1e-3
snapshot_interval = 1e-2
checkpoint_interval = 1e-2
"""

#: columns of timeseries.csv (SI units; docs/outputs.md)
BASE_COLUMNS = [
    "time", "gradient", "outlet_velocity", "inlet_velocity",
    "porosity_region_1", "porosity_region_2", "porosity_region_3", "porosity_mean",
    "porosity_middle_cells", "cell_porosity_1", "cell_porosity_2", "cell_porosity_3",
    "seepage_velocity_1", "seepage_velocity_2", "seepage_velocity_3",
    "mass_loss_percent", "mass_loss_coarse_percent", "mass_loss_fine_percent",
    "n_grains", "n_eroded", "n_contacts", "coordination_number", "mean_normal_force", "max_normal_force",
    "n_contacts_coarse_coarse", "n_contacts_coarse_fine", "n_contacts_fine_fine", "n_contacts_grain_wall",
    "mean_normal_force_coarse_coarse", "mean_normal_force_coarse_fine",
    "mean_normal_force_fine_fine", "mean_normal_force_grain_wall",
    "max_normal_force_coarse_coarse", "max_normal_force_coarse_fine",
    "max_normal_force_fine_fine", "max_normal_force_grain_wall",
]
TRACKED = [f"C{k}" for k in range(1, 7)] + [f"F{k}" for k in range(1, 7)]
COLUMNS = BASE_COLUMNS + [f"speed_{lab}" for lab in TRACKED]


class RunError(RuntimeError):
    """A run stopped: the message is the diagnosis; outputs so far are kept."""


@dataclass
class _Bookkeeping:
    initial_mass: float
    initial_mass_coarse: float
    initial_mass_fine: float
    initial_grains: int
    fine_fraction: int
    tracked: dict


class Simulation:
    """One seepage run of a validated :class:`Scenario` into ``run_dir``."""

    def __init__(self, scenario: Scenario, run_dir: str | Path = "erodem-run",
                 *, scenario_text: str | None = None, base_dir: Path | None = None,
                 specimen=None):
        self.scenario = scenario
        #: a ready specimen (state, walls, report.sample_height) to use instead of the
        #: scenario's [sample] (tests, scripted studies)
        self.given_specimen = specimen
        self.run_dir = Path(run_dir)
        self.scenario_text = scenario_text or ""
        self.base_dir = base_dir or Path.cwd()
        self.model = None

    @classmethod
    def from_config(cls, source: str | Path | None = None, run_dir: str | Path = "erodem-run"):
        """Load a scenario file (``None``: the embedded default)."""
        if source is None:
            return cls(parse_scenario_text(DEFAULT_SCENARIO), run_dir, scenario_text=DEFAULT_SCENARIO)
        path = Path(source)
        scenario = load_scenario(path)
        return cls(scenario, run_dir, scenario_text=path.read_text(), base_dir=path.parent)

    # ------------------------------------------------------------------ build
    def _specimen(self):
        if self.given_specimen is not None:
            import copy

            return copy.deepcopy(self.given_specimen)
        from erodem.specimen import DemSettings, SampleSpec, generate
        from erodem.specimen.io import load_specimen, save_specimen

        cached = self.run_dir / "specimen.h5"
        if cached.exists():
            return load_specimen(cached)
        sc = self.scenario
        if sc.sample.file is not None:
            path = Path(sc.sample.file)
            if not path.is_absolute():
                path = self.base_dir / path
            if not path.exists():
                raise ScenarioError(f"sample.file = {str(path)!r}: no such file")
            if path.suffix in (".h5", ".hdf5"):
                specimen = load_specimen(path)
            else:
                raise ScenarioError(
                    f"sample.file = {str(path)!r}: pack a grain CSV first with `erodem pack` "
                    "(it settles the grains and writes the specimen HDF5), then load that"
                )
        else:
            doc = sc.to_toml_dict()
            spec = SampleSpec.from_scenario(doc)
            dem = DemSettings(timestep=sc.dem.timestep, effective_modulus=sc.dem.effective_modulus,
                              stiffness_ratio=sc.dem.stiffness_ratio, friction=sc.dem.friction,
                              wall_friction=sc.dem.wall_friction)
            from erodem.engine import BlowUpError, TimestepError

            log.info("packing the specimen (%s)", spec.container_diameter)
            try:
                specimen = generate(spec, dem=dem, threads=sc.dem.threads)
            except (BlowUpError, TimestepError) as err:
                raise RunError(f"packing the specimen failed: {err}") from None
            log.info("%s", specimen.report.table())
        save_specimen(specimen, cached)
        return specimen

    def build(self):
        """Specimen, DEM engine, fluid grid and solver, coupled model."""
        from erodem.contact.linear import LinearContactModel
        from erodem.coupling.cfddem import CoupledModel
        from erodem.engine import DEMEngine
        from erodem.fluid.grid import FluidGrid
        from erodem.fluid.solver import PorousFlowSolver

        sc = self.scenario
        specimen = self._specimen()
        state, walls = specimen.state, specimen.walls
        if "lid" in walls.names:
            walls.remove("lid")
        for w in walls.planes + walls.cylinders:
            w.friction = sc.dem.wall_friction
        state.friction[:] = sc.dem.friction
        if sc.dem.fixed:
            state.fixed[:] = 1
        model = LinearContactModel(
            effective_modulus=sc.dem.effective_modulus, stiffness_ratio=sc.dem.stiffness_ratio,
            normal_damping=sc.dem.normal_damping, shear_damping=sc.dem.shear_damping,
        )
        engine = DEMEngine(state, walls, model, dt=sc.dem.timestep, local_damping=sc.dem.local_damping,
                           threads=sc.dem.threads, force_timestep=sc.dem.force_timestep)
        if getattr(specimen, "contacts", None) is not None:
            specimen.contacts.apply(engine)  # the specimen's friction forces (the lid's are gone)
        cyl = walls.cylinders[0]
        self.container_radius = cyl.radius
        self.center = cyl.center
        self.z_bottom = walls["bottom"].point[2]
        self.sample_height = float(specimen.report.sample_height)
        grid = FluidGrid(radius=cyl.radius, sample_height=self.sample_height,
                         cell_size=sc.fluid.cell_size, headroom=sc.fluid.headroom,
                         center_x=cyl.center[0], center_y=cyl.center[1], z_bottom=self.z_bottom)
        solver = PorousFlowSolver(grid, density=sc.fluid.density, viscosity=sc.fluid.viscosity,
                                  mode=sc.fluid.mode)
        self.schedule = GradientSchedule.from_config(sc.loading.gradient)
        self.model = CoupledModel(engine, grid, solver, interval=sc.coupling.interval,
                                  gradient=self.schedule, method=sc.fluid.porosity_method,
                                  porosity_rate=sc.coupling.porosity_rate,
                                  porosity_filter_time=sc.coupling.porosity_filter_time)
        self.specimen = specimen
        self.regions = MeasurementSpheres.for_container(
            self.center, self.container_radius, self.z_bottom, self.sample_height,
            radius=sc.output.measurement_radius,
        )
        # the chosen fluid cells: on the axis at the centres of the three regions
        self.chosen_cells = grid.locate(self.regions.centres)
        k_mid = grid.locate(np.array([[self.center[0], self.center[1],
                                       self.z_bottom + 0.5 * self.sample_height]]))[0, 2]
        self.middle_layer = int(k_mid)
        return self.model

    def _bookkeeping(self) -> _Bookkeeping:
        s = self.model.engine.state
        fractions = np.unique(s.fraction)
        mean_r = [s.radius[s.fraction == f].mean() for f in fractions]
        fine = int(fractions[int(np.argmin(mean_r))]) if len(fractions) > 1 else -1
        is_fine = s.fraction == fine
        m = s.mass
        tracked = pick_tracked_grains(s.ids, s.x[:, 2], is_fine, self.scenario.seed)
        return _Bookkeeping(float(m.sum()), float(m[~is_fine].sum()), float(m[is_fine].sum()),
                            int(s.n), fine, tracked)

    # ------------------------------------------------------------------ run
    def run(self, *, resume: bool = False, progress: bool = True) -> dict:
        """Run (or resume) the scenario; returns the summary (also in summary.json)."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        handler = logging.FileHandler(self.run_dir / "run.log")
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)
        try:
            return self._run(resume, progress)
        finally:
            log.removeHandler(handler)
            handler.close()

    def _run(self, resume: bool, progress: bool) -> dict:
        sc = self.scenario
        (self.run_dir / "scenario.toml").write_text(self.scenario_text)
        ckpt = self.run_dir / "checkpoint.h5"
        if resume and not ckpt.exists():
            raise RunError(f"--resume: no checkpoint in {self.run_dir}")
        model = self.build()
        eng = model.engine
        import numba

        warn_if_oversubscribed(numba.get_num_threads())
        self.books = self._bookkeeping()
        series_every = TimeInterval(sc.output.interval)
        snap_every = TimeInterval(sc.output.snapshot_interval)
        ckpt_every = TimeInterval(sc.output.checkpoint_interval)
        self.snapshots: list[tuple[float, Path]] = []
        self.vtk_entries: list = []
        wall0 = _time.perf_counter()
        steps0 = 0
        if resume:
            t_ck = self._load_checkpoint(ckpt, (series_every, snap_every, ckpt_every))
            log.info("resumed from t = %.6g s", t_ck)
            series = outputs.TimeSeriesWriter(self.run_dir / "timeseries.csv", COLUMNS, resume_time=t_ck)
            steps0 = eng.steps
        else:
            series = outputs.TimeSeriesWriter(self.run_dir / "timeseries.csv", COLUMNS)
            log.info("run %r: %d grains, H = %.4g m, grid %s", sc.name, eng.state.n,
                     self.sample_height, model.grid.shape)
        n_total = int(math.floor(sc.loading.duration / model.fluid_dt + 0.5 + 1e-9))
        n_done = int(round(eng.time / model.fluid_dt))
        bar = _progress(progress, n_total, n_done)
        status = "completed"
        try:
            if n_done == 0:
                self._write_row(series, model)
                series_every.advance(eng.time)
            while n_done < n_total:
                model.advance(n_exchanges=1)
                n_done += 1
                t = eng.time
                if series_every.due(t, model.fluid_dt) or n_done == n_total:
                    row = self._write_row(series, model)
                    series_every.advance(t)
                    bar.set_postfix_str(
                        f"t={t:.4g}s i={row['gradient']:.3g} loss={row['mass_loss_percent']:.3g}% "
                        f"{(eng.steps - steps0) / max(_time.perf_counter() - wall0, 1e-9):.3g} steps/s",
                        refresh=False)
                if snap_every.due(t, model.fluid_dt) or n_done == n_total:
                    self._snapshot(model)
                    snap_every.advance(t)
                if ckpt_every.due(t, model.fluid_dt) and n_done < n_total:
                    ckpt_every.advance(t)  # saved advanced, so a resume does not repeat it
                    self._save_checkpoint(ckpt, (series_every, snap_every, ckpt_every))
                bar.update(1)
        except Exception as err:  # a blow-up or any failure: keep what was written, diagnose
            from erodem.engine import BlowUpError, TimestepError

            status = f"failed: {err}"
            log.error("run stopped at t = %.6g s: %s", eng.time, err)
            if not isinstance(err, (BlowUpError, TimestepError)):
                raise
        finally:
            bar.close()
            series.close()
        wall = _time.perf_counter() - wall0
        summary = self._finish(status, wall, eng.steps - steps0)
        if status != "completed":
            raise RunError(f"{status} (outputs so far are in {self.run_dir})")
        return summary

    # ------------------------------------------------------------------ monitors
    def _row(self, model) -> dict:
        eng, s, b = model.engine, model.engine.state, self.books
        is_fine = s.fraction == b.fine_fraction
        m = s.mass
        loss = 100.0 * (1.0 - m.sum() / b.initial_mass)
        loss_c = 100.0 * (1.0 - m[~is_fine].sum() / b.initial_mass_coarse) if b.initial_mass_coarse else 0.0
        loss_f = 100.0 * (1.0 - m[is_fine].sum() / b.initial_mass_fine) if b.initial_mass_fine else 0.0
        por = self.regions.porosity(s.x, s.radius)
        fields = model.fields
        grid = model.grid
        n_cells = model.porosity if fields is not None else self._initial_cell_porosity(model)
        vol = grid.inside_volume
        mid = vol[:, :, self.middle_layer]
        row = {
            "time": eng.time, "gradient": model.gradient_at(eng.time),
            "outlet_velocity": model.outlet_velocity if fields is not None else 0.0,
            "inlet_velocity": (fields.inlet_flux / grid.container_area) if fields is not None else 0.0,
            "porosity_region_1": por[0], "porosity_region_2": por[1], "porosity_region_3": por[2],
            "porosity_mean": float(np.mean(por)),
            "porosity_middle_cells": float((n_cells[:, :, self.middle_layer] * mid).sum() / mid.sum()),
            "mass_loss_percent": loss, "mass_loss_coarse_percent": loss_c,
            "mass_loss_fine_percent": loss_f, "n_grains": s.n, "n_eroded": model.eroded.count,
        }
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
        slots = np.searchsorted(s.ids, [b.tracked.get(lab, -1) for lab in TRACKED])
        for lab, slot in zip(TRACKED, slots):
            gid = b.tracked.get(lab)
            if gid is not None and slot < s.n and s.ids[slot] == gid:
                row[f"speed_{lab}"] = float(np.linalg.norm(s.v[slot]))
            else:
                row[f"speed_{lab}"] = None  # not tracked, or eroded
        return row

    def _initial_cell_porosity(self, model):
        from erodem.coupling.mapping import cell_porosity, grain_cell_weights

        s = model.engine.state
        w = grain_cell_weights(model.grid, s.x, s.radius, model.method)
        return cell_porosity(model.grid, w, s.volume, floor=model.porosity_floor, warn=False)[0]

    def _write_row(self, series, model) -> dict:
        row = self._row(model)
        for k in ("outlet_velocity", "porosity_mean", "mass_loss_percent"):
            if not math.isfinite(row[k]):
                raise RunError(f"non-finite {k} = {row[k]} at t = {row['time']:.6g} s")
        series.write(row)
        return row

    def _snapshot(self, model) -> None:
        eng, s = model.engine, model.engine.state
        k = len(self.snapshots)
        nb = eng.neighbors
        i, j = nb.contacts()
        active = nb.half_overlap > 0
        grains = {"id": s.ids, "position": s.x, "velocity": s.v, "radius": s.radius,
                  "fraction": s.fraction, "displacement": s.x - s.x_ref}
        contacts = {"id_pair": np.column_stack([s.ids[i], s.ids[j]]) if len(i) else np.zeros((0, 2), np.int64),
                    "normal_force": nb.normal_force[active]}
        f = model.fields
        fluid = {"porosity": model.porosity,
                 "velocity": f.velocity if f is not None else np.zeros(model.grid.shape + (3,)),
                 "pressure": f.pressure if f is not None else np.zeros(model.grid.shape)}
        path = self.run_dir / "snapshots" / f"snapshot_{k:05d}.h5"
        outputs.write_snapshot_h5(path, eng.time, grains, contacts, fluid)
        self.snapshots.append((eng.time, path))
        g = model.grid
        edges = (g.x0 + g.cell_size * np.arange(g.nx + 1), g.y0 + g.cell_size * np.arange(g.ny + 1),
                 g.z0 + g.cell_size * np.arange(g.nz + 1))
        cells = {"porosity": fluid["porosity"], "pressure": fluid["pressure"],
                 "velocity_z": fluid["velocity"][..., 2]}
        written = outputs.write_vtk_snapshot(self.run_dir / "vtk", k, grains,
                                             (s.x[i], s.x[j], nb.normal_force[active]),
                                             {"edges": edges, "cells": cells})
        self.vtk_entries += [(eng.time, kind, p) for kind, p in written]
        outputs.write_pvd(self.run_dir / "vtk", self.vtk_entries)

    # ------------------------------------------------------------------ finish
    def _finish(self, status: str, wall: float, steps: int) -> dict:
        from erodem.report.critical import StageThresholds, summarise_steps

        model = self.model
        series = outputs.read_series(self.run_dir / "timeseries.csv")
        steps_summary, initiation, critical = summarise_steps(series, StageThresholds())
        s = model.engine.state
        summary = {
            "name": self.scenario.name, "status": status, "erodem_version": __version__,
            "initiation_gradient": initiation, "skeleton_deformation_gradient": critical,
            "stages": [{"gradient": st.gradient, "stage": st.stage,
                        "fine_loss_percent": st.fine_loss_percent} for st in steps_summary],
            "final_mass_loss_percent": float(series["mass_loss_percent"][-1]) if len(series["time"]) else 0.0,
            "grains_initial": self.books.initial_grains, "grains_final": int(s.n),
            "grains_eroded": int(model.eroded.count),
            "eroded_by_fraction": {str(k): v for k, v in model.eroded.count_by_fraction().items()},
            "simulated_time_s": model.engine.time, "wall_time_s": wall,
            "dem_steps_per_s": steps / wall if wall > 0 else 0.0,
            "porosity_clamps": int(model.clamp_count), "sample_height_m": self.sample_height,
            "tracked_grain_ids": self.books.tracked,
        }
        outputs.write_json(self.run_dir / "summary.json", summary)
        outputs.assemble_run_h5(self.run_dir / "run.h5", series, [p for _, p in self.snapshots],
                                self.scenario_text, {"status": status})
        log.info("finished: %s", status)
        return summary

    # ------------------------------------------------------------------ checkpoints
    def _save_checkpoint(self, path: Path, schedules) -> None:
        model = self.model
        eng = model.engine
        eng.rebuild()  # the resumed run starts from a freshly built list too
        s, nb = eng.state, eng.neighbors
        with outputs.atomic_path(path) as tmp:
            with h5py.File(tmp, "w") as f:
                g = f.create_group("state")
                for name in ("x", "v", "omega", "radius", "density", "friction", "fraction", "fixed",
                             "ids", "force", "torque", "x_ref"):
                    g.create_dataset(name, data=getattr(s, name))
                g.attrs["next_id"] = s.next_id
                e = f.create_group("engine")
                for name in ("plane_shear", "plane_fn", "cyl_shear", "cyl_fn", "fluid_u", "fluid_n",
                             "f_ext", "drag", "drag_beta"):
                    e.create_dataset(name, data=getattr(eng, name))
                e.create_dataset("pair_first", data=nb.first)
                e.create_dataset("pair_second", data=nb.col)
                e.create_dataset("pair_shear", data=nb.shear)
                e.attrs["time"] = eng.time
                e.attrs["steps"] = eng.steps
                fl = f.create_group("fluid")
                fl.create_dataset("face_velocity", data=model.solver.face_velocity)
                fl.create_dataset("porosity", data=model.solver.porosity)
                if model.solver.pressure is not None:
                    fl.create_dataset("pressure", data=model.solver.pressure)
                fl.attrs["time"] = model.solver.time
                c = f.create_group("coupling")
                c.attrs["n_exchanges"] = model.n_exchanges
                c.attrs["clamp_count"] = model.clamp_count
                c.attrs["clamp_exchanges"] = model.clamp_exchanges
                if model.fluid_porosity is not None:
                    c.create_dataset("fluid_porosity", data=model.fluid_porosity)
                er = model.eroded
                for name in ("ids", "fraction", "mass", "radius", "time"):
                    c.create_dataset(f"eroded_{name}", data=np.asarray(getattr(er, name)))
                o = f.create_group("output")
                o.attrs["next_times"] = [sch.next_time for sch in schedules]
                o.attrs["n_snapshots"] = len(self.snapshots)
        log.info("checkpoint at t = %.6g s", eng.time)

    def _load_checkpoint(self, path: Path, schedules) -> float:
        from erodem.neighbors.multilevel import VerletList

        model = self.model
        eng = model.engine
        with h5py.File(path, "r") as f:
            s = eng.state
            g = f["state"]
            keep = np.isin(s.ids, g["ids"][()])
            if not keep.all():
                eng.remove_grains(~keep)
            for name in g:
                setattr(s, name, np.ascontiguousarray(g[name][()]))
            s.next_id = int(g.attrs["next_id"])
            e = f["engine"]
            for name in ("plane_shear", "plane_fn", "cyl_shear", "cyl_fn", "fluid_u", "fluid_n",
                         "f_ext", "drag", "drag_beta"):
                setattr(eng, name, np.ascontiguousarray(e[name][()]))
            eng.time = float(e.attrs["time"])
            eng.steps = int(e.attrs["steps"])
            eng._derived_dirty = True
            eng.neighbors = VerletList(s.x, s.radius, eng.skin)
            first, second = e["pair_first"][()], e["pair_second"][()]
            nb = eng.neighbors
            if not (np.array_equal(nb.first, first) and np.array_equal(nb.col, second)):
                raise RunError("checkpoint: the rebuilt neighbour list differs from the saved one")
            nb.set_history(e["pair_shear"][()])
            fl = f["fluid"]
            model.solver.set_face_velocity(fl["face_velocity"][()])
            model.solver.set_porosity(fl["porosity"][()])
            model.solver.set_pressure(fl["pressure"][()] if "pressure" in fl else None)
            model.solver._time = float(fl.attrs["time"])
            c = f["coupling"]
            model.fluid_porosity = c["fluid_porosity"][()] if "fluid_porosity" in c else None
            model.n_exchanges = int(c.attrs["n_exchanges"])
            model.clamp_count = int(c.attrs["clamp_count"])
            model.clamp_exchanges = int(c.attrs["clamp_exchanges"])
            er = model.eroded
            for name in ("ids", "fraction", "mass", "radius", "time"):
                setattr(er, name, c[f"eroded_{name}"][()])
            model._weights = None
            o = f["output"]
            for sch, t in zip(schedules, o.attrs["next_times"]):
                sch.next_time = float(t)
            n_snap = int(o.attrs["n_snapshots"])
        snaps = sorted((self.run_dir / "snapshots").glob("snapshot_*.h5"))[:n_snap]
        for p in snaps:
            with h5py.File(p, "r") as f:
                self.snapshots.append((float(f.attrs["time [s]"]), p))
        return eng.time

    # ------------------------------------------------------------------ report
    def report(self) -> Path:
        from erodem.report.figures import write_report

        return write_report(self.run_dir)


#: Free cores below the run's Numba threads by at least this much (1-minute load average)
#: trigger the oversubscription warning of :func:`warn_if_oversubscribed`.
OVERSUBSCRIPTION_MARGIN = 0.5


def warn_if_oversubscribed(threads: int) -> str | None:
    """Warn when the machine has fewer free cores than the run has Numba threads.

    The DEM launches several parallel regions per step; each waits at its barrier for every
    thread, so a thread that the scheduler has parked behind another process costs a time
    slice (milliseconds) per region. Measured on the 2-core machine (docs/fluid.md section
    8.4): the test model at 1,270-1,290 DEM steps/s alone, 54-350 with a second 2-thread run.
    Returns the message (also logged), or ``None``.
    """
    import os

    try:
        load = os.getloadavg()[0]
    except OSError:  # not available on this platform
        return None
    cores = os.cpu_count() or 1
    free = cores - load
    if threads <= 1 or free >= threads - OVERSUBSCRIPTION_MARGIN:
        return None
    msg = (f"the machine is busy (load {load:.1f} on {cores} cores) and this run uses {threads} "
           f"Numba threads: parallel DEM kernels slow down many-fold when threads exceed the free "
           f"cores (docs/fluid.md section 8.4); set dem.threads = {max(1, int(free))} or run one job at a time")
    log.warning("%s", msg)
    return msg


def _progress(enabled: bool, total: int, initial: int):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, disable=not enabled, unit="exch",
                desc="seepage", dynamic_ncols=True, mininterval=1.0)
