"""examples/api.py (the scripting API: pack, run, read the series, plot) runs on a tiny
scenario under SMOKE_TEST=1 and passes its own checks against exact values."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from erodem.io.outputs import read_series

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "api.py"


def test_api_example_runs_and_checks(tmp_path):
    env = dict(os.environ, SMOKE_TEST="1")
    done = subprocess.run([sys.executable, str(EXAMPLE), str(tmp_path / "out")], env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "checks passed" in done.stdout
    out = tmp_path / "out"
    for name in ("specimen.h5", "series.png", "run/timeseries.csv", "run/summary.json",
                 "run/scenario.resolved.toml"):
        assert (out / name).exists(), name
    series = read_series(out / "run" / "timeseries.csv")
    # the stepwise load of the smoke scenario (steps of 1 ms over 2 ms): i = 1 and 2; the row at
    # t = 2 ms carries the gradient the grains felt (2), not i(2 ms) = 3, which was never applied
    np.testing.assert_array_equal(np.unique(series["gradient"]), [1.0, 2.0])
