"""Runs in the periodic cell, assembled by the run's own builder (issue 21): a uniform bed
heaves at Terzaghi's i_c = (G_s - 1)(1 - n) within 10 %, frictional or not; a run killed
with SIGKILL and resumed equals the run left alone, row for row."""

import os
import shutil
import signal
import subprocess
import sys
import time
import types

import numpy as np
import pytest

from erodem.config.scenario import parse_scenario_text
from erodem.domain.walls import WallSet
from erodem.io.outputs import read_series
from erodem.simulation import COLUMNS
from erodem.simulation.build import build_model
from erodem.state import ParticleState
from erodem.units import QUARTZ_DENSITY_KG_M3, WATER_DENSITY_KG_M3

RHO_S, RHO_F = QUARTZ_DENSITY_KG_M3, WATER_DENSITY_KG_M3

# ----------------------------------------------------------------------------- heave
#: issue 4: heave at i_c within 10 %
HEAVE_TOL = 0.10
#: the bed: 8 layers of 2.5 mm grains in vertical columns, 7 x 7 columns on a square
#: lattice across a 20 mm cell (spacing 2.86 mm: no lateral contact), one fluid cell of
#: 20 mm across and over the bed (the tests/verification/test_coupling.py heave bed's
#: method: a uniform mapping, so every grain sees the bed's porosity and the balance
#: p_in A = i rho_f g H A = (rho_s - rho_f) g V_s gives i_c exactly)
HEAVE_D, HEAVE_LAYERS, HEAVE_COLUMNS = 2.5e-3, 8, 7
HEAVE_W = HEAVE_H = HEAVE_LAYERS * HEAVE_D
HEAVE_SETTLE_S = 0.01
HEAVE_LOAD_S = 0.04
#: top-layer rise that counts as heave [m]
HEAVE_RISE = 0.05 * HEAVE_D
#: below i_c the top may only move elastically (the cylinder's bed: ~1-3 um of 125 um)
HEAVE_ELASTIC_FRACTION = 0.1

HEAVE_SCENARIO = f'''
seed = 1
[sample]
container = {{ kind = "periodic", width = {HEAVE_W}, height = {HEAVE_H} }}
grading = [ {{ diameter = {HEAVE_D}, mass_fraction = 1.0 }} ]
porosity = 0.6
[dem]
timestep = 5e-6
effective_modulus = 1e7
friction = FRICTION
wall_friction = 0.0
local_damping = 0.7
[fluid]
cell_size = {HEAVE_W}
headroom = 0.0
mode = "darcy"
[coupling]
interval = 4
[loading]
gradient = {{ kind = "constant", value = 0.0 }}
duration = 0.05
'''


def _column_bed():
    s = HEAVE_W / HEAVE_COLUMNS
    g = -0.5 * HEAVE_W + s * (np.arange(HEAVE_COLUMNS) + 0.5)
    z = 0.5 * HEAVE_D + HEAVE_D * np.arange(HEAVE_LAYERS)
    X, Y, Z = np.meshgrid(g, g, z, indexing="ij")
    x = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    state = ParticleState.from_arrays(x, 0.5 * HEAVE_D, RHO_S)
    walls = WallSet.periodic_box(HEAVE_W, HEAVE_W, HEAVE_H)
    return types.SimpleNamespace(state=state, walls=walls, contacts=None,
                                 report=types.SimpleNamespace(sample_height=HEAVE_H))


def _heave(ratio, friction):
    sc = parse_scenario_text(HEAVE_SCENARIO.replace("FRICTION", str(friction)))
    model, geometry = build_model(sc, _column_bed())
    assert geometry.periodic and geometry.area == pytest.approx(HEAVE_W**2, rel=1e-15)
    assert model.grid.shape == (1, 1, 1)
    state, engine = model.engine.state, model.engine
    assert "lid" not in [w.name for w in engine.walls.planes if w.active]
    model.advance(HEAVE_SETTLE_S)
    porosity = 1.0 - state.volume.sum() / (model.grid.container_area * HEAVE_H)
    i_c = (RHO_S / RHO_F - 1.0) * (1.0 - porosity)
    top = state.x[:, 2] > HEAVE_H - HEAVE_D
    z0 = state.x[top, 2].mean()
    engine.local_damping = 0.0
    model.gradient = ratio * i_c
    model.advance(HEAVE_LOAD_S)
    return i_c, state.x[top, 2].mean() - z0


@pytest.mark.parametrize("friction", [0.5, 0.0])
@pytest.mark.parametrize("ratio", [1.0 - HEAVE_TOL, 1.0 + HEAVE_TOL])
def test_terzaghi_heave_in_the_periodic_cell(ratio, friction):
    i_c, rise = _heave(ratio, friction)
    assert 0.6 < i_c < 0.7  # n = 1 - 392 grains / (20 mm)^3 = 0.599
    if ratio < 1.0:
        assert abs(rise) < HEAVE_ELASTIC_FRACTION * HEAVE_RISE
    else:
        assert rise > HEAVE_RISE


# ----------------------------------------------------------------------------- restart
RUN_W, RUN_H = 0.010, 0.008
RUN_SCENARIO = '''
name = "periodic restart"
seed = 2
[sample]
file = "cell.h5"
lid_at_seepage = "removed"
[dem]
timestep = 2e-7
threads = 1
[fluid]
cell_size = 2.5e-3
headroom = 0.004
[coupling]
interval = 100
[loading]
gradient = { kind = "constant", value = 3.0 }
duration = 3e-3
[output]
interval = 2e-4
snapshot_interval = 1e-3
checkpoint_interval = 5e-4
'''
#: the killed run must have written a checkpoint and not finished: polled this often [s]
POLL_S = 0.02
#: the whole run's wall-time bound [s] (it takes a few seconds)
RUN_TIMEOUT_S = 240


