"""The soil-element study (issue 23): which critical gradients belong to the soil, which to its container.

Part (a), the container, on the test model's soil (7.5 / 0.75 mm, 4:1 by mass, target n 0.35,
settled, the SPEC's force model) under the seed's ramp (i = 1, 2, ... for 0.1 s each):

* ``tube``: the Ø 20 mm tube, the seed-reproduction study's ``settled-pgf`` run (not rerun
  here: its extract is tests/data/seed-reproduction/settled-pgf.csv);
* ``periodic-1x``: a periodic cell of the tube's cross-section, W = sqrt(pi) x 10 mm = 17.72 mm
  (2.36 coarse diameters), 4 x 4 fluid cells of W / 4 = 4.43 mm (the tube's 5 mm cells,
  made to divide the width);
* ``periodic-2x``: a cell twice as wide, 35.45 mm (4.7 coarse diameters), the same fluid cells
  (8 x 8).

Every periodic variant takes the tube variant's scenario (benchmarks/seed_reproduction/
settled-pgf.toml: packing, DEM, fluid, force model, outputs) and changes only the container
and the fluid cell size, so a difference is the container's. The scenarios are written to
``benchmarks/soil_element/`` (committed); the runs go to ``runs/soil-element/`` (one folder
each, checkpointed every 10 ms). A second call resumes what is unfinished and skips what is
done, so the study spans sessions; ``--only`` picks variants, ``--report`` rewrites
docs/soil-element.md from the runs there are (only then: a new checkout lacks the finished
runs' folders) (with the reading written by hand in
``benchmarks/soil_element/READING.md``), ``--extract`` keeps the classifier's columns of the
finished runs in tests/data/soil-element/.

Part (c), the seed's own check of its 10x assumption: ``seed-i0.4`` and ``seed-i4``, the
examples' test-model-i0.4.toml and test-model-i4.toml as they are, on one confined specimen.

usage: python benchmarks/soil_element.py [--only periodic-1x seed-i4 ...] [--threads 2] [--report] [--extract]
"""

from __future__ import annotations

import argparse
import filecmp
import functools
import json
import math
import os
import shutil
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import keep_step_checkpoints as step_checkpoints
import seed_reproduction as seed_study

ROOT = Path(__file__).resolve().parents[1]
#: the tube variant's scenario, whose sample, DEM, fluid and outputs every variant keeps
BASE = ROOT / "benchmarks" / "seed_reproduction" / "settled-pgf.toml"
SCENARIOS = ROOT / "benchmarks" / "soil_element"
RUNS = ROOT / "runs" / "soil-element"
DOC = ROOT / "docs" / "soil-element.md"
EXTRACTS = ROOT / "tests" / "data" / "soil-element"

TUBE_DIAMETER_M = 0.020
#: the square of the tube's cross-section: W^2 = pi D^2 / 4
SAME_SECTION_WIDTH_M = math.sqrt(math.pi) * TUBE_DIAMETER_M / 2.0
#: fluid cells across the same-section width (4.43 mm, the tube's 5 mm made to divide W)
CELLS_ACROSS_SAME_SECTION = 4
FLUID_CELL_M = SAME_SECTION_WIDTH_M / CELLS_ACROSS_SAME_SECTION
#: variant -> cell width [m]; the tube is the seed study's run
PERIODIC = {"periodic-1x": SAME_SECTION_WIDTH_M, "periodic-2x": 2.0 * SAME_SECTION_WIDTH_M}
#: issue 23 item 2, the settled prototype: the tube variant's scenario (settled, the SPEC's
#: force model, lid removed) in the prototype's Ø 40 x 80 mm tube (5.3 coarse diameters wide,
#: against the test model's 2.67) with the prototype's fluid cells and headroom
#: (examples/prototype-ramp.toml): does the wall's hold on the skeleton (the tube's heave at 4)
#: shrink with the width? Variant -> (diameter, height, target porosity, fluid cell, headroom) [m, -]
PROTOTYPE = {"prototype-settled": (0.040, 0.080, 0.30, 8e-3, 0.04)}
#: the seed's ramp (seed_reproduction.RAMP); simulated seconds of the periodic variants: five
#: steps, one past the tube's heave at 4
DURATION_S = 0.5
#: part (c), the seed's own check of its 10x assumption (its Figs. 10-11): the test model
#: (confined, as the seed's) at i = 0.4 for 0.5 s against i = 4.0 for 0.05 s, the examples'
#: scenarios as they are, on one specimen
SCALING = {"seed-i0.4": ROOT / "examples" / "test-model-i0.4.toml",
           "seed-i4": ROOT / "examples" / "test-model-i4.toml"}
SCALING_SPECIMEN = "test-model-confined"
#: part (b), the experiment: its specimen (grading as ranges, n 0.23, layered) in a periodic
#: element 30 x 30 x 60 mm under the physical ramp i = 0.1, 0.2, ..., the example as it is
EXPERIMENT = {"experiment": ROOT / "examples" / "experiment-element.toml"}
#: the experiment's first run, with no rest: its first step (i = 0.1 for 0.1 s), where the
#: packing's unfinished settling turned the flow downward, kept as the record of that (its
#: folder runs/soil-element/experiment-norest, its extract in tests/data); stopped there on
#: 2026-12-24 and started again with the rest
EXPERIMENT_NOREST = "experiment-norest"
#: the experiment's rest at i = 0 before its ramp [s] (examples/experiment-element.toml), which
#: the scaled variants keep: the same specimen, settled the same way, under each ramp
EXPERIMENT_REST_S = 0.3
#: part (c) on the experiment's specimen (the experiment's packing, not packed again), variant
#: -> its [loading]: the seed's ramp x 10 (i = 1, 2, ... for 0.1 s each, five steps: past 10 x
#: the physical ramp's Terzaghi 1.27 / 10 ... and 4 x Terzaghi), and the physical ramp with
#: twice the hold (0.2 s a step, to the experiment's Terzaghi 1.3). The doubled hold stops one
#: step past its failure, as the physical ramp (loading.stop_after_failure), so it costs twice
#: the physical ramp's steps up to its failure, not 2.6 s; the x10 ramp at the end of its
#: failure's step
EXPERIMENT_SCALED = {"experiment-x10": {"gradient": {"kind": "steps", "start": 1.0, "step": 1.0, "period": 0.1,
                                                     "rest": EXPERIMENT_REST_S},
                                        "duration": round(EXPERIMENT_REST_S + 0.5, 9),
                                        # at the end of the failure's own step (set 2026-12-24 at
                                        # t = 0.425 s, inside i = 2): the whole element lifts off
                                        # there, and the step after it would only carry it out of
                                        # the domain, ~1.5 h of a core
                                        "stop_after_failure": 0},
                     "experiment-hold2": {"gradient": {"kind": "steps", "start": 0.1, "step": 0.1, "period": 0.2,
                                                       "rest": EXPERIMENT_REST_S},
                                          "duration": round(EXPERIMENT_REST_S + 2.6, 9), "stop_after_failure": 1}}
