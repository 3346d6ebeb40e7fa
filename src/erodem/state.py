"""Particle state: struct-of-arrays of rigid spheres, each per-grain field declared once.

All fields are NumPy arrays indexed by particle slot ``i`` (0..n-1). Slots are
compacted when grains are removed; a grain's persistent identity is ``ids[i]``.
Units are SI.

Every per-grain array is a dataclass field made with :func:`grain_field`, which records
its trailing shape, dtype, fill value, unit and meaning. :class:`GrainArrays` reads
that declaration, and everything that copies, appends, compacts, saves or restores
grains iterates over it (:meth:`GrainArrays.grain_fields`): a field added to
:class:`ParticleState` (or to a subclass) is carried through removal, checkpoints and
resumes without another edit.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from erodem.units import SPHERE_INERTIA_FACTOR

#: metadata key of a per-grain field (see :func:`grain_field`)
GRAIN_FIELD = "grain_field"


@dataclass(frozen=True)
class GrainFieldSpec:
    """How a per-grain array is laid out.

    Attributes
    ----------
    shape : tuple of int
        Shape per grain (``()`` a scalar, ``(3,)`` a vector).
    dtype : numpy dtype
    fill : scalar
        Value of a new grain's entry.
    unit : str
        SI unit (``"-"`` for none).
    doc : str
        What the field holds.
    axis : int
        The grain axis (1 for arrays with a leading wall axis, ``(W, n, ...)``).
    """

    shape: tuple
    dtype: object
    fill: object
    unit: str
    doc: str
    axis: int = 0


def grain_field(doc: str, *, unit: str, dtype=np.float64, shape: tuple = (), fill=0,
                axis: int = 0):
    """A dataclass field holding a per-grain array (see :class:`GrainFieldSpec`).

    The field is keyword-only, so that a subclass may declare more per-grain fields after
    the base's fields with defaults.
    """
    spec = GrainFieldSpec(tuple(shape), np.dtype(dtype), fill, unit, doc, axis)
    return field(metadata={GRAIN_FIELD: spec}, kw_only=True)


#: class -> its per-grain fields (:meth:`GrainArrays.grain_fields`); a dataclass's fields are
#: fixed once the class is made
_GRAIN_FIELDS: dict[type, tuple] = {}


class GrainArrays:
    """Base of dataclasses of per-grain arrays (fields made with :func:`grain_field`)."""

    @classmethod
    def grain_fields(cls) -> tuple[tuple[str, GrainFieldSpec], ...]:
        """(name, spec) of every per-grain field, in declaration order (found once per class:
        ``n`` asks for them several times an exchange)."""
        found = _GRAIN_FIELDS.get(cls)
        if found is None:
            found = _GRAIN_FIELDS[cls] = tuple((f.name, f.metadata[GRAIN_FIELD]) for f in dataclasses.fields(cls)
                                               if GRAIN_FIELD in f.metadata)
        return found

    @property
    def n(self) -> int:
        """Number of grains."""
        name, spec = self.grain_fields()[0]
        return getattr(self, name).shape[spec.axis]

    @classmethod
    def empty_field(cls, name: str, n: int, lead: tuple = ()) -> np.ndarray:
        """A new array of field ``name`` for ``n`` grains, filled with its fill value
        (``lead``: the leading shape of a field whose grain axis is not the first)."""
        spec = dict(cls.grain_fields())[name]
        return np.full(tuple(lead) + (n,) + spec.shape, spec.fill, dtype=spec.dtype)

    def compact(self, keep: np.ndarray) -> np.ndarray:
        """Keep only grains where ``keep`` is True (order preserved), in every field.

        Returns the map old slot -> new slot (-1 for removed grains).
        """
        keep = np.asarray(keep, dtype=bool)
        old_to_new = np.full(keep.size, -1, dtype=np.int64)
        old_to_new[keep] = np.arange(int(keep.sum()), dtype=np.int64)
        for name, spec in self.grain_fields():
            a = getattr(self, name)
            setattr(self, name, np.ascontiguousarray(a[keep] if spec.axis == 0 else a[:, keep]))
        return old_to_new

    def grow(self, add: int, values: dict | None = None) -> None:
        """Append ``add`` grains to every field: ``values[name]`` where given (an array
        for the new grains), else the field's fill value."""
        values = values or {}
        for name, spec in self.grain_fields():
            a = getattr(self, name)
            if name in values:
                extra = np.asarray(values[name], dtype=spec.dtype)
            else:
                extra = np.full(a.shape[: spec.axis] + (add,) + spec.shape, spec.fill, dtype=spec.dtype)
            setattr(self, name, np.ascontiguousarray(np.concatenate([a, extra], axis=spec.axis)))

    # ------------------------------------------------------------ checkpoint protocol
    def checkpoint_state(self) -> dict:
        """Every per-grain field by name (the arrays themselves, not copies)."""
        return {name: getattr(self, name) for name, _ in self.grain_fields()}

    def restore_state(self, state) -> None:
        """Set every per-grain field from ``state`` (a mapping of name -> array).

        Raises ``KeyError`` naming a field the saved state lacks or does not know.
        """
        names = {name for name, _ in self.grain_fields()}
        saved = set(state) - set(self._scalar_keys())
        if saved != names:
            missing, unknown = sorted(names - saved), sorted(saved - names)
            raise KeyError(f"per-grain fields differ: missing {missing}, unknown {unknown}")
        for name, spec in self.grain_fields():
            setattr(self, name, np.ascontiguousarray(np.asarray(state[name], dtype=spec.dtype)))

    def _scalar_keys(self) -> tuple[str, ...]:
        """Keys of :meth:`checkpoint_state` that are not per-grain fields."""
        return ()


