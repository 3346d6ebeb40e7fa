r"""The layered preparation (``sample.preparation = "layered"``; docs/specimen.md, "Layered
preparation"): the multi-layer under-compaction method (UCM) of Jiang, Konrad & Leroueil
(2003, Computers and Geotechnics 30:579, doi:10.1016/S0266-352X(03)00064-8), as a
laboratory specimen is compacted layer by layer.

1. **Layers.** The grains of the grading (their count set by the target porosity, as in
   every preparation) are dealt into ``layers`` N layers, each a homogeneous mixture: every
   fraction's grains, in random order, split by cumulative volume into N equal shares.
2. **Each layer**, bottom first: placed loose, at full size and without overlap, in a band
   above the layers below (solid fraction ``LAYER_PLACEMENT_SOLID_FRACTION``; coarse and
   fines together, not segregated), gravity off, at ``compaction_friction`` and the run's
   stiffness, and
   compacted by the piston (the lid plane) to its under-compacted height

   .. math:: h_i = H \left[ \frac{V_{<i}}{V} + \frac{V_i}{V} (1 + U_i) \right], \qquad
             U_i = U_{n1} \frac{N - i}{N - 1},

   (V_i the layer's solid volume, H the container height, U_n1 ``under_compaction``): the
   lower layers are left looser by U_i, so that the layers above, compacted onto them,
   bring them to their share of H (Jiang et al.'s under-compaction; the top layer, U = 0,
   ends at H). The piston moves down at ``piston_speed`` until it touches, then as a servo-controlled
   plane (PFC's servo) that holds its stress F_lid / A at ``compaction_stress`` at most:
   a layer it cannot bring to its height at that stress ends looser (reported). The layer
   is then held to a rough rest. Gravity is off while the layers are built: fines that pass
   the skeleton's pore throats (0.155 D) would drain through it under gravity before the
   piston locks them in (docs/specimen.md, "What the reference soil and targets mean").
3. **Unloading.** The piston is lifted clear (``seating_stress`` = 0) or servo-held at the
   seating stress, and the specimen settles under its submerged weight
   (1 - rho_w / rho_s) g at the run's friction to the equilibrium criterion (stage runner).
4. **At rest.** The run's step, velocities zeroed, ``final_steps`` and the criterion checked
   again; with ``seating_stress`` = 0 the lid is set on the settled surface (touching, no
   load). What happens to the lid at seepage is ``sample.lid_at_seepage``, as for the
   others.
5. **Held as the run loads it** (issue 22's run-start rest check): undamped, velocities
   zeroed, under the submerged weight, for ``REST_HOLD_S`` (0.02 s); at rest when no coarse
   grain exceeds 0.1 mm/s and the contact count stays within 2 %. The mean criterion of 4
   passes specimens with single grains on marginal seats, which the damping holds and an
   undamped run lets slip (docs/specimen.md); such a specimen is resettled (a "final" stage)
   and held again, up to ``REST_HOLD_ROUNDS`` times, else reported not at rest.

The report gives the locked-in mean stress beside the self-weight stress at mid-height, and
one record per layer (``layers``: target and reached heights, the piston's largest stress).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict

import numpy as np

from erodem.contact.linear import LinearContactModel
from erodem.engine import DEMEngine
from erodem.specimen import measure
from erodem.specimen.common import (
    LID_CLEARANCE_DIAMETERS,
    ContactHistory,
    Specimen,
    _grow,
    _into_cell,
    _max_speed,
    _place_scaled,
    _report,
    _set_friction,
    _set_gravity,
    _set_lid,
    growth_phases,
    submerged_gravity_factor,
)
from erodem.specimen.grading import SpecimenError
from erodem.specimen.placement import place
from erodem.specimen.resume import journaled, request_fingerprint
from erodem.specimen.settling import REST_COARSE_SPEED, REST_CONTACT_DRIFT, REST_HOLD_ROUNDS, REST_HOLD_S, StageRunner
from erodem.specimen.spec import DemSettings, SampleSpec
from erodem.state import ParticleState

#: solid fraction of the loose band a layer is placed in (random sequential addition of the
#: mixture jams near 0.38 in bulk; the band is made taller by ``LAYER_HEIGHT_RETRY`` while
#: the layer does not fit)
LAYER_PLACEMENT_SOLID_FRACTION = 0.3
#: the band is made this much taller when a layer's placement does not fit
LAYER_HEIGHT_RETRY = 1.25
#: most placement retries per layer
MAX_LAYER_PLACEMENT_TRIES = 20
#: steps between two moves of the piston (its servo reads the lid's stress after each):
#: about a compression wave's crossing of a few grains at the packing step
PISTON_CHECK_STEPS = 50
#: gain of the piston's servo: each move is this x (sigma - target) A / sum k_n of the
#: grains touching it (PFC's servo-controlled wall; < 1, since the grains below the first
#: contacts make the column softer than its contacts with the lid)
PISTON_SERVO_GAIN = 0.5
#: the piston has reached a height when it is within this share of a layer's thickness
PISTON_HEIGHT_RTOL = 1e-4
#: the piston is held at its stress (cannot reach the height) when it has moved less than
#: this share of a layer's thickness over the last ``PISTON_STALL_CHECKS`` moves
PISTON_STALL_SHARE = 1e-3
PISTON_STALL_CHECKS = 40
#: most steps of a layer's hold at rest after its compaction (a rough rest,
#: ``deposition_unbalanced_force_tol``: the next layer is compacted onto it anyway)
LAYER_HOLD_STEPS = 5_000


def layer_shares(radius: np.ndarray, fraction: np.ndarray, layers: int,
                 rng: np.random.Generator) -> np.ndarray:
    """The layer (0 = bottom) of each grain: every fraction's grains in random order, split
    by cumulative volume into ``layers`` equal shares (a grain goes where the middle of its
    volume falls), so that each layer is a homogeneous mixture of the grading.

    Parameters
    ----------
    radius : float64[n]
        Radii [m].
    fraction : int[n]
        Grading fraction of each grain.
    layers : int
    rng : numpy.random.Generator

    Returns
    -------
    int64[n]
    """
    out = np.zeros(radius.size, dtype=np.int64)
    vol = radius**3
    for k in np.unique(fraction):
        idx = rng.permutation(np.nonzero(fraction == k)[0])
        c = np.cumsum(vol[idx])
        mid = (c - 0.5 * vol[idx]) / c[-1]
        out[idx] = np.minimum((mid * layers).astype(np.int64), layers - 1)
    return out


def layer_heights(volumes: np.ndarray, height: float, under_compaction: float) -> np.ndarray:
    """Under-compacted target height [m] of the piston for each layer (Jiang et al. 2003):
    h_i = H [V_<i / V + (V_i / V) (1 + U_i)], U_i = U_n1 (N - i) / (N - 1), i = 1..N.

    Parameters
    ----------
    volumes : float64[N]
        Solid volume of each layer, bottom first [m3].
    height : float
        Container height H [m] (the top layer ends there).
    under_compaction : float
        U_n1, the bottom layer's under-compaction ratio [-].
    """
    v = np.asarray(volumes, dtype=np.float64)
    n = v.size
    share = v / v.sum()
    below = np.concatenate([[0.0], np.cumsum(share)[:-1]])
    u = under_compaction * (n - 1 - np.arange(n)) / max(n - 1, 1)
    return height * (below + share * (1.0 + u))


def _place_layer(radius, R, area, rng, cell):
    """Loose placement of one layer's grains at full size in a band of the cross-section
    ``area`` at ``LAYER_PLACEMENT_SOLID_FRACTION``; returns (centres [m], band height [m])."""
    solid = (4.0 / 3.0) * math.pi * float(np.sum(radius**3))
    band = max(solid / (LAYER_PLACEMENT_SOLID_FRACTION * area), 2.0 * float(radius.max()))
    for _ in range(MAX_LAYER_PLACEMENT_TRIES):
        x = place(radius, R, band, rng, cell=cell)
        if x is not None:
            return x, band
        band *= LAYER_HEIGHT_RETRY
    raise SpecimenError("sample.grading: a layer's grains could not be placed")


@journaled
def _piston(runner: StageRunner, name: str, target: float | None, stress: float, speed: float,
            area: float, thickness: float, limit: int) -> tuple[float, float, str]:
    """Move the lid (the piston) towards ``target`` [m] above the bottom (``None``: none,
    only the stress) at most at ``speed`` [m s-1], servo-controlled on its stress
    sigma = F_lid / A: each ``PISTON_CHECK_STEPS`` it moves by ``PISTON_SERVO_GAIN`` x
    (sigma - ``stress``) A / sum k_n (the normal stiffness of the grains touching it), at
    most speed dt PISTON_CHECK_STEPS, and down at that speed while nothing touches it. Ends at the target
    ("criterion"), when held at the stress ("plateau": it moved less than
    ``PISTON_STALL_SHARE`` x ``thickness`` over ``PISTON_STALL_CHECKS`` moves) or after
    ``limit`` steps ("budget"). Returns (reached height [m], largest stress [Pa], ended)."""
    e = runner.engine
    bottom = e.walls["bottom"].point[2]
    lid = [w.name for w in e.walls.planes].index("lid")
    start = runner.begin()
    first = e.unbalanced_force_ratio()
    heights: list[float] = []
    peak = 0.0
    ended = "budget"
    checks = 0
    resumed = runner.journal.resume_loop()
    if resumed is not None:  # a resumed packing: the piston goes on where it was saved
        start, first, heights = runner.resumed_start(resumed["start"]), resumed["first"], resumed["heights"]
        peak, checks = resumed["peak"], resumed["checks"]
    while e.steps - start[0] < limit:
        runner.run(PISTON_CHECK_STEPS)
        checks += 1
        h = e.walls["lid"].point[2] - bottom
        sigma = e.wall_normal_force("lid") / area
        peak = max(peak, sigma)
        move = speed * e.dt * PISTON_CHECK_STEPS
        touching = e.plane_fn[lid] > 0.0
        if touching.any():  # PFC's servo: the lid contacts' stiffness sets the move
            k = float(np.sum(measure.wall_normal_stiffness(e.model, e.state.radius[touching],
                                                           e.grains.kn_grain[touching])))
            dz = float(np.clip(PISTON_SERVO_GAIN * (sigma - stress) * area / k, -move, move))
        else:
            dz = -move
        if target is not None:
            if h + dz <= target:
                dz = target - h
        _set_lid(e, h + dz)
        heights.append(h + dz)
        if checks % 10 == 0:
            runner.report(name, 1.0)
        if target is not None and h + dz <= target + PISTON_HEIGHT_RTOL * thickness and sigma <= stress:
            ended = "criterion"
            break
        recent = heights[-PISTON_STALL_CHECKS:]
        if len(recent) == PISTON_STALL_CHECKS and max(recent) - min(recent) < PISTON_STALL_SHARE * thickness:
            ended = "plateau"
            break
        runner.journal.maybe_save(name, lambda: {"start": runner.saved_start(start), "first": first,
                                                 "heights": list(heights), "peak": peak, "checks": checks})
    runner.end(name, start, first, e.unbalanced_force_ratio(), ended)
    return float(e.walls["lid"].point[2] - bottom), float(peak), ended


def generate_layered(spec: SampleSpec, dem: DemSettings, progress, checkpoint=None) -> Specimen:
    """The layered preparation of ``spec`` (validated) for the run of ``dem`` (module
    docstring); ``progress`` is called with a
    :class:`~erodem.specimen.settling.ProgressEvent` after checks."""
    pk, lay = spec.packing, spec.layered
    t0 = time.perf_counter()
    rng = np.random.default_rng(spec.seed)
    R, H, area = spec.container_radius, spec.container_height, spec.container_area
    d, frac = spec.grading.draw(spec.solid_volume, rng)
    r_all = 0.5 * d
    layer = layer_shares(r_all, frac, lay.layers, rng)
    volumes = np.array([float(np.sum(r_all[layer == i] ** 3)) for i in range(lay.layers)])
    targets = layer_heights(volumes, H, lay.under_compaction)
    model = LinearContactModel(effective_modulus=dem.effective_modulus,
                               stiffness_ratio=dem.stiffness_ratio)
    engine = state = walls = runner = None
    records = []
    growth = lay.compaction == "growth"
    for i in range(lay.layers):
        sel = layer == i
        if state is None:
            z0 = 0.0
        else:  # recorded: on a resumed packing the grains below are not yet where they were
            z0 = runner.record(f"layer {i + 1} base", lambda: measure.sample_height(state.x, state.radius))
        if growth:  # through the layer's band at reduced radii, to be grown there
            band = max(float(targets[i]) - z0, 2.0 * float(r_all[sel].max()))
            x, scale = _place_scaled(r_all[sel], R, band, pk.initial_radius_scale,
                                     pk.placement_retry_factor, rng, cell=spec.cell)
        else:
            x, band = _place_layer(r_all[sel], R, area, rng, spec.cell)
            scale = 1.0
        x[:, 2] += z0
        new = ParticleState.from_arrays(x, r_all[sel] * scale, spec.density, friction=dem.friction,
                                        fraction=frac[sel])
        if engine is None:
            state = new
            walls = spec.walls(z0 + band, friction=dem.wall_friction)
            engine = DEMEngine(state, walls, model, dt=dem.timestep, local_damping=pk.local_damping)
            runner = StageRunner(engine, dem.timestep, pk, progress, checkpoint=checkpoint,
                                 fingerprint=request_fingerprint(spec, dem))
            _set_gravity(engine, 0.0)
            runner.gravity_factor = 0.0
        else:
            _set_lid(engine, z0 + band)
            engine.add_grains(new)
        _set_friction(engine, lay.compaction_friction, lay.compaction_friction)
        state.v[:] = 0.0
        state.omega[:] = 0.0
        runner.choose_timestep()
        thickness = float(targets[i] - (targets[i - 1] if i else 0.0))
        if growth:  # grown in place under the piston held at the layer's height: the
            # layer's skeleton first, then its fines in the voids it leaves (grown together, a
            # fine caught between two growing coarse grains is crushed: the confined
            # preparation's order, for the same reason)
            first = state.n - int(sel.sum())
            # every grain's final radius, the layers below at theirs: from the drawn radii,
            # not from the state (on a resumed packing the layers below are not yet grown
            # when this is replayed, and their placed radii would enter the growth step)
            r_target = np.concatenate([r_all[layer == k] for k in range(i + 1)])
            assert r_target.size == state.n
            for phase in growth_phases(r_all[sel]):
                growing = np.zeros(state.n, dtype=bool)
                growing[first:] = phase
                _grow(runner, r_target, growing, pk, servo=True)  # jammed: the piston gives way
            runner.choose_timestep()
        reached, peak, ended = _piston(runner, f"layer {i + 1}", float(targets[i]), lay.compaction_stress,
                                       lay.piston_speed, area, thickness, pk.max_steps)
        runner.settle(f"layer {i + 1}", limit=LAYER_HOLD_STEPS, gravity_factor=0.0, check_overlap=False,
                      tol=pk.deposition_unbalanced_force_tol)
        records.append({"layer": i + 1, "grains": int(sel.sum()), "target_height": float(targets[i]),
                        "reached_height": reached, "max_piston_stress": peak, "ended": ended,
                        "lid_stress_after_hold": runner.record(
                            f"layer {i + 1} lid stress", lambda: float(engine.wall_normal_force("lid") / area))})
    growth_steps = engine.steps

    # 3. unloaded: the piston lifted clear, or held at the seating stress, and the specimen
    #    settled under its submerged weight at the run's friction
    factor = submerged_gravity_factor(spec.density)
    _set_gravity(engine, factor)
    _set_friction(engine, dem.friction, dem.wall_friction)
    top = runner.record("layers' top", lambda: measure.sample_height(state.x, state.radius))
    d_max = 2.0 * float(state.radius.max())
    if lay.seating_stress > 0.0:
        runner.choose_timestep()
        _piston(runner, "seating", None, lay.seating_stress, lay.piston_speed, area, top / lay.layers,
                pk.max_steps)
    else:
        _set_lid(engine, top + LID_CLEARANCE_DIAMETERS * d_max)
    runner.choose_timestep()
    runner.settle("settling", limit=pk.max_steps, gravity_factor=factor, plateau=True, check_overlap=True,
                  capped_window=True)
    packing_dt = engine.dt
    # 4. at rest at the run's step
    runner.use_run_timestep()
    if lay.seating_stress == 0.0:
        _set_lid(engine, measure.sample_height(state.x, state.radius))
    state.v[:] = 0.0
    state.omega[:] = 0.0
    # a settling that stalled has shown, over a whole stall window, that more cycling does not
    # bring it to rest (the experiment's element: fines raining through a skeleton at rest):
    # its final stage is final_steps at the run's step, not another window
    stalled = runner.stages[-1].name == "settling" and runner.stages[-1].ended == "plateau"
    converged = runner.settle("final", limit=pk.final_steps if stalled else pk.max_steps,
                              minimum=pk.final_steps, plateau=not stalled,
                              gravity_factor=factor, check_overlap=True, capped_window=True)
    # 5. at rest as the run loads it: held undamped at i = 0 (the submerged weight) for
    #    REST_HOLD_S, again (velocities zeroed) while a coarse grain slips off a marginal
    #    seat (the mean criterion passes them, the packing's damping holds them); a specimen
    #    still settling is not held
    rest_note = ""
    if converged:
        for k in range(REST_HOLD_ROUNDS):
            at_rest, fastest, drift = runner.hold(f"rest hold {k + 1}", gravity_factor=factor)
            if at_rest:
                break
        if at_rest:  # the criterion once more, from where the holds left the grains
            state.v[:] = 0.0
            state.omega[:] = 0.0
            converged = runner.settle("final", limit=pk.max_steps, minimum=pk.final_steps, plateau=True,
                                      gravity_factor=factor, check_overlap=True, capped_window=True)
        else:
            rest_note = (f"held undamped {REST_HOLD_ROUNDS} x {REST_HOLD_S:g} s at i = 0, the last time a "
                         f"coarse grain moved at {fastest * 1e3:.2g} mm/s (bound {REST_COARSE_SPEED * 1e3:g}) "
                         f"and the contacts drifted {100 * drift:.2g} % (bound {100 * REST_CONTACT_DRIFT:g} %)")
    max_speed = _max_speed(state)
    state.v[:] = 0.0
    state.omega[:] = 0.0
    _into_cell(state, walls)
    state.x_ref[:] = state.x
    last_final = [st for st in runner.stages if st.name == "final"][-1]
    report = _report(engine, spec, growth_steps, runner.journal.wall_before + time.perf_counter() - t0, 1.0, packing_dt,
                     False, converged and not rest_note, max_speed, ended=last_final.ended)
    if rest_note:
        report.note = rest_note if last_final.ended == "criterion" else f"{report.note}; {rest_note}"
    report.stages = [asdict(r) for r in runner.stages]
    report.layers = records
    return Specimen(state=state, walls=walls, spec=spec, report=report, dem=dem,
                    contacts=ContactHistory.capture(engine))
