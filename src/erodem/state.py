"""Particle state: struct-of-arrays of rigid spheres.

All fields are NumPy arrays indexed by particle slot ``i`` (0..n-1). Slots are
compacted when grains are removed; a grain's persistent identity is ``ids[i]``.
Units are SI.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from erodem.units import SPHERE_INERTIA_FACTOR


@dataclass
class ParticleState:
    """Mutable state of ``n`` spheres.

    Attributes
    ----------
    x : float64[n, 3]
        Centre positions [m].
    v : float64[n, 3]
        Translational velocities [m s-1]. The integrator is PFC's centred
        difference (leapfrog): between steps ``v`` holds v(t - dt/2).
    omega : float64[n, 3]
        Angular velocities [rad s-1], also at half steps.
    radius : float64[n]
        Radii [m].
    density : float64[n]
        Grain densities [kg m-3].
    friction : float64[n]
        Per-grain friction coefficients; a contact uses min(mu_a, mu_b).
    fraction : int32[n]
        Grading fraction index (e.g. 0 = coarse, 1 = fine), for bookkeeping.
    fixed : uint8[n]
        1 = the grain does not move (fixed-bed runs, boundary grains).
    ids : int64[n]
        Persistent grain identifiers, unique over the whole run.
    force, torque : float64[n, 3]
        Resultant force [N] and moment [N m] of the last step, before local damping
        (the unbalanced force of the equilibrium criterion).
    x_ref : float64[n, 3]
        Positions at the reference time (start of a run), for displacements [m].
    """

    x: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    radius: np.ndarray
    density: np.ndarray
    friction: np.ndarray
    fraction: np.ndarray
    fixed: np.ndarray
    ids: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    x_ref: np.ndarray
    next_id: int = field(default=0)

    # ------------------------------------------------------------------ build
    @classmethod
    def from_arrays(
        cls,
        x,
        radius,
        density,
        *,
        v=None,
        omega=None,
        friction=0.5,
        fraction=0,
        fixed=0,
    ) -> "ParticleState":
        """Create a state from positions [m], radii [m] and density [kg m-3].

        Scalars broadcast to all grains. Raises ``ValueError`` for non-finite
        positions, non-positive radii or densities, or negative friction.
        """
        x = np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(-1, 3))
        n = x.shape[0]
        radius = _per_grain(radius, n, np.float64, "radius")
        density = _per_grain(density, n, np.float64, "density")
        friction = _per_grain(friction, n, np.float64, "friction")
        if not np.all(np.isfinite(x)):
            raise ValueError("particle positions must be finite")
        if np.any(radius <= 0.0):
            raise ValueError(f"radius must be > 0 m, got min {radius.min():g}")
        if np.any(density <= 0.0):
            raise ValueError(f"density must be > 0 kg/m3, got min {density.min():g}")
        if np.any(friction < 0.0):
            raise ValueError(f"friction must be >= 0, got min {friction.min():g}")
        zeros3 = lambda: np.zeros((n, 3), dtype=np.float64)  # noqa: E731
        v = zeros3() if v is None else np.ascontiguousarray(np.asarray(v, np.float64).reshape(n, 3))
        omega = (
            zeros3()
            if omega is None
            else np.ascontiguousarray(np.asarray(omega, np.float64).reshape(n, 3))
        )
        return cls(
            x=x,
            v=v.copy(),
            omega=omega.copy(),
            radius=radius,
            density=density,
            friction=friction,
            fraction=_per_grain(fraction, n, np.int32, "fraction"),
            fixed=_per_grain(fixed, n, np.uint8, "fixed"),
            ids=np.arange(n, dtype=np.int64),
            force=zeros3(),
            torque=zeros3(),
            x_ref=x.copy(),
            next_id=n,
        )

    # --------------------------------------------------------------- derived
    @property
    def n(self) -> int:
        """Number of grains."""
        return self.x.shape[0]

    @property
    def volume(self) -> np.ndarray:
        """Grain volumes [m3]."""
        return (4.0 / 3.0) * np.pi * self.radius**3

    @property
    def mass(self) -> np.ndarray:
        """Grain masses [kg]."""
        return self.density * self.volume

    @property
    def inertia(self) -> np.ndarray:
        """Moments of inertia I = 0.4 m r^2 [kg m2]."""
        return SPHERE_INERTIA_FACTOR * self.mass * self.radius**2

    # ---------------------------------------------------------- add / remove
    def append(self, other: "ParticleState") -> np.ndarray:
        """Append the grains of ``other``; returns their new slot indices.

        They receive fresh persistent ids.
        """
        start = self.n
        for name in _ARRAY_FIELDS:
            setattr(self, name, np.concatenate([getattr(self, name), getattr(other, name)]))
        self.ids[start:] = np.arange(self.next_id, self.next_id + other.n, dtype=np.int64)
        self.next_id += other.n
        return np.arange(start, self.n)

    def compact(self, keep: np.ndarray) -> np.ndarray:
        """Keep only grains where ``keep`` is True (order preserved).

        Returns the map old slot -> new slot (-1 for removed grains).
        """
        keep = np.asarray(keep, dtype=bool)
        old_to_new = np.full(self.n, -1, dtype=np.int64)
        old_to_new[keep] = np.arange(int(keep.sum()), dtype=np.int64)
        for name in _ARRAY_FIELDS:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[keep]))
        return old_to_new

    def copy(self) -> "ParticleState":
        """Deep copy."""
        kw = {name: getattr(self, name).copy() for name in _ARRAY_FIELDS}
        return ParticleState(next_id=self.next_id, **kw)

    def kinetic_energy(self, v=None, omega=None) -> float:
        """Translational + rotational kinetic energy [J] (of given or stored velocities)."""
        v = self.v if v is None else v
        omega = self.omega if omega is None else omega
        return float(
            0.5 * np.sum(self.mass * np.sum(v * v, axis=1))
            + 0.5 * np.sum(self.inertia * np.sum(omega * omega, axis=1))
        )


_ARRAY_FIELDS = (
    "x",
    "v",
    "omega",
    "radius",
    "density",
    "friction",
    "fraction",
    "fixed",
    "ids",
    "force",
    "torque",
    "x_ref",
)


def _per_grain(value, n, dtype, name):
    arr = np.asarray(value, dtype=dtype)
    if arr.ndim == 0:
        return np.full(n, arr, dtype=dtype)
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {arr.shape}")
    return np.ascontiguousarray(arr.copy())
