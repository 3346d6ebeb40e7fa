"""The grains' order in memory (erodem.specimen.order, dem.grain_order): a permutation that
keeps every grain, its contact histories and its forces, and puts neighbours near.

On the seed-like bed (1,303 grains, 0.5 and 5 mm: the seed's size ratio 10, packed, with
its contact histories), an engine on the specimen in spatial order gives each grain (found
by id) the force of the packed order's engine to round-off: the same pair terms, summed in
another order. Round-off of a sum of a few terms is a few ulps of the largest term, so
the tolerance is 1e-12 of the largest contact force, not 0: a bitwise check would fail
on any machine.
"""

from pathlib import Path

import numpy as np
import pytest

from erodem.specimen import make_engine
from erodem.specimen.io import load_specimen, save_specimen
from erodem.specimen.order import in_spatial_order, index_spread, spatial_order

BED = Path(__file__).resolve().parents[1] / "data" / "seed-like-bed.h5"
#: a few ulps of the largest term of a force sum [relative]
ROUND_OFF = 1e-12


@pytest.fixture(scope="module")
def bed():
    return load_specimen(BED)


def test_the_order_sorts_by_height_layers_then_rows():
    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 1.0, (500, 3))
    order = spatial_order(x, 0.25)
    cells = np.floor((x[order] - x.min(axis=0)) / 0.25).astype(int)  # cells from the lowest corner
    key = cells[:, 2] * 16 + cells[:, 1] * 4 + cells[:, 0]
    assert sorted(order) == list(range(500))
    assert np.all(np.diff(key) >= 0)
    # stable: sorting sorted centres changes nothing
    assert np.array_equal(spatial_order(x[order], 0.25), np.arange(500))
    with pytest.raises(ValueError, match="must be > 0"):
        spatial_order(x, 0.0)


def test_every_grain_keeps_its_fields_and_its_contact_histories(bed):
    ordered = in_spatial_order(bed)
    a, b = bed.state, ordered.state
    assert b.n == a.n and not np.array_equal(b.ids, a.ids)
    # the same grains, each with its id: match them by id, compare every field
    ia, ib = np.argsort(a.ids), np.argsort(b.ids)
    for name, _ in a.grain_fields():
        assert np.array_equal(getattr(a, name)[ia], getattr(b, name)[ib]), name
    # each history follows its two grains: the pair's centres and shear force are unchanged
    def pairs(s, h):
        return {tuple(np.round(np.concatenate([s.x[i], s.x[j]]), 12)): tuple(f)
                for i, j, f in zip(h.pair_first, h.pair_second, h.pair_shear)}
    assert pairs(a, bed.contacts) == pairs(b, ordered.contacts)
    for name, shear in bed.contacts.wall_shear.items():
        assert np.array_equal(shear[ia], ordered.contacts.wall_shear[name][ib]), name
    # and the neighbours are near in memory: the pairs' median distance in slots falls
    assert index_spread(ordered.contacts.pair_first, ordered.contacts.pair_second) < 0.5 * index_spread(
        bed.contacts.pair_first, bed.contacts.pair_second)
    # sorting sorted grains is the identity
    assert in_spatial_order(ordered) is ordered


def test_the_forces_are_the_packed_orders_to_round_off(bed):
    ordered = in_spatial_order(bed)
    engines = [make_engine(s) for s in (bed, ordered)]
    for eng in engines:
        eng.run(1)
    (ea, eb) = engines
    ka, kb = np.argsort(ea.state.ids), np.argsort(eb.state.ids)
    scale = float(np.abs(ea.state.force).max())
    assert scale > 0.0
    np.testing.assert_allclose(eb.state.force[kb], ea.state.force[ka], rtol=0, atol=ROUND_OFF * scale)
    np.testing.assert_allclose(eb.state.x[kb], ea.state.x[ka], rtol=0, atol=ROUND_OFF * 5e-3)


def test_a_resumed_run_loads_the_ordered_specimen_its_start_kept(bed, tmp_path):
    """The run folder's specimen.h5 holds the order the run started in, so a resume builds
    on the same slots; a fresh build of that file changes nothing more."""
    from erodem.config.scenario import load_scenario
    from erodem.simulation import Simulation

    src = save_specimen(bed, tmp_path / "bed.h5")
    doc = {"name": "order", "sample": {"file": str(src)}, "dem": {"grain_order": "spatial"},
           "loading": {"gradient": {"kind": "constant", "value": 0.0}, "duration": 1e-4}}
    sim = Simulation(load_scenario(doc), tmp_path / "run")
    model = sim.build()
    kept = load_specimen(tmp_path / "run" / "specimen.h5")
    assert np.array_equal(kept.state.x, model.engine.state.x)
    assert np.array_equal(kept.state.x, in_spatial_order(bed).state.x)
    again = Simulation(load_scenario(doc), tmp_path / "run").build(fresh=False)
    assert np.array_equal(again.engine.state.x, kept.state.x)


def _built_in_each_order(bed, tmp_path) -> dict:
    """order -> (simulation, built model) of a still run of ``bed`` in the packed and in the
    spatial grain order."""
    from erodem.config.scenario import load_scenario
    from erodem.simulation import Simulation

    src = save_specimen(bed, tmp_path / "bed.h5")
    built = {}
    for order in ("packed", "spatial"):
        doc = {"name": "order", "sample": {"file": str(src)}, "dem": {"grain_order": order},
               "loading": {"gradient": {"kind": "constant", "value": 0.0}, "duration": 1e-4}}
        sim = Simulation(load_scenario(doc), tmp_path / order)
        built[order] = (sim, sim.build())
    return built


def test_the_series_track_the_same_grains_in_either_order(bed, tmp_path):
    """The tracked grains are picked by id and found by id in every row: the same grains,
    with the same speeds, in the packed and in the spatial order."""
    from erodem.simulation.rows import SeriesRows

    rows = {}
    for order, (sim, model) in _built_in_each_order(bed, tmp_path).items():
        books = SeriesRows(model, sim.geometry, 1, 0.25 * sim.geometry.sample_height)
        rows[order] = (books.tracked, books.row(model))
    tracked = rows["packed"][0]
    assert rows["spatial"][0] == tracked and len(tracked) >= 6  # the bed has few coarse grains a third
    speeds = {o: [r[f"speed_{lab}"] for lab in sorted(tracked)] for o, (_, r) in rows.items()}
    assert all(v is not None and v > 0.0 for v in speeds["packed"])
    assert speeds["spatial"] == speeds["packed"]


def test_no_grain_lost_reads_a_loss_of_exactly_zero_in_either_order(bed, tmp_path):
    """The series' books opened on the packed order and read on the spatial one (a run
    resumed in another slot order does this): the same grains, so a loss of exactly 0, not
    the last bit of a sum taken in another order (it read 1.1e-14 % on the experiment)."""
    from erodem.simulation.rows import SeriesRows

    built = _built_in_each_order(bed, tmp_path)
    models = {order: model for order, (_, model) in built.items()}
    geometry = built["packed"][0].geometry
    books = SeriesRows(models["packed"], geometry, 1, 0.25 * geometry.sample_height)
    row = books.row(models["spatial"])
    assert not np.array_equal(models["spatial"].engine.state.mass, models["packed"].engine.state.mass)
    for column in ("mass_loss_percent", "mass_loss_coarse_percent", "mass_loss_fine_percent"):
        assert row[column] == 0.0, column
