"""Exact sphere-box volumes (erodem.coupling.intersection) and the "exact" porosity method.

References: closed forms (ball, cap, half and quarter balls, slab) and a brute-force lattice
count of points in the sphere and box (and cylinder). A lattice of m points per axis over the
ball's bounding cube has a volume error of the order of the surface / m, so the tolerances
below are stated against the lattice's own resolution.
"""

import math

import numpy as np
import pytest

from erodem.coupling.intersection import cap_volume, octant_volume, sphere_box_volume
from erodem.coupling.mapping import (
    POROSITY_FLOOR,
    cell_porosity,
    cell_solid_volume,
    grain_cell_weights,
    sphere_volume,
)
from erodem.fluid.grid import FluidGrid

R = 1.0
BALL = 4.0 / 3.0 * math.pi * R**3
#: Closed-form cases are reproduced to the quadrature's error (module docstring: 5e-11).
CLOSED_FORM_RTOL = 1e-8
#: The issue's tolerance for a cell cut by a grain against its analytic intersection volume.
CUT_CELL_RTOL = 0.01


def _lattice(m, lo, hi):
    """Cell-centred lattice points over the box [lo, hi]^3 (per axis) and the volume of each."""
    ax = [lo[d] + (np.arange(m) + 0.5) * (hi[d] - lo[d]) / m for d in range(3)]
    x, y, z = np.meshgrid(*ax, indexing="ij")
    dv = np.prod((np.asarray(hi) - np.asarray(lo)) / m)
    return x.ravel(), y.ravel(), z.ravel(), dv


def _lattice_box_volume(box, m=400):
    x0, x1, y0, y1, z0, z1 = box
    lo = (max(x0, -R), max(y0, -R), max(z0, -R))
    hi = (min(x1, R), min(y1, R), min(z1, R))
    x, y, z, dv = _lattice(m, lo, hi)
    return np.count_nonzero(x * x + y * y + z * z < R * R) * dv


def test_closed_forms():
    assert octant_volume(-2.0, -2.0, -2.0, R) == pytest.approx(BALL, rel=1e-15)
    assert octant_volume(0.0, -2.0, -2.0, R) == pytest.approx(BALL / 2, rel=1e-15)
    assert octant_volume(0.0, 0.0, -2.0, R) == pytest.approx(BALL / 4, rel=CLOSED_FORM_RTOL)
    assert octant_volume(0.0, 0.0, 0.0, R) == pytest.approx(BALL / 8, rel=CLOSED_FORM_RTOL)
    for c in (-0.7, 0.0, 0.3, 0.99):
        cap = math.pi * (R - c) ** 2 * (2 * R + c) / 3
        assert cap_volume(c, R) == pytest.approx(cap, rel=1e-14)
        assert octant_volume(-5.0, c, -5.0, R) == pytest.approx(cap, rel=1e-14)
    # slab |x| < s: pi (2 s - 2 s^3 / 3)
    s = 0.25
    assert sphere_box_volume(-s, s, -2, 2, -2, 2, R) == pytest.approx(math.pi * (2 * s - 2 * s**3 / 3), rel=1e-13)


def test_split_ball_sums_to_ball():
    cuts_x, cuts_y, cuts_z = (-2, -0.3, 0.45, 2), (-2, 0.1, 2), (-2, -0.8, 0.0, 0.7, 2)
    total = 0.0
    for i in range(3):
        for j in range(2):
            for k in range(4):
                total += sphere_box_volume(cuts_x[i], cuts_x[i + 1], cuts_y[j], cuts_y[j + 1],
                                           cuts_z[k], cuts_z[k + 1], R)
    assert total == pytest.approx(BALL, rel=1e-12)


@pytest.mark.parametrize(
    "box",
    [
        (0.2, 0.9, -0.3, 0.5, -1.0, 0.1),  # edge and corner cuts, all signs
        (0.5, 2.0, 0.5, 2.0, 0.3, 2.0),  # a small corner piece
        (0.05, 0.6, 0.01, 0.3, -0.7, -0.2),  # a box inside, cut by the surface
        (0.0, 0.5, 0.0, 0.5, 0.0, 0.5),  # corner at the centre
    ],
)
def test_box_volume_matches_lattice(box):
    exact = sphere_box_volume(*box, R)
    reference = _lattice_box_volume(box)
    # lattice resolution: the box is at most 2 R wide on 400 points
    assert exact == pytest.approx(reference, rel=2e-3, abs=1e-5 * BALL)


# ------------------------------------------------------------------ the mapping method
def _grid(cell=0.005, radius=0.01):
    return FluidGrid(radius=radius, sample_height=0.04, cell_size=cell, headroom=0.01)


