r"""What the preparations share (docs/specimen.md): the cost estimate and its refusal,
the packing report (:class:`PackingReport`), the packed :class:`Specimen` and its
:class:`ContactHistory`, :func:`make_engine`, and the helpers every preparation builds its
stages from - gravity, friction, stiffness and lid setters, radius expansion
(:func:`_grow`), placement, the report's measurements.

The preparations themselves live in modules named after them:
:mod:`erodem.specimen.settled`, :mod:`erodem.specimen.confined` and
:mod:`erodem.specimen.layered`; :func:`erodem.specimen.pack.generate` dispatches on
``SampleSpec.preparation``. Every stage is run by the stage runner
(:class:`~erodem.specimen.settling.StageRunner`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from dataclasses import asdict, dataclass, field

import numba
import numpy as np
from scipy.spatial import cKDTree

from erodem.contact.linear import LinearContactModel
from erodem.domain.walls import WallSet
from erodem.engine import DEMEngine
from erodem.specimen import measure
from erodem.specimen.grading import SpecimenError
from erodem.specimen.placement import (
    fines_pass_skeleton,
    place,
    place_among,
    size_groups,
)
from erodem.specimen.resume import journaled
from erodem.specimen.settling import (
    PLATEAU_GAIN,
    PLATEAU_GRAVITY_TIMES,
    StageRecord,
    StageRunner,
)
from erodem.specimen.spec import (
    DemSettings,
    LayeredParameters,
    PackingParameters,
    SampleSpec,
)
from erodem.state import ParticleState
from erodem.units import GRAVITY_M_S2, WATER_DENSITY_KG_M3

log = logging.getLogger(__name__)

# ------------------------------------------------------------------ estimates
#: bytes per grain of ParticleState (12 arrays: 6 x 3 float64, 3 float64, int32, uint8, int64)
STATE_BYTES_PER_GRAIN = 6 * 24 + 3 * 8 + 4 + 1 + 8
#: bytes per grain of the engine's own arrays (fluid, drag, springs, mass, wall history, x_build)
ENGINE_BYTES_PER_GRAIN = 3 * 24 + 6 * 8 + 3 * 32 + 24
#: bytes per grain and thread of the pair pass buffers (force + moment)
THREAD_BUFFER_BYTES_PER_GRAIN = 2 * 24
#: Verlet pairs (gap < skin) per grain in a dense packing, with margin
PAIRS_PER_GRAIN = 10
#: bytes per listed pair (col, first, shear[3], half overlap, normal force, k_n, k_s)
BYTES_PER_PAIR = 8 + 8 + 24 + 8 + 8 + 8 + 8
#: the list rebuild holds the old and the new list (x 2) plus numpy temporaries
MEMORY_SAFETY_FACTOR = 3.0
#: refuse when the estimate exceeds this share of the available memory
MEMORY_USABLE_FRACTION = 0.8
#: measured packing throughput [particle-steps / s / thread] on the development machine
#: (examples/test-model.toml, sifted protocol with staged settling: 7,426 grains x
#: 608,300 steps in 508 s on 2 threads = 8.9e6 per second; the dense fines bed costs
#: more per step than the uniform protocol's loose one, 1.25e7)
THROUGHPUT_PER_THREAD = 4.4e6
#: steps a specimen typically takes (deposition, compaction 200k, staged settling and
#: the final cycles), measured with the test model (608,300)
TYPICAL_PACKING_STEPS = 610_000
#: steps the confined preparation typically takes (growth, relax, confined and final
#: stages), measured with the test model (28,200: 25,200 of them growth) and rounded up
TYPICAL_CONFINED_STEPS = 40_000
#: steps the layered preparation typically takes per layer (placement, growth or piston, hold):
#: measured on the experiment's element (examples/experiment-element.toml, 6 layers in
#: 1,393,800 steps, 2026-12-23); the layered test specimen of
#: tests/verification/test_layered_preparation.py took 114k a layer (3 layers in 342k)
TYPICAL_LAYER_STEPS = 230_000
#: after the last layer, the settling under the submerged weight and the final cycles take this
#: many of ``max_steps`` (each stage's budget): both ran to their budgets on that test specimen
#: (200k + 200k), and on an element of 10 mm grains neither can end by a stall (the window, 20
#: gravity times of the largest grain, 4.0M steps on the experiment's element, exceeds the
#: default budget of 2M)
TYPICAL_LAYERED_SETTLING_BUDGETS = 2
#: the layered preparation's typical steps at the default layers and budgets
TYPICAL_LAYERED_STEPS = (LayeredParameters().layers * TYPICAL_LAYER_STEPS
                         + TYPICAL_LAYERED_SETTLING_BUDGETS * PackingParameters().max_steps)
#: steps between overlap checks during one growth stage
STAGE_CHECK_STEPS = 100
#: a grain that waits for its own growth (a layer's fines while its skeleton grows) and is
#: squeezed between growing grains past this overlap over its radius is shrunk (below): the
#: engine stops a run at an overlap of 0.5 r (``erodem.engine.RUNAWAY_OVERLAP_RATIO``), and a
#: fine caught between two coarse grains growing in a periodic layer has nowhere to go (the
#: experiment's element: a 0.55 mm fine crushed at step 94,100 of its first layer)
SQUEEZED_OVERLAP_RATIO = 0.2
#: the squeezed waiting grain's radius is multiplied by this; it grows back to its size in
#: its own growth phase
SQUEEZED_SHRINK = 0.5
#: a waiting grain is shrunk only while its radius stays at or above this share of its final
#: one, so once from the placement's 0.8 (``DEFAULT_INITIAL_RADIUS_SCALE``): halving it
#: again and again let the experiment element crush a fine at 3.4 um after six halvings (step
#: 591,151, 2026-12-23), and every halving lowers the packing's step with the fine's mass
SQUEEZED_FLOOR = 0.4
#: a waiting grain still squeezed at the floor is moved to a free spot in the band of the
#: waiting grains' centres: candidates drawn per batch, batches tried before the move is
#: given up (the grain then stays, shrunk, and the engine's runaway check stands)
RELOCATION_BATCH = 256
RELOCATION_BATCHES = 64
#: with the servo, the lid is lifted this many largest-grain diameters above the
#: sample while it settles (a free top surface)
LID_CLEARANCE_DIAMETERS = 1.0
#: budget of the frictionless fines bed's elastic unloading from the raised gravity
#: to g, as a share of ``compaction_steps`` (it only has to follow the load down;
#: a frictionless bed keeps sloshing at a ratio of ~1e-2 and never stops by itself)
UNLOADING_STEPS_SHARE = 0.25
#: solid fraction of the loose placement the skeleton is deposited from (random
#: sequential addition jams near 0.38 in bulk, less in narrow tubes)
DEPOSITION_SOLID_FRACTION = 0.2
#: the deposition container is made this much taller when the placement does not fit
DEPOSITION_HEIGHT_RETRY = 1.25
#: most placement retries (radius scale x retry factor each)
MAX_PLACEMENT_TRIES = 40


@dataclass(frozen=True)
class Estimate:
    """What a request will cost, before anything is allocated.

    Attributes
    ----------
    counts : tuple of int
        Expected grains per fraction.
    memory_bytes : int
        Peak memory of packing [B].
    available_bytes : int
        Memory available on this machine [B].
    packing_time_s : float
        Rough packing wall time [s]: the preparation's typical steps (``TYPICAL_PACKING_STEPS``,
        ``TYPICAL_CONFINED_STEPS``, or ``TYPICAL_LAYER_STEPS`` a layer and
        ``TYPICAL_LAYERED_SETTLING_BUDGETS`` x ``max_steps``) x N / throughput.
    threads : int
    """

    counts: tuple[int, ...]
    memory_bytes: int
    available_bytes: int
    packing_time_s: float
    threads: int

    @property
    def grains(self) -> int:
        return int(sum(self.counts))

    @property
    def fits(self) -> bool:
        return self.memory_bytes <= MEMORY_USABLE_FRACTION * self.available_bytes

    def message(self) -> str:
        return (
            f"about {self.grains:,} grains ({', '.join(f'{c:,}' for c in self.counts)} by fraction), "
            f"{self.memory_bytes / 2**30:.2f} GiB of memory (available: "
            f"{self.available_bytes / 2**30:.2f} GiB), packing time about "
            f"{_human_time(self.packing_time_s)} on {self.threads} thread(s)"
        )


def available_memory_bytes() -> int:
    """MemAvailable from /proc/meminfo [B], else the physical memory."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def estimate(spec: SampleSpec, *, threads: int | None = None) -> Estimate:
    """Grain count per fraction, memory and packing time of ``spec`` (nothing allocated)."""
    spec.validate()
    threads = int(threads or numba.get_num_threads())
    counts = tuple(int(round(c)) for c in spec.grading.expected_counts(spec.solid_volume))
    n = sum(counts)
    per_grain = (STATE_BYTES_PER_GRAIN + ENGINE_BYTES_PER_GRAIN
                 + threads * THREAD_BUFFER_BYTES_PER_GRAIN + PAIRS_PER_GRAIN * BYTES_PER_PAIR)
    memory = int(MEMORY_SAFETY_FACTOR * per_grain * n)
    steps = {"confined": TYPICAL_CONFINED_STEPS,
             "layered": (spec.layered.layers * TYPICAL_LAYER_STEPS
                         + TYPICAL_LAYERED_SETTLING_BUDGETS * spec.packing.max_steps),
             }.get(spec.preparation, TYPICAL_PACKING_STEPS)
    seconds = steps * n / (THROUGHPUT_PER_THREAD * threads)
    return Estimate(counts, memory, available_memory_bytes(), seconds, threads)