#: the experiment's rest continued at i = 0 for the physical ramp's first five steps: the
#: settling's own flow, measured. The rest leaves its fines raining through the skeleton (the
#: outlet at -0.54 mm/s at its end, 0.3 s, the decay slowing: fitted from its first 0.195 s as
#: -0.58 mm/s plus a 0.07 s exponential, or as t^-0.5), so the offset a Darcy line fits through the rest's end
#: is still drifting during the steps. By superposition (the first run's k, READING.md) the
#: gradient's own flow at a step's end is the experiment's outlet velocity less this run's at
#: the same time: the seed's Fig. 13 with the settling taken out (experiment_section)
EXPERIMENT_STILL = {"experiment-still": {"gradient": {"kind": "steps", "start": 0.0, "step": 0.0, "period": 0.1,
                                                       "rest": EXPERIMENT_REST_S},
                                          "duration": round(EXPERIMENT_REST_S + 0.5, 9)}}
#: the variants that start at the end of the experiment's rest
EXPERIMENT_BRANCHES = EXPERIMENT_SCALED | EXPERIMENT_STILL
#: what each scaled variant's name says after the experiment's
SCALED_NAMES = {"experiment-x10": "the seed's ramp x 10: i = 1, 2, ... 0.1 s each",
                "experiment-hold2": "the physical ramp with twice the hold: i = 0.1, 0.2, ... 0.2 s each",
                "experiment-still": "the rest continued at i = 0: the settling's own flow"}
#: the experiment's failure (the seed's laboratory column: a sudden sand boil, the piezometers
#: dropping, the outflow leaving Darcy's line) and the seed model's critical gradient, which
#: it read at 10x the physical gradients (SEED_GRADIENT_FACTOR)
EXPERIMENT_FAILURE_GRADIENT = 0.38
SEED_MODEL_GRADIENT = 4.0
SEED_GRADIENT_FACTOR = 10.0
#: part (d), the hold at the failure: once the experiment has failed at i_f (its summary's
#: skeleton-deformation gradient), its ramp with the steps from the one below i_f on held
#: HELD_PERIOD_S each (loading.gradient.hold_from), started from the experiment's checkpoint
#: at that step's start (kept by benchmarks/keep_step_checkpoints.py): does the element fail a
#: step earlier when held longer? The cheap half of experiment-hold2, which holds every step
#: from the rest on (twice the experiment's cost); this one shares the experiment's run up to
#: the step below its failure and costs ~2-3 of its steps
EXPERIMENT_HELD = "experiment-held"
HELD_PERIOD_S = 0.2
#: the experiment's last step checkpoints a saved state keeps (the held variant starts from the
#: one below the failure's step, and the experiment stops one step past its failure)
KEPT_STEP_CHECKPOINTS = 3
#: every variant, in the order a plain call runs them
VARIANTS = (list(PERIODIC) + list(PROTOTYPE) + list(SCALING) + list(EXPERIMENT) + list(EXPERIMENT_SCALED)
            + list(EXPERIMENT_STILL) + [EXPERIMENT_HELD])
FIGURES = ROOT / "docs" / "figures" / "soil-element"
#: what the report keeps of a run whose folder it has (its specimen line and its section),
#: committed, so a report written in a checkout without the finished run's folder (runs/ is
#: not committed) still has them
FINISHED = SCENARIOS / "finished"
#: what a study keeps between sessions (``--save-state``, committed; runs/ is not): per
#: packing and run folder, the files that resume it
STATE = SCENARIOS / "state"
#: what a finished run keeps while a variant waits to start from its rest (``--from-rest``)
REST_SOURCE_FILES = ("rest.checkpoint.h5", "timeseries.csv", "scenario.resolved.toml", "summary.json", "run.log")
STATE_FILES = ("specimen.h5", "packing.checkpoint.h5", "checkpoint.h5", "rest.checkpoint.h5", "timeseries.csv",
               "summary.json", "run.log", "scenario.toml", "scenario.resolved.toml")


def scenario_doc(width: float, duration: float) -> dict:
    """The tube variant's scenario in a periodic cell of ``width`` (square), nothing else changed."""
    import tomllib

    doc = tomllib.loads(BASE.read_text())
    height = doc["sample"]["container"]["height"]
    doc["name"] = (f"test model, seed ramp i = 1, 2, ..., settled, periodic cell {width * 1e3:.2f} mm "
                   f"({width / 7.5e-3:.2f} coarse diameters) wide")
    doc["sample"]["container"] = {"kind": "periodic", "width": width, "height": height}
    doc["fluid"]["cell_size"] = FLUID_CELL_M
    doc["loading"]["duration"] = duration
    # the drag law every step, as the tube variant and periodic-1x ran (before the held
    # coefficient became the default, 2026-12-23): the containers compare like with like
    doc.setdefault("coupling", {})["drag_update"] = "step"
    return doc


def prototype_doc(diameter: float, height: float, porosity: float, cell: float, headroom: float,
                  duration: float) -> dict:
    """The tube variant's scenario in the prototype's tube (issue 23 item 2): the container, the
    target porosity (the grain count), the fluid cells and the headroom of the prototype."""
    import tomllib

    doc = tomllib.loads(BASE.read_text())
    doc["name"] = (f"prototype, seed ramp i = 1, 2, ..., settled, Ø {diameter * 1e3:.0f} x {height * 1e3:.0f} mm "
                   f"tube ({diameter / 7.5e-3:.2f} coarse diameters wide)")
    doc["sample"]["container"] = {"diameter": diameter, "height": height}
    doc["sample"]["porosity"] = porosity
    doc["fluid"]["cell_size"] = cell
    doc["fluid"]["headroom"] = headroom
    doc["loading"]["duration"] = duration
    # one step past its failure, as the experiment's variants: the steps after it cost ~1.5 h of
    # a core each and add nothing to the two gradients (added 2026-12-24 at t = 0.27 s, inside
    # i = 3: the watch reads only the series, so the steps before it are as they were)
    doc["loading"]["stop_after_failure"] = 1
    return doc


def write_scenarios(duration: float) -> dict[str, Path]:
    import tomllib

    from erodem.config.toml import dumps

    SCENARIOS.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, loading in EXPERIMENT_BRANCHES.items():
        path = SCENARIOS / f"{name}.toml"
        if not path.exists():
            doc = tomllib.loads(EXPERIMENT["experiment"].read_text())
            doc["name"] = doc["name"].split(", physical ramp")[0] + ", " + SCALED_NAMES[name]
            doc["loading"] = loading
            part = "(b)" if name in EXPERIMENT_STILL else "(c)"
            path.write_text(f"# issue 23 {part}: written by benchmarks/soil_element.py; run it there. The experiment's\n"
                            f"# specimen under {SCALED_NAMES[name].split(':')[0]}.\n" + dumps(doc))
        paths[name] = path
    for name, sizes in PROTOTYPE.items():
        path = SCENARIOS / f"{name}.toml"
        if not path.exists():
            path.write_text("# issue 23 item 2: written by benchmarks/soil_element.py; run it there.\n"
                            + dumps(prototype_doc(*sizes, duration)))
        paths[name] = path
    for name, width in PERIODIC.items():
        path = SCENARIOS / f"{name}.toml"
        if not path.exists():  # written once: a resumed study keeps its scenarios
            path.write_text("# issue 23 (a): written by benchmarks/soil_element.py; run it there.\n"
                            + dumps(scenario_doc(width, duration)))
        paths[name] = path
    return paths


