"""The packing report's fines freedom (issue 22): the share of the finest grains that touch
nothing, and whether the fines pass the skeleton's tightest pore throats (0.155 D), on hand
cases whose answer is known."""

import math

import numpy as np
import pytest

from erodem.contact.linear import LinearContactModel
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.specimen import measure
from erodem.specimen.common import _fines_freedom
from erodem.state import ParticleState

GAP = 1e-4  # m: between grains that do not touch


def _engine(x, r):
    state = ParticleState.from_arrays(np.asarray(x, float), np.asarray(r, float), 2650.0, friction=0.5)
    walls = WallSet.box((-0.05, -0.05, -0.05), (0.05, 0.05, 0.05))
    engine = DEMEngine(state, walls, LinearContactModel(), dt=1e-9, gravity=(0.0, 0.0, 0.0))
    engine.run(1)  # the contacts of the first step
    return engine


def test_a_fine_in_contact_and_one_in_the_open_give_one_half():
    R, r = 2e-3, 0.2e-3
    # two coarse touching, a fine touching the first, a fine far from everything
    x = [[0, 0, 0], [2 * R * 0.999, 0, 0], [0, 0, (R + r) * 0.999], [0, 0.02, 0]]
    engine = _engine(x, [R, R, r, r])
    fines = np.array([2, 3])
    assert measure.contact_free_share(engine, fines) == pytest.approx(0.5, abs=0)
    assert measure.contact_free_share(engine, np.array([0, 1])) == pytest.approx(0.0, abs=0)


def test_a_fine_on_a_wall_is_not_free():
    engine = _engine([[0, 0, -0.05 + 0.2e-3 * 0.999]], [0.2e-3])
    assert measure.contact_free_share(engine, np.array([0])) == 0.0


@pytest.mark.parametrize("ratio, passes", [(10.0, True), (1.0 / 0.15, True), (1.0 / 0.16, False), (2.0, False)])
def test_fines_pass_the_skeleton_when_finer_than_its_tightest_throat(ratio, passes):
    """The throat between three touching spheres of D is (2 / sqrt 3 - 1) D = 0.1547 D."""
    assert (2.0 / math.sqrt(3.0) - 1.0) == pytest.approx(0.1547, abs=1e-4)
    R = 2e-3
    r = R / ratio
    x = [[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0.01, 0.01, 0.0]]
    record = _fines_freedom(_engine(x, [R, R, r, r]))
    assert record["fines_pass_skeleton"] is passes
    assert record["fines_without_contact"] == 1.0  # all four apart


def test_one_size_reports_no_fines():
    assert _fines_freedom(_engine([[0, 0, 0], [0.01, 0, 0]], [1e-3, 1e-3])) == {}
