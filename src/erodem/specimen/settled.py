r"""The settled preparation (``sample.preparation = "settled"``, the default; docs/specimen.md,
"Settled preparation"): stress-free gravity deposition.

1. **Grains.** The grain count is set by the target porosity n0,
   V_solid = (1 - n0) A H (A = pi R^2, or W D in the periodic cell); each fraction gets the grains whose volume is
   closest to its mass share (:meth:`Grading.draw`).
2. **Skeleton.** All but the finest size group, placed loose at full size in a tall
   container and deposited under ``settling_gravity_factor`` x g at
   ``deposition_friction``, then unloaded to g; the lid is set on its top.
3. **Fines.** Placed at reduced radii in the skeleton's voids - *sifted* (the lowest
   voids first) when they pass its pore throats, else *uniform* - and grown by radius
   expansion (:func:`~erodem.specimen.common.growth_step` bounds the overlap one stage creates). Sifted fines
   grow and compact frictionless at ``packing_stiffness_factor`` x E* under the raised
   gravity, the skeleton held still, then unload to g and take the run's stiffness
   back in stages; the skeleton is then released onto the still frictionless bed.
   Uniform fines grow with gravity off.
4. **Settling.** The run's friction and stiffness, the lid lifted clear
   (``lid_servo``), under gravity stepped down from ``settling_gravity_factor`` x g to
   g, each stage to the equilibrium criterion (the unbalanced-force ratio of
   ``unbalanced_force_measure``, the largest overlap) or its budget.
5. **At rest.** The lid set on the surface, velocities zeroed, ``final_steps`` at the
   run's own step and the criterion checked again; optionally the lid removed, or
   (``submerged_final``) removed and the sample settled under its submerged weight.

Every stage is logged (:class:`~erodem.specimen.settling.StageRecord`) and ends at its criterion, when its ratio
stalls (:func:`~erodem.specimen.settling.ratio_plateaued`) or at its budget.
"""

from __future__ import annotations

import time
from dataclasses import asdict

import numpy as np

from erodem.contact.linear import LinearContactModel
from erodem.engine import DEMEngine
from erodem.specimen import measure
from erodem.specimen.common import (
    LID_CLEARANCE_DIAMETERS,
    UNLOADING_STEPS_SHARE,
    ContactHistory,
    Specimen,
    _check_grains_inside,
    _grow,
    _into_cell,
    _max_speed,
    _place_for_deposition,
    _place_scaled,
    _report,
    _set_friction,
    _set_gravity,
    _set_lid,
    _set_modulus,
    deposition_budget,
    fines_sifted,
    growth_phases,
    settling_gravity_factors,
    stiffening_factors,
    submerged_gravity_factor,
)
from erodem.specimen.grading import SpecimenError
from erodem.specimen.resume import request_fingerprint
from erodem.specimen.settling import StageRunner
from erodem.specimen.spec import DemSettings, SampleSpec
from erodem.state import ParticleState


