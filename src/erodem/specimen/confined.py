r"""The confined preparation (``sample.preparation = "confined"``, the seed's; docs/specimen.md,
"Confined preparation"): the skeleton placed through the whole closed container and grown
by radius expansion, the fines placed in the space it leaves and grown there (gravity off,
frictionless), relaxed, then cycled under g at the run's friction with the lid fixed until
the equilibrium criterion holds; the target porosity is met by construction and the
locked-in stress reported.
"""

from __future__ import annotations

import time
from dataclasses import asdict

import numpy as np

from erodem.contact.linear import LinearContactModel
from erodem.engine import DEMEngine
from erodem.specimen.common import (
    ContactHistory,
    Specimen,
    _grow,
    _into_cell,
    _max_speed,
    _place_scaled,
    _report,
    _set_friction,
    _set_gravity,
    growth_phases,
)
from erodem.specimen.resume import request_fingerprint
from erodem.specimen.settling import StageRunner
from erodem.specimen.spec import DemSettings, SampleSpec
from erodem.state import ParticleState


def generate_confined(spec: SampleSpec, dem: DemSettings, progress, checkpoint=None) -> Specimen:
    """The seed's preparation (SPEC section 2; the seed's section 3.2): the grains
    placed homogeneously through the whole closed container at ``initial_radius_scale``
    (lower while they do not fit) and grown to their final radii by radius expansion
    (:func:`_grow`, each stage's overlap bounded by ``growth_overlap_ratio``, gravity
    off, at ``expansion_friction``) - the skeleton first, then the fines in the space
    it leaves - relaxed, then cycled under g at the run's friction and stiffness with
    the lid fixed at the container height until the equilibrium criterion holds. The solid volume fills the closed container at the target
    porosity, whatever stress that locks in (reported: mean stress, wall forces)."""
    pk = spec.packing
    t0 = time.perf_counter()
    rng = np.random.default_rng(spec.seed)
    R, H = spec.container_radius, spec.container_height
    d, frac = spec.grading.draw(spec.solid_volume, rng)
    phases = growth_phases(0.5 * d)
    order = np.concatenate([np.nonzero(p)[0] for p in phases])  # skeleton first
    d, frac = d[order], frac[order]
    n_skeleton = int(phases[0].sum())
    r_final = 0.5 * d
    # 1. the skeleton (all but the finest size group) placed through the closed container
    #    and grown to its final size, gravity off, frictionless; 2. the fines placed in
    #    the space it leaves, spread through all of it, and grown there. Grown together,
    #    a fine caught between two coarse grains that close in on each other is crushed
    #    (the prototype at n0 = 0.30: a runaway overlap of 0.5 x the fine's radius at the
    #    end of the growth)
    x, scale = _place_scaled(r_final[:n_skeleton], R, H, pk.initial_radius_scale,
                             pk.placement_retry_factor, rng, cell=spec.cell)
    state = ParticleState.from_arrays(x, r_final[:n_skeleton] * scale, spec.density,
                                      friction=pk.expansion_friction, fraction=frac[:n_skeleton])
    walls = spec.walls(H, friction=pk.expansion_friction)
    model = LinearContactModel(effective_modulus=dem.effective_modulus,
                               stiffness_ratio=dem.stiffness_ratio)
    engine = DEMEngine(state, walls, model, dt=dem.timestep, local_damping=pk.local_damping)
    runner = StageRunner(engine, dem.timestep, pk, progress, checkpoint=checkpoint,
                         fingerprint=request_fingerprint(spec, dem))
    _set_gravity(engine, 0.0)
    runner.gravity_factor = 0.0
    runner.choose_timestep()
    _grow(runner, r_final[:n_skeleton], np.ones(state.n, dtype=bool), pk, servo=False)
    if n_skeleton < r_final.size:
        state.v[:] = 0.0
        state.omega[:] = 0.0
        xf, scale_f = runner.record("fines placement", lambda: _place_scaled(
            r_final[n_skeleton:], R, H, pk.initial_radius_scale, pk.placement_retry_factor, rng,
            fixed=(state.x, state.radius), cell=spec.cell), rng)
        scale = min(scale, scale_f)
        engine.add_grains(ParticleState.from_arrays(xf, r_final[n_skeleton:] * scale_f, spec.density,
                                                    friction=pk.expansion_friction,
                                                    fraction=frac[n_skeleton:]))
        growing = np.zeros(state.n, dtype=bool)
        growing[n_skeleton:] = True
        runner.choose_timestep()
        _grow(runner, r_final, growing, pk, servo=False)
    # the grown grains relax frictionless at their final size, gravity still off, to a
    # rough rest (deposition_unbalanced_force_tol) before friction and gravity come on:
    # the growth stages end at their overlap bound, not at rest (the prototype's relax
    # to 1e-4 stalled at 4e-4 after 56k steps, 71 % of its packing time, and the
    # confined stage after it met the criterion within 1,000 steps)
    runner.settle("relax", limit=pk.max_steps, gravity_factor=0.0, check_overlap=False, plateau=True,
                  tol=pk.deposition_unbalanced_force_tol)
    growth_steps = engine.steps
    # 2. cycled under g at the run's friction, the lid fixed, to the criterion
    _set_friction(engine, dem.friction, dem.wall_friction)
    _set_gravity(engine, 1.0)
    runner.choose_timestep()
    bound = pk.confined_max_overlap_ratio
    runner.settle("confined", limit=pk.max_steps, plateau=True, overlap_bound=bound)
    packing_dt = engine.dt
    # 3. at rest at the run's step (velocities zeroed: a freely rolling grain has no
    #    unbalanced force), final_steps cycled and the criterion checked again
    runner.use_run_timestep()
    state.v[:] = 0.0
    state.omega[:] = 0.0
    converged = runner.settle("final", limit=pk.max_steps, minimum=pk.final_steps, plateau=True,
                              overlap_bound=bound)
    max_speed = _max_speed(state)
    state.v[:] = 0.0
    state.omega[:] = 0.0
    _into_cell(state, walls)
    state.x_ref[:] = state.x
    report = _report(engine, spec, growth_steps, runner.journal.wall_before + time.perf_counter() - t0, scale, packing_dt,
                     False, converged, max_speed, overlap_bound=bound, ended=runner.stages[-1].ended)
    report.stages = [asdict(r) for r in runner.stages]
    return Specimen(state=state, walls=walls, spec=spec, report=report, dem=dem,
                    contacts=ContactHistory.capture(engine))
