"""The argument bundles of the DEM step kernels (:mod:`erodem.integrate.leapfrog`).

The step reads and writes four groups of arrays and one group of scalars, each a
``NamedTuple`` that Numba passes as a structure (fields by name inside the kernels):

* :class:`Grains`: per-grain arrays, slot-indexed (``[n]`` or ``[n, 3]``);
* :class:`Contacts`: the Verlet list and its per-pair state, and the pair pass's
  per-thread buffers;
* :class:`Walls`: the walls' packed arrays and the grains' per-wall histories
  (``[W, n]``, ``[W, n, 3]``);
* :class:`Fluid`: what the drag law reads (frozen per exchange) and what it returns;
* :class:`StepControls`: the step, gravity, damping, skin and the cell's periods;

and the contact law's parameters, :class:`erodem.contact.linear.ContactParams`, a sixth
argument of their own. (Numba's parallel loops take a named tuple that is a kernel
argument, but not one nested in another or made inside the kernel: hence flat bundles.)

A new per-grain field the kernels need is one field here, one keyword where
:class:`erodem.engine.DEMEngine` makes the bundle, and its use in the kernel. Every
array must be C-contiguous (a bundle's type is part of the compiled signature).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Grains(NamedTuple):
    """Per-grain arrays of the step (SI units; ``x, v, omega, force, torque`` are written)."""

    #: centres [m], float64[n, 3]
    x: np.ndarray
    #: velocities at the half step [m s-1], float64[n, 3]
    v: np.ndarray
    #: spins at the half step [rad s-1], float64[n, 3]
    omega: np.ndarray
    #: radii [m], float64[n]
    radius: np.ndarray
    #: masses [kg], float64[n]
    mass: np.ndarray
    #: moments of inertia [kg m2], float64[n]
    inertia: np.ndarray
    #: friction coefficients [-], float64[n]
    friction: np.ndarray
    #: 1: the grain does not move, uint8[n]
    fixed: np.ndarray
    #: ball-wall normal and shear stiffness [N m-1], float64[n] (per list build)
    wall_kn: np.ndarray
    wall_ks: np.ndarray
    #: resultant force [N] and moment [N m] before local damping, float64[n, 3] (written)
    force: np.ndarray
    torque: np.ndarray


class Contacts(NamedTuple):
    """The half Verlet list (:class:`erodem.neighbors.multilevel.VerletList`) and the
    pair pass's work arrays."""

    #: CSR rows, int64[n+1]
    row_ptr: np.ndarray
    #: second member of each pair, int32[P]
    col: np.ndarray
    #: pair normal and shear stiffness [N m-1], float64[P] (per list build)
    kn: np.ndarray
    ks: np.ndarray
    #: shear spring force on the first member [N], float64[P, 3] (history, written)
    shear: np.ndarray
    #: delta / 2 [m] (0: open), float64[P] (written)
    half_overlap: np.ndarray
    #: normal force [N], float64[P] (written)
    normal_force: np.ndarray
    #: centres at the list build [m], float64[n, 3]
    x_build: np.ndarray
    #: row bounds of the pair pass's chunks, int64[chunks+1]
    chunk_rows: np.ndarray
    #: per-chunk force and moment buffers [N], [N m], float64[chunks, n, 3]
    buf_f: np.ndarray
    buf_t: np.ndarray
    #: 1 where chunk c wrote into grain i's buffers this step, uint8[chunks, n] (the pair
    #: pass sets it, the grain pass reads and clears it: a grain no chunk touched skips its
    #: buffers, which hold only zeros)
    touched: np.ndarray


class Walls(NamedTuple):
    """Packed walls (:meth:`erodem.domain.walls.WallSet.plane_arrays`,
    :meth:`~erodem.domain.walls.WallSet.cylinder_arrays`) and the grains' per-wall state."""

    plane_point: np.ndarray
    plane_normal: np.ndarray
    plane_friction: np.ndarray
    plane_active: np.ndarray
    #: shear spring force of grain i on plane w [N], float64[Wp, n, 3] (written)
    plane_shear: np.ndarray
    #: normal force of grain i on plane w [N], float64[Wp, n] (written)
    plane_fn: np.ndarray
    cyl_center: np.ndarray
    cyl_radius: np.ndarray
    cyl_friction: np.ndarray
    cyl_active: np.ndarray
    cyl_shear: np.ndarray
    cyl_fn: np.ndarray
    #: per plane, the radius [m] below which grains pass through it (a screen; 0: none), float64[Wp]
    plane_pass_radius: np.ndarray
    #: 1 where grain i can touch a wall before the next list build, uint8[n]
    #: (:func:`erodem.domain.walls.grains_near_walls`); the step skips the walls for the others
    near: np.ndarray


class Fluid(NamedTuple):
    """The fluid each grain sees (frozen per exchange) and the drag it felt."""

    #: static fluid force (pressure gradient, buoyancy) [N], float64[n, 3]
    f_ext: np.ndarray
    #: interstitial fluid velocity [m s-1], float64[n, 3]
    u: np.ndarray
    #: porosity at the grain [-], float64[n]
    porosity: np.ndarray
    #: drag of the last step [N], float64[n, 3] (written)
    drag: np.ndarray
    #: |f_d| / |u - v| of the last step [kg s-1], float64[n] (written)
    drag_beta: np.ndarray
    #: fluid density [kg m-3] and dynamic viscosity [Pa s]
    density: float
    viscosity: float
    #: 1: the drag coefficient ``drag_beta`` of the exchange's first step is held over the
    #: exchange, f_d = beta (u - v) with the grain's current velocity (a grain without one,
    #: beta = 0, evaluates the law); 0: the law every step (``coupling.drag_update``)
    hold_beta: int = 0


class StepControls(NamedTuple):
    """Scalars of the step."""

    #: time step [s]
    dt: float
    #: gravity [m s-2]
    gx: float
    gy: float
    gz: float
    #: Cundall local damping alpha [-]
    local_damping: float
    #: (skin / 2)^2: a grain this far from its build position asks for a rebuild [m2]
    half_skin2: float
    #: an overlap above this fraction of the smaller radius is a blow-up [-]
    max_overlap_ratio: float
    #: periods of the cell [m] (:mod:`erodem.domain.periodic`; 0: the axis is not
    #: periodic, as in the cylinder): the pair pass takes separations to their minimum image
    period_x: float = 0.0
    period_y: float = 0.0
    period_z: float = 0.0