def check_resources(est: Estimate, force: bool = False) -> None:
    """Refuse (``SpecimenError``) a request beyond this machine's memory unless ``force``."""
    if not est.fits and not force:
        raise SpecimenError(
            f"sample: specimen too large for this machine: {est.message()}. Use a smaller "
            f"container or coarser grading, or pass force=True (`erodem pack --force`) to try anyway"
        )


# ------------------------------------------------------------------ results
@dataclass
class PackingReport:
    """What packing achieved (all lengths in m, times in s)."""

    counts: dict[str, int]
    mass_fractions: dict[str, float]
    porosity: float
    target_porosity: float
    sample_height: float
    band_edges: list[float]
    band_porosity: list[float]
    coordination_number: float
    contacts: int
    wall_contacts: int
    max_overlap_ratio: float
    unbalanced_force_ratio: float
    unbalanced_force_ratio_by_fraction: dict[str, float]
    lid_height: float
    steps: int
    growth_steps: int
    settle_steps: int
    wall_time_s: float
    initial_radius_scale: float
    packing_timestep: float
    final_timestep: float
    threads: int
    lid_removed: bool
    converged: bool
    note: str = ""
    #: largest grain speed [m s-1] (translation, and rotation x radius) at the last
    #: check, before the velocities are set to zero
    max_speed: float = float("nan")
    #: the preparation (``sample.preparation``): "settled" or "confined"
    preparation: str = "settled"
    #: one record per stage (:class:`StageRecord` as a dict): name, steps, simulated
    #: time [s], wall time [s], step [s], gravity and stiffness factors, first and
    #: last unbalanced-force ratio, why it ended ("criterion", "plateau", "budget")
    stages: list = field(default_factory=list)
    #: mean stress in the sample at the end [Pa] (trace of the contacts' Love-Weber
    #: stress / 3 over pi R^2 H_sample; locked in by the confined preparation, the
    #: weight's alone for a settled one), summed wall normal forces [N] by wall, the
    #: finest size group's share of the solid volume by height band
    locked_in_stress: float = 0.0
    wall_normal_forces: dict = field(default_factory=dict)
    fines_share_by_band: list = field(default_factory=list)
    #: the effective stress partitioned by fraction (:func:`erodem.specimen.stress.stress_partition`
    #: as a dict: ``share_by_fraction``, ``alpha``, ``terzaghi_gradient``,
    #: ``skempton_brogan_gradient``, ...); empty for files written before it
    stress_partition: dict = field(default_factory=dict)
    #: the specimen's submerged self-weight stress at mid-height [Pa],
    #: (1 - n) (rho_s - rho_w) g H_sample / 2, the scale of the locked-in stress (issue 22:
    #: a layered specimen's at most 10 x it); nan for files written before it
    self_weight_stress: float = float("nan")
    #: the layered preparation's layers, bottom first: grains, target and reached piston
    #: height [m], the piston's largest stress [Pa], how its compaction ended, the lid's
    #: stress after the hold [Pa]; empty for the other preparations
    layers: list = field(default_factory=list)
    #: the finest size group's share of grains that touch nothing at the end (rattlers, or
    #: fines falling free through the skeleton), and whether the fines pass the skeleton's
    #: tightest pore throats (0.155 x its smallest diameter: then loose fines sift down
    #: through it under gravity; docs/specimen.md, "A soil whose fines pass its skeleton");
    #: nan / None for one size group and for files written before them
    fines_without_contact: float = float("nan")
    fines_pass_skeleton: bool | None = None

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "PackingReport":
        return cls(**d)

    def table(self) -> str:
        """Human-readable report."""
        lines = ["packing report"]
        total = sum(self.counts.values())
        for name, c in self.counts.items():
            lines.append(f"  {name:<16s} {c:>9,d} grains  mass fraction {self.mass_fractions[name]:.4f}")
        lines.append(f"  {'total':<16s} {total:>9,d} grains")
        lines.append(f"  porosity         {self.porosity:.4f} (target {self.target_porosity:.4f}), "
                     f"sample height {self.sample_height * 1e3:.3f} mm")
        for k, n in enumerate(self.band_porosity):
            lo, hi = self.band_edges[k], self.band_edges[k + 1]
            lines.append(f"    band {lo * 1e3:7.2f}-{hi * 1e3:7.2f} mm: porosity {n:.4f}")
        lines.append(f"  coordination Z   {self.coordination_number:.3f} ({self.contacts:,} contacts, "
                     f"{self.wall_contacts:,} wall contacts)")
        lines.append(f"  max overlap      {self.max_overlap_ratio:.3e} x smaller radius")
        lines.append(f"  max grain speed  {self.max_speed:.3e} m/s (at the last check; then set to 0)")
        by = ", ".join(f"{k} {v:.2e}" for k, v in self.unbalanced_force_ratio_by_fraction.items())
        lines.append(f"  unbalanced force {self.unbalanced_force_ratio:.3e} (mean ratio; by fraction: {by})")
        lines.append(f"  steps            {self.steps:,} ({self.growth_steps:,} deposition and growth, "
                     f"{self.settle_steps:,} settling); dt {self.packing_timestep:.3g} s packing, "
                     f"{self.final_timestep:.3g} s final")
        lines.append(f"  wall time        {self.wall_time_s:.1f} s on {self.threads} thread(s)")
        lines.append(f"  lid              {'removed' if self.lid_removed else 'on'} "
                     f"(at {self.lid_height * 1e3:.3f} mm)")
        lines.append(f"  equilibrium      {'reached' if self.converged else 'NOT reached'}"
                     + (f" ({self.note})" if self.note else ""))
        lines.append(f"  preparation      {self.preparation}")
        walls = ", ".join(f"{k} {v:.4g} N" for k, v in self.wall_normal_forces.items())
        lines.append(f"  locked-in stress {self.locked_in_stress:.4g} Pa (mean stress); wall normal "
                     f"forces {walls}")
        lines.append("  fines share      " + " / ".join(f"{x:.3f}" for x in self.fines_share_by_band)
                     + " of the solid by band, bottom to top")
        if self.fines_without_contact == self.fines_without_contact:
            passing = ("; they pass the skeleton's pore throats, so loose fines sift down through it "
                       "under gravity" if self.fines_pass_skeleton else "")
            lines.append(f"  fines free       {100 * self.fines_without_contact:.1f} % of the finest grains "
                         f"touch nothing{passing}")
        if self.self_weight_stress == self.self_weight_stress and self.self_weight_stress > 0.0:
            lines.append(f"  self weight      {self.self_weight_stress:.4g} Pa at mid-height (submerged); "
                         f"locked-in stress {self.locked_in_stress / self.self_weight_stress:.3g} x it")
        for lay in self.layers:
            lines.append(f"    layer {lay['layer']}: {lay['grains']:,} grains, piston to "
                         f"{lay['reached_height'] * 1e3:.3f} mm (target {lay['target_height'] * 1e3:.3f} mm, "
                         f"{lay['ended']}), largest stress {lay['max_piston_stress']:.4g} Pa")
        sp = self.stress_partition
        if sp:
            def num(x):
                return "n/a" if x is None else f"{x:.3f}"
            shares = ", ".join(f"{k} {num(v)}" for k, v in sp["stress_share_by_fraction"].items())
            lines.append(f"  stress share     {shares} of p' (Love-Weber, by fraction); alpha "
                         f"{num(sp['alpha'])}: i_c Terzaghi {num(sp['terzaghi_gradient'])}, "
                         f"Skempton-Brogan {num(sp['skempton_brogan_gradient'])}")
        if self.stages:
            lines.append("  stages")
            for st in self.stages:
                lines.append("    " + StageRecord(**st).line())
        return "\n".join(lines)


