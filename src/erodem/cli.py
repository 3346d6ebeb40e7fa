"""Command-line interface: a thin layer over the scripting API.

Each subcommand lives in the module that owns its work and exposes two functions,
``add_arguments(parser)`` and ``run(args) -> int``; they are imported lazily so that
``erodem --version`` does not pay for Numba.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from erodem import __version__

#: subcommand -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "run": ("erodem.commands.run", "run a seepage-erosion scenario (default: the embedded quick one)"),
    "check": ("erodem.commands.check", "validate a scenario file"),
    "pack": ("erodem.specimen.cli", "generate a specimen at a target porosity, in equilibrium"),
    "report": ("erodem.commands.report", "figures and report.md of a run"),
    "assess": ("erodem.assess.cli", "internal-stability criteria of a grading curve"),
    "sweep": ("erodem.sweep.cli", "ensembles and parameter sweeps on Dask, with bootstrap intervals"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="erodem",
        description="CFD-DEM simulator of internal erosion (suffusion) in granular soil.",
    )
    parser.add_argument("--version", action="version", version=f"erodem {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        importlib.import_module(module).add_arguments(p)
    return parser


#: Numba's OpenMP threading layer launches a parallel region in ~1 us, the TBB and
#: workqueue layers in ~100 us (measured on the 2-core machine); the DEM launches two
#: regions per time step. The command prefers OpenMP for its own process (and the Dask
#: workers it starts) unless the user chose a layer; importing erodem sets nothing.
#: the same order as erodem.threads.THREADING_LAYER_PRIORITY (tests/unit/test_threading_layer.py)
THREADING_LAYER_PRIORITY = "omp tbb workqueue"


def main(argv: list[str] | None = None) -> int:
    if "NUMBA_THREADING_LAYER" not in os.environ:
        os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", THREADING_LAYER_PRIORITY)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return int(importlib.import_module(args._module).run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
