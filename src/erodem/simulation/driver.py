"""A seepage-erosion run: scenario -> specimen -> coupled model -> time loop -> outputs.

    sim = Simulation.from_config("case.toml", run_dir="run")
    sim.run()
    sim.report()

:class:`Simulation` only puts the parts together, each in its own module:
:mod:`~erodem.simulation.build` (specimen and model), :mod:`~erodem.simulation.loop`
(the time loop and its events), :mod:`~erodem.simulation.rows` (monitor rows),
:mod:`~erodem.simulation.outputs` (files) and :mod:`~erodem.simulation.checkpoint`
(save and restore through each object's own ``checkpoint_state``/``restore_state``).
A checkpoint rebuilds the Verlet list first, so that a resumed run continues from
exactly the state the uninterrupted one had (same thread count): its series equals the
uninterrupted one and no row is lost or duplicated.
"""

from __future__ import annotations

import json
import logging
import shutil
import time as _time
from pathlib import Path

import numba
import numpy as np

from erodem import __version__
from erodem.config.scenario import Scenario, load_scenario, parse_scenario_text
from erodem.schedules import TimeInterval
from erodem.simulation.build import (
    PACKING_CHECKPOINT_FILE, build_model, exchange_count, obtain_specimen, specimen_rest_record, specimen_stress_record,
    warn_if_not_at_rest)
from erodem.simulation.checkpoint import check_checkpoint, load_checkpoint, save_checkpoint
from erodem.simulation.errors import RunError, RunFolderError, RunInterrupted
from erodem.simulation.failure import FailureWatch
from erodem.simulation.loop import INTERRUPTS, Event, run_exchanges
from erodem.simulation.outputs import SERIES_FILE, RunOutputs
from erodem.simulation.rows import COLUMNS, SeriesRows
from erodem.threads import numba_threads, warn_if_oversubscribed

log = logging.getLogger("erodem")

#: the embedded quick default scenario of ``erodem run`` (about a minute on 2 cores): suffusion
#: of a small, internally unstable gap-graded specimen (4 mm / 0.5 mm, 95:5 by mass, gap ratio
#: 8) settled stress-free, under a ramp that starts below the fines' initiation: fines move at
#: i = 0.3, leave through the top at 0.7, and the skeleton heaves at 0.9, bracketing Terzaghi's
#: (G_s - 1)(1 - n) = 0.70 (docs/specimen.md, "The quick default")
DEFAULT_SCENARIO = """
name = "quick default: suffusion of a settled gap-graded specimen (4 mm / 0.5 mm, 95:5), i = 0.1, 0.3, ... 0.9"
seed = 1

[sample]
container = { diameter = 0.016, height = 0.013 }
grading = [ { diameter = 4.0e-3, mass_fraction = 0.95 }, { diameter = 0.5e-3, mass_fraction = 0.05 } ]
density = 2650.0
# the settled preparation packs this grading at n = 0.58 in so narrow a tube; the target only
# sets the grain count (about 40 coarse grains, 900 fines)
porosity = 0.55
preparation = "settled"
# the outlet at the sample top: a fine that leaves the bed has left the sample
lid_at_seepage = "removed"
# a short settling budget per stage: the quick run starts from a nearly settled specimen
packing = { max_steps = 60000 }

[dem]
timestep = "auto"
# soft enough for a quick step, stiff enough for rigid grains: the specimen's stresses are
# below its buoyant weight, (rho_s - rho_f) g H = 220 Pa, so overlaps stay ~ 2e-5 x the radius
effective_modulus = 1e7
stiffness_ratio = 1.25
friction = 0.5
wall_friction = 0.5

[fluid]
cell_size = 4e-3
headroom = 0.0
porosity_method = "exact"
# 5 x the SPEC's reference fluid step: the fastest fine relaxes to the water's drag in 2.1 ms
# and the pore water to the grains' in 3.8 ms, so 1e-4 s resolves both ~20-fold; on one
# specimen it gives the 2e-5 s run's conclusion and bulk series within the replicate scatter,
# in a third less time (benchmarks/RESULTS.md, "The quick default's fluid step")
timestep = 1e-4

[loading]
gradient = { kind = "steps", start = 0.1, step = 0.2, period = 0.1 }
duration = 0.5

[output]
interval = 1e-3
snapshot_interval = 2e-2
checkpoint_interval = 2e-2
"""

