"""The scenario schema: one validated model of a scenario file, read by every command.

A scenario names the specimen (``[sample]``: generated from a grading, or loaded from a
file, with the packing parameters ``[sample.packing]``), the DEM parameters (``[dem]``),
the fluid (``[fluid]``), the coupling (``[coupling]``), the hydraulic-gradient schedule
(``[loading]``) and the output intervals (``[output]``). ``erodem check``, ``pack``,
``run`` and ``assess`` all read it through :func:`load_scenario`, and so do the sweep
and the Python API. Every key has its unit in its description and a rule; unknown keys
are refused in every table with the nearest valid key. Problems raise
:class:`~erodem.config.errors.ScenarioError`, whose message lists each as
``section.key = value: rule``.

What a command needs beyond the schema (``[loading]`` for a run; container, grading and
porosity to pack; grains that fit the container) is checked by
:meth:`Scenario.require` for that command. The validated scenario is frozen and
resolved (every default filled in): :meth:`Scenario.to_toml` writes it into each run.
"""

from __future__ import annotations

import math
import tomllib
from decimal import Decimal
from pathlib import Path
from typing import Annotated, ClassVar, Literal, Union

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    field_validator,
    model_validator,
)

from erodem.config.errors import ScenarioError, problem
from erodem.config.explain import CONTAINER_KINDS, GRADIENT_KINDS, explain
from erodem.config.grading import MASS_FRACTION_SUM_TOL, Fraction, Grading
from erodem.config.types import (
    AUTO,
    Count,
    Flag,
    NonNegative,
    Number,
    OpenUnit,
    Positive,
    StepOrAuto,
    UnitDamping,
    UnitFraction,
    bounded,
    choice,
)
from erodem.contact.linear import CONTACT_MODELS
from erodem.coupling.drag import DEFAULT_DRAG_UPDATE, DRAG_LAWS, DRAG_UPDATES
from erodem.units import (
    DEFAULT_EFFECTIVE_MODULUS_PA,
    DEFAULT_EXCHANGE_INTERVAL,
    DEFAULT_FRICTION,
    DEFAULT_STIFFNESS_RATIO,
    QUARTZ_DENSITY_KG_M3,
    VERLET_SKIN_FRACTION,
    WATER_DENSITY_KG_M3,
    WATER_VISCOSITY_PA_S,
)

__all__ = [
    "CONTAINER_KINDS", "Container", "Coupling", "Dem", "Fluid", "Fraction", "Gradient", "Loading", "Output", "Packing",
    "PURPOSES", "PeriodicContainer", "Sample", "Scenario", "ScenarioError", "explain", "load_scenario",
    "parse_scenario_text",
]

#: relative tolerance when checking fluid.timestep = coupling.interval x dem.timestep
TIMESTEP_CONSISTENCY_RTOL = 1e-9
#: what a scenario can be read for (:meth:`Scenario.require`)
PURPOSES = ("run", "pack", "assess", "check")
#: sample files the run loads as they are (a packed specimen); anything else is a grain CSV
SPECIMEN_SUFFIXES = (".h5", ".hdf5")

# ------------------------------------------------------------------ defaults
#: run time step of the reference scenarios [s] (SPEC section 5)
DEFAULT_TIMESTEP_S = 2.0e-7
#: fluid step [s] of the reference scenarios (SPEC section 5), the exchange period of a
#: run with ``dem.timestep = "auto"`` that does not give ``fluid.timestep``
DEFAULT_FLUID_TIMESTEP_S = DEFAULT_EXCHANGE_INTERVAL * DEFAULT_TIMESTEP_S
#: automatic run step / critical step of every contact possible before the next rebuild
#: (docs/dem.md, "Automatic time step": the per-grain estimate sqrt(m / sum k) is at most
#: 1/1.2 of the leapfrog stability limit of the stiffest mode (Gershgorin), so 0.8 keeps the
#: step under 0.67 of it even if every listed pair touches; an elastic binary collision
#: then keeps its energy within 2 %, and the bulk series of a heaving bed agree with a
#: fixed 1e-7 s step within 0.1 %, benchmarks/RESULTS.md)
DEFAULT_RUN_TIMESTEP_SAFETY = 0.8
#: Cundall local damping used to settle samples (SPEC section 1)
PACKING_LOCAL_DAMPING = 0.7
#: equilibrium: mean unbalanced-force ratio below this (SPEC section 2)
DEFAULT_UNBALANCED_FORCE_TOL = 1.0e-4
#: equilibrium: largest overlap / smaller radius below this (docs/dem.md: typical < 1 %)
DEFAULT_MAX_OVERLAP_RATIO = 0.01
#: largest overlap / smaller radius that one radius-growth stage may create
DEFAULT_GROWTH_OVERLAP_RATIO = 0.05
#: radii at placement, as a fraction of the final radii (retried smaller if needed)
DEFAULT_INITIAL_RADIUS_SCALE = 0.8
#: packing step as a fraction of the critical step (a common choice for the centred
#: difference scheme with local damping: 0.2-0.5, e.g. Itasca's PFC manual; 0.3 keeps
#: margin for new contacts between checks)
DEFAULT_TIMESTEP_SAFETY = 0.3
#: allowed values of sample.packing.timestep_bound (docs/specimen.md, "Packing step"):
#: "contacts", the critical step of the contacts at a stage's start (chosen once a stage,
#: halved when a rebuild finds it above the critical step); "list", that of every contact
#: that can form before the next list rebuild (the Verlet list's pairs, as the run's
#: automatic step: erodem.engine.AutoTimestep), re-chosen at every rebuild
PACKING_TIMESTEP_BOUNDS = ("contacts", "list")
DEFAULT_PACKING_TIMESTEP_BOUND = "contacts"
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


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