def held_loading(experiment_dir: Path) -> tuple[dict, int] | None:
    """The held variant's [loading] and the index of its first held step (the step below the
    experiment's failure), once the run in ``experiment_dir`` has finished with its skeleton's
    gradient resolved; None before, or where it failed in its first step (no step below it)."""
    import tomllib

    from erodem.config.scenario import load_scenario, longer_hold_step
    from erodem.schedules import GradientSchedule

    summary = experiment_dir / "summary.json"
    if not summary.exists():
        return None
    done = json.loads(summary.read_text())
    failure = done.get("skeleton_deformation") or {}
    if done.get("status") != "completed" or failure.get("status") != "resolved":
        return None
    loading = tomllib.loads(EXPERIMENT["experiment"].read_text())["loading"]
    ramp = loading["gradient"]
    k_f = longer_hold_step(ramp["start"], ramp["step"], failure["gradient"])
    if not k_f:  # None (not a step of this ramp) or 0 (the first step: none below it)
        return None
    k = k_f - 1
    hold_from = GradientSchedule.from_config(load_scenario(EXPERIMENT["experiment"]).loading.gradient).step_value(k)
    steps = round((loading["duration"] - ramp["rest"]) / ramp["period"])
    duration = ramp["rest"] + k * ramp["period"] + (steps - k) * HELD_PERIOD_S
    held = dict(loading, gradient=dict(ramp, hold_from=hold_from, hold_period=HELD_PERIOD_S),
                duration=round(duration, 9))
    return held, k


def run_held() -> dict | None:
    """Write (once) and run, or resume, the held variant (:data:`EXPERIMENT_HELD`); None while
    the experiment has not failed, or when the run stopped."""
    import tomllib

    from erodem.config.toml import dumps
    from erodem.schedules import GradientSchedule

    path = SCENARIOS / f"{EXPERIMENT_HELD}.toml"
    if not path.exists():
        held = held_loading(RUNS / "experiment")
        if held is None:
            print(f"{EXPERIMENT_HELD}: waits for the experiment's failure (a finished run, its skeleton's "
                  f"gradient resolved above the first step)", flush=True)
            return None
        loading = held[0]
        doc = tomllib.loads(EXPERIMENT["experiment"].read_text())
        doc["name"] = (doc["name"].split(", physical ramp")[0] + f", the physical ramp held "
                       f"{HELD_PERIOD_S:g} s a step from i = {loading['gradient']['hold_from']:g} on")
        doc["loading"] = loading
        path.write_text("# issue 23 (d): written by benchmarks/soil_element.py; run it there. The experiment's\n"
                        "# ramp, the steps from the one below its failure on held longer.\n" + dumps(doc))
    from erodem.config.scenario import load_scenario, longer_hold_step

    ramp = load_scenario(path).loading.gradient
    k = longer_hold_step(ramp.start, ramp.step, ramp.hold_from)  # its first held step
    kept = (RUNS / "experiment" / step_checkpoints.STEPS_FOLDER
            / step_checkpoints.step_checkpoint_name(GradientSchedule.from_config(ramp), k))
    return run_variant(EXPERIMENT_HELD, path, "experiment", pack=False, from_checkpoint=kept)


def run_variant(name: str, scenario_path: Path, specimen_key: str | None = None, *,
                pack: bool = True, from_rest: str | None = None,
                from_checkpoint: Path | None = None) -> dict | None:
    """Pack (once, under ``specimen_key``, default the variant's name) and run, or resume,
    one variant; its summary, or None if it stopped. With ``pack=False`` a variant whose
    specimen is not packed yet waits for it (another variant packs it). With ``from_rest``
    (a variant's name) a variant not started yet starts at the end of that variant's rest
    (``erodem run --from-rest``: the same run, without repeating the rest), and waits for it
    until that variant's run has kept its rest checkpoint."""
    from erodem.config.scenario import load_scenario
    from erodem.simulation import Simulation
    from erodem.simulation.build import obtain_specimen
    from erodem.simulation.errors import RunError

    run_dir = RUNS / name
    summary = run_dir / "summary.json"
    if summary.exists() and json.loads(summary.read_text()).get("status") == "completed":
        print(f"{name}: done", flush=True)
        return json.loads(summary.read_text())
    scenario = load_scenario(scenario_path)
    packed = RUNS / "specimens" / (specimen_key or name)
    if not (packed / "specimen.h5").exists() and not pack:
        print(f"{name}: waits for the {specimen_key} specimen (packed by its own variant)", flush=True)
        return None
    if not (packed / "specimen.h5").exists():
        packed.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        print(f"{name}: packing ...", flush=True)
        try:
            obtain_specimen(scenario, packed, scenario_path.parent)
        except RunError as err:  # a signal (its checkpoint written) or a failed packing
            print(f"{name}: packing stopped: {err}", flush=True)
            return None
        print(f"{name}: packed in {time.perf_counter() - t0:.0f} s", flush=True)
    if from_checkpoint is not None and not (run_dir / "checkpoint.h5").exists():
        from erodem.simulation.branch import branch_from_checkpoint, kept_checkpoint_origin

        source = kept_checkpoint_origin(from_checkpoint)
        if not from_checkpoint.exists():
            print(f"{name}: cannot start: {source.name} kept no checkpoint {from_checkpoint.name} "
                  f"(benchmarks/keep_step_checkpoints.py keeps one a step while it runs)", flush=True)
            return None
        _restore_specimen_copy(source, packed)
        t = branch_from_checkpoint(scenario, source, from_checkpoint, run_dir)
        print(f"{name}: starts from {source.name}'s {from_checkpoint.name} (t = {t:g} s)", flush=True)
    if from_rest is not None and not (run_dir / "checkpoint.h5").exists():
        from erodem.simulation.branch import branch_from_rest
        from erodem.simulation.driver import REST_CHECKPOINT_FILE

        if not (RUNS / from_rest / REST_CHECKPOINT_FILE).exists():
            print(f"{name}: waits for the end of {from_rest}'s rest (its {REST_CHECKPOINT_FILE})", flush=True)
            return None
        _restore_specimen_copy(RUNS / from_rest, packed)
        rest = branch_from_rest(scenario, RUNS / from_rest, run_dir)
        print(f"{name}: starts at the end of {from_rest}'s rest (t = {rest:g} s)", flush=True)
    run_dir.mkdir(parents=True, exist_ok=True)
    if not (run_dir / "specimen.h5").exists():
        shutil.copyfile(packed / "specimen.h5", run_dir / "specimen.h5")
    resume = (run_dir / "checkpoint.h5").exists()
    print(f"{name}: {'resuming' if resume else 'starting'}", flush=True)
    sim = Simulation(scenario, run_dir, scenario_text=scenario_path.read_text())
    try:
        result = sim.run(resume=resume, progress=False)
        sim.report()
        return result
    except RunError as err:
        print(f"{name}: stopped: {err}", flush=True)
        return None


def _restore_specimen_copy(source: Path, packed: Path) -> None:
    """Put the packed specimen back into the run folder ``source`` a variant branches from,
    where it lacks its copy (a folder restored from the state, which does not keep a run's
    copy of a packed specimen: :func:`save_state`)."""
    if not (source / "specimen.h5").exists():
        shutil.copyfile(packed / "specimen.h5", source / "specimen.h5")


