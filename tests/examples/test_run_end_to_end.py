"""A tiny seepage run end to end (seconds): bookkeeping, series, restart equality, report,
exact time, per-grain fields declared once, thread counts restored."""

import json
import shutil
import tomllib
import types
from dataclasses import dataclass

import h5py
import numba
import numpy as np
import pytest

from erodem.config.scenario import parse_scenario_text
from erodem.domain.walls import WallSet
from erodem.io.outputs import read_series
from erodem.simulation import COLUMNS, DEFAULT_SCENARIO, Simulation
from erodem.state import ParticleState, grain_field

DURATION = 2e-3  # s: 100 exchanges of the fluid step 2e-5 s
#: issue 16: a run of duration T ends at T to this relative error
EXACT_TIME_RTOL = 1e-15


@dataclass
class TaggedState(ParticleState):
    """A state with one more per-grain field, declared like the others and nowhere else."""

    tag: np.ndarray = grain_field("a dummy label", unit="-", dtype=np.int64, fill=-1)


def _lattice_specimen(state_class=ParticleState, escapees=0):
    """A loose lattice of 0.75 mm fines and a few 3 mm coarse grains in a 16 mm cylinder
    (``escapees`` more fines above the outlet plane, eroded at the first exchange)."""
    R, rf, rc, H = 0.008, 0.375e-3, 1.5e-3, 0.010
    g = np.arange(-R + rf, R - rf + 1e-12, 2.04 * rf)
    gz = np.arange(rf, H - rf, 2.0 * rf)
    X, Y, Z = np.meshgrid(g, g, gz, indexing="ij")
    p = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)
    p = p[np.hypot(p[:, 0], p[:, 1]) <= R - rf]
    coarse = np.array([[0.0, 0.0, 0.004], [0.004, 0.0, 0.007], [-0.003, -0.003, 0.002]])
    far = np.min(np.linalg.norm(p[:, None, :] - coarse[None], axis=2), axis=1) > rc + rf
    p = p[far][np.random.default_rng(0).random(far.sum()) < 0.6]
    above = np.column_stack([np.linspace(-0.004, 0.004, escapees), np.zeros(escapees),
                             np.full(escapees, 0.021)])
    x = np.vstack([coarse, p, above])
    r = np.concatenate([np.full(3, rc), np.full(len(p) + escapees, rf)])
    frac = np.concatenate([np.zeros(3, np.int32), np.ones(len(p) + escapees, np.int32)])
    extra = {"tag": 7 * np.arange(len(r)) + 3} if state_class is TaggedState else {}
    state = state_class.from_arrays(x, r, 2650.0, fraction=frac, **extra)
    walls = WallSet.container(2 * R, 0.02)
    return types.SimpleNamespace(state=state, walls=walls, report=types.SimpleNamespace(sample_height=H))


def _scenario(gradient=3.0):
    text = DEFAULT_SCENARIO.replace('{ kind = "steps", start = 0.1, step = 0.2, period = 0.1 }',
                                    f'{{ kind = "constant", value = {gradient} }}').replace(
        "duration = 0.5", f"duration = {DURATION}").replace(
        "\ninterval = 1e-3", "\ninterval = 2e-4").replace(
        "snapshot_interval = 2e-2", "snapshot_interval = 1e-3").replace(
        "checkpoint_interval = 2e-2", "checkpoint_interval = 1e-3")
    assert f"duration = {DURATION}" in text and "\ninterval = 2e-4" in text
    assert f"value = {gradient}" in text and "snapshot_interval = 1e-3" in text
    return parse_scenario_text(text), text


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run")
    sc, text = _scenario()
    sim = Simulation(sc, run_dir, scenario_text=text, specimen=_lattice_specimen())
    summary = sim.run(progress=False)
    return sim, run_dir, summary


def test_series_columns_exist_and_are_finite(finished_run):
    _, run_dir, _ = finished_run
    series = read_series(run_dir / "timeseries.csv")
    assert list(series) == COLUMNS
    n_rows = len(series["time"])
    assert n_rows == 11  # t = 0, 2e-4, ..., 2e-3
    for c in COLUMNS:
        if c.startswith("speed_"):
            continue
        assert np.all(np.isfinite(series[c])), c
    assert np.all(series["outlet_velocity"][1:] > 0)  # water flows up
    assert series["porosity_mean"][0] < 1.0


def test_mass_bookkeeping_is_exact(finished_run):
    sim, run_dir, summary = finished_run
    series = read_series(run_dir / "timeseries.csv")
    initial = summary["grains_initial"]
    assert np.all(series["n_grains"] + series["n_eroded"] == initial)
    model = sim.model
    assert model.engine.state.n + model.eroded.count == initial
    m0 = sim.books.initial_mass
    assert model.mass_in_domain() + model.eroded.total_mass == pytest.approx(m0, rel=1e-14)