@dataclass
class ContactHistory:
    """The shear springs of a packed specimen [N], so that it is still at rest when a
    new engine is built on it (without them every contact would start with no
    friction force and the sample would slump).

    Attributes
    ----------
    pair_first, pair_second : int64[P]
        Grain indices (in the specimen's grain order) of the pairs with a history.
    pair_shear : float64[P, 3]
        Shear force of each pair in the engine's convention for (first, second) [N].
    wall_shear : dict of str -> float64[n, 3]
        Shear force of each grain on each named wall [N].
    """

    pair_first: np.ndarray
    pair_second: np.ndarray
    pair_shear: np.ndarray
    wall_shear: dict[str, np.ndarray]

    @classmethod
    def capture(cls, engine: DEMEngine) -> "ContactHistory":
        nb = engine.neighbors
        keep = np.any(nb.shear != 0.0, axis=1)
        walls = {w.name: engine.plane_shear[k].copy() for k, w in enumerate(engine.walls.planes)}
        walls.update({w.name: engine.cyl_shear[k].copy() for k, w in enumerate(engine.walls.cylinders)})
        return cls(nb.first[keep].astype(np.int64), nb.col[keep].astype(np.int64),
                   nb.shear[keep].copy(), walls)

    def apply(self, engine: DEMEngine) -> None:
        """Set these histories on ``engine`` (same grains, same order).

        Pairs are matched by their grain indices (a pair listed the other way round
        gets the opposite shear force); pairs the new list does not hold are dropped,
        and so are the histories of inactive walls.
        """
        nb, n = engine.neighbors, engine.state.n
        if self.wall_shear and next(iter(self.wall_shear.values())).shape[0] != n:
            raise ValueError(f"contact history of {next(iter(self.wall_shear.values())).shape[0]} "
                             f"grains for an engine of {n}")
        shear = np.zeros((nb.n_pairs, 3))
        if self.pair_first.size and nb.n_pairs:
            saved = self.pair_first * n + self.pair_second
            order = np.argsort(saved)
            saved = saved[order]
            first, col = nb.first.astype(np.int64), nb.col.astype(np.int64)
            for key, sign in ((first * n + col, 1.0), (col * n + first, -1.0)):
                pos = np.minimum(np.searchsorted(saved, key), saved.size - 1)
                hit = saved[pos] == key
                shear[hit] = sign * self.pair_shear[order[pos[hit]]]
        nb.set_history(shear)
        for k, w in enumerate(engine.walls.planes):
            if w.active and w.name in self.wall_shear:
                engine.plane_shear[k] = self.wall_shear[w.name]
        for k, w in enumerate(engine.walls.cylinders):
            if w.active and w.name in self.wall_shear:
                engine.cyl_shear[k] = self.wall_shear[w.name]


