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
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from erodem._jit import serial_twin
from erodem.contact.linear import (
    dashpot_coefficient,
    linear_contact_force,
    pair_stiffness,
    wall_stiffness,
)
from erodem.coupling.drag import DRAG_DI_FELICE, di_felice_drag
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


@njit(inline="always", cache=True)
def _wall_contact(i, overlap, nx, ny, nz, x_unused, v, omega, radius, mass, kn_grain, ks_grain,
                  params, mu, dt, shear, w):
    """Linear law against a fixed wall; updates shear[w, i]. Returns force, moment, fn."""
    kn, ks = wall_stiffness(params, radius[i], kn_grain[i], ks_grain[i])
    arm = radius[i] - 0.5 * overlap
    vrx = v[i, 0] + arm * (omega[i, 1] * nz - omega[i, 2] * ny)
    vry = v[i, 1] + arm * (omega[i, 2] * nx - omega[i, 0] * nz)
    vrz = v[i, 2] + arm * (omega[i, 0] * ny - omega[i, 1] * nx)
    cn = dashpot_coefficient(params[3], mass[i], kn)
    cs = dashpot_coefficient(params[4], mass[i], ks)
    fx, fy, fz, tx, ty, tz, fn, sx, sy, sz = linear_contact_force(
        nx, ny, nz, overlap, vrx, vry, vrz, kn, ks, mu, cn, cs, dt,
        shear[w, i, 0], shear[w, i, 1], shear[w, i, 2],
    )
    shear[w, i, 0] = sx
    shear[w, i, 1] = sy
    shear[w, i, 2] = sz
    return fx, fy, fz, arm * tx, arm * ty, arm * tz, fn


@njit(parallel=True, cache=True)
def pair_forces(dt, x, v, omega, radius, mass, friction, row_ptr, col, pkn, pks,
                chunk_rows, shear, phalf, pfn, params, max_overlap_ratio, buf_f, buf_t, status):
    """Pass 1: linear contact law on every listed pair.

    ``pkn, pks`` are the pairs' stiffnesses [N m-1] (see :func:`list_stiffness`).
    Chunk ``c`` handles the rows ``chunk_rows[c]:chunk_rows[c+1]`` and adds the
    pair forces and moments of both members into its own buffers
    ``buf_f[c], buf_t[c]`` (float64[n, 3]), which pass 2 reduces and clears: no
    two threads ever write the same memory.
    """
    nchunks = chunk_rows.shape[0] - 1
    damped = params[3] > 0.0 or params[4] > 0.0
    for c in prange(nchunks):
        bf = buf_f[c]
        bt = buf_t[c]
        for i in range(chunk_rows[c], chunk_rows[c + 1]):
            # grain i's data in locals: the buffer writes below could alias
            # arrays as far as the compiler knows, which would force reloads
            ri = radius[i]
            xi = x[i, 0]
            yi = x[i, 1]
            zi = x[i, 2]
            vxi = v[i, 0]
            vyi = v[i, 1]
            vzi = v[i, 2]
            wxi = omega[i, 0]
            wyi = omega[i, 1]
            wzi = omega[i, 2]
            mui = friction[i]
            mi = mass[i]
            fxi = 0.0
            fyi = 0.0
            fzi = 0.0
            txi = 0.0
            tyi = 0.0
            tzi = 0.0
            for p in range(row_ptr[i], row_ptr[i + 1]):
                j = col[p]
                rj = radius[j]
                dx = x[j, 0] - xi
                dy = x[j, 1] - yi
                dz = x[j, 2] - zi
                d2 = dx * dx + dy * dy + dz * dz
                rsum = ri + rj
                if d2 >= rsum * rsum:
                    if phalf[p] != 0.0:
                        shear[p, 0] = 0.0
                        shear[p, 1] = 0.0
                        shear[p, 2] = 0.0
                        phalf[p] = 0.0
                        pfn[p] = 0.0
                    continue
                d = math.sqrt(d2)
                overlap = rsum - d
                if overlap > max_overlap_ratio * min(ri, rj):
                    status[STATUS_BLOWUP] = BLOWUP_OVERLAP
                    status[STATUS_INDEX] = p
                inv_d = 1.0 / d
                nx = dx * inv_d
                ny = dy * inv_d
                nz = dz * inv_d
                ai = ri - 0.5 * overlap
                aj = rj - 0.5 * overlap
                # relative velocity of i w.r.t. j at the contact point
                vrx = (vxi + ai * (wyi * nz - wzi * ny)) - (
                    v[j, 0] - aj * (omega[j, 1] * nz - omega[j, 2] * ny))
                vry = (vyi + ai * (wzi * nx - wxi * nz)) - (
                    v[j, 1] - aj * (omega[j, 2] * nx - omega[j, 0] * nz))
                vrz = (vzi + ai * (wxi * ny - wyi * nx)) - (
                    v[j, 2] - aj * (omega[j, 0] * ny - omega[j, 1] * nx))
                kn = pkn[p]
                ks = pks[p]
                cn = 0.0
                cs = 0.0
                if damped:
                    meff = mi * mass[j] / (mi + mass[j])
                    cn = dashpot_coefficient(params[3], meff, kn)
                    cs = dashpot_coefficient(params[4], meff, ks)
                mu = min(mui, friction[j])
                fx, fy, fz, tx, ty, tz, fn, sx, sy, sz = linear_contact_force(
                    nx, ny, nz, overlap, vrx, vry, vrz, kn, ks, mu, cn, cs, dt,
                    shear[p, 0], shear[p, 1], shear[p, 2],
                )
                shear[p, 0] = sx
                shear[p, 1] = sy
                shear[p, 2] = sz
                phalf[p] = 0.5 * overlap
                pfn[p] = fn
                fxi += fx
                fyi += fy
                fzi += fz
                txi += ai * tx
                tyi += ai * ty
                tzi += ai * tz
                bf[j, 0] -= fx
                bf[j, 1] -= fy
                bf[j, 2] -= fz
                bt[j, 0] += aj * tx
                bt[j, 1] += aj * ty
                bt[j, 2] += aj * tz
            bf[i, 0] += fxi
            bf[i, 1] += fyi
            bf[i, 2] += fzi
            bt[i, 0] += txi
            bt[i, 1] += tyi
            bt[i, 2] += tzi


