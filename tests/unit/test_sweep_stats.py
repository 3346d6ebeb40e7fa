"""Aggregation maths on synthetic results with known answers, the results table's
crash safety, and the report written from a synthetic table."""

import itertools
import math

import numpy as np
import pytest

from erodem.sweep import bootstrap_ci, describe, load_sweep
from erodem.sweep.report import write_report
from erodem.sweep.results import ResultsTable, read_rows
from erodem.sweep.stats import BOOTSTRAP_RESAMPLES, summarise, summary_columns, write_summary
from tests.unit.test_sweep_spec import write_sweep

#: two-sided 95 % normal quantile
Z95 = 1.959963984540054


def _exact_bootstrap_quantiles(x, q):
    """The q-quantile atoms of the exact bootstrap distribution of the mean (all n^n resamples)."""
    n = len(x)
    means = np.array([np.mean([x[i] for i in idx]) for idx in itertools.product(range(n), repeat=n)])
    vals, counts = np.unique(means, return_counts=True)
    cdf = np.cumsum(counts) / counts.sum()
    return [float(vals[np.searchsorted(cdf, qq)]) for qq in q], vals, cdf


def test_two_values_give_exactly_their_range():
    # resample means of {a, b}: a (1/4), (a+b)/2 (1/2), b (1/4): the 2.5 % and 97.5 % points are a, b
    assert bootstrap_ci([2.0, 5.0]) == (2.0, 5.0)


def test_constant_values_give_a_zero_width_interval():
    assert bootstrap_ci([0.7] * 6) == pytest.approx((0.7, 0.7), abs=1e-15)


def test_small_sample_equals_the_exact_bootstrap_distribution():
    x = [0.0, 1.0, 2.0, 10.0]
    (lo, hi), vals, cdf = _exact_bootstrap_quantiles(x, [0.025, 0.975])
    assert (lo, hi) == (0.5, 7.75)
    # both limits sit on an atom whose CDF step brackets 2.5 % / 97.5 % by several Monte Carlo
    # standard errors (sqrt(0.025 0.975 / B) = 0.0016), so the resampled limits are those atoms
    i, j = np.searchsorted(cdf, 0.025), np.searchsorted(cdf, 0.975)
    assert cdf[i - 1] < 0.025 - 3 * 0.0016 and cdf[j - 1] < 0.975 - 3 * 0.0016 < 0.975 + 3 * 0.0016 < cdf[j]
    assert bootstrap_ci(x) == (lo, hi)


def test_large_sample_matches_the_normal_theory_interval():
    rng = np.random.default_rng(3)
    x = rng.normal(10.0, 2.0, 400)
    n = x.size
    se_boot = x.std(ddof=1) * math.sqrt((n - 1) / n) / math.sqrt(n)  # the bootstrap's own SE
    lo, hi = bootstrap_ci(x)
    half = Z95 * se_boot
    assert 0.5 * (lo + hi) == pytest.approx(x.mean(), abs=0.05 * half)
    assert 0.5 * (hi - lo) == pytest.approx(half, rel=0.05)


def test_small_sample_coverage_is_below_nominal_as_documented():
    # docs/sweeps.md: the percentile interval of n = 5 normal replicates covers the true mean
    # ~85 % of the time, not 95 % (normal quantiles and a sqrt((n-1)/n) standard error)
    rng = np.random.default_rng(1)
    trials, n = 1000, 5
    hits = 0
    for k in range(trials):
        lo, hi = bootstrap_ci(rng.normal(0.0, 1.0, n), resamples=2000, seed=k)
        hits += lo <= 0.0 <= hi
    assert 0.81 <= hits / trials <= 0.89  # +-3 binomial standard errors (0.011) around 0.85


def test_bootstrap_is_reproducible_and_ignores_nan_and_needs_two_values():
    x = [1.0, 2.0, 4.0, 8.0, 16.0]
    assert bootstrap_ci(x) == bootstrap_ci(x + [float("nan")])
    assert all(math.isnan(v) for v in bootstrap_ci([3.0]))
    assert all(math.isnan(v) for v in bootstrap_ci([]))
    with pytest.raises(ValueError, match="confidence = 1.5"):
        bootstrap_ci(x, confidence=1.5)


def test_describe_mean_and_sample_std():
    d = describe([1.0, 2.0, 3.0, None])
    assert (d["n"], d["mean"], d["std"]) == (3, 2.0, 1.0)  # None: the gradient was not reached
    assert d["ci95_low"] >= 1.0 and d["ci95_high"] <= 3.0
    one = describe([4.0])
    assert one["n"] == 1 and one["mean"] == 4.0 and math.isnan(one["std"])


def _rows():
    """Synthetic results: p000 three ok runs, p001 one ok + one failed, p002 nothing yet."""
    def row(point, seed, status, ini, crit, loss):
        return {"point": point, "seed": str(seed), "status": status, "initiation_gradient": ini,
                "skeleton_deformation_gradient": crit, "final_mass_loss_percent": loss,
                "wall_time_s": "1.0", "worker": "w", "error": "" if status == "ok" else "blew up"}
    return [row("p000", 1, "ok", "1.0", "2.0", "0.5"), row("p000", 2, "ok", "2.0", "2.5", "1.5"),
            row("p000", 3, "ok", "", "3.0", "1.0"), row("p001", 1, "ok", "0.8", "", "4.0"),
            row("p001", 2, "failed", "", "", "")]