@dataclass
class Specimen:
    """A packed specimen: grains, container (lid on unless removed), request, report,
    and the contact shear histories (``None`` for a sample file without them)."""

    state: ParticleState
    walls: WallSet
    spec: SampleSpec
    report: PackingReport
    dem: DemSettings = field(default_factory=DemSettings)
    contacts: ContactHistory | None = None


def make_engine(specimen: Specimen, *, dt: float | None = None, local_damping: float = 0.0,
                **kwargs) -> DEMEngine:
    """A :class:`DEMEngine` on the specimen's grains and walls with its DEM settings and
    contact histories."""
    d = specimen.dem
    model = LinearContactModel(effective_modulus=d.effective_modulus, stiffness_ratio=d.stiffness_ratio)
    engine = DEMEngine(specimen.state, specimen.walls, model, dt=dt or d.timestep,
                       local_damping=local_damping, **kwargs)
    if specimen.contacts is not None:
        specimen.contacts.apply(engine)
    return engine



# ------------------------------------------------------------------ helpers
def growth_phases(radius: np.ndarray) -> list[np.ndarray]:
    """Masks of the skeleton (all size groups but the finest) and of the fines (the
    finest group); one all-skeleton mask for a single group.

    The skeleton is deposited first and the fines are grown in its voids: growing
    all grains together in a narrow tube built rings of coarse grains with fines
    caught between them and the wall that lock in hoop forces thousands of times the
    sample weight (measured on the test model: 1254 N on the wall, 0.21 N sample).
    """
    groups = size_groups(radius)
    if len(groups) == 1:
        return [np.ones(radius.size, dtype=bool)]
    fines = np.zeros(radius.size, dtype=bool)
    fines[groups[-1]] = True
    return [~fines, fines]


def fines_sifted(placement: str, r_fines: np.ndarray, r_skeleton: np.ndarray) -> bool:
    """Whether the fines are placed sifted (from the bottom voids up) or spread through
    the skeleton: ``placement`` "sifted" / "uniform", or "auto": sifted when the largest
    fine passes the tightest pore throat of the smallest skeleton grains
    (:func:`~erodem.specimen.placement.fines_pass_skeleton`), since a skeleton that
    cannot hold its fines lets them sift down under gravity."""
    if placement != "auto":
        return placement == "sifted"
    return fines_pass_skeleton(2.0 * float(r_fines.max()), 2.0 * float(r_skeleton.min()))


