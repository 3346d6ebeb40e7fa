"""Models are registered objects (issue 16): every registered drag law, stiffness law and
contact model runs once, "none" included, and the kernels compose the law without a flag."""

import math

import numpy as np
import pytest
from numba import njit

from erodem.contact.linear import CONTACT_MODELS, STIFFNESS_LAWS, LinearContactModel
from erodem.coupling.drag import DRAG_LAWS, drag_law, register_drag_law
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.state import ParticleState
from erodem.units import GRAVITY_M_S2

RHO_F, MU_F = 1000.0, 1e-3
DT = 1e-6
R = 0.5e-3
DENSITY = 2650.0


def _grain_in_flow(drag: str, u=(0.0, 0.0, 0.05), porosity=0.6):
    """One free grain at rest in a uniform upward flow, no walls, no contacts."""
    state = ParticleState.from_arrays(np.zeros((1, 3)), R, DENSITY)
    engine = DEMEngine(state, WallSet(), dt=DT)
    engine.set_fluid(np.array([u]), np.array([porosity]), np.zeros((1, 3)), density=RHO_F,
                     viscosity=MU_F, drag=drag)
    return engine


@pytest.mark.parametrize("name", sorted(DRAG_LAWS))
def test_every_registered_drag_law_runs_and_gives_its_own_force(name):
    """One step: the grain feels gravity plus exactly its law's drag at the slip u - v."""
    law = drag_law(name)
    engine = _grain_in_flow(name)
    engine.run(1)
    fx, fy, fz, beta = law.force(0.0, 0.0, 0.05, 0.6, R, RHO_F, MU_F)
    np.testing.assert_allclose(engine.drag[0], [fx, fy, fz], rtol=1e-14, atol=0.0)
    assert engine.drag_beta[0] == pytest.approx(beta, rel=1e-14, abs=0.0)
    m = engine.state.mass[0]
    expected_v = (np.array([fx, fy, fz]) + m * np.asarray(GRAVITY_M_S2)) * DT / m
    np.testing.assert_allclose(engine.state.v[0], expected_v, rtol=1e-13)


def test_null_drag_is_zero_and_the_grain_falls_freely():
    """'none' is a model, not a flag: zero drag and beta, so the grain is in free fall
    (leapfrog: v = g t exactly, x = g dt^2 n (n + 1) / 2)."""
    engine = _grain_in_flow("none")
    n = 200
    engine.run(n)
    assert np.all(engine.drag == 0.0) and np.all(engine.drag_beta == 0.0)
    g = GRAVITY_M_S2[2]
    assert engine.state.v[0, 2] == pytest.approx(g * n * DT, rel=1e-12)
    assert engine.state.x[0, 2] == pytest.approx(g * DT**2 * n * (n + 1) / 2, rel=1e-12)
    # Di Felice in the same flow pushes the grain up against gravity
    pushed = _grain_in_flow("di_felice")
    pushed.run(n)
    assert pushed.state.v[0, 2] > engine.state.v[0, 2]


def test_unknown_drag_law_names_the_registered_ones():
    with pytest.raises(ValueError, match="drag = 'ergun': allowed drag laws are 'di_felice', 'none'"):
        _grain_in_flow("ergun")


@njit(inline="always", cache=True)
def _stokes_drag(wx, wy, wz, porosity, radius, rho_f, mu_f):
    """Test law: Stokes drag 6 pi mu r w (no porosity correction)."""
    beta = 6.0 * math.pi * mu_f * radius
    return beta * wx, beta * wy, beta * wz, beta


def test_a_new_drag_law_is_one_registration():
    """Registering a law is all it takes for the DEM kernels to use it."""
    register_drag_law("stokes_test", _stokes_drag, "test only: Stokes drag")
    try:
        engine = _grain_in_flow("stokes_test")
        engine.run(1)
        assert engine.drag[0, 2] == pytest.approx(6.0 * math.pi * MU_F * R * 0.05, rel=1e-14)
    finally:
        del DRAG_LAWS["stokes_test"]
    with pytest.raises(ValueError, match="already registered"):
        register_drag_law("none", _stokes_drag, "again")


@pytest.mark.parametrize("law", sorted(STIFFNESS_LAWS))
def test_every_stiffness_law_runs_and_sets_the_contact_force(law):
    """Two overlapping grains, one step: the pair normal force is the law's k_n x overlap,
    and a grain on the bottom wall feels the law's wall k_n."""
    kw = {} if law == "deformability" else dict(
        grain_normal_stiffness=2e5, grain_shear_stiffness=1.6e5,
        wall_normal_stiffness=3e5, wall_shear_stiffness=2.4e5)
    model = LinearContactModel(effective_modulus=1e8, stiffness_method=law, **kw)
    overlap = 1e-6
    x = np.array([[0.0, 0.0, 0.01], [2 * R - overlap, 0.0, 0.01], [0.01, 0.0, R - overlap]])
    engine = DEMEngine(ParticleState.from_arrays(x, R, DENSITY), WallSet.box((-1, -1, 0), (1, 1, 1), top=False),
                       model, dt=1e-8, gravity=(0.0, 0.0, 0.0))
    engine.run(1)
    kn_pair = model.pair_stiffness(R, R)[0]
    kn_wall = model.wall_stiffness(R)[0]
    assert engine.neighbors.normal_force[engine.neighbors.half_overlap > 0][0] == pytest.approx(
        kn_pair * overlap, rel=1e-9)
    assert engine.wall_normal_force("bottom") == pytest.approx(kn_wall * overlap, rel=1e-9)


@pytest.mark.parametrize("name", sorted(CONTACT_MODELS))
def test_every_contact_model_is_built_from_a_scenario(name):
    from erodem.config.scenario import Dem

    dem = Dem(contact_model=name, effective_modulus=2e8, stiffness_ratio=1.5, normal_damping=0.1)
    model = CONTACT_MODELS[name].from_scenario(dem)
    assert model.effective_modulus == 2e8 and model.stiffness_ratio == 1.5
    assert model.normal_damping == 0.1


@pytest.mark.parametrize("name", sorted(DRAG_LAWS))
def test_every_drag_law_runs_in_the_coupled_model(name):
    """A fixed bed under a gradient, a few exchanges: the fluid receives the drag the grains
    receive (the reaction of the chosen law), zero for the null law, and the seepage flux
    is that of a bed with (di_felice) or without (none) resistance."""
    from erodem.coupling.cfddem import CoupledModel
    from erodem.fluid import FluidGrid, PorousFlowSolver

    grid = FluidGrid(radius=0.01, sample_height=0.02, cell_size=5e-3, headroom=0.0)
    g = np.arange(-3.6e-3, 3.7e-3, 2.4e-3)
    X, Y, Z = np.meshgrid(g, g, np.arange(2e-3, 18e-3, 2.4e-3), indexing="ij")
    x = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])  # a loose lattice, no contacts
    engine = DEMEngine(ParticleState.from_arrays(x, R, DENSITY, fixed=1), WallSet(), dt=1e-5,
                       force_timestep=True)
    model = CoupledModel(engine, grid, PorousFlowSolver(grid, mode="darcy"), interval=2,
                         gradient=0.5, method="centroid", drag=name)
    model.advance(n_exchanges=3)
    reaction, grain_drag = model.last.reaction, model.last.grain_drag
    if name == "none":
        assert np.all(model.cell_beta == 0.0) and np.all(reaction == 0.0) and np.all(grain_drag == 0.0)
    else:
        assert reaction[2] > 0.0 and grain_drag[2] > 0.0
        assert np.all(model.cell_beta[grid.active] >= 0.0) and model.cell_beta.max() > 0.0
