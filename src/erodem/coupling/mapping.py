r"""Grain <-> fluid-cell mapping: porosity, interpolation to grains, scatter to cells.

Every grain gets a small list of the cells it touches and a weight per cell
(:func:`grain_cell_weights`); the same weights are used for

* the cell solid volume and porosity (:func:`cell_porosity`),
* interpolating cell fields (u, grad p', n) to the grains (:func:`interpolate_to_grains`),
* scattering per-grain quantities (drag force, drag coefficient, velocity) back to the cells
  (:func:`scatter_to_cells`, :func:`cell_drag_coefficient`),

so the drag on the grains and its reaction on the fluid balance exactly:
``sum_cells F_cell = sum_grains f_d`` (weights of a grain sum to 1).

Three methods (SPEC section 3; docs/fluid.md section 3 compares them):

``"exact"`` (default)
    A grain's weight in a cell is the volume of its sphere inside the cell's box, exactly
    (:mod:`erodem.coupling.intersection`), for any ratio of grain to cell size; the part of a
    grain that crosses the container wall (its contact overlap) is removed from the cells
    (sub-sampled, see :data:`WALL_CLIP_FRACTION`), so a wall-cut cell holds only solid inside
    the cylinder. This is the only method whose cell porosity stays physical when grains are
    larger than cells (the seed's 7.5 mm grains in 5 mm cells).
``"centroid"``
    A grain counts wholly in the cell holding its centre.
``"polyhedron"``
    A grain of radius r is the cube of edge ``2 r`` round its centre; its weight in a cell is
    the cube's volume overlap with the cell, a product of three 1-D overlap fractions. A grain
    spans up to ``ceil(2 r / h) + 1`` cells per axis (3 for a 7.5 mm grain in 5 mm cells).

Boundary rules (exact and polyhedron): the part of a sphere (cube) below the grid bottom or
outside the grid's x-y square is clipped off (the grain itself is inside the container: only
its overlap, or its cube, pokes out), and the part in inactive cells (outside the cylinder)
is dropped; the weights are renormalised to sum to 1. The part above the grid top is *not*
counted in the porosity: ``grid_fraction`` (the fraction of the clipped sphere or cube below
the top) scales the grain's solid volume, so porosity changes continuously as a grain leaves
through the outlet. A grain wholly above the top has no cells (it is being removed as eroded). A grain whose centre is below the
grid bottom, outside the grid square, or (centroid) in an inactive cell is an error.

Periodic cell (``grid.periodic``, docs/fluid.md section 10): no x-y clipping and no wall. A
grain's centre is wrapped into the cell (it may stand up to half a skin outside between the
DEM's neighbour-list rebuilds; the caller's positions are not changed), the block of cells its
sphere (cube) covers is taken across the periodic faces and each block cell maps to its image
cell modulo ``nx``, ``ny`` (cells a block wider than the axis meets twice are merged into one
entry), so a grain straddling a face gives its volume to the cells on both sides and the
weights still sum to 1. Interpolation and scatter use these weights unchanged. In z the rules
are the cylinder's.

Cell arrays are flat C-order indices ``(i * ny + j) * nz + k`` of ``(nx, ny, nz)`` arrays.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit, prange

from erodem.coupling.intersection import cap_volume, cumulative_volume
from erodem.fluid.grid import FluidGrid

#: Smallest porosity a cell may take [-]. The centroid method puts a whole 7.5 mm grain
#: (221 mm^3) into one 5 mm cell (125 mm^3), giving n <= 0; the fluid solver needs n > 0 (the
#: drag resistance beta / n^2 and the face mobility blow up as n -> 0). 0.05 is well below any
#: packing of spheres (random close packing n ~ 0.36, binary mixtures ~ 0.2), so it only
#: catches the representation error of grains larger than a cell.
POROSITY_FLOOR = 0.05

#: Porosity mapping methods.
METHODS = ("exact", "polyhedron", "centroid")

#: Relative-velocity magnitude [m s-1] below which a grain's drag coefficient is taken from
#: ``fallback`` in :func:`drag_coefficient_from_force` (|f| / |u - v| is 0/0 there).
RELATIVE_VELOCITY_FLOOR_M_S = 1.0e-12

#: ``"exact"`` method: a grain that crosses the container wall (by its contact overlap) has
#: the part outside the cylinder removed from its cells when that part exceeds this fraction
#: of its volume (plane-cap estimate ``delta^2 (3 r - delta) / (4 r^3)``; 1e-6 is an overlap
#: of 1.2e-3 r). Below it the error is at most this fraction of one grain.
WALL_CLIP_FRACTION = 1.0e-6

#: Lattice points per axis used to sub-sample the part of a wall-crossing grain outside the
#: cylinder (``"exact"`` method). 24^3 points, ~7,200 inside the ball: the outside part is
#: resolved to ~1 % of the ball volume for a grain half across the wall.
WALL_CLIP_SAMPLES = 24


class PorosityClampWarning(RuntimeWarning):
    """Some cells had a computed porosity below the floor and were clamped."""


@dataclass(frozen=True)
class GrainCellWeights:
    """Cells each grain touches, with weights summing to 1.

    Attributes
    ----------
    cell_index : ndarray of int64, (n_grains, K)
        Flat cell indices; entries at and beyond ``count[i]`` are -1.
    weight : ndarray of float64, (n_grains, K)
        Weights [-]; ``weight[i, :count[i]].sum() == 1`` for grains touching the grid.
    count : ndarray of int64, (n_grains,)
        Number of cells per grain (0 for grains wholly above the grid).
    grid_fraction : ndarray of float64, (n_grains,)
        Fraction [-] of the grain's volume counted in the grid (1 below the outlet, between 0
        and 1 for a polyhedron crossing the outlet, 0 above it).
    grid_shape : tuple of int
        ``(nx, ny, nz)`` of the grid the weights refer to.
    """

    cell_index: np.ndarray
    weight: np.ndarray
    count: np.ndarray
    grid_fraction: np.ndarray
    grid_shape: tuple[int, int, int]

    @property
    def n_grains(self) -> int:
        return self.cell_index.shape[0]

    @property
    def n_cells(self) -> int:
        nx, ny, nz = self.grid_shape
        return nx * ny * nz


def cells_per_axis(max_radius: float, cell_size: float) -> int:
    """Most cells an interval of length ``2 r`` overlaps: ``ceil(2 r / h) + 1``."""
    return int(math.ceil(2.0 * max_radius / cell_size)) + 1


# ----------------------------------------------------------------------------- kernels
#: :func:`_grain_block` outcomes.
_BLOCK_OK = 0
_BLOCK_BELOW = 1
_BLOCK_OUTSIDE = 2
_BLOCK_ABOVE = 3


@njit(inline="always", cache=True)
def _grain_block(x, y, z, r, x0, y0, z0, h, nx, ny, nz):
    """The grain's extent ``[c - r, c + r]`` clipped to the grid, and the cell index ranges it spans.

    Returns ``(outcome, xl, xh, yl, yh, zl, zh, ia0, ia1, ib0, ib1, ic0, ic1)``; the outcome is
    ``_BLOCK_BELOW`` for a centre below the grid bottom, ``_BLOCK_OUTSIDE`` for one outside the
    grid's x-y square, ``_BLOCK_ABOVE`` for a grain wholly above the top (being removed).
    """
    x_hi_grid = x0 + nx * h
    y_hi_grid = y0 + ny * h
    z_top = z0 + nz * h
    zl = max(z - r, z0)
    zh = min(z + r, z_top)
    xl = max(x - r, x0)
    xh = min(x + r, x_hi_grid)
    yl = max(y - r, y0)
    yh = min(y + r, y_hi_grid)
    outcome = _BLOCK_OK
    if z < z0:
        outcome = _BLOCK_BELOW
    elif x < x0 or x >= x_hi_grid or y < y0 or y >= y_hi_grid:
        outcome = _BLOCK_OUTSIDE
    elif zl >= z_top:
        outcome = _BLOCK_ABOVE
    ia0 = int(math.floor((xl - x0) / h))
    ia1 = min(nx - 1, int(math.floor((xh - x0) / h)))
    ib0 = int(math.floor((yl - y0) / h))
    ib1 = min(ny - 1, int(math.floor((yh - y0) / h)))
    ic0 = int(math.floor((zl - z0) / h))
    ic1 = min(nz - 1, int(math.floor((zh - z0) / h)))
    return outcome, xl, xh, yl, yh, zl, zh, ia0, ia1, ib0, ib1, ic0, ic1


@njit(inline="always", cache=True)
def _clear_grain(g, cell_index, weight, count, grid_fraction):
    """No cells for grain ``g`` (the start of every weight kernel's grain)."""
    for q in range(cell_index.shape[1]):
        cell_index[g, q] = -1
        weight[g, q] = 0.0
    count[g] = 0
    grid_fraction[g] = 0.0


@njit(inline="always", cache=True)
def _block_nodes(lo, h, i0, n, clip_lo, clip_hi):
    """The n + 1 cell-boundary planes [m] of the block of n cells from cell ``i0`` on (the
    grid starts at ``lo``, cells ``h`` wide), its two ends clipped to ``clip_lo`` and
    ``clip_hi`` (the ball and the grid)."""
    nodes = np.empty(n + 1)
    for a in range(n + 1):
        nodes[a] = lo + (i0 + a) * h
    nodes[0] = clip_lo
    nodes[n] = clip_hi
    return nodes


@njit(inline="always", cache=True)
def _finish_grain(g, m, total, fraction, cell_index, weight, count, grid_fraction):
    """Close grain ``g``'s ``m`` entries: its weights divided by their ``total``, its count and
    ``grid_fraction[g] = fraction``. A grain with no weight (``m == 0`` or ``total <= 0``: no
    volume in an active cell below the top) gets no cells; returns False for it."""
    if m == 0 or total <= 0.0:
        for q in range(m):
            cell_index[g, q] = -1
            weight[g, q] = 0.0
        return False
    for q in range(m):
        weight[g, q] /= total
    count[g] = m
    grid_fraction[g] = fraction
    return True


@njit(inline="always", cache=True)
def _periodic_block(x, y, z, r, x0, y0, z0, h, nz, width, depth):
    """The ball's block on the periodic grid: the centre wrapped into the cell (``x``, ``y``
    returned wrapped), its extent clipped only in z, and the cell index ranges in unwrapped
    index space. Returns ``(x, y, xl, xh, yl, yh, zl, zh, ia0, ia1, ib0, ib1, ic0, ic1)``;
    the caller has checked that the centre is above the bottom and the ball below the top."""
    zl = max(z - r, z0)
    zh = min(z + r, z0 + nz * h)
    x = _wrap_into(x, x0, width)
    y = _wrap_into(y, y0, depth)
    xl, xh, yl, yh = x - r, x + r, y - r, y + r
    ia0 = int(math.floor((xl - x0) / h))
    ia1 = int(math.floor((xh - x0) / h))
    ib0 = int(math.floor((yl - y0) / h))
    ib1 = int(math.floor((yh - y0) / h))
    ic0 = int(math.floor((zl - z0) / h))
    ic1 = min(nz - 1, int(math.floor((zh - z0) / h)))
    return x, y, xl, xh, yl, yh, zl, zh, ia0, ia1, ib0, ib1, ic0, ic1


@njit(cache=True, parallel=True)
def _polyhedron_weights(
    pos, radius, x0, y0, z0, h, nx, ny, nz, active, cell_index, weight, count, grid_fraction
):
    """Cube-overlap weights (see module docstring). Returns (n_below, n_outside, n_overflow)."""
    n = pos.shape[0]
    kmax = cell_index.shape[1]
    n_below = 0
    n_outside = 0
    n_overflow = 0
    for g in prange(n):
        _clear_grain(g, cell_index, weight, count, grid_fraction)
        x, y, z, r = pos[g, 0], pos[g, 1], pos[g, 2], radius[g]
        outcome, xl, xh, yl, yh, zl, zh, ia0, ia1, ib0, ib1, ic0, ic1 = _grain_block(
            x, y, z, r, x0, y0, z0, h, nx, ny, nz
        )
        if outcome != _BLOCK_OK:
            n_below += outcome == _BLOCK_BELOW
            n_outside += outcome == _BLOCK_OUTSIDE
            continue
        zh_cube = z + r
        lx = xh - xl
        ly = yh - yl
        lz = zh - zl
        m = 0
        total = 0.0
        overflow = False
        for a in range(ia0, ia1 + 1):
            wx = (min(xh, x0 + (a + 1) * h) - max(xl, x0 + a * h)) / lx
            if wx <= 0.0:
                continue
            for b in range(ib0, ib1 + 1):
                wy = (min(yh, y0 + (b + 1) * h) - max(yl, y0 + b * h)) / ly
                if wy <= 0.0:
                    continue
                for c in range(ic0, ic1 + 1):
                    wz = (min(zh, z0 + (c + 1) * h) - max(zl, z0 + c * h)) / lz
                    if wz <= 0.0:
                        continue
                    cell = (a * ny + b) * nz + c
                    if not active[cell]:
                        continue
                    if m >= kmax:
                        overflow = True
                        break
                    w = wx * wy * wz
                    cell_index[g, m] = cell
                    weight[g, m] = w
                    total += w
                    m += 1
        if overflow:
            n_overflow += 1
            continue
        if not _finish_grain(g, m, total, lz / (zh_cube - zl), cell_index, weight, count, grid_fraction):
            n_outside += 1
    return n_below, n_outside, n_overflow


@njit(cache=True)
def _outside_cylinder_volume(x, y, z, r, x_nodes, y_nodes, z_nodes, cx, cy, big_r, samples, out):
    """Sub-sampled volume [m^3] of the ball outside the cylinder, per cell of the ball's block.

    ``samples`` points per axis on a cell-centred lattice over the ball's bounding cube; each
    lattice point inside the ball adds its share of the ball volume, times the fraction of a
    lattice spacing by which it lies past the wall (0 at half a spacing inside, 1 at half a
    spacing outside: continuous in the grain's position), to the cell of ``out`` (local
    indices along the node lists, absolute coordinates) that holds it.
    """
    na = x_nodes.shape[0] - 1
    nb = y_nodes.shape[0] - 1
    nc = z_nodes.shape[0] - 1
    for a in range(na):
        for b in range(nb):
            for c in range(nc):
                out[a, b, c] = 0.0
    step = 2.0 * r / samples
    inside_count = 0
    rr = r * r
    for i in range(samples):
        px = -r + (i + 0.5) * step
        for j in range(samples):
            py = -r + (j + 0.5) * step
            for k in range(samples):
                pz = -r + (k + 0.5) * step
                if px * px + py * py + pz * pz >= rr:
                    continue
                inside_count += 1
                qx = x + px - cx
                qy = y + py - cy
                # anti-aliased: a point counts outside by its distance past the wall over one
                # lattice spacing, so the removed volume changes continuously as the grain
                # slides along the wall (a hard in/out test jumps by one point's volume, and
                # the water's inertia turns such jumps in dn/dt into pressure pulses)
                past = (math.sqrt(qx * qx + qy * qy) - big_r) / step + 0.5
                if past <= 0.0:
                    continue
                share = min(past, 1.0)
                if not (x_nodes[0] <= x + px < x_nodes[na] and y_nodes[0] <= y + py < y_nodes[nb]
                        and z_nodes[0] <= z + pz < z_nodes[nc]):
                    continue  # already clipped off with the grid
                a = 0
                while a < na - 1 and x + px >= x_nodes[a + 1]:
                    a += 1
                b = 0
                while b < nb - 1 and y + py >= y_nodes[b + 1]:
                    b += 1
                c = 0
                while c < nc - 1 and z + pz >= z_nodes[c + 1]:
                    c += 1
                out[a, b, c] += share
    if inside_count == 0:
        return
    dv = (4.0 / 3.0) * math.pi * r * r * r / inside_count
    for a in range(na):
        for b in range(nb):
            for c in range(nc):
                out[a, b, c] *= dv


@njit(cache=True, parallel=True)
def _sphere_weights(
    pos, radius, x0, y0, z0, h, nx, ny, nz, active, cx, cy, big_r, cell_index, weight, count,
    grid_fraction,
):  # fmt: skip
    """Exact sphere-cell volume weights (module docstring). Returns (n_below, n_outside, n_overflow)."""
    n = pos.shape[0]
    kmax = cell_index.shape[1]
    z_top = z0 + nz * h
    n_below = 0
    n_outside = 0
    n_overflow = 0
    for g in prange(n):
        _clear_grain(g, cell_index, weight, count, grid_fraction)
        x, y, z, r = pos[g, 0], pos[g, 1], pos[g, 2], radius[g]
        outcome, xl, xh, yl, yh, zl, zh, ia0, ia1, ib0, ib1, ic0, ic1 = _grain_block(
            x, y, z, r, x0, y0, z0, h, nx, ny, nz
        )
        if outcome != _BLOCK_OK:
            n_below += outcome == _BLOCK_BELOW
            n_outside += outcome == _BLOCK_OUTSIDE
            continue
        # part of the ball above the bottom, and the fraction of it below the top
        above_bottom = cap_volume(z0 - z, r)
        grid_fraction_g = 1.0 - cap_volume(z_top - z, r) / above_bottom
        na = ia1 - ia0 + 1
        nb = ib1 - ib0 + 1
        nc = ic1 - ic0 + 1
        if na * nb * nc > kmax:
            n_overflow += 1
            continue
        if na == 1 and nb == 1 and nc == 1:
            cell = (ia0 * ny + ib0) * nz + ic0
            if not active[cell]:
                n_outside += 1
                continue
            cell_index[g, 0] = cell
            weight[g, 0] = 1.0
            count[g] = 1
            grid_fraction[g] = grid_fraction_g
            continue
        # cell-boundary planes across the ball (ends clipped to the ball and the grid)
        x_nodes = _block_nodes(x0, h, ia0, na, xl, xh)
        y_nodes = _block_nodes(y0, h, ib0, nb, yl, yh)
        z_nodes = _block_nodes(z0, h, ic0, nc, zl, zh)
        vol = np.empty((na, nb, nc))
        _ball_block_volumes(x, y, z, r, x_nodes, y_nodes, z_nodes, vol)
        # the part of a ball that crosses the container wall lies outside every cell's
        # water volume: sub-sample it away where it is not negligible
        dxy = math.sqrt((x - cx) * (x - cx) + (y - cy) * (y - cy))
        depth = dxy + r - big_r
        if depth > 0.0 and 0.25 * depth * depth * (3.0 * r - depth) / (r * r * r) > WALL_CLIP_FRACTION:
            outside = np.empty((na, nb, nc))
            _outside_cylinder_volume(
                x, y, z, r, x_nodes, y_nodes, z_nodes, cx, cy, big_r, WALL_CLIP_SAMPLES, outside
            )
            for a in range(na):
                for b in range(nb):
                    for c in range(nc):
                        vol[a, b, c] = max(vol[a, b, c] - outside[a, b, c], 0.0)
        m = 0
        total = 0.0
        for a in range(na):
            for b in range(nb):
                for c in range(nc):
                    v = vol[a, b, c]
                    if v <= 0.0:
                        continue
                    cell = ((ia0 + a) * ny + (ib0 + b)) * nz + (ic0 + c)
                    if not active[cell]:
                        continue
                    cell_index[g, m] = cell
                    weight[g, m] = v
                    total += v
                    m += 1
        if not _finish_grain(g, m, total, grid_fraction_g, cell_index, weight, count, grid_fraction):
            n_outside += 1
    return n_below, n_outside, n_overflow


@njit(cache=True, parallel=True)
def _centroid_weights(pos, x0, y0, z0, h, nx, ny, nz, active, cell_index, weight, count, grid_fraction):
    """Whole grain in the cell holding its centre. Returns (n_below, n_outside, 0)."""
    n = pos.shape[0]
    z_top = z0 + nz * h
    n_below = 0
    n_outside = 0
    for g in prange(n):
        cell_index[g, 0] = -1
        weight[g, 0] = 0.0
        count[g] = 0
        grid_fraction[g] = 0.0
        z = pos[g, 2]
        if z < z0:
            n_below += 1
            continue
        if z >= z_top:
            continue
        a = int(math.floor((pos[g, 0] - x0) / h))
        b = int(math.floor((pos[g, 1] - y0) / h))
        c = min(nz - 1, int(math.floor((z - z0) / h)))
        if a < 0 or a >= nx or b < 0 or b >= ny:
            n_outside += 1
            continue
        cell = (a * ny + b) * nz + c
        if not active[cell]:
            n_outside += 1
            continue
        cell_index[g, 0] = cell
        weight[g, 0] = 1.0
        count[g] = 1
        grid_fraction[g] = 1.0
    return n_below, n_outside, 0


# ----------------------------------------------------------------------------- periodic cell
@njit(inline="always", cache=True)
def _wrap_into(x, lo, length):
    """``x`` [m] taken into the period ``[lo, lo + length)`` (a grain centre up to half a skin
    outside, or any number of periods away); round-off may leave it at ``lo + length``, which
    the callers' index wrap (:func:`_wrap_index`) takes to cell 0."""
    return x - length * math.floor((x - lo) / length)


@njit(inline="always", cache=True)
def _wrap_index(a, n):
    """Cell index ``a`` of an unwrapped block taken modulo ``n`` into ``[0, n)``."""
    a = a % n
    return a + n if a < 0 else a


@njit(inline="always", cache=True)
def _add_cell(g, cell, w, m, merge, cell_index, weight):
    """Add weight ``w`` of grain ``g`` to ``cell``: a new entry ``m`` (returns ``m + 1``), or,
    with ``merge`` (a block wider than the axis, whose wrapped cells repeat), onto the entry
    already holding ``cell`` (returns ``m``)."""
    if merge:
        for q in range(m):
            if cell_index[g, q] == cell:
                weight[g, q] += w
                return m
    cell_index[g, m] = cell
    weight[g, m] = w
    return m + 1


@njit(cache=True, parallel=True)
def _sphere_weights_periodic(
    pos, radius, x0, y0, z0, h, nx, ny, nz, width, depth, cell_index, weight, count, grid_fraction
):  # fmt: skip
    """Exact sphere-cell volume weights on the periodic grid (docs/fluid.md section 10).

    The centre is wrapped into the cell, the block of cells the ball covers is taken in
    unwrapped index space (no x-y clipping: a ball crossing a periodic face lies partly in
    the first and partly in the last column), and each block cell maps to cell
    ``(a mod nx, b mod ny, c)``. In z the grain is clipped at the bottom and counted below the
    top as in the cylinder. There is no wall and every cell is active. Returns
    ``(n_below, 0, n_overflow)``.
    """
    n = pos.shape[0]
    kmax = cell_index.shape[1]
    z_top = z0 + nz * h
    n_below = 0
    n_overflow = 0
    for g in prange(n):
        _clear_grain(g, cell_index, weight, count, grid_fraction)
        z, r = pos[g, 2], radius[g]
        if z < z0:
            n_below += 1
            continue
        if max(z - r, z0) >= z_top:
            continue  # wholly above the top: being removed
        x, y, xl, xh, yl, yh, zl, zh, ia0, ia1, ib0, ib1, ic0, ic1 = _periodic_block(
            pos[g, 0], pos[g, 1], z, r, x0, y0, z0, h, nz, width, depth)
        above_bottom = cap_volume(z0 - z, r)
        grid_fraction_g = 1.0 - cap_volume(z_top - z, r) / above_bottom
        na = ia1 - ia0 + 1
        nb = ib1 - ib0 + 1
        nc = ic1 - ic0 + 1
        if na * nb * nc > kmax:
            n_overflow += 1
            continue
        merge = na > nx or nb > ny
        x_nodes = _block_nodes(x0, h, ia0, na, xl, xh)
        y_nodes = _block_nodes(y0, h, ib0, nb, yl, yh)
        z_nodes = _block_nodes(z0, h, ic0, nc, zl, zh)
        vol = np.empty((na, nb, nc))
        _ball_block_volumes(x, y, z, r, x_nodes, y_nodes, z_nodes, vol)
        m = 0
        total = 0.0
        for a in range(na):
            i = _wrap_index(ia0 + a, nx)
            for b in range(nb):
                j = _wrap_index(ib0 + b, ny)
                for c in range(nc):
                    v = vol[a, b, c]
                    if v <= 0.0:
                        continue
                    m = _add_cell(g, (i * ny + j) * nz + ic0 + c, v, m, merge, cell_index, weight)
                    total += v
        # none where no volume lies below the top (round-off at the outlet)
        _finish_grain(g, m, total, grid_fraction_g, cell_index, weight, count, grid_fraction)
    return n_below, 0, n_overflow


@njit(cache=True, parallel=True)
def _polyhedron_weights_periodic(
    pos, radius, x0, y0, z0, h, nx, ny, nz, width, depth, cell_index, weight, count, grid_fraction
):  # fmt: skip
    """Cube-overlap weights on the periodic grid: the cube of edge ``2 r`` is clipped only in z
    and its block wraps as in :func:`_sphere_weights_periodic`. Returns
    ``(n_below, 0, n_overflow)``."""
    n = pos.shape[0]
    kmax = cell_index.shape[1]
    z_top = z0 + nz * h
    n_below = 0
    n_overflow = 0
    for g in prange(n):
        _clear_grain(g, cell_index, weight, count, grid_fraction)
        z, r = pos[g, 2], radius[g]
        if z < z0:
            n_below += 1
            continue
        if max(z - r, z0) >= z_top:
            continue
        x, y, xl, xh, yl, yh, zl, zh, ia0, ia1, ib0, ib1, ic0, ic1 = _periodic_block(
            pos[g, 0], pos[g, 1], z, r, x0, y0, z0, h, nz, width, depth)
        merge = ia1 - ia0 + 1 > nx or ib1 - ib0 + 1 > ny
        lx = xh - xl
        ly = yh - yl
        lz = zh - zl
        m = 0
        total = 0.0
        overflow = False
        for a in range(ia0, ia1 + 1):
            wx = (min(xh, x0 + (a + 1) * h) - max(xl, x0 + a * h)) / lx
            if wx <= 0.0:
                continue
            i = _wrap_index(a, nx)
            for b in range(ib0, ib1 + 1):
                wy = (min(yh, y0 + (b + 1) * h) - max(yl, y0 + b * h)) / ly
                if wy <= 0.0:
                    continue
                j = _wrap_index(b, ny)
                for c in range(ic0, ic1 + 1):
                    wz = (min(zh, z0 + (c + 1) * h) - max(zl, z0 + c * h)) / lz
                    if wz <= 0.0:
                        continue
                    if m >= kmax:
                        overflow = True
                        break
                    w = wx * wy * wz
                    m = _add_cell(g, (i * ny + j) * nz + c, w, m, merge, cell_index, weight)
                    total += w
        if overflow:
            n_overflow += 1
            _finish_grain(g, m, 0.0, 0.0, cell_index, weight, count, grid_fraction)  # no cells
            continue
        _finish_grain(g, m, total, lz / (z + r - zl), cell_index, weight, count, grid_fraction)
    return n_below, 0, n_overflow


@njit(cache=True, parallel=True)
def _centroid_weights_periodic(pos, x0, y0, z0, h, nx, ny, nz, width, depth, cell_index, weight, count,
                               grid_fraction):  # fmt: skip
    """Whole grain in the cell holding its (wrapped) centre. Returns (n_below, 0, 0)."""
    n = pos.shape[0]
    z_top = z0 + nz * h
    n_below = 0
    for g in prange(n):
        cell_index[g, 0] = -1
        weight[g, 0] = 0.0
        count[g] = 0
        grid_fraction[g] = 0.0
        z = pos[g, 2]
        if z < z0:
            n_below += 1
            continue
        if z >= z_top:
            continue
        a = _wrap_index(int(math.floor((_wrap_into(pos[g, 0], x0, width) - x0) / h)), nx)
        b = _wrap_index(int(math.floor((_wrap_into(pos[g, 1], y0, depth) - y0) / h)), ny)
        c = min(nz - 1, int(math.floor((z - z0) / h)))
        cell_index[g, 0] = (a * ny + b) * nz + c
        weight[g, 0] = 1.0
        count[g] = 1
        grid_fraction[g] = 1.0
    return n_below, 0, 0


@njit(cache=True)
def _ball_block_volumes(x, y, z, r, x_nodes, y_nodes, z_nodes, vol):
    """Volume [m^3] of the ball (centre ``x, y, z``, radius ``r``) in each box of the block
    spanned by the node lists (absolute coordinates), by inclusion-exclusion of the cumulative
    volume at the shared corners (:func:`~erodem.coupling.intersection.cumulative_volume`).
    Writes ``vol`` (na, nb, nc)."""
    na = x_nodes.shape[0] - 1
    nb = y_nodes.shape[0] - 1
    nc = z_nodes.shape[0] - 1
    cum = np.empty((na + 1, nb + 1, nc + 1))
    for a in range(na + 1):
        for b in range(nb + 1):
            for c in range(nc + 1):
                cum[a, b, c] = cumulative_volume(x_nodes[a] - x, y_nodes[b] - y, z_nodes[c] - z, r)
    for a in range(na):
        for b in range(nb):
            for c in range(nc):
                vol[a, b, c] = (
                    cum[a + 1, b + 1, c + 1] - cum[a, b + 1, c + 1] - cum[a + 1, b, c + 1]
                    - cum[a + 1, b + 1, c] + cum[a, b, c + 1] + cum[a, b + 1, c]
                    + cum[a + 1, b, c] - cum[a, b, c]
                )  # fmt: skip


@njit(cache=True, parallel=True)
def _scatter(cell_index, weight, count, values, n_cells, n_threads):
    """``out[c, :] = sum_g sum_q [cell_index[g, q] == c] weight[g, q] values[g, :]``.

    Each thread sums a contiguous block of grains into its own partial grid; the partial
    grids are then added in thread order (deterministic for a given thread count).
    """
    n = cell_index.shape[0]
    m = values.shape[1]
    partial = np.zeros((n_threads, n_cells, m))
    block = (n + n_threads - 1) // n_threads
    for t in prange(n_threads):
        lo = t * block
        hi = min(n, lo + block)
        for g in range(lo, hi):
            for q in range(count[g]):
                c = cell_index[g, q]
                w = weight[g, q]
                for a in range(m):
                    partial[t, c, a] += w * values[g, a]
    out = np.zeros((n_cells, m))
    for t in range(n_threads):
        for c in range(n_cells):
            for a in range(m):
                out[c, a] += partial[t, c, a]
    return out


@njit(cache=True, parallel=True)
def _scatter_drag_moments(cell_index, weight, count, beta, velocity, volume, n_cells, n_threads):
    """Per cell ``[sum w beta, sum w beta v (3), sum w V, sum w V v (3)]``, shape (n_cells, 8).

    Same blocking and per-thread partial grids as :func:`_scatter`, without building an
    (n, 8) input array first.
    """
    n = cell_index.shape[0]
    partial = np.zeros((n_threads, n_cells, 8))
    block = (n + n_threads - 1) // n_threads
    for t in prange(n_threads):
        lo = t * block
        hi = min(n, lo + block)
        for g in range(lo, hi):
            wb = beta[g]
            wv = volume[g]
            for q in range(count[g]):
                c = cell_index[g, q]
                w = weight[g, q]
                partial[t, c, 0] += w * wb
                partial[t, c, 4] += w * wv
                for a in range(3):
                    partial[t, c, 1 + a] += w * wb * velocity[g, a]
                    partial[t, c, 5 + a] += w * wv * velocity[g, a]
    out = np.zeros((n_cells, 8))
    for t in range(n_threads):
        for c in range(n_cells):
            for a in range(8):
                out[c, a] += partial[t, c, a]
    return out


@njit(cache=True, parallel=True)
def _interpolate(cell_index, weight, count, field):
    """``out[g, :] = sum_q weight[g, q] field[cell_index[g, q], :]`` (0 for grains without cells)."""
    n = cell_index.shape[0]
    m = field.shape[1]
    out = np.zeros((n, m))
    for g in prange(n):
        for q in range(count[g]):
            c = cell_index[g, q]
            w = weight[g, q]
            for a in range(m):
                out[g, a] += w * field[c, a]
    return out


@njit(cache=True)
def _porosity_from_solid(solid, inside_volume, active, floor, porosity):
    """``n = 1 - solid / V_inside`` in active cells, clamped at ``floor``; inactive cells 1.

    Returns the number of clamped cells.
    """
    clamped = 0
    for c in range(solid.shape[0]):
        if not active[c]:
            porosity[c] = 1.0
            continue
        n = 1.0 - solid[c] / inside_volume[c]
        if n < floor:
            n = floor
            clamped += 1
        porosity[c] = n
    return clamped


# ----------------------------------------------------------------------------- public API
def sphere_volume(radius: np.ndarray) -> np.ndarray:
    """Sphere volumes ``4/3 pi r^3`` [m3] of radii (n,) [m]."""
    r = np.asarray(radius, dtype=np.float64)
    return (4.0 / 3.0) * math.pi * r**3


def grain_cell_weights(
    grid: FluidGrid,
    positions: np.ndarray,
    radii: np.ndarray,
    method: str = "exact",
    max_cells: int | None = None,
    out: GrainCellWeights | None = None,
) -> GrainCellWeights:
    """Cells each grain touches and their weights (see module docstring).

    Parameters
    ----------
    grid : FluidGrid
        The fluid grid.
    positions : ndarray, (n, 3)
        Grain centres [m].
    radii : ndarray, (n,)
        Grain radii [m] (> 0).
    method : {"exact", "polyhedron", "centroid"}
        Porosity method.
    max_cells : int, optional
        Capacity K per grain. Default: ``cells_per_axis(max r, h) ** 3`` (exact, polyhedron), 1
        (centroid).
    out : GrainCellWeights, optional
        Weights from an earlier call to overwrite in place when they have the same grain
        count and capacity (saves allocating ~2 x 13 MB for 60k grains x 27 cells, which
        costs more than the kernel itself). ``out`` is invalid afterwards: use the result.

    Returns
    -------
    GrainCellWeights

    Raises
    ------
    ValueError
        For grains below the grid, outside its x-y square or wholly in inactive cells, or if
        a grain touches more than ``max_cells`` cells.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    r = np.ascontiguousarray(radii, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3 or r.shape != (pos.shape[0],):
        raise ValueError(f"positions must be (n, 3) and radii (n,), got {pos.shape} and {r.shape}")
    n = pos.shape[0]
    if n and not np.all(r > 0.0):
        raise ValueError("radii must be > 0")
    if max_cells is None:
        if method == "centroid":
            max_cells = 1
        else:
            max_cells = cells_per_axis(float(r.max()) if n else 0.0, grid.cell_size) ** 3
    if out is not None and out.cell_index.shape == (n, max_cells):
        cell_index, weight, count, grid_fraction = out.cell_index, out.weight, out.count, out.grid_fraction
    else:
        cell_index = np.empty((n, max_cells), dtype=np.int64)
        weight = np.empty((n, max_cells))
        count = np.empty(n, dtype=np.int64)
        grid_fraction = np.empty(n)
    if grid.periodic is not None:
        below, outside, overflow = _periodic_weights(grid, pos, r, method, cell_index, weight, count,
                                                     grid_fraction)
        _raise_if_unmapped(grid, below, outside, overflow, max_cells)
        return GrainCellWeights(cell_index, weight, count, grid_fraction, grid.shape)
    active = np.ascontiguousarray(grid.active.ravel())
    common = (grid.x0, grid.y0, grid.z0, grid.cell_size, grid.nx, grid.ny, grid.nz, active)
    if method == "exact":
        below, outside, overflow = _sphere_weights(
            pos, r, *common, grid.center_x, grid.center_y, grid.radius, cell_index, weight, count,
            grid_fraction,
        )  # fmt: skip
    elif method == "polyhedron":
        below, outside, overflow = _polyhedron_weights(
            pos, r, *common, cell_index, weight, count, grid_fraction
        )
    else:
        below, outside, overflow = _centroid_weights(pos, *common, cell_index, weight, count, grid_fraction)
    _raise_if_unmapped(grid, below, outside, overflow, max_cells)
    return GrainCellWeights(cell_index, weight, count, grid_fraction, grid.shape)


def _periodic_weights(grid, pos, r, method, cell_index, weight, count, grid_fraction):
    """The periodic kernels (docs/fluid.md section 10): centres wrapped into the cell inside
    the kernels (``pos`` is not modified), blocks wrapped modulo ``nx``, ``ny``; no wall clip."""
    common = (grid.x0, grid.y0, grid.z0, grid.cell_size, grid.nx, grid.ny, grid.nz,
              float(grid.periodic.width), float(grid.periodic.depth))
    if method == "exact":
        return _sphere_weights_periodic(pos, r, *common, cell_index, weight, count, grid_fraction)
    if method == "polyhedron":
        return _polyhedron_weights_periodic(pos, r, *common, cell_index, weight, count, grid_fraction)
    return _centroid_weights_periodic(pos, *common, cell_index, weight, count, grid_fraction)


def _raise_if_unmapped(grid, below, outside, overflow, max_cells):
    if below or outside or overflow:
        raise ValueError(
            f"grain mapping failed: {below} grain(s) below the grid bottom z={grid.z0} m, "
            f"{outside} outside the container's cells, {overflow} touching more than "
            f"{max_cells} cells"
        )


def scatter_to_cells(weights: GrainCellWeights, values: np.ndarray, blocks: int | None = None) -> np.ndarray:
    """Sum per-grain values into cells with the mapping weights.

    Parameters
    ----------
    weights : GrainCellWeights
    values : ndarray, (n,) or (n, m)
        Per-grain quantity (e.g. a drag force [N], shape (n, 3)).
    blocks : int, optional
        Blocks of grains summed apart and then added in order (default: one per Numba
        thread). The sums' round-off depends on the block count, not on the threads that
        run the blocks, so a run fixes it (its DEM's chunk count) to give the same bits
        however many threads run them.

    Returns
    -------
    ndarray, (nx, ny, nz) or (nx, ny, nz, m)
        ``sum_g w_gc values_g`` per cell, same unit as ``values``.
    """
    v = np.asarray(values, dtype=np.float64)
    vector = v.ndim == 2
    v2 = np.ascontiguousarray(v if vector else v[:, None])
    if v2.shape[0] != weights.n_grains:
        raise ValueError(f"values must have {weights.n_grains} rows, got {v2.shape[0]}")
    out = _scatter(
        weights.cell_index, weights.weight, weights.count, v2, weights.n_cells,
        int(blocks or numba.get_num_threads()),
    )
    shape = weights.grid_shape + ((v2.shape[1],) if vector else ())
    return out.reshape(shape)


def interpolate_to_grains(weights: GrainCellWeights, field: np.ndarray) -> np.ndarray:
    """Cell field at the grains, ``sum_c w_gc field_c``.

    Parameters
    ----------
    weights : GrainCellWeights
    field : ndarray, (nx, ny, nz) or (nx, ny, nz, m)
        Cell field (e.g. velocity [m s-1], pressure gradient [Pa m-1], porosity [-]).

    Returns
    -------
    ndarray, (n,) or (n, m)
        Interpolated values (0 for grains with no cells, i.e. above the grid).
    """
    f = np.asarray(field, dtype=np.float64)
    nxyz = weights.grid_shape
    if f.shape[:3] != nxyz:
        raise ValueError(f"field must start with shape {nxyz}, got {f.shape}")
    vector = f.ndim == 4
    f2 = np.ascontiguousarray(f.reshape(weights.n_cells, -1))
    out = _interpolate(weights.cell_index, weights.weight, weights.count, f2)
    return out if vector else out[:, 0]


def cell_solid_volume(weights: GrainCellWeights, grain_volume: np.ndarray, blocks: int | None = None) -> np.ndarray:
    """Solid volume per cell ``sum_g w_gc f_g V_g`` [m3], (nx, ny, nz).

    ``f_g`` is ``weights.grid_fraction`` (the part of the grain below the outlet);
    ``blocks`` as in :func:`scatter_to_cells`.
    """
    vol = np.asarray(grain_volume, dtype=np.float64) * weights.grid_fraction
    return scatter_to_cells(weights, vol, blocks)


def cell_porosity(
    grid: FluidGrid,
    weights: GrainCellWeights,
    grain_volume: np.ndarray,
    floor: float = POROSITY_FLOOR,
    warn: bool = True,
    blocks: int | None = None,
) -> tuple[np.ndarray, int]:
    """Cell porosity ``n = 1 - V_solid / (inside_fraction h^3)``, clamped at ``floor``.

    Parameters
    ----------
    grid : FluidGrid
    weights : GrainCellWeights
    grain_volume : ndarray, (n,)
        Grain volumes [m3] (see :func:`sphere_volume`).
    floor : float
        Porosity floor [-] (default :data:`POROSITY_FLOOR`).
    warn : bool
        Emit a :class:`PorosityClampWarning` when cells were clamped (SPEC section 3).
    blocks : int, optional
        As in :func:`scatter_to_cells`.

    Returns
    -------
    porosity : ndarray, (nx, ny, nz)
        Porosity [-]; 1 in inactive cells.
    n_clamped : int
        Number of cells clamped at the floor.
    """
    solid = cell_solid_volume(weights, grain_volume, blocks).ravel()
    porosity = np.empty(grid.n_cells)
    clamped = _porosity_from_solid(
        solid, np.ascontiguousarray(grid.inside_volume.ravel()), np.ascontiguousarray(grid.active.ravel()),
        float(floor), porosity,
    )  # fmt: skip
    if clamped and warn:
        warnings.warn(
            f"{clamped} cell(s) had porosity below {floor} and were clamped (grains larger "
            "than a cell with the centroid method?)",
            PorosityClampWarning,
            stacklevel=2,
        )
    return porosity.reshape(grid.shape), int(clamped)


def cell_drag_coefficient(
    grid: FluidGrid,
    weights: GrainCellWeights,
    grain_beta: np.ndarray,
    grain_velocity: np.ndarray,
    grain_volume: np.ndarray,
    blocks: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Cell drag coefficient and mean grain velocity for the fluid solver.

    With ``f_d,g = beta_g (u - v_g)``, the force per unit cell volume on the fluid is
    ``-sum_g w_gc beta_g (u - v_g) / V_c = -beta_c (u - vbar_c)`` with

    .. math::

        \\beta_c = \\frac{\\sum_g w_{gc} \\beta_g}{V_c}, \\qquad
        \\bar v_c = \\frac{\\sum_g w_{gc} \\beta_g v_g}{\\sum_g w_{gc} \\beta_g},

    ``V_c = inside_fraction h^3`` (the cell's volume in the container). Where no grain has
    ``beta > 0``, ``vbar`` is the volume-weighted mean grain velocity (0 in empty cells).

    Parameters
    ----------
    grid : FluidGrid
    weights : GrainCellWeights
    grain_beta : ndarray, (n,)
        Per-grain drag coefficient ``|f_d| / |u - v|`` [kg s-1].
    grain_velocity : ndarray, (n, 3)
        Grain velocities [m s-1].
    grain_volume : ndarray, (n,)
        Grain volumes [m3].
    blocks : int, optional
        As in :func:`scatter_to_cells`.

    Returns
    -------
    beta : ndarray, (nx, ny, nz)
        Cell drag coefficient [kg m-3 s-1] (0 in inactive cells).
    vbar : ndarray, (nx, ny, nz, 3)
        Mean grain velocity [m s-1].
    """
    b = np.ascontiguousarray(grain_beta, dtype=np.float64)
    v = np.ascontiguousarray(grain_velocity, dtype=np.float64)
    vol = np.ascontiguousarray(grain_volume, dtype=np.float64)
    n = weights.n_grains
    if b.shape != (n,) or v.shape != (n, 3) or vol.shape != (n,):
        raise ValueError(f"expected beta (n,), velocity (n, 3), volume (n,) with n={n}")
    s = _scatter_drag_moments(
        weights.cell_index, weights.weight, weights.count, b, v, vol, weights.n_cells,
        int(blocks or numba.get_num_threads()),
    ).reshape(grid.shape + (8,))  # fmt: skip
    inside = grid.inside_volume
    beta = np.divide(s[..., 0], inside, out=np.zeros(grid.shape), where=grid.active)
    has_beta = s[..., 0] > 0.0
    has_vol = s[..., 4] > 0.0
    vbar = np.zeros(grid.shape + (3,))
    np.divide(s[..., 5:8], s[..., 4:5], out=vbar, where=has_vol[..., None])
    np.divide(s[..., 1:4], s[..., 0:1], out=vbar, where=has_beta[..., None])
    return beta, vbar


def drag_coefficient_from_force(
    drag_force: np.ndarray,
    fluid_velocity: np.ndarray,
    grain_velocity: np.ndarray,
    fallback: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Per-grain drag coefficient ``beta_g = |f_d| / |u - v|`` [kg s-1].

    Parameters
    ----------
    drag_force : ndarray, (n, 3)
        Drag on each grain [N].
    fluid_velocity, grain_velocity : ndarray, (n, 3)
        Interstitial fluid velocity at the grain and grain velocity [m s-1].
    fallback : float or ndarray (n,)
        Value used where ``|u - v| < RELATIVE_VELOCITY_FLOOR_M_S`` (e.g. the Stokes-limit
        coefficient from the drag law).
    """
    rel = np.linalg.norm(np.asarray(fluid_velocity) - np.asarray(grain_velocity), axis=1)
    force = np.linalg.norm(np.asarray(drag_force), axis=1)
    ok = rel >= RELATIVE_VELOCITY_FLOOR_M_S
    out = np.broadcast_to(np.asarray(fallback, dtype=np.float64), rel.shape).copy()
    np.divide(force, rel, out=out, where=ok)
    return out