def save_state() -> list[Path]:
    """Copy the resumable files (:data:`STATE_FILES`) of every folder under runs/soil-element/
    that is not a finished run into :data:`STATE` (the same layout), in place of what was
    kept before (a finished packing's checkpoint is not kept again); returns the copies. What
    runs/ lacks is restored first, so a new checkout keeps its state."""
    restore_state()

    def finished(folder: Path) -> bool:
        summary = folder / "summary.json"
        return summary.exists() and json.loads(summary.read_text()).get("status") == "completed"

    # a finished run whose rest another variant has yet to start from keeps what that start
    # needs (branch_from_rest), and its summary, so that it still reads as finished; the held
    # variant, until it starts, the experiment's last step checkpoints (branch_from_checkpoint)
    def waits(name: str) -> bool:
        return not finished(RUNS / name) and not (RUNS / name / "checkpoint.h5").exists()

    waiting = [n for n in list(EXPERIMENT_BRANCHES) + [EXPERIMENT_HELD] if waits(n)]
    steps_dir = RUNS / "experiment" / step_checkpoints.STEPS_FOLDER
    steps = []
    if waits(EXPERIMENT_HELD) and steps_dir.is_dir():
        steps = sorted(steps_dir.glob("step-*.checkpoint.h5"),
                       key=lambda p: int(p.name.split("-")[1]))[-KEPT_STEP_CHECKPOINTS:]
    # the state is written again, but for the step checkpoints it kept already: those stay as
    # they are (the same bytes, so the history holds each once)
    reused = {STATE / p.relative_to(RUNS) for p in steps}
    if STATE.exists():
        for p in sorted(STATE.rglob("*"), reverse=True):  # a folder's files before the folder
            if p.is_dir():
                if not any(p.iterdir()):
                    p.rmdir()
            elif p not in reused:
                p.unlink()
    kept = []
    for src in steps:
        dst = STATE / src.relative_to(RUNS)
        if not dst.exists():
            dst.parent.mkdir(parents=True, exist_ok=True)
            _deflated_copy(src, dst)
        kept.append(dst)
    for folder in sorted(p for p in RUNS.rglob("*") if p.is_dir() and p != steps_dir):
        files = STATE_FILES
        if folder == RUNS / "experiment" and finished(folder) and waiting and (folder / "rest.checkpoint.h5").exists():
            files = REST_SOURCE_FILES
        elif finished(folder) or (folder.parent == RUNS / "specimens" and finished(RUNS / folder.name)
                                  and not (folder.name == "experiment" and waiting)):
            continue  # finished (a run, or the specimen of a finished run): its extract is kept
        for name in files:
            src = folder / name
            if name == "specimen.h5" and folder.parent == RUNS and src.exists() and any(
                    filecmp.cmp(src, packed, shallow=False)
                    for packed in (RUNS / "specimens").glob("*/specimen.h5")):
                continue  # a run's copy of a packed specimen: run_variant copies it back
            if src.exists():
                dst = STATE / src.relative_to(RUNS)
                dst.parent.mkdir(parents=True, exist_ok=True)
                if name.endswith("checkpoint.h5"):
                    _deflated_copy(src, dst)
                else:
                    shutil.copyfile(src, dst)
                kept.append(dst)
    return kept


def _deflated_copy(src: Path, dst: Path) -> None:
    """Copy a state file (a checkpoint), deflated: about half the size."""
    from erodem.io.statefile import read_state_file, write_state_file

    attrs, parts = read_state_file(src)
    write_state_file(dst, parts, attrs, compress=True)


def restore_state() -> None:
    """Put the kept files of :data:`STATE` back under runs/soil-element/ where they are missing
    (a new checkout): the unfinished packings and runs resume from them."""
    if not STATE.exists():
        return
    for src in sorted(p for p in STATE.rglob("*") if p.is_file()):
        dst = RUNS / src.relative_to(STATE)
        if src.name == "packing.checkpoint.h5" and (dst.parent / "specimen.h5").exists():
            continue  # the packing has finished since: its checkpoint is spent
        if not dst.exists():
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
            print(f"restored {dst} from {src}", flush=True)


# ------------------------------------------------------------------ the report
def _conclusion_row(name: str, series_path: Path, width_label: str) -> str:

    from erodem.report.critical import conclude

    s = _float_series(series_path)
    c = conclude(s)
    return (f"| {name} | {width_label} | {c.initiation.describe()} | {c.skeleton_deformation.describe()} | "
            f"{s['time'][-1]:.3g} |")


def packing_progress(name: str) -> str:
    """Where a packing in progress stands (its checkpoint's operation, steps and wall time), or ""."""
    path = RUNS / "specimens" / name / "packing.checkpoint.h5"
    if not path.exists():
        return ""
    from erodem.io.statefile import read_state_file

    try:
        _, parts = read_state_file(path)
    except OSError:
        return ""
    p = parts.get("packing", {})
    when = time.strftime("%Y-%m-%d %H:%M", time.localtime(path.stat().st_mtime))
    return (f" Packing in progress: at {p.get('operation')!r} (operation {int(p.get('operation_index', 0)) + 1}), "
            f"{int(p.get('steps', 0)):,} steps, {float(p.get('wall_time_s', 0.0)) / 3600:.2f} h of packing "
            f"(wall clock, pauses of a stopped process included) "
            f"(checkpoint of {when}).")


def specimen_line(name: str) -> str:
    """Porosity, grain count, packing ratio and alpha of a variant's specimen."""
    path = RUNS / "specimens" / name / "specimen.h5"
    if not path.exists():
        return f"- {name}: not packed yet.{packing_progress(name)}"
    from erodem.specimen.io import load_specimen
    from erodem.specimen.stress import stress_partition

    spec = load_specimen(path)
    rep = spec.report
    part = stress_partition(spec).to_dict()
    return (f"- {name}: {spec.state.n} grains, n = {rep.porosity:.3f}, sample {rep.sample_height * 1e3:.1f} mm "
            f"tall; packing ratio {rep.unbalanced_force_ratio:.2g} ({'at rest' if rep.converged else 'NOT at rest'}); "
            f"alpha = {part['alpha']:.3f}, Terzaghi {part['terzaghi_gradient']:.3f}, "
            f"Skempton-Brogan {part['skempton_brogan_gradient']:.3f}.")


#: what an extract keeps: the classifier's columns and the three regions' porosities (the heave
#: reads bottom-up in them: the bottom loosens while the top densifies); extracts written
#: before 2026-12-24 17:20 have the classifier's columns only
EXTRACT_COLUMNS = seed_study.EXTRACT_COLUMNS + ("porosity_region_1", "porosity_region_2", "porosity_region_3")


def write_extracts() -> list[Path]:
    """The columns of :data:`EXTRACT_COLUMNS` of each finished run (4 significant digits) to
    tests/data/soil-element/, for test_soil_element_readings.py."""
    EXTRACTS.mkdir(parents=True, exist_ok=True)
    out = []
    for name in VARIANTS + [EXPERIMENT_NOREST]:
        summary = RUNS / name / "summary.json"
        if not summary.exists():
            continue
        status = json.loads(summary.read_text()).get("status")
        if status != "completed" and not (name == EXPERIMENT_NOREST and status == "interrupted"):
            continue
        s = _float_series(RUNS / name / "timeseries.csv")
        if name == EXPERIMENT_NOREST:  # its first step, the record of the rain
            keep = s["gradient"] == s["gradient"][0]
            s = {k: v[keep] for k, v in s.items()}
        out.append(seed_study.write_extract(EXTRACTS / f"{name}.csv", s, EXTRACT_COLUMNS))
    return out


