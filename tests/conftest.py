"""Shared pytest setup: keep Numba and BLAS threads from fighting over the cores; small
specimens more than one test file builds on."""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")


def tiny_specimen():
    """A few dozen 2 mm grains settled in a Ø 8 x 6 mm tube, lid on (a few seconds)."""
    from erodem.specimen import DemSettings, Fraction, Grading, PackingParameters, SampleSpec, generate

    g = Grading([Fraction.single(2e-3, 1.0, "grain")])
    spec = SampleSpec(0.008, 0.006, g, porosity=0.5, seed=1,
                      packing=PackingParameters(max_steps=2000, deposition_steps=2000, final_steps=100))
    return generate(spec, dem=DemSettings())