def generate_settled(spec: SampleSpec, dem: DemSettings, progress, grains=None, checkpoint=None) -> Specimen:
    """The settled preparation of ``spec`` (validated) for the run of ``dem``; ``grains``
    (x [m], radius [m], fraction), when given, are settled in place (no deposition or
    growth). ``progress`` is called with a :class:`~erodem.specimen.settling.ProgressEvent`
    after each check; ``checkpoint`` (:class:`~erodem.specimen.resume.PackingCheckpoint`) makes
    the packing resumable."""
    pk = spec.packing
    t0 = time.perf_counter()
    rng = np.random.default_rng(spec.seed)
    R, H = spec.container_radius, spec.container_height
    fines = None
    if grains is None:
        d, frac = spec.grading.draw(spec.solid_volume, rng)
        phases = growth_phases(0.5 * d)
        if len(phases) > 1:  # skeleton grains first, then the fines
            order = np.concatenate([np.nonzero(phases[0])[0], np.nonzero(phases[1])[0]])
            d, frac = d[order], frac[order]
            n_skeleton = int(phases[0].sum())
            fines = (0.5 * d[n_skeleton:], frac[n_skeleton:])
            d, frac = d[:n_skeleton], frac[:n_skeleton]
        r_final = 0.5 * d
        x, lid_height = _place_for_deposition(r_final, R, H, rng, cell=spec.cell)
        scale = 1.0
    else:
        x, r_final, frac = (np.asarray(a) for a in grains)
        if spec.periodic:  # given grains are a configuration: their centres into the cell
            x = spec.cell.wrap(x)[0]
        # with the servo the lid follows the grains: a settled sample may stand above
        # the nominal container height
        _check_grains_inside(x, r_final, R, None if pk.lid_servo else H, pk.max_overlap_ratio,
                             periodic=spec.periodic)
        scale = 1.0
        lid_height = H if not pk.lid_servo else max(H, measure.sample_height(x, r_final))
    state = ParticleState.from_arrays(x, r_final, spec.density,
                                      friction=pk.deposition_friction, fraction=frac)
    walls = spec.walls(lid_height, friction=pk.deposition_friction)
    model = LinearContactModel(effective_modulus=dem.effective_modulus,
                               stiffness_ratio=dem.stiffness_ratio)
    engine = DEMEngine(state, walls, model, dt=dem.timestep, local_damping=pk.local_damping)
    runner = StageRunner(engine, dem.timestep, pk, progress, checkpoint=checkpoint,
                         fingerprint=request_fingerprint(spec, dem))

    if grains is None:
        # 1. the skeleton (all but the finest size group) is deposited under raised
        #    gravity at the settling friction, from a loose placement in a tall container
        _set_gravity(engine, pk.settling_gravity_factor)
        runner.choose_timestep()
        budget = deposition_budget(pk.deposition_steps, lid_height - H, pk.settling_gravity_factor,
                                   pk.local_damping, engine.dt)
        runner.settle("deposition", limit=budget, gravity_factor=pk.settling_gravity_factor,
                      tol=pk.deposition_unbalanced_force_tol)
        if fines is not None and pk.settling_gravity_factor > 1.0:
            # unloaded to g before the fines go in (a skeleton held with contact
            # forces of the raised gravity creeps at the run's friction once released)
            _set_gravity(engine, 1.0)
            runner.choose_timestep()
            runner.settle("deposition", limit=pk.deposition_steps, check_overlap=False,
                          tol=pk.deposition_unbalanced_force_tol)
        top = runner.record("skeleton top", lambda: measure.sample_height(state.x, state.radius))
        if pk.lid_servo or top <= H:
            _set_lid(engine, top if pk.lid_servo else H)
        else:
            raise SpecimenError(
                f"sample.porosity = {spec.porosity:g}: the deposited skeleton stands "
                f"{top * 1e3:.2f} mm high, above the container ({H * 1e3:.2f} mm) - the target "
                f"is denser than this grading packs; raise sample.porosity or set "
                f"sample.packing.lid_servo = true"
            )
    if fines is not None:
        # 2. the fines are placed in the voids of the skeleton at reduced radii and
        #    grown there: spread through the voids, with gravity off at friction
        #    expansion_friction; or sifted (from the bottom voids up, where gravity
        #    takes fines the skeleton cannot hold), at the packing stiffness under the
        #    raised gravity, frictionless, so that they grow and compact into a dense
        #    bed on the bottom and the skeleton
        r_fines, frac_fines = fines
        sifted = fines_sifted(pk.fines_placement, r_fines, state.radius)
        state.v[:] = 0.0
        state.omega[:] = 0.0
        if sifted:  # the skeleton held still: its weight must not rest on soft fines
            state.fixed[:] = 1
            _set_modulus(engine, model, pk.packing_stiffness_factor)
            runner.stiffness_factor = pk.packing_stiffness_factor
            _set_gravity(engine, pk.settling_gravity_factor)
            runner.gravity_factor = pk.settling_gravity_factor
            _set_friction(engine, pk.deposition_friction, pk.deposition_friction)
            fines_friction = pk.compaction_friction
        else:
            _set_gravity(engine, 0.0)
            runner.gravity_factor = 0.0
            _set_friction(engine, pk.expansion_friction, pk.expansion_friction)
            fines_friction = pk.expansion_friction
        height = engine.walls["lid"].point[2] - engine.walls["bottom"].point[2]
        xf, scale = runner.record("fines placement", lambda: _place_scaled(
            r_fines, R, height, pk.initial_radius_scale, pk.placement_retry_factor, rng,
            fixed=(state.x, state.radius), sifted=sifted, cell=spec.cell), rng)
        engine.add_grains(ParticleState.from_arrays(xf, r_fines * scale, spec.density,
                                                    friction=fines_friction, fraction=frac_fines))
        growing = np.zeros(state.n, dtype=bool)
        growing[r_final.size:] = True
        r_final = np.concatenate([r_final, r_fines])
        runner.choose_timestep()
        _grow(runner, r_final, growing, pk)
        if sifted:
            # the frictionless bed compacts under the raised gravity, unloads
            # elastically to g, and takes the run's stiffness back in stages (no
            # friction to lock its contact forces in; a frictionless bed keeps
            # sloshing at a ratio ~1e-2, so the stages end at their budgets)
            unloading = max(1, int(UNLOADING_STEPS_SHARE * pk.compaction_steps))
            stages = [(pk.settling_gravity_factor, pk.packing_stiffness_factor, pk.compaction_steps),
                      (1.0, pk.packing_stiffness_factor, unloading)]
            stiffer = stiffening_factors(pk.packing_stiffness_factor, pk.stiffening_stages)
            stages += [(1.0, f, unloading) for f in stiffer]
            for gravity, stiffness, limit in stages:
                _set_gravity(engine, gravity)
                _set_modulus(engine, model, stiffness)
                runner.stiffness_factor = stiffness
                runner.choose_timestep()
                runner.settle("compaction", limit=limit, gravity_factor=gravity,
                              tol=pk.deposition_unbalanced_force_tol, check_overlap=False,
                              plateau=True)
            # the skeleton released onto the still frictionless bed, so that fines
            # wedged against it while it was held can unload before friction locks them
            state.fixed[:] = 0
            runner.settle("compaction", limit=unloading, tol=pk.deposition_unbalanced_force_tol,
                          check_overlap=False, plateau=True)
    growth_steps = engine.steps

    # with the servo the sample settles with a free top: the lid is lifted clear of
    # it (released growth stress and all), and set on the settled surface at the end
    if pk.lid_servo:
        _set_lid(engine, measure.sample_height(state.x, state.radius) + LID_CLEARANCE_DIAMETERS
                 * 2.0 * float(state.radius.max()))

    # 3. settling at the run's friction and stiffness: gravity raised, brought back to
    #    g in stages (each ended at the tolerance or its budget), then cycled under g
    #    to equilibrium. The raised gravity hurries the slow gravity-driven
    #    rearrangements (a fine between two surfaces rolls about the axis through
    #    its two contacts until it finds a third; its time scale goes as 1/sqrt(g))
    _set_friction(engine, dem.friction, dem.wall_friction)
    factors = settling_gravity_factors(pk.settling_gravity_factor, pk.unloading_stages)
    for factor in factors:
        _set_gravity(engine, factor)
        runner.choose_timestep(pk.settling_timestep_safety)
        raised = factor > 1.0 and pk.raised_gravity_tol is not None
        runner.settle("settling", limit=pk.max_steps, gravity_factor=factor, plateau=True,
                      tol=pk.raised_gravity_tol if raised else None)
    packing_dt = engine.dt
    runner.use_run_timestep()
    if pk.lid_servo:
        _set_lid(engine, measure.sample_height(state.x, state.radius))
    # at rest: a grain rolling freely on a flat (no unbalanced force, so neither the
    # force criterion nor local damping sees it) is stopped; the final cycles at the
    # run's step then check that the calmed packing is in equilibrium
    state.v[:] = 0.0
    state.omega[:] = 0.0
    converged = runner.settle("final", limit=pk.max_steps, minimum=pk.final_steps, plateau=True)
    lid_removed = False
    if pk.submerged_final:
        # as the saturated, lidless run will load it: the lid off, the submerged weight,
        # settled at the packing step, then at rest again at the run's step
        engine.remove_wall("lid")
        lid_removed = True
        _set_gravity(engine, submerged_gravity_factor(spec.density))
        runner.choose_timestep(pk.settling_timestep_safety)
        runner.settle("submerged", limit=pk.max_steps, plateau=True, check_overlap=True)
        runner.use_run_timestep()
        state.v[:] = 0.0
        state.omega[:] = 0.0
        converged = runner.settle("final", limit=pk.max_steps, minimum=pk.final_steps, plateau=True)
    elif pk.remove_lid:
        engine.remove_wall("lid")
        lid_removed = True
        converged = runner.settle("lid", limit=pk.max_steps, minimum=pk.final_steps, plateau=True)
    max_speed = _max_speed(state)
    state.v[:] = 0.0  # at rest (a freely rolling grain has no unbalanced force)
    state.omega[:] = 0.0
    _into_cell(state, walls)
    state.x_ref[:] = state.x
    report = _report(engine, spec, growth_steps, runner.journal.wall_before + time.perf_counter() - t0, scale, packing_dt,
                     lid_removed, converged, max_speed, ended=runner.stages[-1].ended)
    report.stages = [asdict(r) for r in runner.stages]
    return Specimen(state=state, walls=walls, spec=spec, report=report, dem=dem,
                    contacts=ContactHistory.capture(engine))