#: the fines' vertical velocity at each snapshot of the experiment and of its still run, kept as
#: the snapshots are pruned (a run keeps its last few): written by :func:`record_fines_velocity`
FINES_VELOCITY = EXTRACTS / "experiment-fines-velocity.csv"
#: the fines' diameter bands [m] of that record: the experiment's 0.5-1.0 mm fines in fifths,
#: each with its own flotation gradient (erodem.coupling.flotation)
FINE_BANDS_M = (0.5e-3, 0.6e-3, 0.7e-3, 0.8e-3, 0.9e-3, 1.0e-3)
FINES_VELOCITY_RUNS = ("experiment", "experiment-still")


def _fine_bands() -> list[str]:
    """The labels of :data:`FINE_BANDS_M`'s bands in the record's column names ("0.5-0.6mm")."""
    return [f"{a * 1e3:.1f}-{b * 1e3:.1f}mm" for a, b in zip(FINE_BANDS_M, FINE_BANDS_M[1:])]


def _fines_velocity_columns() -> list[str]:
    bands = _fine_bands()
    return (["run", "time_s", "gradient", "fines_mean_vz_mm_s", "fines_up_percent"]
            + [f"vz_mm_s_{b}" for b in bands] + [f"up_percent_{b}" for b in bands])


@functools.cache
def _experiment_partition():
    """The experiment's specimen and its stress partition (loaded once a report), or None
    when the specimen is not here."""
    specimen = RUNS / "specimens" / "experiment" / "specimen.h5"
    if not specimen.exists():
        return None
    from erodem.specimen.io import load_specimen
    from erodem.specimen.stress import stress_partition

    grains = load_specimen(specimen)
    return grains, stress_partition(grains)


def record_fines_velocity() -> Path | None:
    """Add to :data:`FINES_VELOCITY` the snapshots of :data:`FINES_VELOCITY_RUNS` it lacks: at
    each, the gradient the series had, the fines' mean vertical velocity [mm/s] (positive: up)
    and the share of them moving up [%], for all fines and for each band of
    :data:`FINE_BANDS_M`. Every fine counts, not six tracked ones, so initiation reads as the
    fines turning from settling to rising."""
    import csv

    import h5py
    import numpy as np

    from erodem.monitors import fine_fraction_of

    columns = _fines_velocity_columns()
    rows = {}
    if FINES_VELOCITY.exists():
        with open(FINES_VELOCITY, newline="") as fh:
            rows = {(r["run"], r["time_s"]): r for r in csv.DictReader(fh)}
    added = 0
    for name in FINES_VELOCITY_RUNS:
        series = _series(name)
        if series is None:
            continue
        s = _float_series(series)
        for snap in sorted((RUNS / name / "snapshots").glob("snapshot_*.h5")):
            with h5py.File(snap, "r") as f:
                t = float(f.attrs["time [s]"])
                key = (name, f"{t:.4g}")
                if key in rows:
                    continue
                radius, v = f["grains/radius"][:], f["grains/velocity"][:]
                fraction = f["grains/fraction"][:]
            fine = fraction == fine_fraction_of(fraction, radius)
            vz, d = v[fine, 2], 2.0 * radius[fine]
            row = {"run": name, "time_s": f"{t:.4g}",
                   "gradient": f"{s['gradient'][min(np.searchsorted(s['time'], t * (1 - 1e-9)), len(s['time']) - 1)]:g}",
                   "fines_mean_vz_mm_s": f"{vz.mean() * 1e3:.4g}", "fines_up_percent": f"{100.0 * (vz > 0).mean():.4g}"}
            last = len(FINE_BANDS_M) - 2  # the last band holds its upper end
            for i, (tag, a, b) in enumerate(zip(_fine_bands(), FINE_BANDS_M, FINE_BANDS_M[1:])):
                band = (d >= a) & ((d < b) if i < last else (d <= b))
                row[f"vz_mm_s_{tag}"] = f"{vz[band].mean() * 1e3:.4g}" if band.any() else ""
                row[f"up_percent_{tag}"] = f"{100.0 * (vz[band] > 0).mean():.4g}" if band.any() else ""
            rows[key] = row
            added += 1
    if not rows:
        return None
    if added:
        EXTRACTS.mkdir(parents=True, exist_ok=True)
        with open(FINES_VELOCITY, "w", newline="") as fh:
            w = csv.DictWriter(fh, columns)
            w.writeheader()
            for key in sorted(rows, key=lambda k: (FINES_VELOCITY_RUNS.index(k[0]), float(k[1]))):
                w.writerow(rows[key])
    return FINES_VELOCITY


def fines_velocity_section() -> list[str]:
    """The record of :func:`record_fines_velocity` as a table: per band, the fines' mean vertical
    velocity against the band's flotation gradient (the gradient that lifts its mid-size fine
    touching nothing), the experiment beside its still run at the same time."""
    import csv

    path = record_fines_velocity()
    if path is None:
        return []
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    bands = _fine_bands()
    floats = [""] * len(bands)
    if _experiment_partition() is not None:
        import numpy as np

        from erodem.coupling.flotation import flotation_gradient

        grains, stress = _experiment_partition()
        radii = np.asarray(grains.state.radius, float)
        floats = [f" (floats at {flotation_gradient(0.25 * (a + b), radii, stress.porosity, specific_gravity=stress.specific_gravity):.2f})"
                  for a, b in zip(FINE_BANDS_M, FINE_BANDS_M[1:])]
    head = ("| run | t [s] | i | all fines: mean v_z [mm/s] (moving up [%]) | "
            + " | ".join(f"{b[:-2]} mm{f}" for b, f in zip(bands, floats)) + " |")
    out = ["The fines' vertical velocity at the snapshots (every fine, positive up: mean, and the share "
           "moving up), by diameter band, each band's flotation gradient in its heading; a band rises "
           "on its own once the gradient passes its flotation gradient. The still run (i = 0 throughout) "
           "is the settling the experiment's fines would have without the gradient:", "",
           head, "|" + "---|" * (4 + len(bands))]
    for r in rows:
        cells = [f"{r[f'vz_mm_s_{b}']} ({r[f'up_percent_{b}']})" for b in bands]
        out.append(f"| {r['run']} | {r['time_s']} | {r['gradient']} | {r['fines_mean_vz_mm_s']} "
                   f"({r['fines_up_percent']}) | " + " | ".join(cells) + " |")
    out.append("")
    turned = gradients_own_fines_velocity(rows)
    if turned:
        out += ["The gradient's own share of it (superposition, as for the outlet velocity): at each time "
                "both runs have a snapshot, the experiment's mean vertical velocity less the still run's "
                "[mm/s], all fines and by band; a band the gradient lifts reads positive:", "",
                "| t [s] | i | all fines | " + " | ".join(f"{b[:-2]} mm" for b in bands) + " |",
                "|" + "---|" * (3 + len(bands))]
        for r in turned:
            out.append(f"| {r['time_s']:g} | {r['gradient']:g} | {r['all']:+.3f} | "
                       + " | ".join(f"{v:+.3f}" for v in r["bands"]) + " |")
        out.append("")
    return out


