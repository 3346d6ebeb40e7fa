"""Fixed, impenetrable, frictional walls: infinite planes and the inner surface of
vertical cylinders.

Walls are described by a :class:`WallSet` (plain Python); kernels read the packed
arrays it returns. A wall can be deactivated (the temporary lid is "removed"
before seepage starts) without reshaping anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from erodem.domain.periodic import NO_PERIOD, PeriodicCell
from erodem.units import DEFAULT_FRICTION


@dataclass
class Plane:
    """Infinite plane through ``point`` [m]; ``normal`` points into the domain."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    friction: float = DEFAULT_FRICTION
    name: str = "plane"
    active: bool = True
    #: grains of radius below this [m] pass through the plane (a screen; 0: none pass)
    passes_below: float = 0.0


@dataclass
class Cylinder:
    """Inner surface of a vertical (z-axis) cylinder of ``radius`` [m] about ``center`` (x, y) [m]."""

    center: tuple[float, float]
    radius: float
    friction: float = DEFAULT_FRICTION
    name: str = "cylinder"
    active: bool = True


@dataclass
class WallSet:
    """The walls of a model. Planes and cylinders are kept in two lists; ``cell`` is the
    periodic cell when the container is periodic in x and y (:mod:`erodem.domain.periodic`),
    else ``None``."""

    planes: list[Plane] = field(default_factory=list)
    cylinders: list[Cylinder] = field(default_factory=list)
    cell: PeriodicCell | None = None
    #: the last :meth:`kernel_arrays` and the walls' values it was packed from
    _packed: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        names = [w.name for w in self.planes + self.cylinders]
        if len(set(names)) != len(names):
            raise ValueError(f"wall names must be unique, got {names}")
        for w in self.planes:
            nrm = np.linalg.norm(w.normal)
            if not nrm > 0:
                raise ValueError(f"wall {w.name!r}: normal must be non-zero")
            w.normal = tuple(float(c) / nrm for c in w.normal)
            w.point = tuple(float(c) for c in w.point)
            _check_friction(w)
        for w in self.cylinders:
            w.center = tuple(float(c) for c in w.center)
            if not w.radius > 0:
                raise ValueError(f"wall {w.name!r}: radius = {w.radius!r}, must be > 0 m")
            _check_friction(w)

    @classmethod
    def container(cls, diameter: float, height: float | None = None, *, friction=DEFAULT_FRICTION,
                  center=(0.0, 0.0), bottom=0.0) -> "WallSet":
        """Cylindrical container: bottom plane at z = ``bottom``, cylinder of ``diameter`` [m],
        and, when ``height`` is given, a lid plane at ``bottom + height`` (named ``"lid"``)."""
        planes = [Plane((center[0], center[1], bottom), (0.0, 0.0, 1.0), friction, "bottom")]
        if height is not None:
            planes.append(Plane((center[0], center[1], bottom + height), (0.0, 0.0, -1.0), friction, "lid"))
        return cls(planes, [Cylinder(tuple(center), 0.5 * diameter, friction, "cylinder")])

    @classmethod
    def periodic_box(cls, width: float, depth: float, height: float | None = None, *,
                     friction=DEFAULT_FRICTION, bottom=0.0) -> "WallSet":
        """Periodic container: a cell periodic in x (``width`` [m]) and y (``depth`` [m])
        about the z axis, a bottom plane at z = ``bottom`` and, when ``height`` is given,
        a lid plane at ``bottom + height`` (named ``"lid"``). No lateral wall."""
        planes = [Plane((0.0, 0.0, bottom), (0.0, 0.0, 1.0), friction, "bottom")]
        if height is not None:
            planes.append(Plane((0.0, 0.0, bottom + height), (0.0, 0.0, -1.0), friction, "lid"))
        return cls(planes, [], cell=PeriodicCell(width, depth))

    @property
    def periodic(self) -> bool:
        """Whether the container is the periodic cell."""
        return self.cell is not None

    @property
    def period(self) -> np.ndarray:
        """Kernels' ``period`` [m]: (width, depth, 0), or zeros for a walled container."""
        return self.cell.period if self.cell is not None else NO_PERIOD.copy()

    @property
    def period_lo(self) -> np.ndarray:
        """Kernels' ``period_lo`` [m]: the cell's lower corner, or zeros."""
        return self.cell.lo if self.cell is not None else np.zeros(3)

    @property
    def cross_section_area(self) -> float:
        """Horizontal area of the container [m^2]: width x depth, or pi R^2 of the cylinder."""
        if self.cell is not None:
            return self.cell.area
        return math.pi * self.cylinders[0].radius ** 2

    @classmethod
    def box(cls, lo, hi, *, top=False, friction=DEFAULT_FRICTION) -> "WallSet":
        """Rectangular box [lo, hi] [m]; the top plane only when ``top``."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        planes = [
            Plane((lo[0], 0, 0), (1, 0, 0), friction, "x_lo"),
            Plane((hi[0], 0, 0), (-1, 0, 0), friction, "x_hi"),
            Plane((0, lo[1], 0), (0, 1, 0), friction, "y_lo"),
            Plane((0, hi[1], 0), (0, -1, 0), friction, "y_hi"),
            Plane((0, 0, lo[2]), (0, 0, 1), friction, "bottom"),
        ]
        if top:
            planes.append(Plane((0, 0, hi[2]), (0, 0, -1), friction, "lid"))
        return cls(planes, [])

    # ------------------------------------------------------------------ access
    def __getitem__(self, name: str):
        for w in self.planes + self.cylinders:
            if w.name == name:
                return w
        raise KeyError(f"no wall named {name!r}; walls: {[w.name for w in self.planes + self.cylinders]}")

    def remove(self, name: str) -> None:
        """Deactivate a wall (e.g. the lid before seepage)."""
        self[name].active = False

    @property
    def names(self) -> list[str]:
        return [w.name for w in self.planes + self.cylinders]

    def plane_pass_radius(self) -> np.ndarray:
        """Per plane, the radius [m] below which grains pass through it (0: a solid wall)."""
        return np.array([w.passes_below for w in self.planes], dtype=np.float64)

    def plane_arrays(self):
        """(point[Wp,3], normal[Wp,3], friction[Wp], active[Wp]) for kernels."""
        n = len(self.planes)
        point = np.zeros((n, 3))
        normal = np.zeros((n, 3))
        for k, w in enumerate(self.planes):
            point[k] = w.point
            normal[k] = w.normal
        friction = np.array([w.friction for w in self.planes], dtype=np.float64)
        active = np.array([w.active for w in self.planes], dtype=np.uint8)
        return point, normal, friction, active

    def kernel_arrays(self) -> tuple:
        """:meth:`plane_arrays`, :meth:`cylinder_arrays` and :meth:`plane_pass_radius` in one
        tuple of nine arrays, packed again only when a wall changed (moved, deactivated):
        the step asks for them at every call, twice an exchange, and packing them costs
        ~40 us, a third of a small specimen's step (benchmarks/RESULTS.md, "The quick default's
        fluid step"). The kernels only read them; do not write into them."""
        key = (tuple((_frozen(w.point), _frozen(w.normal), w.friction, w.active, w.passes_below)
                     for w in self.planes),
               tuple((_frozen(w.center), w.radius, w.friction, w.active) for w in self.cylinders))
        if self._packed is None or self._packed[0] != key:
            self._packed = (key, (*self.plane_arrays(), *self.cylinder_arrays(), self.plane_pass_radius()))
        return self._packed[1]

    def cylinder_arrays(self):
        """(center[Wc,2], radius[Wc], friction[Wc], active[Wc]) for kernels."""
        n = len(self.cylinders)
        center = np.zeros((n, 2))
        for k, w in enumerate(self.cylinders):
            center[k] = w.center
        radius = np.array([w.radius for w in self.cylinders], dtype=np.float64)
        friction = np.array([w.friction for w in self.cylinders], dtype=np.float64)
        active = np.array([w.active for w in self.cylinders], dtype=np.uint8)
        return center, radius, friction, active


