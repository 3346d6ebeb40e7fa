"""Binary collisions against the analytic linear spring(-dashpot) solution.

For the linear model the contact lasts t_c = pi / (omega_n sqrt(1 - beta^2)) with
omega_n = sqrt(k_n / m*), and the coefficient of restitution is
e = exp(-pi beta / sqrt(1 - beta^2)) (e = 1 without a dashpot).
"""

import math

import numpy as np
import pytest

from erodem.contact.linear import LinearContactModel
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.state import ParticleState

E_STAR = 1.0e9  # Pa
DENSITY = 2650.0  # kg m-3
#: time steps per contact duration; the leapfrog error in t_c is O((dt/t_c)^2)
STEPS_PER_CONTACT = 400
DURATION_TOL = 0.01  # issue 2: within 1 %
RESTITUTION_TOL = 0.01


def _collide(state, walls, model, t_contact, normal_of_approach, floor_contact=False):
    """Run until the grains separate; return (contact duration, rebound speed ratio).

    Contact is judged by overlap, grain-grain or (``floor_contact``) with the plane z = 0.
    """
    dt = t_contact / STEPS_PER_CONTACT
    engine = DEMEngine(state, walls, model, dt=dt, gravity=(0, 0, 0))
    v0 = state.v.copy()
    in_contact = 0
    started = False
    for _ in range(4 * STEPS_PER_CONTACT):
        x_before = state.x.copy()
        engine.run(1)
        # overlap (not force: a dashpot can make the force tensile before the end)
        touching = bool(np.any(engine.neighbors.half_overlap > 0)) or (
            floor_contact and bool(np.any(x_before[:, 2] < state.radius))
        )
        if touching:
            started = True
            in_contact += 1
        elif started:
            break
    rel0 = (v0[0] - (v0[1] if len(v0) > 1 else 0)) @ normal_of_approach
    rel1 = (state.v[0] - (state.v[1] if len(state.v) > 1 else 0)) @ normal_of_approach
    return in_contact * dt, -rel1 / rel0


@pytest.mark.parametrize("r2", [1.0e-3, 0.5e-3, 0.1e-3])
@pytest.mark.parametrize("beta", [0.0, 0.3])
def test_two_sphere_head_on(r2, beta):
    r1 = 1.0e-3
    gap = 1e-7
    state = ParticleState.from_arrays(
        [[0, 0, 0], [r1 + r2 + gap, 0, 0]], [r1, r2], DENSITY,
        v=[[0.05, 0, 0], [-0.05, 0, 0]], friction=0.5,
    )
    v_scale = 0.05
    p0 = state.mass @ state.v
    model = LinearContactModel(effective_modulus=E_STAR, normal_damping=beta)
    kn, _ = model.pair_stiffness(r1, r2)
    m1, m2 = state.mass
    meff = m1 * m2 / (m1 + m2)
    t_c = math.pi / (math.sqrt(kn / meff) * math.sqrt(1 - beta**2))
    duration, e = _collide(state, WallSet(), model, t_c, np.array([1.0, 0, 0]))
    assert duration == pytest.approx(t_c, rel=DURATION_TOL)
    e_exact = math.exp(-math.pi * beta / math.sqrt(1 - beta**2))
    assert e == pytest.approx(e_exact, rel=RESTITUTION_TOL)
    # momentum is conserved exactly (action = reaction)
    p = state.mass @ state.v
    scale = np.abs(state.mass[:, None] * v_scale).sum()
    assert np.allclose(p, p0, rtol=0.0, atol=1e-12 * scale)


@pytest.mark.parametrize("beta", [0.0, 0.5])
def test_sphere_wall_impact(beta):
    r = 0.75e-3
    state = ParticleState.from_arrays([[0, 0, r + 1e-7]], r, DENSITY, v=[[0, 0, -0.1]])
    walls = WallSet.container(diameter=0.01)
    model = LinearContactModel(effective_modulus=E_STAR, normal_damping=beta)
    kn, _ = model.wall_stiffness(r)
    assert kn == pytest.approx(E_STAR * math.pi * r)  # deformability, r_bar = L = r
    m = state.mass[0]
    t_c = math.pi / (math.sqrt(kn / m) * math.sqrt(1 - beta**2))
    duration, e = _collide(state, walls, model, t_c, np.array([0, 0, 1.0]), floor_contact=True)
    assert duration == pytest.approx(t_c, rel=DURATION_TOL)
    assert e == pytest.approx(math.exp(-math.pi * beta / math.sqrt(1 - beta**2)), rel=RESTITUTION_TOL)


def test_series_springs_stiffness():
    model = LinearContactModel(
        stiffness_method="series", grain_normal_stiffness=2e6, grain_shear_stiffness=1e6,
        wall_normal_stiffness=6e6, wall_shear_stiffness=3e6,
    )
    assert model.pair_stiffness(1e-3, 2e-3) == pytest.approx((1e6, 0.5e6))
    assert model.wall_stiffness(1e-3) == pytest.approx((1.5e6, 0.75e6))


def test_deformability_stiffness_formula():
    """k_n = E* pi min(r)^2 / (r1 + r2), k_s = k_n / kappa* (SPEC section 1)."""
    model = LinearContactModel(effective_modulus=1e8, stiffness_ratio=1.25)
    kn, ks = model.pair_stiffness(3.75e-3, 0.375e-3)
    assert kn == pytest.approx(1e8 * math.pi * 0.375e-3**2 / 4.125e-3, rel=1e-12)
    assert ks == pytest.approx(kn / 1.25, rel=1e-12)


@pytest.mark.parametrize("method", ["deformability", "series"])
def test_contact_model_change_reaches_pairs_at_once(method):
    """``set_contact_model``: one step after a stiffness change the pair force is the new
    k_n x overlap, without waiting for a Verlet rebuild (issue 13 item 4)."""
    r = 1e-3
    overlap = 1e-6
    state = ParticleState.from_arrays(np.array([[0.0, 0.0, 0.0], [2 * r - overlap, 0.0, 0.0]]), r, DENSITY)
    k = 1e5  # N/m, the series method's grain springs
    if method == "series":
        soft = LinearContactModel(stiffness_method="series", grain_normal_stiffness=k, grain_shear_stiffness=k,
                                  wall_normal_stiffness=k, wall_shear_stiffness=k)
        stiff = LinearContactModel(stiffness_method="series", grain_normal_stiffness=10 * k,
                                   grain_shear_stiffness=10 * k, wall_normal_stiffness=k, wall_shear_stiffness=k)
    else:
        soft = LinearContactModel(effective_modulus=E_STAR)
        stiff = LinearContactModel(effective_modulus=10 * E_STAR)
    engine = DEMEngine(state, WallSet(), soft, dt=1e-9, gravity=(0, 0, 0))
    engine.run(1)
    kn_soft = soft.pair_stiffness(r, r)[0]
    f0 = engine.neighbors.normal_force[0]
    engine.set_contact_model(stiff)
    engine.run(1)
    ov = 2 * engine.neighbors.half_overlap[0]
    assert f0 == pytest.approx(kn_soft * overlap, rel=1e-3)
    assert engine.neighbors.normal_force[0] == pytest.approx(stiff.pair_stiffness(r, r)[0] * ov, rel=1e-9)
