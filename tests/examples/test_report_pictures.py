"""The seed's pictures in the report (issue 25 item 6): the section with regions, cell grid
and container, the displacement at the end of each step, the force network at each step
boundary; the geometry they need is recorded in summary.json; a periodic cell is drawn
without walls."""

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from erodem.config.scenario import parse_scenario_text  # noqa: E402
from erodem.io.outputs import read_series  # noqa: E402
from erodem.report.pictures import Section, Snapshot, _overlays, _segments, step_boundaries  # noqa: E402
from erodem.simulation import Simulation  # noqa: E402
from tests.examples.small_runs import lattice_specimen, quick_text  # noqa: E402

RAMP = '{ kind = "steps", start = 0.5, step = 0.5, period = 1e-3 }'


@pytest.fixture(scope="module")
def reported(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("pictures")
    text = quick_text(gradient=RAMP, duration=2e-3, interval=2e-4, snapshot=1e-3, checkpoint=2e-3)
    sim = Simulation(parse_scenario_text(text), run_dir, scenario_text=text, specimen=lattice_specimen())
    sim.run(progress=False)
    return run_dir, sim.report()


def test_the_report_shows_the_three_pictures(reported):
    run_dir, md = reported
    text = md.read_text()
    for name in ("section", "displacement_steps", "force_network"):
        assert f"![{name}](figures/{name}.png)" in text
        png = (run_dir / "figures" / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_the_run_records_the_geometry_the_pictures_draw(reported):
    run_dir, _ = reported
    geo = json.loads((run_dir / "summary.json").read_text())["geometry"]
    assert geo["container"] == {"kind": "cylinder", "center_m": [0.0, 0.0], "radius_m": 0.008,
                                "z_bottom_m": 0.0, "sample_height_m": 0.01}
    assert geo["regions"]["kind"] == "spheres" and len(geo["regions"]["centres_m"]) == 3
    assert geo["fluid_grid"]["cell_size_m"] == 4e-3 and geo["fluid_grid"]["shape"][0] == 4


def test_step_boundaries_are_the_start_and_each_steps_last_row(reported):
    run_dir, _ = reported
    gradients, bounds = step_boundaries(read_series(run_dir / "timeseries.csv"))
    assert gradients == [0.5, 1.0]
    assert bounds == pytest.approx([0.0, 1e-3, 2e-3], abs=1e-12)


def _snapshot(x, radius, pairs, fn):
    x = np.asarray(x, float)
    n = len(x)
    return Snapshot(0.0, np.arange(10, 10 + n), x, np.asarray(radius, float), np.zeros(n, np.int32),
                    np.zeros((n, 3)), np.asarray(pairs, np.int64).reshape(-1, 2), np.asarray(fn, float))


def test_force_segments_join_centres_in_the_slab_with_their_forces():
    r = 1e-3
    snap = _snapshot([[0, 0, 0], [2e-3, 0, 0], [0, 0, 2e-3], [0, 5e-3, 0], [9e-3, 0, 0]], [r] * 5,
                     # ids 10-11 and 10-12 in the slab; 10-13 leaves it (y = 5 mm); 10-14 is
                     # 9 mm long: an image across a period, not drawn
                     [[10, 11], [12, 10], [10, 13], [10, 14]], [1.0, 2.0, 3.0, 4.0])
    section = Section(0.0, r, (-5e-3, 5e-3), (0.0, 5e-3))
    seg, fn = _segments(snap, section.inside(snap))
    assert fn.tolist() == [1.0, 2.0]
    np.testing.assert_array_equal(seg[0], [[0, 0], [2e-3, 0]])
    np.testing.assert_array_equal(seg[1], [[0, 2e-3], [0, 0]])


@pytest.mark.parametrize("kind", ["cylinder", "periodic"])
def test_a_periodic_cell_has_no_wall_drawn(kind):
    cont = ({"kind": "cylinder", "center_m": [0.0, 0.0], "radius_m": 5e-3} if kind == "cylinder"
            else {"kind": "periodic", "x_m": [-5e-3, 5e-3], "y_m": [-2e-3, 2e-3]})
    cont.update(z_bottom_m=0.0, sample_height_m=8e-3)
    geometry = {"container": cont, "regions": {"kind": "slabs", "z_m": [[5e-3, 7e-3], [3e-3, 5e-3], [1e-3, 3e-3]]}}
    snap = _snapshot([[0, 0, 1e-3]], [1e-3], [], [])
    section = Section.of(snap, geometry)
    assert section.x_range == (-5e-3, 5e-3) and section.z_range == (0.0, 8e-3) and section.y0 == 0.0
    fig, ax = plt.subplots()
    _overlays(ax, geometry, section)
    sides = [ln for ln in ax.lines if np.ptp(ln.get_xdata()) == 0 and abs(ln.get_xdata()[0]) == 5e-3]
    assert len(sides) == 2
    assert {ln.get_linestyle() for ln in sides} == ({"-"} if kind == "cylinder" else {"--"})
    assert len(ax.patches) == 3  # the three slab regions
    plt.close(fig)
