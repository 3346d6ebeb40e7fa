"""The grains' order in memory: near in space, near in the arrays (docs/performance.md).

A packing leaves its grains in the order they were placed: at random in the container, so a
grain's neighbours sit anywhere in the per-grain arrays (the settled prototype: a median
of ~2,000 slots between two touching grains, of 64k). The pair pass then loads each partner's
centre and radius from a random place in memory, a cache miss per listed pair, and the
contact-free fines of a suffusion specimen are mostly that pass (docs/performance.md,
section 1). Sorting the grains by the cell of a coarse grid they sit in, layer by layer,
row by row, puts a grain's neighbours a few hundred slots away at most: the same arithmetic
on nearby memory (LAMMPS sorts its atoms the same way, ``atom_modify sort``).

The order changes no physics: every force is the same sum of the same pair terms, added in
another order, so a run in spatial order differs from one in packed order by round-off
(tests/unit/test_grain_order.py), and a DEM path being chaotic, its later grain paths
differ as two seeds' do, not its bulk response. Every grain keeps its id (the specimen
file's), so the ids no longer ascend with the slots.
"""

from __future__ import annotations

import copy

import numpy as np

#: edge of the sorting cells / the largest grain diameter: one coarse grain a cell; a finer
#: grid only reorders the fines within a few kilobytes, which the caches hold anyway
SORT_CELL_DIAMETERS = 1.0


def spatial_order(x: np.ndarray, cell: float) -> np.ndarray:
    """The permutation that sorts centres ``x`` [m] (N x 3) by the cubic cell of edge
    ``cell`` [m] they lie in: by height first, then by y, then by x (a grain's neighbours
    are in its own cell row, the rows beside it, or the layer above or below). Stable: grains
    of one cell keep their order, so sorting sorted grains is the identity."""
    x = np.asarray(x, float)
    if x.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    if not cell > 0.0:
        raise ValueError(f"sorting cell {cell!r} m: must be > 0")
    ijk = np.floor((x - x.min(axis=0)) / cell).astype(np.int64)
    return np.lexsort((ijk[:, 0], ijk[:, 1], ijk[:, 2])).astype(np.int64)


def in_spatial_order(specimen):
    """``specimen`` with its grains in :func:`spatial_order` (a copy; the same object where
    they already are): every per-grain field permuted, the contact histories' grain indices
    mapped to the new slots and their wall rows permuted with the grains; each grain keeps
    its id."""
    state = specimen.state
    if state.n == 0:
        return specimen
    order = spatial_order(state.x, SORT_CELL_DIAMETERS * 2.0 * float(state.radius.max()))
    if np.array_equal(order, np.arange(order.size)):
        return specimen
    out = copy.deepcopy(specimen)
    s = out.state
    for name, spec in s.grain_fields():
        a = getattr(s, name)
        setattr(s, name, np.ascontiguousarray(a[order] if spec.axis == 0 else a[:, order]))
    if out.contacts is not None:
        new_slot = np.empty_like(order)
        new_slot[order] = np.arange(order.size)
        h = out.contacts
        h.pair_first, h.pair_second = new_slot[h.pair_first], new_slot[h.pair_second]
        h.wall_shear = {name: np.ascontiguousarray(shear[order]) for name, shear in h.wall_shear.items()}
    return out


def index_spread(first: np.ndarray, second: np.ndarray) -> float:
    """The median distance in slots between the two grains of each listed pair: a few hundred
    in spatial order, a sizeable share of N in a packing's order (the benchmark's and the
    test's measure of locality)."""
    first, second = np.asarray(first), np.asarray(second)
    return float(np.median(np.abs(first - second))) if first.size else 0.0
