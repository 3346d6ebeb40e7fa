"""A bed below initiation stays at rest in the seed's regime (issue 12, docs/fluid.md section 8).

The fixture (tests/data/seed-like-bed.h5, made by tests/data/make_seed_like_bed.py) is a packed
bed with the seed's size ratio 10 (5 mm grains over 0.5 mm fines), the coarse grains larger
than the 4 mm fluid cells, the fines drained to the bottom (band porosity 0.37 at the bottom,
0.70 at the top), in a Ø 10 mm cylinder on a 3 x 3 grid whose wall cuts the 8 outer cells.
Under a gradient of 0.3 of Terzaghi's the excess pressure must stay within
[-0.05, 1.05] x p_in in every cell at every exchange, and no grain may exceed 3 cm/s, for every
porosity method in both fluid modes.
"""

from pathlib import Path

import numpy as np
import pytest

from erodem.config.scenario import parse_scenario_text
from erodem.simulation import Simulation

FIXTURE = Path(__file__).resolve().parents[1] / "data" / "seed-like-bed.h5"
#: Terzaghi's heave gradient of the fixture, (G_s - 1)(1 - n) at its packed n = 0.59.
TERZAGHI_GRADIENT = 1.65 * (1.0 - 0.591)
GRADIENT = 0.3 * TERZAGHI_GRADIENT
DURATION_S = 2e-3
#: issue 12 item 3: p' within [-0.05, 1.05] x p_in ...
PRESSURE_BOUND = (-0.05, 1.05)
#: ... and no grain faster than "a few cm/s": under half the terminal settling velocity of a
#: 0.5 mm fine in water (~0.07 m/s), where the broken field threw fines at 1.8 m/s. Measured:
#: 0.1-0.5 cm/s in transient mode, 0.5-2.2 cm/s (loose top fines) in Darcy mode.
SPEED_BOUND_M_S = 0.03

SCENARIO = """
name = "seed-like bed at rest"
seed = 1
[sample]
file = "{specimen}"
[dem]
timestep = 1e-7
effective_modulus = 1e8
stiffness_ratio = 1.25
friction = 0.5
wall_friction = 0.5
[fluid]
cell_size = 4e-3
porosity_method = "{method}"
mode = "{mode}"
headroom = 0.008
[coupling]
interval = 200
[loading]
gradient = {{ kind = "constant", value = {gradient} }}
duration = {duration}
"""


def _run(method, mode, tmp_path):
    text = SCENARIO.format(specimen=FIXTURE, method=method, mode=mode, gradient=GRADIENT, duration=DURATION_S)
    model = Simulation(parse_scenario_text(text), run_dir=tmp_path, scenario_text=text).build()
    grid, s = model.grid, model.engine.state
    # the fixture's regime: coarse grains larger than the cells, cut corner cells
    assert 2.0 * s.radius.max() > grid.cell_size
    assert np.any(grid.active & (grid.inside_fraction < 0.99))
    lo, hi, fastest = np.inf, -np.inf, 0.0
    n_ex = int(round(DURATION_S / model.fluid_dt))
    for _ in range(n_ex):
        model.advance(n_exchanges=1)
        p = model.fields.pressure[grid.active] / model.last.inlet_pressure
        lo, hi = min(lo, p.min()), max(hi, p.max())
        fastest = max(fastest, float(np.linalg.norm(s.v, axis=1).max()))
    return lo, hi, fastest


@pytest.mark.parametrize("mode", ["transient", "darcy"])
@pytest.mark.parametrize("method", ["exact", "polyhedron", "centroid"])
def test_bed_below_initiation_stays_at_rest(method, mode, tmp_path):
    lo, hi, fastest = _run(method, mode, tmp_path)
    assert PRESSURE_BOUND[0] <= lo and hi <= PRESSURE_BOUND[1], (lo, hi)
    assert fastest <= SPEED_BOUND_M_S
    # and the pressure field is the seepage's, not zero: the inlet value is reached near the bottom
    assert hi > 0.5
