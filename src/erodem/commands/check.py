"""``erodem check SCENARIO [--for run|pack|assess]``: validate only, nothing allocated.

The scenario is read with the one schema (every table, unknown keys with the nearest
valid one), checked for what the command needs (``[loading]`` for a run, grains that
fit the container) and, where a specimen would be packed, its grain count and memory
estimated and refused as ``pack`` and ``run`` would refuse them.
"""

from __future__ import annotations

import sys

#: exit code of an invalid scenario
EXIT_INVALID = 2


def add_arguments(parser):
    parser.add_argument("scenario", help="scenario TOML")
    parser.add_argument("--for", dest="purpose", choices=("run", "pack", "assess"), default=None,
                        help="the command to check for (default: run when the scenario has "
                             "[loading], else pack)")


def run(args) -> int:
    from pathlib import Path

    from erodem.config.scenario import ScenarioError, load_scenario

    path = Path(args.scenario)
    purpose = args.purpose or "check"
    try:
        sc = load_scenario(path, purpose=purpose)
        lines = [_what(sc, purpose)]
        packs = purpose in ("run", "pack", "check") and (sc.sample.file is None
                                                         or not sc.sample.is_specimen_file)
        if packs:
            from erodem.specimen.request import specimen_request

            request = specimen_request(sc, path.parent)
            lines.append(f"specimen: {request.estimate.message()}")
        if purpose == "assess":
            from erodem.assess.grading import scenario_sample

            scenario_sample(sc)
    except ScenarioError as err:
        msg = str(err)
        print(msg if msg.startswith(str(path)) else f"{path}: {msg}", file=sys.stderr)
        return EXIT_INVALID
    print(f"{args.scenario}: " + "\n  ".join(lines))
    return 0


def _what(sc, purpose: str) -> str:
    if purpose == "check":
        purpose = "run" if sc.loading is not None else "pack"
    if purpose == "run":
        rest = sc.loading.rest
        held = f", of which a rest of {rest:g} s at i = 0 first" if rest > 0 else ""
        return (f"valid for erodem run ({sc.name!r}; duration {sc.loading.duration:g} s{held}, "
                f"DEM step {_step(sc)}, fluid step {sc.fluid_timestep:g} s)")
    if purpose == "pack":
        return (f"valid for erodem pack ({sc.name!r}; no [loading]: check it with --for run "
                f"before a run)" if sc.loading is None else f"valid for erodem pack ({sc.name!r})")
    return f"valid for erodem assess ({sc.name!r})"


def _step(sc) -> str:
    if sc.auto_timestep:
        return f"auto ({sc.dem.timestep_safety:g} x the critical step, dividing the fluid step)"
    return f"{sc.dem.timestep:g} s"
