"""What a specimen request holds: container, grading, density, porosity, seed, and the
packing parameters; plus the DEM settings of the run the specimen is made for.

These are the Python API's objects; their rules are the scenario schema's
(:mod:`erodem.config.scenario`): :meth:`SampleSpec.validate` checks a request with the
same rules and messages as ``erodem check`` (a :class:`~erodem.config.errors.ScenarioError`
naming ``section.key``, its value and the rule), and :meth:`SampleSpec.from_scenario`
builds the request of a validated scenario. SI units: m, kg m-3, s, Pa.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from pydantic import ValidationError

from erodem.config import scenario as schema
from erodem.config.errors import ScenarioError
from erodem.config.grading import Grading
from erodem.config.scenario import (  # noqa: F401  (the packing defaults, named here too)
    DEFAULT_COMPACTION_STEPS,
    DEFAULT_DEPOSITION_FRICTION,
    DEFAULT_DEPOSITION_STEPS,
    DEFAULT_DEPOSITION_UNBALANCED_FORCE_TOL,
    DEFAULT_GROWTH_OVERLAP_RATIO,
    DEFAULT_INITIAL_RADIUS_SCALE,
    DEFAULT_MAX_OVERLAP_RATIO,
    DEFAULT_PACKING_STIFFNESS_FACTOR,
    DEFAULT_SETTLING_GRAVITY_FACTOR,
    DEFAULT_STIFFENING_STAGES,
    DEFAULT_TIMESTEP_S,
    DEFAULT_TIMESTEP_SAFETY,
    DEFAULT_UNBALANCED_FORCE_TOL,
    DEFAULT_UNLOADING_STAGES,
    FINES_PLACEMENTS,
    PACKING_LOCAL_DAMPING,
    UNBALANCED_FORCE_MEASURES,
    Scenario,
    explain,
)
from erodem.specimen.grading import grading_from_grains
from erodem.units import (
    DEFAULT_EFFECTIVE_MODULUS_PA,
    DEFAULT_FRICTION,
    DEFAULT_STIFFNESS_RATIO,
    QUARTZ_DENSITY_KG_M3,
)

#: target porosity of the SPEC's test model (SPEC section 2), the Python API's default
DEFAULT_POROSITY = 0.35


def _checked(model, data: dict, prefix: str):
    """``model.model_validate(data)``, its problems as one :class:`ScenarioError`."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise ScenarioError("\n".join(explain(err, prefix=prefix, model=model))) from None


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
        """Raise :class:`ScenarioError` with the rules of the scenario's ``[dem]``."""
        _checked(schema.Dem, dataclasses.asdict(self), field)

    @classmethod
    def from_scenario(cls, dem: schema.Dem) -> "DemSettings":
        """The packing's settings of a scenario's validated ``[dem]`` (with
        ``timestep = "auto"`` the packing's reference step is the SPEC's 2e-7 s: the run
        chooses its own step from the packed contacts)."""
        settings = {f.name: getattr(dem, f.name) for f in dataclasses.fields(cls)}
        if settings["timestep"] == schema.AUTO:
            settings["timestep"] = DEFAULT_TIMESTEP_S
        return cls(**settings)


def _packing_parameters():
    """The frozen dataclass of the packer's parameters, made from the scenario's
    ``[sample.packing]`` model: the names, types and defaults are declared once there."""
    fields = [(name, f.annotation, dataclasses.field(default=f.default))
              for name, f in schema.Packing.model_fields.items()]

    def validate(self, field: str = "sample.packing") -> None:
        """Raise :class:`ScenarioError` with the rules of ``[sample.packing]``."""
        _checked(schema.Packing, dataclasses.asdict(self), field)

    def from_dict(cls, table: Mapping, field: str = "sample.packing"):
        """Parse and check a ``[sample.packing]`` table (missing keys take their defaults)."""
        if not isinstance(table, Mapping):
            raise ScenarioError(f"{field} = {table!r}: must be a table")
        return cls.from_model(_checked(schema.Packing, dict(table), field))

    def from_model(cls, packing: schema.Packing):
        """The parameters of a validated ``[sample.packing]``."""
        return cls(**packing.model_dump())

    cls = dataclasses.make_dataclass(
        "PackingParameters", fields, frozen=True,
        namespace={"validate": validate, "from_dict": classmethod(from_dict),
                   "from_model": classmethod(from_model)},
    )
    cls.__module__ = __name__
    cls.__doc__ = _PACKING_DOC
    return cls


