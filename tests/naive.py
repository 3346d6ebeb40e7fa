"""Naive NumPy reference implementations that the compiled kernels are tested against."""

from __future__ import annotations

import numpy as np


def brute_force_pairs(x: np.ndarray, radius: np.ndarray, skin: float) -> set[tuple[int, int]]:
    """All pairs (i < j) with gap < skin, by the O(N^2) distance matrix."""
    assert x.ndim == 2 and x.shape[1] == 3 and radius.shape == (x.shape[0],), "centres (n, 3), radii (n,)"
    assert np.all(radius > 0.0) and skin >= 0.0, "radii > 0 m, skin >= 0 m"
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    gap = d - (radius[:, None] + radius[None, :])
    i, j = np.nonzero(np.triu(gap < skin, k=1))
    return set(zip(i.tolist(), j.tolist()))


def brute_force_contacts(x: np.ndarray, radius: np.ndarray) -> set[tuple[int, int]]:
    """All pairs (i < j) that overlap."""
    return brute_force_pairs(x, radius, 0.0)


def cylinder_wall_contacts(x, radius, center, wall_radius) -> set[int]:
    """Grains touching the inner surface of a vertical cylinder."""
    assert wall_radius > 0.0 and np.all(np.asarray(radius) > 0.0), "radii > 0 m"
    rho = np.hypot(x[:, 0] - center[0], x[:, 1] - center[1])
    return set(np.nonzero(rho + radius > wall_radius)[0].tolist())
