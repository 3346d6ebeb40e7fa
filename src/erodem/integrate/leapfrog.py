r"""The DEM time step: contact forces, wall forces, fluid forces, local damping and
PFC's centred-difference (leapfrog) update.

One step, with velocities stored at half steps:

1. pairs (parallel over chunks of list rows): linear contact law, history
   update; each chunk adds the pair forces of both members into its own
   per-thread buffer (no two threads write the same memory);
2. grains (parallel): gravity + fluid forces + the reduction of the buffers +
   wall contacts, Cundall local damping, then

.. math::
    \mathbf v^{t+\Delta t/2} = \mathbf v^{t-\Delta t/2} + \frac{\mathbf F^t}{m}\Delta t,\qquad
    \mathbf x^{t+\Delta t} = \mathbf x^t + \mathbf v^{t+\Delta t/2}\Delta t,

and the same for the spin with I = 0.4 m r^2. The scheme is second order and
symplectic for conservative forces. Every sum runs in a fixed order, so a run
is bit-identical for the same thread count (the chunking depends on it).

Local damping (Cundall 1987): each component of the resultant force and moment
is reduced by alpha |F_k| sign(v_k).

The loop stops early and reports through ``status`` when a grain moved more than
half the skin since the list was built (rebuild needed) or when the state blows
up (runaway overlap, non-finite values, a grain through a wall).

Arguments come in bundles (:mod:`erodem.integrate.bundles`: grains, contacts, walls,
fluid, step controls), and the physics of one contact is a pointwise function of scalars
(:func:`erodem.contact.linear.pair_contact`, :func:`~erodem.contact.linear.wall_contact`):
the loops here only gather, scatter and integrate.

Registered laws enter without flags: the drag law (:data:`erodem.coupling.drag.DRAG_LAWS`)
is compiled into the grain pass by :func:`step_kernels`, and the stiffness law
(:data:`erodem.contact.linear.STIFFNESS_LAWS`) into :func:`stiffness_kernel`, which
computes every pair's and every grain's wall stiffness once per neighbour list; the
step reads those arrays.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit, prange

from erodem._jit import FASTMATH_TAG, serial_twin, specialise
from erodem.contact.linear import STIFFNESS_LAWS, pair_contact, wall_contact
from erodem.coupling.drag import drag_law as _registered_drag_law
from erodem.domain.periodic import minimum_image_near
from erodem.domain.walls import cylinder_contact_geometry, plane_contact_geometry

# status slots
STATUS_REBUILD = 0
STATUS_BLOWUP = 1
STATUS_INDEX = 2
STATUS_WALL = 3
# blow-up codes
BLOWUP_NONE = 0
BLOWUP_OVERLAP = 1
BLOWUP_NONFINITE = 2
BLOWUP_WALL_ESCAPE = 3


@njit(inline="always", cache=True)
def _sign(a):
    if a > 0.0:
        return 1.0
    if a < 0.0:
        return -1.0
    return 0.0


@njit(parallel=True, cache=True)
def pair_forces(ctl, params, grains, contacts, status):
    """Pass 1: the linear law (:func:`~erodem.contact.linear.pair_contact`) on every
    listed pair.

    ``ctl`` a :class:`~erodem.integrate.bundles.StepControls`, ``params`` the
    :class:`~erodem.contact.linear.ContactParams`, ``grains`` the
    :class:`~erodem.integrate.bundles.Grains`, ``contacts`` the
    :class:`~erodem.integrate.bundles.Contacts`. Chunk ``c`` handles the rows
    ``chunk_rows[c]:chunk_rows[c+1]`` and adds the pair forces and moments of both
    members into its own buffers ``buf_f[c], buf_t[c]`` (float64[n, 3]), which pass 2
    reduces and clears: no two threads ever write the same memory.

    The separation of a pair is taken to its minimum image on the axes of period
    ``ctl.period_x, period_y, period_z`` > 0
    (:func:`erodem.domain.periodic.minimum_image_near`: the engine wraps the centres into
    the cell at every rebuild, so no centre is more than half a skin outside it; a period
    of 0, the cylinder, leaves the separation as it is).
    """
    dt = ctl.dt
    max_overlap_ratio = ctl.max_overlap_ratio
    period_x = ctl.period_x
    period_y = ctl.period_y
    period_z = ctl.period_z
    x = grains.x
    v = grains.v
    omega = grains.omega
    radius = grains.radius
    mass = grains.mass
    friction = grains.friction
    row_ptr = contacts.row_ptr
    col = contacts.col
    pkn = contacts.kn
    pks = contacts.ks
    shear = contacts.shear
    phalf = contacts.half_overlap
    pfn = contacts.normal_force
    chunk_rows = contacts.chunk_rows
    buf_f = contacts.buf_f
    buf_t = contacts.buf_t
    touched_by = contacts.touched
    nchunks = chunk_rows.shape[0] - 1
    for c in prange(nchunks):
        bf = buf_f[c]
        bt = buf_t[c]
        mark = touched_by[c]
        for i in range(chunk_rows[c], chunk_rows[c + 1]):
            # grain i's data in locals: the buffer writes below could alias
            # arrays as far as the compiler knows, which would force reloads. Its
            # velocities, spin, friction and mass are read at its first touching pair
            # only: where the fines float (Z << 1) most rows touch nothing, and those
            # reads, with the write-back of a zero sum below, were most of the pass's
            # memory traffic (the same values: the same bits)
            ri = radius[i]
            xi = x[i, 0]
            yi = x[i, 1]
            zi = x[i, 2]
            touched = False
            vxi = 0.0
            vyi = 0.0
            vzi = 0.0
            wxi = 0.0
            wyi = 0.0
            wzi = 0.0
            mui = 0.0
            mi = 0.0
            fxi = 0.0
            fyi = 0.0
            fzi = 0.0
            txi = 0.0
            tyi = 0.0
            tzi = 0.0
            for p in range(row_ptr[i], row_ptr[i + 1]):
                j = col[p]
                dx = minimum_image_near(x[j, 0] - xi, period_x)
                dy = minimum_image_near(x[j, 1] - yi, period_y)
                dz = minimum_image_near(x[j, 2] - zi, period_z)
                rj = radius[j]
                # the separation test of pair_contact, before the partner's velocities,
                # spins and the pair's springs are gathered: a listed pair that does not
                # touch (most of a list where the fines float, Z << 1) costs its centre
                # and radius only (the same expressions: the same bits)
                rsum = ri + rj
                if dx * dx + dy * dy + dz * dz >= rsum * rsum:
                    if phalf[p] != 0.0:
                        shear[p, 0] = 0.0
                        shear[p, 1] = 0.0
                        shear[p, 2] = 0.0
                        phalf[p] = 0.0
                        pfn[p] = 0.0
                    continue
                if not touched:
                    touched = True
                    vxi = v[i, 0]
                    vyi = v[i, 1]
                    vzi = v[i, 2]
                    wxi = omega[i, 0]
                    wyi = omega[i, 1]
                    wzi = omega[i, 2]
                    mui = friction[i]
                    mi = mass[i]
                (touching, overlap, fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz, fn,
                 sx, sy, sz) = pair_contact(
                    params, dt, dx, dy, dz, ri, vxi, vyi, vzi, wxi, wyi, wzi, mi, mui,
                    rj, v[j, 0], v[j, 1], v[j, 2], omega[j, 0], omega[j, 1], omega[j, 2],
                    mass[j], friction[j], pkn[p], pks[p], shear[p, 0], shear[p, 1], shear[p, 2],
                )
                if overlap > max_overlap_ratio * min(ri, rj):
                    status[STATUS_BLOWUP] = BLOWUP_OVERLAP
                    status[STATUS_INDEX] = p
                shear[p, 0] = sx
                shear[p, 1] = sy
                shear[p, 2] = sz
                phalf[p] = 0.5 * overlap
                pfn[p] = fn
                fxi += fx
                fyi += fy
                fzi += fz
                txi += tix
                tyi += tiy
                tzi += tiz
                bf[j, 0] -= fx
                bf[j, 1] -= fy
                bf[j, 2] -= fz
                bt[j, 0] += tjx
                bt[j, 1] += tjy
                bt[j, 2] += tjz
                mark[j] = 1
            if touched:  # else the sums are +0.0 and adding them changes no bit
                bf[i, 0] += fxi
                bf[i, 1] += fyi
                bf[i, 2] += fzi
                bt[i, 0] += txi
                bt[i, 1] += tyi
                bt[i, 2] += tzi
                mark[i] = 1


def drag_law(wx, wy, wz, porosity, radius, rho_f, mu_f):
    """Placeholder of the drag law in :func:`grain_update`: :func:`step_kernels` binds a
    registered law (:data:`erodem.coupling.drag.DRAG_LAWS`) in its place."""
    raise NotImplementedError("grain_update is a template: use step_kernels(drag)")


def grain_update(ctl, params, grains, contacts, walls, fluid, status):
    """Pass 2: resultant force and moment per grain, local damping, leapfrog update.

    A template: :func:`step_kernels` compiles it with a registered ``drag_law`` in place.
    Reads and writes the bundles of :mod:`erodem.integrate.bundles`.
    """
    dt = ctl.dt
    gravity_x = ctl.gx
    gravity_y = ctl.gy
    gravity_z = ctl.gz
    half_skin2 = ctl.half_skin2
    local_damping = ctl.local_damping
    x = grains.x
    v = grains.v
    omega = grains.omega
    radius = grains.radius
    mass = grains.mass
    inertia = grains.inertia
    friction = grains.friction
    fixed = grains.fixed
    wkn = grains.wall_kn
    wks = grains.wall_ks
    force = grains.force
    torque = grains.torque
    buf_f = contacts.buf_f
    buf_t = contacts.buf_t
    touched_by = contacts.touched
    x_build = contacts.x_build
    plane_point = walls.plane_point
    plane_normal = walls.plane_normal
    plane_friction = walls.plane_friction
    plane_active = walls.plane_active
    plane_pass = walls.plane_pass_radius
    wall_near = walls.near
    plane_shear = walls.plane_shear
    plane_fn = walls.plane_fn
    cyl_center = walls.cyl_center
    cyl_radius = walls.cyl_radius
    cyl_friction = walls.cyl_friction
    cyl_active = walls.cyl_active
    cyl_shear = walls.cyl_shear
    cyl_fn = walls.cyl_fn
    f_ext = fluid.f_ext
    fluid_u = fluid.u
    fluid_n = fluid.porosity
    drag_out = fluid.drag
    beta_out = fluid.drag_beta
    rho_f = fluid.density
    mu_f = fluid.viscosity
    hold_beta = fluid.hold_beta
    n = x.shape[0]
    nplanes = plane_point.shape[0]
    ncyl = cyl_center.shape[0]
    nchunks = buf_f.shape[0]
    for i in prange(n):
        ri = radius[i]
        mi = mass[i]
        fx = mi * gravity_x + f_ext[i, 0]
        fy = mi * gravity_y + f_ext[i, 1]
        fz = mi * gravity_z + f_ext[i, 2]
        tx = 0.0
        ty = 0.0
        tz = 0.0
        if hold_beta != 0 and beta_out[i] > 0.0:  # the exchange's coefficient, today's slip
            beta = beta_out[i]
            gx = beta * (fluid_u[i, 0] - v[i, 0])
            gy = beta * (fluid_u[i, 1] - v[i, 1])
            gz = beta * (fluid_u[i, 2] - v[i, 2])
        else:
            gx, gy, gz, beta = drag_law(
                fluid_u[i, 0] - v[i, 0], fluid_u[i, 1] - v[i, 1], fluid_u[i, 2] - v[i, 2],
                fluid_n[i], ri, rho_f, mu_f,
            )
        drag_out[i, 0] = gx
        drag_out[i, 1] = gy
        drag_out[i, 2] = gz
        beta_out[i] = beta
        fx += gx
        fy += gy
        fz += gz
        for c in range(nchunks):
            # the buffers of a chunk that did not touch grain i hold +0.0, and adding them
            # changes no bit: read (and clear) only the touched ones (a dilute bed's grain
            # pass was mostly this traffic)
            if touched_by[c, i] == 0:
                continue
            touched_by[c, i] = 0
            fx += buf_f[c, i, 0]
            fy += buf_f[c, i, 1]
            fz += buf_f[c, i, 2]
            tx += buf_t[c, i, 0]
            ty += buf_t[c, i, 1]
            tz += buf_t[c, i, 2]
            buf_f[c, i, 0] = 0.0
            buf_f[c, i, 1] = 0.0
            buf_f[c, i, 2] = 0.0
            buf_t[c, i, 0] = 0.0
            buf_t[c, i, 1] = 0.0
            buf_t[c, i, 2] = 0.0
        # a grain the wall lists leave out cannot touch a wall before the next build, and its
        # wall state is clear (grains_near_walls): the loops below would only clear it again
        near = wall_near[i] != 0
        for w in range(nplanes if near else 0):
            if plane_active[w] == 0 or ri < plane_pass[w]:  # off, or a screen this grain passes
                continue
            overlap, nx, ny, nz = plane_contact_geometry(
                x[i, 0], x[i, 1], x[i, 2], ri, plane_point[w, 0], plane_point[w, 1],
                plane_point[w, 2], plane_normal[w, 0], plane_normal[w, 1], plane_normal[w, 2],
            )
            if overlap <= 0.0:
                # clear the state of an open contact (unconditional stores: testing it
                # first measured 8 % slower on a dilute, wall-bounded run)
                plane_shear[w, i, 0] = 0.0
                plane_shear[w, i, 1] = 0.0
                plane_shear[w, i, 2] = 0.0
                plane_fn[w, i] = 0.0
                continue
            if overlap > ri:
                status[STATUS_BLOWUP] = BLOWUP_WALL_ESCAPE
                status[STATUS_INDEX] = i
                status[STATUS_WALL] = w
            gx, gy, gz, hx, hy, hz, fn, sx, sy, sz = wall_contact(
                params, dt, overlap, nx, ny, nz, v[i, 0], v[i, 1], v[i, 2],
                omega[i, 0], omega[i, 1], omega[i, 2], ri, mi, wkn[i], wks[i],
                min(friction[i], plane_friction[w]),
                plane_shear[w, i, 0], plane_shear[w, i, 1], plane_shear[w, i, 2],
            )
            plane_shear[w, i, 0] = sx
            plane_shear[w, i, 1] = sy
            plane_shear[w, i, 2] = sz
            plane_fn[w, i] = fn
            fx += gx
            fy += gy
            fz += gz
            tx += hx
            ty += hy
            tz += hz
        for w in range(ncyl if near else 0):
            if cyl_active[w] == 0:
                continue
            overlap, nx, ny, nz = cylinder_contact_geometry(
                x[i, 0], x[i, 1], ri, cyl_center[w, 0], cyl_center[w, 1], cyl_radius[w]
            )
            if overlap <= 0.0:
                cyl_shear[w, i, 0] = 0.0
                cyl_shear[w, i, 1] = 0.0
                cyl_shear[w, i, 2] = 0.0
                cyl_fn[w, i] = 0.0
                continue
            if overlap > ri:
                status[STATUS_BLOWUP] = BLOWUP_WALL_ESCAPE
                status[STATUS_INDEX] = i
                status[STATUS_WALL] = nplanes + w
            gx, gy, gz, hx, hy, hz, fn, sx, sy, sz = wall_contact(
                params, dt, overlap, nx, ny, nz, v[i, 0], v[i, 1], v[i, 2],
                omega[i, 0], omega[i, 1], omega[i, 2], ri, mi, wkn[i], wks[i],
                min(friction[i], cyl_friction[w]),
                cyl_shear[w, i, 0], cyl_shear[w, i, 1], cyl_shear[w, i, 2],
            )
            cyl_shear[w, i, 0] = sx
            cyl_shear[w, i, 1] = sy
            cyl_shear[w, i, 2] = sz
            cyl_fn[w, i] = fn
            fx += gx
            fy += gy
            fz += gz
            tx += hx
            ty += hy
            tz += hz
        # the resultant before damping: the unbalanced force of the equilibrium checks
        force[i, 0] = fx
        force[i, 1] = fy
        force[i, 2] = fz
        torque[i, 0] = tx
        torque[i, 1] = ty
        torque[i, 2] = tz
        if local_damping > 0.0:
            fx -= local_damping * abs(fx) * _sign(v[i, 0])
            fy -= local_damping * abs(fy) * _sign(v[i, 1])
            fz -= local_damping * abs(fz) * _sign(v[i, 2])
            tx -= local_damping * abs(tx) * _sign(omega[i, 0])
            ty -= local_damping * abs(ty) * _sign(omega[i, 1])
            tz -= local_damping * abs(tz) * _sign(omega[i, 2])
        if fixed[i] != 0:
            v[i, 0] = 0.0
            v[i, 1] = 0.0
            v[i, 2] = 0.0
            omega[i, 0] = 0.0
            omega[i, 1] = 0.0
            omega[i, 2] = 0.0
            continue
        a = dt / mi
        v[i, 0] += fx * a
        v[i, 1] += fy * a
        v[i, 2] += fz * a
        b = dt / inertia[i]
        omega[i, 0] += tx * b
        omega[i, 1] += ty * b
        omega[i, 2] += tz * b
        x[i, 0] += v[i, 0] * dt
        x[i, 1] += v[i, 1] * dt
        x[i, 2] += v[i, 2] * dt
        ex = x[i, 0] - x_build[i, 0]
        ey = x[i, 1] - x_build[i, 1]
        ez = x[i, 2] - x_build[i, 2]
        s = ex * ex + ey * ey + ez * ez
        if s > half_skin2:
            status[STATUS_REBUILD] = 1
        if not (math.isfinite(s) and math.isfinite(v[i, 0] + v[i, 1] + v[i, 2])):
            status[STATUS_BLOWUP] = BLOWUP_NONFINITE
            status[STATUS_INDEX] = i


#: serial twin of the pair pass, for small systems where a parallel launch per step
#: costs more than the work (and for oversubscribed machines)
pair_forces_serial = serial_twin(pair_forces, "pair_forces_serial")


def pair_pass(*args):
    """Placeholder of the pair pass in :func:`advance` (bound by :func:`step_kernels`)."""
    raise NotImplementedError("advance is a template: use step_kernels(drag)")


def grain_pass(*args):
    """Placeholder of the grain pass in :func:`advance` (bound by :func:`step_kernels`)."""
    raise NotImplementedError("advance is a template: use step_kernels(drag)")


def advance(nsteps, ctl, params, grains, contacts, walls, fluid, status):
    """Advance up to ``nsteps`` steps of ``ctl.dt`` [s]; returns the number done.

    A template: :func:`step_kernels` compiles it twice per drag law, once calling the
    threaded passes and once their serial twins, which run the same chunks
    (``contacts.chunk_rows``) one after the other and reduce them in the same order: the
    same bits (:class:`erodem.threads.ExecutionChooser` picks between them). Each loop is
    compiled on its first call, so a process that runs only small systems never compiles
    the threaded passes (the costliest to compile: tests/unit/test_step_kernels.py).

    The bundles (:mod:`erodem.integrate.bundles`) and ``params``
    (:class:`~erodem.contact.linear.ContactParams`) hold the engine's arrays
    (:class:`erodem.engine.DEMEngine`); they are updated in place. ``status``
    (int64[4]) reports why the loop stopped early.
    """
    for step in range(nsteps):
        pair_pass(ctl, params, grains, contacts, status)
        grain_pass(ctl, params, grains, contacts, walls, fluid, status)
        if status[STATUS_BLOWUP] != BLOWUP_NONE or status[STATUS_REBUILD] != 0:
            return step + 1
    return nsteps


class StepKernels:
    """The compiled step loops of one drag law: ``kernels(parallel, nsteps, ...)`` runs
    :func:`advance` with the threaded passes or with their serial twins.

    Both loops are Numba dispatchers that compile (or load from the disk cache) on their
    first call, so only the mode a process uses is ever compiled.
    """

    def __init__(self, parallel_loop, serial_loop):
        self.parallel_loop = parallel_loop
        self.serial_loop = serial_loop

    def __call__(self, parallel, nsteps, ctl, params, grains, contacts, walls, fluid, status):
        loop = self.parallel_loop if parallel else self.serial_loop
        return loop(nsteps, ctl, params, grains, contacts, walls, fluid, status)


@functools.cache
def step_kernels(drag: str, fast_math: bool = False) -> StepKernels:
    """The step loops of the registered drag law ``drag`` (:class:`StepKernels`, each
    compiled on first use and cached on disk under ``advance__<drag>[__serial]``, its grain
    passes under ``grain_update__<drag>[__serial]``).

    With ``fast_math`` the pair and grain passes are twins compiled with
    :data:`erodem._jit.FASTMATH_FLAGS` (names ending in :data:`erodem._jit.FASTMATH_TAG`,
    as the loop's): the same physics, other
    round-off (measured in benchmarks/RESULTS.md, "Speed levers"); the exact kernels are the
    default."""
    law = _registered_drag_law(drag).force
    tag = f"__{FASTMATH_TAG}" if fast_math else ""
    loops = []
    for parallel, suffix in ((True, ""), (False, "__serial")):
        grain = specialise(grain_update, f"grain_update__{drag}{suffix}", parallel=parallel,
                           fastmath=fast_math, drag_law=law)
        if fast_math:
            pair = _pair_forces_fastmath(parallel)
        else:
            pair = pair_forces if parallel else pair_forces_serial
        # the loop itself is exact; with fast_math the tag in its name keys its cache to the
        # passes' flags
        loops.append(specialise(advance, f"advance__{drag}{suffix}{tag}", parallel=False,
                                pair_pass=pair, grain_pass=grain))
    return StepKernels(*loops)


@functools.cache
def _pair_forces_fastmath(parallel: bool):
    """:func:`pair_forces` (``parallel``) or its serial twin, compiled with the fast-math flags."""
    name = "pair_forces" if parallel else "pair_forces_serial"
    return specialise(pair_forces, name, parallel=parallel, fastmath=True)


def pair_stiffness(params, r1, r2, kn1, kn2, ks1, ks2):
    """Placeholder of the pair stiffness law (bound by :func:`stiffness_kernel`)."""
    raise NotImplementedError("contact_stiffness is a template: use stiffness_kernel(law)")


def wall_stiffness(params, r, kn1, ks1):
    """Placeholder of the wall stiffness law (bound by :func:`stiffness_kernel`)."""
    raise NotImplementedError("contact_stiffness is a template: use stiffness_kernel(law)")


def contact_stiffness(params, radius, kn_grain, ks_grain, first, col):
    """Normal and shear stiffness [N m-1] of every listed pair, and of every grain against
    a wall (radii never change between rebuilds, so this is done once per list build
    instead of once per contact and step).

    A template: :func:`stiffness_kernel` compiles it with a registered stiffness law.

    Returns
    -------
    pkn, pks : float64[P]
        Pair stiffnesses of the listed pairs ``first[p], col[p]``.
    wkn, wks : float64[n]
        Ball-wall stiffnesses of the grains.
    """
    npairs = col.shape[0]
    n = radius.shape[0]
    pkn = np.empty(npairs)
    pks = np.empty(npairs)
    wkn = np.empty(n)
    wks = np.empty(n)
    for p in prange(npairs):
        i = first[p]
        j = col[p]
        kn, ks = pair_stiffness(params, radius[i], radius[j], kn_grain[i], kn_grain[j],
                                ks_grain[i], ks_grain[j])
        pkn[p] = kn
        pks[p] = ks
    for i in prange(n):
        kn, ks = wall_stiffness(params, radius[i], kn_grain[i], ks_grain[i])
        wkn[i] = kn
        wks[i] = ks
    return pkn, pks, wkn, wks


@functools.cache
def stiffness_kernel(law: str, parallel: bool):
    """The compiled :func:`contact_stiffness` of the registered stiffness law ``law``."""
    entry = STIFFNESS_LAWS[law]
    suffix = "" if parallel else "__serial"
    return specialise(contact_stiffness, f"contact_stiffness__{law}{suffix}", parallel=parallel,
                      pair_stiffness=entry.pair, wall_stiffness=entry.wall)


@njit(cache=True)
def contact_stiffness_sums(first, col, phalf, pkn, pks, wkn, wks, plane_fn, cyl_fn):
    """Per grain: sums of k_n and k_s over its active contacts (pairs and walls) [N m-1].

    ``first[p], col[p]`` are the members of pair p, ``pkn, pks`` its stiffnesses and
    ``wkn, wks`` the grains' wall stiffnesses (:func:`contact_stiffness`). Used by the
    critical time-step check.
    """
    n = wkn.shape[0]
    kn_sum = np.zeros(n)
    ks_sum = np.zeros(n)
    for p in range(col.shape[0]):
        if phalf[p] > 0.0:
            i = first[p]
            j = col[p]
            kn_sum[i] += pkn[p]
            kn_sum[j] += pkn[p]
            ks_sum[i] += pks[p]
            ks_sum[j] += pks[p]
    for i in range(n):
        nw = 0
        for w in range(plane_fn.shape[0]):
            if plane_fn[w, i] > 0.0:
                nw += 1
        for w in range(cyl_fn.shape[0]):
            if cyl_fn[w, i] > 0.0:
                nw += 1
        if nw > 0:
            kn_sum[i] += nw * wkn[i]
            ks_sum[i] += nw * wks[i]
    return kn_sum, ks_sum
