r"""Measurements of a packed specimen: sample height, porosity (overall and by height
band), coordination number, overlaps.

**Sample height.** H_sample is the z below which all the grains lie,
:math:`H_{sample} = \max_i (z_i + r_i)` (with the lid on and the sample filling the
container it is the lid height less the lid overlap). The porosity of the sample is

.. math::
    n = 1 - \frac{V_{solid}}{\pi R^2 H_{sample}},

with V_solid the grain volume counted without overlap, and that of a height band
[a, b] is :math:`1 - V_{solid}([a, b]) / (\pi R^2 (b - a))`, with the exact volume of
each sphere between the planes z = a and z = b. In the periodic cell (``area`` = W D,
docs/periodic.md) :math:`\pi R^2` is the cell's area W D and no wall bounds x and y:
every grain lies wholly in the layer, its parts beyond a face standing for its images'
parts inside.
"""

from __future__ import annotations

import math

import numpy as np


def sample_height(x: np.ndarray, radius: np.ndarray, bottom: float = 0.0) -> float:
    """H_sample = max(z + r) - bottom [m]."""
    if radius.size == 0:
        return 0.0
    return float(np.max(x[:, 2] + radius) - bottom)


def sphere_slab_volume(zc: np.ndarray, r: np.ndarray, a: float, b: float) -> np.ndarray:
    r"""Volume [m3] of each sphere (centre height zc, radius r) between z = a and z = b.

    .. math:: V = \pi \left[r^2 t - t^3/3\right]_{t_{lo}}^{t_{hi}},\quad
              t = \mathrm{clip}(z - z_c, -r, r).
    """
    t_lo = np.clip(a - zc, -r, r)
    t_hi = np.clip(b - zc, -r, r)
    prim = lambda t: r * r * t - t**3 / 3.0  # noqa: E731
    return math.pi * (prim(t_hi) - prim(t_lo))


def porosity_profile(x, radius, container_radius, top, bands, bottom=0.0, *, area=None):
    """Porosity of ``bands`` equal height bands over [bottom, top] [m], in the cylinder of
    ``container_radius`` [m] or over a cross-section of ``area`` [m^2] (the periodic cell's).

    Returns (edges[bands+1] [m], porosity[bands]).
    """
    edges = np.linspace(bottom, top, bands + 1)
    if area is None:
        area = math.pi * container_radius**2
    por = np.empty(bands)
    for k in range(bands):
        vs = sphere_slab_volume(x[:, 2], radius, edges[k], edges[k + 1]).sum()
        por[k] = 1.0 - vs / (area * (edges[k + 1] - edges[k]))
    return edges, por


def sample_porosity(radius: np.ndarray, container_radius: float | None, height: float, *,
                    area: float | None = None) -> float:
    """1 - V_solid / (pi R^2 H) with V_solid = sum 4/3 pi r^3 (no overlap correction);
    with ``area`` [m^2] (the periodic cell's W D) 1 - V_solid / (area H)."""
    vs = (4.0 / 3.0) * math.pi * np.sum(radius**3)
    if area is not None:
        return float(1.0 - vs / (area * height))
    return float(1.0 - vs / (math.pi * container_radius**2 * height))


def wall_normal_stiffness(model, radius: np.ndarray, kn_grain: np.ndarray) -> np.ndarray:
    """Normal stiffness [N m-1] of each grain against a wall (same law as the engine)."""
    if model.stiffness_method == "deformability":
        return model.effective_modulus * math.pi * radius
    kw = model.wall_normal_stiffness
    return kn_grain * kw / (kn_grain + kw)


def max_overlap_ratio(engine) -> float:
    """Largest overlap over the smaller radius (grain-grain) or the radius (grain-wall) [-]."""
    s, nb = engine.state, engine.neighbors
    worst = 0.0
    active = nb.half_overlap > 0.0
    if np.any(active):
        i, j = nb.first[active], nb.col[active]
        ratio = 2.0 * nb.half_overlap[active] / np.minimum(s.radius[i], s.radius[j])
        worst = float(ratio.max())
    fn = np.concatenate([engine.plane_fn, engine.cyl_fn]) if s.n else np.zeros((0, 0))
    if fn.size and np.any(fn > 0.0):
        kn = wall_normal_stiffness(engine.model, s.radius, engine.kn_grain)
        worst = max(worst, float((fn / (kn * s.radius)[None, :]).max()))
    return worst


def coordination_number(engine) -> tuple[float, int, int]:
    """(Z = 2 C / N, C grain-grain contacts, grain-wall contacts) of the last step."""
    s, nb = engine.state, engine.neighbors
    c = int(np.count_nonzero(nb.half_overlap > 0.0))
    wall = int(np.count_nonzero(engine.plane_fn > 0.0) + np.count_nonzero(engine.cyl_fn > 0.0))
    z = 2.0 * c / s.n if s.n else 0.0
    return z, c, wall


def contact_free_share(engine, grains: np.ndarray) -> float:
    """The share [-] of ``grains`` (indices) that touch nothing at the last step, neither a
    grain nor a wall: rattlers, or fines falling free through the skeleton's voids (nan
    for none)."""
    s, nb = engine.state, engine.neighbors
    if grains.size == 0:
        return float("nan")
    touching = np.zeros(s.n, dtype=bool)
    active = nb.half_overlap > 0.0
    touching[nb.first[active]] = True
    touching[nb.col[active]] = True
    if engine.plane_fn.size:
        touching |= (engine.plane_fn > 0.0).any(axis=0)
    if engine.cyl_fn.size:
        touching |= (engine.cyl_fn > 0.0).any(axis=0)
    return float(np.mean(~touching[grains]))