def test_outputs_written(finished_run):
    _, run_dir, summary = finished_run
    for name in ("run.h5", "summary.json", "checkpoint.h5", "run.log", "vtk/grains.pvd",
                 "vtk/fluid.pvd"):
        assert (run_dir / name).exists(), name
    data = json.loads((run_dir / "summary.json").read_text())
    assert data["status"] == "completed"
    assert {"initiation_gradient", "skeleton_deformation_gradient", "stages"} <= set(data)


def test_resume_equals_uninterrupted(finished_run, tmp_path):
    sim, run_dir, _ = finished_run
    copy = tmp_path / "resumed"
    shutil.copytree(run_dir, copy)
    sc, text = _scenario()
    resumed = Simulation(sc, copy, scenario_text=text, specimen=_lattice_specimen())
    resumed.run(resume=True, progress=False)
    a = read_series(run_dir / "timeseries.csv")
    b = read_series(copy / "timeseries.csv")
    assert len(a["time"]) == len(b["time"])  # no row lost or duplicated
    for c in COLUMNS:
        np.testing.assert_array_equal(a[c], b[c], err_msg=c)


def test_time_is_exact_everywhere(finished_run):
    """Series, summary and checkpoint times are exchanges x dt_f: the run ends at T."""
    sim, run_dir, summary = finished_run
    assert summary["simulated_time_s"] == pytest.approx(DURATION, rel=EXACT_TIME_RTOL, abs=0.0)
    assert summary["exchanges"] * sim.model.fluid_dt == pytest.approx(DURATION, rel=EXACT_TIME_RTOL)
    t = read_series(run_dir / "timeseries.csv")["time"]
    np.testing.assert_allclose(t, 2e-4 * np.arange(11), rtol=EXACT_TIME_RTOL, atol=0.0)
    with h5py.File(run_dir / "checkpoint.h5") as f:
        assert f.attrs["time [s]"] == pytest.approx(1e-3, rel=EXACT_TIME_RTOL)  # the last before the end


def test_resolved_scenario_beside_the_given_text(finished_run):
    sim, run_dir, _ = finished_run
    assert (run_dir / "scenario.toml").read_text() == sim.scenario_text
    resolved = tomllib.loads((run_dir / "scenario.resolved.toml").read_text())
    assert resolved == sim.scenario.to_toml_dict()
    assert resolved["coupling"]["drag"] == "di_felice" and "max_steps" in resolved["sample"]["packing"]
    with h5py.File(run_dir / "run.h5") as f:
        assert f.attrs["scenario"] == sim.scenario_text
        assert tomllib.loads(f.attrs["scenario_resolved"]) == resolved


def test_a_new_per_grain_field_survives_removal_and_resume(tmp_path):
    """A field added to the state (a subclass, one declaration) is compacted with the grains
    as they erode, saved in checkpoints and restored on resume: the resumed run's series and
    fields equal the uninterrupted run's."""
    sc, text = _scenario()
    whole = Simulation(sc, tmp_path / "whole", scenario_text=text,
                       specimen=_lattice_specimen(TaggedState, escapees=4))
    whole.run(progress=False)
    s = whole.model.engine.state
    assert isinstance(s, TaggedState) and whole.model.eroded.count == 4  # grains were removed
    np.testing.assert_array_equal(s.tag, 7 * s.ids + 3)
    resumed_dir = tmp_path / "resumed"
    shutil.copytree(tmp_path / "whole", resumed_dir)
    again = Simulation(sc, resumed_dir, scenario_text=text,
                       specimen=_lattice_specimen(TaggedState, escapees=4))
    again.run(resume=True, progress=False)
    a, b = read_series(tmp_path / "whole" / "timeseries.csv"), read_series(resumed_dir / "timeseries.csv")
    for c in COLUMNS:
        np.testing.assert_array_equal(a[c], b[c], err_msg=c)
    r = again.model.engine.state
    for name, _ in TaggedState.grain_fields():
        np.testing.assert_array_equal(getattr(r, name), getattr(s, name), err_msg=name)
    with h5py.File(resumed_dir / "checkpoint.h5") as f:
        assert "tag" in f["model/engine/state"]


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 Numba threads")
def test_a_run_leaves_the_callers_thread_count(tmp_path):
    sc, text = _scenario()
    text = text.replace(f"duration = {DURATION}", "duration = 2e-4").replace(
        "wall_friction = 0.5", "wall_friction = 0.5\nthreads = 1")
    numba.set_num_threads(2)
    Simulation(parse_scenario_text(text), tmp_path, scenario_text=text,
               specimen=_lattice_specimen()).run(progress=False)
    assert numba.get_num_threads() == 2


