"""Scenario validation: good files pass, each kind of bad input names key, value and rule;
one schema for every table and command (issue 16)."""

import tomllib

import pytest

from erodem.config.scenario import (
    PURPOSES,
    ScenarioError,
    load_scenario,
    parse_scenario_text,
)
from erodem.schedules import GradientSchedule

GOOD = '''
name = "test model, i = 4"
seed = 1
[sample]
container = { diameter = 0.020, height = 0.040 }
grading = [ { diameter = 7.5e-3, mass_fraction = 0.8 }, { diameter = 0.75e-3, mass_fraction = 0.2 } ]
density = 2650.0
porosity = 0.35
[dem]
timestep = 2e-7
effective_modulus = 1e8
stiffness_ratio = 1.25
friction = 0.5
wall_friction = 0.5
local_damping = 0.0
fixed = false
[fluid]
cell_size = 5e-3
density = 1000.0
viscosity = 1e-3
timestep = 2e-5
porosity_method = "polyhedron"
headroom = 0.02
[coupling]
interval = 100
[loading]
gradient = { kind = "constant", value = 4.0 }
duration = 0.05
[output]
interval = 1e-3
snapshot_interval = 1e-2
checkpoint_interval = 1e-2
'''


def test_good_scenario_passes():
    s = parse_scenario_text(GOOD)
    assert s.loading.gradient.value == 4.0
    assert s.fluid_timestep == pytest.approx(2e-5)
    assert s.sample.grading[0].diameter == 7.5e-3


@pytest.mark.parametrize("old,new,expect", [
    ("timestep = 2e-7", "timestpe = 2e-7", "dem.timestpe = 2e-07: unknown key; did you mean 'timestep'?"),
    ("porosity = 0.35", "porosity = 1.35", "sample.porosity = 1.35: Input should be less than 1; "
                                           "allowed range is (0, 1)"),
    ("friction = 0.5\nwall", "friction = -0.5\nwall", "dem.friction = -0.5"),
    ('"constant", value = 4.0', '"ramp", value = 4.0', "'constant', 'steps', 'table'"),
    ("mass_fraction = 0.2", "mass_fraction = 0.3", "sum to 1.1; they must sum to 1"),
    ("timestep = 2e-5", "timestep = 3e-5", "fluid.timestep = 3e-05 s must equal coupling.interval"),
    ('value = 4.0', 'value = "x"', "loading.gradient.value = 'x': Input should be a valid number"),
    ('value = 4.0', 'value = "4.0"', "loading.gradient.value = '4.0': Input should be a valid number"),
    ("fixed = false", "fixed = 1", "dem.fixed = 1: Input should be a valid boolean"),
    ('porosity_method = "polyhedron"', 'porosity_method = "cube"', "'polyhedron' or 'centroid'"),
    ("diameter = 0.75e-3,", "diameter = -0.75e-3,", "sample.grading[1].diameter = -0.00075"),
    ("duration = 0.05", "", "loading.duration: required key is missing"),
])
def test_bad_input_messages(old, new, expect):
    assert old in GOOD
    with pytest.raises(ScenarioError) as err:
        parse_scenario_text(GOOD.replace(old, new, 1))
    assert expect in str(err.value)


def test_not_toml():
    with pytest.raises(ScenarioError, match="not valid TOML"):
        parse_scenario_text("name = ")


def test_gradient_schedules():
    from erodem.config.scenario import StepGradient, TableGradient
    steps = GradientSchedule.from_config(StepGradient(kind="steps", start=1, step=1, period=0.1))
    assert [steps(t) for t in (0.0, 0.05, 0.1, 0.35, 0.79)] == [1, 1, 2, 4, 8]
    assert steps(3 * 0.1) == 4  # exactly on a step boundary (0.30000000000000004)
    table = GradientSchedule.from_config(TableGradient(kind="table", time=[0, 1], value=[0, 2]))
    assert table(0.25) == 0.5 and table(5.0) == 2.0


# ------------------------------------------------------------------ every table, one schema
@pytest.mark.parametrize("old,new,expect", [
    ("porosity = 0.35", "porosity = 0.35\n[sample.packing]\nmax_overlap = 0.02",
     "sample.packing.max_overlap = 0.02: unknown key; did you mean 'max_overlap_ratio'?"),
    ("porosity = 0.35", "porosity = 0.35\n[sample.packing]\nmax_overlap_ratio = 2.0",
     "sample.packing.max_overlap_ratio = 2.0: Input should be less than 1; allowed range is (0, 1)"),
    ("container = { diameter = 0.020, height = 0.040 }", "container = { diameter = 0.020, hieght = 0.040 }",
     "sample.container.hieght = 0.04: unknown key; did you mean 'height'?"),
    ("{ diameter = 7.5e-3, mass_fraction = 0.8 }", "{ diametre = 7.5e-3, mass_fraction = 0.8 }",
     "sample.grading[0].diametre = 0.0075: unknown key; did you mean 'diameter'?"),
    ('{ kind = "constant", value = 4.0 }', '{ kind = "constant", valeu = 4.0 }',
     "loading.gradient.valeu = 4.0: unknown key; did you mean 'value'?"),
    ("interval = 100", "intervall = 100", "coupling.intervall = 100: unknown key; did you mean 'interval'?"),
    ("checkpoint_interval = 1e-2", "checkpoint_intervals = 1e-2",
     "output.checkpoint_intervals = 0.01: unknown key; did you mean 'checkpoint_interval'?"),
    ("porosity = 0.35", 'porosity = 0.35\ngrains = "g.csv"', "sample.grains = 'g.csv': unknown key; renamed: use 'file'"),
    ("interval = 100", 'interval = 100\ndrag = "ergun"', "coupling.drag = 'ergun': Input should be 'di_felice' or 'none'"),
    ("interval = 100", 'interval = 100\ndrag_update = "sometimes"',
     "coupling.drag_update = 'sometimes': Input should be 'exchange' or 'step'"),
    ("name = ", "nmae = ", "nmae = 'test model, i = 4': unknown key; did you mean 'name'?"),
])
def test_every_table_refuses_with_the_rule_or_the_nearest_key(old, new, expect):
    assert old in GOOD
    with pytest.raises(ScenarioError) as err:
        parse_scenario_text(GOOD.replace(old, new, 1))
    assert expect in str(err.value)


