"""Sweep files: expansion into points and seeded runs, specimen sharing, and bad input
refused up front with the field, the value and the nearest valid key."""

import tomllib

import pytest

from erodem.config.scenario import parse_scenario_text
from erodem.sweep import SweepError, load_sweep
from erodem.sweep import keys as K
from erodem.sweep.tomlw import dumps

#: a tiny scenario: ~220 grains (3 mm / 1 mm, 4:1) in a 12 mm cylinder, 3 gradient steps
#: of 1 ms; packs in ~2 s and runs in ~1 s on one thread once Numba's cache is warm
TINY_BASE = """
name = "tiny"
seed = 1

[sample]
container = { diameter = 0.012, height = 0.008 }
grading = [ { diameter = 3.0e-3, mass_fraction = 0.8 }, { diameter = 1.0e-3, mass_fraction = 0.2 } ]
density = 2650.0
porosity = 0.45
packing = { max_steps = 20000, deposition_steps = 20000, compaction_steps = 10000, stage_steps = 500 }

[dem]
timestep = 2e-7
effective_modulus = 1e8
stiffness_ratio = 1.25
friction = 0.5
wall_friction = 0.5

[fluid]
cell_size = 4e-3
headroom = 0.008

[coupling]
interval = 100

[loading]
gradient = { kind = "steps", start = 1.0, step = 1.0, period = 1e-3 }
duration = 3e-3

[output]
interval = 2e-4
snapshot_interval = 1e-3
checkpoint_interval = 1e-3
"""


def write_sweep(tmp_path, body: str, base: str = TINY_BASE):
    (tmp_path / "base.toml").write_text(base)
    path = tmp_path / "sweep.toml"
    path.write_text('base = "base.toml"\n' + body)
    return path


def test_grid_is_the_product_with_seeds_and_threads(tmp_path):
    spec = load_sweep(write_sweep(tmp_path, """
replicates = 3
threads_per_run = 2
[grid]
"sample.porosity" = [0.40, 0.45]
"dem.friction" = [0.3, 0.5]
"""))
    assert spec.keys == ("sample.porosity", "dem.friction")
    assert len(spec.points) == 4 and len(spec.tasks) == 12
    assert [p.values for p in spec.points] == [
        {"sample.porosity": 0.40, "dem.friction": 0.3}, {"sample.porosity": 0.40, "dem.friction": 0.5},
        {"sample.porosity": 0.45, "dem.friction": 0.3}, {"sample.porosity": 0.45, "dem.friction": 0.5}]
    # replicate-major order; seeds base.seed + 0 .. replicates-1
    assert [t.seed for t in spec.tasks] == [1] * 4 + [2] * 4 + [3] * 4
    assert [t.point for t in spec.tasks[:4]] == ["p000", "p001", "p002", "p003"]
    t = spec.tasks[5]
    sc = parse_scenario_text(t.scenario_text)  # the run folder's scenario.toml is valid
    assert (sc.seed, sc.sample.porosity, sc.dem.friction, sc.dem.threads) == (2, 0.40, 0.5, 2)
    assert t.run_id == "p001-2"


def test_specimen_is_shared_only_by_runs_with_the_same_packing_inputs(tmp_path):
    spec = load_sweep(write_sweep(tmp_path, """
replicates = 2
[grid]
"loading.gradient.step" = [0.5, 1.0]
"sample.porosity" = [0.40, 0.45]
"""))
    by = {(t.point, t.seed): t.specimen_hash for t in spec.tasks}
    # the gradient step does not enter the packing: p000/p002 share (same porosity), per seed
    assert by["p000", 1] == by["p002", 1] and by["p001", 1] == by["p003", 1]
    assert by["p000", 1] != by["p001", 1]  # porosity differs
    assert by["p000", 1] != by["p000", 2]  # seed differs
    assert len(set(by.values())) == 4  # 8 runs, 4 packings


def test_friction_enters_the_specimen_hash(tmp_path):
    spec = load_sweep(write_sweep(tmp_path, '[grid]\n"dem.friction" = [0.3, 0.5]\n'))
    assert spec.tasks[0].specimen_hash != spec.tasks[1].specimen_hash


def test_points_quoted_unquoted_indexed_and_a_whole_gradient(tmp_path):
    spec = load_sweep(write_sweep(tmp_path, """
[[points]]
sample.porosity = 0.40
[[points]]
"sample.porosity" = 0.40
"sample.grading[0].mass_fraction" = 0.7
"sample.grading[1].mass_fraction" = 0.3
[[points]]
loading.gradient = { kind = "constant", value = 2.0 }
"""))
    assert spec.keys == ("sample.porosity", "sample.grading[0].mass_fraction",
                         "sample.grading[1].mass_fraction", "loading.gradient")
    p0, p1, p2 = spec.points
    assert p0.values["sample.porosity"] == 0.40 and p2.values["sample.porosity"] == 0.45  # base
    assert p1.values["sample.grading[1].mass_fraction"] == 0.3
    assert p0.values["sample.grading[1].mass_fraction"] == 0.2
    # the gradient table replaces the base's (a steps gradient with other keys)
    assert p2.doc["loading"]["gradient"] == {"kind": "constant", "value": 2.0}
    assert p2.values["loading.gradient"] == {"kind": "constant", "value": 2.0}


