"""``erodem check`` refuses what ``erodem pack`` or ``erodem run`` would refuse, before
anything is allocated (issue 16), and says what a valid scenario is valid for."""

import pytest

from erodem.cli import main

SCENARIO = """
name = "small"
[sample]
container = { diameter = 0.016, height = 0.016 }
grading = [ { diameter = 4e-3, mass_fraction = 0.8 }, { diameter = 0.8e-3, mass_fraction = 0.2 } ]
porosity = 0.40
[loading]
gradient = { kind = "constant", value = 1.0 }
duration = 0.01
"""


def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_valid_scenario_says_what_for(tmp_path, capsys):
    assert main(["check", _write(tmp_path, SCENARIO)]) == 0
    out = capsys.readouterr().out
    assert "valid for erodem run ('small'; duration 0.01 s" in out
    assert "specimen: about" in out and "grains" in out and "GiB of memory" in out


@pytest.mark.parametrize("old,new,fragment", [
    # a 5 cm grain in a 16 mm container
    ("diameter = 4e-3", "diameter = 0.05",
     "sample.grading[0].diameter = 0.05: a grain must be smaller than the container"),
    # a 1 m container of 1 mm grains: the estimate refuses it, as pack and run do
    ("diameter = 0.016, height = 0.016", "diameter = 1.0, height = 1.0",
     "specimen too large for this machine: about"),
    # a typo in [sample.packing], which `erodem check` used to pass
    ("porosity = 0.40", "porosity = 0.40\npacking = { max_step = 10 }",
     "sample.packing.max_step = 10: unknown key; did you mean 'max_steps'?"),
    ("duration = 0.01", "", "loading.duration: required key is missing"),
])
def test_check_refuses_what_run_refuses(tmp_path, capsys, old, new, fragment):
    path = _write(tmp_path, SCENARIO.replace(old, new))
    assert main(["check", path]) == 2
    err = capsys.readouterr().err
    assert fragment in err and path in err and "Traceback" not in err
    assert main(["run", path, "-o", str(tmp_path / "run"), "--no-progress", "--no-report"]) == 2
    assert fragment in capsys.readouterr().err


def test_check_for_pack_and_assess(tmp_path, capsys):
    pack_only = SCENARIO[:SCENARIO.index("[loading]")]
    path = _write(tmp_path, pack_only)
    assert main(["check", path]) == 0
    assert "valid for erodem pack" in capsys.readouterr().out
    assert main(["check", "--for", "run", path]) == 2
    assert "loading: required by `erodem run`" in capsys.readouterr().err
    grading_only = "[sample]\ngrading = [ { diameter = 1e-3, mass_fraction = 1.0 } ]\n"
    path = _write(tmp_path, grading_only, "g.toml")
    assert main(["check", "--for", "assess", path]) == 0
    assert main(["check", "--for", "pack", path]) == 2
    assert "to generate a specimen give container, porosity" in capsys.readouterr().err
