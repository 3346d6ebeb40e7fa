"""A run resumed from its checkpoint and series alone (a study's state kept between sessions
holds no snapshots; a new machine has none of the old ones): it goes on, says which snapshots
are missing, keeps the rest in run.h5, and names its new snapshots past the old ones."""

import logging
import shutil

import h5py
import numpy as np

from erodem.config.scenario import parse_scenario_text
from erodem.io.outputs import read_series
from erodem.simulation import Simulation
from tests.conftest import tiny_specimen
from tests.examples.small_runs import FILE_SCENARIO

PERIOD = 2e-4


def _scenario(duration):
    text = FILE_SCENARIO.replace("DURATION", repr(duration)).replace(
        'gradient = { kind = "steps", start = 0.1, step = 0.1, period = 1e-3 }',
        f'gradient = {{ kind = "steps", start = 0.1, step = 0.1, period = {PERIOD!r} }}').replace(
        "snapshot_interval = 1e-3", "snapshot_interval = 1e-4").replace(
        "checkpoint_interval = 1e-3", "checkpoint_interval = 2e-4")
    return parse_scenario_text(text), text


def test_a_run_resumed_without_its_snapshots_goes_on_and_says_so(tmp_path, caplog):
    run_dir = tmp_path / "run"
    sc, text = _scenario(4e-4)
    Simulation(sc, run_dir, scenario_text=text, specimen=tiny_specimen()).run(progress=False)
    before = sorted(p.name for p in (run_dir / "snapshots").glob("*.h5"))
    assert before[:3] == ["snapshot_00000.h5", "snapshot_00001.h5", "snapshot_00002.h5"]
    # what a new machine has: the checkpoint (at 2e-4 s, listing snapshots 0-2) and the series,
    # not the snapshots; one of the listed ones is kept
    for name in ("snapshot_00000.h5", "snapshot_00002.h5"):
        (run_dir / "snapshots" / name).unlink()
    shutil.rmtree(run_dir / "vtk")
    longer, text2 = _scenario(8e-4)  # the same run, carried on to 8e-4 s
    with caplog.at_level(logging.WARNING, logger="erodem"):
        summary = Simulation(longer, run_dir, scenario_text=text2, specimen=tiny_specimen()).run(
            resume=True, progress=False)
    assert summary["status"] == "completed"
    warned = [r.getMessage() for r in caplog.records if "snapshot file(s)" in r.getMessage()]
    assert len(warned) == 1 and "snapshot_00000.h5, snapshot_00002.h5" in warned[0]
    after = sorted(p.name for p in (run_dir / "snapshots").glob("*.h5"))
    # the kept one stays; the new ones are numbered past the checkpoint's, none takes a missing name
    assert after[0] == "snapshot_00001.h5" and "snapshot_00000.h5" not in after
    assert "snapshot_00002.h5" not in after and len(after) >= 5
    t = np.asarray(read_series(run_dir / "timeseries.csv")["time"])
    assert t[-1] > 7.9e-4
    with h5py.File(run_dir / "run.h5", "r") as f:
        assert len(f["snapshots"]) == len(after)