def growth_step(radius: np.ndarray, growing: np.ndarray, overlap_ratio: float) -> float:
    """Growth factor eps of one stage (radii x (1 + eps)) so that it creates an overlap
    of at most ``overlap_ratio`` x the smaller radius: between two growing grains
    eps (r_i + r_j) / min(r_i, r_j), between a growing and a fixed-size grain
    eps r_i / r_j."""
    rg = radius[growing]
    worst = 1.0 + rg.max() / rg.min()
    if not growing.all():
        worst = max(worst, rg.max() / radius[~growing].min())
    return overlap_ratio / worst


#: the deposition's budget covers at least this many times the top grain's fall time
#: (measured on the CFDEM Ergun set-up, 9,875 equal 1 mm grains from a loose column 2.75 x
#: the sample height: the 200,000 steps of ``deposition_steps`` ended with the column still
#: falling, at a ratio of 0.49; the fall, the impact and the rough rest of 1e-2 take about 3)
DEPOSITION_FALL_TIMES = 3.0


def deposition_budget(steps: int, drop: float, gravity_factor: float, local_damping: float,
                      dt: float) -> int:
    """Steps of the deposition: ``steps`` (``deposition_steps``), or more when the grains'
    fall needs it.

    The top grain falls ``drop`` [m] (the loose column's height above the container's)
    under ``gravity_factor`` x g, slowed by Cundall's local damping to (1 - alpha) of it
    (the damping force alpha |F| opposes a free fall): t = sqrt(2 drop / ((1 - alpha) f g)).
    The budget is at least ``DEPOSITION_FALL_TIMES`` x t / ``dt`` [s] - a physical time, not
    a step count, since the step moves with the grains' size and stiffness.
    """
    g = gravity_factor * float(np.linalg.norm(GRAVITY_M_S2)) * (1.0 - local_damping)
    if drop <= 0.0 or g <= 0.0:
        return int(steps)
    fall = math.sqrt(2.0 * drop / g)
    return max(int(steps), int(math.ceil(DEPOSITION_FALL_TIMES * fall / dt)))


def submerged_gravity_factor(density: float) -> float:
    """(1 - rho_w / rho_s): the submerged weight / the dry weight of grains of
    ``density`` [kg m-3] in water (``WATER_DENSITY_KG_M3``), the load a saturated
    sample's contacts carry at rest."""
    return 1.0 - WATER_DENSITY_KG_M3 / density


def settling_gravity_factors(factor: float, stages: int) -> list[float]:
    """Gravity multiples of the settling stages: ``factor``, then geometric steps to 1."""
    if factor <= 1.0:
        return [1.0]
    return [factor ** (1.0 - k / stages) for k in range(stages)] + [1.0]


def stiffening_factors(factor: float, stages: int) -> list[float]:
    """Stiffness multiples of the stiffening stages: geometric from ``factor`` (after the
    first step) to 1 in ``stages`` steps."""
    if factor >= 1.0:
        return [1.0]
    return [factor ** (1.0 - k / stages) for k in range(1, stages)] + [1.0]


def _set_friction(engine: DEMEngine, grains: float, walls: float) -> None:
    """Grain-grain and grain-wall friction coefficients [-]."""
    engine.state.friction[:] = grains
    for w in engine.walls.planes + engine.walls.cylinders:
        w.friction = walls


def _set_gravity(engine: DEMEngine, factor: float) -> None:
    """Gravity: ``factor`` x g [m s-2] (0: off)."""
    engine.gravity[:] = factor * np.asarray(GRAVITY_M_S2)


def _set_modulus(engine: DEMEngine, model: LinearContactModel, factor: float) -> None:
    """Contact stiffness: ``factor`` x the run's effective modulus ``model``."""
    engine.set_contact_model(dataclasses.replace(
        model, effective_modulus=factor * model.effective_modulus))


def _set_lid(engine: DEMEngine, height: float) -> None:
    """Put the lid at ``height`` [m] above the bottom."""
    lid, bottom = engine.walls["lid"], engine.walls["bottom"].point[2]
    lid.point = (lid.point[0], lid.point[1], bottom + height)


def _scale_lid(engine: DEMEngine, factor: float) -> None:
    """Move the lid to ``factor`` x its height above the bottom [m]."""
    _set_lid(engine, factor * (engine.walls["lid"].point[2] - engine.walls["bottom"].point[2]))


@journaled
def _grow(runner: "StageRunner", r_final: np.ndarray, growing: np.ndarray, pk, servo: bool | None = None) -> None:
    """Radius expansion of the ``growing`` grains to ``r_final`` [m] (the others keep
    their size): stages of (1 + eps) (:func:`growth_step`), each cycled until the
    overlaps are below the bound (at most ``stage_steps``); when they stay above it
    (jammed) and ``lid_servo`` is on, the container height grows with the solid volume."""
    engine = runner.engine
    state = engine.state
    current = float(np.min(state.radius[growing] / r_final[growing])) if growing.any() else 1.0
    eps = growth_step(r_final, growing, pk.growth_overlap_ratio)
    # grains below their size that do not grow now: they grow in a later phase
    waiting = ~growing & (state.radius < r_final)
    start = runner.begin()
    first = float("nan")
    resumed = runner.journal.resume_loop()
    if resumed is not None:  # a resumed packing: the growth goes on where it was saved
        start, current, first = runner.resumed_start(resumed["start"]), resumed["current"], resumed["first"]
    log.info("growth of %d grains from %.3g of their size (step %d, %d waiting)", int(growing.sum()), current,
             engine.steps, int(waiting.sum()))
    while current < 1.0:
        current = min(1.0, current * (1.0 + eps))
        before = float(np.sum(state.radius**3))
        radius = state.radius.copy()
        # each grain from where it is: a grain shrunk while it waited (below) catches up
        # with the others, which do not shrink back to it (for a uniform start, the same)
        radius[growing] = np.maximum(radius[growing], r_final[growing] * current)
        engine.set_radii(radius)
        _relieve_squeezed(engine, waiting, r_final, pk)
        growth = float(np.sum(state.radius**3)) / before  # solid volume ratio
        done = 0
        while done < pk.stage_steps:
            k = min(STAGE_CHECK_STEPS, pk.stage_steps - done)
            runner.run(k)
            done += k
            _relieve_squeezed(engine, waiting, r_final, pk)
            if measure.max_overlap_ratio(engine) <= pk.max_overlap_ratio:
                break
        else:
            if (pk.lid_servo if servo is None else servo):  # jammed: the container grows
                _scale_lid(engine, growth)
        runner.report("growth", current)
        if first != first:
            first = engine.unbalanced_force_ratio()
        runner.journal.maybe_save("growth", lambda: {"start": runner.saved_start(start),
                                                     "current": current, "first": first})
    runner.end("growth", start, first, engine.unbalanced_force_ratio(), "criterion")