Length = bounded(gt=0.0, unit="m")
AtLeastOne = bounded(ge=1.0)


# ------------------------------------------------------------------ [sample]
#: the Verlet skin as a fraction of the smallest grain diameter the engine is built on
#: (erodem.units.VERLET_SKIN_FRACTION, the engine's DEFAULT_SKIN_FRACTION)
ENGINE_SKIN_FRACTION = VERLET_SKIN_FRACTION
#: relative tolerance when checking that fluid.cell_size divides the periodic cell
CELL_DIVISION_RTOL = 1e-9


class Container(_Section):
    """The cylinder (``kind = "cylinder"``, the default): ``{ diameter, height }``."""

    periodic: ClassVar[bool] = False
    kind: Literal["cylinder"] = Field("cylinder", description='"cylinder" (the default) or "periodic"')
    diameter: Length = Field(description="inner diameter of the cylinder [m]")
    height: Length = Field(description="sample height to fill (the lid's position) [m]")

    @property
    def area(self) -> float:
        """Cross-section pi d^2 / 4 [m^2]."""
        return math.pi * (0.5 * self.diameter) ** 2

    @property
    def lateral_keys(self) -> dict[str, float]:
        """The lateral sizes a grain must be smaller than, by key [m]."""
        return {"diameter": self.diameter}


class PeriodicContainer(_Section):
    """The periodic cell (``kind = "periodic"``): periodic in x (``width``) and y
    (``depth``, default ``width``: a square), a bottom plate at z = 0 and the lid at
    ``height``, no lateral wall (:mod:`erodem.domain.periodic`, docs/periodic.md)."""

    periodic: ClassVar[bool] = True
    kind: Literal["periodic"] = Field(description='"periodic": periodic in x and y')
    width: Length = Field(description="period in x [m] (the cell spans -width/2 .. width/2)")
    depth: Length | None = Field(None, description="period in y [m]; default width (a square)")
    height: Length = Field(description="sample height to fill (the lid's position) [m]")

    @model_validator(mode="after")
    def _square_by_default(self):
        if self.depth is None:
            object.__setattr__(self, "depth", self.width)
        return self

    @property
    def area(self) -> float:
        """Cross-section width x depth [m^2]."""
        return self.width * self.depth

    @property
    def lateral_keys(self) -> dict[str, float]:
        """The lateral periods, by key [m] (the width alone for a square)."""
        if self.depth == self.width:
            return {"width": self.width}
        return {"width": self.width, "depth": self.depth}


def _container_kind(value):
    """The tag of a container table: its ``kind``, "cylinder" when it has none."""
    kind = value.get("kind", "cylinder") if isinstance(value, dict) else getattr(value, "kind", "cylinder")
    return kind if isinstance(kind, str) else repr(kind)


#: sample.container: the cylinder (no kind, or kind = "cylinder") or the periodic cell
AnyContainer = Annotated[Union[Annotated[Container, Tag("cylinder")],
                               Annotated[PeriodicContainer, Tag("periodic")]],
                         Discriminator(_container_kind)]


#: allowed values of sample.preparation (docs/specimen.md): "settled", stress-free
#: gravity deposition; "confined", the seed's: generated through the whole height at
#: the target porosity in the closed container, cycled with the lid fixed; "layered",
#: Jiang, Konrad & Leroueil's (2003) multi-layer under-compaction: N layers of the
#: homogeneous mixture, each compacted by a piston, then unloaded and settled
PREPARATIONS = ("settled", "confined", "layered")
#: allowed values of sample.lid_at_seepage: the lid "removed" when seepage starts
#: (the seed's open outlet), kept "fixed" where the packing left it, or made a "screen"
#: there (a mesh: grains finer than sample.screen_opening pass and leave, the coarser rest
#: on it; docs/specimen.md)
LID_AT_SEEPAGE = ("removed", "fixed", "screen")
#: steps over which a packing stage's unbalanced-force ratio must reach a new low
#: (0.9 x the previous) or the stage ends as stalled (docs/specimen.md, "Stage log"):
#: 20k cut the submerged stage of the 2 + 1 mm test specimen at a ratio of 2.5e-3,
#: 50k let it reach 8.2e-5 (93.5k steps)
DEFAULT_PLATEAU_STEPS = 50_000
#: confined preparation: the largest overlap (/ smaller radius) its equilibrium allows.
#: Holding a grading at a porosity below what it packs stress-free takes overlaps:
#: measured largest 0.094 on the test model at n = 0.35, 0.017 on the 2 + 1 mm test
#: specimen at n = 0.40, 0.072 on the prototype at n = 0.30; 0.15 keeps margin below the
#: engine's runaway bound (0.5) (docs/specimen.md, "Confined")
DEFAULT_CONFINED_MAX_OVERLAP_RATIO = 0.15


