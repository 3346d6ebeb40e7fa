"""The layered preparation's keys and pieces (issue 22; docs/specimen.md, "Layered
preparation"), and the split of pack.py: the settled and confined preparations bitwise
as before it."""

import hashlib
import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from erodem.config.errors import ScenarioError
from erodem.config.scenario import load_scenario
from erodem.specimen import DemSettings, Fraction, Grading, LayeredParameters, PackingParameters, SampleSpec
from erodem.specimen.layered import layer_heights, layer_shares

#: the commit before pack.py was split (the reference for the bitwise comparison)
PRE_SPLIT_COMMIT = "3815a72"
REPO = Path(__file__).resolve().parents[2]
#: relative tolerance of the layers' volume shares (a fraction's grains are whole grains)
SHARE_RTOL = 0.05

GRADING = Grading([Fraction.single(7.5e-3, 0.8, "coarse"), Fraction.single(0.75e-3, 0.2, "fine")])


def _doc(**layered):
    doc = {"seed": 1, "sample": {"container": {"diameter": 0.02, "height": 0.02},
                                 "grading": [{"diameter": 7.5e-3, "mass_fraction": 0.8},
                                             {"diameter": 0.75e-3, "mass_fraction": 0.2}],
                                 "porosity": 0.35, "preparation": "layered"}}
    if layered:
        doc["sample"]["layered"] = layered
    return doc


def test_layered_keys_have_defaults_and_reach_the_request():
    sc = load_scenario(_doc(layers=2, under_compaction=0.1, compaction_stress=2e4, seating_stress=50.0),
                       purpose="pack")
    spec = SampleSpec.from_scenario(sc)
    assert spec.preparation == "layered"
    assert spec.layered == LayeredParameters(layers=2, under_compaction=0.1, compaction_stress=2e4,
                                             seating_stress=50.0)
    assert SampleSpec.from_dict(spec.to_dict()).layered == spec.layered  # the sample file keeps them


@pytest.mark.parametrize("key, value, words", [
    ("layers", 0, "greater than or equal to 1"),
    ("under_compaction", 1.0, "less than 1"),
    ("compaction_stress", 0.0, "greater than 0"),
    ("seating_stress", -1.0, "greater than or equal to 0"),
    ("piston_speed", 0.0, "greater than 0"),
    ("pistons", 1, "pistons"),
    ("compaction", "pressed", "'piston' or 'growth'"),
])
def test_bad_layered_keys_are_refused_naming_the_key(key, value, words):
    with pytest.raises(ScenarioError) as err:
        load_scenario(_doc(**{key: value}), purpose="pack")
    assert f"sample.layered.{key}" in str(err.value) and words in str(err.value)


def test_layers_thinner_than_the_largest_grain_are_refused():
    with pytest.raises(ScenarioError, match=r"sample.layered.layers = 4.*thinner than the largest grain "
                                            r"\(7.5 mm\).*at most 2 layers"):
        load_scenario(_doc(layers=4), purpose="pack")


def test_layered_keys_need_the_layered_preparation():
    doc = _doc(layers=2)
    doc["sample"]["preparation"] = "settled"
    with pytest.raises(ScenarioError, match="sample.layered.*preparation = 'settled'"):
        load_scenario(doc, purpose="pack")
    with pytest.raises(ScenarioError, match="sample.preparation"):
        SampleSpec(0.02, 0.02, GRADING, preparation="pressed").validate()


def test_other_preparations_keep_their_request_dict():
    """The layered keys enter only a layered request's dict, so a settled or confined
    request's dict (and the sweep's specimen hash of it) is as it was."""
    assert "layered" not in SampleSpec(0.02, 0.02, GRADING).to_dict()
    assert "layered" in SampleSpec(0.02, 0.02, GRADING, preparation="layered").to_dict()


def test_layer_heights_follow_the_under_compaction_criterion():
    h = layer_heights(np.ones(4), 0.02, 0.12)
    # h_i = H/N (i - 1 + 1 + U_i), U_i = U_1 (N - i) / (N - 1)
    assert h == pytest.approx([0.005 * 1.12, 0.005 * (1 + 1.08), 0.005 * (2 + 1.04), 0.02], rel=1e-14)
    assert layer_heights(np.ones(1), 0.02, 0.12) == pytest.approx([0.02], rel=1e-15)


def test_each_layer_is_a_homogeneous_share_of_every_fraction():
    rng = np.random.default_rng(0)
    d, frac = GRADING.draw(0.65 * np.pi * 0.02**2 * 0.04 / 4, rng)
    r = 0.5 * d
    layer = layer_shares(r, frac, 2, rng)
    for k in range(2):
        v = r[frac == k] ** 3
        shares = [v[layer[frac == k] == i].sum() / v.sum() for i in range(2)]
        tol = SHARE_RTOL if k == 1 else float(v.max() / v.sum())  # the coarse: whole grains
        assert shares == pytest.approx([0.5, 0.5], abs=tol)