def _relieve_squeezed(engine: DEMEngine, waiting: np.ndarray, r_final: np.ndarray, pk) -> tuple[int, int]:
    """Relieve the ``waiting`` grains that overlap a neighbour by more than
    ``SQUEEZED_OVERLAP_RATIO`` x their radius (the overlaps of the listed pairs at the grains'
    positions now): each is shrunk by ``SQUEEZED_SHRINK`` while that keeps it at or above
    ``SQUEEZED_FLOOR`` x its final radius ``r_final`` [m], and moved to a free spot
    (:func:`_free_spot`, within the band of the waiting grains' centres widened by its
    diameter) once it is there; a wall pressed into it counts as a neighbour
    (:func:`_wall_overlap`). The step is lowered to ``timestep_safety`` x the
    critical one where the smaller grains need it (until the next
    :meth:`StageRunner.choose_timestep`, after they have grown back). Returns (shrunk, moved).
    Nothing is read or changed without waiting grains (the settled and confined preparations
    have none). The move depends only on the state and the step count, so a packing resumed
    from its journal repeats it."""
    if not waiting.any():
        return 0, 0
    s, nb = engine.state, engine.neighbors
    i, j = nb.first.astype(np.int64), nb.col.astype(np.int64)
    near = waiting[i] | waiting[j]
    i, j = i[near], j[near]
    d = s.x[j] - s.x[i]
    if engine.cell is not None:
        d = engine.cell.separation(d)
    overlap = s.radius[i] + s.radius[j] - np.sqrt(np.einsum("ij,ij->i", d, d))
    w = np.flatnonzero(waiting)
    squeezed = np.unique(np.concatenate([
        i[waiting[i] & (overlap > SQUEEZED_OVERLAP_RATIO * s.radius[i])],
        j[waiting[j] & (overlap > SQUEEZED_OVERLAP_RATIO * s.radius[j])],
        w[_wall_overlap(engine, w) > SQUEEZED_OVERLAP_RATIO * s.radius[w]]]))
    if not squeezed.size:
        return 0, 0
    shrink = s.radius[squeezed] * SQUEEZED_SHRINK >= SQUEEZED_FLOOR * r_final[squeezed] * (1.0 - 1e-12)
    shrunk, stuck = squeezed[shrink], squeezed[~shrink]
    radius = s.radius.copy()
    radius[shrunk] *= SQUEEZED_SHRINK
    band = s.x[waiting, 2]
    moved = 0
    for k in stuck:
        reach = 2.0 * float(s.radius[k])  # a grain pressed into a plate finds room below it
        spot = _free_spot(engine, int(k), float(band.min()) - reach, float(band.max()) + reach)
        if spot is None:
            log.warning("growth: waiting grain %d squeezed at %.2g of its radius and no free spot found "
                        "for it", int(s.ids[k]), float(s.radius[k] / r_final[k]))
            continue
        s.x_ref[k] += spot - s.x[k]
        s.x[k] = spot
        s.v[k] = 0.0
        s.omega[k] = 0.0
        engine.grains.plane_shear[:, k] = 0.0
        engine.grains.cyl_shear[:, k] = 0.0
        moved += 1
    if shrunk.size or moved:
        engine.set_radii(radius)  # the list rebuilt: the moved grains' new neighbours found
    if shrunk.size:
        engine.dt = min(engine.dt, pk.timestep_safety * engine.critical_timestep().critical)
    log.info("growth: %d waiting grain(s) squeezed past %.2g r: %d shrunk by %.2g, %d moved", squeezed.size,
             SQUEEZED_OVERLAP_RATIO, shrunk.size, SQUEEZED_SHRINK, moved)
    return int(shrunk.size), moved


def _wall_overlap(engine: DEMEngine, grains: np.ndarray) -> np.ndarray:
    """The largest overlap [m] of each of ``grains`` (slots) with an active wall, 0 or less
    where it touches none: a grain pressed into the piston or the plate by a growing grain is
    squeezed as much as one pressed between two (the experiment element's 37.5 um fine went
    through the lid at step 637,051)."""
    s = engine.state
    return -_wall_clearance(engine.walls, s.x[grains], s.radius[grains])


