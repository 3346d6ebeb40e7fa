"""``erodem run [SCENARIO] [-o RUN_DIR] [--resume]``."""

from __future__ import annotations

import sys


def add_arguments(parser):
    parser.add_argument("scenario", nargs="?", help="scenario TOML (default: the embedded quick scenario)")
    parser.add_argument("-o", "--output", default="erodem-run", help="run folder (default ./erodem-run)")
    parser.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-report", action="store_true", help="do not draw the report at the end")


def run(args) -> int:
    from erodem.config.scenario import ScenarioError
    from erodem.engine import BlowUpError, TimestepError
    from erodem.simulation import RunError, Simulation
    from erodem.specimen import SpecimenError

    try:
        sim = Simulation.from_config(args.scenario, run_dir=args.output)
        summary = sim.run(resume=args.resume, progress=not args.no_progress)
        if not args.no_report:
            sim.report()
    except (ScenarioError, SpecimenError, RunError, BlowUpError, TimestepError) as err:
        print(f"erodem run: {err}", file=sys.stderr)
        return 2
    print(f"run finished in {summary['wall_time_s']:.1f} s: mass loss {summary['final_mass_loss_percent']:.3g} %, "
          f"{summary['grains_eroded']} grains eroded; {summary['conclusion']}. Outputs in {args.output}/")
    return 0
