"""``erodem run [SCENARIO] [-o RUN_DIR] [--resume | --overwrite | --from-rest SOURCE_RUN_DIR |
--from-checkpoint KEPT]``.

``--from-rest`` starts the run at the end of the rest (``loading.gradient.rest``) of the run
in SOURCE_RUN_DIR, whose scenario differs from this one only in the ramp after the rest
(:mod:`erodem.simulation.branch`): the same run as from t = 0, for the cost of its ramp.
``--from-checkpoint`` starts it from a checkpoint another run kept (one in a run folder, or
in its ``steps/`` folder, where benchmarks/keep_step_checkpoints.py keeps one per gradient
step): the scenario may differ only in its ramp, and that ramp must apply the same gradients
up to the checkpoint's time (the same ramp held longer from a later step, ``hold_from``).

Exit status: 0 when the run completed; 2 when it could not start or failed (a bad
scenario, a folder that already holds a run, an unusable checkpoint, a blow-up; the
message says which); 128 + the signal when SIGTERM (143) or SIGINT (130) stopped it,
after writing a checkpoint at the exchange reached (``--resume`` continues it).
"""

from __future__ import annotations

import signal
import sys

#: exit code of a run that could not start or failed (the message says why)
EXIT_ERROR = 2


def add_arguments(parser):
    parser.add_argument("scenario", nargs="?", help="scenario TOML (default: the embedded quick scenario)")
    parser.add_argument("-o", "--output", default="erodem-run", help="run folder (default ./erodem-run)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--resume", action="store_true", help="continue the run in the folder from its last checkpoint")
    mode.add_argument("--overwrite", action="store_true",
                      help="replace the run in the folder (its files are removed first)")
    mode.add_argument("--from-rest", metavar="SOURCE_RUN_DIR", default=None,
                      help="start at the end of the rest of the run in SOURCE_RUN_DIR (its scenario "
                           "the same but for the ramp after the rest)")
    mode.add_argument("--from-checkpoint", metavar="KEPT", default=None,
                      help="start from a checkpoint another run kept (in its run folder or its steps/ "
                           "folder; its scenario the same but for a ramp that agrees up to that time)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-report", action="store_true", help="do not draw the report at the end")


def run(args) -> int:
    from erodem.config.scenario import ScenarioError
    from erodem.engine import BlowUpError, TimestepError
    from erodem.simulation import RunError, Simulation
    from erodem.simulation.errors import RunInterrupted
    from erodem.specimen import SpecimenError

    try:
        sim = Simulation.from_config(args.scenario, run_dir=args.output)
        source = getattr(args, "from_rest", None)
        if source is not None:
            from erodem.simulation.branch import branch_from_rest

            rest = branch_from_rest(sim.scenario, source, args.output)
            print(f"erodem run: starting at the end of the rest (t = {rest:g} s) of the run in {source}",
                  file=sys.stderr)
        kept = getattr(args, "from_checkpoint", None)
        if kept is not None:
            from pathlib import Path

            from erodem.simulation.branch import branch_from_checkpoint, kept_checkpoint_origin

            kept = Path(kept)
            origin = kept_checkpoint_origin(kept)
            t_kept = branch_from_checkpoint(sim.scenario, origin, kept, args.output)
            print(f"erodem run: starting from {kept.name} (t = {t_kept:g} s) of the run in {origin}",
                  file=sys.stderr)
            source = origin
        summary = sim.run(resume=args.resume or source is not None, progress=not args.no_progress,
                          overwrite=getattr(args, "overwrite", False))
        if not args.no_report:
            sim.report()
    except RunInterrupted as err:
        print(f"erodem run: {err}", file=sys.stderr)
        return err.exit_code
    except (ScenarioError, SpecimenError, RunError, BlowUpError, TimestepError) as err:
        print(f"erodem run: {err}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:  # a second Ctrl-C: ended at once, no checkpoint at this point
        print("erodem run: ended at once by a second interrupt (the last periodic checkpoint "
              "stays; --resume continues from it)", file=sys.stderr)
        return 128 + signal.SIGINT
    print(f"run finished in {summary['wall_time_s']:.1f} s: mass loss {summary['final_mass_loss_percent']:.3g} %, "
          f"{summary['grains_eroded']} grains eroded; {summary['conclusion']}. Outputs in {args.output}/")
    return 0
