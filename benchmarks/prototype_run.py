"""The prototype end to end (issue 14 item 3): run or resume ``examples/prototype-ramp.toml``
into ``runs/prototype-ramp`` and write ``docs/prototype-run.md`` with its figures.

The run is the study's best-matching variant (confined, screen lid, the SPEC's force model;
docs/seed-reproduction.md) on the seed's prototype: Ø 40 x 80 mm, 63,971 grains, i = 1 ... 8
for 0.1 s each. About 1.5-2 h on 2 threads of a quiet 2-core machine; it checkpoints every
0.01 s, so a second call resumes it. ``--doc`` only rewrites the page from the run folder
(finished or not).

usage: python benchmarks/prototype_run.py [--threads 2] [--doc]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "examples" / "prototype-ramp.toml"
RUN = ROOT / "runs" / "prototype-ramp"
DOC = ROOT / "docs" / "prototype-run.md"
FIGURES = ROOT / "docs" / "figures" / "prototype-ramp"
#: the run's figures the page shows
SHOWN = ("mass_loss_vs_time", "porosity_vs_time", "outlet_velocity_vs_gradient", "coarse_speeds_vs_time",
         "fine_speeds_vs_time")
SEED = "initiation 2.0, skeleton deformation 4.0; under 1 % lost at i = 1, a ~4 % plateau at i = 2-3"


def run(threads: int) -> None:

    from erodem.config.scenario import load_scenario
    from erodem.simulation import Simulation
    from erodem.simulation.errors import RunError

    from erodem.threads import use_threads  # OpenMP first, then the thread count
    use_threads(threads)
    resume = (RUN / "checkpoint.h5").exists()
    sim = Simulation(load_scenario(SCENARIO), RUN, scenario_text=SCENARIO.read_text(), base_dir=ROOT)
    try:
        sim.run(resume=resume, progress=False)
    except RunError as err:
        print(f"stopped: {err}", flush=True)
    sim.report()


def write_doc() -> Path:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from seed_reproduction import computing_time, variant_section

    from erodem.specimen.io import load_specimen

    spec = load_specimen(RUN / "specimen.h5").report
    summary = json.loads((RUN / "summary.json").read_text()) if (RUN / "summary.json").exists() else {}
    wall, starts = computing_time(RUN)
    FIGURES.mkdir(parents=True, exist_ok=True)
    shown = []
    for name in SHOWN:
        src = RUN / "figures" / f"{name}.png"
        if src.exists():
            shutil.copyfile(src, FIGURES / src.name)
            shown.append(name)
    section = variant_section("prototype-ramp", RUN).split("\n", 2)[2]  # without its heading
    lines = [
        "# The prototype end to end",
        "",
        "Written by `python benchmarks/prototype_run.py --doc` (issue 14 item 3) from `runs/prototype-ramp`, the "
        "run of `examples/prototype-ramp.toml`: the seed's prototype (Ø 40 x 80 mm, 7.5 / 0.75 mm 4:1 by mass, "
        "n0 = 0.30, 8 mm cells) under its ramp i = 1, 2, ... 8 (0.1 s each), prepared `\"confined\"` with the "
        "lid kept as a screen and the SPEC's force model: the study's best-matching variant "
        "(docs/seed-reproduction.md). The seed reports " + SEED + ".",
        "",
        "## Specimen",
        "",
        f"{sum(spec.counts.values()):,} grains ({', '.join(f'{v:,} {k}' for k, v in spec.counts.items())}), "
        f"packed in {spec.wall_time_s:.0f} s ({spec.steps:,} steps, {spec.threads} threads): n = "
        f"{spec.porosity:.4f} for {spec.target_porosity}, mean stress {spec.locked_in_stress / 1e3:.0f} kPa "
        f"locked in, wall normal forces {', '.join(f'{k} {v:.0f} N' for k, v in spec.wall_normal_forces.items())}; "
        f"fines share by quarter {' / '.join(f'{x:.3f}' for x in spec.fines_share_by_band)} (bottom to top).",
        "",
        "## Run",
        "",
        f"Wall time so far: **{wall / 60:.1f} min** of computing over {starts} start(s) on 2 threads "
        "(from run.log: the time between sessions is left out, pauses within one are not)."
        + (f" summary.json: {summary.get('dem_steps', 0):,} DEM steps, wall time of the last start "
           f"{summary.get('wall_time_s', 0) / 60:.1f} min." if summary else ""),
        "",
        section,
    ]
    reading = ROOT / "benchmarks" / "prototype_run_reading.md"  # written by hand after the run
    if reading.exists() and summary.get("status") == "completed":
        lines += ["## Reading", "", reading.read_text(), ""]
    if shown:
        lines += ["## Figures", ""] + [f"![{n}](figures/prototype-ramp/{n}.png)" for n in shown] + [""]
    DOC.write_text("\n".join(lines))
    return DOC


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--doc", action="store_true", help="only rewrite docs/prototype-run.md")
    args = ap.parse_args(argv)
    if not args.doc:
        run(args.threads)
    print(f"wrote {write_doc()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