def test_what_a_command_needs_beyond_the_schema():
    no_loading = GOOD[:GOOD.index("[loading]")] + GOOD[GOOD.index("[output]"):]
    for purpose in ("pack", "assess"):
        assert parse_scenario_text(no_loading, purpose).loading is None
    with pytest.raises(ScenarioError, match="loading: required by `erodem run`"):
        parse_scenario_text(no_loading)  # purpose "run" is the default
    # a 5 cm grain in a 16 mm container: check, pack and run refuse it alike
    big = GOOD.replace("diameter = 0.020, height = 0.040", "diameter = 0.016, height = 0.016").replace(
        "diameter = 7.5e-3", "diameter = 0.05")
    for purpose in ("check", "pack", "run"):
        with pytest.raises(ScenarioError, match=r"sample.grading\[0\].diameter = 0.05: a grain must be "
                                                r"smaller than the container .* allowed: < 0.016 m"):
            parse_scenario_text(big, purpose)
    only_grading = "[sample]\ngrading = [ { diameter = 1e-3, mass_fraction = 1.0 } ]\n"
    assert parse_scenario_text(only_grading, "assess").sample.porosity is None
    with pytest.raises(ScenarioError, match="to generate a specimen give container, porosity"):
        parse_scenario_text(only_grading, "pack")
    assert set(PURPOSES) == {"run", "pack", "assess", "check"}


def test_sample_file_rules(tmp_path):
    with_file = GOOD.replace("container = { diameter = 0.020, height = 0.040 }\n", 'file = "grains.csv"\n')
    with pytest.raises(ScenarioError, match="sample.container: required with a grain CSV"):
        parse_scenario_text(with_file, "pack")
    with pytest.raises(ScenarioError, match="a grain CSV must be packed first"):
        parse_scenario_text(GOOD.replace("porosity = 0.35", 'porosity = 0.35\nfile = "g.csv"'), "run")
    path = tmp_path / "s.toml"
    path.write_text(GOOD.replace("porosity = 0.35", 'porosity = 0.35\nfile = "packed.h5"'))
    with pytest.raises(ScenarioError, match="sample.file = .*packed.h5': no such file"):
        load_scenario(path)
    (tmp_path / "packed.h5").write_bytes(b"")
    assert load_scenario(path).sample.is_specimen_file
    with pytest.raises(ScenarioError, match="a packed specimen: there is nothing to pack"):
        load_scenario(path, purpose="pack")


def test_resolved_scenario_round_trips_with_every_default():
    sc = parse_scenario_text(GOOD)
    text = sc.to_toml()
    doc = tomllib.loads(text)
    assert doc == sc.to_toml_dict()
    assert parse_scenario_text(text) == sc
    # defaults filled in: keys the file did not give
    assert doc["sample"]["packing"]["max_steps"] == 2_000_000
    assert doc["coupling"]["drag"] == "di_felice" and doc["dem"]["contact_model"] == "linear"
    assert doc["sample"]["grading"][0]["distribution"] == "log-uniform"


def test_closed_sets_are_the_registries_and_the_code():
    """The scenario's choices are the registered models and the code's own closed sets."""
    import typing

    from erodem.config.scenario import Coupling, Dem, Fluid
    from erodem.contact.linear import CONTACT_MODELS
    from erodem.coupling.cfddem import POROSITY_RATES
    from erodem.coupling.drag import DRAG_LAWS
    from erodem.coupling.mapping import METHODS
    from erodem.fluid.solver import MODES

    def choices(model, key):
        ann = model.model_fields[key].annotation
        while typing.get_origin(ann) is typing.Annotated:
            ann = typing.get_args(ann)[0]
        return set(typing.get_args(ann))

    assert choices(Coupling, "drag") == set(DRAG_LAWS)
    assert choices(Dem, "contact_model") == set(CONTACT_MODELS)
    assert choices(Coupling, "porosity_rate") == set(POROSITY_RATES)
    assert choices(Fluid, "porosity_method") == set(METHODS)
    assert choices(Fluid, "mode") == set(MODES)


def _literal_strings(annotation) -> set[str]:
    """The strings of the Literal inside a field annotation (through Annotated)."""
    import typing

    if typing.get_origin(annotation) is typing.Literal:
        return set(typing.get_args(annotation))
    return set().union(*(_literal_strings(a) for a in typing.get_args(annotation))) if typing.get_args(annotation) else set()


def test_closed_sets_of_the_schema_are_the_models_own():
    """config may not import the coupling models (docs/architecture.md), so the schema spells
    their closed sets again: they must stay the models' own."""
    from erodem.config.scenario import Coupling, Fluid
    from erodem.coupling.cfddem import POROSITY_RATES
    from erodem.coupling.mapping import METHODS
    from erodem.fluid.solver import MODES

    assert _literal_strings(Fluid.model_fields["porosity_method"].annotation) == set(METHODS)
    assert _literal_strings(Fluid.model_fields["mode"].annotation) == set(MODES)
    assert _literal_strings(Coupling.model_fields["porosity_rate"].annotation) == set(POROSITY_RATES)
