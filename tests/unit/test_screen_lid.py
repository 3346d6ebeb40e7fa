"""The screen lid (``sample.lid_at_seepage = "screen"``): grains finer than the opening pass
the lid and leave the sample; coarser ones rest on it (a permeameter's top mesh)."""

import numpy as np
import pytest

from erodem.config.scenario import ScenarioError, parse_scenario_text
from erodem.contact.linear import LinearContactModel
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.simulation.build import screen_opening_of
from erodem.state import ParticleState

LID_Z = 5.0e-3  # m


def _rising_pair():
    """A 1 mm and a 0.1 mm radius grain moving up at 0.1 m/s towards a lid at 5 mm, no gravity."""
    state = ParticleState.from_arrays([[-2e-3, 0.0, 3.0e-3], [2e-3, 0.0, 3.0e-3]], [1.0e-3, 0.1e-3], 2650.0,
                                      v=[[0.0, 0.0, 0.1], [0.0, 0.0, 0.1]], friction=0.5)
    walls = WallSet.container(0.010, LID_Z)
    return DEMEngine(state, walls, LinearContactModel(effective_modulus=1e8), dt=1e-7, gravity=(0.0, 0.0, 0.0))


def test_a_screen_passes_the_fine_and_stops_the_coarse():
    eng = _rising_pair()
    eng.screen_wall("lid", 0.5e-3)  # passes radii below 0.5 mm
    eng.run(400_000)  # 0.04 s: 4 mm of travel at 0.1 m/s
    z, r = eng.state.x[:, 2], eng.state.radius
    assert z[1] > LID_Z + r[1]  # the fine is through
    assert z[0] + r[0] <= LID_Z * (1.0 + 1e-3) and eng.state.v[0, 2] <= 0.0  # the coarse bounced off
    assert eng.plane_fn[1, 1] == 0.0  # the fine never touched the lid (plane 1 = "lid")


def test_a_solid_lid_stops_both():
    eng = _rising_pair()
    eng.run(400_000)
    assert np.all(eng.state.x[:, 2] + eng.state.radius <= LID_Z * (1.0 + 1e-3))


def test_default_opening_sits_in_the_grading_gap():
    x = np.zeros((3, 3))
    x[:, 0] = [0.0, 0.01, 0.02]
    state = ParticleState.from_arrays(x, [3.75e-3, 0.375e-3, 0.375e-3], 2650.0, fraction=[0, 1, 1])
    assert screen_opening_of(state) == pytest.approx(np.sqrt(7.5e-3 * 0.75e-3), rel=1e-12)
    one = ParticleState.from_arrays(x, [1e-3] * 3, 2650.0)
    with pytest.raises(ScenarioError, match="screen_opening"):
        screen_opening_of(one)


def test_screen_keys_validated():
    base = ('name = "x"\n[sample]\nfile = "a.h5"\nlid_at_seepage = "{lid}"\n{more}\n[loading]\n'
            'gradient = {{ kind = "constant", value = 1.0 }}\nduration = 0.01\n')
    sc = parse_scenario_text(base.format(lid="screen", more="screen_opening = 2e-3"))
    assert sc.sample.lid_at_seepage == "screen" and sc.sample.screen_opening == 2e-3
    with pytest.raises(ScenarioError, match="sample.lid_at_seepage = 'mesh'"):
        parse_scenario_text(base.format(lid="mesh", more=""))
    with pytest.raises(ScenarioError, match="sample.screen_opening = -0.001"):
        parse_scenario_text(base.format(lid="screen", more="screen_opening = -1e-3"))


def test_the_run_erodes_at_the_screen(tmp_path):
    from erodem.simulation import DEFAULT_SCENARIO, Simulation

    from tests.conftest import tiny_specimen

    text = DEFAULT_SCENARIO.replace('lid_at_seepage = "removed"\n', 'lid_at_seepage = "screen"\n'
                                                                   "screen_opening = 1.5e-3\n")
    assert 'lid_at_seepage = "screen"' in text
    specimen = tiny_specimen()
    lid_z = float(specimen.walls["lid"].point[2])
    model = Simulation(parse_scenario_text(text), tmp_path / "run", specimen=specimen).build()
    assert model.engine.walls["lid"].active and model.engine.walls["lid"].passes_below == 0.75e-3
    assert model.erosion_height == lid_z < model.grid.z_outlet