def test_cell_inside_one_grain_has_no_water():
    g = _grid(cell=0.001)  # cells much finer than the grain
    x = np.array([[0.0005, 0.0005, 0.0045]])  # centre of cell (10, 10, 4)
    r = np.array([0.003])
    w = grain_cell_weights(g, x, r, "exact")
    n, _ = cell_porosity(g, w, sphere_volume(r), floor=0.0, warn=False)
    i, j, k = g.locate(x)[0]
    # quadrature error: 8 corner values of ~5e-11 of the ball each, the ball 113 cells
    assert n[i, j, k] == pytest.approx(0.0, abs=1e-7)
    assert n[i + 1, j + 1, k + 1] == pytest.approx(0.0, abs=1e-7)  # still well inside
    solid = cell_solid_volume(w, sphere_volume(r))
    assert solid.sum() == pytest.approx(sphere_volume(r)[0], rel=1e-13)


def test_cell_cut_by_a_grain_reads_the_sphere_box_volume():
    g = _grid()
    r = 0.00375  # 7.5 mm grain in 5 mm cells: 3 x 3 x 3 cells
    x = np.array([[0.0013, -0.0021, 0.0121]])
    w = grain_cell_weights(g, x, np.array([r]), "exact")
    solid = cell_solid_volume(w, sphere_volume(np.array([r])))
    h = g.cell_size
    checked = 0
    for i, j, k in zip(*np.nonzero(solid)):
        lo = np.array([g.x0 + i * h, g.y0 + j * h, g.z0 + k * h]) - x[0]
        # an independent reference: the lattice count, not the code under test
        m = 240
        xs, ys, zs, dv = _lattice(m, np.maximum(lo, -r), np.minimum(lo + h, r))
        ref = np.count_nonzero(xs**2 + ys**2 + zs**2 < r * r) * dv
        if ref < 1e-3 * sphere_volume(np.array([r]))[0]:
            continue  # slivers: the lattice cannot resolve them to 1 %
        assert solid[i, j, k] == pytest.approx(ref, rel=CUT_CELL_RTOL)
        checked += 1
    assert checked >= 8


def test_fine_grain_crossing_one_face_splits_as_a_cap():
    g = _grid()
    r = 0.000375
    depth = 0.0001  # the grain reaches 0.1 mm across the face z = 10 mm
    x = np.array([[0.0011, 0.0012, 0.010 - r + depth]])
    w = grain_cell_weights(g, x, np.array([r]), "exact")
    v = sphere_volume(np.array([r]))[0]
    solid = cell_solid_volume(w, np.array([v]))
    i, j, _ = g.locate(x)[0]
    cap = math.pi * depth**2 * (3 * r - depth) / 3
    assert solid[i, j, 2] == pytest.approx(cap, rel=1e-12)
    assert solid[i, j, 1] == pytest.approx(v - cap, rel=1e-12)


def test_wall_cut_cell_counts_only_solid_inside_the_cylinder():
    g = _grid()  # 4 x 4 cells of 5 mm round a 10 mm radius: corner cells are cut by the wall
    r = 0.003
    # a grain crossing the wall by 1.5 mm into the corner cell [5, 10] x [5, 10] mm
    rho = g.radius - r + 0.0015
    phi = math.radians(50.0)
    x = np.array([[rho * math.cos(phi), rho * math.sin(phi), 0.0125]])
    w = grain_cell_weights(g, x, np.array([r]), "exact")
    assert w.weight[0, : w.count[0]].sum() == pytest.approx(1.0, rel=1e-13)
    # reference: lattice points in the sphere and the cylinder, binned to cells
    xs, ys, zs, _ = _lattice(160, x[0] - r, x[0] + r)
    inside = ((xs - x[0, 0]) ** 2 + (ys - x[0, 1]) ** 2 + (zs - x[0, 2]) ** 2 < r * r) & (xs**2 + ys**2 < g.radius**2)
    cells = g.flat_index(g.locate(np.column_stack([xs[inside], ys[inside], zs[inside]])))
    ref = np.bincount(cells, minlength=g.n_cells) / inside.sum()
    got = np.zeros(g.n_cells)
    np.add.at(got, w.cell_index[0, : w.count[0]], w.weight[0, : w.count[0]])
    assert np.abs(got - ref).max() < 0.01
    # a cube (polyhedron) puts solid where the cylinder has none: more than the inside reference
    wp = grain_cell_weights(g, x, np.array([r]), "polyhedron")
    gp = np.zeros(g.n_cells)
    np.add.at(gp, wp.cell_index[0, : wp.count[0]], wp.weight[0, : wp.count[0]])
    assert np.abs(gp - ref).max() > 0.03


