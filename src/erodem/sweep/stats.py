"""Aggregation of replicate runs: mean, standard deviation, bootstrap 95 % interval.

The interval is the percentile bootstrap of the mean (Efron & Tibshirani 1993, *An
Introduction to the Bootstrap*, ch. 13, doi:10.1007/978-1-4899-4541-9): resample the n
replicate values with replacement B times, take the mean of each resample, and report
the (1 - c)/2 and (1 + c)/2 quantiles of those B means. With few replicates it is
narrower than a Student-t interval: the bootstrap standard error is sqrt((n - 1)/n) s/sqrt(n)
and its quantiles are normal, not t (docs/sweeps.md gives the coverage at n = 5).

A run in which a gradient was not reached (the summary says ``null``) contributes no
value to that gradient; ``<metric>_n`` counts the runs that gave one.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from erodem.sweep.results import STATUS_FAILED, STATUS_OK, cell, number

#: the quantities aggregated per point (results-table columns)
METRICS = ("initiation_gradient", "skeleton_deformation_gradient", "final_mass_loss_percent")
#: confidence level of the interval
CONFIDENCE_LEVEL = 0.95
#: bootstrap resamples (the Monte Carlo error of a 95 % limit is ~0.5 % of the standard
#: error at 10,000; Efron & Tibshirani recommend >= 1000 for percentile intervals)
BOOTSTRAP_RESAMPLES = 10_000
#: fixed generator seed: the same results give the same interval every time
BOOTSTRAP_SEED = 15
#: resample-matrix entries drawn at once (bounds the memory to ~8 MB of indices)
BOOTSTRAP_CHUNK_ENTRIES = 1_000_000
#: statistics per metric in summary.csv, in column order
STAT_FIELDS = ("n", "mean", "std", "ci95_low", "ci95_high")


def bootstrap_ci(values, *, confidence: float = CONFIDENCE_LEVEL, resamples: int = BOOTSTRAP_RESAMPLES,
                 seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """Percentile-bootstrap interval of the mean of ``values``.

    Parameters
    ----------
    values : array_like of float
        The replicate values (NaN entries are ignored).
    confidence : float
        Coverage in (0, 1), 0.95 for a 95 % interval.
    resamples : int
        Bootstrap resamples B.
    seed : int
        Seed of the resampling generator (``numpy.random.default_rng``).

    Returns
    -------
    (low, high) : tuple of float
        The (1 - c)/2 and (1 + c)/2 quantiles of the B resample means; (nan, nan) for
        fewer than 2 values (one value says nothing about the spread).
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence!r}: allowed range is (0, 1)")
    if resamples < 1:
        raise ValueError(f"resamples = {resamples!r}: must be >= 1")
    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    n = x.size
    if n < 2:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    means = np.empty(resamples)
    per = max(1, BOOTSTRAP_CHUNK_ENTRIES // n)
    for lo in range(0, resamples, per):
        hi = min(resamples, lo + per)
        idx = rng.integers(0, n, size=(hi - lo, n))
        means[lo:hi] = x[idx].mean(axis=1)
    alpha = 1.0 - confidence
    low, high = np.quantile(means, [0.5 * alpha, 1.0 - 0.5 * alpha])
    return (float(low), float(high))


def describe(values, **bootstrap) -> dict:
    """n, mean, sample standard deviation (ddof = 1) and bootstrap interval of ``values``.

    Empty: n = 0 and NaN elsewhere; one value: its mean, NaN spread and interval.
    """
    x = np.asarray([v for v in values if v is not None], float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    mean = float(x.mean()) if n else math.nan
    std = float(x.std(ddof=1)) if n >= 2 else math.nan
    low, high = bootstrap_ci(x, **bootstrap)
    return {"n": n, "mean": mean, "std": std, "ci95_low": low, "ci95_high": high}


def summary_columns(keys) -> list[str]:
    """summary.csv columns: point, swept keys, run counts, then n/mean/std/interval per metric."""
    cols = ["point", *keys, "runs", "runs_ok", "runs_failed"]
    for m in METRICS:
        cols += [f"{m}_{s}" for s in STAT_FIELDS]
    return cols


def summarise(rows: list[dict], point_values: dict[str, dict], keys) -> list[dict]:
    """One summary row per point (in ``point_values`` order) from results-table rows.

    Parameters
    ----------
    rows : list of dict
        Results-table rows (strings, as read from the CSV).
    point_values : dict
        Point id -> {swept key -> value}.
    keys : sequence of str
        The swept keys.
    """
    out = []
    for pid, values in point_values.items():
        mine = [r for r in rows if r["point"] == pid]
        ok = [r for r in mine if r["status"] == STATUS_OK]
        row = {"point": pid, **{k: values.get(k) for k in keys}, "runs": len(mine), "runs_ok": len(ok),
               "runs_failed": sum(r["status"] == STATUS_FAILED for r in mine)}
        for m in METRICS:
            d = describe([number(r[m]) for r in ok])
            row.update({f"{m}_{s}": d[s] for s in STAT_FIELDS})
        out.append(row)
    return out


def write_summary(path: Path, summary: list[dict], keys) -> Path:
    """Write summary.csv (to a temporary name, then moved into place)."""
    import os

    path = Path(path)
    cols = summary_columns(keys)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(cols)
        for r in summary:
            w.writerow([cell(r.get(c)) for c in cols])
    os.replace(tmp, path)
    return path