def _frozen(v) -> tuple:
    """A wall's point, normal or centre as a tuple (the class keeps tuples; one given an
    array, which could change in place, is copied)."""
    return v if type(v) is tuple else tuple(float(c) for c in v)


def _check_friction(w):
    if not w.friction >= 0:
        raise ValueError(f"wall {w.name!r}: friction = {w.friction!r}, must be >= 0")


# ------------------------------------------------------------------ geometry laws
@njit(inline="always", cache=True)
def plane_contact_geometry(x, y, z, r, px, py, pz, wx, wy, wz):
    """Overlap [m] and unit normal (grain -> wall) of a sphere against a plane.

    ``(wx, wy, wz)`` is the plane's unit normal pointing into the domain.
    The overlap is r - distance; positive means contact.
    """
    dist = (x - px) * wx + (y - py) * wy + (z - pz) * wz
    return r - dist, -wx, -wy, -wz


@njit(inline="always", cache=True)
def cylinder_contact_geometry(x, y, r, cx, cy, radius):
    """Overlap [m] and unit normal (grain -> wall, horizontal) of a sphere inside a
    vertical cylinder. Overlap = r - (R - rho) with rho the radial distance."""
    dx = x - cx
    dy = y - cy
    rho = math.sqrt(dx * dx + dy * dy)
    if rho > 0.0:
        return r - (radius - rho), dx / rho, dy / rho, 0.0
    return r - radius, 1.0, 0.0, 0.0