def test_summary_per_point():
    points = {"p000": {"dem.friction": 0.3}, "p001": {"dem.friction": 0.5}, "p002": {"dem.friction": 0.7}}
    s = {r["point"]: r for r in summarise(_rows(), points, ["dem.friction"])}
    a = s["p000"]
    assert (a["runs"], a["runs_ok"], a["runs_failed"]) == (3, 3, 0)
    assert (a["initiation_gradient_n"], a["initiation_gradient_mean"]) == (2, 1.5)
    assert a["initiation_gradient_std"] == pytest.approx(math.sqrt(0.5))
    assert (a["initiation_gradient_ci95_low"], a["initiation_gradient_ci95_high"]) == (1.0, 2.0)
    assert a["skeleton_deformation_gradient_mean"] == 2.5
    assert a["skeleton_deformation_gradient_std"] == pytest.approx(0.5)
    assert (a["final_mass_loss_percent_ci95_low"], a["final_mass_loss_percent_ci95_high"]) == bootstrap_ci(
        [0.5, 1.5, 1.0])
    b = s["p001"]
    assert (b["runs"], b["runs_ok"], b["runs_failed"]) == (2, 1, 1)
    assert b["skeleton_deformation_gradient_n"] == 0 and math.isnan(b["skeleton_deformation_gradient_mean"])
    assert b["final_mass_loss_percent_mean"] == 4.0 and math.isnan(b["final_mass_loss_percent_ci95_low"])
    assert s["p002"]["runs"] == 0 and s["p002"]["dem.friction"] == 0.7


def test_summary_csv_columns(tmp_path):
    points = {"p000": {"dem.friction": 0.3}, "p001": {"dem.friction": 0.5}}
    path = write_summary(tmp_path / "summary.csv", summarise(_rows(), points, ["dem.friction"]),
                         ["dem.friction"])
    rows = read_rows(path)
    assert list(rows[0]) == summary_columns(["dem.friction"])
    assert "initiation_gradient_ci95_low" in rows[0] and "final_mass_loss_percent_ci95_high" in rows[0]
    assert rows[0]["initiation_gradient_mean"] == "1.5" and rows[1]["skeleton_deformation_gradient_mean"] == ""


def test_results_table_appends_once_and_repairs_a_torn_last_line(tmp_path):
    path = tmp_path / "results.csv"
    keys = ["dem.friction"]
    with ResultsTable(path, keys) as t:
        assert t.append({"point": "p000", "seed": 1, "dem.friction": 0.3, "status": "ok",
                         "initiation_gradient": 1.25, "error": ""})
        assert not t.append({"point": "p000", "seed": 1, "status": "ok"})  # never twice
        t.append({"point": "p001", "seed": 1, "dem.friction": 0.5, "status": "failed",
                  "error": "line one\nline two, with a comma"})
    # a sweep killed in the middle of writing a row leaves a torn last line
    with open(path, "a") as fh:
        fh.write("p002,1,0.7,ok,1.")
    t = ResultsTable(path, keys).open()
    assert [(r["point"], r["seed"]) for r in t.rows] == [("p000", "1"), ("p001", "1")]
    assert t.rows[1]["error"] == "line one | line two, with a comma"
    assert not t.done("p002", 1) and t.done("p000", 1)
    assert t.drop("failed") == 1 and not t.done("p001", 1)
    t.close()
    text = path.read_text()
    assert text.count("\n") == 2 and text.endswith("\n")  # header + p000, torn line gone
    with pytest.raises(Exception, match="written by another sweep"):
        ResultsTable(path, ["sample.porosity"]).open()


def test_report_from_synthetic_results(tmp_path):
    spec = load_sweep(write_sweep(tmp_path, """
replicates = 3
[grid]
"dem.friction" = [0.3, 0.5]
"""))
    rows = [r for r in _rows() if r["point"] in ("p000", "p001")]
    summary = summarise(rows, {p.id: p.values for p in spec.points}, spec.keys)
    path = write_report(tmp_path / "out", spec, rows, summary)
    md = path.read_text()
    assert "| p000 | 0.3 | 3/3 | 1.5 ± 0.707 [1, 2] (2/3) | 2.5 ± 0.5" in md
    assert "| p001-2 | w | blew up |" in md  # the failed run and its error
    assert "1 not run yet" in md  # 6 runs in the sweep, 5 recorded
    ic = (2.65 - 1.0) * (1.0 - 0.45)
    assert f"| p000 | {ic:.3g} | stable |" in md  # Terzaghi i_c and the first verdict (Kezdi)
    figs = sorted(p.name for p in (tmp_path / "out" / "figures").glob("*.png"))
    assert figs == sorted(f"{m}_vs_dem.friction.png" for m in
                          ("initiation_gradient", "skeleton_deformation_gradient", "final_mass_loss_percent"))
    assert BOOTSTRAP_RESAMPLES == 10_000 and "10000 resamples" in md
