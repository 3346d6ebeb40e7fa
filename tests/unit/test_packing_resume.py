"""The resumable packing (erodem.specimen.resume): a packing killed at any of its checkpoints
and resumed ends with the specimen the uninterrupted packing makes, bit for bit; taking
checkpoints leaves the packing bitwise as it is without them; a checkpoint of another request
is refused, naming the file."""

import hashlib

import numpy as np
import pytest

from erodem.specimen import (
    DemSettings,
    Fraction,
    Grading,
    LayeredParameters,
    PackingParameters,
    SampleSpec,
)
from erodem.specimen.pack import generate
from erodem.specimen.resume import Journal, PackingCheckpoint, PackingResumeError

TWO = Grading([Fraction.single(2e-3, 0.8, "coarse"), Fraction.single(1e-3, 0.2, "fine")])
SMALL = dict(max_steps=3000, deposition_steps=3000, compaction_steps=2000, final_steps=200,
             plateau_steps=1000, check_interval=250)

SPECS = {
    # the skeleton deposited, the fines sifted and grown, compaction stages, settling, the
    # submerged final: every operation of the settled preparation, a recorded placement
    "settled-sifted-submerged": SampleSpec(0.010, 0.008, TWO, porosity=0.45, seed=3,
                                           packing=PackingParameters(submerged_final=True, **SMALL)),
    "confined-cell": SampleSpec(None, 0.008, TWO, porosity=0.40, seed=3, preparation="confined",
                                container_kind="periodic", container_width=0.008,
                                packing=PackingParameters(**SMALL)),
    # two layers (placed, pistoned, held), unloaded, settled, the rest holds
    "layered": SampleSpec(0.010, 0.008, TWO, porosity=0.42, seed=4, preparation="layered",
                          layered=LayeredParameters(layers=2),
                          packing=PackingParameters(**SMALL)),
    # the layers grown in place under the piston (a radius growth per layer, then the servo)
    "layered-growth": SampleSpec(None, 0.008, TWO, porosity=0.42, seed=4, preparation="layered",
                                 container_kind="periodic", container_width=0.008,
                                 layered=LayeredParameters(layers=2, compaction="growth"),
                                 packing=PackingParameters(**SMALL)),
}


class Killed(Exception):
    """Stands for the packing's process being killed just after a checkpoint."""


def _digest(specimen) -> str:
    """Of the grains' positions, velocities, spins, radii and the contact histories."""
    s, c = specimen.state, specimen.contacts
    parts = [s.x, s.v, s.omega, s.radius, c.pair_first, c.pair_second, c.pair_shear,
             *(c.wall_shear[k] for k in sorted(c.wall_shear))]
    return hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in parts)).hexdigest()


def _stages(specimen):
    return [(st["name"], st["steps"], st["ended"], st["last_ratio"]) for st in specimen.report.stages]


def _pack(spec, checkpoint=None):
    return generate(spec, dem=DemSettings(), threads=1, checkpoint=checkpoint)


def _saving(real, path, saves, kill_at=None):
    """``Journal.maybe_save`` that notes each checkpoint written to ``path`` and raises
    :class:`Killed` just after the ``kill_at``-th."""

    def save(self, op, loop_state):
        before = path.stat().st_mtime_ns if path.exists() else None
        real(self, op, loop_state)
        if path.exists() and path.stat().st_mtime_ns != before:
            saves.append(op)
            if kill_at is not None and len(saves) == kill_at:
                raise Killed(op)

    return save


@pytest.fixture(scope="module")
def uninterrupted():
    return {name: _pack(spec) for name, spec in SPECS.items()}


#: where each preparation is killed: the layered (the most operations: placements, pistons,
#: holds, a recorded lid stress) just after its first, a middle and its last checkpoint, the
#: others in the middle
KILL_POINTS = {"settled-sifted-submerged": ("middle",), "confined-cell": ("middle",),
               "layered": ("first", "middle", "last"), "layered-growth": ("middle", "second growth")}


