"""A series resumed by a version with other columns (a run resumed across an upgrade) keeps
its rows under their columns' names: a new column is empty up to the resume, a dropped one
goes, and the rows after the resume time go as for any resume."""

import numpy as np

from erodem.io.outputs import TimeSeriesWriter, read_series


def test_a_series_with_other_columns_keeps_its_rows_by_name(tmp_path):
    path = tmp_path / "timeseries.csv"
    old = TimeSeriesWriter(path, ["time", "gradient", "retired"])
    for t in (0.0, 1.0, 2.0, 3.0):
        old.write({"time": t, "gradient": 10.0 * t, "retired": -t})
    old.close()
    new = TimeSeriesWriter(path, ["time", "added", "gradient"], resume_time=2.0)
    new.write({"time": 3.0, "added": 7.0, "gradient": 31.0})
    new.close()
    s = read_series(path)
    assert list(s) == ["time", "added", "gradient"]
    np.testing.assert_array_equal(s["time"], [0.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(s["gradient"], [0.0, 10.0, 20.0, 31.0])
    np.testing.assert_array_equal(np.isnan(s["added"]), [True, True, True, False])
    assert s["added"][-1] == 7.0


def test_a_series_with_the_same_columns_is_kept_line_for_line(tmp_path):
    path = tmp_path / "timeseries.csv"
    w = TimeSeriesWriter(path, ["time", "gradient"])
    for t in (0.0, 0.1, 0.2):
        w.write({"time": t, "gradient": 1.0 / 3.0 + t})
    w.close()
    before = path.read_text().splitlines(keepends=True)
    TimeSeriesWriter(path, ["time", "gradient"], resume_time=0.1).close()
    assert path.read_text().splitlines(keepends=True) == before[:3]