_PACKING_DOC = """How the specimen is packed (radius expansion, then settling; docs/specimen.md).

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
    timestep_bound : str
        Which contacts the critical step is taken over: ``"contacts"``, those touching at
        a stage's start (the step chosen once a stage, within [run step, factor x run
        step], halved when a rebuild finds it above critical); ``"list"``, every contact
        that can form before the next Verlet-list rebuild, re-chosen at every rebuild and
        at most factor x the run's step, as the run's automatic step
        (:class:`erodem.engine.AutoTimestep`).
    settling_gravity_factor : float
        Settling starts under this x g (>= 1; 1 = plain gravity), then gravity is
        brought back to g in ``unloading_stages`` geometric stages, each cycled to
        equilibrium. A linear-elastic frictional packing stable under k g is stable
        under g, but its gravity-driven motions (grains rolling into pockets) are
        sqrt(k) times faster. Overlaps are checked only at g.
    unloading_stages : int
        Stages of the return from ``settling_gravity_factor`` x g to g.
    raised_gravity_tol : float or None
        Unbalanced-force ratio that ends a settling stage under raised gravity (every
        stage before the last, at g); None: ``unbalanced_force_tol``. Those stages only
        hurry the rearrangements on; the stage under g still ends at
        ``unbalanced_force_tol``.
    settling_timestep_safety : float or None
        Packing step / critical step in the settling stages (under raised gravity, under g
        and submerged: frictional, at the run's stiffness), in (0, 1); None:
        ``timestep_safety``. The growth needs the default's margin (0.8 there ran away);
        the settling's contacts are already made, and the step is still halved when a
        rebuild finds it above critical.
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

PackingParameters = _packing_parameters()


@dataclass(frozen=True)
class LayeredParameters:
    """The layered preparation's keys (``[sample.layered]``; docs/specimen.md, "Layered
    preparation"): Jiang, Konrad & Leroueil's (2003, doi:10.1016/S0266-352X(03)00064-8)
    multi-layer under-compaction.

    Parameters
    ----------
    layers : int
        Layers N the specimen is built in (each at least the largest grain thick).
    under_compaction : float
        The bottom layer's under-compaction ratio U_n1 in [0, 1): layer i (1 = bottom) is
        compacted to the height (H / N) (i - 1 + 1 + U_i), U_i = U_n1 (N - i) / (N - 1),
        so that the layers above bring it to its share of H.
    compaction_stress : float
        The piston's largest stress [Pa] while it compacts a layer: it slows in proportion
        as its stress nears this and backs off above it.
    seating_stress : float
        The piston's stress [Pa] while the specimen settles after the last layer; 0: it is
        lifted clear (a free top) and set on the settled surface at the end, touching.
    compaction_friction : float
        Grain and wall friction while the layers are placed and compacted [-]; the run's
        friction is restored before the specimen settles.
    piston_speed : float
        The piston's speed [m s-1] towards a layer's height.
    compaction : str
        How a layer reaches its height: "piston" (placed loose at full size and compacted)
        or "growth" (placed at reduced radii under the piston held at the layer's height
        and grown there; :data:`erodem.config.scenario.LAYER_COMPACTIONS`).
    """

    layers: int = schema.DEFAULT_LAYERS
    under_compaction: float = schema.DEFAULT_UNDER_COMPACTION
    compaction_stress: float = schema.DEFAULT_COMPACTION_STRESS_PA
    seating_stress: float = schema.DEFAULT_SEATING_STRESS_PA
    compaction_friction: float = schema.DEFAULT_LAYER_COMPACTION_FRICTION
    piston_speed: float = schema.DEFAULT_PISTON_SPEED_M_S
    compaction: str = schema.DEFAULT_LAYER_COMPACTION

    def validate(self, field: str = "sample.layered") -> None:
        """Raise :class:`ScenarioError` with the rules of ``[sample.layered]``."""
        _checked(schema.Layered, dataclasses.asdict(self), field)

    @classmethod
    def from_model(cls, layered: schema.Layered) -> "LayeredParameters":
        """The parameters of a validated ``[sample.layered]``."""
        return cls(**layered.model_dump())

@dataclass(frozen=True)
class SampleSpec:
    """A specimen request.

    Parameters
    ----------
    container_diameter, container_height : float
        Inner diameter of the cylinder (``None`` for the periodic cell) and height (lid
        position) of the container [m].
    grading : Grading
        Fractions and mass fractions.
    density : float
        Grain density [kg m-3].
    porosity : float
        Target porosity n0 in (0, 1): the grain count is set by
        V_solid = (1 - n0) A H, A the cross-section (pi R^2, or W D in the periodic cell).
    seed : int
        Random seed (same seed => same specimen on the same machine and thread count).
    packing : PackingParameters
    name : str
        Label written into the sample file.
    preparation : str
        ``"settled"`` (stress-free gravity deposition) or ``"confined"`` (the seed's:
        grains generated through the whole height at the target porosity in the
        closed container, cycled with the lid fixed); docs/specimen.md.
    container_kind : str
        ``"cylinder"`` (the default) or ``"periodic"`` (:data:`erodem.config.scenario.CONTAINER_KINDS`).
    container_width, container_depth : float
        The periodic cell's periods in x and y [m] (depth default: the width); ``None``
        for the cylinder.
    layered : LayeredParameters
        The layered preparation's keys (used only with ``preparation = "layered"``).
    """

    container_diameter: float | None
    container_height: float
    grading: Grading
    density: float = QUARTZ_DENSITY_KG_M3
    porosity: float = DEFAULT_POROSITY
    seed: int = 0
    packing: PackingParameters = field(default_factory=PackingParameters)
    name: str = ""
    preparation: str = "settled"
    container_kind: str = "cylinder"
    container_width: float | None = None
    container_depth: float | None = None
    layered: LayeredParameters = field(default_factory=LayeredParameters)

    def __post_init__(self):
        if self.container_kind == "periodic" and self.container_depth is None:
            object.__setattr__(self, "container_depth", self.container_width)

    @property
    def periodic(self) -> bool:
        """Whether the container is the periodic cell."""
        return self.container_kind == "periodic"

    @property
    def cell(self):
        """The periodic cell (:class:`~erodem.domain.periodic.PeriodicCell`); ``None`` for the cylinder."""
        if not self.periodic:
            return None
        from erodem.domain.periodic import PeriodicCell

        return PeriodicCell(self.container_width, self.container_depth)

    @property
    def container_radius(self) -> float | None:
        """The cylinder's radius [m] (``None`` in the periodic cell)."""
        return None if self.periodic else 0.5 * self.container_diameter

    @property
    def container_area(self) -> float:
        """Cross-section [m^2]: pi R^2, or W D in the periodic cell."""
        if self.periodic:
            return self.container_width * self.container_depth
        return math.pi * self.container_radius**2

    @property
    def container_volume(self) -> float:
        """pi R^2 H, or W D H in the periodic cell [m3]."""
        if self.periodic:
            return self.container_area * self.container_height
        return math.pi * self.container_radius**2 * self.container_height

    @property
    def solid_volume(self) -> float:
        """(1 - n0) A H [m3]."""
        return (1.0 - self.porosity) * self.container_volume

    def walls(self, height: float | None, friction: float):
        """The container's walls (:class:`~erodem.domain.walls.WallSet`): the bottom at
        z = 0 and a lid at ``height`` [m] (none when ``None``), the cylinder's wall or
        the periodic cell's periods, every wall at ``friction``."""
        from erodem.domain.walls import WallSet

        if self.periodic:
            return WallSet.periodic_box(self.container_width, self.container_depth, height,
                                        friction=friction)
        return WallSet.container(self.container_diameter, height, friction=friction)

    def container_table(self) -> dict:
        """``sample.container`` as the scenario writes it [m]."""
        if self.periodic:
            return {"kind": "periodic", "width": self.container_width, "depth": self.container_depth,
                    "height": self.container_height}
        return {"diameter": self.container_diameter, "height": self.container_height}

    def validate(self) -> None:
        """Raise :class:`ScenarioError` naming every impossible field, with the rules of
        the scenario schema (as ``erodem check`` would)."""
        doc = {"seed": self.seed, "sample": {
            "container": self.container_table(),
            "grading": [f.model_dump(exclude_none=True) for f in self.grading.fractions],
            "density": self.density, "porosity": self.porosity,
            "preparation": self.preparation,
            "packing": dataclasses.asdict(self.packing)}}
        if self.preparation == "layered" or self.layered != LayeredParameters():
            doc["sample"]["layered"] = dataclasses.asdict(self.layered)
        _checked(Scenario, doc, "").require("pack")

    @classmethod
    def from_scenario(cls, scenario: Scenario | Mapping, *, grains=None) -> "SampleSpec":
        """The request of a scenario (a validated :class:`Scenario`, or a document that is
        validated here for packing): its ``seed``, ``name`` and ``[sample]``.

        With ``grains`` = (x, radius, fraction) (a grain CSV in ``sample.file``) the
        grading (when not given) and the porosity are those of the grains.
        """
        if not isinstance(scenario, Scenario):
            scenario = schema.load_scenario(dict(scenario), purpose="pack")
        s = scenario.sample
        c = s.container
        height = c.height
        if c.periodic:
            where = dict(container_diameter=None, container_kind="periodic", container_width=c.width,
                         container_depth=c.depth)
        else:
            where = dict(container_diameter=c.diameter)
        if grains is not None:
            _, radius, fraction = grains
            grading = s.grading_spec() if s.grading is not None else grading_from_grains(radius, fraction)
            if c.periodic:
                porosity = 1.0 - (4.0 / 3.0) * math.pi * float((radius**3).sum()) / (c.area * height)
            else:
                porosity = 1.0 - (4.0 / 3.0) * float((radius**3).sum()) / (0.25 * c.diameter**2 * height)
            if not 0.0 < porosity < 1.0:
                raise ScenarioError(
                    f"sample.file: the grains' volume gives porosity {porosity:.4g} in the "
                    f"container; allowed range is (0, 1)"
                )
        else:
            grading, porosity = s.grading_spec(), s.porosity
        spec = cls(container_height=height, grading=grading,
                   density=s.density, porosity=porosity, seed=scenario.seed,
                   packing=PackingParameters.from_model(s.packing), name=scenario.name,
                   preparation=s.preparation, layered=LayeredParameters.from_model(s.layered),
                   **where)
        spec.validate()
        return spec

    def to_dict(self) -> dict:
        """The request as JSON-ready data (the periodic cell's keys only for it, so that a
        cylinder's dict, and the sweep's specimen hash of it, is as it always was)."""
        out = {
            "name": self.name,
            "seed": self.seed,
            "container_diameter_m": self.container_diameter,
            "container_height_m": self.container_height,
            "density_kg_m3": self.density,
            "porosity": self.porosity,
            "grading": self.grading.to_dict(),
            "preparation": self.preparation,
            "packing": dataclasses.asdict(self.packing),
        }
        if self.periodic:
            out.update(container_kind=self.container_kind, container_width_m=self.container_width,
                       container_depth_m=self.container_depth)
        if self.preparation == "layered":  # only there, so that the others' dicts (and hashes) stay
            out["layered"] = dataclasses.asdict(self.layered)
        return out

    @classmethod
    def from_dict(cls, d: Mapping) -> "SampleSpec":
        periodic = d.get("container_kind", "cylinder") == "periodic"
        where = (dict(container_kind="periodic", container_width=float(d["container_width_m"]),
                      container_depth=float(d["container_depth_m"])) if periodic else {})
        return cls(
            container_diameter=None if periodic else float(d["container_diameter_m"]),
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
            # files written before issue 14 were all settled
            preparation=str(d.get("preparation", "settled")),
            layered=LayeredParameters(**d.get("layered", {})),
            **where,
        )


_PACKING_FIELDS = frozenset(f.name for f in dataclasses.fields(PackingParameters))
