"""``erodem assess``: internal-stability criteria of a grading, before any simulation; of a
packed specimen (``.h5``), also the partition of its effective stress by fraction.

Thin layer over :func:`erodem.assess.assess` and, for a specimen file,
:func:`erodem.specimen.stress.stress_partition` with :func:`erodem.assess.assess_specimen`
(a command-line module may import every package, docs/architecture.md); numpy,
matplotlib and the specimen package are imported in :func:`run`, not when the parser is
built.
"""

from __future__ import annotations

import sys

#: file suffixes read as packed specimens (erodem pack's HDF5 sample file)
SPECIMEN_SUFFIXES = (".h5", ".hdf5")


def add_arguments(parser):
    """Add the ``erodem assess`` arguments to ``parser``."""
    parser.add_argument(
        "source",
        metavar="GRADING.csv|SCENARIO.toml|SPECIMEN.h5",
        help="sieve table (CSV, columns size_mm, percent_passing), scenario TOML "
        "([sample].grading in metres) or packed specimen file (erodem pack): its stress "
        "partition by fraction, alpha and the Skempton-Brogan gradient, and its grading's criteria",
    )
    parser.add_argument(
        "--porosity", type=float, default=None, metavar="N",
        help="porosity n for Terzaghi's i_c (default: [sample].porosity of a scenario; "
        "a specimen's is measured and cannot be set)",
    )
    parser.add_argument(
        "--specific-gravity", type=float, default=None, metavar="GS",
        help="grain specific gravity G_s (default: [sample].density/1000 of a scenario, else "
        "2.65; a specimen's is measured and cannot be set)",
    )
    parser.add_argument("--json", action="store_true", help="print a JSON object instead of a table")
    parser.add_argument("--plot", metavar="FILE.png", default=None,
                        help="write a plot of the curve with D-values marked")


def run(args) -> int:
    """Assess ``args.source``; 0 on success, 2 on an input error (message, no traceback)."""
    import json
    from pathlib import Path

    from erodem.assess import (
        DEFAULT_SPECIFIC_GRAVITY,
        GradingCurve,
        GradingError,
        assess,
    )
    from erodem.assess.grading import read_scenario_sample

    source = Path(args.source)
    try:
        suffix = source.suffix.lower()
        if suffix in SPECIMEN_SUFFIXES:
            result = _assess_specimen(source, args)
        elif suffix == ".csv":
            curve, porosity, gs = GradingCurve.from_csv(source), None, DEFAULT_SPECIFIC_GRAVITY
        elif suffix == ".toml":
            sample = read_scenario_sample(source)
            curve, porosity, gs = sample.curve, sample.porosity, sample.specific_gravity
        else:
            raise GradingError(
                f"{source}: unknown file type {source.suffix!r}; give a .csv sieve table, "
                f"a .toml scenario or a .h5 specimen file"
            )
        if suffix not in SPECIMEN_SUFFIXES:
            if args.porosity is not None:
                porosity = args.porosity
            if args.specific_gravity is not None:
                gs = args.specific_gravity
            result = assess(curve, porosity=porosity, specific_gravity=gs)
        if args.plot:
            from erodem.assess.plot import plot_grading

            grading = result.grading if suffix in SPECIMEN_SUFFIXES else result
            written = plot_grading(grading, args.plot)
            print(f"erodem assess: wrote {written}", file=sys.stderr)
    except GradingError as exc:
        print(f"erodem assess: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"erodem assess: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # a specimen whose stress cannot be measured
        print(f"erodem assess: error: {source}: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(result.table())
    return 0


def _assess_specimen(path, args):
    """The stress partition and grading criteria of the specimen file ``path``."""
    import dataclasses

    from erodem.assess import GradingError, assess_specimen
    from erodem.coupling.flotation import specimen_free_fines
    from erodem.specimen.io import load_specimen
    from erodem.specimen.stress import stress_partition

    for option, value in (("--porosity", args.porosity), ("--specific-gravity", args.specific_gravity)):
        if value is not None:
            raise GradingError(f"{option} = {value:g}: a specimen's is measured from its grains; "
                               f"leave it out for a .h5 specimen file")
    specimen = load_specimen(path)
    stress = dataclasses.replace(stress_partition(specimen), source=str(path))
    return assess_specimen(stress, specimen.spec.grading.fractions, source=str(path),
                           free_fines=specimen_free_fines(specimen, stress))
