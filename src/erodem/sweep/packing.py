"""What packs a run's specimen, and the hash that names it in the specimen cache.

The hash is taken over exactly what the packer receives (the
:class:`~erodem.specimen.SampleSpec` and :class:`~erodem.specimen.DemSettings` built
from the scenario, the thread count) and the erodem version, not over a hand-kept list
of scenario keys: a key that starts to matter to the packing enters the hash with it.
Runs whose packer inputs are equal share one specimen, packed once.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

from erodem import __version__

#: characters of the specimen hash kept in file names (64 bits)
HASH_CHARS = 16
#: SampleSpec fields that label the specimen but do not change its grains
LABEL_FIELDS = ("name",)


def packing_inputs(scenario, base_dir: Path):
    """(SampleSpec, DemSettings) the run driver packs ``scenario``'s specimen with.

    Uses :func:`erodem.specimen.specimen_request` where the specimen package has it (the
    run driver's own request), else builds the same two objects as the driver does.
    """
    import erodem.specimen as specimen

    request = getattr(specimen, "specimen_request", None)
    if request is not None:
        r = request(scenario, base_dir)
        return r.spec, r.dem
    sc = scenario
    spec = specimen.SampleSpec.from_scenario(sc.to_toml_dict())
    dem = specimen.DemSettings(timestep=sc.reference_timestep, effective_modulus=sc.dem.effective_modulus,
                               stiffness_ratio=sc.dem.stiffness_ratio, friction=sc.dem.friction,
                               wall_friction=sc.dem.wall_friction)
    return spec, dem


def specimen_hash(scenario, base_dir: Path) -> str | None:
    """Hash of the packer's inputs for ``scenario``; ``None`` when it loads a specimen file.

    The seed, container, grading, density, porosity and packing parameters (in the
    SampleSpec), the contact law and time step the packing is made for (DemSettings),
    the thread count (the same seed gives the same grains on the same thread count) and
    the erodem version. Loading, fluid, coupling, output and the name do not enter.
    """
    if scenario.sample.file is not None:
        return None
    spec, dem = packing_inputs(scenario, base_dir)
    inputs = {
        "spec": {k: v for k, v in spec.to_dict().items() if k not in LABEL_FIELDS},
        "dem": dataclasses.asdict(dem),
        "threads": scenario.dem.threads,
        "erodem_version": __version__,
    }
    blob = json.dumps(inputs, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:HASH_CHARS]