CHECKPOINT_FILE = "checkpoint.h5"
#: the checkpoint at the end of the rest (``loading.gradient.rest``), kept: a run whose
#: scenario differs only in its ramp starts there (``erodem run --from-rest``,
#: :mod:`erodem.simulation.branch`)
REST_CHECKPOINT_FILE = "rest.checkpoint.h5"
#: the cached specimen of a run folder (packed once, reused by a resumed run)
SPECIMEN_FILE = "specimen.h5"
#: files whose presence says a folder holds a run (results, not only a failed start)
RUN_MARKERS = ("summary.json", "timeseries.csv", CHECKPOINT_FILE, PACKING_CHECKPOINT_FILE)
#: what a run writes into its folder (files and folders); ``--overwrite`` removes these,
#: and their temporary files, and nothing else (docs/outputs.md)
RUN_FILES = (*RUN_MARKERS, "run.log", "run.h5", "scenario.toml", "scenario.resolved.toml",
             "report.md", SPECIMEN_FILE, REST_CHECKPOINT_FILE, "figures", "snapshots", "vtk")


class Simulation:
    """One seepage run of a validated :class:`Scenario` into ``run_dir``.

    Parameters
    ----------
    scenario : Scenario
        The validated scenario (it needs ``[loading]``).
    run_dir : str or Path
        The run folder.
    scenario_text : str, optional
        The scenario as the user wrote it (stored beside the resolved one).
    base_dir : Path, optional
        Where relative paths of the scenario (``sample.file``) start; default: the
        current folder.
    specimen : optional
        A ready specimen (``state``, ``walls``, ``report.sample_height``) to use instead of
        the scenario's ``[sample]`` (tests, scripted studies).
    check_cached_specimen : bool
        Refuse a ``specimen.h5`` in the run folder packed from other inputs than the
        scenario's (default); False where the caller put it there by those inputs itself
        (a sweep task, whose cache entries are named by the hash of their packer's inputs).
    """

    def __init__(self, scenario: Scenario, run_dir: str | Path = "erodem-run",
                 *, scenario_text: str | None = None, base_dir: Path | None = None,
                 specimen=None, check_cached_specimen: bool = True):
        self.base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
        self.scenario = scenario.require("run", None if specimen is not None else self.base_dir)
        self.given_specimen = specimen
        self.check_cached_specimen = bool(check_cached_specimen)
        self.run_dir = Path(run_dir)
        self.scenario_text = scenario_text or ""
        self.model = None
        self.geometry = None
        self.rows: SeriesRows | None = None
        self.outputs: RunOutputs | None = None

    @classmethod
    def from_config(cls, source: str | Path | None = None, run_dir: str | Path = "erodem-run"):
        """Load a scenario file (``None``: the embedded default)."""
        if source is None:
            return cls(parse_scenario_text(DEFAULT_SCENARIO), run_dir, scenario_text=DEFAULT_SCENARIO)
        path = Path(source)
        scenario = load_scenario(path)
        return cls(scenario, run_dir, scenario_text=path.read_text(), base_dir=path.parent)

    # ------------------------------------------------------------------ build
    def build(self, *, fresh: bool = True):
        """Specimen, DEM engine, fluid grid and solver, coupled model; returns the model.

        A ``fresh`` run (not a resumed one) with ``dem.grain_order = "spatial"`` puts the
        grains in spatial order (:func:`erodem.specimen.order.in_spatial_order`) and keeps
        that order as the run folder's specimen.h5, which a resumed run loads as it is: the
        same grains in the same slots as the run it continues, whichever order its own
        specimen had (a run from before the option resumes in its packed order)."""
        specimen = obtain_specimen(self.scenario, self.run_dir, self.base_dir, self.given_specimen)
        if self.scenario.dem.grain_order == "spatial" and (fresh or self.given_specimen is not None):
            from erodem.specimen.io import save_specimen
            from erodem.specimen.order import in_spatial_order

            ordered = in_spatial_order(specimen)
            if ordered is not specimen and self.given_specimen is None:
                save_specimen(ordered, self.run_dir / SPECIMEN_FILE)
            specimen = ordered
        loading = self.scenario.loading
        warn_if_not_at_rest(specimen, loading.rest if loading is not None else 0.0)
        coupling = self.scenario.coupling
        self.stress_record = specimen_stress_record(  # before the run moves the grains
            specimen, drag=coupling.drag, pressure_gradient_force=coupling.pressure_gradient_force)
        self.model, self.geometry = build_model(self.scenario, specimen)
        self.specimen = specimen
        return self.model

    @property
    def sample_height(self) -> float:
        """Height of the sample [m] (after :meth:`build`)."""
        return self.geometry.sample_height

    @property
    def books(self) -> SeriesRows:
        """The series' bookkeeping (initial masses, tracked grains) of the last run."""
        return self.rows

    # ------------------------------------------------------------------ run
    def run(self, *, resume: bool = False, progress: bool = True, overwrite: bool = False) -> dict:
        """Run (or resume) the scenario; returns the summary (also in summary.json).

        A folder that already holds a run is refused (:class:`RunFolderError`) unless
        ``resume`` (continue it from its checkpoint) or ``overwrite`` (remove its files
        first, :data:`RUN_FILES`, so that nothing of the old run mixes with the new).
        A SIGTERM or SIGINT stops the run at the next exchange with a checkpoint there
        and the summary's status "interrupted", then raises :class:`RunInterrupted`
        (``exit_code`` 128 + signal); a second signal ends it at once.

        The Numba thread count is ``dem.threads`` while the run runs and the caller's
        afterwards.
        """
        if resume and overwrite:
            raise RunFolderError("--resume continues the run in the folder, --overwrite replaces it: give one")
        if not resume:
            found = describe_run(self.run_dir)
            if found is not None and not overwrite:
                raise RunFolderError(
                    f"{self.run_dir} already holds {found}. Give --resume to continue it, "
                    f"--overwrite to replace it (its files are removed first), or another -o folder")
            if overwrite:
                removed = clear_run(self.run_dir)
                if removed:
                    log.info("--overwrite: removed %s", ", ".join(removed))
        self.run_dir.mkdir(parents=True, exist_ok=True)
        handler = logging.FileHandler(self.run_dir / "run.log")
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
        log.addHandler(handler)
        level = log.level
        log.setLevel(logging.INFO)
        try:
            with numba_threads(self.scenario.dem.threads):
                return self._run(resume, progress)
        finally:
            log.removeHandler(handler)
            log.setLevel(level)
            handler.close()

    def _run(self, resume: bool, progress: bool) -> dict:
        sc = self.scenario
        ckpt = self.run_dir / CHECKPOINT_FILE
        if resume and not ckpt.exists() and (self.run_dir / PACKING_CHECKPOINT_FILE).exists():
            resume = False  # killed while packing: the packing resumes, the run starts
            log.info("--resume: the packing resumes from %s; the run then starts", PACKING_CHECKPOINT_FILE)
        if resume:
            if not ckpt.exists():
                raise RunError(f"--resume: no checkpoint in {self.run_dir}")
            check_checkpoint(ckpt)  # before the packing and the compilation: refused in a second
        if self.given_specimen is None and self.check_cached_specimen:
            mismatch = cached_specimen_mismatch(self.scenario, self.run_dir / SPECIMEN_FILE, self.base_dir)
            if mismatch is not None:
                raise RunFolderError(
                    f"{self.run_dir / SPECIMEN_FILE} was packed from other inputs than this scenario's "
                    f"({mismatch}); give --overwrite to pack afresh, or another -o folder")
        outputs = self.outputs = RunOutputs(self.run_dir, COLUMNS)
        outputs.write_scenario(self.scenario_text, sc.to_toml())
        model = self.build(fresh=not resume)
        eng = model.engine
        warn_if_oversubscribed(numba.get_num_threads())
        kernels = _threads_summary(eng, int(eng.state.n))
        log.info("Numba %d thread(s), %s threading layer: the step in %d chunk(s) (one a thread from %d "
                 "grains), run on parallel threads or one after the other, whichever is faster",
                 kernels["numba_threads"], kernels["layer"], kernels["chunks"], kernels["parallel_min_grains"])
        self.rows = SeriesRows(model, self.geometry, sc.seed, sc.output.measurement_radius)
        dt_f = model.fluid_dt
        schedules = {"series": TimeInterval(sc.output.interval, dt_f),
                     "snapshots": TimeInterval(sc.output.snapshot_interval, dt_f),
                     "checkpoints": TimeInterval(sc.output.checkpoint_interval, dt_f)}
        parts = {"model": model, "rows": self.rows, "outputs": outputs, **schedules}
        wall0, steps0 = _time.perf_counter(), eng.steps
        if resume:
            t_ck = load_checkpoint(ckpt, parts)
            log.info("resumed from t = %.6g s", t_ck)
            outputs.open_series(resume_time=t_ck)
            steps0 = eng.steps
        else:
            outputs.open_series()
            log.info("run %r: %d grains, H = %.4g m, grid %s", sc.name, eng.state.n,
                     self.sample_height, model.grid.shape)
        n_total = exchange_count(sc.loading.duration, dt_f)

        watch = None
        if sc.loading.stop_after_failure is not None:
            watch = FailureWatch(outputs.run_dir / SERIES_FILE, sc.loading.stop_after_failure)

        def write_row():
            row = self.rows.row(model)
            outputs.write_row(row)
            return row

        def failed() -> bool:
            """After an exchange (its row written): whether the ramp has gone
            ``loading.stop_after_failure`` steps past its failure; checked where a step ends."""
            if watch is None or model.last is None:
                return False
            applied = model.last.gradient
            if model.gradient_at(eng.time) != applied:
                watch.step_ended(applied)
            return watch.reached is not None

        rest = sc.loading.rest
        rest_exchanges = exchange_count(rest, dt_f) if rest > 0.0 else None
        if rest_exchanges is not None and not schedules["checkpoints"].fires_at(rest_exchanges):
            log.info("the rest's end (t = %g s) is not a checkpoint time (output.checkpoint_interval = %g s): "
                     "no %s is kept, so no run can start from it (--from-rest)", rest,
                     sc.output.checkpoint_interval, REST_CHECKPOINT_FILE)

        def checkpoint():
            save_checkpoint(ckpt, parts, time=eng.time)
            log.info("checkpoint at t = %.6g s", eng.time)
            if model.n_exchanges == rest_exchanges:
                shutil.copyfile(ckpt, self.run_dir / REST_CHECKPOINT_FILE)
                log.info("the rest's end: its checkpoint kept as %s (a run differing only in its "
                         "ramp can start from it: erodem run --from-rest)", REST_CHECKPOINT_FILE)

        events = [Event(schedules["series"], write_row),
                  Event(schedules["snapshots"], lambda: outputs.snapshot(model)),
                  Event(schedules["checkpoints"], checkpoint, at_end=False, before=True)]
        status, stopped_by = "completed", None
        try:
            if model.n_exchanges == 0:
                write_row()
                schedules["series"].advance(0)
            with INTERRUPTS.watching() as interrupts:
                reached = run_exchanges(model, n_total, events, progress=progress, describe=_describe,
                                        stop=lambda: interrupts.signum is not None or failed())
                stopped_by = None if reached else interrupts.signum
            if watch is not None and watch.reached is not None and stopped_by is None:
                log.info("stopped at t = %.6g s of %g s: %s", eng.time, sc.loading.duration, watch.reached)
            if stopped_by is not None:  # a second signal from here on ends the process at once
                checkpoint()
                status = "interrupted"
                log.warning("interrupted by %s at t = %.6g s (exchange %d of %d); --resume continues",
                            _signal_name(stopped_by), eng.time, model.n_exchanges, n_total)
        except Exception as err:  # a blow-up or any failure: keep what was written, diagnose
            from erodem.engine import BlowUpError, TimestepError

            status = f"failed: {err}"
            log.error("run stopped at t = %.6g s: %s", eng.time, err)
            if not isinstance(err, (BlowUpError, TimestepError, RunError)):
                raise
        finally:
            outputs.close_series()
        wall = _time.perf_counter() - wall0
        fields = self._summary(status, wall, eng.steps - steps0)
        if watch is not None:
            fields["stopped_after_failure"] = watch.reached
        if stopped_by is not None:
            fields["interrupted_by"] = _signal_name(stopped_by)
        summary = outputs.finish(fields, self.scenario_text, sc.to_toml())
        log.info("finished: %s", status)
        if stopped_by is not None:
            raise RunInterrupted(
                f"interrupted by {_signal_name(stopped_by)} at t = {eng.time:.6g} s of "
                f"{sc.loading.duration:g} s; the checkpoint there is in {ckpt}: --resume continues",
                stopped_by, eng.time)
        if status != "completed":
            raise RunError(f"{status} (outputs so far are in {self.run_dir})")
        return summary

    def _summary(self, status: str, wall: float, steps: int) -> dict:
        from erodem.io.outputs import read_series
        from erodem.report.critical import StageThresholds, conclude

        model, rows = self.model, self.rows
        series = read_series(self.run_dir / "timeseries.csv")
        return {
            "name": self.scenario.name, "status": status, "erodem_version": __version__,
            **conclude(series, StageThresholds()).summary_fields(),
            "grains_initial": rows.initial_grains, "grains_final": int(model.engine.state.n),
            "grains_eroded": int(model.eroded.count),
            "eroded_by_fraction": {str(k): v for k, v in model.eroded.count_by_fraction().items()},
            "simulated_time_s": model.engine.time, "dem_steps": int(model.engine.steps),
            "exchanges": int(model.n_exchanges), "wall_time_s": wall,
            "dem_steps_per_s": steps / wall if wall > 0 else 0.0,
            "dem_timestep": _timestep_summary(self.scenario, model.engine),
            "threads": _threads_summary(model.engine, rows.initial_grains),
            "porosity_clamps": int(model.clamp_count), "sample_height_m": self.sample_height,
            "tracked_grain_ids": rows.tracked,
            "geometry": geometry_record(model, self.geometry, rows.regions),
            "specimen": specimen_rest_record(self.specimen),
            "stress_partition": self.stress_record,
        }

    # ------------------------------------------------------------------ report
    def report(self) -> Path:
        from erodem.report.figures import write_report

        return write_report(self.run_dir)


