"""``erodem pack SCENARIO.toml [-o specimen.h5] [--force] [--threads N]``.

Reads the scenario's ``seed``, ``name``, ``[sample]`` (with optional
``[sample.packing]``) and the ``[dem]`` keys ``timestep``, ``effective_modulus``,
``stiffness_ratio``, ``friction``, ``wall_friction`` (other keys and sections are
left to the run), packs the specimen, prints the report and writes the HDF5 sample
file. Thin layer over :func:`erodem.specimen.generate`; numpy, numba and h5py are
imported in :func:`run`.
"""

from __future__ import annotations

import sys

#: exit code of an input error (message printed, no traceback)
EXIT_INPUT_ERROR = 2
#: exit code when packing stopped before equilibrium (the file is still written)
EXIT_NOT_CONVERGED = 1


def add_arguments(parser) -> None:
    """Add the ``erodem pack`` arguments to ``parser``."""
    parser.add_argument("scenario", metavar="SCENARIO.toml",
                        help="scenario with seed, [sample] and [dem]")
    parser.add_argument("-o", "--output", metavar="SPECIMEN.h5", default=None,
                        help="sample file to write (default: <scenario stem>.specimen.h5 "
                             "in the current directory)")
    parser.add_argument("--force", action="store_true",
                        help="pack even when the estimate exceeds this machine's memory")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="Numba threads (default: all)")
    parser.add_argument("--estimate", action="store_true",
                        help="print the grain count, memory and time estimate and stop")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    """Pack the specimen of ``args.scenario``; 0 on success, 2 on an input error."""
    from pathlib import Path

    try:
        spec, dem, grains = load_scenario(Path(args.scenario))
        from erodem.specimen.pack import check_resources, estimate, generate

        est = estimate(spec, threads=args.threads)
        print(f"erodem pack: {spec.name or args.scenario}: {est.message()}", file=sys.stderr)
        if args.estimate:
            return 0
        check_resources(est, args.force)
        out = Path(args.output) if args.output else Path(f"{Path(args.scenario).stem}.specimen.h5")
        bar = None if args.no_progress else _ProgressBar()
        try:
            specimen = generate(spec, dem=dem, progress=bar, force=args.force, grains=grains,
                                threads=args.threads)
        finally:
            if bar is not None:
                bar.close()
        from erodem.specimen.io import save_specimen

        save_specimen(specimen, out)
    except (ValueError, OSError) as exc:  # SpecimenError is a ValueError
        print(f"erodem pack: error: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    except RuntimeError as exc:  # the engine's BlowUpError: a diagnosis, not a traceback
        print(f"erodem pack: packing failed: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    print(specimen.report.table())
    print(f"wrote {out}")
    if not specimen.report.converged:
        print(f"erodem pack: warning: {specimen.report.note}", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return 0


def load_scenario(path):
    """(SampleSpec, DemSettings, grains or None) of a scenario TOML."""
    from erodem.config.toml import read_toml
    from erodem.specimen.grading import SpecimenError
    from erodem.specimen.spec import DemSettings, SampleSpec

    doc = read_toml(path, SpecimenError)
    grains = None
    sample = doc.get("sample", {})
    if isinstance(sample, dict) and "grains" in sample:
        from erodem.specimen.io import read_grain_csv

        grains = read_grain_csv((path.parent / str(sample["grains"])).resolve())
    spec = SampleSpec.from_scenario(doc, source=str(path), grains=grains)
    dem_table = doc.get("dem", {})
    if not isinstance(dem_table, dict):
        raise SpecimenError(f"{path}: [dem] must be a table")
    dem = DemSettings.from_dict(dem_table)
    dem.validate()
    return spec, dem, grains


class _ProgressBar:
    """tqdm bar over time steps, with the stage, force ratio and overlap as postfix."""

    def __init__(self):
        from tqdm import tqdm

        self.bar = tqdm(unit=" steps", unit_scale=True, file=sys.stderr, dynamic_ncols=True)
        self.last = 0

    def __call__(self, event) -> None:
        self.bar.update(event.steps - self.last)
        self.last = event.steps
        self.bar.set_postfix(stage=event.stage, g=f"{event.gravity_factor:.3g}",
                             scale=f"{event.radius_scale:.3f}",
                             ratio=f"{event.unbalanced_force_ratio:.1e}",
                             overlap=f"{event.max_overlap_ratio:.1e}", refresh=False)

    def close(self) -> None:
        self.bar.close()