def test_no_grid_is_an_ensemble_of_the_base(tmp_path):
    spec = load_sweep(write_sweep(tmp_path, "replicates = 4\n"))
    assert spec.mode == "ensemble" and spec.keys == () and len(spec.points) == 1
    assert [t.seed for t in spec.tasks] == [1, 2, 3, 4]
    assert len({t.specimen_hash for t in spec.tasks}) == 4


@pytest.mark.parametrize("body, expected", [
    ('[grid]\n"dem.fricton" = [0.3]\n', "did you mean 'dem.friction'"),
    ('[grid]\n"sampel.porosity" = [0.3]\n', "did you mean 'sample.porosity'"),
    ('[grid]\n"sample.packing.max_step" = [10]\n', "did you mean 'sample.packing.max_steps'"),
    ('[[points]]\n"loading.gradient.vlaue" = 2.0\n', "did you mean 'loading.gradient.value'"),
    ('[grid]\n"dem.friction.x" = [1]\n', "dem.friction is a value, not a table"),
    ('[grid]\n"sample.grading.diameter" = [1e-3]\n', "sample.grading is a list"),
    ('[grid]\n"dem.friction" = 0.3\n', "grid.dem.friction = 0.3: must be a non-empty list"),
    ('[grid]\n"dem.friction" = []\n', "must be a non-empty list"),
    ('[grid]\n"seed" = [1, 2]\n', "set by 'replicates'"),
    ('[grid]\n"dem.threads" = [1, 2]\n', "set by 'threads_per_run'"),
    ('[grid]\n"loading.gradient" = [{kind = "constant", value = 1.0}]\n"loading.gradient.value" = [1.0]\n',
     "overlap"),
    ('replicate = 2\n', "did you mean 'replicates'"),
    ('replicates = 0\n', "replicates = 0: must be an integer >= 1"),
    ('threads_per_run = 1.5\n', "threads_per_run = 1.5: must be an integer >= 1"),
    ('[grid]\n"dem.friction" = [0.3]\n[[points]]\n"dem.friction" = 0.3\n', "not both"),
    ('[[points]]\n"sample.grading[2].diameter" = 1e-3\n', "has 2 entries (indices 0..1)"),
])
def test_bad_sweep_files_are_refused_naming_the_key(tmp_path, body, expected):
    with pytest.raises(SweepError, match=None) as err:
        load_sweep(write_sweep(tmp_path, body))
    assert expected in str(err.value)


def test_every_expanded_scenario_is_checked_and_all_problems_are_listed(tmp_path):
    with pytest.raises(SweepError) as err:
        load_sweep(write_sweep(tmp_path, """
[grid]
"sample.porosity" = [0.40, 1.2]
"dem.friction" = [-0.1, 0.5]
"""))
    msg = str(err.value)
    assert "3 of 4 point(s) are not valid scenarios (nothing was run)" in msg
    assert "point p000 (sample.porosity = 0.4, dem.friction = -0.1): dem.friction = -0.1" in msg
    assert "sample.porosity = 1.2: Input should be less than 1" in msg
    # grading mass fractions that no longer sum to 1, and a packing key the model does not know
    with pytest.raises(SweepError, match="grading mass fractions sum to 1.1"):
        load_sweep(write_sweep(tmp_path, '[[points]]\n"sample.grading[1].mass_fraction" = 0.3\n'))


def test_missing_base_and_bad_toml(tmp_path):
    (tmp_path / "s.toml").write_text('base = "nope.toml"\n')
    with pytest.raises(SweepError, match="nope.toml.*no such scenario file"):
        load_sweep(tmp_path / "s.toml")
    (tmp_path / "s.toml").write_text('base = \n')
    with pytest.raises(SweepError, match="not valid TOML"):
        load_sweep(tmp_path / "s.toml")


def test_key_parsing_round_trip():
    assert K.parse_key("sample.grading[1].mass_fraction") == ("sample", "grading", 1, "mass_fraction")
    assert K.format_key(("sample", "grading", 1, "mass_fraction")) == "sample.grading[1].mass_fraction"
    with pytest.raises(SweepError, match="segment 'a b' is not a name"):
        K.parse_key("dem.a b")


def test_toml_writer_round_trips_a_scenario():
    doc = tomllib.loads(TINY_BASE)
    doc["loading"]["gradient"] = {"kind": "table", "time": [0.0, 1e-3], "value": [0.5, 2.0]}
    doc["name"] = 'quote " and \\ backslash'
    assert tomllib.loads(dumps(doc)) == doc
