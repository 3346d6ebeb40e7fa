"""``erodem report RUN_DIR``: figures and report.md of a run."""

from __future__ import annotations

import sys
from pathlib import Path


def add_arguments(parser):
    parser.add_argument("run_dir", help="a run folder written by `erodem run`")
    parser.add_argument("--baseline", metavar="STILL_RUN",
                        help="a run of the same specimen from the same state at i = 0 (erodem run --from-rest "
                             "with a still ramp): its outlet velocity is taken out of this run's, so the report "
                             "reads the gradient's own flow (docs/outputs.md)")


def run(args) -> int:
    from erodem.report.figures import ReportError, write_report

    try:
        path = write_report(Path(args.run_dir), baseline=args.baseline)
    except ReportError as err:
        print(f"erodem report: {err}", file=sys.stderr)
        return 2
    print(f"report written: {path}")
    return 0