def grains_outside(x, radius, container_radius, height, *, bottom=0.0, overlap_ratio=0.0,
                   periodic: bool = False) -> int:
    """Number of grains not wholly inside the container, allowing each an overlap with a
    wall of ``overlap_ratio`` x its radius; ``height=None`` for an open top. ``periodic``:
    the periodic cell, with no wall in x and y (only the bottom and the lid bound it;
    ``container_radius`` is not used)."""
    tol = overlap_ratio * radius
    out = x[:, 2] - radius < bottom - tol
    if not periodic:
        rho = np.hypot(x[:, 0], x[:, 1])
        out |= rho + radius > container_radius + tol
    if height is not None:
        out |= x[:, 2] + radius > bottom + height + tol
    return int(np.count_nonzero(out))


def unbalanced_force_ratio_by_fraction(engine) -> np.ndarray:
    """Mean unbalanced-force ratio of each fraction [-].

    For fraction k: mean |resultant force| over its free grains divided by the mean
    normal force of the contacts (grain-grain and grain-wall) its grains take part in;
    ``inf`` when its grains have no contact. Each fraction is measured against its
    own contacts (the overall ratio of :meth:`DEMEngine.unbalanced_force_ratio`
    averages over all of them); a coarse grain's many weak contacts with fines make
    this stricter for the coarse fraction (docs/specimen.md, "Equilibrium").
    """
    s, nb = engine.state, engine.neighbors
    nfrac = int(s.fraction.max()) + 1 if s.n else 0
    out = np.full(nfrac, np.inf)
    active = nb.half_overlap > 0.0
    fi, fj = s.fraction[nb.first[active]], s.fraction[nb.col[active]]
    fn = nb.normal_force[active]
    walls = np.concatenate([engine.plane_fn, engine.cyl_fn])
    free = s.fixed == 0
    resultant = np.linalg.norm(s.force, axis=1)
    for k in range(nfrac):
        mine = s.fraction == k
        forces = np.concatenate([fn[(fi == k) | (fj == k)], walls[:, mine][walls[:, mine] > 0.0]])
        sel = mine & free
        if forces.size and sel.any():
            out[k] = resultant[sel].mean() / forces.mean()
        elif not sel.any():
            out[k] = 0.0
    return out


def equilibrium_ratio(engine, how: str = "mean") -> float:
    """The unbalanced-force ratio that decides equilibrium [-].

    ``"mean"``: :meth:`DEMEngine.unbalanced_force_ratio` (PFC's mean ratio: mean
    |resultant| over the free grains / mean contact normal force); ``"by-fraction"``:
    the largest of :func:`unbalanced_force_ratio_by_fraction`.
    """
    if how == "mean":
        return float(engine.unbalanced_force_ratio())
    if how == "by-fraction":
        return float(np.max(unbalanced_force_ratio_by_fraction(engine)))
    raise ValueError(f"unbalanced-force measure {how!r}: allowed 'mean', 'by-fraction'")


def mean_stress(engine, container_radius: float | None, height: float, *,
                area: float | None = None) -> float:
    r"""Mean stress [Pa] carried by the contacts (compression > 0), the trace of the
    Love-Weber stress over 3 (the shear forces are normal to the branch vectors and add
    nothing to the trace):

    .. math:: p = \frac{1}{3 V}\Big[\sum_{pairs} F_n\,(r_i + r_j - \delta)
              + \sum_{wall\ contacts} F_n\,(r_i - \delta)\Big],\quad V = \pi R^2 H,

    or V = ``area`` H (the periodic cell's W D H: a pair across a face counts once, its
    branch vector the minimum image, of length r_i + r_j - delta all the same).
    """
    s, nb = engine.state, engine.neighbors
    active = nb.half_overlap > 0.0
    i, j = nb.first[active], nb.col[active]
    branch = s.radius[i] + s.radius[j] - 2.0 * nb.half_overlap[active]
    total = float(np.sum(nb.normal_force[active] * branch))
    fn = np.concatenate([engine.plane_fn, engine.cyl_fn]) if s.n else np.zeros((0, 0))
    if fn.size:
        kn = wall_normal_stiffness(engine.model, s.radius, engine.kn_grain)
        arm = s.radius[None, :] - fn / kn[None, :]
        total += float(np.sum(np.where(fn > 0.0, fn * arm, 0.0)))
    if area is not None:
        return total / (3.0 * area * height)
    return total / (3.0 * math.pi * container_radius**2 * height)


def fines_share_profile(x, radius, top, bands, bottom=0.0) -> np.ndarray:
    """The finest size group's share [-] of the solid volume in each of ``bands`` equal
    height bands over [bottom, top] [m] (exact sphere volumes between the band planes);
    the finest group is the grains within a radius ratio 2 of the smallest
    (:func:`erodem.specimen.placement.size_groups`)."""
    from erodem.specimen.placement import size_groups

    fine = np.zeros(radius.size, dtype=bool)
    fine[size_groups(radius)[-1]] = True
    edges = np.linspace(bottom, top, bands + 1)
    share = np.empty(bands)
    for k in range(bands):
        v = sphere_slab_volume(x[:, 2], radius, edges[k], edges[k + 1])
        share[k] = v[fine].sum() / v.sum() if v.sum() > 0 else 0.0
    return share