def _pre_split_pack():
    """pack.py as it was before the split, loaded from git; None in a shallow clone (which
    cannot hold it: the test then checks the packing's physics only)."""
    try:
        src = subprocess.run(["git", "show", f"{PRE_SPLIT_COMMIT}:src/erodem/specimen/pack.py"],
                             cwd=REPO, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        shallow = subprocess.run(["git", "rev-parse", "--is-shallow-repository"], cwd=REPO,
                                 capture_output=True, text=True).stdout.strip() == "true"
        if shallow:  # a shallow clone cannot hold the reference: the comparison cannot run
            return None
        pytest.fail(f"{PRE_SPLIT_COMMIT}:src/erodem/specimen/pack.py is not in this checkout's history")
    name = "erodem.specimen._pack_before_split"
    spec = importlib.util.spec_from_loader(name, loader=None)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    exec(compile(src, f"{PRE_SPLIT_COMMIT}:pack.py", "exec"), mod.__dict__)
    return mod


SMALL = dict(max_steps=3000, deposition_steps=3000, compaction_steps=2000, final_steps=200,
             plateau_steps=1000)
TWO = Grading([Fraction.single(2e-3, 0.8, "coarse"), Fraction.single(1e-3, 0.2, "fine")])


@pytest.mark.parametrize("spec", [
    SampleSpec(0.008, 0.006, Grading([Fraction.single(2e-3, 1.0, "grain")]), porosity=0.5, seed=1,
               packing=PackingParameters(max_steps=2000, deposition_steps=2000, final_steps=100)),
    SampleSpec(0.010, 0.008, TWO, porosity=0.45, seed=3, packing=PackingParameters(submerged_final=True, **SMALL)),
    SampleSpec(0.010, 0.008, TWO, porosity=0.40, seed=3, preparation="confined", packing=PackingParameters(**SMALL)),
    SampleSpec(None, 0.008, TWO, porosity=0.40, seed=3, preparation="confined", container_kind="periodic",
               container_width=0.008, packing=PackingParameters(**SMALL)),
], ids=["tiny-settled", "settled-sifted-submerged", "confined", "confined-cell"])
def test_the_split_leaves_settled_and_confined_bitwise_unchanged(spec):
    from erodem.specimen import measure
    from erodem.specimen.pack import generate

    old = _pre_split_pack()
    a = generate(spec, dem=DemSettings(), threads=1)
    # the packing's physics, with or without the reference: every grain inside the container
    # (a wall overlap of at most the confined bound), no runaway overlap, each fraction's
    # mass share within one of its largest grains of the grading's
    s, r = a.state, a.report
    assert measure.grains_outside(s.x, s.radius, spec.container_radius, None, overlap_ratio=0.15,
                                  periodic=spec.periodic) == 0
    assert r.max_overlap_ratio < 0.15
    vol = s.radius**3
    for k, f in enumerate(spec.grading.fractions):
        share = vol[s.fraction == k].sum() / vol.sum()
        assert share == pytest.approx(f.mass_fraction, abs=vol[s.fraction == k].max() / vol.sum())
    if old is None:
        return
    b = old.generate(spec, dem=DemSettings(), threads=1)
    digest = [hashlib.sha256(s.state.x.tobytes() + s.state.radius.tobytes()).hexdigest() for s in (a, b)]
    assert digest[0] == digest[1]
    assert a.report.steps == b.report.steps


@pytest.mark.parametrize("seed", [4, 5])
def test_a_stalled_settling_gets_a_short_final_stage(seed):
    """The layered rests: a settling that ends by its stall rule is followed by final_steps at
    the run's step (a whole second window would show again what the first showed); one that
    ends otherwise gets the full final stage, which may stall in its turn. Either way the rule
    is checked on the stage log."""
    from erodem.specimen.pack import generate

    spec = SampleSpec(0.010, 0.008, TWO, porosity=0.42, seed=seed, preparation="layered",
                      layered=LayeredParameters(layers=2), packing=PackingParameters(**SMALL, check_interval=250))
    stages = generate(spec, dem=DemSettings(), threads=1).report.stages
    settling = [st for st in stages if st["name"] == "settling"][-1]
    final = [st for st in stages if st["name"] == "final"][0]
    if settling["ended"] == "plateau":
        assert final["steps"] <= SMALL["final_steps"] + 250 and final["ended"] != "plateau"
    else:
        assert final["steps"] >= SMALL["final_steps"]