class Packing(_Section):
    """How the specimen is packed (deposition, fines grown in the voids, settling;
    docs/specimen.md). Every key has a default; see
    :class:`erodem.specimen.spec.PackingParameters` for what each one does."""

    initial_radius_scale: OpenUnit = Field(DEFAULT_INITIAL_RADIUS_SCALE,
                                           description="radii at placement / final radii [-]")
    growth_overlap_ratio: OpenUnit = Field(DEFAULT_GROWTH_OVERLAP_RATIO,
                                           description="overlap one growth stage may create / smaller radius [-]")
    stage_steps: Count = Field(2000, description="most steps after one growth stage")
    expansion_friction: NonNegative = Field(0.0, description="friction while uniform fines grow [-]")
    local_damping: UnitDamping = Field(PACKING_LOCAL_DAMPING, description="Cundall alpha while packing [-]")
    timestep_factor: AtLeastOne = Field(50.0, description="largest packing step / the run's step [-]")
    timestep_safety: OpenUnit = Field(DEFAULT_TIMESTEP_SAFETY, description="packing step / critical step [-]")
    timestep_bound: choice(*PACKING_TIMESTEP_BOUNDS) = Field(
        DEFAULT_PACKING_TIMESTEP_BOUND, description="which contacts bound the packing step")
    settling_gravity_factor: AtLeastOne = Field(DEFAULT_SETTLING_GRAVITY_FACTOR,
                                                description="gravity multiple at the start of settling [-]")
    unloading_stages: Count = Field(DEFAULT_UNLOADING_STAGES, description="stages back to plain gravity")
    raised_gravity_tol: Positive | None = Field(
        None, description="ratio that ends a settling stage under raised gravity [-] (default: unbalanced_force_tol)")
    settling_timestep_safety: OpenUnit | None = Field(
        None, description="packing step / critical step in the settling stages [-] (default: timestep_safety)")
    deposition_friction: NonNegative = Field(DEFAULT_DEPOSITION_FRICTION,
                                             description="friction while the skeleton is deposited [-]")
    deposition_unbalanced_force_tol: Positive = Field(DEFAULT_DEPOSITION_UNBALANCED_FORCE_TOL,
                                                      description="ratio that ends the deposition [-]")
    deposition_steps: Count = Field(DEFAULT_DEPOSITION_STEPS, description="most steps of the deposition")
    fines_placement: choice(*FINES_PLACEMENTS) = Field("auto", description="where the fines go in the skeleton")
    compaction_friction: NonNegative = Field(0.0, description="friction of sifted fines while they compact [-]")
    compaction_steps: Count = Field(DEFAULT_COMPACTION_STEPS, description="most steps of the compaction")
    packing_stiffness_factor: bounded(gt=0.0, le=1.0) = Field(
        DEFAULT_PACKING_STIFFNESS_FACTOR, description="packing stiffness / the run's (1: the run's) [-]")
    stiffening_stages: Count = Field(DEFAULT_STIFFENING_STAGES, description="stages back to the run's stiffness")
    unbalanced_force_tol: Positive = Field(DEFAULT_UNBALANCED_FORCE_TOL,
                                           description="equilibrium: unbalanced-force ratio below this [-]")
    unbalanced_force_measure: choice(*UNBALANCED_FORCE_MEASURES) = Field(
        "mean", description="which unbalanced-force ratio")
    max_overlap_ratio: OpenUnit = Field(DEFAULT_MAX_OVERLAP_RATIO,
                                        description="equilibrium: largest overlap / smaller radius below this [-]")
    check_interval: Count = Field(500, description="steps between equilibrium checks")
    max_steps: Count = Field(2_000_000, description="settling budget per stage [steps]")
    final_steps: Count = Field(2000, description="steps at the run's step after equilibrium")
    porosity_bands: Count = Field(4, description="height bands of the porosity profile")
    lid_servo: Flag = Field(True, description="the lid follows the grains")
    remove_lid: Flag = Field(False, description="remove the lid after packing and settle again")
    placement_retry_factor: OpenUnit = Field(0.95, description="radius scale factor per placement retry [-]")
    plateau_steps: Count = Field(DEFAULT_PLATEAU_STEPS,
                                 description="a stage whose ratio makes no new low in this many steps ends [steps]")
    confined_max_overlap_ratio: OpenUnit = Field(
        DEFAULT_CONFINED_MAX_OVERLAP_RATIO,
        description="confined preparation: equilibrium's largest overlap / smaller radius below this [-]")
    submerged_final: Flag = Field(False, description="settled preparation: take the lid off and settle "
                                                     "the last stage under the submerged weight")


#: layered preparation: layers of the specimen (docs/specimen.md, "Layered preparation")
DEFAULT_LAYERS = 4
#: layered preparation: the bottom layer's under-compaction ratio U_n1 (Jiang, Konrad &
#: Leroueil 2003, doi:10.1016/S0266-352X(03)00064-8): layer i of N is compacted to the
#: height (H / N) (i - 1 + 1 + U_i), U_i falling linearly from U_n1 to 0 at the top layer
DEFAULT_UNDER_COMPACTION = 0.05
#: layered preparation: the piston's largest stress [Pa] while it compacts a layer (it
#: backs off above it; a layer it cannot bring to its height at this stress ends looser)
#: (2 + 1 mm grains 4:1, Ø 10 x 10 mm, 3 layers: 5 kPa left the layers 0.4-0.6 mm above
#: their heights, n 0.46 for 0.43; 20 kPa reached them, n 0.430, locked in 2.4 x the self
#: weight after unloading)
DEFAULT_COMPACTION_STRESS_PA = 2.0e4
#: layered preparation: the piston's stress [Pa] while the specimen settles after the last
#: layer; 0: lifted clear (a free top), set on the settled surface at the end without load
DEFAULT_SEATING_STRESS_PA = 0.0
#: layered preparation: grain and wall friction while the layers are placed and compacted
#: (the run's is restored for the settling): frictional grains (mu = 0.5) jam loose under the
#: piston (measured, 2 + 1 mm grains, Ø 10 mm: n 0.52 at 5 kPa against a 0.43 target)
DEFAULT_LAYER_COMPACTION_FRICTION = 0.0
#: layered preparation: the piston's speed [m s-1] towards a layer's height (slowed in
#: proportion as its stress nears compaction_stress)
DEFAULT_PISTON_SPEED_M_S = 0.2
#: layered preparation: how a layer reaches its under-compacted height: "piston" (placed loose
#: at full size and compacted by the piston) or "growth" (placed at reduced radii through the
#: layer's band under the piston held at its height, grown there to full size, the piston
#: giving way while the layer is jammed and then servo-released to compaction_stress: no
#: grain travels through the others). Measured on the experiment's soil (5-10 / 0.5-1.0 mm,
#: 23 mm cell, 2 layers, seeds 3-4): the piston drives the coarse grains through the fines,
#: fines share by quarter -23..+34 % and -22..+43 %, n 0.338 / 0.315 for 0.23; growth
#: +19..-16 % and +11..-17 %, n 0.309 / 0.305, in half the time (docs/specimen.md)
LAYER_COMPACTIONS = ("piston", "growth")
DEFAULT_LAYER_COMPACTION = "piston"