def _wall_clearance(walls: WallSet, x: np.ndarray, r) -> np.ndarray:
    """The smallest gap [m] between spheres of radius ``r`` [m] (one, or one each) centred at
    ``x`` [m] and the active walls they do not pass (a screen passes grains finer than its
    opening); negative where they overlap one, +inf without walls."""
    gap = np.full(len(x), np.inf)
    for p in walls.planes:
        if p.active:
            g = (x - np.asarray(p.point)) @ np.asarray(p.normal) - r
            gap = np.minimum(gap, np.where(r >= p.passes_below, g, np.inf))
    for c in walls.cylinders:
        if c.active:
            gap = np.minimum(gap, c.radius - np.hypot(x[:, 0] - c.center[0], x[:, 1] - c.center[1]) - r)
    return gap


def _free_spot(engine: DEMEngine, k: int, z_lo: float, z_hi: float) -> np.ndarray | None:
    """A position [m] for grain ``k`` at its radius with no overlap of another grain or an
    active wall, its height in [``z_lo``, ``z_hi``] and across the cell (or the grains' lateral
    extent in a container), drawn from a generator seeded by the step count and ``k``; the
    first free one of ``RELOCATION_BATCHES`` x ``RELOCATION_BATCH`` candidates, or None."""
    s = engine.state
    r = float(s.radius[k])
    others = np.ones(s.n, dtype=bool)
    others[k] = False
    x, rad = s.x[others], s.radius[others]
    reach = r + (float(rad.max()) if rad.size else 0.0)
    periodic = engine.cell is not None
    if periodic:
        lo, hi = engine.cell.lo[:2], engine.cell.hi[:2]
    else:
        lo, hi = s.x[:, :2].min(axis=0), s.x[:, :2].max(axis=0)
    rng = np.random.default_rng([int(engine.steps), k])
    if periodic:  # positions in [0, L) laterally; z unbounded (a period far above the band)
        z_all = np.concatenate([x[:, 2], [z_lo, z_hi]])
        span = float(z_all.max() - z_all.min()) + 4.0 * reach
        z0 = float(z_all.min()) - reach
        box = np.array([engine.cell.width, engine.cell.depth, span])
        shift = np.array([lo[0], lo[1], z0])
        tree = cKDTree(np.mod(x - shift, box), boxsize=box)
    else:
        tree = cKDTree(x)
    for _ in range(RELOCATION_BATCHES):
        p = np.column_stack([rng.uniform(lo[0], hi[0], RELOCATION_BATCH),
                             rng.uniform(lo[1], hi[1], RELOCATION_BATCH),
                             rng.uniform(z_lo, z_hi, RELOCATION_BATCH)])
        ok = _wall_clearance(engine.walls, p, r) >= 0.0
        q = np.mod(p - shift, box) if periodic else p
        for m in np.flatnonzero(ok):
            near = tree.query_ball_point(q[m], reach)
            if not near:
                return p[m]
            dq = x[near] - p[m]
            if periodic:
                dq = engine.cell.separation(dq)
            if np.all(np.sqrt(np.einsum("ij,ij->i", dq, dq)) >= r + rad[near]):
                return p[m]
    return None


def _place_for_deposition(radius, R, H, rng, cell=None):
    """Loose placement of grains at full size for deposition: in a container taller
    than H by the target solid fraction / ``DEPOSITION_SOLID_FRACTION`` (and taller
    still while they do not fit); the cylinder of radius ``R`` or the periodic ``cell``.
    Returns (centres [m], container height [m])."""
    solid = (4.0 / 3.0) * math.pi * float(np.sum(radius**3))
    if cell is None:
        area_solid = DEPOSITION_SOLID_FRACTION * math.pi * R * R
    else:
        area_solid = DEPOSITION_SOLID_FRACTION * cell.area
    height = max(H, solid / area_solid, 4.0 * float(radius.max()))
    for _ in range(MAX_PLACEMENT_TRIES):
        x = place(radius, R, height, rng, cell=cell)
        if x is not None:
            return x, height
        height *= DEPOSITION_HEIGHT_RETRY
    raise SpecimenError("sample.grading: the grains could not be placed for deposition")


def _place_scaled(r_final, R, H, scale, retry, rng, fixed=None, sifted=False, cell=None):
    """Placement at the largest radius scale (from ``scale`` down) that fits, among
    the ``fixed`` (centres, radii) grains if given (``sifted``: from the bottom up), in
    the cylinder of radius ``R`` or the periodic ``cell``."""
    for _ in range(MAX_PLACEMENT_TRIES):
        if fixed is None:
            x = place(r_final * scale, R, H, rng, cell=cell)
        else:
            x = place_among(r_final * scale, fixed[0], fixed[1], R, H, rng, sifted=sifted, cell=cell)
        if x is not None:
            return x, scale
        scale *= retry
    raise SpecimenError(
        f"sample.packing.initial_radius_scale: the grains do not fit the container even at "
        f"{scale:.3g} x their radii; lower sample.packing.initial_radius_scale or raise "
        f"sample.porosity"
    )


def _check_grains_inside(x, radius, R, H, overlap_ratio, periodic=False) -> None:
    out = measure.grains_outside(x, radius, R, H, overlap_ratio=overlap_ratio, periodic=periodic)
    if out:
        where = "the periodic cell, " if periodic else f"radius {R:g} m, "
        raise SpecimenError(
            f"sample.grains: {out} grain(s) not wholly inside the container "
            f"({where}height {'open' if H is None else f'{H:g} m'}, wall overlap up to "
            f"sample.packing.max_overlap_ratio = {overlap_ratio:g} x the radius)"
        )


def _into_cell(state: ParticleState, walls: WallSet) -> None:
    """In the periodic cell, the packed grains' centres wrapped into it and their image
    counts zeroed: the specimen is a configuration at rest, its run's unwrapped
    trajectories start from it (nothing happens in the cylinder)."""
    if walls.cell is None or state.n == 0:
        return
    state.x[:] = walls.cell.wrap(state.x)[0]
    state.image[:] = 0


