"""Compare the bulk series of two runs (e.g. two exchange intervals) against their own noise.

For each series, the difference between the runs at common times is set against the noise of
the series: the RMS of its sample-to-sample changes once its trend is taken out (a running
mean over ``--window`` samples), the larger of the two runs'. A ratio below ~2 means that the
runs differ by no more than their own fluctuation.

    python benchmarks/compare_series.py RUN_A RUN_B [--columns porosity_mean outlet_velocity ...]
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

DEFAULT_COLUMNS = ("porosity_mean", "porosity_middle_cells", "outlet_velocity", "mass_loss_percent",
                   "n_contacts", "coordination_number")


def _read(run: Path) -> dict[str, np.ndarray]:
    with open(run / "timeseries.csv") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in rows[0]}


def _noise(y: np.ndarray, window: int) -> float:
    if y.size < window + 2:
        return float(np.std(np.diff(y))) if y.size > 2 else 0.0
    trend = np.convolve(y, np.ones(window) / window, mode="same")
    core = slice(window, y.size - window) if y.size > 3 * window else slice(None)
    return float(np.sqrt(np.mean((y - trend)[core] ** 2)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_a", type=Path)
    ap.add_argument("run_b", type=Path)
    ap.add_argument("--columns", nargs="+", default=list(DEFAULT_COLUMNS))
    ap.add_argument("--window", type=int, default=5, help="samples in the running mean")
    args = ap.parse_args(argv)
    a, b = _read(args.run_a), _read(args.run_b)
    times = np.intersect1d(np.round(a["time"], 9), np.round(b["time"], 9))
    ia = np.searchsorted(np.round(a["time"], 9), times)
    ib = np.searchsorted(np.round(b["time"], 9), times)
    print(f"{args.run_a.name} vs {args.run_b.name}: {times.size} common times, {times[0]:.4g}-{times[-1]:.4g} s")
    print(f"{'series':>24} {'mean A':>11} {'mean B':>11} {'rms diff':>10} {'noise':>10} {'ratio':>6}")
    for c in args.columns:
        ya, yb = a[c][ia], b[c][ib]
        diff = float(np.sqrt(np.mean((ya - yb) ** 2)))
        noise = max(_noise(ya, args.window), _noise(yb, args.window))
        ratio = diff / noise if noise > 0 else (0.0 if diff == 0 else np.inf)
        print(f"{c:>24} {ya.mean():11.4g} {yb.mean():11.4g} {diff:10.3g} {noise:10.3g} {ratio:6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
