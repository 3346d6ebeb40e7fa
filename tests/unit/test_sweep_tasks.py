"""The worker-side tasks called directly (no Dask): the specimen cache, a finished run
found again, and failures that would repeat anywhere returned as ``failed`` rows."""

import tomllib

import pytest

from erodem.sweep.tasks import pack_specimen, run_point
from erodem.sweep.tomlw import dumps
from tests.unit.test_sweep_spec import TINY_BASE

#: simulated time of the finished run [s]: 5 exchanges of 100 DEM steps
SHORT_S = 1e-4


def _doc(**edits):
    doc = tomllib.loads(TINY_BASE)
    doc["dem"]["threads"] = 1
    for section, table in edits.items():
        doc.setdefault(section, {}).update(table)
    return doc


def _task(tmp_path, doc, run_id="p000-1"):
    return {"point": run_id.split("-")[0], "seed": 1, "run_dir": str(tmp_path / "runs" / run_id),
            "scenario_text": dumps(doc), "doc": doc, "base_dir": str(tmp_path)}


@pytest.fixture(scope="module")
def specimen(tmp_path_factory):
    path = tmp_path_factory.mktemp("cache") / "abc.h5"
    first = pack_specimen({"doc": _doc(), "path": str(path), "hash": "abc"})
    again = pack_specimen({"doc": _doc(), "path": str(path), "hash": "abc"})
    return first, again, path


def test_a_specimen_is_packed_once_then_found_in_the_cache(specimen):
    first, again, path = specimen
    assert first["ok"] and first["packed"] and path.exists()
    assert again["ok"] and not again["packed"] and again["path"] == first["path"]
    assert again["converged"] == first["converged"]  # read back from the cache's record
    assert not list(path.parent.glob(".*tmp*"))  # no temporary file left behind


def test_an_impossible_packing_is_a_failed_result_not_an_exception(tmp_path):
    doc = _doc()
    doc["sample"]["packing"]["fines_placement"] = "bogus"
    r = pack_specimen({"doc": doc, "path": str(tmp_path / "x.h5"), "hash": "x"})
    assert not r["ok"] and "fines_placement = 'bogus'" in r["error"]
    row = run_point(_task(tmp_path, doc), r)
    assert row["status"] == "failed" and row["error"].startswith("packing the specimen failed")
    assert row["initiation_gradient"] is None


def test_a_finished_run_is_found_again_without_running(tmp_path, specimen):
    doc = _doc(loading={"duration": SHORT_S})
    task = _task(tmp_path, doc)
    row = run_point(task, specimen[0])
    assert row["status"] == "ok", row["error"]
    series = tmp_path / "runs" / "p000-1" / "timeseries.csv"
    stamp = series.stat().st_mtime_ns
    again = run_point(task, specimen[0])
    assert series.stat().st_mtime_ns == stamp  # not run again
    for k in ("initiation_gradient", "skeleton_deformation_gradient", "final_mass_loss_percent", "wall_time_s"):
        assert again[k] == row[k]
    assert len((tmp_path / "runs" / "p000-1" / "attempts.log").read_text().splitlines()) == 2


def test_a_run_that_blows_up_is_a_failed_row_with_the_diagnosis(tmp_path, specimen):
    # far above the critical time step, forced: the engine stops with a diagnosis
    doc = _doc(dem={"timestep": 2e-5, "force_timestep": True}, coupling={"interval": 1},
               loading={"duration": 2e-3})
    row = run_point(_task(tmp_path, doc, "p001-1"), specimen[0])
    assert row["status"] == "failed"
    # (measured: a grain is thrown below the grid and the porosity mapping stops the run)
    assert any(s in row["error"] for s in ("runaway overlap", "passed through wall", "non-finite",
                                           "grain mapping failed")), row["error"]
    assert row["skeleton_deformation_gradient"] is None and row["wall_time_s"] > 0
    assert "Traceback" in (tmp_path / "runs" / "p001-1" / "sweep-error.txt").read_text()


def test_errors_of_the_environment_are_raised_for_dask_to_retry(tmp_path, specimen):
    task = _task(tmp_path, _doc(loading={"duration": SHORT_S}))
    gone = dict(specimen[0], path=str(tmp_path / "no-such-specimen.h5"))
    with pytest.raises(OSError):
        run_point(task, gone)
