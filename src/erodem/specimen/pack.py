r"""Specimen generation (``erodem pack``): :func:`generate` packs a request with the
preparation it names (``SampleSpec.preparation``, docs/specimen.md), each in a module of its
own:

- **settled** (:mod:`erodem.specimen.settled`): stress-free gravity deposition, the skeleton
  first, the fines in its voids, staged settling;
- **confined** (:mod:`erodem.specimen.confined`, the seed's): grown at the target porosity
  in the closed container, lid fixed;
- **layered** (:mod:`erodem.specimen.layered`): Jiang, Konrad & Leroueil's (2003) multi-layer
  under-compaction, each layer a homogeneous mixture compacted by a piston.

What they share (the estimate, :class:`PackingReport`, :class:`Specimen`,
:class:`ContactHistory`, :func:`make_engine`, the stage helpers) is in
:mod:`erodem.specimen.common`; the stage runner in :mod:`erodem.specimen.settling`. Every
name this module had before the split is still importable from it.

Same seed => bit-identical specimen on the same machine and Numba thread count (the
placement uses one ``numpy.random.Generator``; the kernels sum in a fixed order).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from erodem.interrupts import INTERRUPTS
from erodem.specimen.common import (  # noqa: F401  (re-exported: the names pack.py had)
    BYTES_PER_PAIR,
    DEPOSITION_FALL_TIMES,
    DEPOSITION_HEIGHT_RETRY,
    DEPOSITION_SOLID_FRACTION,
    ENGINE_BYTES_PER_GRAIN,
    LID_CLEARANCE_DIAMETERS,
    MAX_PLACEMENT_TRIES,
    MEMORY_SAFETY_FACTOR,
    MEMORY_USABLE_FRACTION,
    PAIRS_PER_GRAIN,
    STAGE_CHECK_STEPS,
    STATE_BYTES_PER_GRAIN,
    THREAD_BUFFER_BYTES_PER_GRAIN,
    THROUGHPUT_PER_THREAD,
    TYPICAL_CONFINED_STEPS,
    TYPICAL_LAYER_STEPS,
    TYPICAL_LAYERED_SETTLING_BUDGETS,
    TYPICAL_LAYERED_STEPS,
    TYPICAL_PACKING_STEPS,
    UNLOADING_STEPS_SHARE,
    ContactHistory,
    Estimate,
    PackingReport,
    Specimen,
    available_memory_bytes,
    check_resources,
    deposition_budget,
    estimate,
    fines_sifted,
    growth_phases,
    growth_step,
    make_engine,
    settling_gravity_factors,
    stiffening_factors,
    submerged_gravity_factor,
)
from erodem.specimen.confined import generate_confined
from erodem.specimen.grading import SpecimenError
from erodem.specimen.layered import generate_layered
from erodem.specimen.resume import PackingCheckpoint
from erodem.specimen.settled import generate_settled
from erodem.specimen.settling import (  # noqa: F401  (re-exported)
    PLATEAU_GAIN,
    PLATEAU_GRAVITY_TIMES,
    ProgressEvent,
    StageRecord,
    StageRunner,
    ratio_plateaued,
)
from erodem.specimen.spec import DemSettings, SampleSpec
from erodem.threads import numba_threads

#: the preparation of each ``sample.preparation`` choice
#: (:data:`erodem.config.scenario.PREPARATIONS`)
PREPARATION_MODULES = {"settled": generate_settled, "confined": generate_confined,
                       "layered": generate_layered}


def generate(
    spec: SampleSpec,
    *,
    dem: DemSettings | None = None,
    progress: Callable[[ProgressEvent], None] | None = None,
    force: bool = False,
    grains: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    threads: int | None = None,
    checkpoint: PackingCheckpoint | None = None,
) -> Specimen:
    """Pack a specimen to equilibrium.

    Parameters
    ----------
    spec : SampleSpec
        The request (validated here).
    dem : DemSettings
        The run's time step [s], stiffness (E* [Pa], kappa*) and friction.
    progress : callable, optional
        Called with a :class:`ProgressEvent` after each check.
    force : bool
        Go on even when :func:`estimate` says the machine cannot hold it.
    grains : (x[n,3] [m], radius[n] [m], fraction[n]), optional
        Bring your own grains (e.g. :func:`read_grain_csv`): no placement or
        growth, only settling.
    threads : int, optional
        Numba threads while packing (default: the caller's count); the caller's count
        is restored afterwards.
    checkpoint : PackingCheckpoint, optional
        Checkpoint the packing (every ``every_s`` of wall time) and resume it from its
        file when that exists (:mod:`erodem.specimen.resume`); the caller discards the
        file once the specimen is saved. While it packs, a SIGTERM or SIGINT stops it at
        the next check with a checkpoint there (``PackingInterrupted``).

    Returns
    -------
    Specimen
    """
    dem = dem or DemSettings()
    spec.validate()
    dem.validate()
    if checkpoint is None:
        with numba_threads(threads):
            return _generate(spec, dem, progress, force, grains)
    with numba_threads(threads), INTERRUPTS.watching():  # a signal: a checkpoint, then stop
        return _generate(spec, dem, progress, force, grains, checkpoint)


def _generate(spec, dem, progress, force, grains, checkpoint=None) -> Specimen:
    check_resources(estimate(spec), force)
    if spec.preparation != "settled" and grains is not None:
        raise SpecimenError(
            f"sample.preparation = '{spec.preparation}': the {spec.preparation} preparation places "
            f"and grows its own grains; grains given (a grain CSV in sample.file) are settled in place: use "
            f"sample.preparation = 'settled' with them")
    if spec.preparation == "settled":
        return generate_settled(spec, dem, progress, grains, checkpoint)
    return PREPARATION_MODULES[spec.preparation](spec, dem, progress, checkpoint)
