"""The soil-element study's committed scenarios (benchmarks/soil_element/*.toml) are what the
study writes and change only what their variant is about: a difference in a run is then the
variant's, and a resumed run goes on with the scenario it started with."""

import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import soil_element  # noqa: E402  (the study's module, benchmarks/soil_element.py)

from erodem.config.scenario import load_scenario  # noqa: E402


def _differing(a: dict, b: dict, prefix: str = "") -> set[str]:
    """Dotted keys whose values differ between two TOML documents."""
    keys = set(a) | set(b)
    out = set()
    for k in keys:
        va, vb = a.get(k), b.get(k)
        if isinstance(va, dict) and isinstance(vb, dict):
            out |= _differing(va, vb, f"{prefix}{k}.")
        elif va != vb:
            out.add(f"{prefix}{k}")
    return out


def _doc(path: Path) -> dict:
    return tomllib.loads(path.read_text())


@pytest.mark.parametrize("name", sorted(soil_element.PROTOTYPE))
def test_the_settled_prototype_is_the_tube_variant_in_the_prototypes_tube(name):
    path = soil_element.SCENARIOS / f"{name}.toml"
    load_scenario(path)  # valid
    written = soil_element.prototype_doc(*soil_element.PROTOTYPE[name], soil_element.DURATION_S)
    assert _doc(path) == written
    changed = _differing(_doc(soil_element.BASE), written)
    assert changed == {"name", "sample.container.diameter", "sample.container.height", "sample.porosity",
                       "fluid.cell_size", "fluid.headroom", "loading.duration"}
    assert written["sample"]["preparation"] == "settled"


#: what each scaled variant changes of the experiment's scenario, and how
SCALED_CHANGES = {
    "experiment-x10": {"name", "loading.gradient.start", "loading.gradient.step", "loading.duration"},
    "experiment-hold2": {"name", "loading.gradient.period", "loading.duration"},
}


def test_every_scaled_variant_is_checked():
    assert set(SCALED_CHANGES) == set(soil_element.EXPERIMENT_SCALED)


@pytest.mark.parametrize("name", sorted(soil_element.EXPERIMENT_SCALED))
def test_the_scaled_experiment_changes_only_its_ramp(name):
    path = soil_element.SCENARIOS / f"{name}.toml"
    load_scenario(path)  # valid
    base = _doc(soil_element.EXPERIMENT["experiment"])
    changed = _differing(base, _doc(path))
    # the same sample, packing and DEM: it runs on the experiment's specimen
    assert changed == SCALED_CHANGES[name]
    loading, physical = _doc(path)["loading"], base["loading"]
    assert loading["stop_after_failure"] == physical["stop_after_failure"] == 1
    # the same rest at i = 0 first: the same specimen, settled the same way, under each ramp
    rest = physical["gradient"]["rest"]
    assert loading["gradient"]["rest"] == rest == soil_element.EXPERIMENT_REST_S
    if name == "experiment-x10":  # every gradient x 10, the same hold
        assert loading["gradient"]["start"] == pytest.approx(soil_element.SEED_GRADIENT_FACTOR * physical["gradient"]["start"])
        assert loading["gradient"]["step"] == pytest.approx(soil_element.SEED_GRADIENT_FACTOR * physical["gradient"]["step"])
    else:  # the same gradients, each held twice as long, to the same last gradient
        assert loading["gradient"]["period"] == pytest.approx(2 * physical["gradient"]["period"])
        assert loading["duration"] - rest == pytest.approx(2 * (physical["duration"] - rest))
