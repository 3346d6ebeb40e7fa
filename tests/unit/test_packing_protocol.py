"""Pieces of the packing protocol: gravity stages, growth step, growth phases, and the
contact-history transfer between engines (docs/specimen.md)."""

import math

import numpy as np
import pytest

from erodem.contact.linear import LinearContactModel
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.specimen.pack import (
    ContactHistory,
    growth_phases,
    growth_step,
    settling_gravity_factors,
)
from erodem.specimen.placement import place, place_among
from erodem.state import ParticleState


def test_settling_gravity_factors_are_geometric_down_to_one():
    f = settling_gravity_factors(10.0, 2)
    assert f == pytest.approx([10.0, math.sqrt(10.0), 1.0], rel=1e-15)
    assert settling_gravity_factors(1.0, 4) == [1.0]


def test_growth_step_bounds_the_created_overlap():
    r = np.array([3.75e-3, 3.75e-3, 0.375e-3, 0.375e-3])
    both = np.ones(4, dtype=bool)
    # two growing grains: overlap eps (r_i + r_j) / min(r_i, r_j) <= 0.05 -> eps = 0.05 / 11
    assert growth_step(r, both, 0.05) == pytest.approx(0.05 / 11.0, rel=1e-15)
    fines = np.array([False, False, True, True])
    # only the fines grow: fine-fine 2 eps, fine-coarse eps r_f / r_c < eps
    assert growth_step(r, fines, 0.05) == pytest.approx(0.025, rel=1e-15)


def test_growth_phases_skeleton_then_finest_group():
    r = np.array([3.75e-3, 0.375e-3, 3.75e-3, 0.375e-3])
    skeleton, fines = growth_phases(r)
    np.testing.assert_array_equal(skeleton, [True, False, True, False])
    np.testing.assert_array_equal(fines, ~skeleton)
    (one,) = growth_phases(np.full(5, 1e-3))
    assert one.all()


def test_place_among_keeps_clear_of_fixed_grains():
    rng = np.random.default_rng(0)
    rc = np.full(6, 2e-3)
    xc = place(rc, 5e-3, 10e-3, rng)
    rf = np.full(40, 0.4e-3)
    xf = place_among(rf, xc, rc, 5e-3, 10e-3, rng)
    d = np.linalg.norm(xf[:, None, :] - xc[None, :, :], axis=2)
    assert np.all(d >= rf[:, None] + rc[None, :])
    assert np.all(np.hypot(xf[:, 0], xf[:, 1]) + rf <= 5e-3)


def _pressed_engine():
    """A few grains pressed together under gravity in a small box, sheared a little."""
    rng = np.random.default_rng(1)
    r = np.full(12, 1e-3)
    x = place(r, 3e-3, 8e-3, rng)
    s = ParticleState.from_arrays(x, r, 2650.0, friction=0.5)
    e = DEMEngine(s, WallSet.container(6e-3, 8e-3), LinearContactModel(effective_modulus=1e8),
                  dt=1e-6, local_damping=0.7)
    e.run(40000)  # 0.04 s: the grains fall ~8 mm and come to rest on each other
    return e


def test_contact_history_transfers_to_a_new_engine():
    e = _pressed_engine()
    assert np.any(e.neighbors.shear != 0.0)
    h = ContactHistory.capture(e)
    s = e.state.copy()
    fresh = DEMEngine(s, WallSet.container(6e-3, 8e-3), LinearContactModel(effective_modulus=1e8),
                      dt=2e-7)
    h.apply(fresh)
    # same grains, same order: the rebuilt list holds every saved pair with its force
    got = {(int(a), int(b)): fresh.neighbors.shear[k]
           for k, (a, b) in enumerate(zip(fresh.neighbors.first, fresh.neighbors.col))}
    for a, b, f in zip(h.pair_first, h.pair_second, h.pair_shear):
        np.testing.assert_array_equal(got[(int(a), int(b))], f)
    np.testing.assert_array_equal(fresh.cyl_shear[0], e.cyl_shear[0])
    # a pair saved the other way round gets the opposite force
    flipped = ContactHistory(h.pair_second, h.pair_first, -h.pair_shear, h.wall_shear)
    again = DEMEngine(e.state.copy(), WallSet.container(6e-3, 8e-3),
                      LinearContactModel(effective_modulus=1e8), dt=2e-7)
    flipped.apply(again)
    np.testing.assert_array_equal(again.neighbors.shear, fresh.neighbors.shear)