# ------------------------------------------------------------------ which grains can touch
@njit(cache=True)
def grains_near_walls(x, radius, reach, plane_point, plane_normal, plane_active, plane_pass,
                      plane_shear, plane_fn, cyl_center, cyl_radius, cyl_active, cyl_shear,
                      cyl_fn, near):
    """Flag the grains that can touch a wall before the next list build: ``near[i] = 1``
    where grain i comes within ``reach`` [m] of an active wall it does not pass (its
    overlap > -reach), else 0.

    The step evaluates the walls only for flagged grains (``Walls.near``). That is exact
    when ``reach`` bounds how far a grain moves until the flags are made again: the engine
    makes them at each list build and whenever a wall changes, and a grain moves less than
    half the skin from its build position, so less than the skin from its position here
    (the overlaps are 1-Lipschitz in the centre). An unflagged grain's state on those walls
    is cleared here, as the step would clear it (an open contact).

    ``x`` [m] float64[n, 3], ``radius`` [m] float64[n], the walls as in
    :class:`erodem.integrate.bundles.Walls`; ``near`` uint8[n] (written). Returns the count
    flagged.
    """
    n = x.shape[0]
    count = 0
    for i in range(n):
        ri = radius[i]
        close = False
        for w in range(plane_point.shape[0]):
            if plane_active[w] == 0 or ri < plane_pass[w]:
                continue
            overlap, _, _, _ = plane_contact_geometry(
                x[i, 0], x[i, 1], x[i, 2], ri, plane_point[w, 0], plane_point[w, 1],
                plane_point[w, 2], plane_normal[w, 0], plane_normal[w, 1], plane_normal[w, 2])
            if overlap > -reach:
                close = True
        for w in range(cyl_center.shape[0]):
            if cyl_active[w] == 0:
                continue
            overlap, _, _, _ = cylinder_contact_geometry(
                x[i, 0], x[i, 1], ri, cyl_center[w, 0], cyl_center[w, 1], cyl_radius[w])
            if overlap > -reach:
                close = True
        near[i] = 1 if close else 0
        if close:
            count += 1
            continue
        for w in range(plane_point.shape[0]):
            if plane_active[w] == 0 or ri < plane_pass[w]:
                continue
            plane_shear[w, i, 0] = 0.0
            plane_shear[w, i, 1] = 0.0
            plane_shear[w, i, 2] = 0.0
            plane_fn[w, i] = 0.0
        for w in range(cyl_center.shape[0]):
            if cyl_active[w] == 0:
                continue
            cyl_shear[w, i, 0] = 0.0
            cyl_shear[w, i, 1] = 0.0
            cyl_shear[w, i, 2] = 0.0
            cyl_fn[w, i] = 0.0
    return count
