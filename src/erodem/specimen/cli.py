"""``erodem pack SCENARIO.toml [-o specimen.h5] [--force] [--threads N] [--resume]``.

While it packs, the packing checkpoints itself every ``PACKING_CHECKPOINT_S`` (5 min) of
wall time into ``<specimen stem>.packing.h5`` beside the sample file; ``--resume``
continues an interrupted packing from there, to the specimen the uninterrupted one makes
(:mod:`erodem.specimen.resume`), and the checkpoint is removed once the sample file is
written.

Reads the scenario with the one schema (:func:`erodem.config.scenario.load_scenario`,
every table checked as ``erodem check`` does), packs the specimen of its ``seed``,
``name``, ``[sample]`` (with ``[sample.packing]``) and the ``[dem]`` step, stiffness
and friction, prints the report and writes the HDF5 sample file. Thin layer over
:func:`erodem.specimen.specimen_request` and :func:`erodem.specimen.generate`; numpy,
numba and h5py are imported in :func:`run`.
"""

from __future__ import annotations

import sys

#: exit code of an input error (message printed, no traceback)
EXIT_INPUT_ERROR = 2
#: exit code when packing stopped before equilibrium (the file is still written)
EXIT_NOT_CONVERGED = 1
#: exit code of an interrupted packing (Ctrl-C: 128 + SIGINT)
EXIT_INTERRUPTED = 130


def add_arguments(parser) -> None:
    """Add the ``erodem pack`` arguments to ``parser``."""
    parser.add_argument("scenario", metavar="SCENARIO.toml",
                        help="scenario with seed, [sample] and [dem]")
    parser.add_argument("-o", "--output", metavar="SPECIMEN.h5", default=None,
                        help="sample file to write (default: <scenario stem>.specimen.h5 "
                             "in the current directory)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the sample file if it exists (refused otherwise)")
    parser.add_argument("--force", action="store_true",
                        help="pack even when the estimate exceeds this machine's memory")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="Numba threads (default: all)")
    parser.add_argument("--estimate", action="store_true",
                        help="print the grain count, memory and time estimate and stop")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--resume", action="store_true",
                        help="continue an interrupted packing from its checkpoint "
                             "(<SPECIMEN>.packing.h5, written every 5 min while it packs)")
    parser.add_argument("--checkpoint-every", type=float, default=None, metavar="SECONDS",
                        help="wall time between two packing checkpoints (default 300 s)")


def run(args) -> int:
    """Pack the specimen of ``args.scenario``; 0 on success, 2 on an input error, 128 +
    the signal when a SIGTERM or SIGINT stopped it (a checkpoint written: ``--resume``)."""
    from pathlib import Path

    from erodem.specimen.resume import PackingInterrupted

    try:
        from erodem.config.scenario import load_scenario as load
        from erodem.specimen.pack import check_resources, generate
        from erodem.specimen.request import specimen_request

        path = Path(args.scenario)
        scenario = load(path, purpose="pack")
        threads = args.threads or scenario.dem.threads
        request = specimen_request(scenario, path.parent, threads=threads, force=True)
        spec, est = request.spec, request.estimate
        print(f"erodem pack: {spec.name or args.scenario}: {est.message()}", file=sys.stderr)
        if args.estimate:
            return 0
        check_resources(est, args.force)
        out = Path(args.output) if args.output else Path(f"{path.stem}.specimen.h5")
        if out.exists() and not args.overwrite:  # checked before packing, never replaced silently
            import time

            raise ValueError(f"{out} already exists (written {time.strftime('%Y-%m-%d %H:%M', time.localtime(out.stat().st_mtime))}): "
                             "give --overwrite to replace it, or another -o file")
        from erodem.specimen.resume import PackingCheckpoint

        from erodem.specimen.resume import PACKING_CHECKPOINT_S

        every = PACKING_CHECKPOINT_S if args.checkpoint_every is None else args.checkpoint_every
        if not every >= 0.0:
            raise ValueError(f"--checkpoint-every {every!r}: must be >= 0 s")
        checkpoint = PackingCheckpoint(packing_checkpoint_path(out), every_s=every, resume=args.resume)
        if checkpoint.path.exists() and not (args.resume or args.overwrite):
            raise ValueError(f"{checkpoint.path} holds an interrupted packing: give --resume to continue "
                             "it, or --overwrite to pack afresh")
        if args.resume and not checkpoint.path.exists():
            raise ValueError(f"--resume: no packing checkpoint {checkpoint.path} (it is written every "
                             f"{checkpoint.every_s / 60:g} min while a packing runs)")
        bar = None if args.no_progress else _ProgressBar()
        try:
            specimen = generate(spec, dem=request.dem, progress=bar, force=args.force,
                                grains=request.grains, threads=threads, checkpoint=checkpoint)
        finally:
            if bar is not None:
                bar.close()
        from erodem.specimen.io import save_specimen

        save_specimen(specimen, out)
        checkpoint.discard()
    except (ValueError, OSError) as exc:  # SpecimenError is a ValueError
        print(f"erodem pack: error: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    except PackingInterrupted as exc:
        print(f"erodem pack: {exc}; --resume continues it", file=sys.stderr)
        return exc.exit_code
    except RuntimeError as exc:  # the engine's BlowUpError: a diagnosis, not a traceback
        print(f"erodem pack: packing failed: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    except KeyboardInterrupt:
        path = packing_checkpoint_path(out) if "out" in locals() else None
        where = (f"; --resume continues from {path}" if path is not None and path.exists()
                 else "; no checkpoint was written yet")
        print(f"erodem pack: interrupted{where}", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(specimen.report.table())
    print(f"wrote {out}")
    if not specimen.report.converged:
        print(f"erodem pack: warning: {specimen.report.note}", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return 0


def packing_checkpoint_path(out):
    """The packing checkpoint beside the sample file ``out``: ``<stem>.packing.h5``."""
    from pathlib import Path

    out = Path(out)
    return out.with_name(f"{out.stem}.packing.h5")


def load_scenario(path):
    """(SampleSpec, DemSettings, grains or None) of a scenario TOML, read with the one
    schema for packing (the request is not checked against this machine here)."""
    from pathlib import Path

    from erodem.config.scenario import load_scenario as load
    from erodem.specimen.request import specimen_request

    path = Path(path)
    request = specimen_request(load(path, purpose="pack"), path.parent, force=True)
    return request.spec, request.dem, request.grains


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
