"""What a run records (SPEC section 7), as pure functions of the state.

Each monitor takes arrays and returns numbers; :mod:`erodem.simulation` calls
them on an output schedule and writes the rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

#: default radius of the measurement spheres as a fraction of the container
#: diameter (16 mm in the 40 mm prototype; SPEC section 7)
MEASUREMENT_RADIUS_FRACTION = 0.4
#: default centres of the measurement spheres below the sample top, as fractions of
#: the sample height: region 1 (top) ... region 3 (bottom) (SPEC section 7)
MEASUREMENT_DEPTHS = (1.0 / 6.0, 0.5, 5.0 / 6.0)
#: quadrature points per axis for the region volume (sphere cut by cylinder and slab)
REGION_QUADRATURE = 200
#: pair types of the contact statistics
PAIR_TYPES = ("coarse_coarse", "coarse_fine", "fine_fine", "grain_wall")


@njit(inline="always", cache=True)
def sphere_intersection_volume(d, r1, r2):
    """Volume [m3] common to two spheres of radii r1, r2 [m] whose centres are d [m] apart.

    Exact lens formula; the smaller sphere's volume when one holds the other.
    """
    if d >= r1 + r2:
        return 0.0
    if d <= abs(r1 - r2):
        r = min(r1, r2)
        return 4.0 / 3.0 * math.pi * r * r * r
    s = r1 + r2 - d
    return math.pi * s * s * (d * d + 2.0 * d * (r1 + r2) - 3.0 * (r1 - r2) ** 2) / (12.0 * d)


@njit(parallel=True, cache=True)
def _solid_in_spheres(x, radius, centres, region_radius):
    nreg = centres.shape[0]
    out = np.zeros(nreg)
    for k in range(nreg):
        acc = 0.0
        for i in prange(x.shape[0]):
            dx = x[i, 0] - centres[k, 0]
            dy = x[i, 1] - centres[k, 1]
            dz = x[i, 2] - centres[k, 2]
            acc += sphere_intersection_volume(math.sqrt(dx * dx + dy * dy + dz * dz),
                                              region_radius, radius[i])
        out[k] = acc
    return out


def fine_fraction_of(fraction: np.ndarray, radius: np.ndarray) -> int:
    """The fines' fraction index: the fraction of smallest mean radius; -1 for one fraction."""
    fractions = np.unique(fraction)
    if len(fractions) < 2:
        return -1
    return int(fractions[int(np.argmin([radius[fraction == f].mean() for f in fractions]))])


