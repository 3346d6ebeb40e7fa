"""Starting a run at the end of another run's rest (``erodem run --from-rest``), or from a
checkpoint it kept at a gradient step (``erodem run --from-checkpoint``).

A rest (``loading.gradient.rest``) holds i = 0 while a specimen settles under water; it can
cost hours (the experiment's element rests 0.2 s, ~1.6 h on one thread). Runs that differ
only in the ramp after it (the seed's ramp x 10, a longer hold per step) would each repeat
the same rest, bit for bit: before its end every one of them has i = 0 and the same
everything else. So a run with a rest keeps its checkpoint at the rest's end
(``rest.checkpoint.h5``, :data:`erodem.simulation.driver.REST_CHECKPOINT_FILE`), and
:func:`branch_from_rest` starts a new run folder from it: the source's specimen, that
checkpoint, its series up to the rest's end and its snapshots there. The new run then
resumes with its own ramp. It is the run it would have been from t = 0 (tests/examples/
test_rest_branch.py compares the two series bit for bit), for the cost of its ramp alone.

Only a scenario equal to the source's in everything but the ramp after the rest (the
gradient's ``start``, ``step`` and ``period``, ``loading.duration``,
``loading.stop_after_failure``, ``name``) may start there; any other difference is refused,
naming the fields.

The same holds at a later step for a ramp that agrees with the source's up to it: the same
ramp with a longer hold from a step on (``loading.gradient.hold_from``), started from the
source's checkpoint inside that step's first period (:func:`branch_from_checkpoint`; the
source keeps one checkpoint, overwritten, so benchmarks/keep_step_checkpoints.py copies one
per step while it runs).
"""

from __future__ import annotations

import shutil
import tomllib
from datetime import datetime
from pathlib import Path

from erodem.simulation.errors import RunFolderError

__all__ = ["STEPS_FOLDER", "branch_from_checkpoint", "branch_from_rest", "kept_checkpoint_origin",
           "ramp_only_differences"]

#: the folder, in a run's folder, of the checkpoints kept at its gradient steps' starts
#: (benchmarks/keep_step_checkpoints.py)
STEPS_FOLDER = "steps"

#: what may differ between a run and the run whose rest it starts from (dotted keys of the
#: resolved scenario)
RAMP_KEYS = ("name", "loading.duration", "loading.stop_after_failure", "loading.gradient.start",
             "loading.gradient.step", "loading.gradient.period", "loading.gradient.hold_from",
             "loading.gradient.hold_period")


def _flat(doc: dict, prefix: str = "") -> dict:
    """Every leaf of a TOML document by its dotted key, tables of a tagged union included
    (``loading.gradient.start``): unlike :func:`erodem.sweep.keys.flatten`, which keeps a
    union's table whole (an override replaces it wholesale), a ramp differs here key by key."""
    out = {}
    for key, value in doc.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flat(value, dotted + "."))
        else:
            out[dotted] = value
    return out


def ramp_only_differences(source_toml: str, target_toml: str) -> list[str]:
    """The dotted keys in which two resolved scenarios differ outside :data:`RAMP_KEYS`
    (an empty list: the target may start at the source's rest's end)."""
    a, b = _flat(tomllib.loads(source_toml)), _flat(tomllib.loads(target_toml))
    return sorted(k for k in set(a) | set(b) if k not in RAMP_KEYS and a.get(k) != b.get(k))


def branch_from_rest(scenario, source_dir: str | Path, target_dir: str | Path) -> float:
    """Fill ``target_dir`` (empty or absent) from the rest's end of the run in ``source_dir``,
    so that ``Simulation(scenario, target_dir).run(resume=True)`` runs ``scenario``'s ramp from
    there. Returns the rest's duration [s]. Refused (:class:`RunFolderError`) where the source
    kept no rest checkpoint, or where ``scenario`` differs from the source's in more than its ramp.
    """
    from erodem.simulation.driver import REST_CHECKPOINT_FILE
    from erodem.simulation.outputs import RESOLVED_SCENARIO_FILE

    source, target = Path(source_dir), Path(target_dir)
    rest = scenario.loading.rest if scenario.loading is not None else 0.0
    if rest <= 0.0:
        raise RunFolderError("--from-rest: this scenario has no rest (loading.gradient.rest = 0): "
                             "there is nothing to start from")
    kept = source / REST_CHECKPOINT_FILE
    if not kept.exists():
        raise RunFolderError(f"--from-rest: {source} holds no {REST_CHECKPOINT_FILE} (its run has not "
                             f"reached the end of its rest, or that was not a checkpoint time)")
    differing = ramp_only_differences((source / RESOLVED_SCENARIO_FILE).read_text(), scenario.to_toml())
    if differing:
        raise RunFolderError(
            f"--from-rest: this scenario differs from the one {source} ran in {', '.join(differing)}; "
            f"only the ramp after the rest may differ ({', '.join(RAMP_KEYS)})")
    _fill(source, kept, target, f"started at the end of the rest (t = {rest:g} s) of the run in "
                                f"{source.resolve()}: its specimen, checkpoint, series and snapshots up to there",
          "--from-rest")
    return rest