def _timestep_summary(sc, engine) -> dict:
    """The DEM step of a run: "fixed" with its value, or "auto" with the safety and the
    smallest, largest and mean step taken [s] (mean = simulated time / steps)."""
    if not sc.auto_timestep:
        return {"mode": "fixed", "step_s": float(engine.dt)}
    rec = engine.timestep_record
    return {"mode": "auto", "safety": sc.dem.timestep_safety, "smallest_s": rec.smallest,
            "largest_s": rec.largest, "mean_s": engine.time / max(engine.steps, 1),
            "changes": rec.changes, "fluid_step_s": as_written(sc.fluid_timestep)}


def _threads_summary(engine, grains: int) -> dict:
    """How the run's kernels ran: Numba's threads and threading layer, the step's chunks at
    the run's start (``grains`` against ``engine.parallel_min_grains``: one chunk gives the
    same bits on any thread count), how they ran at the end (parallel threads or one after
    the other, :class:`erodem.threads.ExecutionChooser`) and how often that changed."""
    import numba

    from erodem.threads import threading_layer

    threads = numba.get_num_threads()
    chunks = engine.chunks_for(grains)
    return {"numba_threads": threads, "layer": threading_layer(),
            "parallel_min_grains": engine.parallel_min_grains, "chunks": chunks,
            "execution": engine.execution,
            "parallel_at_end": bool(chunks > 1 and engine.chooser.mode),
            "execution_switches": engine.chooser.switches}


