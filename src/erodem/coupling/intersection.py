r"""Exact volume of a sphere cut by axis-aligned half-spaces and boxes.

These are the geometric kernels of the ``"exact"`` porosity method
(:mod:`erodem.coupling.mapping`): the solid volume a grain puts into a fluid cell is the
volume of the sphere inside the cell's box, whatever the size of the grain relative to the
cell (CFDEM's "divided" idea, without its sub-sampling error).

Building block: the **octant volume** :func:`octant_volume` ``O(a, b, c)``, the volume of the
ball ``x^2 + y^2 + z^2 < r^2`` inside ``{x > a, y > b, z > c}``. For ``a, b, c >= 0`` it is the
integral over height of the area of a disc of radius ``rho(z) = sqrt(r^2 - z^2)`` inside the
quadrant ``{x > a, y > b}``,

.. math::

    O(a, b, c) = \int_c^{z_{max}} Q(a, b, \rho(z))\, dz, \qquad
    Q(a, b, \rho) = F(x_m) - F(a) - b (x_m - a),

with ``x_m = sqrt(rho^2 - b^2)``, ``F(x) = (x sqrt(rho^2 - x^2) + rho^2 asin(x / rho)) / 2`` (the
antiderivative of the half chord, exact) and ``z_max = sqrt(r^2 - a^2 - b^2)``. The remaining
1-D integral is taken with Gauss-Legendre in the angle ``z = r sin(theta)``: the integrand
``Q(r cos theta) r cos theta`` has no kink inside the range and no square-root end point at the
pole, so three graded panels of :data:`GAUSS_POINTS` nodes give 5e-11 of the sphere volume or better
(tests/unit/test_intersection.py measures it against the closed forms below and against
brute-force sub-sampling). Negative bounds reduce to non-negative ones by reflection,
``{x > a} = R^3 - {x > -a}`` mirrored, and the special cases have closed forms:

* one bound: the spherical cap ``pi (r - c)^2 (2 r + c) / 3``;
* ``O(0, 0, c) = cap(c) / 4`` and the "wedge" ``{y > b, z > c} = 2 O(0, b, c)``.

The volume of the sphere inside a box follows by inclusion-exclusion over the box corners of
the cumulative volume ``C(x, y, z) = O(-x, -y, -z)`` (the part with ``X < x, Y < y, Z < z``);
for a grain spanning several cells the corner values are shared by neighbouring cells, and
the cell volumes of one grain sum to its volume to round-off by construction (the sums
telescope to ``C(r, r, r) = 4/3 pi r^3``).

Coordinates are relative to the sphere centre; lengths in m, volumes in m^3.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Gauss-Legendre nodes per panel of the height integral of :func:`octant_volume`.
GAUSS_POINTS = 8
#: Panel edges of the angle range [theta_lo, theta_hi], as fractions of its length back from
#: theta_hi: the integrand's nearest singularities (rho = a, rho = b, outside the range) sit
#: just beyond theta_hi when one bound is small, so the panels are graded towards it. With
#: 3 panels of 8 nodes the error is below 5e-11 of the ball volume over bounds spanning
#: 1e-3..1 r (1,500 cases against adaptive quadrature; one panel of 16 nodes: 5e-9).
PANEL_EDGES = (0.2, 0.04)
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(GAUSS_POINTS)


@njit(inline="always", cache=True)
def _disc_quadrant_area(a, b, rho):
    """Area [m^2] of the disc of radius ``rho`` inside ``{x > a, y > b}``, ``a, b >= 0``."""
    rr = rho * rho
    if a * a + b * b >= rr:
        return 0.0
    xm = math.sqrt(rr - b * b)
    ya = math.sqrt(max(rr - a * a, 0.0))
    # F(x) = (x sqrt(rho^2 - x^2) + rho^2 asin(x / rho)) / 2, with asin via atan2 (accurate
    # near x = rho)
    f_m = 0.5 * (xm * b + rr * math.atan2(xm, b))
    f_a = 0.5 * (a * ya + rr * math.atan2(a, ya))
    return f_m - f_a - b * (xm - a)


@njit(cache=True)
def cap_volume(c, r):
    """Volume [m^3] of the ball of radius ``r`` above the plane ``z = c`` (any sign of c)."""
    if c >= r:
        return 0.0
    if c <= -r:
        return (4.0 / 3.0) * math.pi * r * r * r
    return math.pi * (r - c) * (r - c) * (2.0 * r + c) / 3.0


@njit(cache=True)
def _octant_nonnegative(a, b, c, r):
    """``O(a, b, c)`` for ``a, b, c >= 0`` (module docstring)."""
    rho0_sq = a * a + b * b
    rr = r * r
    if rho0_sq + c * c >= rr:
        return 0.0
    if rho0_sq == 0.0:
        return 0.25 * cap_volume(c, r)
    th_lo = math.asin(min(c / r, 1.0))
    th_hi = math.acos(min(math.sqrt(rho0_sq) / r, 1.0))
    length = th_hi - th_lo
    total = 0.0
    lo = th_lo
    for p in range(len(PANEL_EDGES) + 1):
        hi = th_hi - PANEL_EDGES[p] * length if p < len(PANEL_EDGES) else th_hi
        half = 0.5 * (hi - lo)
        mid = 0.5 * (hi + lo)
        s = 0.0
        for q in range(GAUSS_POINTS):
            rho = r * math.cos(mid + half * _GL_NODES[q])
            s += _GL_WEIGHTS[q] * _disc_quadrant_area(a, b, rho) * rho
        total += half * s
        lo = hi
    return total


@njit(cache=True)
def _kept_volume(k, v0, v1, v2, r):
    """Ball volume inside ``{x_i > v_i}`` for the ``k`` kept non-negative bounds ``v_0..v_(k-1)``."""
    if k == 0:
        return (4.0 / 3.0) * math.pi * r * r * r
    if k == 1:
        return cap_volume(v0, r)
    if k == 2:
        return 2.0 * _octant_nonnegative(0.0, v0, v1, r)
    return _octant_nonnegative(v0, v1, v2, r)


@njit(cache=True)
def octant_volume(a, b, c, r):
    """Volume [m^3] of the ball of radius ``r`` (centre at the origin) inside ``{x > a, y > b, z > c}``.

    Any signs: a negative bound ``-s`` (``0 < s < r``) splits into "no bound" minus the mirrored
    bound ``s``; a bound at or below ``-r`` is no bound; one at or above ``r`` empties the region.
    """
    if a >= r or b >= r or c >= r:
        return 0.0
    bounds = (a, b, c)
    total = 0.0
    for mask in range(8):
        sign = 1.0
        k = 0
        v0 = 0.0
        v1 = 0.0
        v2 = 0.0
        valid = True
        for i in range(3):
            v = bounds[i]
            mirrored = (mask >> i) & 1
            if v >= 0.0:
                if mirrored:
                    valid = False
                    break
                kept = v
            elif v <= -r:
                if mirrored:
                    valid = False
                    break
                continue
            else:
                if not mirrored:
                    continue
                sign = -sign
                kept = -v
            if k == 0:
                v0 = kept
            elif k == 1:
                v1 = kept
            else:
                v2 = kept
            k += 1
        if valid:
            total += sign * _kept_volume(k, v0, v1, v2, r)
    return total


@njit(cache=True)
def cumulative_volume(x, y, z, r):
    """Volume [m^3] of the ball (centre at the origin) with ``X < x, Y < y, Z < z``."""
    return octant_volume(-x, -y, -z, r)


@njit(cache=True)
def sphere_box_volume(x_lo, x_hi, y_lo, y_hi, z_lo, z_hi, r):
    """Volume [m^3] of the ball of radius ``r`` (centre at the origin) inside a box.

    Inclusion-exclusion of :func:`cumulative_volume` over the 8 corners; bounds are clamped to
    ``[-r, r]`` first (the reductions are then exact).
    """
    xs = (max(min(x_lo, r), -r), max(min(x_hi, r), -r))
    ys = (max(min(y_lo, r), -r), max(min(y_hi, r), -r))
    zs = (max(min(z_lo, r), -r), max(min(z_hi, r), -r))
    if xs[1] <= xs[0] or ys[1] <= ys[0] or zs[1] <= zs[0]:
        return 0.0
    total = 0.0
    for i in range(2):
        for j in range(2):
            for k in range(2):
                sign = 1.0 if (i + j + k) % 2 == 1 else -1.0  # (-1)^(3 - i - j - k)
                total += sign * cumulative_volume(xs[i], ys[j], zs[k], r)
    return total