def kept_checkpoint_origin(kept: str | Path) -> Path:
    """The folder of the run that kept the checkpoint ``kept``: the run folder above its
    :data:`STEPS_FOLDER`, or the checkpoint's own folder (a run's own checkpoint)."""
    kept = Path(kept)
    return kept.parent.parent if kept.parent.name == STEPS_FOLDER else kept.parent


def branch_from_checkpoint(scenario, source_dir: str | Path, kept: str | Path, target_dir: str | Path) -> float:
    """Fill ``target_dir`` (empty or absent) from a checkpoint ``kept`` of the run in
    ``source_dir`` (one kept at a gradient step's start by benchmarks/keep_step_checkpoints.py),
    so that ``Simulation(scenario, target_dir).run(resume=True)`` runs ``scenario`` on from
    there: the run it would have been from t = 0, where the two ramps applied the same
    gradients up to the checkpoint's time (the same ramp with a longer hold from a later step,
    ``loading.gradient.hold_from``). Returns the checkpoint's time [s].

    Refused (:class:`RunFolderError`, naming what differs) where ``scenario`` differs from the
    source's outside its ramp (:data:`RAMP_KEYS`), or where its ramp applies other gradients
    before the checkpoint's time (:meth:`erodem.schedules.GradientSchedule.same_history`).
    """
    from erodem.config.scenario import parse_scenario_text
    from erodem.schedules import GradientSchedule
    from erodem.simulation.checkpoint import check_checkpoint
    from erodem.simulation.outputs import RESOLVED_SCENARIO_FILE

    source, target, kept = Path(source_dir), Path(target_dir), Path(kept)
    if not kept.exists():
        raise RunFolderError(f"--from-checkpoint: no checkpoint {kept}")
    t_kept = check_checkpoint(kept)
    resolved = (source / RESOLVED_SCENARIO_FILE).read_text()
    differing = ramp_only_differences(resolved, scenario.to_toml())
    if differing:
        raise RunFolderError(
            f"--from-checkpoint: this scenario differs from the one {source} ran in {', '.join(differing)}; "
            f"only the ramp may differ ({', '.join(RAMP_KEYS)})")
    ran = GradientSchedule.from_config(parse_scenario_text(resolved).loading.gradient)
    differs = ran.same_history(GradientSchedule.from_config(scenario.loading.gradient), t_kept)
    if differs is not None:
        raise RunFolderError(
            f"--from-checkpoint: before the checkpoint's time (t = {t_kept:g} s) this scenario's ramp "
            f"applies other gradients than the one {source} ran: {differs}")
    _fill(source, kept, target, f"started from the checkpoint {kept.name} (t = {t_kept:g} s) of the run in "
                                f"{source.resolve()}: its specimen, that checkpoint, its series and snapshots "
                                f"up to there", "--from-checkpoint")
    return t_kept


def _fill(source: Path, kept: Path, target: Path, note: str, what: str) -> None:
    """Copy into ``target`` (empty or absent) the source run's specimen, the checkpoint
    ``kept`` as the target's own, the source's series (the resumed run keeps its rows up to
    the checkpoint's time) and the snapshots and VTK files the checkpoint lists; log ``note``."""
    from erodem.io.outputs import write_pvd
    from erodem.simulation.checkpoint import check_checkpoint, read_checkpoint_part
    from erodem.simulation.driver import CHECKPOINT_FILE, SPECIMEN_FILE, describe_run
    from erodem.simulation.outputs import SERIES_FILE

    found = describe_run(target) if target.exists() else None
    if found is not None:
        raise RunFolderError(f"{what}: {target} already holds {found}; give another -o folder")
    check_checkpoint(kept)
    target.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source / SPECIMEN_FILE, target / SPECIMEN_FILE)
    shutil.copyfile(kept, target / CHECKPOINT_FILE)
    # the series (the resumed run keeps its rows up to the checkpoint's time, drops the rest)
    shutil.copyfile(source / SERIES_FILE, target / SERIES_FILE)
    # the rest's snapshots and VTK files, as the checkpoint lists them, and their collections
    listed = read_checkpoint_part(kept, "outputs")  # RunOutputs.checkpoint_state's lists
    snapshots = list(listed["snapshot_files"])
    vtk = list(zip(listed["vtk_times"], listed["vtk_kinds"], listed["vtk_files"]))
    for folder, names in (("snapshots", snapshots), ("vtk", [n for _, _, n in vtk])):
        if names:
            (target / folder).mkdir(exist_ok=True)
        for name in names:  # a source resumed elsewhere may lack some: the run goes on without them
            if (source / folder / name).exists():
                shutil.copyfile(source / folder / name, target / folder / name)
    vtk = [(t, kind, name) for t, kind, name in vtk if (target / "vtk" / name).exists()]
    if vtk:
        write_pvd(target / "vtk", [(float(t), kind, target / "vtk" / name) for t, kind, name in vtk])
    stamp = datetime.now().strftime("%Y-%m-%d %H:%M:%S,%f")[:-3]
    with open(target / "run.log", "a") as log_file:
        log_file.write(f"{stamp} INFO {note}\n")
