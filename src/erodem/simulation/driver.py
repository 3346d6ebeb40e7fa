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

import logging
import time as _time
from pathlib import Path

import numba

from erodem import __version__
from erodem.config.scenario import Scenario, load_scenario, parse_scenario_text
from erodem.schedules import TimeInterval
from erodem.simulation.build import build_model, exchange_count, obtain_specimen
from erodem.simulation.checkpoint import load_checkpoint, save_checkpoint
from erodem.simulation.errors import RunError
from erodem.simulation.loop import Event, run_exchanges
from erodem.simulation.outputs import RunOutputs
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

[loading]
gradient = { kind = "steps", start = 0.1, step = 0.2, period = 0.1 }
duration = 0.5

[output]
interval = 1e-3
snapshot_interval = 2e-2
checkpoint_interval = 2e-2
"""

CHECKPOINT_FILE = "checkpoint.h5"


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
    """

    def __init__(self, scenario: Scenario, run_dir: str | Path = "erodem-run",
                 *, scenario_text: str | None = None, base_dir: Path | None = None,
                 specimen=None):
        self.base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
        self.scenario = scenario.require("run", None if specimen is not None else self.base_dir)
        self.given_specimen = specimen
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
    def build(self):
        """Specimen, DEM engine, fluid grid and solver, coupled model; returns the model."""
        specimen = obtain_specimen(self.scenario, self.run_dir, self.base_dir, self.given_specimen)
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
    def run(self, *, resume: bool = False, progress: bool = True) -> dict:
        """Run (or resume) the scenario; returns the summary (also in summary.json).

        The Numba thread count is ``dem.threads`` while the run runs and the caller's
        afterwards.
        """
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
        if resume and not ckpt.exists():
            raise RunError(f"--resume: no checkpoint in {self.run_dir}")
        outputs = self.outputs = RunOutputs(self.run_dir, COLUMNS)
        outputs.write_scenario(self.scenario_text, sc.to_toml())
        model = self.build()
        eng = model.engine
        warn_if_oversubscribed(numba.get_num_threads())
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

        def write_row():
            row = self.rows.row(model)
            outputs.write_row(row)
            return row

        def checkpoint():
            save_checkpoint(ckpt, parts, time=eng.time)
            log.info("checkpoint at t = %.6g s", eng.time)

        events = [Event(schedules["series"], write_row),
                  Event(schedules["snapshots"], lambda: outputs.snapshot(model)),
                  Event(schedules["checkpoints"], checkpoint, at_end=False, before=True)]
        status = "completed"
        try:
            if model.n_exchanges == 0:
                write_row()
                schedules["series"].advance(0)
            run_exchanges(model, n_total, events, progress=progress, describe=_describe)
        except Exception as err:  # a blow-up or any failure: keep what was written, diagnose
            from erodem.engine import BlowUpError, TimestepError

            status = f"failed: {err}"
            log.error("run stopped at t = %.6g s: %s", eng.time, err)
            if not isinstance(err, (BlowUpError, TimestepError, RunError)):
                raise
        finally:
            outputs.close_series()
        wall = _time.perf_counter() - wall0
        summary = outputs.finish(self._summary(status, wall, eng.steps - steps0),
                                 self.scenario_text, sc.to_toml())
        log.info("finished: %s", status)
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
            "porosity_clamps": int(model.clamp_count), "sample_height_m": self.sample_height,
            "tracked_grain_ids": rows.tracked,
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
            "changes": rec.changes, "fluid_step_s": sc.fluid_timestep}


def _describe(row: dict) -> str:
    return (f"t={row['time']:.4g}s i={row['gradient']:.3g} "
            f"loss={row['mass_loss_percent']:.3g}%")
