"""The soil-element study's committed scenarios (benchmarks/soil_element/*.toml) are what the
study writes and change only what their variant is about: a difference in a run is then the
variant's, and a resumed run goes on with the scenario it started with."""

import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import soil_element  # noqa: E402  (the study's module, benchmarks/soil_element.py)

from erodem.config.scenario import load_scenario  # noqa: E402


def _differing(a: dict, b: dict, prefix: str = "") -> set[str]:
    """Dotted keys whose values differ between two TOML documents."""
    keys = set(a) | set(b)
    out = set()
    for k in keys:
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out |= _differing(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.add(f"{prefix}{k}")
    return out


def _doc(path: Path) -> dict:
    return tomllib.loads(path.read_text())


@pytest.mark.parametrize("name", sorted(soil_element.PROTOTYPE))
def test_the_settled_prototype_is_the_tube_variant_in_the_prototypes_tube(name):
    path = soil_element.SCENARIOS / f"{name}.toml"
    load_scenario(path)  # valid
    written = soil_element.prototype_doc(*soil_element.PROTOTYPE[name], soil_element.DURATION_S)
    assert _doc(path) == written
    changed = _differing(_doc(soil_element.BASE), written)
    assert changed == {"name", "sample.container.diameter", "sample.container.height", "sample.porosity",
                       "fluid.cell_size", "fluid.headroom", "loading.duration", "loading.stop_after_failure"}
    assert written["sample"]["preparation"] == "settled"


#: what each scaled variant changes of the experiment's scenario, and how
SCALED_CHANGES = {
    "experiment-x10": {"name", "loading.gradient.start", "loading.gradient.step", "loading.duration",
                       "loading.stop_after_failure"},
    "experiment-hold2": {"name", "loading.gradient.period", "loading.duration"},
}


def test_every_scaled_variant_is_checked():
    assert set(SCALED_CHANGES) == set(soil_element.EXPERIMENT_SCALED)


@pytest.mark.parametrize("name", sorted(soil_element.EXPERIMENT_SCALED))
def test_the_scaled_experiment_changes_only_its_ramp(name):
    path = soil_element.SCENARIOS / f"{name}.toml"
    load_scenario(path)  # valid
    base = _doc(soil_element.EXPERIMENT["experiment"])
    changed = _differing(base, _doc(path))
    # the same sample, packing and DEM: it runs on the experiment's specimen
    assert changed == SCALED_CHANGES[name]
    loading, physical = _doc(path)["loading"], base["loading"]
    # one step past the failure, as the physical ramp; the x10 ramp at its failure's end (its
    # element lifts off whole in that step: the next would carry it out of the domain)
    assert physical["stop_after_failure"] == 1
    assert loading["stop_after_failure"] == (0 if name == "experiment-x10" else 1)
    # the same rest at i = 0 first: the same specimen, settled the same way, under each ramp
    rest = physical["gradient"]["rest"]
    assert loading["gradient"]["rest"] == rest == soil_element.EXPERIMENT_REST_S
    if name == "experiment-x10":  # every gradient x 10, the same hold
        assert loading["gradient"]["start"] == pytest.approx(soil_element.SEED_GRADIENT_FACTOR * physical["gradient"]["start"])
        assert loading["gradient"]["step"] == pytest.approx(soil_element.SEED_GRADIENT_FACTOR * physical["gradient"]["step"])
    else:  # the same gradients, each held twice as long, to the same last gradient
        assert loading["gradient"]["period"] == pytest.approx(2 * physical["gradient"]["period"])
        assert loading["duration"] - rest == pytest.approx(2 * (physical["duration"] - rest))


def test_the_still_twin_is_the_experiments_rest_continued_at_zero_gradient():
    """experiment-still starts at the experiment's rest's end (the same specimen and everything
    else) and holds i = 0 for the physical ramp's first five steps: its outlet velocity is the
    settling's own flow that the experiment's steps are read against."""
    from erodem.simulation.branch import ramp_only_differences

    path = soil_element.SCENARIOS / "experiment-still.toml"
    scenario = load_scenario(path)
    base = soil_element.EXPERIMENT["experiment"]
    assert _differing(_doc(base), _doc(path)) == {"name", "loading.gradient.start", "loading.gradient.step",
                                                  "loading.duration", "loading.stop_after_failure"}
    assert scenario.loading.rest == soil_element.EXPERIMENT_REST_S
    physical = _doc(base)["loading"]["gradient"]
    assert scenario.loading.duration == pytest.approx(soil_element.EXPERIMENT_REST_S + 5 * physical["period"])
    # i = 0 all through, so the run's conclusion reads all of it as a rest
    times = np.linspace(0.0, scenario.loading.duration, 81)
    from erodem.schedules import GradientSchedule

    schedule = GradientSchedule.from_config(scenario.loading.gradient)
    assert all(schedule(t) == 0.0 for t in times)
    # and it may start where the experiment's rest ends (--from-rest)
    assert ramp_only_differences(load_scenario(base).to_toml(), scenario.to_toml()) == []


def _write_series(path: Path, rows: dict[str, np.ndarray]) -> None:
    from erodem.io.outputs import TimeSeriesWriter

    writer = TimeSeriesWriter(path, list(rows))
    for i in range(len(next(iter(rows.values())))):
        writer.write({c: float(v[i]) for c, v in rows.items()})
    writer.close()


def test_the_superposition_table_takes_the_still_runs_flow_out_of_each_step(tmp_path, monkeypatch):
    """Synthetic series: a settling flow decaying as -0.6 exp(-t / 0.2) mm/s in both runs, plus
    k i with k = 4 mm/s in the experiment's steps; the table gives back k at each step's end,
    and stops where the still run has not got yet."""
    dt, rest, period = 1e-3, 0.3, 0.1
    t = np.round(np.arange(1, 701) * dt, 9)
    g = np.where(t <= rest + 1e-12, 0.0, np.round(0.1 * np.ceil(np.round((t - rest) / period, 9)), 9))
    settle = -0.6e-3 * np.exp(-t / 0.2)
    k = 4e-3
    _write_series(tmp_path / "experiment.csv", {"time": t, "gradient": g, "outlet_velocity": settle + k * g})
    z = t <= 0.55  # the still run is behind: its series ends at 0.55 s
    _write_series(tmp_path / "still.csv", {"time": t[z], "gradient": 0 * t[z], "outlet_velocity": settle[z]})
    monkeypatch.setattr(soil_element, "_series", lambda name: tmp_path / {"experiment": "experiment.csv",
                                                                         "experiment-still": "still.csv"}[name])
    rows = [r for r in soil_element.superposition_section() if r.startswith("| 0.")]
    assert [r.split(" | ")[0] for r in rows] == ["| 0.1", "| 0.2"]  # 0.3 ends at 0.6 s, past the still's end
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert float(cells[5]) == pytest.approx(k * 1e3, rel=1e-2)  # mm/s per unit gradient


def test_the_experiments_row_is_read_again_with_the_still_runs_flow_taken_out(tmp_path, monkeypatch):
    """experiment_section: a finished experiment gets a second row, its conclusion with
    experiment-still as the baseline (erodem report --baseline), over the rows the still run
    covers. Synthetic: the settling's flow -0.58 - 1.71 exp(-t / 0.07) mm/s in both, k i in
    the experiment's steps, nothing else moving: neither reading finds a critical gradient."""
    dt, rest, period = 1e-3, 0.3, 0.1
    t = np.round(np.arange(0, 701) * dt, 9)
    g = np.where(t <= rest + 1e-12, 0.0, np.round(0.1 * np.ceil(np.round((t - rest) / period, 9)), 9))
    settle = -0.58e-3 - 1.71e-3 * np.exp(-t / 0.07)
    quiet = {"mass_loss_fine_percent": 0 * t, "skeleton_porosity_mean": 0 * t + 0.399,
             "speed_C1": 0 * t + 1e-5, "speed_F1": 0 * t + 1e-5}
    _write_series(tmp_path / "experiment.csv", {"time": t, "gradient": g, "outlet_velocity": settle + 4.2e-3 * g,
                                                **quiet})
    z = t <= 0.55
    _write_series(tmp_path / "still.csv", {"time": t[z], "gradient": 0 * t[z], "outlet_velocity": settle[z],
                                           **{k: v[z] for k, v in quiet.items()}})
    files = {"experiment": "experiment.csv", "experiment-still": "still.csv"}
    monkeypatch.setattr(soil_element, "_series", lambda name: tmp_path / files[name] if name in files else None)
    monkeypatch.setattr(soil_element, "_running", lambda name: False)
    monkeypatch.setattr(soil_element, "RUNS", tmp_path / "runs")
    rows = [r for r in soil_element.experiment_section() if r.startswith("| experiment")]
    assert len(rows) == 2 + len(soil_element.EXPERIMENT_SCALED)
    base = rows[1]
    assert "less experiment-still's outlet velocity" in base and "to t = 0.55 s" in base
    assert base.count("not reached (up to i = 0.3)") == 2


def test_a_runs_pace_is_read_from_its_latest_processs_checkpoints(tmp_path):
    """pace(): simulated seconds per wall hour over the last checkpoints after the latest
    resume; the earlier process's faster checkpoints do not count."""
    log = tmp_path / "run.log"
    log.write_text("\n".join([
        "2026-12-24 10:00:00,000 INFO checkpoint at t = 0.1 s",
        "2026-12-24 10:01:00,000 INFO checkpoint at t = 0.2 s",
        "2026-12-24 11:00:00,000 INFO resumed from t = 0.2 s",
        "2026-12-24 11:10:00,000 INFO checkpoint at t = 0.21 s",
        "2026-12-24 11:20:00,000 INFO checkpoint at t = 0.22 s",
        "2026-12-24 11:30:00,000 INFO checkpoint at t = 0.23 s",
        "2026-12-24 11:31:00,000 INFO the rest's end: its checkpoint kept as rest.checkpoint.h5",
    ]) + "\n")
    assert soil_element.pace(log) == pytest.approx(0.06)  # 0.02 s in 20 min
    log.write_text("2026-12-24 11:10:00,000 INFO checkpoint at t = 0.21 s\n")
    assert soil_element.pace(log) is None
    assert soil_element.pace(tmp_path / "none.log") is None


def test_the_gradients_own_fines_velocity_is_the_experiment_less_its_still_run_at_equal_times():
    """The study's superposition of the fines' velocities: only times both runs have, the
    experiment's less the still run's, band by band."""
    bands = soil_element._fine_bands()

    def row(run, t, i, all_, first):
        r = {"run": run, "time_s": f"{t:.4g}", "gradient": str(i), "fines_mean_vz_mm_s": str(all_)}
        r.update({f"vz_mm_s_{b}": str(first + k) for k, b in enumerate(bands)})
        return r

    rows = [row("experiment", 0.45, 0.2, -0.95, -1.0), row("experiment", 0.5, 0.2, -0.9, -0.9),
            row("experiment-still", 0.4, 0.0, -1.3, -1.4), row("experiment-still", 0.45, 0.0, -1.2, -1.5)]
    (only,) = soil_element.gradients_own_fines_velocity(rows)
    assert only["time_s"] == 0.45 and only["gradient"] == 0.2
    assert only["all"] == pytest.approx(0.25, abs=1e-12)
    assert only["bands"] == pytest.approx([0.5] * len(bands), abs=1e-12)


def _finished_experiment(folder: Path, failure: float | None, status: str = "completed") -> None:
    """A stand-in of the experiment's run folder: its summary, failed at ``failure``."""
    import json

    folder.mkdir(parents=True, exist_ok=True)
    deformation = ({"status": "resolved", "gradient": failure} if failure is not None
                   else {"status": "not_reached", "gradient": None})
    (folder / "summary.json").write_text(json.dumps({"status": status, "skeleton_deformation": deformation}))


def test_the_held_variant_holds_the_experiments_ramp_from_the_step_below_its_failure(tmp_path):
    """Failed at i = 0.9: the held variant is the experiment's ramp with the steps from i = 0.8
    on held 0.2 s each, to the same last gradient, and it may start from the experiment's
    checkpoint at the start of i = 0.8 (t = 1.0 s): the same scenario but for its ramp, the
    same gradients before that time."""
    from erodem.config.scenario import parse_scenario_text
    from erodem.config.toml import dumps
    from erodem.schedules import GradientSchedule
    from erodem.simulation.branch import ramp_only_differences

    _finished_experiment(tmp_path, 0.9)
    loading, k = soil_element.held_loading(tmp_path)
    assert k == 7
    doc = _doc(soil_element.EXPERIMENT["experiment"])
    base_loading = doc["loading"]
    doc["loading"] = loading
    assert _differing(_doc(soil_element.EXPERIMENT["experiment"]), doc) == {
        "loading.gradient.hold_from", "loading.gradient.hold_period", "loading.duration"}
    held = parse_scenario_text(dumps(doc))  # valid
    assert held.loading.gradient.hold_from == 0.8 and held.loading.gradient.hold_period == soil_element.HELD_PERIOD_S
    ran = GradientSchedule.from_config(load_scenario(soil_element.EXPERIMENT["experiment"]).loading.gradient)
    schedule = GradientSchedule.from_config(held.loading.gradient)
    t_kept = ran.step_start(k)
    assert t_kept == pytest.approx(1.0)
    assert ran.same_history(schedule, t_kept) is None
    assert schedule.step_start(k + 1) - schedule.step_start(k) == pytest.approx(soil_element.HELD_PERIOD_S)
    # to the experiment's last gradient: its 13 steps, the last 6 held twice as long
    last = round((base_loading["duration"] - base_loading["gradient"]["rest"]) / base_loading["gradient"]["period"]) - 1
    assert schedule(held.loading.duration - 1e-9) == pytest.approx(ran(base_loading["duration"] - 1e-9))
    assert held.loading.duration == pytest.approx(schedule.step_start(last) + soil_element.HELD_PERIOD_S)
    assert ramp_only_differences(load_scenario(soil_element.EXPERIMENT["experiment"]).to_toml(), held.to_toml()) == []
    # the checkpoint it starts from, as the watcher names it
    import keep_step_checkpoints

    assert keep_step_checkpoints.step_checkpoint_name(ran, k) == "step-7-i0.8.checkpoint.h5"


@pytest.mark.parametrize("failure, status", [(None, "completed"), (0.9, "interrupted"), (0.1, "completed")])
def test_the_held_variant_waits_for_a_failure_above_the_first_step(tmp_path, failure, status):
    assert soil_element.held_loading(tmp_path) is None  # no summary yet
    _finished_experiment(tmp_path, failure, status)
    assert soil_element.held_loading(tmp_path) is None


def _state_file(path: Path, value: float) -> None:
    from erodem.io.statefile import write_state_file

    path.parent.mkdir(parents=True, exist_ok=True)
    write_state_file(path, {"grains": {"x": np.full(2000, value)}}, {"time [s]": value})


def test_a_saved_state_keeps_the_experiments_last_step_checkpoints_once_each(tmp_path, monkeypatch):
    """While the held variant has not started, the state keeps the experiment's last
    KEPT_STEP_CHECKPOINTS step checkpoints; one kept already is not written again (the same
    bytes, so the history holds it once), and one that fell out is dropped."""
    runs, state = tmp_path / "runs", tmp_path / "state"
    monkeypatch.setattr(soil_element, "RUNS", runs)
    monkeypatch.setattr(soil_element, "STATE", state)
    steps = runs / "experiment" / "steps"
    _state_file(runs / "experiment" / "checkpoint.h5", 0.5)
    for k in range(4):
        _state_file(steps / f"step-{k + 5}-i0.{k + 6}.checkpoint.h5", 0.8 + 0.1 * k)
    soil_element.save_state()
    kept = state / "experiment" / "steps"
    assert sorted(p.name for p in kept.iterdir()) == ["step-6-i0.7.checkpoint.h5", "step-7-i0.8.checkpoint.h5",
                                                      "step-8-i0.9.checkpoint.h5"]
    first = {p.name: p.read_bytes() for p in kept.iterdir()}
    assert (state / "experiment" / "checkpoint.h5").exists()
    _state_file(steps / "step-9-i1.0.checkpoint.h5", 1.2)
    soil_element.save_state()
    assert sorted(p.name for p in kept.iterdir()) == ["step-7-i0.8.checkpoint.h5", "step-8-i0.9.checkpoint.h5",
                                                      "step-9-i1.0.checkpoint.h5"]
    for name in ("step-7-i0.8.checkpoint.h5", "step-8-i0.9.checkpoint.h5"):
        assert (kept / name).read_bytes() == first[name]
    assert not (tmp_path / "state.steps").exists()
    # and they come back to a new checkout's runs/
    import shutil

    shutil.rmtree(runs)
    soil_element.restore_state()
    assert sorted(p.name for p in steps.iterdir()) == ["step-7-i0.8.checkpoint.h5", "step-8-i0.9.checkpoint.h5",
                                                       "step-9-i1.0.checkpoint.h5"]