def gradients_own_fines_velocity(rows: list[dict]) -> list[dict]:
    """At each time both the experiment and its still run have a row of the fines-velocity
    record, the experiment's mean vertical velocities less the still run's [mm/s]: all fines
    (``all``) and per band of :data:`FINE_BANDS_M` (``bands``, smallest first), with the
    experiment's ``gradient``. The still run holds i = 0 from the same state, so the difference
    is what the gradient adds to the packing's settling (the superposition the outlet velocity
    is read by)."""
    bands = _fine_bands()
    by_run = {name: {float(r["time_s"]): r for r in rows if r["run"] == name} for name in FINES_VELOCITY_RUNS}
    experiment, still = (by_run[name] for name in FINES_VELOCITY_RUNS)
    out = []
    for t in sorted(set(experiment) & set(still)):
        e, s = experiment[t], still[t]
        out.append({"time_s": t, "gradient": float(e["gradient"]),
                    "all": float(e["fines_mean_vz_mm_s"]) - float(s["fines_mean_vz_mm_s"]),
                    "bands": [float(e[f"vz_mm_s_{b}"]) - float(s[f"vz_mm_s_{b}"]) for b in bands]})
    return out


def write_report(reading: str = "") -> Path:
    tube = seed_study.EXTRACTS / "settled-pgf.csv"
    rows = ["| variant | lateral boundary | initiation | skeleton deformation | simulated [s] |",
            "|---|---|---|---|---|",
            _conclusion_row("tube (seed study, settled-pgf)", tube, "Ø 20 mm tube, wall friction 0.5")]
    for name, width in PERIODIC.items():
        series = _series(name)
        label = f"periodic {width * 1e3:.2f} mm ({width / 7.5e-3:.2f} d_coarse)"
        rows.append(_conclusion_row(name, series, label) if series else f"| {name} | {label} | not run yet | | |")
    for name, (diameter, *_) in PROTOTYPE.items():
        series = _series(name)
        label = f"Ø {diameter * 1e3:.0f} mm tube ({diameter / 7.5e-3:.2f} d_coarse), wall friction 0.5"
        rows.append(_conclusion_row(name, series, label) if series else f"| {name} | {label} | not run yet | | |")
    parts = [
        "# The soil-element study: the soil's critical gradient, not the container's",
        "",
        ("Written by `python benchmarks/soil_element.py` (issue 23). Part (a): the test model's soil "
         "(7.5 / 0.75 mm, 4:1 by mass, target n 0.35, settled, pressure-gradient force on) under the "
         "seed's ramp (i = 1, 2, ..., 0.1 s each), in the Ø 20 mm tube of the seed-reproduction study "
         "and in periodic cells of the tube's cross-section and of twice its width. Only the container "
         "and the fluid cell size (5 mm -> 4.43 mm, to divide the width) differ from the tube's scenario. "
         "Item 2: the same scenario in the prototype's Ø 40 x 80 mm tube (5.33 coarse diameters wide; "
         "the prototype's target porosity, fluid cells and headroom)."),
        "",
    ]
    if reading:
        parts += ["## Reading", "", reading, ""]
    parts += ["## (a) The container", "", "\n".join(rows), "", "Specimens:", ""]
    tubes = list(PERIODIC) + list(PROTOTYPE)
    kept = {name: _kept_sections(name) for name in tubes}
    parts += [kept[name][0] for name in tubes] + [""]
    parts += [kept[name][1] for name in tubes if kept[name][1]]
    figure = write_container_figure()
    if figure is not None:
        parts += ["The skeleton-deformation gradient's bracket in each container against d_coarse / D (the "
                  "tubes' walls with friction 0.5; a periodic cell has none), each specimen's Terzaghi "
                  "gradient marked:", "",
                  f"![heave gradient against the container's width]({figure.relative_to(DOC.parent).as_posix()})",
                  ""]
    parts += ["## (b) The experiment", "", "Specimen:", "", specimen_line("experiment"), ""]
    parts += experiment_section()
    parts += fines_velocity_section()
    figure = write_outlet_figure()
    if figure is not None:
        parts += ["The outlet velocity at the end of each step against its gradient (the seed's Fig. 13), "
                  "with two Darcy lines: through the first step, and fitted to the first two steps (the "
                  "classifier's):", "",
                  f"![outlet velocity against gradient]({figure.relative_to(DOC.parent).as_posix()})", ""]
    parts += scaling_section()
    DOC.write_text("\n".join(parts))
    return DOC


def _kept_sections(name: str) -> tuple[str, str]:
    """A variant's specimen line and run section: from its folders where they are here (and
    then kept in :data:`FINISHED`), else as kept, else what there is (not packed, not run)."""
    kept = FINISHED / f"{name}.md"
    if (RUNS / name / "timeseries.csv").exists() and (RUNS / "specimens" / name / "specimen.h5").exists():
        line, section = specimen_line(name), seed_study.variant_section(name, RUNS / name)
        FINISHED.mkdir(parents=True, exist_ok=True)
        kept.write_text(line + "\n\n" + section)
        return line, section
    if kept.exists():
        line, _, section = kept.read_text().partition("\n\n")
        return line, section
    return specimen_line(name), ""


def _float_series(path: Path) -> dict:
    """A run's series (or an extract) with every column as floats (None: NaN)."""
    import numpy as np

    from erodem.io.outputs import read_series

    return {k: np.asarray(v, float) for k, v in read_series(path).items()}


def _save_figure(fig, name: str) -> Path:
    """Lay out, write to :data:`FIGURES` / ``name`` and close ``fig``; returns the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = FIGURES / name
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _series(name: str) -> Path | None:
    """A variant's series: its run's, else its extract in tests/data, else None."""
    for path in (RUNS / name / "timeseries.csv", EXTRACTS / f"{name}.csv"):
        if path.exists():
            return path
    return None


def _running(name: str) -> bool:
    """Whether the variant's series is that of a run still under way (no reading yet)."""
    summary = RUNS / name / "summary.json"
    done = summary.exists() and json.loads(summary.read_text()).get("status") == "completed"
    return _series(name) == RUNS / name / "timeseries.csv" and not done


#: how many of a run's last checkpoints its pace is read over (checkpoints every 0.01 s
#: simulated: the last 0.05 s)
PACE_CHECKPOINTS = 6