def test_seed_bed_exact_porosity_matches_lattice_while_cubes_double_count():
    """Bidisperse 7.5/0.75 mm bed, fines packed round coarse grains in the bottom layer.

    The exact method reproduces a brute-force lattice porosity; the cube (polyhedron) method
    counts the coarse grains' cubes on top of the fines and reads a fraction of it.
    """
    rng = np.random.default_rng(3)
    g = _grid()
    rc, rf = 0.00375, 0.000375
    coarse = np.array([[-0.004, -0.004, 0.004], [0.004, 0.0035, 0.0045], [0.0035, -0.004, 0.004],
                       [-0.0035, 0.004, 0.0042]])
    # fines in the voids of the bottom layer (no overlap with the coarse grains or each other)
    fines = []
    while len(fines) < 1200:
        p = np.array([*rng.uniform(-0.0095, 0.0095, 2), rng.uniform(rf, 0.0085)])
        if p[0] ** 2 + p[1] ** 2 > (g.radius - rf) ** 2:
            continue
        if np.min(np.linalg.norm(coarse - p, axis=1)) < rc + rf:
            continue
        if fines and np.min(np.linalg.norm(np.array(fines) - p, axis=1)) < 2 * rf:
            continue
        fines.append(p)
    x = np.vstack([coarse, np.array(fines)])
    r = np.concatenate([np.full(len(coarse), rc), np.full(len(fines), rf)])
    v = sphere_volume(r)
    # lattice reference of the solid per cell (layers 0 and 1)
    h = g.cell_size
    m = 40  # points per cell edge
    ref = np.zeros(g.shape)
    from scipy.spatial import cKDTree

    tree = cKDTree(x[len(coarse):])  # fines do not overlap: the nearest centre decides
    for i in range(g.nx):
        for j in range(g.ny):
            if not g.active[i, j, 0]:
                continue
            for k in range(2):
                lo = np.array([g.x0 + i * h, g.y0 + j * h, g.z0 + k * h])
                xs, ys, zs, dv = _lattice(m, lo, lo + h)
                pts = np.column_stack([xs, ys, zs])[xs**2 + ys**2 < g.radius**2]
                d, _ = tree.query(pts, k=1)
                solid = d < rf
                for c in coarse:
                    solid |= np.linalg.norm(pts - c, axis=1) < rc
                ref[i, j, k] = 1.0 - solid.sum() * dv / g.inside_volume[i, j, k]
    exact, _ = cell_porosity(g, grain_cell_weights(g, x, r, "exact"), v, warn=False)
    cubes, _ = cell_porosity(g, grain_cell_weights(g, x, r, "polyhedron"), v, floor=POROSITY_FLOOR, warn=False)
    act = g.active[:, :, :2]
    # lattice resolution: 40 points per 5 mm edge resolves a fine grain to a few per cent,
    # the cell solid to ~0.01 in porosity
    assert np.abs(exact[:, :, :2][act] - ref[:, :, :2][act]).max() < 0.02
    assert np.abs(cubes[:, :, :2][act] - ref[:, :, :2][act]).max() > 0.1


def test_wall_crossing_weights_change_continuously():
    """A grain sliding into the wall: its weights change by no more than the swept volume
    (pi r^2 dx of the ball per step dx), never by a sub-sampling lattice point's volume
    (1/7,200 of the ball) at a time: such jumps become pressure pulses of the water's inertia
    (docs/fluid.md section 8)."""
    g = _grid()
    r = 0.000375
    phi = math.radians(30.0)
    face_y = g.y0 + 3 * g.cell_size  # y = 5 mm: the grain straddles it
    dx = r / 20000.0
    base = g.radius - r + 0.05 * r
    previous = None
    largest = 0.0
    for k in range(200):
        rho = base + k * dx
        x = np.array([[rho * math.cos(phi), face_y + 0.3 * r, 0.0125]])
        x[0, 0] = math.sqrt(max(rho**2 - x[0, 1] ** 2, 0.0))  # keep the distance from the axis rho
        w = grain_cell_weights(g, x, np.array([r]), "exact")
        dense = np.zeros(g.n_cells)
        np.add.at(dense, w.cell_index[0, : w.count[0]], w.weight[0, : w.count[0]])
        assert w.count[0] == 2
        if previous is not None:
            largest = max(largest, np.abs(dense - previous).max())
        previous = dense
    swept = math.pi * r**2 * dx / (4.0 / 3.0 * math.pi * r**3)
    assert largest <= 3.0 * swept
    assert largest < 0.2 / 7200.0  # well below one lattice point's volume