@dataclass
class ParticleState(GrainArrays):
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
        Positions at the reference time (start of a run), for displacements [m]; in the
        periodic cell shifted with ``x`` when a grain is wrapped, so ``x - x_ref`` stays
        the real displacement.
    image : int32[n, 3]
        Periodic images crossed (:mod:`erodem.domain.periodic`): the unwrapped position
        is ``x + image * period``; zeros in a walled container.
    next_id : int
        The id the next added grain receives.
    """

    x: np.ndarray = grain_field("centre positions", unit="m", shape=(3,))
    v: np.ndarray = grain_field("velocities (leapfrog half step)", unit="m s-1", shape=(3,))
    omega: np.ndarray = grain_field("angular velocities (half step)", unit="rad s-1", shape=(3,))
    radius: np.ndarray = grain_field("radii", unit="m")
    density: np.ndarray = grain_field("grain density", unit="kg m-3")
    friction: np.ndarray = grain_field("friction coefficient", unit="-")
    fraction: np.ndarray = grain_field("grading fraction index", unit="-", dtype=np.int32)
    fixed: np.ndarray = grain_field("1: the grain does not move", unit="-", dtype=np.uint8)
    ids: np.ndarray = grain_field("persistent grain id", unit="-", dtype=np.int64, fill=-1)
    force: np.ndarray = grain_field("resultant force of the last step, before damping",
                                    unit="N", shape=(3,))
    torque: np.ndarray = grain_field("resultant moment of the last step, before damping",
                                     unit="N m", shape=(3,))
    x_ref: np.ndarray = grain_field("positions at the reference time", unit="m", shape=(3,))
    image: np.ndarray = grain_field("periodic images crossed (unwrapped x = x + image * period)",
                                    unit="-", dtype=np.int32, shape=(3,))
    next_id: int = 0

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
        **extra,
    ) -> "ParticleState":
        """Create a state from positions [m], radii [m] and density [kg m-3].

        Scalars broadcast to all grains; ``extra`` gives the per-grain fields of a
        subclass (default: their fill value). Raises ``ValueError`` for non-finite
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
        given = dict(
            x=x, radius=radius, density=density, friction=friction,
            v=None if v is None else np.asarray(v, np.float64).reshape(n, 3),
            omega=None if omega is None else np.asarray(omega, np.float64).reshape(n, 3),
            fraction=_per_grain(fraction, n, np.int32, "fraction"),
            fixed=_per_grain(fixed, n, np.uint8, "fixed"),
            ids=np.arange(n, dtype=np.int64), x_ref=x,
        )
        given.update(extra)
        arrays = {}
        for name, spec in cls.grain_fields():
            value = given.get(name)
            if value is None:
                arrays[name] = cls.empty_field(name, n)
            else:
                arrays[name] = np.array(np.broadcast_to(np.asarray(value, dtype=spec.dtype),
                                                        (n,) + spec.shape))
        unknown = set(extra) - set(arrays)
        if unknown:
            raise ValueError(f"{cls.__name__} has no per-grain field(s) {sorted(unknown)}")
        return cls(**arrays, next_id=n)

    # --------------------------------------------------------------- derived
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

        They receive fresh persistent ids; fields ``other`` does not have take their
        fill value.
        """
        start = self.n
        self.grow(other.n, {name: getattr(other, name) for name, _ in other.grain_fields()
                            if name in dict(self.grain_fields())})
        self.ids[start:] = np.arange(self.next_id, self.next_id + other.n, dtype=np.int64)
        self.next_id += other.n
        return np.arange(start, self.n)

    def copy(self) -> "ParticleState":
        """Deep copy (of the same class)."""
        kw = {name: getattr(self, name).copy() for name, _ in self.grain_fields()}
        return type(self)(next_id=self.next_id, **kw)

    def kinetic_energy(self, v=None, omega=None) -> float:
        """Translational + rotational kinetic energy [J] (of given or stored velocities)."""
        v = self.v if v is None else v
        omega = self.omega if omega is None else omega
        return float(
            0.5 * np.sum(self.mass * np.sum(v * v, axis=1))
            + 0.5 * np.sum(self.inertia * np.sum(omega * omega, axis=1))
        )

    # ------------------------------------------------------------ checkpoint protocol
    def checkpoint_state(self) -> dict:
        """Every per-grain field and ``next_id``."""
        return {**super().checkpoint_state(), "next_id": self.next_id}

    def restore_state(self, state) -> None:
        super().restore_state(state)
        self.next_id = int(state["next_id"])

    def _scalar_keys(self) -> tuple[str, ...]:
        return ("next_id",)


def _per_grain(value, n, dtype, name):
    arr = np.asarray(value, dtype=dtype)
    if arr.ndim == 0:
        return np.full(n, arr, dtype=dtype)
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {arr.shape}")
    return np.ascontiguousarray(arr.copy())
