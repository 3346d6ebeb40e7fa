"""``erodem run --from-checkpoint``: the same ramp held longer from a later step
(``loading.gradient.hold_from``), started from another run's checkpoint at that step's
start, is the run it would have been from t = 0, bit for bit (erodem.simulation.branch).
Before the checkpoint's time both runs applied the same gradients and the same everything
else. A ramp that applied other gradients before it is refused, naming the step."""

import json
import shutil

import numpy as np
import pytest

from erodem.cli import main
from erodem.config.scenario import ScenarioError, parse_scenario_text
from erodem.schedules import GradientSchedule
from tests.examples.small_runs import FILE_SCENARIO, same_series, specimen_file

REST, PERIOD = 2e-4, 2e-4  # s: 10 exchanges each
HOLD = 2 * PERIOD  # the longer hold, from the second step (i = 0.2) on
RAMP = "start = 0.1, step = 0.1"


def _scenario(folder, name, duration, extra_gradient=""):
    text = FILE_SCENARIO.replace("DURATION", repr(duration)).replace(
        'gradient = { kind = "steps", start = 0.1, step = 0.1, period = 1e-3 }',
        f'gradient = {{ kind = "steps", {RAMP}, period = {PERIOD!r}, rest = {REST!r}{extra_gradient} }}').replace(
        "checkpoint_interval = 1e-3", "checkpoint_interval = 1e-4")
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def _run(*args):
    assert main(["run", *map(str, args), "--no-progress", "--no-report"]) == 0


LONGER = f", hold_from = 0.2, hold_period = {HOLD!r}"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("step-branch")
    specimen_file(folder)
    # the source: the physical ramp into its second step; its last checkpoint is at that step's
    # start (a run writes none at its end)
    _run(_scenario(folder, "source", REST + 1.5 * PERIOD), "-o", folder / "source")
    steps = folder / "source" / "steps"
    steps.mkdir()
    from erodem.simulation.checkpoint import check_checkpoint

    assert check_checkpoint(folder / "source" / "checkpoint.h5") == pytest.approx(REST + PERIOD)
    shutil.copyfile(folder / "source" / "checkpoint.h5", steps / "step-1-i0.2.checkpoint.h5")
    longer = _scenario(folder, "longer", REST + PERIOD + 2 * HOLD, LONGER)
    _run(longer, "-o", folder / "longer")
    _run(longer, "-o", folder / "longer-branched", "--from-checkpoint", steps / "step-1-i0.2.checkpoint.h5")
    return folder


def test_the_longer_hold_schedule():
    sc = parse_scenario_text(_scenario_text(REST + PERIOD + 2 * HOLD, LONGER))
    g = GradientSchedule.from_config(sc.loading.gradient)
    t1 = REST + PERIOD  # the second step's start
    assert [g(t) for t in (0.5 * REST, REST + 0.5 * PERIOD, t1 + 0.5 * HOLD, t1 + 1.5 * HOLD)] == [0.0, 0.1, 0.2, 0.3]
    assert g.step_start(1) == pytest.approx(t1) and g.step_start(2) == pytest.approx(t1 + HOLD)
    plain = GradientSchedule.from_config(parse_scenario_text(_scenario_text(1.0)).loading.gradient)
    assert plain.same_history(g, t1 + 0.5 * PERIOD) is None  # the same up to inside step 1
    assert "step 2 starts" in plain.same_history(g, t1 + 1.5 * PERIOD)


def _scenario_text(duration, extra=""):
    return FILE_SCENARIO.replace("DURATION", repr(duration)).replace(
        'gradient = { kind = "steps", start = 0.1, step = 0.1, period = 1e-3 }',
        f'gradient = {{ kind = "steps", {RAMP}, period = {PERIOD!r}, rest = {REST!r}{extra} }}')


@pytest.mark.parametrize("extra, field", [(", hold_from = 0.25, hold_period = 4e-4", "not a gradient of this ramp"),
                                          (", hold_from = 0.2", "without hold_period")])
def test_a_longer_hold_off_the_ramp_or_half_given_is_refused(extra, field):
    with pytest.raises(ScenarioError, match=field):
        parse_scenario_text(_scenario_text(1.0, extra))


def test_the_branched_run_is_the_run_from_zero_bit_for_bit(runs):
    branched = same_series(runs / "longer", runs / "longer-branched")
    g = np.asarray(branched["gradient"])
    assert sorted(set(g.tolist())) == [0.0, 0.1, 0.2, 0.3]
    assert np.count_nonzero(g == 0.2) == 2 * np.count_nonzero(g == 0.1) > 0  # twice the first step's hold
    log = (runs / "longer-branched" / "run.log").read_text()
    assert "started from the checkpoint step-1-i0.2.checkpoint.h5" in log
    assert json.loads((runs / "longer-branched" / "summary.json").read_text())["status"] == "completed"


def test_a_ramp_that_differs_before_the_checkpoint_is_refused(runs, capsys):
    """Held longer from the first step (i = 0.1): by the checkpoint's time (the second step's
    start in the source) the longer ramp is still at i = 0.1, so the source's state there is
    not its state."""
    early = _scenario(runs, "early", REST + 4 * HOLD, f", hold_from = 0.1, hold_period = {HOLD!r}")
    code = main(["run", str(early), "-o", str(runs / "refused"), "--from-checkpoint",
                 str(runs / "source" / "steps" / "step-1-i0.2.checkpoint.h5"), "--no-progress", "--no-report"])
    err = capsys.readouterr().err
    assert code == 2 and "applies other gradients" in err and "step 1 starts" in err
    assert not (runs / "refused" / "checkpoint.h5").exists()


def test_a_kept_checkpoint_belongs_to_the_run_folder_above_its_steps_folder(tmp_path):
    """`erodem run --from-checkpoint` and the study's held variant find the source run the same
    way: the folder above a kept checkpoint's steps/ folder, or a run's own checkpoint's folder."""
    from erodem.simulation.branch import STEPS_FOLDER, kept_checkpoint_origin

    run = tmp_path / "experiment"
    assert kept_checkpoint_origin(run / STEPS_FOLDER / "step-7-i0.8.checkpoint.h5") == run
    assert kept_checkpoint_origin(run / "checkpoint.h5") == run
    assert kept_checkpoint_origin(str(run / "steps" / "step-1-i0.2.checkpoint.h5")) == run
