"""sample.packing.settling_local_damping: the settled preparation's settling stages (at the
run's friction, step 3 of erodem.specimen.settled) take their own Cundall alpha, the growth
and compaction before them keep local_damping; unset, the packing is the one before the key
(its request digest too, so an older packing checkpoint still resumes)."""

import pytest

from erodem.specimen import DemSettings, Fraction, Grading, PackingParameters, SampleSpec
from erodem.specimen.pack import generate
from erodem.specimen.resume import request_fingerprint
from erodem.specimen.settling import StageRunner

TWO = Grading([Fraction.single(2e-3, 0.8, "coarse"), Fraction.single(1e-3, 0.2, "fine")])
#: sifted fines (as the seed's size ratio of 10 gives them): their compaction stages run too
SMALL = dict(max_steps=2000, deposition_steps=2000, compaction_steps=1000, final_steps=200,
             plateau_steps=500, check_interval=250, fines_placement="sifted")


def _damping_by_stage(monkeypatch, **packing):
    seen = []
    real = StageRunner.settle

    def settle(self, stage, **kwargs):
        seen.append((stage, self.engine.local_damping))
        return real(self, stage, **kwargs)

    monkeypatch.setattr(StageRunner, "settle", settle)
    spec = SampleSpec(0.010, 0.008, TWO, porosity=0.45, seed=3, packing=PackingParameters(**SMALL, **packing))
    generate(spec, dem=DemSettings(), threads=1)
    return seen


def test_the_settling_stages_take_their_own_damping(monkeypatch):
    seen = _damping_by_stage(monkeypatch, local_damping=0.7, settling_local_damping=0.4)
    stages = [name for name, _ in seen]
    assert "deposition" in stages and "compaction" in stages and "settling" in stages
    first_settling = stages.index("settling")
    assert all(d == 0.7 for _, d in seen[:first_settling])  # deposition, compaction: local_damping
    assert all(d == 0.4 for _, d in seen[first_settling:])  # settling and final


def test_unset_it_is_local_damping_throughout_and_leaves_the_request_digest(monkeypatch):
    seen = _damping_by_stage(monkeypatch, local_damping=0.7)
    assert {d for _, d in seen} == {0.7}
    spec = SampleSpec(0.010, 0.008, TWO, porosity=0.45, seed=3, packing=PackingParameters(**SMALL))
    unset = SampleSpec(0.010, 0.008, TWO, porosity=0.45, seed=3,
                       packing=PackingParameters(**SMALL, settling_local_damping=None))
    assert request_fingerprint(spec, DemSettings()) == request_fingerprint(unset, DemSettings())
    given = SampleSpec(0.010, 0.008, TWO, porosity=0.45, seed=3,
                       packing=PackingParameters(**SMALL, settling_local_damping=0.5))
    assert request_fingerprint(given, DemSettings()) != request_fingerprint(spec, DemSettings())


def test_a_settling_damping_out_of_range_is_refused_naming_the_key():
    from erodem.config.scenario import ScenarioError, parse_scenario_text
    from erodem.simulation import DEFAULT_SCENARIO

    text = DEFAULT_SCENARIO.replace("packing = { max_steps = 60000 }",
                                    "packing = { max_steps = 60000, settling_local_damping = 1.5 }")
    assert text != DEFAULT_SCENARIO
    with pytest.raises(ScenarioError, match="settling_local_damping"):
        parse_scenario_text(text)