@njit(parallel=True, cache=True)
def grain_update(
    dt, gravity, x, v, omega, radius, mass, inertia, friction, fixed, kn_grain, ks_grain,
    force, torque, buf_f, buf_t, x_build, half_skin2, params, local_damping,
    plane_point, plane_normal, plane_friction, plane_active, plane_shear, plane_fn,
    cyl_center, cyl_radius, cyl_friction, cyl_active, cyl_shear, cyl_fn,
    f_ext, drag_model, fluid_u, fluid_n, rho_f, mu_f, drag_out, beta_out, status,
):
    """Pass 2: resultant force and moment per grain, local damping, leapfrog update."""
    n = x.shape[0]
    nplanes = plane_point.shape[0]
    ncyl = cyl_center.shape[0]
    nchunks = buf_f.shape[0]
    # --------------------------------------------------------- 2. grains
    for i in prange(n):
        ri = radius[i]
        mi = mass[i]
        fx = mi * gravity[0] + f_ext[i, 0]
        fy = mi * gravity[1] + f_ext[i, 1]
        fz = mi * gravity[2] + f_ext[i, 2]
        tx = 0.0
        ty = 0.0
        tz = 0.0
        if drag_model == DRAG_DI_FELICE:
            gx, gy, gz, beta = di_felice_drag(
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
        for w in range(nplanes):
            if plane_active[w] == 0:
                continue
            overlap, nx, ny, nz = plane_contact_geometry(
                x[i, 0], x[i, 1], x[i, 2], ri, plane_point[w, 0], plane_point[w, 1],
                plane_point[w, 2], plane_normal[w, 0], plane_normal[w, 1], plane_normal[w, 2],
            )
            if overlap <= 0.0:
                plane_shear[w, i, 0] = 0.0
                plane_shear[w, i, 1] = 0.0
                plane_shear[w, i, 2] = 0.0
                plane_fn[w, i] = 0.0
                continue
            if overlap > ri:
                status[STATUS_BLOWUP] = BLOWUP_WALL_ESCAPE
                status[STATUS_INDEX] = i
                status[STATUS_WALL] = w
            mu = min(friction[i], plane_friction[w])
            gx, gy, gz, hx, hy, hz, fn = _wall_contact(
                i, overlap, nx, ny, nz, x, v, omega, radius, mass, kn_grain, ks_grain,
                params, mu, dt, plane_shear, w,
            )
            plane_fn[w, i] = fn
            fx += gx
            fy += gy
            fz += gz
            tx += hx
            ty += hy
            tz += hz
        for w in range(ncyl):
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
            mu = min(friction[i], cyl_friction[w])
            gx, gy, gz, hx, hy, hz, fn = _wall_contact(
                i, overlap, nx, ny, nz, x, v, omega, radius, mass, kn_grain, ks_grain,
                params, mu, dt, cyl_shear, w,
            )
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


#: serial twins of the two passes, for small systems where a parallel launch per
#: step costs more than the work (and for oversubscribed machines)
pair_forces_serial = serial_twin(pair_forces, "pair_forces_serial")
grain_update_serial = serial_twin(grain_update, "grain_update_serial")


@njit(cache=True)
def advance(
    parallel, nsteps, dt, gravity,
    x, v, omega, radius, mass, inertia, friction, fixed, kn_grain, ks_grain, force, torque,
    row_ptr, col, pkn, pks, chunk_rows, shear, phalf, pfn, buf_f, buf_t, x_build, half_skin,
    params, local_damping, max_overlap_ratio,
    plane_point, plane_normal, plane_friction, plane_active, plane_shear, plane_fn,
    cyl_center, cyl_radius, cyl_friction, cyl_active, cyl_shear, cyl_fn,
    f_ext, drag_model, fluid_u, fluid_n, rho_f, mu_f, drag_out, beta_out,
    status,
):
    """Advance up to ``nsteps`` steps of ``dt`` [s]; returns the number done.

    ``parallel`` selects the threaded passes (one chunk per thread) or their
    serial twins (one chunk).

    All arrays are the engine's (see :class:`erodem.engine.DEMEngine`); they are
    updated in place. ``status`` (int64[4]) reports why the loop stopped early.
    """
    half_skin2 = half_skin * half_skin
    for step in range(nsteps):
        if parallel:
            pair_forces(dt, x, v, omega, radius, mass, friction, row_ptr,
                        col, pkn, pks, chunk_rows, shear, phalf, pfn, params, max_overlap_ratio, buf_f,
                        buf_t, status)
            grain_update(
                dt, gravity, x, v, omega, radius, mass, inertia, friction, fixed, kn_grain,
                ks_grain, force, torque, buf_f, buf_t, x_build, half_skin2, params,
                local_damping,
                plane_point, plane_normal, plane_friction, plane_active, plane_shear, plane_fn,
                cyl_center, cyl_radius, cyl_friction, cyl_active, cyl_shear, cyl_fn,
                f_ext, drag_model, fluid_u, fluid_n, rho_f, mu_f, drag_out, beta_out, status,
            )
        else:
            pair_forces_serial(dt, x, v, omega, radius, mass, friction,
                               row_ptr, col, pkn, pks, chunk_rows, shear, phalf, pfn, params,
                               max_overlap_ratio, buf_f, buf_t, status)
            grain_update_serial(
                dt, gravity, x, v, omega, radius, mass, inertia, friction, fixed, kn_grain,
                ks_grain, force, torque, buf_f, buf_t, x_build, half_skin2, params,
                local_damping,
                plane_point, plane_normal, plane_friction, plane_active, plane_shear, plane_fn,
                cyl_center, cyl_radius, cyl_friction, cyl_active, cyl_shear, cyl_fn,
                f_ext, drag_model, fluid_u, fluid_n, rho_f, mu_f, drag_out, beta_out, status,
            )
        if status[STATUS_BLOWUP] != BLOWUP_NONE or status[STATUS_REBUILD] != 0:
            return step + 1
    return nsteps


@njit(parallel=True, cache=True)
def list_stiffness(params, radius, kn_grain, ks_grain, first, col):
    """Normal and shear stiffness [N m-1] of every listed pair (radii never change,
    so this is done once per list build instead of once per contact and step)."""
    npairs = col.shape[0]
    pkn = np.empty(npairs)
    pks = np.empty(npairs)
    for p in prange(npairs):
        i = first[p]
        j = col[p]
        kn, ks = pair_stiffness(params, radius[i], radius[j], kn_grain[i], kn_grain[j],
                                ks_grain[i], ks_grain[j])
        pkn[p] = kn
        pks[p] = ks
    return pkn, pks


list_stiffness_serial = serial_twin(list_stiffness, "list_stiffness_serial")


@njit(cache=True)
def wall_stiffness_array(params, radius, kn_grain, ks_grain):
    """Ball-wall (k_n, k_s) [N m-1] of each grain, as arrays."""
    kn = np.empty(radius.shape[0])
    ks = np.empty(radius.shape[0])
    for i in range(radius.shape[0]):
        kn[i], ks[i] = wall_stiffness(params, radius[i], kn_grain[i], ks_grain[i])
    return kn, ks


@njit(cache=True)
def contact_stiffness_sums(radius, kn_grain, ks_grain, first, col, phalf, params, plane_fn,
                           cyl_fn):
    """Per grain: sums of k_n and k_s over its active contacts (pairs and walls) [N m-1].

    ``first[p], col[p]`` are the members of pair p. Used by the critical
    time-step check.
    """
    n = radius.shape[0]
    kn_sum = np.zeros(n)
    ks_sum = np.zeros(n)
    for p in range(col.shape[0]):
        if phalf[p] > 0.0:
            i = first[p]
            j = col[p]
            kn, ks = pair_stiffness(params, radius[i], radius[j], kn_grain[i], kn_grain[j],
                                    ks_grain[i], ks_grain[j])
            kn_sum[i] += kn
            kn_sum[j] += kn
            ks_sum[i] += ks
            ks_sum[j] += ks
    for i in range(n):
        nw = 0
        for w in range(plane_fn.shape[0]):
            if plane_fn[w, i] > 0.0:
                nw += 1
        for w in range(cyl_fn.shape[0]):
            if cyl_fn[w, i] > 0.0:
                nw += 1
        if nw > 0:
            kn, ks = wall_stiffness(params, radius[i], kn_grain[i], ks_grain[i])
            kn_sum[i] += nw * kn
            ks_sum[i] += nw * ks
    return kn_sum, ks_sum