class Layered(_Section):
    """The layered preparation's keys (``[sample.layered]``, only with
    ``sample.preparation = "layered"``; docs/specimen.md, "Layered preparation")."""

    layers: Count = Field(DEFAULT_LAYERS, description="layers the specimen is built in")
    under_compaction: UnitDamping = Field(
        DEFAULT_UNDER_COMPACTION,
        description="the bottom layer's under-compaction ratio U_n1, falling linearly to 0 at the top [-]")
    compaction_stress: bounded(gt=0.0, unit="Pa") = Field(
        DEFAULT_COMPACTION_STRESS_PA, description="the piston's largest stress while compacting [Pa]")
    seating_stress: bounded(ge=0.0, unit="Pa") = Field(
        DEFAULT_SEATING_STRESS_PA, description="the piston's stress while the specimen settles "
                                               "(0: lifted clear, set on the surface at the end) [Pa]")
    compaction_friction: NonNegative = Field(
        DEFAULT_LAYER_COMPACTION_FRICTION,
        description="grain and wall friction while the layers are compacted (the run's after) [-]")
    piston_speed: bounded(gt=0.0, unit="m s-1") = Field(
        DEFAULT_PISTON_SPEED_M_S, description="the piston's speed towards a layer's height [m s-1]")
    compaction: choice(*LAYER_COMPACTIONS) = Field(
        DEFAULT_LAYER_COMPACTION,
        description="how a layer reaches its height: compacted by the piston, or grown in place under it")