def pace(run_log: Path) -> float | None:
    """Simulated seconds per wall hour of a run over its last checkpoints within its latest
    resume (run.log's "checkpoint at t = ... s" lines and their times), or None with fewer
    than two. The study's long runs share a 2-core machine, so this is the pace they had,
    not a speed of the code."""
    import datetime as dt
    import re

    if not run_log.exists():
        return None
    marks = []
    for line in run_log.read_text().splitlines():
        if " resumed from t = " in line:
            marks = []  # a new process: its pace from its own checkpoints
        m = re.match(r"(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d),\d+ INFO checkpoint at t = ([0-9.eE+-]+) s", line)
        if m:
            marks.append((dt.datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S"), float(m.group(2))))
    marks = marks[-PACE_CHECKPOINTS:]
    if len(marks) < 2 or marks[-1][0] <= marks[0][0]:
        return None
    hours = (marks[-1][0] - marks[0][0]).total_seconds() / 3600.0
    return (marks[-1][1] - marks[0][1]) / hours


def experiment_section() -> list[str]:
    """Part (b)'s row and (c)'s on the same specimen: erodem's predicted gradients with their
    brackets, beside the experiment's 0.38, the seed model's 4.0 / 10 and the element's own
    Terzaghi and Skempton-Brogan gradients and the gradients at which its free fines float;
    what the rest did; then each run's step table
    (outlet velocity against gradient, the seed's Fig. 13 as numbers)."""

    from erodem.report.critical import conclude

    if _experiment_partition() is not None:
        from erodem.coupling.flotation import specimen_free_fines

        grains, stress = _experiment_partition()
        part, free = stress.to_dict(), specimen_free_fines(grains, stress)
        gradients = (f"{part['terzaghi_gradient']:.3g} | {part['skempton_brogan_gradient']:.3g} "
                     f"(alpha {part['alpha']:.3f}) | {free['free_fine_gradient_smallest']:.2f}-"
                     f"{free['free_fine_gradient_largest']:.2f} (their drag share "
                     f"{100.0 * free['fines_drag_share']:.0f} %)")
    else:
        gradients = "(specimen not here) | | "
    rows = ["| run | initiation | skeleton deformation (failure) | experiment | seed model / 10 | "
            "Terzaghi at the element's n | Skempton-Brogan | free fines float (smallest-largest) |",
            "|---|---|---|---|---|---|---|---|"]
    notes, tables = [], []
    for name in list(EXPERIMENT) + list(EXPERIMENT_SCALED):
        label = SCALED_NAMES.get(name, "the physical ramp: i = 0.1, 0.2, ... 0.1 s each")
        series = _series(name)
        if series is None:
            rows.append(f"| {name} ({label}) | not run yet | | | | | | |")
            continue
        s = _float_series(series)
        if _running(name):
            where = ("at the rest (i = 0)" if s["gradient"][-1] == 0.0
                     else f"in the step at i = {s['gradient'][-1]:g}")
            rate, end = pace(RUNS / name / "run.log"), seed_study.run_duration(RUNS / name)
            left = f"; {rate:.3g} simulated s an hour lately" if rate else ""
            if rate and end:
                left += (f", its duration ({end:g} s) ~{(end - s['time'][-1]) / rate:.0f} h of that pace away, "
                         "less if it stops one step past its failure")
            rows.append(f"| {name} ({label}) | running: t = {s['time'][-1]:.3g} s, {where}{left} | | | | | | |")
            continue
        c = conclude(s)
        rows.append(f"| {name} ({label}), simulated {s['time'][-1]:.3g} s | {c.initiation.describe()} | "
                    f"{c.skeleton_deformation.describe()} | {EXPERIMENT_FAILURE_GRADIENT:g} | "
                    f"{SEED_MODEL_GRADIENT / SEED_GRADIENT_FACTOR:g} | {gradients} |")
        still = _series("experiment-still")
        if name in EXPERIMENT and still is not None:  # the same, read with the settling's flow taken out
            from erodem.report.critical import subtract_baseline

            b = subtract_baseline(s, _float_series(still))
            cb = conclude(b)
            rows.append(f"| {name}, less experiment-still's outlet velocity (`erodem report --baseline`), "
                        f"to t = {b['time'][-1]:.3g} s | {cb.initiation.describe()} | "
                        f"{cb.skeleton_deformation.describe()} | | | | | |")
        if c.rest is not None:
            r = c.rest
            notes.append(f"- {name}'s rest (i = 0, {r.duration_s:.3g} s): the tracked fines at a mean "
                         f"{r.mean_fine_speed * 1e3:.2g} mm/s, {r.end_fine_speed * 1e3:.2g} mm/s at its end; "
                         f"the outlet velocity {r.outlet_velocity * 1e3:.2g} mm/s at its end; the skeleton "
                         f"porosity {r.porosity_change:+.4f}; fines lost {r.fine_loss_percent:.3g} %.")
        tables += [f"{name}:", "", "| i | stage | fines lost in the step [%] | outlet velocity [m/s] | "
                   "Darcy line [m/s] | porosity change from the ramp's start |", "|---|---|---|---|---|---|"]
        for st in c.steps:
            tables.append(f"| {st.gradient:g} | {st.stage} | {st.fine_loss_percent:.3g} | "
                          f"{st.outlet_velocity:.3g} | {st.darcy_velocity:.3g} | {st.porosity_change:+.4f} |")
        tables.append("")
    return rows + [""] + (notes + [""] if notes else []) + tables + superposition_section()


def superposition_section() -> list[str]:
    """The experiment's steps with the settling taken out: at each step's end, its outlet
    velocity less experiment-still's at the same time (the rest continued at i = 0), the
    gradient's own flow, and that over i, the element's permeability step by step (a line
    through the origin: Darcy's; rising: the pores opening)."""
    import numpy as np

    from erodem.report.critical import step_groups, subtract_baseline

    exp, still = _series("experiment"), _series("experiment-still")
    if exp is None or still is None:
        return []
    e = _float_series(exp)
    b = subtract_baseline(e, _float_series(still))  # the rows the still run covers
    out = ["The experiment's steps with the settling's flow taken out (superposition): at each step's "
           "end, its outlet velocity less `experiment-still`'s at the same time, the rest continued at "
           "i = 0 (the gradient's own flow), and that over i (the element's permeability, per unit "
           "gradient):", "",
           "| i | t [s] | outlet velocity [mm/s] | at i = 0, same t [mm/s] | the gradient's flow [mm/s] | "
           "per unit gradient [mm/s] |", "|---|---|---|---|---|---|"]
    g = e["gradient"]
    shown = 0
    for end in (rows[-1] for rows in step_groups(g)):
        if g[end] == 0.0:
            continue  # the rest
        j = int(np.searchsorted(b["time"], e["time"][end] * (1.0 - 1e-9)))
        if j == len(b["time"]):
            break  # the still run has not got to this step's end (yet)
        flow, measured = b["outlet_velocity"][j], b["outlet_velocity_measured"][j]
        out.append(f"| {g[end]:g} | {e['time'][end]:.3g} | {measured * 1e3:.3g} | "
                   f"{(measured - flow) * 1e3:.3g} | {flow * 1e3:.3g} | {flow / g[end] * 1e3:.3g} |")
        shown += 1
    return out + [""] if shown else []


def write_outlet_figure() -> Path | None:
    """Outlet velocity at each step's end against the step's gradient for every variant with a
    series (the seed's Fig. 13), the experiment's failure gradient marked;
    docs/figures/soil-element/outlet_velocity_vs_gradient.png, or None without a series."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from erodem.report.critical import conclude

    found = [(n, _series(n)) for n in list(PERIODIC) + list(EXPERIMENT) + list(EXPERIMENT_SCALED)]
    found = [(n, p) for n, p in found if p is not None and not _running(n)]
    if not found:
        return None
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, len(found), figsize=(4.2 * len(found), 3.8), squeeze=False)
    for ax, (name, path) in zip(axes[0], found):
        c = conclude(_float_series(path))
        g = np.array([st.gradient for st in c.steps])
        v = np.array([st.outlet_velocity for st in c.steps])
        ax.plot(g, v, "o-", label="outlet velocity, end of step")
        ax.plot(g, [st.darcy_velocity for st in c.steps], "k--", lw=0.8, label="Darcy line (first 2 steps)")
        ax.plot(g, v[0] / g[0] * g, "k:", lw=0.8, label="Darcy line (first step)")
        if name in EXPERIMENT or name in EXPERIMENT_SCALED:
            ax.axvline(EXPERIMENT_FAILURE_GRADIENT, color="r", lw=0.8, label="experiment's failure, 0.38")
        if c.skeleton_deformation.gradient is not None:
            ax.axvline(c.skeleton_deformation.gradient, color="0.5", ls=":", label="skeleton deformation")
        if np.all(v > 0.0):  # a settling that drags the water down reads below zero: linear then
            ax.set_yscale("log")
        ax.set_title(name)
        ax.set_xlabel("hydraulic gradient i [-]")
        ax.set_ylabel("outlet velocity [m/s]")
        ax.legend(fontsize=7)
    return _save_figure(fig, "outlet_velocity_vs_gradient.png")


#: the containers of part (a) and item 2 on the test model's soil: variant -> (label, width
#: across [m] (a periodic cell's side, a tube's diameter), whether a wall bounds it, its
#: specimen's porosity after packing: the seed study's tube 0.495 (docs/seed-reproduction.md),
#: the cells' and the settled prototype's from their specimen lines (the study's "Specimens"))
CONTAINERS = {"tube (seed study, settled-pgf)": ("Ø 20 mm tube", TUBE_DIAMETER_M, True, 0.495),
              "prototype-settled": ("Ø 40 mm tube", PROTOTYPE["prototype-settled"][0], True, 0.383),
              "periodic-1x": ("periodic 17.7 mm", PERIODIC["periodic-1x"], False, 0.334),
              "periodic-2x": ("periodic 35.4 mm", PERIODIC["periodic-2x"], False, 0.360)}
#: the test model's coarse diameter [m] and solids' specific gravity G_s (2650 / 1000)
TEST_MODEL_COARSE_M = 7.5e-3
TEST_MODEL_GS = 2.65


def write_container_figure() -> Path | None:
    """The skeleton-deformation gradient's bracket of each container against the coarse
    diameter over the tube's (a periodic cell at 0: no wall), each specimen's Terzaghi
    gradient (G_s - 1)(1 - n) marked; docs/figures/soil-element/heave_gradient_vs_width.png,
    or None until every container has a finished series."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from erodem.report.critical import conclude

    ours = [n for n in CONTAINERS if n in PERIODIC or n in PROTOTYPE]
    paths = {"tube (seed study, settled-pgf)": seed_study.EXTRACTS / "settled-pgf.csv",
             **{n: _series(n) for n in ours}}
    if any(p is None or not p.exists() for p in paths.values()) or any(_running(n) for n in ours):
        return None
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for name, path in paths.items():
        label, width, walled, n = CONTAINERS[name]
        sk = conclude(_float_series(path)).skeleton_deformation
        # a wall's hold on a plug goes with its perimeter over its area, 4 / D: the x axis is
        # d_coarse / D, 0 without a wall (the two cells drawn just apart)
        across = TEST_MODEL_COARSE_M / width if walled else (-0.01 if width == PERIODIC["periodic-1x"] else 0.01)
        if sk.first_with is None:
            continue
        low = sk.last_without if sk.last_without is not None else 0.0
        ax.errorbar([across], [0.5 * (low + sk.first_with)], yerr=[[0.5 * (sk.first_with - low)]] * 2,
                    fmt="o" if walled else "s", capsize=4, label=f"{label}: {sk.describe()}")
        ax.plot([across], [(TEST_MODEL_GS - 1.0) * (1.0 - n)], "k_", ms=14)
    ax.plot([], [], "k_", ms=14, label="the specimen's Terzaghi (G_s - 1)(1 - n)")
    ax.set_xlabel("coarse diameter / tube diameter (0: periodic, no wall)")
    ax.set_ylabel("skeleton-deformation gradient (bracket)")
    ax.set_ylim(0.0, None)
    ax.set_title("the test model's soil, the seed's ramp", fontsize=10)
    ax.legend(fontsize=7)
    return _save_figure(fig, "heave_gradient_vs_width.png")


def scaling_section() -> list[str]:
    """Part (c): the two runs of the seed's check, side by side in scaled time t / T."""
    import numpy as np


    out = ["## (c) The seed's 10x assumption, its own check", "",
           ("The test model (Ø 20 x 40 mm, confined at n0 0.35, screen lid; the examples' "
            "test-model-i0.4.toml and test-model-i4.toml as they are, one specimen) at i = 0.4 for "
            "T = 0.5 s and at i = 4.0 for T = 0.05 s. The seed claims that porosity and seepage "
            "velocity follow the same trend in scaled time t / T. Values at t / T = 0.1, 0.25, 0.5, "
            "0.75, 1 (the last row at or before)."), "",
           "| run | t / T | t [s] | mean porosity | outlet velocity [m/s] | fines lost [%] |",
           "|---|---|---|---|---|---|"]
    for name in SCALING:
        series = _series(name)
        if series is None:
            out.append(f"| {name} | not run yet | | | | |")
            continue
        s = _float_series(series)
        T = 0.5 if name == "seed-i0.4" else 0.05
        for f in (0.1, 0.25, 0.5, 0.75, 1.0):
            # the last row at or before f T (a tie between two rows goes to the earlier, as
            # the runs' own times and their 4-digit extracts both give it)
            i = int(np.searchsorted(s["time"], f * T * (1.0 + 1e-9), side="right")) - 1
            if i < 0 or s["time"][i] < f * T - 0.05 * T:
                break
            out.append(f"| {name} | {f:g} | {s['time'][i]:.4g} | {s['porosity_mean'][i]:.4f} | "
                       f"{s['outlet_velocity'][i]:.3g} | {s['mass_loss_fine_percent'][i]:.3g} |")
    return out + [""]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=sorted(VARIANTS),
                    help="variants (default: all)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--report", action="store_true",
                    help="rewrite docs/soil-element.md from the runs there are (only when given)")
    ap.add_argument("--save-state", action="store_true",
                    help="only copy what resumes the unfinished variants (packing and run checkpoints, "
                         "series) into benchmarks/soil_element/state/, to commit between sessions")
    ap.add_argument("--extract", action="store_true",
                    help="write the classifier's columns of the finished runs to tests/data/soil-element/ "
                         "(after the runs of --only, if given; alone it runs nothing)")
    args = ap.parse_args(argv)
    if args.save_state:
        for path in save_state():
            print(f"kept {path}")
        return 0
    restore_state()
    # --report and --extract alone only read the runs there are: with neither, or with --only,
    # the variants run (an --extract that ran every variant started packing the finished ones)
    if args.only or not (args.report or args.extract):

        from erodem.threads import use_threads  # OpenMP first, then the thread count
        use_threads(args.threads)
        paths = write_scenarios(DURATION_S) | SCALING | EXPERIMENT
        for name in args.only or VARIANTS:
            if name in EXPERIMENT_BRANCHES:
                run_variant(name, paths[name], "experiment", pack=False, from_rest="experiment")
            elif name == EXPERIMENT_HELD:
                run_held()
            else:
                run_variant(name, paths[name], SCALING_SPECIMEN if name in SCALING else None)
    if args.extract:
        for path in write_extracts():
            print(f"wrote {path}")
    if args.report:  # only when asked: a new checkout's runs/ lacks the finished runs' folders,
        # and a report written from it would drop their sections (their extracts stay)
        reading = SCENARIOS / "READING.md"
        print(f"wrote {write_report(reading.read_text() if reading.exists() else '')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
