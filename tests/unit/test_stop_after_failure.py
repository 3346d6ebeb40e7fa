"""loading.stop_after_failure: the ramp ends a set number of gradient steps after the first
whose skeleton deforms, read from the series as the summary's classifier reads it."""

import pytest

from erodem.config.scenario import parse_scenario_text
from erodem.io.outputs import TimeSeriesWriter
from erodem.report.critical import conclude
from erodem.simulation import DEFAULT_SCENARIO
from erodem.simulation.failure import FailureWatch

COLUMNS = ["time", "gradient", "mass_loss_fine_percent", "outlet_velocity", "skeleton_porosity_mean",
           "speed_C0", "speed_F0"]
ROWS_PER_STEP = 10
PERMEABILITY = 0.01  # m/s per unit gradient: the Darcy line of the synthetic bed
FAILS_AT = 0.4  # the step at which the synthetic skeleton expands


def _rows(gradients, start=0):
    """A synthetic ramp: Darcy flow and a still skeleton, until the step FAILS_AT, where the
    skeleton's porosity rises by 0.02 (volume expansion: > StageThresholds.expansion_porosity)."""
    t = 1e-3 * start
    for g in gradients:
        for k in range(ROWS_PER_STEP):
            t += 1e-3
            failed = g >= FAILS_AT - 1e-12
            yield {"time": t, "gradient": g, "mass_loss_fine_percent": 0.0,
                   "outlet_velocity": PERMEABILITY * g * (1.5 if failed else 1.0),
                   "skeleton_porosity_mean": 0.30 + (0.02 * (k + 1) / ROWS_PER_STEP if failed else 0.0)
                   + (0.02 if g > FAILS_AT + 1e-12 else 0.0),
                   "speed_C0": 2e-3 if failed else 1e-5, "speed_F0": 1e-5}


def _feed(tmp_path, steps_after, gradients):
    """Write the ramp's rows and tell the watch at each step's end, as the driver does;
    stop where it says. Returns (watch, rows written, series path)."""
    path = tmp_path / "timeseries.csv"
    writer = TimeSeriesWriter(path, COLUMNS)
    watch = FailureWatch(path, steps_after)
    written = 0
    for g in gradients:
        for row in _rows([g], start=written):
            writer.write(row)
            written += 1
        watch.step_ended(g)
        if watch.reached is not None:
            break
    writer.close()
    return watch, written, path


@pytest.mark.parametrize("steps_after", [0, 1, 2])
def test_the_ramp_ends_the_given_steps_after_the_skeleton_deforms(tmp_path, steps_after):
    gradients = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]
    watch, written, path = _feed(tmp_path, steps_after, gradients)
    failed = gradients.index(FAILS_AT)
    assert written == (failed + 1 + steps_after) * ROWS_PER_STEP
    assert watch.reached is not None
    assert f"skeleton-deformation gradient {FAILS_AT:g} (bracket: 0.3 without, 0.4 with)" in watch.reached
    assert f"{steps_after} step(s) after it, at the end of i = {gradients[failed + steps_after]:g}" in watch.reached


def test_a_ramp_that_does_not_fail_runs_on(tmp_path):
    watch, written, _ = _feed(tmp_path, 0, [0.1, 0.2, 0.3])
    assert watch.reached is None and written == 3 * ROWS_PER_STEP


def test_the_watch_agrees_with_the_summary_classifier(tmp_path):
    """The watch stops where conclude(), reading the whole series as the summary does, puts
    the skeleton's deformation."""
    from erodem.io.outputs import read_series

    watch, written, path = _feed(tmp_path, 0, [0.1, 0.2, 0.3, 0.4, 0.5])
    done = conclude(read_series(path))
    assert done.skeleton_deformation.first_with == FAILS_AT
    assert [st.gradient for st in done.steps] == [0.1, 0.2, 0.3, 0.4]


def test_a_fresh_watch_on_a_resumed_series_reads_the_same(tmp_path):
    """The watch keeps nothing but the series file: one made afresh (a resumed run) on the
    rows up to the failing step stops there as the first did."""
    path = tmp_path / "timeseries.csv"
    writer = TimeSeriesWriter(path, COLUMNS)
    for row in _rows([0.1, 0.2, 0.3, 0.4]):
        writer.write(row)
    writer.close()
    watch = FailureWatch(path, 0)
    watch.step_ended(0.4)
    assert watch.reached is not None and "at the end of i = 0.4" in watch.reached


def test_stop_after_failure_needs_a_stepped_gradient():
    text = DEFAULT_SCENARIO.replace('{ kind = "steps", start = 0.1, step = 0.2, period = 0.1 }',
                                    '{ kind = "constant", value = 0.5 }').replace(
        "duration = 0.5", "duration = 0.5\nstop_after_failure = 1")
    assert "stop_after_failure = 1" in text
    with pytest.raises(Exception, match=r"stop_after_failure = 1.*gradient.kind = \"steps\".*'constant'"):
        parse_scenario_text(text)
    ok = parse_scenario_text(DEFAULT_SCENARIO.replace("duration = 0.5", "duration = 0.5\nstop_after_failure = 1"))
    assert ok.loading.stop_after_failure == 1