#: significant digits a product of the user's numbers is written with (100 x 2e-7 s is
#: 1.9999999999999998e-05 in floating point; 2e-05 as the user would write it)
AS_WRITTEN_DIGITS = 15


def as_written(x: float) -> float:
    """``x`` to :data:`AS_WRITTEN_DIGITS` significant digits: the number as the user wrote
    it where float arithmetic left noise in the last digit."""
    return float(f"{float(x):.{AS_WRITTEN_DIGITS}g}")


def _signal_name(signum: int) -> str:
    import signal

    return signal.Signals(signum).name


def geometry_record(model, geometry, regions) -> dict:
    """Where the run stood, for the report's pictures (summary.json ``geometry``, SI units):

    - ``container``: ``{"kind": "cylinder", "center_m", "radius_m"}``, or for a periodic cell
      (``walls.cell``, no lateral wall) ``{"kind": "periodic", "x_m": [lo, hi], "y_m": [lo, hi]}``;
      both with ``z_bottom_m`` and ``sample_height_m``;
    - ``regions``: the measurement regions, ``{"kind": "spheres", "centres_m", "radius_m"}``,
      or ``{"kind": "slabs", "z_m": [[lo, hi], ...]}`` for regions with ``z_ranges``;
    - ``fluid_grid``: ``origin_m`` (the lower corner), ``cell_size_m``, ``shape``.
    """
    cell = getattr(model.engine.walls, "cell", None)
    if cell is not None:
        lo, per = np.asarray(cell.lo, float), np.asarray(cell.period, float)
        container = {"kind": "periodic", "x_m": [lo[0], lo[0] + per[0]], "y_m": [lo[1], lo[1] + per[1]]}
    else:
        container = {"kind": "cylinder", "center_m": [float(c) for c in geometry.center],
                     "radius_m": float(geometry.container_radius)}
    container.update(z_bottom_m=float(geometry.z_bottom), sample_height_m=float(geometry.sample_height))
    if getattr(regions, "z_ranges", None) is not None:
        region = {"kind": "slabs", "z_m": np.asarray(regions.z_ranges, float).tolist()}
    elif getattr(regions, "centres", None) is not None:
        region = {"kind": "spheres", "centres_m": np.asarray(regions.centres, float).tolist(),
                  "radius_m": float(regions.radius)}
    else:
        region = {"kind": type(regions).__name__}
    g = model.grid
    grid = {"origin_m": [float(g.x0), float(g.y0), float(g.z0)], "cell_size_m": float(g.cell_size),
            "shape": [int(g.nx), int(g.ny), int(g.nz)]}
    return {"container": container, "regions": region, "fluid_grid": grid}


