"""The scripting API in a few lines: pack a specimen, run a seepage test on it, read the
series, plot it (docs/api.md).

    python examples/api.py                 # the quick default specimen, about 10 min on 2 cores
    SMOKE_TEST=1 python examples/api.py    # a tiny one, seconds (the test suite runs this)

Writes ``api-example/`` (specimen, run folder, ``series.png``) in the current folder, or
in the folder given as the first argument. Ends with checks against exact values: every
grain is in the sample or booked as eroded at every row, and the run ends at its
duration to 1e-15.
"""

import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from erodem.config.scenario import parse_scenario_text  # noqa: E402
from erodem.io.outputs import read_series  # noqa: E402
from erodem.simulation import DEFAULT_SCENARIO, Simulation  # noqa: E402
from erodem.specimen import generate, save_specimen, specimen_request  # noqa: E402

SMOKE = os.environ.get("SMOKE_TEST") == "1"
OUT = Path(sys.argv[1] if len(sys.argv) > 1 else "api-example")

# 1. A scenario: the embedded quick one, or (smoke test) a few 4 mm grains in a 12 mm
#    tube, packed on a short budget and run for 2 ms.
TEXT = DEFAULT_SCENARIO if not SMOKE else """
name = "api example (smoke test)"
seed = 3
[sample]
container = { diameter = 0.012, height = 0.012 }
grading = [ { diameter = 4e-3, mass_fraction = 1.0 } ]
porosity = 0.6
packing = { deposition_steps = 2000, max_steps = 2000, final_steps = 200, check_interval = 200 }
[dem]
timestep = 2e-7
threads = 1
[fluid]
cell_size = 4e-3
headroom = 0.004
[coupling]
interval = 100
[loading]
gradient = { kind = "steps", start = 1.0, step = 1.0, period = 1e-3 }
duration = 2e-3
[output]
interval = 2e-4
snapshot_interval = 1e-3
checkpoint_interval = 1e-3
"""
scenario = parse_scenario_text(TEXT)  # validated; a bad key raises ScenarioError naming it

# 2. Pack the specimen (the request is checked against this machine first) and keep it.
request = specimen_request(scenario)
print(f"packing: {request.estimate.message()}")
specimen = generate(request.spec, dem=request.dem, threads=scenario.dem.threads)
save_specimen(specimen, OUT / "specimen.h5")
print(specimen.report.table())

# 3. Run the seepage test on it.
sim = Simulation(scenario, OUT / "run", scenario_text=TEXT, specimen=specimen)
summary = sim.run(progress=not SMOKE)
print(f"initiation gradient {summary['initiation']['text']}, "
      f"final mass loss {summary['final_mass_loss_percent']:.3g} %")

# 4. Read the series (SI units, docs/outputs.md) and plot it.
series = read_series(OUT / "run" / "timeseries.csv")
fig, (a, b) = plt.subplots(2, 1, sharex=True, figsize=(6, 5))
a.plot(series["time"], series["outlet_velocity"])
a.set_ylabel("outlet velocity [m/s]")
b.plot(series["time"], series["gradient"])
b.set_ylabel("hydraulic gradient [-]")
b.set_xlabel("time [s]")
fig.savefig(OUT / "series.png", dpi=100)
print(f"wrote {OUT / 'series.png'}")

# 5. Checks against exact values.
assert (series["n_grains"] + series["n_eroded"] == summary["grains_initial"]).all()
duration = scenario.loading.duration
assert abs(series["time"][-1] - duration) <= 1e-15 * duration, series["time"][-1]
assert abs(summary["simulated_time_s"] - duration) <= 1e-15 * duration
print("checks passed")
