"""Numbers as the user wrote them (issue 25 item 5): a ramp of 0.1 steps gives the gradients
0.1, 0.2, 0.3, ... (not 0.30000000000000004) in timeseries.csv, summary.json and report.md,
and the fluid step 2e-05 (not 1.9999999999999998e-05)."""

import csv
import json

import pytest

from erodem.config.scenario import parse_scenario_text
from erodem.schedules import GradientSchedule
from erodem.simulation import Simulation
from tests.examples.small_runs import lattice_specimen, quick_text

RAMP = '{ kind = "steps", start = 0.1, step = 0.1, period = 2e-4 }'
#: the ramp's steps as the user would write them
WRITTEN = ["0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9", "1.0"]


def test_step_values_come_from_the_integer_index():
    g = GradientSchedule("steps", (0.1, 0.1, 2e-4))
    assert [g.step_value(k) for k in range(10)] == [float(w) for w in WRITTEN]
    assert [g(k * 2e-4) for k in range(10)] == [float(w) for w in WRITTEN]  # at each step's start
    assert g(3 * 2e-4 - 1e-12) == 0.3 and g(2.5 * 2e-4) == 0.3
    assert GradientSchedule("steps", (0.1, 0.2, 0.1)).step_value(3) == 0.7  # the quick default's


@pytest.fixture(scope="module")
def ramp_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("ramp")
    text = quick_text(gradient=RAMP, duration=2e-3, interval=1e-4, snapshot=1e-3, checkpoint=1e-3)
    sim = Simulation(parse_scenario_text(text), run_dir, scenario_text=text, specimen=lattice_specimen())
    summary = sim.run(progress=False)
    sim.report()
    return run_dir, summary


def test_the_series_holds_the_written_gradients(ramp_run):
    run_dir, _ = ramp_run
    with open(run_dir / "timeseries.csv", newline="") as fh:
        cells = [row["gradient"] for row in csv.DictReader(fh)]
    assert set(cells) == set(WRITTEN)  # the text itself: repr of the written values


def test_summary_and_report_hold_the_written_gradients(ramp_run):
    run_dir, summary = ramp_run
    data = json.loads((run_dir / "summary.json").read_text())
    assert [s["gradient"] for s in data["stages"]] == [float(w) for w in WRITTEN]
    for key in ("initiation", "skeleton_deformation"):
        for field in ("gradient", "last_without", "first_with"):
            value = data[key][field]
            assert value is None or repr(value) in WRITTEN, (key, field, value)
    assert data["dem_timestep"]["fluid_step_s"] == 1e-4  # as the scenario writes it
    assert "0.30000000000000004" not in (run_dir / "summary.json").read_text()
    report = (run_dir / "report.md").read_text()
    rows = [line.split("|")[1].strip() for line in report.splitlines()
            if line.startswith("| ") and line[2:3].isdigit()]
    assert rows == ["0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9", "1"]
