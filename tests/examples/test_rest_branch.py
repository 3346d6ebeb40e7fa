"""``erodem run --from-rest``: a run started at the end of another run's rest is the run it
would have been from t = 0 (erodem.simulation.branch). Bit for bit: before the rest's end
both runs hold i = 0 and the same everything else, and the DEM's bits do not depend on how
often a run was stopped and resumed (a resumed run continues from its checkpoint exactly)."""

import numpy as np
import pytest

from erodem.cli import main
from erodem.io.outputs import read_series
from erodem.simulation.driver import REST_CHECKPOINT_FILE
from tests.examples.small_runs import FILE_SCENARIO, same_series, specimen_file

REST, PERIOD = 2e-4, 2e-4  # s: 10 exchanges each
DURATION = REST + 2 * PERIOD
PHYSICAL = "start = 0.1, step = 0.1"
SCALED = "start = 1.0, step = 1.0"  # the seed's x 10


def _scenario(folder, ramp, extra="", name=None):
    text = FILE_SCENARIO.replace("DURATION", repr(DURATION)).replace(
        'gradient = { kind = "steps", start = 0.1, step = 0.1, period = 1e-3 }',
        f'gradient = {{ kind = "steps", {ramp}, period = {PERIOD!r}, rest = {REST!r} }}').replace(
        "checkpoint_interval = 1e-3", "checkpoint_interval = 1e-4") + extra
    name = name or ("scaled" if ramp == SCALED else "physical") + ("-other" if extra else "")
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def _run(*args):
    assert main(["run", *map(str, args), "--no-progress", "--no-report"]) == 0


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("branch")
    specimen_file(folder)
    physical, scaled = _scenario(folder, PHYSICAL), _scenario(folder, SCALED)
    _run(physical, "-o", folder / "physical")
    _run(scaled, "-o", folder / "scaled")
    _run(scaled, "-o", folder / "scaled-from-rest", "--from-rest", folder / "physical")
    return folder


def test_the_run_with_a_rest_keeps_its_checkpoint_at_the_rests_end(runs):
    assert (runs / "physical" / REST_CHECKPOINT_FILE).exists()


def test_the_branched_run_is_the_run_from_zero_bit_for_bit(runs):
    branched = same_series(runs / "scaled", runs / "scaled-from-rest")
    g = np.asarray(branched["gradient"])
    assert g[0] == 0.0 and g[-1] == 2.0  # the rest, then the scaled ramp
    log = (runs / "scaled-from-rest" / "run.log").read_text()
    assert "started at the end of the rest" in log and f"resumed from t = {REST:g} s" in log  # not run again


def test_a_scenario_that_differs_in_more_than_its_ramp_is_refused(runs, capsys):
    other = _scenario(runs, SCALED).read_text().replace("friction = 0.5\nwall_friction",
                                                         "friction = 0.4\nwall_friction")
    path = runs / "scaled-other.toml"
    path.write_text(other)
    code = main(["run", str(path), "-o", str(runs / "refused"), "--from-rest", str(runs / "physical"),
                 "--no-progress", "--no-report"])
    err = capsys.readouterr().err
    assert code == 2 and "dem.friction" in err and "only the ramp after the rest may differ" in err
    assert not (runs / "refused" / "checkpoint.h5").exists()


def test_a_source_without_a_rest_checkpoint_is_refused(runs, capsys):
    code = main(["run", str(_scenario(runs, SCALED)), "-o", str(runs / "refused2"), "--from-rest",
                 str(runs / "nowhere"), "--no-progress", "--no-report"])
    assert code == 2 and REST_CHECKPOINT_FILE in capsys.readouterr().err


def test_the_rest_continued_at_zero_gradient_runs_and_reports_as_all_rest(runs):
    """The soil-element study's experiment-still: the rest's state held at i = 0 after the
    rest's end (start = 0, step = 0), the settling's own flow, started from the physical run's
    rest and reported: its conclusion is a rest with no gradient step, and its series up to the
    rest's end is the source's."""
    import json

    path = _scenario(runs, "start = 0.0, step = 0.0", name="still")
    assert main(["run", str(path), "-o", str(runs / "still"), "--from-rest", str(runs / "physical"),
                 "--no-progress"]) == 0
    summary = json.loads((runs / "still" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["rest"]["duration_s"] > DURATION - 2 * PERIOD
    assert (runs / "still" / "report.md").exists()
    series, source = (read_series(runs / name / "timeseries.csv") for name in ("still", "physical"))
    assert np.all(np.asarray(series["gradient"]) == 0.0)
    t = np.asarray(series["time"])
    upto = t <= REST * (1 + 1e-9)
    assert np.array_equal(np.asarray(series["outlet_velocity"])[upto],
                          np.asarray(source["outlet_velocity"])[: int(upto.sum())])


def test_the_report_takes_the_still_runs_flow_out_of_the_ramps(runs):
    """``erodem report --baseline``: the physical run's report reads its outlet velocity less
    the still run's (the same state at i = 0), at each row; a baseline with a gradient is
    refused with its reason."""
    from erodem.report.critical import MEASURED_OUTLET, conclude, subtract_baseline

    if not (runs / "still" / "timeseries.csv").exists():
        test_the_rest_continued_at_zero_gradient_runs_and_reports_as_all_rest(runs)
    assert main(["report", str(runs / "physical"), "--baseline", str(runs / "still")]) == 0
    text = (runs / "physical" / "report.md").read_text()
    assert "less the baseline run" in text and MEASURED_OUTLET in text
    run, still = (read_series(runs / name / "timeseries.csv") for name in ("physical", "still"))
    steps = conclude(subtract_baseline(run, still)).steps
    t, v = np.asarray(run["time"]), np.asarray(run["outlet_velocity"])
    ends = [int(np.flatnonzero(np.asarray(run["gradient"]) == s.gradient)[-1]) for s in steps]
    assert [s.gradient for s in steps] == [0.1, 0.2]
    for step, k in zip(steps, ends):
        v_still = float(np.interp(t[k], np.asarray(still["time"]), np.asarray(still["outlet_velocity"])))
        assert step.outlet_velocity == pytest.approx(v[k] - v_still, rel=1e-12, abs=1e-15)
    assert main(["report", str(runs / "physical"), "--baseline", str(runs / "scaled")]) == 2