def _cell_specimen_file(path):
    """A loose lattice of 0.75 mm fines and three 3 mm grains in a 10 x 10 mm cell, some of
    them across its faces, as a sample file."""
    from erodem.config.grading import Fraction, Grading
    from erodem.specimen.io import save_specimen
    from erodem.specimen.pack import PackingReport, Specimen
    from erodem.specimen.spec import SampleSpec

    rf, rc = 0.375e-3, 1.5e-3
    g = -0.5 * RUN_W + 2.04 * rf * (np.arange(int(RUN_W / (2.04 * rf))) + 0.5)
    gz = np.arange(rf, RUN_H - rf, 2.0 * rf)
    X, Y, Z = np.meshgrid(g, g, gz, indexing="ij")
    p = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    coarse = np.array([[0.0045, 0.0, 0.004], [-0.002, 0.0048, 0.0025], [0.0, -0.002, 0.006]])
    from erodem.domain.periodic import PeriodicCell

    cell = PeriodicCell(RUN_W, RUN_W)
    d = np.linalg.norm(cell.separation(p[:, None, :] - coarse[None]), axis=2)
    p = p[(d.min(axis=1) > rc + rf) & (np.random.default_rng(0).random(len(p)) < 0.6)]
    x = np.vstack([coarse, p])
    r = np.concatenate([np.full(3, rc), np.full(len(p), rf)])
    frac = np.concatenate([np.zeros(3, np.int32), np.ones(len(p), np.int32)])
    state = ParticleState.from_arrays(x, r, RHO_S, fraction=frac)
    walls = WallSet.periodic_box(RUN_W, RUN_W, RUN_H)
    grading = Grading([Fraction.single(2 * rc, 0.5, "coarse"), Fraction.single(2 * rf, 0.5, "fine")])
    spec = SampleSpec(None, RUN_H, grading, porosity=0.6, container_kind="periodic", container_width=RUN_W)
    n = 1.0 - state.volume.sum() / (RUN_W * RUN_W * RUN_H)
    report = PackingReport(
        counts={"coarse": 3, "fine": len(p)}, mass_fractions={}, porosity=n, target_porosity=n,
        sample_height=RUN_H, band_edges=[0.0, RUN_H], band_porosity=[n], coordination_number=0.0,
        contacts=0, wall_contacts=0, max_overlap_ratio=0.0, unbalanced_force_ratio=0.0,
        unbalanced_force_ratio_by_fraction={}, lid_height=RUN_H, steps=0, growth_steps=0,
        settle_steps=0, wall_time_s=0.0, initial_radius_scale=1.0, packing_timestep=2e-7,
        final_timestep=2e-7, threads=1, lid_removed=False, converged=True)
    save_specimen(Specimen(state=state, walls=walls, spec=spec, report=report), path)


def _erodem(*args, cwd, log):
    """``erodem run ...`` started in its own process group, its messages to ``log``."""
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    with open(cwd / log, "w") as fh:
        return subprocess.Popen([sys.executable, "-m", "erodem.cli", "run", *args, "--no-progress",
                                 "--no-report"], cwd=cwd, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                start_new_session=True)


def test_killed_and_resumed_periodic_run_equals_the_uninterrupted_one(tmp_path):
    _cell_specimen_file(tmp_path / "cell.h5")
    (tmp_path / "s.toml").write_text(RUN_SCENARIO)
    whole = _erodem("s.toml", "-o", "whole", cwd=tmp_path, log="whole.log")
    killed = _erodem("s.toml", "-o", "killed", cwd=tmp_path, log="killed.log")
    checkpoint = tmp_path / "killed" / "checkpoint.h5"
    t0 = time.monotonic()
    while not checkpoint.exists() and killed.poll() is None and time.monotonic() - t0 < RUN_TIMEOUT_S:
        time.sleep(POLL_S)
    os.killpg(killed.pid, signal.SIGKILL)  # kill -9, mid-run
    killed.wait()
    assert checkpoint.exists() and not (tmp_path / "killed" / "summary.json").exists()
    assert whole.wait(timeout=RUN_TIMEOUT_S) == 0, (tmp_path / "whole.log").read_text()
    resumed = _erodem("s.toml", "-o", "killed", "--resume", cwd=tmp_path, log="resumed.log")
    assert resumed.wait(timeout=RUN_TIMEOUT_S) == 0, (tmp_path / "resumed.log").read_text()
    a = read_series(tmp_path / "whole" / "timeseries.csv")
    b = read_series(tmp_path / "killed" / "timeseries.csv")
    assert len(a["time"]) == len(b["time"]) == 16  # t = 0, 2e-4, ..., 3e-3: none lost or twice
    for c in COLUMNS:
        np.testing.assert_array_equal(a[c], b[c], err_msg=c)
    assert np.all(a["outlet_velocity"][1:] > 0)  # water flows up through the cell
    assert 0.0 < a["porosity_mean"][0] < 1.0
    import h5py

    with h5py.File(sorted((tmp_path / "killed" / "snapshots").glob("*.h5"))[-1]) as f:
        x, image = f["grains/position"][()], f["grains/image"][()]
        real = f["grains/position_unwrapped"][()]
    np.testing.assert_array_equal(real, x + image * np.array([RUN_W, RUN_W, 0.0]))
    shutil.rmtree(tmp_path / "whole")
