"""A run with a rest (``loading.gradient.rest``) end to end: the series holds i = 0 for the
rest and the ramp after it, and summary.json reads the rest as a rest (docs/outputs.md)."""

import json

import numpy as np
import pytest

from erodem.config.scenario import parse_scenario_text
from erodem.io.outputs import read_series
from erodem.simulation import Simulation
from tests.conftest import tiny_specimen
from tests.examples.small_runs import FILE_SCENARIO

REST = 2e-4  # s: 10 exchanges of 2e-5 s
PERIOD = 2e-4
DURATION = REST + 2 * PERIOD


def test_the_run_rests_at_zero_then_ramps_and_the_summary_reads_the_rest(tmp_path):
    text = FILE_SCENARIO.replace("DURATION", repr(DURATION)).replace(
        'gradient = { kind = "steps", start = 0.1, step = 0.1, period = 1e-3 }',
        f'gradient = {{ kind = "steps", start = 0.1, step = 0.1, period = {PERIOD!r}, rest = {REST!r} }}')
    assert f"rest = {REST!r}" in text
    run_dir = tmp_path / "run"
    summary = Simulation(parse_scenario_text(text), run_dir, scenario_text=text,
                         specimen=tiny_specimen()).run(progress=False)
    s = read_series(run_dir / "timeseries.csv")
    t, g = np.asarray(s["time"]), np.asarray(s["gradient"])
    assert np.all(g[t < REST - 1e-9] == 0.0)
    assert np.all(g[(t > REST + 1e-9) & (t < REST + PERIOD - 1e-9)] == 0.1)
    assert np.all(g[t > REST + PERIOD + 1e-9] == 0.2)
    assert [st["gradient"] for st in summary["stages"]] == [0.1, 0.2]
    rest = summary["rest"]
    assert rest["duration_s"] == pytest.approx(t[g == 0.0][-1] - t[0])
    assert json.loads((run_dir / "summary.json").read_text())["rest"] == rest