# ---------------------------------------------------------------------- the run folder
def describe_run(run_dir: Path) -> str | None:
    """What run ``run_dir`` holds, as a user reads it ("a completed run (t = 0.5 s of
    simulated time; summary written 2026-12-14 10:03)"); ``None`` when it holds none
    (no summary, series or checkpoint)."""
    run_dir = Path(run_dir)
    present = [run_dir / name for name in RUN_MARKERS if (run_dir / name).exists()]
    if not present:
        return None
    summary_path = run_dir / "summary.json"
    try:
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError):
        summary = None
    if isinstance(summary, dict):
        status = str(summary.get("status", "unknown"))
        t = summary.get("simulated_time_s")
        when = _time.strftime("%Y-%m-%d %H:%M", _time.localtime(summary_path.stat().st_mtime))
        reached = f"t = {t:.4g} s of simulated time; " if isinstance(t, (int, float)) else ""
        kind = "a completed run" if status == "completed" else f"a run with status {status!r}"
        return f"{kind} ({reached}summary written {when})"
    newest = max(p.stat().st_mtime for p in present)
    when = _time.strftime("%Y-%m-%d %H:%M", _time.localtime(newest))
    return f"a run without a summary (stopped, killed or still running; last written {when})"


def clear_run(run_dir: Path) -> list[str]:
    """Remove the files of a run (:data:`RUN_FILES` and their temporary files) from
    ``run_dir``; other files stay. Returns the names removed."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return []
    removed = []
    for p in sorted(run_dir.iterdir()):
        ours = p.name in RUN_FILES or any(p.name.startswith(f".{name}.") for name in RUN_FILES)
        if not ours:
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()
        removed.append(p.name)
    return removed


def cached_specimen_mismatch(scenario, cached: Path, base_dir: Path) -> str | None:
    """How the packer's inputs of ``cached`` (a run folder's specimen) differ from
    ``scenario``'s: ``"porosity: 0.5 in the cache, 0.55 in the scenario"``; ``None`` when
    they match or there is no cache. The name, which labels the specimen, does not count."""
    if not Path(cached).exists():
        return None
    import h5py

    from erodem.specimen.request import specimen_request

    def inputs(path) -> dict:
        try:
            with h5py.File(path, "r") as f:
                return {"spec": json.loads(f.attrs["spec_json"]), "dem": json.loads(f.attrs["dem_json"])}
        except (OSError, KeyError, ValueError) as err:
            raise RunFolderError(f"{path}: not a readable erodem specimen ({err}); give --overwrite "
                                 f"to pack afresh, or another -o folder") from None

    have = inputs(cached)
    if scenario.sample.file is not None:
        want = inputs(scenario.sample.resolved_file(base_dir))
    else:
        import dataclasses

        request = specimen_request(scenario, base_dir, force=True)
        want = json.loads(json.dumps({"spec": request.spec.to_dict(),
                                      "dem": dataclasses.asdict(request.dem)}, default=str))
    diffs = []
    for part in ("spec", "dem"):
        a = {k: v for k, v in have[part].items() if k not in SPECIMEN_LABEL_KEYS}
        b = {k: v for k, v in want[part].items() if k not in SPECIMEN_LABEL_KEYS}
        diffs += _input_differences(a, b)
    return "; ".join(diffs[:MAX_LISTED_DIFFERENCES]) if diffs else None


def _input_differences(have: dict, want: dict, prefix: str = "") -> list[str]:
    """``"key: A in the cache, B in the scenario"`` for each packer input that differs,
    descending into tables (``packing.growth_steps: ...``).

    A key the cache lacks and the scenario leaves unset (``None``) is the same input: it
    is a setting added after the specimen was packed, whose unset default packs as before
    (the rule every new packing key keeps, e.g. ``packing.raised_gravity_tol``)."""
    diffs = []
    for key in sorted(set(have) | set(want)):
        a, b = have.get(key), want.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            diffs += _input_differences(a, b, f"{prefix}{key}.")
        elif a != b:
            diffs.append(f"{prefix}{key}: {_short(a)} in the cache, {_short(b)} in the scenario")
    return diffs


#: specimen fields that label it without changing its grains
SPECIMEN_LABEL_KEYS = ("name",)
#: differences listed in the message of a cached specimen of other inputs
MAX_LISTED_DIFFERENCES = 4


def _short(value, width: int = 60) -> str:
    text = json.dumps(value, default=str)
    return text if len(text) <= width else text[: width - 3] + "..."


def _describe(row: dict) -> str:
    return (f"t={row['time']:.4g}s i={row['gradient']:.3g} "
            f"loss={row['mass_loss_percent']:.3g}%")