@pytest.mark.parametrize("name", list(SPECS))
def test_checkpoints_change_nothing_and_a_killed_packing_resumes_to_the_same_specimen(
        name, uninterrupted, tmp_path, monkeypatch):
    spec, reference = SPECS[name], uninterrupted[name]
    real = Journal.maybe_save
    # checkpoints at every check: the packing is the one without them, bit for bit
    saves = []
    monkeypatch.setattr(Journal, "maybe_save", _saving(real, tmp_path / "all.h5", saves))
    every = _pack(spec, PackingCheckpoint(tmp_path / "all.h5", every_s=0.0))
    assert _digest(every) == _digest(reference)
    assert _stages(every) == _stages(reference) and every.report.steps == reference.report.steps
    assert len(saves) >= 3, f"{name}: {len(saves)} checkpoints: the packing is too short to test resuming"
    at = {"first": 1, "middle": len(saves) // 2, "last": len(saves)}
    # in the second layer's growth: its targets must not come from the layers below as the
    # replay leaves them (placed, not yet grown; this failed before 2026-12-24)
    after_first_layer = saves.index("layer 1") if "layer 1" in saves else len(saves)
    growth = [k for k, op in enumerate(saves) if op == "growth" and k > after_first_layer]
    if growth:
        at["second growth"] = growth[0] + 1
    for point in KILL_POINTS[name]:
        path = tmp_path / f"kill-{point}.h5"
        written = []
        monkeypatch.setattr(Journal, "maybe_save", _saving(real, path, written, kill_at=at[point]))
        with pytest.raises(Killed):
            _pack(spec, PackingCheckpoint(path, every_s=0.0))
        monkeypatch.setattr(Journal, "maybe_save", real)
        resumed = _pack(spec, PackingCheckpoint(path, every_s=0.0))
        assert _digest(resumed) == _digest(reference), f"killed after checkpoint {at[point]} ({written[-1]})"
        assert _stages(resumed) == _stages(reference)
        assert resumed.report.steps == reference.report.steps
        assert resumed.report.converged == reference.report.converged


def test_a_checkpoint_of_another_request_is_refused_naming_the_file(tmp_path, monkeypatch):
    spec = SPECS["layered"]
    path = tmp_path / "other.h5"
    real = Journal.maybe_save

    def killing(self, op, loop_state):
        real(self, op, loop_state)
        raise Killed(op)

    monkeypatch.setattr(Journal, "maybe_save", killing)
    with pytest.raises(Killed):
        _pack(spec, PackingCheckpoint(path, every_s=0.0))
    monkeypatch.setattr(Journal, "maybe_save", real)
    other = SampleSpec(0.010, 0.008, TWO, porosity=0.42, seed=5, preparation="layered",
                       layered=LayeredParameters(layers=2), packing=PackingParameters(**SMALL))
    with pytest.raises(PackingResumeError, match=r"other\.h5.*another request"):
        _pack(other, PackingCheckpoint(path, every_s=0.0))
    # resume=False: started afresh (and the old file overwritten at its first checkpoint)
    fresh = _pack(other, PackingCheckpoint(path, every_s=0.0, resume=False))
    assert fresh.state.n > 0


SCENARIO = """seed = 3
[sample]
container = { diameter = 0.010, height = 0.008 }
grading = [{ diameter = 2e-3, mass_fraction = 0.8 }, { diameter = 1e-3, mass_fraction = 0.2 }]
porosity = 0.45
[sample.packing]
max_steps = 3000
deposition_steps = 3000
plateau_steps = 1000
final_steps = 200
check_interval = 250
"""


def test_erodem_pack_refuses_a_checkpoint_without_resume_and_resumes_with_it(tmp_path, monkeypatch, capsys):
    from erodem.cli import main
    from erodem.specimen.cli import load_scenario, packing_checkpoint_path

    toml = tmp_path / "s.toml"
    toml.write_text(SCENARIO)
    out = tmp_path / "s.specimen.h5"
    checkpoint = packing_checkpoint_path(out)
    assert main(["pack", str(toml), "-o", str(out), "--resume", "--no-progress"]) == 2
    assert "--resume: no packing checkpoint" in capsys.readouterr().err
    spec, dem, _ = load_scenario(toml)
    real = Journal.maybe_save
    saves = []

    def killing(self, op, loop_state):
        real(self, op, loop_state)
        saves.append(op)
        if len(saves) == 3:
            raise Killed(op)

    monkeypatch.setattr(Journal, "maybe_save", killing)
    with pytest.raises(Killed):
        generate(spec, dem=dem, threads=1, checkpoint=PackingCheckpoint(checkpoint, every_s=0.0))
    monkeypatch.setattr(Journal, "maybe_save", real)
    reference = generate(spec, dem=dem, threads=1)

    assert main(["pack", str(toml), "-o", str(out), "--no-progress", "--threads", "1"]) == 2
    assert f"{checkpoint} holds an interrupted packing: give --resume" in capsys.readouterr().err
    assert main(["pack", str(toml), "-o", str(out), "--no-progress", "--threads", "1", "--resume"]) in (0, 1)
    assert out.exists() and not checkpoint.exists()  # the checkpoint goes once the file is written
    from erodem.specimen.io import load_specimen

    np.testing.assert_array_equal(load_specimen(out).state.x, reference.state.x)


def test_a_stop_request_checkpoints_stops_and_resumes_to_the_same_specimen(uninterrupted, tmp_path, monkeypatch):
    """A SIGTERM while it packs (here requested in-process, as the handler does) stops the
    packing at its next check, after a checkpoint there; resuming ends where the
    uninterrupted packing ends."""
    import signal

    from erodem.interrupts import INTERRUPTS
    from erodem.specimen.resume import PackingInterrupted

    name = "settled-sifted-submerged"
    path = tmp_path / "stopped.h5"
    real = Journal.maybe_save
    checks = []

    def request_at_the_fifth_check(self, op, loop_state):
        checks.append(op)
        if len(checks) == 5:
            INTERRUPTS.request(signal.SIGTERM)
        real(self, op, loop_state)

    monkeypatch.setattr(Journal, "maybe_save", request_at_the_fifth_check)
    with pytest.raises(PackingInterrupted, match=r"interrupted by SIGTERM.*stopped\.h5") as err:
        _pack(SPECS[name], PackingCheckpoint(path, every_s=1e9))  # only the stop writes one
    assert err.value.exit_code == 128 + signal.SIGTERM and path.exists()
    assert INTERRUPTS.signum is None  # the request ends with the packing that honoured it
    monkeypatch.setattr(Journal, "maybe_save", real)
    resumed = _pack(SPECS[name], PackingCheckpoint(path, every_s=1e9))
    assert _digest(resumed) == _digest(uninterrupted[name])


def test_fingerprint_reads_the_request_not_its_spelling():
    """A checkpoint's digest changes with what the request asks for, not with keys left at
    their defaults or a preparation's unused keys: a key added to a later erodem at its
    default keeps a checkpoint valid (the study's periodic-2x packing was refused once when
    ``layered.compaction`` was added)."""
    from dataclasses import replace

    from erodem.specimen.resume import request_fingerprint

    base = SPECS["settled-sifted-submerged"]
    dem = DemSettings()
    digest = request_fingerprint(base, dem)
    # the same request spelled with its defaults written out
    spelled = replace(base, layered=LayeredParameters(), preparation="settled")
    assert request_fingerprint(spelled, dem) == digest
    # the layered keys of a settled specimen are not read by it
    assert request_fingerprint(replace(base, layered=LayeredParameters(layers=5)), dem) == digest
    # but they are part of a layered one's request
    lay = SPECS["layered"]
    assert request_fingerprint(replace(lay, layered=LayeredParameters(layers=3)), dem) \
        != request_fingerprint(lay, dem)
    # and every setting that differs changes it
    assert request_fingerprint(replace(base, seed=4), dem) != digest
    assert request_fingerprint(replace(base, porosity=0.44), dem) != digest
    assert request_fingerprint(replace(base, packing=replace(base.packing, max_steps=3001)), dem) != digest
    assert request_fingerprint(base, DemSettings(effective_modulus=2e8)) != digest