@dataclass(frozen=True)
class MeasurementSpheres:
    """Three spherical regions on the axis, numbered 1 = top ... 3 = bottom.

    ``volume[k]`` is the part of region k inside the sample (the cylinder of the
    container between its bottom and the sample top) [m3].
    """

    centres: np.ndarray  # (3, 3) m
    radius: float  # m
    volume: np.ndarray  # (3,) m3

    @classmethod
    def for_container(cls, center_xy, container_radius, z_bottom, sample_height,
                      radius=None) -> "MeasurementSpheres":
        rr = MEASUREMENT_RADIUS_FRACTION * 2.0 * container_radius if radius is None else radius
        z_top = z_bottom + sample_height
        centres = np.array([[center_xy[0], center_xy[1], z_top - f * sample_height]
                            for f in MEASUREMENT_DEPTHS])
        vol = np.array([
            _clipped_sphere_volume(c, rr, center_xy, container_radius, z_bottom, z_top)
            for c in centres
        ])
        return cls(centres, float(rr), vol)

    def porosity(self, x: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """Porosity of each region, solid counted by exact sphere-sphere intersection."""
        if x.shape[0] == 0:
            return np.ones(len(self.volume))
        solid = _solid_in_spheres(x, radius, self.centres, self.radius)
        return 1.0 - solid / self.volume


def _clipped_sphere_volume(c, r, center_xy, R, z0, z1, n=REGION_QUADRATURE):
    """Volume of the sphere (c, r) inside the cylinder (center_xy, R) and z0 <= z <= z1,
    by midpoint quadrature over z of the exact circle-circle intersection areas."""
    zlo, zhi = max(c[2] - r, z0), min(c[2] + r, z1)
    if zhi <= zlo:
        return 0.0
    dist = math.hypot(c[0] - center_xy[0], c[1] - center_xy[1])
    if zlo == c[2] - r and zhi == c[2] + r and dist + r <= R:
        return 4.0 / 3.0 * math.pi * r**3  # wholly inside: exact
    z = zlo + (np.arange(n) + 0.5) * (zhi - zlo) / n
    a = np.sqrt(np.maximum(r * r - (z - c[2]) ** 2, 0.0))
    area = np.array([_circle_overlap_area(ai, R, dist) for ai in a])
    return float(area.sum() * (zhi - zlo) / n)


def _circle_overlap_area(a, b, d):
    if d >= a + b:
        return 0.0
    if d <= abs(a - b):
        return math.pi * min(a, b) ** 2
    alpha = math.acos((d * d + a * a - b * b) / (2 * d * a))
    beta = math.acos((d * d + b * b - a * a) / (2 * d * b))
    return a * a * (alpha - math.sin(2 * alpha) / 2) + b * b * (beta - math.sin(2 * beta) / 2)


# ------------------------------------------------------------------ tracked grains
def pick_tracked_grains(ids, z, is_fine, seed, per_layer=2) -> dict[str, int]:
    """Tracked grains C1..C6 and F1..F6: the sample split into top, middle and bottom
    thirds by height, two coarse and two fine picked at random (with ``seed``) in each.

    Returns label -> persistent grain id (labels missing where a layer has too few grains).
    """
    rng = np.random.default_rng(seed)
    lo, hi = z.min(), z.max()
    edges = lo + (hi - lo) * np.array([2 / 3, 1 / 3])
    layers = [z >= edges[0], (z < edges[0]) & (z >= edges[1]), z < edges[1]]  # top, mid, bottom
    out: dict[str, int] = {}
    for kind, mask_kind in (("C", ~is_fine), ("F", is_fine)):
        n = 0
        for layer in layers:
            pool = np.sort(ids[layer & mask_kind])
            chosen = rng.choice(pool, size=min(per_layer, pool.size), replace=False) if pool.size else []
            for k in range(per_layer):
                n += 1
                if k < len(chosen):
                    out[f"{kind}{n}"] = int(chosen[k])
    return out


# ------------------------------------------------------------------ contacts
def contact_statistics(first, second, half_overlap, normal_force, is_fine, wall_fn) -> dict:
    """Count, coordination number, mean and max normal force [N], overall and by pair type.

    ``first, second, half_overlap, normal_force`` describe the listed grain pairs;
    ``wall_fn`` (W, n) the grain-wall normal forces. The coordination number is
    2 x grain-grain contacts / grains (walls not counted).
    """
    n = is_fine.size
    active = half_overlap > 0.0
    i, j, fn = first[active], second[active], normal_force[active]
    fi, fj = is_fine[i], is_fine[j]
    types = {
        "coarse_coarse": ~fi & ~fj,
        "coarse_fine": fi ^ fj,
        "fine_fine": fi & fj,
    }
    out = {}
    for name, mask in types.items():
        out[name] = _force_stats(fn[mask])
    wf = wall_fn[wall_fn > 0.0] if wall_fn.size else np.zeros(0)
    out["grain_wall"] = _force_stats(wf)
    all_fn = np.concatenate([fn, wf])
    out["all"] = _force_stats(all_fn)
    out["coordination_number"] = 2.0 * fn.size / n if n else 0.0
    return out


def _force_stats(f):
    if f.size == 0:
        return {"count": 0, "mean_normal_force": 0.0, "max_normal_force": 0.0}
    return {"count": int(f.size), "mean_normal_force": float(f.mean()),
            "max_normal_force": float(f.max())}
