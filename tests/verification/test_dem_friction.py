"""Tangential response: shear spring loading, Coulomb saturation, rolling vs sliding."""

import math

import numpy as np
import pytest

from erodem.contact.linear import LinearContactModel, linear_contact_force
from erodem.domain.walls import Plane, WallSet
from erodem.engine import DEMEngine
from erodem.state import ParticleState

G = 9.81


def test_pressed_contact_shear_spring_then_coulomb():
    """F_s = k_s delta_s until |F_s| = mu F_n, then constant (pointwise law)."""
    kn, ks, mu, overlap = 1e6, 8e5, 0.5, 1e-6
    dt, vt = 1e-6, 1e-3  # imposed sliding velocity of i relative to j along +x
    fn = kn * overlap
    s = np.zeros(3)
    for k in range(1, 2001):
        fx, fy, fz, tx, ty, tz, fn_out, *s_new = linear_contact_force(
            0.0, 0.0, 1.0, overlap, vt, 0.0, 0.0, kn, ks, mu, 0.0, 0.0, dt, *s
        )
        s = np.array(s_new)
        delta_s = vt * dt * k
        expected = min(ks * delta_s, mu * fn)
        assert fn_out == pytest.approx(fn, rel=1e-12)
        assert -fx == pytest.approx(expected, rel=1e-9)  # opposes the sliding of i
        assert fz == pytest.approx(-fn, rel=1e-12)  # repulsive: pushes i away from j (-n)
    assert -fx == pytest.approx(mu * fn, rel=1e-12)  # saturated by the end


def test_shear_history_rotates_with_the_normal():
    """The stored shear force is turned into the new tangent plane, keeping its size."""
    n_new = np.array([math.sin(0.1), 0.0, math.cos(0.1)])
    fx, fy, fz, *_rest, sx, sy, sz = linear_contact_force(
        *n_new, 1e-6, 0.0, 0.0, 0.0, 1e6, 8e5, 0.5, 0.0, 0.0, 1e-6, 0.3, 0.0, 0.0
    )
    s = np.array([sx, sy, sz])
    assert abs(s @ n_new) < 1e-15
    assert np.linalg.norm(s) == pytest.approx(0.3, rel=1e-12)


def _sphere_on_plane(push, mu=0.5, r=1e-3):
    model = LinearContactModel(effective_modulus=1e9)
    kn, _ = model.wall_stiffness(r)
    weight = 2650.0 * 4.0 / 3.0 * math.pi * r**3 * G
    # start at the static overlap m g / k_n so that nothing bounces
    state = ParticleState.from_arrays([[0, 0, r - weight / kn]], r, 2650.0, friction=mu)
    walls = WallSet([Plane((0, 0, 0), (0, 0, 1), friction=mu, name="bottom")])
    engine = DEMEngine(state, walls, model, dt=1e-7, local_damping=0.0)
    m = state.mass[0]
    # settle vertically first with damping, then push horizontally
    engine.local_damping = 0.7
    engine.run(20000)
    engine.local_damping = 0.0
    state.v[:] = 0.0
    state.omega[:] = 0.0
    engine.f_ext[0] = (push * mu * m * G, 0.0, 0.0)
    t0 = engine.time
    engine.run(20000)
    return engine, m, engine.time - t0


def test_rolling_below_the_slip_threshold():
    """A horizontal force F < 3.5 mu m g at the centre rolls the sphere without slip:
    a = F / (1.4 m), friction = 2F/7 (solid sphere, I = 0.4 m r^2)."""
    engine, m, t = _sphere_on_plane(push=2.0)
    F = 2.0 * 0.5 * m * G
    v = engine.state.v[0, 0] + 0.5 * engine.dt * engine.state.force[0, 0] / m
    assert v / t == pytest.approx(F / (1.4 * m), rel=0.02)
    r = engine.state.radius[0]
    # no slip: omega_y r = v
    assert engine.state.omega[0, 1] * r == pytest.approx(engine.state.v[0, 0], rel=0.02)


def test_sliding_above_the_slip_threshold():
    """Above 3.5 mu m g the contact slides: friction = mu N, a = (F - mu m g) / m."""
    mu = 0.5
    engine, m, t = _sphere_on_plane(push=6.0, mu=mu)
    F = 6.0 * mu * m * G
    shear = engine.plane_shear[0, 0]
    assert np.linalg.norm(shear) == pytest.approx(mu * engine.plane_fn[0, 0], rel=1e-9)
    v = engine.state.v[0, 0]
    assert v / t == pytest.approx((F - mu * m * G) / m, rel=0.02)


def test_sphere_in_a_groove_rolls_about_the_axis_through_its_two_contacts():
    """A sphere held by two surfaces is not in equilibrium when gravity has a
    component along the groove: without rolling resistance it rolls about the chord
    through its two contact points (distance d = r cos(alpha) from the centre, 2 alpha
    the angle between the contact normals), v = omega d, so that
    a = g sin(theta) / (1 + I / (m d^2)) = g sin(theta) / (1 + 0.4 / cos^2 alpha).
    This is how the last fines in a packed specimen move (docs/specimen.md)."""
    r, mu, theta, alpha = 1e-3, 0.5, math.radians(10.0), math.radians(45.0)
    model = LinearContactModel(effective_modulus=1e9)
    normals = [(0.0, math.sin(alpha), math.cos(alpha)), (0.0, -math.sin(alpha), math.cos(alpha))]
    walls = WallSet([Plane((0, 0, 0), n, friction=mu, name=f"side{k}") for k, n in enumerate(normals)])
    state = ParticleState.from_arrays([[0.0, 0.0, r / math.cos(alpha)]], r, 2650.0, friction=mu)
    engine = DEMEngine(state, walls, model, dt=1e-7, local_damping=0.7)
    engine.gravity[:] = (0.0, 0.0, -G)  # seat it in the groove first, then tilt gravity
    engine.run(20000)
    state.v[:] = 0.0
    state.omega[:] = 0.0
    engine.local_damping = 0.0
    engine.gravity[:] = (G * math.sin(theta), 0.0, -G * math.cos(theta))
    x0, t0 = state.x[0, 0], engine.time
    engine.run(20000)
    t = engine.time - t0
    a = G * math.sin(theta) / (1.0 + 0.4 / math.cos(alpha) ** 2)
    assert state.x[0, 0] - x0 == pytest.approx(0.5 * a * t * t, rel=0.02)
    # no slip at either contact: the spin is about the chord (the y axis), omega d = v;
    # (sliding would give g sin(theta), rolling on one contact g sin(theta) / 1.4)
    d = r * math.cos(alpha)
    assert np.linalg.norm(state.omega[0]) * d == pytest.approx(state.v[0, 0], rel=0.02)
    assert abs(state.omega[0, 0]) < 1e-9 * np.linalg.norm(state.omega[0]) + 1e-12
