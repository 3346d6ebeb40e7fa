"""What a specimen request holds: container, grading, density, porosity, seed, and the
packing parameters; plus the DEM settings of the run the specimen is made for.

Everything is validated eagerly (:meth:`SampleSpec.validate`); a failure raises
:class:`~erodem.specimen.grading.SpecimenError` naming the field, its value and what
is allowed. SI units: m, kg m-3, s, Pa.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from erodem.specimen.grading import Grading, SpecimenError, grading_from_grains
from erodem.units import (
    DEFAULT_EFFECTIVE_MODULUS_PA,
    DEFAULT_FRICTION,
    DEFAULT_STIFFNESS_RATIO,
    QUARTZ_DENSITY_KG_M3,
)

#: run time step of the reference scenarios [s] (SPEC section 5)
DEFAULT_TIMESTEP_S = 2.0e-7
#: Cundall local damping used to settle samples (SPEC section 1)
PACKING_LOCAL_DAMPING = 0.7
#: equilibrium: mean unbalanced-force ratio below this (SPEC section 2)
DEFAULT_UNBALANCED_FORCE_TOL = 1.0e-4
#: equilibrium: largest overlap / smaller radius below this (docs/dem.md: typical < 1 %)
DEFAULT_MAX_OVERLAP_RATIO = 0.01
#: largest overlap / smaller radius that one radius-growth stage may create
DEFAULT_GROWTH_OVERLAP_RATIO = 0.05
#: target porosity when none is given (SPEC section 2, test model)
DEFAULT_POROSITY = 0.35
#: radii at placement, as a fraction of the final radii (retried smaller if needed)
DEFAULT_INITIAL_RADIUS_SCALE = 0.8
#: packing step as a fraction of the critical step (a common choice for the centred
#: difference scheme with local damping: 0.2-0.5, e.g. Itasca's PFC manual; 0.3 keeps
#: margin for new contacts between checks)
DEFAULT_TIMESTEP_SAFETY = 0.3
#: gravity x this at the start of settling (docs/specimen.md: settling to 1e-4 takes
#: ~sqrt(factor) fewer steps; measured 9x fewer on the small test specimen with 100)
DEFAULT_SETTLING_GRAVITY_FACTOR = 10.0
#: geometric unloading stages from the raised gravity back to g (measured: 4 stages
#: settle in 0.45x the steps of a one-step release, whose sudden unloading makes the
#: over-stressed shear springs slip)
DEFAULT_UNLOADING_STAGES = 2
#: unbalanced-force ratio that ends the skeleton deposition (a rough rest is enough:
#: the fines are grown and the whole sample settled after it)
DEFAULT_DEPOSITION_UNBALANCED_FORCE_TOL = 1.0e-2
#: most steps of the skeleton deposition (measured on the small test specimen: a
#: budget of 50k left the skeleton still falling, at a ratio of 0.5)
DEFAULT_DEPOSITION_STEPS = 200_000
#: skeleton deposition friction (measured on the small test specimen: 0.1 settles in
#: 200k steps to 5e-3 where 0 still slides at 1e-1, and packs as dense, n 0.411 vs 0.419)
DEFAULT_DEPOSITION_FRICTION = 0.1
#: packing stiffness / the run's while sifted fines are compacted and settled
#: (measured on the test model: at 0.01 x E* the packing step is 18x the run's, and
#: the frictionless fines bed compacted in 100k steps; stiffened back in stages)
DEFAULT_PACKING_STIFFNESS_FACTOR = 0.01
#: most steps of the sifted fines' frictionless compaction (measured on the test
#: model at 0.01 x E*, 10 g: the bed's mean height stopped falling after ~80k steps)
DEFAULT_COMPACTION_STEPS = 100_000
#: stages of the return from the packing stiffness to the run's (x 10 each at 0.01)
DEFAULT_STIFFENING_STAGES = 2
#: allowed values of sample.packing.fines_placement (docs/specimen.md)
FINES_PLACEMENTS = ("auto", "sifted", "uniform")
#: allowed values of sample.packing.unbalanced_force_measure (docs/specimen.md):
#: "mean", PFC's mean ratio over all grains and contacts (issue 3's definition);
#: "by-fraction", that ratio within every grading fraction, the largest counted
UNBALANCED_FORCE_MEASURES = ("mean", "by-fraction")


@dataclass(frozen=True)
class DemSettings:
    """Contact law and time step of the run the specimen is made for.

    Parameters
    ----------
    timestep : float
        The run's DEM step [s]; the final equilibrium is checked at this step.
    effective_modulus : float
        E* [Pa] of the deformability method.
    stiffness_ratio : float
        kappa* = k_n / k_s [-].
    friction, wall_friction : float
        Grain-grain and grain-wall friction coefficients [-].
    """

    timestep: float = DEFAULT_TIMESTEP_S
    effective_modulus: float = DEFAULT_EFFECTIVE_MODULUS_PA
    stiffness_ratio: float = DEFAULT_STIFFNESS_RATIO
    friction: float = DEFAULT_FRICTION
    wall_friction: float = DEFAULT_FRICTION

    def validate(self, field: str = "dem") -> None:
        _positive(self.timestep, f"{field}.timestep", "s")
        _positive(self.effective_modulus, f"{field}.effective_modulus", "Pa")
        _positive(self.stiffness_ratio, f"{field}.stiffness_ratio", "")
        _non_negative(self.friction, f"{field}.friction")
        _non_negative(self.wall_friction, f"{field}.wall_friction")

    @classmethod
    def from_dict(cls, table: Mapping, field: str = "dem") -> "DemSettings":
        """Read the known keys of a ``[dem]`` table (other keys are left to the run)."""
        keys = [f.name for f in dataclasses.fields(cls)]
        return cls(**{k: _float(table[k], f"{field}.{k}") for k in keys if k in table})


@dataclass(frozen=True)
class PackingParameters:
    """How the specimen is packed (radius expansion, then settling; docs/specimen.md).

    Parameters
    ----------
    initial_radius_scale : float
        Radii at placement / final radii, in (0, 1); lowered by
        ``placement_retry_factor`` until the non-overlapping placement fits.
    growth_overlap_ratio : float
        Bound on the overlap (/ smaller radius) one growth stage can create; sets the
        growth per stage, eps = ratio / (1 + r_max / r_min).
    stage_steps : int
        Most steps cycled after one growth stage (fewer when the overlaps have
        relaxed below ``max_overlap_ratio``).
    expansion_friction : float
        Friction coefficient during radius growth (lower packs denser); the run's
        friction is restored before settling.
    local_damping : float
        Cundall local damping alpha during packing, in [0, 1).
    timestep_factor : float
        Largest packing step / the run's step (>= 1). The packing step is
        ``timestep_safety`` x the critical step, within [run step, factor x run step],
        re-chosen at each stage and halved when the engine finds it above critical.
        The last cycles use the run's own step.
    timestep_safety : float
        Packing step / critical step, in (0, 1).
    settling_gravity_factor : float
        Settling starts under this x g (>= 1; 1 = plain gravity), then gravity is
        brought back to g in ``unloading_stages`` geometric stages, each cycled to
        equilibrium. A linear-elastic frictional packing stable under k g is stable
        under g, but its gravity-driven motions (grains rolling into pockets) are
        sqrt(k) times faster. Overlaps are checked only at g.
    unloading_stages : int
        Stages of the return from ``settling_gravity_factor`` x g to g.
    deposition_friction : float
        Grain and wall friction while the skeleton (all but the finest size group)
        is deposited under raised gravity (0: the densest skeleton gravity gives;
        the run's friction: a loose one). The fines are then grown in its voids and
        the whole sample settled at the run's friction.
    deposition_steps : int
        Most steps of the skeleton deposition.
    fines_placement : str
        Where the fines are placed in the deposited skeleton's voids before they are
        grown: ``"uniform"`` (spread through all the voids), ``"sifted"`` (the
        lowest voids first, from the bottom up: where gravity takes fines that the
        skeleton cannot hold), or ``"auto"`` (sifted when the fines are finer than
        the skeleton's tightest pore throat, 0.155 x its smallest diameter, else
        uniform). Fines spread through a skeleton that cannot hold them drain
        through it during settling, which takes millions of steps.
    compaction_steps : int
        Most steps of the sifted fines' compaction under the raised gravity (it ends
        earlier at ``deposition_unbalanced_force_tol``); a quarter of it more for
        the unloading to g.
    compaction_friction : float
        Friction of sifted fines while they compact into a bed under the raised
        gravity (0: they slide into the densest bed; a frictional bed of loose fines
        creeps for millions of steps). The run's friction is then restored.
    packing_stiffness_factor : float
        Contact stiffness (E*) while sifted fines are grown, compacted and settled /
        the run's, in (0, 1]: the packing step grows with 1/sqrt(factor). The
        stiffness is brought back to the run's in ``stiffening_stages`` geometric
        stages (the fines still frictionless, the skeleton held; each stage a quarter
        of ``compaction_steps``) before the skeleton is released and friction restored.
    stiffening_stages : int
        Stages of the return to the run's stiffness.
    deposition_unbalanced_force_tol : float
        Unbalanced-force ratio that ends the skeleton deposition (it only has to
        come to rest roughly before the fines are placed in its voids).
    unbalanced_force_tol : float
        Equilibrium: the unbalanced-force ratio (``unbalanced_force_measure``) below this.
    unbalanced_force_measure : str
        "mean": mean |sum f| over all free grains / mean normal force of all contacts
        (PFC's mean ratio). "by-fraction": for every grading fraction, mean |sum f|
        over its grains / mean normal force of the contacts they take part in, the
        largest of them (stricter: a fraction's weak contacts are not averaged with
        the strong ones of another).
    max_overlap_ratio : float
        Equilibrium: largest overlap / smaller radius below this.
    check_interval : int
        Steps between equilibrium checks.
    max_steps : int
        Give up settling after this many steps (the report says not converged).
    final_steps : int
        Steps cycled at the run's own step after equilibrium, then re-checked.
    porosity_bands : int
        Number of height bands of the porosity profile.
    lid_servo : bool
        Let the lid follow the grains: during growth it rises with them when they
        jam against it, during settling it is lifted clear of the sample (a free top
        surface, so no stress is locked in against it), and at the end it is set on
        the settled surface, touching without load. A target denser than the grading
        can pack then ends taller and looser than the target (the report says by how
        much). With ``false`` the lid stays at the container height and the porosity
        target is honoured with whatever locked-in stress that takes.
    remove_lid : bool
        Remove the lid after packing and settle again.
    placement_retry_factor : float
        Factor applied to the radius scale when a placement does not fit.
    """

    initial_radius_scale: float = DEFAULT_INITIAL_RADIUS_SCALE
    growth_overlap_ratio: float = DEFAULT_GROWTH_OVERLAP_RATIO
    stage_steps: int = 2000
    expansion_friction: float = 0.0
    local_damping: float = PACKING_LOCAL_DAMPING
    timestep_factor: float = 50.0
    timestep_safety: float = DEFAULT_TIMESTEP_SAFETY
    settling_gravity_factor: float = DEFAULT_SETTLING_GRAVITY_FACTOR
    unloading_stages: int = DEFAULT_UNLOADING_STAGES
    deposition_friction: float = DEFAULT_DEPOSITION_FRICTION
    deposition_unbalanced_force_tol: float = DEFAULT_DEPOSITION_UNBALANCED_FORCE_TOL
    deposition_steps: int = DEFAULT_DEPOSITION_STEPS
    fines_placement: str = "auto"
    compaction_friction: float = 0.0
    compaction_steps: int = DEFAULT_COMPACTION_STEPS
    packing_stiffness_factor: float = DEFAULT_PACKING_STIFFNESS_FACTOR
    stiffening_stages: int = DEFAULT_STIFFENING_STAGES
    unbalanced_force_tol: float = DEFAULT_UNBALANCED_FORCE_TOL
    unbalanced_force_measure: str = "mean"
    max_overlap_ratio: float = DEFAULT_MAX_OVERLAP_RATIO
    check_interval: int = 500
    max_steps: int = 2_000_000
    final_steps: int = 2000
    porosity_bands: int = 4
    lid_servo: bool = True
    remove_lid: bool = False
    placement_retry_factor: float = 0.95

    def validate(self, field: str = "sample.packing") -> None:
        _open_unit(self.initial_radius_scale, f"{field}.initial_radius_scale")
        _open_unit(self.growth_overlap_ratio, f"{field}.growth_overlap_ratio")
        _open_unit(self.max_overlap_ratio, f"{field}.max_overlap_ratio")
        _open_unit(self.placement_retry_factor, f"{field}.placement_retry_factor")
        _positive(self.unbalanced_force_tol, f"{field}.unbalanced_force_tol", "")
        _non_negative(self.expansion_friction, f"{field}.expansion_friction")
        _non_negative(self.deposition_friction, f"{field}.deposition_friction")
        _non_negative(self.compaction_friction, f"{field}.compaction_friction")
        if not 0.0 < self.packing_stiffness_factor <= 1.0:
            raise SpecimenError(f"{field}.packing_stiffness_factor = {self.packing_stiffness_factor!r}: "
                                f"allowed range is (0, 1] (1 = pack at the run's stiffness)")
        _positive(self.deposition_unbalanced_force_tol, f"{field}.deposition_unbalanced_force_tol", "")
        _one_of(self.unbalanced_force_measure, UNBALANCED_FORCE_MEASURES,
                f"{field}.unbalanced_force_measure")
        _one_of(self.fines_placement, FINES_PLACEMENTS, f"{field}.fines_placement")
        if not 0.0 <= self.local_damping < 1.0:
            raise SpecimenError(f"{field}.local_damping = {self.local_damping!r}: allowed range is [0, 1)")
        if not self.timestep_factor >= 1.0:
            raise SpecimenError(f"{field}.timestep_factor = {self.timestep_factor!r}: must be >= 1")
        _open_unit(self.timestep_safety, f"{field}.timestep_safety")
        if not self.settling_gravity_factor >= 1.0:
            raise SpecimenError(f"{field}.settling_gravity_factor = {self.settling_gravity_factor!r}: "
                                f"must be >= 1 (1 = settle under plain gravity)")
        for name in ("stage_steps", "check_interval", "max_steps", "final_steps", "porosity_bands",
                     "unloading_stages", "deposition_steps", "stiffening_stages", "compaction_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise SpecimenError(f"{field}.{name} = {value!r}: must be an integer >= 1")

    @classmethod
    def from_dict(cls, table: Mapping, field: str = "sample.packing") -> "PackingParameters":
        return _from_table(cls, table, field)


@dataclass(frozen=True)
class SampleSpec:
    """A specimen request.

    Parameters
    ----------
    container_diameter, container_height : float
        Inner diameter and height (lid position) of the cylinder [m].
    grading : Grading
        Fractions and mass fractions.
    density : float
        Grain density [kg m-3].
    porosity : float
        Target porosity n0 in (0, 1): the grain count is set by
        V_solid = (1 - n0) pi R^2 H.
    seed : int
        Random seed (same seed => same specimen on the same machine and thread count).
    packing : PackingParameters
    name : str
        Label written into the sample file.
    """

    container_diameter: float
    container_height: float
    grading: Grading
    density: float = QUARTZ_DENSITY_KG_M3
    porosity: float = DEFAULT_POROSITY
    seed: int = 0
    packing: PackingParameters = field(default_factory=PackingParameters)
    name: str = ""

    @property
    def container_radius(self) -> float:
        return 0.5 * self.container_diameter

    @property
    def container_volume(self) -> float:
        """pi R^2 H [m3]."""
        return math.pi * self.container_radius**2 * self.container_height

    @property
    def solid_volume(self) -> float:
        """(1 - n0) pi R^2 H [m3]."""
        return (1.0 - self.porosity) * self.container_volume

    def validate(self) -> None:
        """Raise :class:`SpecimenError` on the first impossible field."""
        _positive(self.container_diameter, "sample.container.diameter", "m")
        _positive(self.container_height, "sample.container.height", "m")
        _positive(self.density, "sample.density", "kg/m3")
        p = self.porosity
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0.0 < p < 1.0:
            raise SpecimenError(f"sample.porosity = {p!r}: allowed range is (0, 1), exclusive")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SpecimenError(f"seed = {self.seed!r}: must be an integer >= 0")
        self.grading.validate("sample.grading")
        for k, f in enumerate(self.grading.fractions):
            limit = min(self.container_diameter, self.container_height)
            if f.diameter_max >= limit:
                raise SpecimenError(
                    f"sample.grading[{k}].diameter{'_max' if not f.is_single else ''} = "
                    f"{f.diameter_max:g} m: a grain must be smaller than the container "
                    f"(diameter {self.container_diameter:g} m, height {self.container_height:g} m); "
                    f"allowed: < {limit:g} m"
                )
        self.packing.validate()

    @classmethod
    def from_scenario(cls, doc: Mapping, *, source: str = "scenario", grains=None) -> "SampleSpec":
        """Build from a parsed scenario: top-level ``seed``/``name`` and ``[sample]``.

        With ``grains`` = (x, radius, fraction) (``[sample] grains = "file.csv"``) the
        grading (when not given) and the porosity are those of the grains.
        """
        sample = doc.get("sample")
        if not isinstance(sample, Mapping):
            raise SpecimenError(f"{source}: no [sample] table")
        container = sample.get("container")
        if not isinstance(container, Mapping) or "diameter" not in container or "height" not in container:
            raise SpecimenError(
                "sample.container must be a table { diameter = ..., height = ... } [m]"
            )
        known = {"container", "grading", "density", "porosity", "packing", "grains"}
        unknown = sorted(set(sample) - known)
        if unknown:
            raise SpecimenError(f"[sample]: unknown key(s) {unknown}; allowed: {sorted(known)}")
        diameter = _float(container["diameter"], "sample.container.diameter")
        height = _float(container["height"], "sample.container.height")
        if grains is not None:
            _, radius, fraction = grains
            grading = (Grading.from_dicts(sample["grading"]) if "grading" in sample
                       else grading_from_grains(radius, fraction))
            porosity = 1.0 - (4.0 / 3.0) * float((radius**3).sum()) / (0.25 * diameter**2 * height)
            if not 0.0 < porosity < 1.0:
                raise SpecimenError(
                    f"sample.grains: the grains' volume gives porosity {porosity:.4g} in the "
                    f"container; allowed range is (0, 1)"
                )
        elif "grading" not in sample:
            raise SpecimenError("sample.grading is missing (a list of { diameter, mass_fraction })")
        else:
            grading = Grading.from_dicts(sample["grading"])
            porosity = _float(sample.get("porosity", DEFAULT_POROSITY), "sample.porosity")
        seed = doc.get("seed", 0)
        spec = cls(
            container_diameter=diameter,
            container_height=height,
            grading=grading,
            density=_float(sample.get("density", QUARTZ_DENSITY_KG_M3), "sample.density"),
            porosity=porosity,
            seed=seed,
            packing=PackingParameters.from_dict(sample.get("packing", {})),
            name=str(doc.get("name", "")),
        )
        spec.validate()
        return spec

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "seed": self.seed,
            "container_diameter_m": self.container_diameter,
            "container_height_m": self.container_height,
            "density_kg_m3": self.density,
            "porosity": self.porosity,
            "grading": self.grading.to_dict(),
            "packing": dataclasses.asdict(self.packing),
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> "SampleSpec":
        return cls(
            container_diameter=float(d["container_diameter_m"]),
            container_height=float(d["container_height_m"]),
            grading=Grading.from_dicts(d["grading"]),
            density=float(d["density_kg_m3"]),
            porosity=float(d["porosity"]),
            seed=int(d["seed"]),
            # a sample file written by another version may name parameters this one
            # does not have (they only record how the sample was made): skip them
            packing=PackingParameters(**{k: v for k, v in d["packing"].items()
                                         if k in _PACKING_FIELDS}),
            name=str(d.get("name", "")),
        )


# --------------------------------------------------------------- helpers
def _float(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecimenError(f"{name} = {value!r}: must be a number")
    return float(value)


def _positive(value, name: str, unit: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
        math.isfinite(value) and value > 0.0
    ):
        raise SpecimenError(f"{name} = {value!r}{' ' + unit if unit else ''}: must be finite and > 0")


def _non_negative(value, name: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
        math.isfinite(value) and value >= 0.0
    ):
        raise SpecimenError(f"{name} = {value!r}: must be finite and >= 0")


def _one_of(value, allowed: tuple[str, ...], name: str) -> None:
    if value not in allowed:
        raise SpecimenError(f"{name} = {value!r}: allowed values are "
                            f"{', '.join(repr(v) for v in allowed)}")


def _open_unit(value, name: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < value < 1.0:
        raise SpecimenError(f"{name} = {value!r}: allowed range is (0, 1), exclusive")


_PACKING_FIELDS = frozenset(f.name for f in dataclasses.fields(PackingParameters))


def _from_table(cls, table: Mapping, field: str):
    if not isinstance(table, Mapping):
        raise SpecimenError(f"{field} must be a table, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise SpecimenError(f"[{field}]: unknown key(s) {unknown}; allowed: {sorted(fields)}")
    kwargs = {}
    for key, value in table.items():
        default = fields[key].default
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise SpecimenError(f"{field}.{key} = {value!r}: must be true or false")
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise SpecimenError(f"{field}.{key} = {value!r}: must be an integer")
        elif isinstance(default, str):
            if not isinstance(value, str):
                raise SpecimenError(f"{field}.{key} = {value!r}: must be a string")
        else:
            value = _float(value, f"{field}.{key}")
        kwargs[key] = value
    return cls(**kwargs)