def layered_problem(container, grading: Grading, layers: int) -> str | None:
    """The problem when ``layers`` layers of ``container``'s height are thinner than the
    grading's largest grain (a layer must hold one), else ``None``."""
    d_max = max(f.d_max for f in grading.fractions)
    thickness = container.height / layers
    if thickness < d_max:
        most = max(1, int(container.height // d_max))
        return problem("sample.layered.layers", layers,
                       f"each layer would be {thickness * 1e3:.3g} mm thick, thinner than the "
                       f"largest grain ({d_max * 1e3:.3g} mm); allowed: at most {most} layers in "
                       f"this container (height {container.height:g} m)")
    return None


class Sample(_Section):
    """Either generate (container, grading, density, porosity) or load (``file``)."""

    file: str | None = Field(None, description="specimen HDF5 (loaded as packed) or grain CSV "
                                               "(x, y, z, radius[, fraction]; `erodem pack` settles it)")
    container: AnyContainer | None = Field(
        None, description='{ diameter, height } (a cylinder) or { kind = "periodic", width, depth, height } [m]')
    grading: list[Fraction] | None = Field(None, min_length=1, description="fractions by mass")
    density: bounded(gt=0.0, unit="kg m-3") = Field(QUARTZ_DENSITY_KG_M3, description="grain density [kg m-3]")
    porosity: OpenUnit | None = Field(None, description="target porosity n0 [-]")
    preparation: choice(*PREPARATIONS) = Field(
        "settled", description="settled (stress-free gravity deposition), confined (the seed's: "
                               "at the target porosity in the closed container, lid fixed) or layered "
                               "(multi-layer under-compaction by a piston, [sample.layered])")
    lid_at_seepage: choice(*LID_AT_SEEPAGE) = Field(
        "removed", description="the lid when seepage starts: removed (open outlet), fixed, or a screen")
    screen_opening: Length | None = Field(
        None, description='[m] with lid_at_seepage = "screen": grains of smaller diameter pass; default '
                          "the geometric mean of the two sizes around the grading's widest gap")
    packing: Packing = Packing()
    layered: Layered = Layered()

    @model_validator(mode="after")
    def _layered_keys_need_layered(self):
        if "layered" in self.model_fields_set and self.preparation != "layered":
            raise ValueError(
                f"sample.layered: the layered preparation's keys, given with sample.preparation = "
                f"{self.preparation!r}; set sample.preparation = \"layered\" or remove [sample.layered]")
        return self

    @model_validator(mode="after")
    def _settling_keys_need_settled(self):
        # keys of the settled preparation's settling stages, which the other preparations
        # do not run: elsewhere they would be silently ignored
        why = {"raised_gravity_tol": "settles under raised gravity",
               "settling_timestep_safety": "has the settling stages"}
        for key, what in why.items():
            value = getattr(self.packing, key)
            if value is not None and self.preparation != "settled":
                raise ValueError(
                    f"sample.packing.{key} = {value:g}: only the settled preparation {what} "
                    f"(sample.preparation = {self.preparation!r} does not); "
                    f"remove it or set sample.preparation = \"settled\"")
        return self

    @field_validator("grading")
    @classmethod
    def _grading_sums_to_one(cls, grading):
        if grading is not None:
            total = sum(f.mass_fraction for f in grading)
            if abs(total - 1.0) > MASS_FRACTION_SUM_TOL:
                raise ValueError(f"grading mass fractions sum to {total:.6g}; they must sum to 1 "
                                 f"(within {MASS_FRACTION_SUM_TOL:g})")
        return grading

    @property
    def is_specimen_file(self) -> bool:
        """Whether ``file`` is a packed specimen (HDF5), to be loaded as it is."""
        return self.file is not None and Path(self.file).suffix.lower() in SPECIMEN_SUFFIXES

    def resolved_file(self, base_dir: str | Path | None) -> Path:
        """``file`` relative to ``base_dir`` (the scenario's folder); it must exist."""
        path = Path(self.file)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        if not path.exists():
            raise ScenarioError(problem("sample.file", str(path), "no such file"))
        return path

    def grading_spec(self) -> Grading:
        """The grading as a :class:`~erodem.config.grading.Grading`."""
        return Grading(self.grading)


# ------------------------------------------------------------------ [dem], [fluid], [coupling]
#: allowed values of dem.grain_order (erodem.specimen.order): "spatial", the grains sorted by
#: cell at the run's start (the default since 2026-12-24); "packed", the specimen file's
#: order (the runs before, bit for bit)
GRAIN_ORDERS = ("spatial", "packed")


class Dem(_Section):
    timestep: StepOrAuto = Field(DEFAULT_TIMESTEP_S, description='DEM time step [s], or "auto" '
                                 '(timestep_safety x the critical step of the current contacts)')
    timestep_safety: UnitFraction = Field(DEFAULT_RUN_TIMESTEP_SAFETY,
                                          description='with timestep = "auto": step / critical step [-]')
    contact_model: choice(*CONTACT_MODELS) = Field("linear", description="registered contact model")
    effective_modulus: bounded(gt=0.0, unit="Pa") = Field(DEFAULT_EFFECTIVE_MODULUS_PA, description="E* [Pa]")
    stiffness_ratio: Positive = Field(DEFAULT_STIFFNESS_RATIO, description="kappa* = kn/ks [-]")
    friction: NonNegative = Field(DEFAULT_FRICTION, description="grain friction coefficient [-]")
    wall_friction: NonNegative = Field(DEFAULT_FRICTION, description="wall friction coefficient [-]")
    local_damping: UnitDamping = Field(0.0, description="Cundall alpha [-]")
    normal_damping: UnitDamping = Field(0.0, description="beta_n [-]")
    shear_damping: UnitDamping = Field(0.0, description="beta_s [-]")
    fixed: Flag = Field(False, description="grains do not move (fixed-bed permeability runs)")
    force_timestep: Flag = Field(False, description="run even above the critical time step")
    fast_math: Flag = Field(False, description="the step's passes compiled with fast-math flags that keep "
                                               "the NaN checks: faster, other round-off (docs/performance.md)")
    grain_order: choice(*GRAIN_ORDERS) = Field(
        "packed", description="'spatial': the grains sorted by cell at the run's start, neighbours near in "
                               "memory (faster); 'packed': the specimen file's order (docs/performance.md)")
    threads: Count | None = Field(None, description="Numba threads (default: all)")


class Fluid(_Section):
    cell_size: Length = Field(5e-3, description="edge of the cubic fluid cells [m]")
    density: bounded(gt=0.0, unit="kg m-3") = Field(WATER_DENSITY_KG_M3, description="rho_f [kg m-3]")
    viscosity: bounded(gt=0.0, unit="Pa s") = Field(WATER_VISCOSITY_PA_S, description="mu_f [Pa s]")
    timestep: bounded(gt=0.0, unit="s") | None = Field(None, description="fluid step [s]; = interval x DEM step")
    porosity_method: Literal["exact", "polyhedron", "centroid"] = "exact"
    headroom: bounded(ge=0.0, unit="m") = Field(0.02, description="grain-free column above the sample [m]")
    mode: Literal["transient", "darcy"] = "transient"


class Coupling(_Section):
    interval: Count | None = Field(None, description="DEM steps per fluid step (default 100; "
                                                     'follows the step with dem.timestep = "auto")')
    drag: choice(*DRAG_LAWS) = Field("di_felice", description="registered drag law ('none': no drag)")
    drag_update: choice(*DRAG_UPDATES) = Field(
        DEFAULT_DRAG_UPDATE, description="'exchange': each grain's drag coefficient from the exchange's "
                                         "first step, held with its current velocity (CFDEM's coupling "
                                         "interval); 'step': the drag law every DEM step (docs/fluid.md "
                                         "section 11)"
    )
    porosity_rate: Literal["implicit", "exchange", "none"] = Field(
        "implicit", description="how grain motion enters the fluid's dn/dt (docs/fluid.md section 8)"
    )
    porosity_filter_time: bounded(ge=0.0, unit="s") | None = Field(
        None, description="[s] low-pass filter on the porosity the fluid sees; default 5e-4 s (docs/fluid.md section 8.3), 0 = off"
    )
    pressure_gradient_force: Flag = Field(
        True, description="grains feel -V grad p' (SPEC section 4); false: drag and buoyancy only, "
                          "the seed-comparison variant (docs/fluid.md section 9)"
    )


# ------------------------------------------------------------------ [loading], [output]
class ConstantGradient(_Section):
    kind: Literal["constant"]
    value: NonNegative = Field(description="hydraulic gradient i [-]")


class StepGradient(_Section):
    """i = start + step * floor((t - rest) / period) from t = rest on; i = 0 before (the rest).
    With hold_from, the steps from that gradient on are held hold_period each."""

    kind: Literal["steps"]
    start: NonNegative
    step: Number
    period: bounded(gt=0.0, unit="s") = Field(description="[s]")
    rest: bounded(ge=0.0, unit="s") = Field(
        0.0, description="a hold at i = 0 before the first step [s] (part of loading.duration): a "
                         "specimen packed not at rest settles under water, the fluid's drag on it, "
                         "before the ramp; the run's conclusion reads the steps after it "
                         "(docs/outputs.md, \"A rest before the ramp\")")
    hold_from: NonNegative | None = Field(
        None, description="the gradient of the first step held hold_period instead of period: that "
                          "step and every later one are held longer (a run that shares another's ramp "
                          "up to that step can start from its checkpoint there, benchmarks/"
                          "keep_step_checkpoints.py); none: every step is held period")
    hold_period: bounded(gt=0.0, unit="s") | None = Field(
        None, description="[s] the hold of the steps from hold_from on")

    @model_validator(mode="after")
    def _longer_hold(self):
        if (self.hold_from is None) != (self.hold_period is None):
            given, missing = ("hold_from", "hold_period") if self.hold_period is None else ("hold_period", "hold_from")
            raise ValueError(f"{given} is given without {missing}: give both (the first gradient held "
                             f"longer and its hold [s]) or neither")
        if self.hold_from is not None and longer_hold_step(self.start, self.step, self.hold_from) is None:
            raise ValueError(f"hold_from = {self.hold_from:g} is not a gradient of this ramp "
                             f"(start {self.start:g}, step {self.step:g}: start + k x step, k = 0, 1, ...)")
        return self


def longer_hold_step(start: float, step: float, hold_from: float) -> int | None:
    """The index k of the ramp's step whose gradient, start + k step (in decimal arithmetic on
    the numbers as written), is ``hold_from``; None where no step has it."""
    d = Decimal(repr(float(hold_from))) - Decimal(repr(float(start)))
    s = Decimal(repr(float(step)))
    if s == 0:
        return 0 if d == 0 else None
    k = d / s
    if k < 0 or k != k.to_integral_value():
        return None
    return int(k)


class TableGradient(_Section):
    """Piecewise-linear i(t) through (time, value) points; constant outside."""

    kind: Literal["table"]
    time: list[NonNegative] = Field(min_length=1, description="[s], increasing")
    value: list[NonNegative] = Field(min_length=1)

    @model_validator(mode="after")
    def _table(self):
        if len(self.time) != len(self.value):
            raise ValueError(f"time has {len(self.time)} entries but value has {len(self.value)}")
        if any(b <= a for a, b in zip(self.time, self.time[1:])):
            raise ValueError("time must be strictly increasing")
        return self


Gradient = Annotated[Union[ConstantGradient, StepGradient, TableGradient], Field(discriminator="kind")]
_GRADIENT_KINDS = {"constant": ConstantGradient, "steps": StepGradient, "table": TableGradient}
assert tuple(_GRADIENT_KINDS) == GRADIENT_KINDS  # the tags erodem.config.explain names


class Loading(_Section):
    gradient: Gradient
    duration: bounded(gt=0.0, unit="s") = Field(description="simulated time [s]")
    stop_after_failure: bounded(ge=0, integer=True) | None = Field(
        None, description="end the ramp this many gradient steps after the first whose skeleton deforms "
                          "(0: at the end of that step); none: run the whole duration. Only with "
                          "gradient.kind = \"steps\" (docs/outputs.md, \"Ending a ramp at the failure\")")

    @property
    def rest(self) -> float:
        """The hold at i = 0 before the ramp [s] (``gradient.rest``; 0 for a constant or tabled load)."""
        return float(getattr(self.gradient, "rest", 0.0))

    @model_validator(mode="after")
    def _rest_within_duration(self):
        rest = self.rest
        if rest >= self.duration:
            raise ValueError(f"gradient.rest = {rest:g} s: the hold at i = 0 must end before the run "
                             f"does (loading.duration = {self.duration:g} s, which includes the rest)")
        return self

    @model_validator(mode="after")
    def _stop_on_steps(self):
        if self.stop_after_failure is not None and self.gradient.kind != "steps":
            raise ValueError(
                f"stop_after_failure = {self.stop_after_failure}: counts gradient steps, so it needs "
                f"gradient.kind = \"steps\" (this gradient is {self.gradient.kind!r}); remove it")
        return self


class Output(_Section):
    interval: bounded(gt=0.0, unit="s") = Field(1e-3, description="time between series rows [s]")
    snapshot_interval: bounded(gt=0.0, unit="s") = Field(1e-2, description="time between 3-D snapshots [s]")
    checkpoint_interval: bounded(gt=0.0, unit="s") = Field(1e-2, description="time between checkpoints [s]")
    measurement_radius: Length | None = Field(
        None, description="radius of the 3 measurement spheres [m]; default 0.4 x diameter"
    )


# ------------------------------------------------------------------ the scenario
class Scenario(_Section):
    name: str = "erodem run"
    seed: bounded(ge=0, integer=True) = 1
    sample: Sample
    dem: Dem = Dem()
    fluid: Fluid = Fluid()
    coupling: Coupling = Coupling()
    loading: Loading | None = None
    output: Output = Output()

    @model_validator(mode="after")
    def _consistent_steps(self):
        if self.auto_timestep:
            if self.coupling.interval is not None:
                raise ValueError(
                    f"coupling.interval = {self.coupling.interval}: with dem.timestep = \"auto\" the "
                    f"DEM steps per fluid step follow the step (fluid.timestep / dem step); "
                    f"remove coupling.interval and set fluid.timestep instead")
            return self
        expected = self.exchange_interval * self.dem.timestep
        if self.fluid.timestep is not None and not math.isclose(
            self.fluid.timestep, expected, rel_tol=TIMESTEP_CONSISTENCY_RTOL
        ):
            raise ValueError(
                f"fluid.timestep = {self.fluid.timestep:g} s must equal coupling.interval x "
                f"dem.timestep = {self.exchange_interval} x {self.dem.timestep:g} = {expected:g} s"
            )
        return self

    @property
    def auto_timestep(self) -> bool:
        """Whether the DEM step is chosen automatically (``dem.timestep = "auto"``)."""
        return self.dem.timestep == AUTO

    @property
    def exchange_interval(self) -> int | None:
        """DEM steps per fluid step (``None`` with the automatic step: it follows the step)."""
        if self.auto_timestep:
            return None
        return self.coupling.interval if self.coupling.interval is not None else DEFAULT_EXCHANGE_INTERVAL

    @property
    def fluid_timestep(self) -> float:
        """The fluid step [s]: interval x DEM step, or with the automatic step
        ``fluid.timestep`` (default :data:`DEFAULT_FLUID_TIMESTEP_S`)."""
        if self.auto_timestep:
            return self.fluid.timestep if self.fluid.timestep is not None else DEFAULT_FLUID_TIMESTEP_S
        return self.exchange_interval * self.dem.timestep

    @property
    def reference_timestep(self) -> float:
        """A fixed DEM step [s] for what needs one before any contact exists (the
        packing's reference step): ``dem.timestep``, or the SPEC's 2e-7 s with "auto"."""
        return DEFAULT_TIMESTEP_S if self.auto_timestep else self.dem.timestep

    # ------------------------------------------------------------ what a command needs
    def require(self, purpose: str, base_dir: str | Path | None = None) -> "Scenario":
        """Check what ``purpose`` (:data:`PURPOSES`) needs beyond the schema; returns self.

        - ``"assess"``: ``sample.grading``;
        - ``"pack"``: a grain CSV in ``sample.file`` with the container, or container,
          grading and porosity; the grains smaller than the container;
        - ``"run"``: ``[loading]``; a packed specimen in ``sample.file``, or what
          ``"pack"`` needs;
        - ``"check"``: what ``"run"`` needs where the scenario has ``[loading]``, else
          what ``"pack"`` needs.

        With ``base_dir`` (the scenario's folder) ``sample.file`` must exist. Raises
        :class:`ScenarioError` listing every problem.
        """
        if purpose not in PURPOSES:
            raise ValueError(f"purpose = {purpose!r}: allowed: {', '.join(PURPOSES)}")
        if purpose == "check":
            purpose = "run" if self.loading is not None else "pack"
        s = self.sample
        problems = []
        if purpose == "assess":
            if s.grading is None:
                problems.append("sample.grading: required by `erodem assess` "
                                "(a list of { diameter = ..., mass_fraction = ... } [m])")
        elif s.file is not None:
            if purpose == "pack" and s.is_specimen_file:
                problems.append(problem("sample.file", s.file, "a packed specimen: there is nothing "
                                        "to pack (`erodem pack` settles a grain CSV or a grading)"))
            if purpose == "run" and not s.is_specimen_file:
                problems.append(problem("sample.file", s.file, "a grain CSV must be packed first: "
                                        "`erodem pack` settles it and writes the specimen HDF5; load that"))
            if not s.is_specimen_file and s.container is None:
                problems.append("sample.container: required with a grain CSV, which carries no "
                                "container ({ diameter, height } or { kind = \"periodic\", width, "
                                "height } [m])")
            if base_dir is not None:
                try:
                    s.resolved_file(base_dir)
                except ScenarioError as err:
                    problems.append(str(err))
        else:
            missing = [k for k in ("container", "grading", "porosity") if getattr(s, k) is None]
            if missing:
                problems.append(f"sample: to generate a specimen give {', '.join(missing)}; "
                                f"or give 'file' to load one")
            elif (fit := container_problem(s.container, s.grading_spec())):
                problems.append(fit)
            elif s.preparation == "layered" and (
                    thin := layered_problem(s.container, s.grading_spec(), s.layered.layers)):
                problems.append(thin)
        if purpose == "run" and self.loading is None:
            problems.append("loading: required by `erodem run` (gradient and duration)")
        if purpose == "run" and s.container is not None and s.container.periodic:
            problems += self._periodic_run_problems()
        if problems:
            raise ScenarioError("\n".join(f"  {p}" for p in problems) if len(problems) > 1 else problems[0])
        return self

    def _periodic_run_problems(self) -> list[str]:
        """What a run in the periodic cell needs of ``[fluid]`` and ``[output]``: whole
        fluid cells across each period, and no measurement spheres (its regions are
        slabs of the whole cross-section, docs/periodic.md)."""
        out = []
        c, h = self.sample.container, self.fluid.cell_size
        for key, length in c.lateral_keys.items():
            cells = round(length / h)
            if cells < 1 or abs(cells * h - length) > CELL_DIVISION_RTOL * length:
                out.append(problem("fluid.cell_size", h, f"must divide the periodic cell's "
                                   f"sample.container.{key} = {length:g} m (whole cells across a "
                                   f"period); e.g. {length / max(1, cells):g} m"))
        if self.output.measurement_radius is not None:
            out.append(problem("output.measurement_radius", self.output.measurement_radius,
                               "the periodic cell measures in three height slabs of its whole "
                               "cross-section, not spheres (docs/periodic.md); remove it"))
        return out

    # ------------------------------------------------------------ writing
    def to_toml_dict(self) -> dict:
        """The resolved scenario as a TOML document (``None`` left out; ``[sample.layered]``
        only with ``sample.preparation = "layered"``, which alone accepts it)."""
        doc = self.model_dump(mode="json", exclude_none=True)
        if self.sample.preparation != "layered":
            doc["sample"].pop("layered", None)
        return doc

    def to_toml(self) -> str:
        """The resolved scenario as TOML text (every default filled in)."""
        from erodem.config.toml import dumps

        return dumps(self.to_toml_dict())


def grains_fit(diameter: float, height: float, grading: Grading, field: str = "sample.grading") -> str | None:
    """The problem when a grain is not smaller than the container, else ``None``."""
    limit = min(diameter, height)
    for k, f in enumerate(grading.fractions):
        if f.d_max >= limit:
            key = f"{field}[{k}].diameter{'' if f.is_single else '_max'}"
            return problem(key, f.d_max, f"a grain must be smaller than the container (diameter "
                                         f"{diameter:g} m, height {height:g} m); allowed: < {limit:g} m")
    return None


def container_problem(container, grading: Grading, field: str = "sample.grading") -> str | None:
    """The problem when ``grading``'s grains do not fit ``container`` (a :class:`Container`
    or :class:`PeriodicContainer`), else ``None``: smaller than the cylinder, or in the
    periodic cell lower than the height and, across each period, the minimum image
    unique (:func:`periodic_cell_problem`)."""
    if not container.periodic:
        return grains_fit(container.diameter, container.height, grading, field)
    for k, f in enumerate(grading.fractions):
        if f.d_max >= container.height:
            key = f"{field}[{k}].diameter{'' if f.is_single else '_max'}"
            return problem(key, f.d_max, f"a grain must be lower than the container (height "
                                         f"{container.height:g} m); allowed: < {container.height:g} m")
    return periodic_cell_problem(container, max(f.d_max for f in grading.fractions))


def periodic_skin(largest_diameter: float) -> float:
    """The largest Verlet skin [m] an engine on grains up to ``largest_diameter`` [m] may
    take: the engine's is :data:`ENGINE_SKIN_FRACTION` x the smallest diameter it is
    built on (the settled preparation builds its first engine on the skeleton alone), so
    at most that fraction of the largest diameter."""
    return ENGINE_SKIN_FRACTION * largest_diameter


def periodic_cell_problem(container, largest_diameter: float) -> str | None:
    """The problem when the periodic ``container`` is too narrow for the minimum image
    (a grain must never meet two images of one partner): each period must exceed
    2 x (largest diameter + :func:`periodic_skin`), the rule of
    :meth:`erodem.domain.periodic.PeriodicCell.check_minimum_image`; else ``None``."""
    skin = periodic_skin(largest_diameter)
    need = 2.0 * (largest_diameter + skin)
    for key, length in container.lateral_keys.items():
        if not length > need:
            return problem(f"sample.container.{key}", length,
                           f"a periodic cell must be wider than 2 x (largest grain diameter "
                           f"{largest_diameter:g} m + neighbour skin {skin:g} m) = {need:g} m, or a "
                           f"grain would touch two images of one partner (minimum image); "
                           f"allowed: > {need:g} m")
    return None


# ------------------------------------------------------------------ loading
def load_scenario(source: str | Path | dict, purpose: str = "run") -> Scenario:
    """Read, validate and check a scenario for ``purpose`` (see :meth:`Scenario.require`).

    ``source`` is a TOML file or a dict (a parsed document). A file's folder is where
    ``sample.file`` is looked for.
    """
    base_dir = None
    if isinstance(source, dict):
        data, where = source, "scenario"
    else:
        path = Path(source)
        where, base_dir = str(path), path.parent
        if not path.exists():
            raise ScenarioError(f"{where}: no such file")
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as err:
            raise ScenarioError(f"{where}: not valid TOML: {err}") from None
        except OSError as err:
            raise ScenarioError(f"cannot read scenario {where}: {err.strerror}") from None
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as err:
        lines = explain(err, model=Scenario)
        raise ScenarioError("\n".join([f"{where}: {len(lines)} problem(s)"] + [f"  {x}" for x in lines])) from None
    try:
        return scenario.require(purpose, base_dir)
    except ScenarioError as err:
        raise ScenarioError(f"{where}: {err}" if "\n" not in str(err) else f"{where}:\n{err}") from None


def parse_scenario_text(text: str, purpose: str = "run") -> Scenario:
    """Validate a scenario given as TOML text."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"scenario: not valid TOML: {err}") from None
    return load_scenario(data, purpose)


