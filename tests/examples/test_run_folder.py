"""A run folder is never silently replaced (issue 25 item 1): a folder that holds a run is
refused with its status and time named; ``--overwrite`` removes the old run's files first;
a cached specimen of other packer inputs is refused with the difference named; a truncated
or foreign checkpoint given to ``--resume`` is refused by name, not with a traceback."""

import json
import shutil

import h5py
import pytest

from erodem.cli import main
from erodem.config.scenario import load_scenario, parse_scenario_text
from erodem.simulation import Simulation
from erodem.simulation.driver import cached_specimen_mismatch
from erodem.simulation.errors import CheckpointError, RunFolderError
from tests.examples.small_runs import file_scenario, lattice_specimen, quick_text, specimen_file


def _run(run_dir, text=None, **kw):
    text = text or quick_text(duration=1e-3, snapshot=2e-4)
    sim = Simulation(parse_scenario_text(text), run_dir, scenario_text=text, specimen=lattice_specimen())
    return sim.run(progress=False, **kw)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("finished") / "run"
    _run(run_dir)
    return run_dir


def test_a_folder_with_a_run_is_refused_and_the_run_named(finished, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(finished, run_dir)
    before = {p.name: p.stat().st_mtime_ns for p in run_dir.iterdir()}
    with pytest.raises(RunFolderError) as err:
        _run(run_dir)
    msg = str(err.value)
    assert "already holds a completed run" in msg and "t = 0.001 s" in msg and "summary written" in msg
    assert "--resume" in msg and "--overwrite" in msg and "-o" in msg
    assert {p.name: p.stat().st_mtime_ns for p in run_dir.iterdir()} == before  # nothing touched


def test_the_command_refuses_it_with_exit_code_2(finished, tmp_path, capsys):
    run_dir = tmp_path / "run"
    shutil.copytree(finished, run_dir)
    (run_dir / "summary.json").unlink()  # a run killed before its summary still counts
    assert main(["run", "-o", str(run_dir), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "a run without a summary" in err and "--overwrite" in err


def test_overwrite_removes_the_old_runs_files_first(finished, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(finished, run_dir)
    (run_dir / "report.md").write_text("the old run's report")
    (run_dir / "notes.txt").write_text("the user's own file")
    old_snapshots = sorted(p.name for p in (run_dir / "snapshots").iterdir())
    assert len(old_snapshots) == 6  # t = 0, 2e-4, ... 1e-3
    summary = _run(run_dir, quick_text(duration=4e-4, snapshot=2e-4), overwrite=True)
    assert summary["status"] == "completed" and summary["simulated_time_s"] == pytest.approx(4e-4)
    assert sorted(p.name for p in (run_dir / "snapshots").iterdir()) == old_snapshots[:3]  # the new run's only
    assert not (run_dir / "report.md").exists()
    assert (run_dir / "notes.txt").read_text() == "the user's own file"
    assert len((run_dir / "timeseries.csv").read_text().splitlines()) == 1 + 3


def test_a_folder_without_a_run_is_used(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "notes.txt").write_text("x")
    assert _run(tmp_path / "run")["status"] == "completed"


@pytest.fixture(scope="module")
def specimen_folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("specimen")
    specimen_file(d)
    return d


def test_a_cached_specimen_of_other_inputs_is_refused_with_the_difference(specimen_folder, tmp_path):
    scenario = file_scenario(specimen_folder, 2e-4)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    cached = run_dir / "specimen.h5"
    shutil.copyfile(specimen_folder / "tiny.h5", cached)
    with h5py.File(cached, "r+") as f:  # the same file packed at another porosity
        spec = json.loads(f.attrs["spec_json"])
        spec["porosity"] = 0.41
        f.attrs["spec_json"] = json.dumps(spec)
    with pytest.raises(RunFolderError) as err:
        Simulation.from_config(scenario, run_dir).run(progress=False)
    assert "packed from other inputs" in str(err.value) and "porosity: 0.41 in the cache, 0.5 in the scenario" in str(err.value)
    cached.unlink()
    shutil.copyfile(specimen_folder / "tiny.h5", cached)  # the same inputs: reused
    assert Simulation.from_config(scenario, run_dir).run(progress=False)["status"] == "completed"


def test_a_cached_specimen_packed_before_a_packing_key_existed_is_reused(specimen_folder, tmp_path):
    """A key added later with an unset default (raised_gravity_tol) is absent from an older
    specimen's inputs: the same packing, reused; a packing table's changed key is named."""
    scenario = file_scenario(specimen_folder, 2e-4)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    cached = run_dir / "specimen.h5"
    shutil.copyfile(specimen_folder / "tiny.h5", cached)
    with h5py.File(cached, "r+") as f:
        spec = json.loads(f.attrs["spec_json"])
        assert spec["packing"]["raised_gravity_tol"] is None
        del spec["packing"]["raised_gravity_tol"]
        f.attrs["spec_json"] = json.dumps(spec)
    parsed = load_scenario(scenario)
    assert cached_specimen_mismatch(parsed, cached, scenario.parent) is None
    with h5py.File(cached, "r+") as f:
        spec["packing"]["raised_gravity_tol"] = 1e-3
        f.attrs["spec_json"] = json.dumps(spec)
    assert cached_specimen_mismatch(parsed, cached, scenario.parent) == (
        "packing.raised_gravity_tol: 0.001 in the cache, null in the scenario")


@pytest.mark.parametrize("damage", ["truncated", "foreign", "not_hdf5"])
def test_a_damaged_checkpoint_is_refused_by_name(finished, tmp_path, capsys, damage):
    run_dir = tmp_path / "run"
    shutil.copytree(finished, run_dir)
    ckpt = run_dir / "checkpoint.h5"
    if damage == "truncated":
        data = ckpt.read_bytes()
        ckpt.write_bytes(data[: len(data) // 2])
        expected = "not a readable HDF5 file"
    elif damage == "foreign":
        ckpt.unlink()
        with h5py.File(ckpt, "w") as f:
            f["x"] = [1.0, 2.0]
        expected = "not an erodem checkpoint"
    else:
        ckpt.write_text("time,gradient\n0,1\n")
        expected = "not a readable HDF5 file"
    with pytest.raises(CheckpointError, match=expected):
        _run(run_dir, resume=True)
    assert main(["run", "-o", str(run_dir), "--resume", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("erodem run: checkpoint") and expected in err and "Traceback" not in err