def test_the_summary_says_how_the_kernels_ran(finished_run):
    """Numba's threads and threading layer, the step's chunks (one a thread from
    RUN_PARALLEL_MIN_GRAINS grains) and how they ran (erodem.threads.ExecutionChooser)."""
    from erodem.threads import RUN_PARALLEL_MIN_GRAINS

    sim, _, summary = finished_run
    rec = summary["threads"]
    assert rec["layer"] == numba.threading_layer()
    assert rec["parallel_min_grains"] == RUN_PARALLEL_MIN_GRAINS == sim.model.engine.parallel_min_grains
    many = rec["numba_threads"] > 1 and summary["grains_initial"] >= RUN_PARALLEL_MIN_GRAINS
    assert rec["chunks"] == (rec["numba_threads"] if many else 1)
    assert rec["execution"] == "auto" and rec["execution_switches"] >= 0


def test_report_files(finished_run):
    sim, run_dir, _ = finished_run
    md = sim.report()
    assert md.exists() and "initiation gradient" in md.read_text()
    pngs = list((run_dir / "figures").glob("*.png"))
    assert len(pngs) >= 10


def test_blow_up_stops_with_diagnosis_and_keeps_outputs(tmp_path):
    from erodem.simulation import RunError

    sc, text = _scenario()
    text = text.replace('timestep = "auto"', "timestep = 2e-5\nforce_timestep = true").replace(
        "[loading]", "[coupling]\ninterval = 1\n\n[loading]").replace(
        "\ntimestep = 1e-4\n", "\ntimestep = 2e-5\n")  # the fluid step: one DEM step
    assert "force_timestep = true" in text and "interval = 1\n" in text and "timestep = 1e-4" not in text
    sc = parse_scenario_text(text)
    sim = Simulation(sc, tmp_path, scenario_text=text, specimen=_lattice_specimen())
    with pytest.raises(RunError, match="runaway overlap|passed through wall|non-finite"):
        sim.run(progress=False)
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["status"].startswith("failed")
    assert (tmp_path / "timeseries.csv").read_text().count("\n") >= 2  # header + rows so far


def _ramp_run(run_dir, step, period, loading_lines):
    """The lattice run under i = step, 2 step, ... (``period`` [s] each), its duration line
    replaced by ``loading_lines``; returns the summary."""
    _, text = _scenario()
    text = text.replace('gradient = { kind = "constant", value = 3.0 }',
                        f'gradient = {{ kind = "steps", start = {step}, step = {step}, period = {period} }}').replace(
        f"duration = {DURATION}", loading_lines)
    assert '"steps"' in text and loading_lines in text
    return Simulation(parse_scenario_text(text), run_dir, scenario_text=text,
                      specimen=_lattice_specimen()).run(progress=False)


def test_a_ramp_run_reports_only_the_steps_it_applied(tmp_path):
    """A ramp of two steps over the whole duration: the last row (at t = duration) carries the
    second step's gradient, not the third's i(duration), and the summary has exactly two steps."""
    period = DURATION / 4
    summary = _ramp_run(tmp_path, 1.0, period, f"duration = {2 * period}")
    series = read_series(tmp_path / "timeseries.csv")
    assert series["gradient"][-1] == 2.0
    assert [st["gradient"] for st in summary["stages"]] == [1.0, 2.0]


def test_a_ramp_ends_at_its_failure_with_stop_after_failure(tmp_path):
    """loading.stop_after_failure = 0: the loose lattice under i = 3, 6, 9, 12 stops at the end
    of the step whose skeleton the summary finds deforming; the series ends there (no row of
    the next step), the summary says why, and the steps it reports are those run."""
    period = DURATION / 4
    summary = _ramp_run(tmp_path, 3.0, period, f"duration = {DURATION}\nstop_after_failure = 0")
    failed = summary["skeleton_deformation"]["first_with"]
    assert failed is not None, summary["conclusion"]  # the lattice gives way by i = 12
    stages = [st["gradient"] for st in summary["stages"]]
    assert stages[-1] == failed and stages == [3.0 * (k + 1) for k in range(len(stages))]
    assert summary["status"] == "completed"
    assert summary["simulated_time_s"] == pytest.approx(len(stages) * period, rel=1e-9)
    assert summary["stopped_after_failure"].endswith(f"at the end of i = {failed:g} (loading.stop_after_failure = 0)")
    assert read_series(tmp_path / "timeseries.csv")["gradient"][-1] == failed


def test_the_fines_and_coarse_mean_vertical_velocities_are_every_grains(finished_run):
    """The last row reads the run's final state: the fines' mean v_z, their share moving up
    and the coarse grains' mean v_z, over every grain still in the domain."""
    sim, run_dir, _ = finished_run
    last = {k: v[-1] for k, v in read_series(run_dir / "timeseries.csv").items()}
    s = sim.model.engine.state
    fine = s.fraction == sim.books.fine_fraction
    assert 0 < fine.sum() < s.n
    assert last["fines_mean_vertical_velocity"] == s.v[fine, 2].mean()
    assert last["fines_rising_percent"] == 100.0 * np.mean(s.v[fine, 2] > 0.0)
    assert last["coarse_mean_vertical_velocity"] == s.v[~fine, 2].mean()
