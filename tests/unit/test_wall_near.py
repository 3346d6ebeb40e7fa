"""The step evaluates the walls only for grains that can touch one before the next list
build (``erodem.domain.walls.grains_near_walls``, ``DEMEngine._walls_near``): within the skin
of an active wall. That must change no bit: a bed of mixed sizes (radius ratio 5, the seed's
regime of fines among coarse grains) settling in a tube while the lid is set down into it
between calls, the first time by ~11 skins, a screen opens under the fines and the lid comes off, run once
with the flags and once with every grain evaluated against every wall (the step before the
flags)."""

import numpy as np
import pytest

from erodem.contact.linear import LinearContactModel
from erodem.domain.walls import WallSet, grains_near_walls
from erodem.engine import DEMEngine
from erodem.state import ParticleState

TUBE_D = 8e-3  # m
LID_Z = 12e-3  # m
R_FINE, R_COARSE = 0.14e-3, 0.7e-3  # m: ratio 5
#: a packing's settling, quickened: 10 g and Cundall's local damping 0.7 (PFC's default), so
#: the bed comes to rest on the plate within the test's steps
G_SETTLE, LOCAL_DAMPING = 98.1, 0.7  # m s-2, -
#: gravity tilted 20 % towards +x, so the bed leans on the tube (contacts held there)
G_TILT = 0.2
LID_GAP, LID_INTO = 0.3e-3, 0.02e-3  # m: the lid's start above the bed; how far it is set into it


def _bed(seed: int):
    """Grains of radius 0.14 mm and 0.4-0.7 mm on a loose lattice in a Ø 8 x 12 mm tube, lid
    on, falling."""
    rng = np.random.default_rng(seed)
    pts = [(x, y, z) for z in np.arange(0.8e-3, 8.0e-3, 1.5e-3)
           for x in np.arange(-2.8e-3, 2.9e-3, 1.5e-3) for y in np.arange(-2.8e-3, 2.9e-3, 1.5e-3)
           if np.hypot(x, y) < 3.2e-3]
    x = np.array(pts) + rng.uniform(-5e-5, 5e-5, (len(pts), 3))
    r = np.where(rng.random(len(pts)) < 0.5, R_FINE, rng.uniform(0.4e-3, R_COARSE, len(pts)))
    v = rng.normal(0.0, 0.05, (len(pts), 3))
    state = ParticleState.from_arrays(x, r, 2650.0, v=v, friction=0.5)
    eng = DEMEngine(state, WallSet.container(TUBE_D, LID_Z), LinearContactModel(effective_modulus=5e6),
                    dt=1e-6, gravity=(G_TILT * G_SETTLE, 0.0, -G_SETTLE), local_damping=LOCAL_DAMPING)
    eng.dt = 0.2 * eng.critical_timestep(possible=True).critical
    return eng


def _protocol(eng, record):
    """Settle; set the lid 0.3 mm above the bed, then every sixth call of 500 steps 0.02 mm
    into its highest grain (the first move ~11 skins of the fines); screen the bottom for the
    fines; take the lid off. ``record`` after every call. Returns how many of the lid's moves set it into a grain
    (a contact the next step must find)."""
    lid = eng.walls["lid"]
    into = 0
    for _ in range(12):
        eng.run(3000)
        record(eng)
    s = eng.state
    lid.point = (0.0, 0.0, float((s.x[:, 2] + s.radius).max()) + LID_GAP)
    for call in range(48):
        if call % 6 == 0:  # into the highest grain's top: the first move jumps ~11 skins
            top = float((s.x[:, 2] + s.radius).max())
            lid.point = (0.0, 0.0, min(lid.point[2], top - LID_INTO))
            into += int(top > lid.point[2])
        eng.run(500)
        record(eng)
    eng.screen_wall("bottom", 1.5 * R_FINE)
    for call in range(6):
        if call == 3:
            eng.remove_wall("lid")
        eng.run(3000)
        record(eng)
    return into


def _snapshot(eng):
    g = eng.grains
    return [eng.state.x.copy(), eng.state.v.copy(), eng.state.omega.copy(), g.plane_fn.copy(),
            g.cyl_fn.copy(), g.plane_shear.copy(), g.cyl_shear.copy()]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_wall_flags_change_no_bit(seed, monkeypatch):
    flagged, touching, with_flags = [], [], []

    def record(eng):
        with_flags.append(_snapshot(eng))
        flagged.append(int(eng._near.sum()))
        touching.append(((eng.grains.plane_fn > 0).sum(axis=1).tolist(), int((eng.grains.cyl_fn > 0).sum())))

    into = _protocol(_bed(seed), record)

    every = []
    eng = _bed(seed)
    monkeypatch.setattr(eng, "_walls_near", lambda packed: np.ones(eng.state.n, dtype=np.uint8))
    _protocol(eng, lambda e: every.append(_snapshot(e)))

    n = eng.state.n
    assert n > 40
    for call, (a, b) in enumerate(zip(with_flags, every)):
        for k, (u, w) in enumerate(zip(a, b)):
            assert np.array_equal(u, w), f"call {call}, field {k}: the flags changed the step"
    # the check is not empty: walls carried load, and the flags left grains out
    assert max(p[0] for p, _ in touching) > 10 and max(c for _, c in touching) > 0  # bottom, tube
    assert into > 0  # the lid was set into the bed
    assert max(flagged) < n


def test_flags_a_grain_within_reach_and_clears_one_beyond():
    """Two grains by a plate, one 0.9 reach above touching it, one 1.1 reach: only the first
    is flagged, and the second's stale wall state (a contact it no longer has) is cleared."""
    walls = WallSet.container(0.01)
    pp, pn, _, pa, cc, cr, _, ca, pass_radius = walls.kernel_arrays()
    r, reach = 1e-3, 1e-4
    x = np.array([[0.0, 0.0, r + 0.9 * reach], [0.0, 0.0, r + 1.1 * reach]])
    plane_shear, plane_fn = np.ones((1, 2, 3)), np.ones((1, 2))
    cyl_shear, cyl_fn = np.ones((1, 2, 3)), np.ones((1, 2))
    near = np.full(2, 7, dtype=np.uint8)
    count = grains_near_walls(x, np.full(2, r), reach, pp, pn, pa, pass_radius, plane_shear, plane_fn,
                              cc, cr, ca, cyl_shear, cyl_fn, near)
    assert count == 1 and near.tolist() == [1, 0]
    assert plane_fn.tolist() == [[1.0, 0.0]] and cyl_fn.tolist() == [[1.0, 0.0]]
    assert plane_shear[0, 1].tolist() == [0.0, 0.0, 0.0] and plane_shear[0, 0].tolist() == [1.0, 1.0, 1.0]
    # a grain by the tube's wall, and one the plate's screen lets through (not flagged for it)
    x2 = np.array([[0.005 - r - 0.5 * reach, 0.0, 0.003], [0.0, 0.0, r]])
    pass_radius = np.array([2.0 * r])
    count = grains_near_walls(x2, np.full(2, r), reach, pp, pn, pa, pass_radius, plane_shear, plane_fn,
                              cc, cr, ca, cyl_shear, cyl_fn, near)
    assert near.tolist() == [1, 0] and count == 1