def _report(engine, spec, growth_steps, wall, scale, packing_dt, lid_removed, converged,
            max_speed, overlap_bound=None, ended="budget"):
    s = engine.state
    R = spec.container_radius
    area = spec.container_area if spec.periodic else None  # the cylinder's pi R^2 as it was
    names = spec.grading.names
    vol = s.volume
    counts = {n: int(np.count_nonzero(s.fraction == k)) for k, n in enumerate(names)}
    total_vol = vol.sum()
    mass_fr = {n: float(vol[s.fraction == k].sum() / total_vol) for k, n in enumerate(names)}
    h = measure.sample_height(s.x, s.radius)
    edges, band = measure.porosity_profile(s.x, s.radius, R, h, spec.packing.porosity_bands, area=area)
    z, c, wc = measure.coordination_number(engine)
    overlap = measure.max_overlap_ratio(engine)
    ratio = engine.unbalanced_force_ratio()
    by_fraction = measure.unbalanced_force_ratio_by_fraction(engine)
    note = ""
    bound = overlap_bound or spec.packing.max_overlap_ratio
    bound_key = ("confined_max_overlap_ratio" if overlap_bound is not None else "max_overlap_ratio")
    if not converged:
        why = {"plateau": (f"the ratio made no new low of {PLATEAU_GAIN} x in the stall window "
                           f"(the longer of sample.packing.plateau_steps = {spec.packing.plateau_steps} "
                           f"steps and {PLATEAU_GRAVITY_TIMES:g} gravity times of the largest grain, "
                           f"at most half of sample.packing.max_steps)"),
               "budget": f"stopped after sample.packing.max_steps = {spec.packing.max_steps}"}
        note = (f"{why.get(ended, why['budget'])}: "
                f"unbalanced-force ratio ({spec.packing.unbalanced_force_measure}) "
                f"{measure.equilibrium_ratio(engine, spec.packing.unbalanced_force_measure):.2e} "
                f"(tolerance {spec.packing.unbalanced_force_tol:g}), "
                f"max overlap {overlap:.2e} (sample.packing.{bound_key} = {bound:g})")
        if overlap >= bound:
            note += ("; the overlaps stay large: the target porosity is too low for this "
                     "grading - raise sample.porosity or lower sample.packing.expansion_friction")
    return PackingReport(
        counts=counts, mass_fractions=mass_fr,
        porosity=measure.sample_porosity(s.radius, R, h, area=area), target_porosity=spec.porosity,
        sample_height=h, band_edges=edges.tolist(), band_porosity=band.tolist(),
        coordination_number=z, contacts=c, wall_contacts=wc, max_overlap_ratio=overlap,
        unbalanced_force_ratio=ratio,
        unbalanced_force_ratio_by_fraction={n: float(by_fraction[k]) for k, n in enumerate(names)},
        lid_height=float(engine.walls["lid"].point[2]), steps=int(engine.steps), growth_steps=int(growth_steps),
        settle_steps=int(engine.steps - growth_steps), wall_time_s=float(wall),
        initial_radius_scale=float(scale), packing_timestep=float(packing_dt),
        final_timestep=float(engine.dt), threads=int(numba.get_num_threads()),
        lid_removed=lid_removed, converged=bool(converged), note=note,
        max_speed=max_speed, preparation=spec.preparation,
        locked_in_stress=measure.mean_stress(engine, R, h, area=area),
        wall_normal_forces={w: float(engine.wall_normal_force(w))
                            for w in engine.walls.names if engine.walls[w].active},
        fines_share_by_band=measure.fines_share_profile(s.x, s.radius, h,
                                                        spec.packing.porosity_bands).tolist(),
        stress_partition=_stress_record(engine, spec),
        self_weight_stress=self_weight_stress(measure.sample_porosity(s.radius, R, h, area=area),
                                              spec.density, h),
        **_fines_freedom(engine),
    )


def _fines_freedom(engine) -> dict:
    """The report's ``fines_without_contact`` and ``fines_pass_skeleton`` (one size group:
    nan and None)."""
    groups = size_groups(engine.state.radius)
    if len(groups) < 2:
        return {}
    fines, skeleton = groups[-1], np.concatenate(groups[:-1])
    r = engine.state.radius
    return {"fines_without_contact": measure.contact_free_share(engine, fines),
            "fines_pass_skeleton": bool(fines_pass_skeleton(2.0 * float(r[fines].max()),
                                                            2.0 * float(r[skeleton].min())))}


def self_weight_stress(porosity: float, density: float, height: float) -> float:
    """The submerged self-weight vertical stress at mid-height of a sample [Pa]:
    (1 - n) (rho_s - rho_w) |g| H / 2 (``WATER_DENSITY_KG_M3``)."""
    g = float(np.linalg.norm(GRAVITY_M_S2))
    return (1.0 - porosity) * (density - WATER_DENSITY_KG_M3) * g * 0.5 * height


def _stress_record(engine, spec) -> dict:
    """The packing's stress partition (:func:`~erodem.specimen.stress.stress_partition` of
    the engine's last step) as a dict; empty when the grains carry no contact force."""
    from erodem.specimen.stress import stress_partition

    try:
        return stress_partition(engine, grading=spec.grading,
                                fluid_density=WATER_DENSITY_KG_M3).to_dict()
    except (ValueError, ZeroDivisionError):
        return {}


def _max_speed(state: ParticleState) -> float:
    """max over grains of |v| and |omega| r [m s-1]."""
    if state.n == 0:
        return 0.0
    v = np.linalg.norm(state.v, axis=1)
    w = np.linalg.norm(state.omega, axis=1) * state.radius
    return float(max(v.max(), w.max()))


def _human_time(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
