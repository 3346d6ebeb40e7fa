"""The seed-reproduction study (issue 14 item 3): the test model under the seed's ramp.

Every variant is a preparation (``sample.preparation``: "settled", "confined") x a force model
(``coupling.pressure_gradient_force``: true, the SPEC's; false, drag and buoyancy only). Each
runs the test model (examples/test-model-i4.toml's sample, DEM and fluid) under the seed's ramp,
i = 1, 2, ... 8 for 0.1 s each, with the automatic DEM step. The scenarios are written to
``benchmarks/seed_reproduction/`` (committed); the runs go to ``runs/seed-reproduction/``
(one folder each, checkpointed every 10 ms). A second call resumes what is unfinished and
skips what is done, so the study can span sessions; ``--only`` picks variants, ``--report``
only rewrites docs/seed-reproduction.md from the runs there are (with the reading written by
hand in ``benchmarks/seed_reproduction/READING.md``).

usage: python benchmarks/seed_reproduction.py [--only settled-pgf ...] [--threads 2] [--report]
                                              [--duration 0.8] [--extract] [--figures] [--table RUN_DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "examples" / "test-model-i4.toml"
SCENARIOS = ROOT / "benchmarks" / "seed_reproduction"
RUNS = ROOT / "runs" / "seed-reproduction"
SPECIMENS = RUNS / "specimens"
DOC = ROOT / "docs" / "seed-reproduction.md"

PREPARATIONS = ("settled", "confined")
#: preparation -> sample.lid_at_seepage (see scenario_doc)
LID_AT_SEEPAGE = {"settled": "removed", "confined": "screen"}
#: force model -> coupling.pressure_gradient_force
FORCE_MODELS = {"pgf": True, "drag-only": False}
#: the seed's ramp: i = 1, 2, ... 8, 0.1 s each (SPEC section 9)
RAMP = {"kind": "steps", "start": 1.0, "step": 1.0, "period": 0.1}
RAMP_DURATION_S = 0.8
#: what the seed reports (SPEC section 9 and issue 14)
SEED = {"initiation_gradient": 2.0, "skeleton_deformation_gradient": 4.0, "grains_test_model": 4609,
        "grains_prototype": 41031}


#: diagnostic variants, run only when named with --only: name -> (preparation, force model
#: pressure_gradient_force, scenario overrides by table, simulated seconds). Frictionless
#: walls test whether the narrow tube's wall friction (7.5 mm grains in Ø 20 mm) is what holds
#: the settled bed above Terzaghi's gradient.
DIAGNOSTICS = {
    "settled-pgf-frictionless-walls": ("settled", True, {"dem": {"wall_friction": 0.0}}, 0.4),
}


def variants(only=None) -> list[tuple[str, str, bool]]:
    out = [(f"{p}-{f}", p, pgf) for p in PREPARATIONS for f, pgf in FORCE_MODELS.items()]
    out += [(name, prep, pgf) for name, (prep, pgf, _, _) in DIAGNOSTICS.items() if only and name in only]
    return [v for v in out if not only or v[0] in only]


def scenario_doc(preparation: str, pgf: bool, duration: float) -> dict:
    """The study's scenario of one variant, from the test model's."""
    import tomllib

    doc = tomllib.loads(BASE.read_text())
    doc["name"] = f"test model, seed ramp i = 1..8, {preparation}, pressure_gradient_force = {str(pgf).lower()}"
    doc["sample"].pop("file", None)
    doc["sample"]["preparation"] = preparation
    # the confined specimen carries its locked-in stress (1.04 MPa in the test model, 255 N
    # on the bottom, 1,200 x its weight); with the lid taken off at the start of seepage it
    # bursts (runaway overlap at 0.19-0.30 ms, the same with a fixed 2e-7 s step), so the lid
    # stays, as a screen that passes the fines (docs/specimen.md, "The screen lid")
    doc["sample"]["lid_at_seepage"] = LID_AT_SEEPAGE[preparation]
    doc["dem"]["timestep"] = "auto"
    doc["dem"].pop("threads", None)
    doc["fluid"].pop("timestep", None)
    doc["fluid"]["timestep"] = 2e-5
    doc["coupling"] = {k: v for k, v in doc.get("coupling", {}).items() if k != "interval"}
    doc["coupling"]["pressure_gradient_force"] = pgf
    doc["loading"] = {"gradient": dict(RAMP), "duration": duration}
    doc["output"] = {"interval": 1e-3, "snapshot_interval": 0.05, "checkpoint_interval": 1e-2}
    return doc


def write_scenarios(duration: float) -> dict[str, Path]:
    from erodem.config.toml import dumps

    SCENARIOS.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, prep, pgf in variants(list(DIAGNOSTICS) + [v[0] for v in variants()]):
        path = SCENARIOS / f"{name}.toml"
        if not path.exists():  # written once: a resumed study keeps its scenarios
            doc = scenario_doc(prep, pgf, duration)
            if name in DIAGNOSTICS:
                _, _, overrides, seconds = DIAGNOSTICS[name]
                for table, values in overrides.items():
                    doc[table].update(values)
                doc["loading"]["duration"] = seconds
                doc["name"] += f", diagnostic: {overrides}"
            path.write_text("# issue 14 item 3: written by benchmarks/seed_reproduction.py; run it there.\n"
                            + dumps(doc))
        paths[name] = path
    return paths


def specimen_for(preparation: str, scenario_path: Path, threads: int) -> Path:
    """One packed specimen per preparation, shared by its two force models."""
    from erodem.config.scenario import load_scenario
    from erodem.simulation.build import obtain_specimen

    folder = SPECIMENS / preparation
    if not (folder / "specimen.h5").exists():
        folder.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        print(f"packing the {preparation} specimen ...", flush=True)
        obtain_specimen(load_scenario(scenario_path), folder, scenario_path.parent)
        print(f"packed the {preparation} specimen in {time.perf_counter() - t0:.0f} s", flush=True)
    return folder / "specimen.h5"


def run_variant(name: str, scenario_path: Path, specimen: Path) -> dict | None:
    """Run (or resume) one variant; its summary, or None if it stopped."""
    import shutil

    from erodem.config.scenario import load_scenario
    from erodem.simulation import Simulation
    from erodem.simulation.errors import RunError

    run_dir = RUNS / name
    summary = run_dir / "summary.json"
    if summary.exists() and json.loads(summary.read_text()).get("status") == "completed":
        print(f"{name}: done", flush=True)
        return json.loads(summary.read_text())
    run_dir.mkdir(parents=True, exist_ok=True)
    if not (run_dir / "specimen.h5").exists():
        shutil.copyfile(specimen, run_dir / "specimen.h5")
    resume = (run_dir / "checkpoint.h5").exists()
    print(f"{name}: {'resuming' if resume else 'starting'}", flush=True)
    sim = Simulation(load_scenario(scenario_path), run_dir, scenario_text=scenario_path.read_text())
    try:
        result = sim.run(resume=resume, progress=False)
        sim.report()
        return result
    except RunError as err:
        print(f"{name}: stopped: {err}", flush=True)
        return None


# ------------------------------------------------------------------ the report
def _at_step_ends(series: dict, period: float, n_steps: int) -> list[int]:
    """Row index of the last row of each gradient step."""
    t = series["time"]
    out = []
    for k in range(1, n_steps + 1):
        end = k * period
        idx = [i for i, ti in enumerate(t) if ti <= end + 1e-9]
        if not idx or t[idx[-1]] < (k - 1) * period + 1e-9:
            break
        out.append(idx[-1])
    return out


def skeleton_porosity_from_snapshots(run_dir: Path, times):
    """``skeleton_porosity_mean`` of a run written before that column existed: the coarse
    skeleton's porosity in the three measurement regions at each snapshot (every 0.05 s,
    so at every step end), given to each row from the snapshot nearest in time."""
    import h5py
    import numpy as np

    from erodem.monitors import MeasurementSpheres, fine_fraction_of
    from erodem.specimen.io import load_specimen

    spec = load_specimen(run_dir / "specimen.h5")
    cyl, bottom = spec.walls["cylinder"], spec.walls["bottom"]
    regions = MeasurementSpheres.for_container((float(cyl.center[0]), float(cyl.center[1])), float(cyl.radius),
                                               float(bottom.point[2]), float(spec.report.sample_height))
    fine_fraction = fine_fraction_of(spec.state.fraction, spec.state.radius)
    snap_t, snap_n = [], []
    for path in sorted((run_dir / "snapshots").glob("snapshot_*.h5")):
        with h5py.File(path, "r") as f:
            g = f["grains"]
            coarse = g["fraction"][()] != fine_fraction
            snap_t.append(float(f.attrs["time [s]"]))
            snap_n.append(float(np.mean(regions.porosity(g["position"][()][coarse], g["radius"][()][coarse]))))
    snap_t, snap_n = np.array(snap_t), np.array(snap_n)
    nearest = np.abs(np.asarray(times)[:, None] - snap_t[None, :]).argmin(axis=1)
    return snap_n[nearest]


def computing_time(run_dir: Path) -> tuple[float, int]:
    """Seconds a run has computed, from its run.log (the time between sessions left out: the
    gap between a start and the last line before it), and how many starts it had."""
    import re
    from datetime import datetime

    total, starts, last = 0.0, 0, None
    log = run_dir / "run.log"
    for line in (log.read_text().splitlines() if log.exists() else []):
        m = re.match(r"(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d+) INFO (run ['\"]|resumed|checkpoint|finished)", line)
        if not m:
            continue
        t = datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()
        if m.group(2).startswith(("run", "resumed")):
            starts += 1
        elif last is not None:
            total += t - last
        last = t
    return total, starts


def run_duration(run_dir: Path) -> float | None:
    """``loading.duration`` [s] of the scenario a run folder keeps (scenario.toml), or None."""
    import tomllib

    path = run_dir / "scenario.toml"
    if not path.exists():
        return None
    return tomllib.loads(path.read_text()).get("loading", {}).get("duration")


def variant_section(name: str, run_dir: Path | None = None) -> str:
    """The report's section of one run (``RUNS / name`` unless ``run_dir`` is given): status,
    critical gradients, DEM step, and a row per ramp step."""
    run_dir = RUNS / name if run_dir is None else Path(run_dir)
    if not (run_dir / "timeseries.csv").exists():
        return f"### {name}\n\nNot run yet.\n"
    from erodem.io.outputs import read_series

    s = read_series(run_dir / "timeseries.csv")
    summary = json.loads((run_dir / "summary.json").read_text()) if (run_dir / "summary.json").exists() else {}
    ends = _at_step_ends(s, RAMP["period"], 8)
    # the conclusion with today's classifier, from the series (a run's summary.json holds the
    # one of the erodem that ran it)
    import numpy as np

    from erodem.report.critical import conclude

    series = {k: np.asarray(v, float) for k, v in s.items()}
    if "skeleton_porosity_mean" not in series:
        series["skeleton_porosity_mean"] = skeleton_porosity_from_snapshots(run_dir, series["time"])
    conclusion = conclude(series)
    stages = {round(st.gradient, 9): st.stage for st in conclusion.steps}
    stages.pop(round(RAMP["start"] + 8 * RAMP["step"], 9), None)  # a step never applied (before b60aa1f)
    lines = [f"### {name}", ""]
    status = summary.get("status", "running or interrupted (resume with the script)")
    duration = run_duration(run_dir) or RAMP_DURATION_S  # the seed's ramp, unless the run says otherwise
    lines.append(f"Status: {status}; simulated {s['time'][-1]:.3g} s of {duration:g} s; "
                 f"grains {int(s['n_grains'][0])} at the start.")
    lines.append(f"Initiation gradient: **{conclusion.initiation.describe()}**; skeleton-deformation "
                 f"gradient: **{conclusion.skeleton_deformation.describe()}** (seed: "
                 f"{SEED['initiation_gradient']:g} / {SEED['skeleton_deformation_gradient']:g}).")
    if summary:
        step = summary.get("dem_timestep", {})
        if step:
            computed, starts = computing_time(run_dir)
            lines.append(f"DEM step: {json.dumps(step)}; DEM steps {summary.get('dem_steps')}; computing time "
                         f"{computed / 60:.1f} min over {starts} start(s) (run.log; the last start "
                         f"{summary.get('wall_time_s', 0) / 60:.1f} min).")
    lines += ["", "| i | stage | mass loss % (total / fines / coarse) | porosity regions 1 / 2 / 3 | mean porosity |"
              " skeleton porosity | outlet velocity [m/s] | fastest tracked coarse / fine [m/s] |",
              "|---|---|---|---|---|---|---|---|"]
    coarse = [k for k in s if k.startswith("speed_C")]
    fine = [k for k in s if k.startswith("speed_F")]
    def fastest(columns, lo, hi):
        values = [v for c in columns for v in s[c][lo:hi] if v == v]  # NaN: not tracked, or gone
        return max(values, default=float("nan"))

    for k, i in enumerate(ends):
        # the step's own gradient (runs before b60aa1f labelled the row at a step's end with
        # the next step's i(t))
        g = RAMP["start"] + k * RAMP["step"]
        lo = ends[k - 1] + 1 if k else 0
        vc, vf = fastest(coarse, lo, i + 1), fastest(fine, lo, i + 1)
        lines.append(
            f"| {g:g} | {stages.get(round(g, 9), '-')} | {s['mass_loss_percent'][i]:.3g} / "
            f"{s['mass_loss_fine_percent'][i]:.3g} / {s['mass_loss_coarse_percent'][i]:.3g} | "
            f"{s['porosity_region_1'][i]:.3f} / {s['porosity_region_2'][i]:.3f} / {s['porosity_region_3'][i]:.3f} | "
            f"{s['porosity_mean'][i]:.3f} | {series['skeleton_porosity_mean'][i]:.3f} | "
            f"{s['outlet_velocity'][i]:.3g} | {vc:.3g} / {vf:.3g} |")
    return "\n".join(lines) + "\n"


def grain_counts() -> str:
    """The grain counts of the SPEC's sizes against the seed's, and the fines size, fines mass
    fraction or porosity that would give the seed's counts (the coarse count held)."""
    import math

    rows = ["| specimen | container | n | grains from the SPEC's sizes (coarse + fines) | seed | "
            "fines diameter for the seed's count | fines mass fraction for it | porosity for it |",
            "|---|---|---|---|---|---|---|---|"]
    for label, d, h, n, seed in (("test model", 0.020, 0.040, 0.35, SEED["grains_test_model"]),
                                 ("prototype", 0.040, 0.080, 0.30, SEED["grains_prototype"])):
        solid = (1.0 - n) * math.pi * (d / 2) ** 2 * h
        v = lambda dia: math.pi / 6.0 * dia**3  # noqa: E731
        coarse, fines = 0.8 * solid / v(7.5e-3), 0.2 * solid / v(0.75e-3)
        seed_fines = seed - coarse
        d_f = 0.75e-3 * (fines / seed_fines) ** (1.0 / 3.0)
        # fines fraction f with the same solid volume: coarse count (1-f)/0.8 x, fines f/0.2 x
        f = _fines_fraction(seed, solid, v(7.5e-3), v(0.75e-3))
        n_seed = 1.0 - (1.0 - n) * seed / (coarse + fines)
        rows.append(f"| {label} | Ø {d * 1e3:g} x {h * 1e3:g} mm | {n:g} | {coarse + fines:.0f} "
                    f"({coarse:.0f} + {fines:.0f}) | {seed} | {d_f * 1e3:.3f} mm | {f:.3f} | {n_seed:.3f} |")
    return "\n".join(rows) + "\n"


def _fines_fraction(total: int, solid: float, v_coarse: float, v_fine: float) -> float:
    """Fines mass fraction f giving ``total`` grains in ``solid`` m3: (1-f) solid / v_c + f solid / v_f."""
    return (total - solid / v_coarse) / (solid / v_fine - solid / v_coarse)


#: what the classifier reads (report/critical.py), the columns of the committed extracts
EXTRACT_COLUMNS = ("time", "gradient", "mass_loss_fine_percent", "outlet_velocity", "porosity_mean",
                   "skeleton_porosity_mean") + tuple(f"speed_{k}{j}" for k in "CF" for j in range(1, 7))
EXTRACTS = ROOT / "tests" / "data" / "seed-reproduction"


def write_extracts() -> list[Path]:
    """The classifier's columns of each finished run, to 4 significant digits, for
    tests/verification/test_seed_reproduction_readings.py (the runs themselves are not kept)."""
    import numpy as np

    from erodem.io.outputs import read_series

    EXTRACTS.mkdir(parents=True, exist_ok=True)
    out = []
    for name in [v[0] for v in variants()] + list(DIAGNOSTICS):
        run_dir = RUNS / name
        summary = run_dir / "summary.json"
        if not summary.exists() or json.loads(summary.read_text()).get("status") != "completed":
            continue
        s = {k: np.asarray(v, float) for k, v in read_series(run_dir / "timeseries.csv").items()}
        if "skeleton_porosity_mean" not in s:
            s["skeleton_porosity_mean"] = skeleton_porosity_from_snapshots(run_dir, s["time"])
        out.append(write_extract(EXTRACTS / f"{name}.csv", s, EXTRACT_COLUMNS))
    return out


def write_extract(path: Path, series: dict, columns) -> Path:
    """Write ``columns`` of ``series`` (name -> array, one row a time) to the CSV ``path``, to
    4 significant digits, a non-finite value as an empty field; returns ``path``."""
    import csv

    import numpy as np

    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for i in range(len(series["time"])):
            w.writerow(["" if not np.isfinite(series[c][i]) else f"{series[c][i]:.4g}" for c in columns])
    return path


FIGURES = ROOT / "docs" / "figures" / "seed-reproduction"


def write_figures() -> list[Path]:
    """Three panels over time for every variant with an extract (tests/data/seed-reproduction):
    the fine mass lost, the tracked coarse grains' mean speed and the skeleton's porosity, with
    the ramp's steps marked; docs/figures/seed-reproduction/variants.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from erodem.io.outputs import read_series
    from erodem.report.critical import mean_speed

    names = [n for n in [v[0] for v in variants()] + list(DIAGNOSTICS) if (EXTRACTS / f"{n}.csv").exists()]
    if not names:
        return []
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for name in names:
        s = {k: np.asarray(v, float) for k, v in read_series(EXTRACTS / f"{name}.csv").items()}
        style = "--" if name in DIAGNOSTICS else "-"
        axes[0].plot(s["time"], s["mass_loss_fine_percent"], style, label=name)
        axes[1].semilogy(s["time"], np.maximum(mean_speed(s, "speed_C"), 1e-6), style, label=name)
        axes[2].plot(s["time"], s["skeleton_porosity_mean"], style, label=name)
    for ax in axes:
        for k in range(1, 8):
            ax.axvline(k * RAMP["period"], color="0.85", lw=0.8, zorder=0)
    axes[0].set_ylabel("fine mass lost [% of the fines]")
    axes[1].set_ylabel("tracked coarse, mean speed [m/s]")
    axes[1].axhline(1e-3, color="k", lw=0.8, ls=":")  # StageThresholds.coarse_speed
    axes[2].set_ylabel("skeleton porosity [-]")
    axes[2].set_xlabel("time [s]  (i = 1, 2, ... 8, 0.1 s each)")
    axes[0].legend(fontsize=8)
    fig.suptitle("Seed reproduction: the test model under the seed's ramp")
    fig.tight_layout()
    path = FIGURES / "variants.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def write_report(reading: str = "") -> Path:
    parts = [
        "# Seed reproduction: the test model under the seed's ramp",
        "",
        "Written by `python benchmarks/seed_reproduction.py` (issue 14 item 3). Each variant is a "
        "preparation (`sample.preparation`) x a force model (`coupling.pressure_gradient_force`); "
        "the test model (Ø 20 mm x 40 mm, 7.5 / 0.75 mm, 4:1 by mass, target n = 0.35) under i = 1, "
        "2, ... 8 for 0.1 s each, automatic DEM step. The seed reports initiation at 2.0, skeleton "
        "deformation at 4.0, under 1 % lost at i = 1, a ~4 % plateau at i = 2-3, region 1 changing "
        "first, region 3 tending to 1.0 and the top coarse grains moving first.",
        "",
    ]
    if reading:
        parts += ["## Reading", "", reading, ""]
    if (FIGURES / "variants.png").exists():
        parts += ["## Figures", "", "Fine mass lost, tracked coarse speed (dotted: the classifier's 1 mm/s) "
                  "and the skeleton's porosity over the ramp, every variant (dashed: diagnostics); "
                  "from the extracts in tests/data/seed-reproduction (`--extract --figures`).", "",
                  "![variants](figures/seed-reproduction/variants.png)", ""]
    parts += ["## Grain counts", "",
              "The SPEC's sizes at the SPEC's porosities give more grains than the seed reports. The "
              "last three columns are what would give the seed's count, each alone:", "", grain_counts()]
    parts += ["## Variants", ""] + [variant_section(name) for name, _, _ in variants()]
    ran = [name for name in DIAGNOSTICS if (RUNS / name / "timeseries.csv").exists()]
    if ran:
        parts += ["## Diagnostics", "", "Variants that test one part of the reading (the script's "
                  "`DIAGNOSTICS`; run with `--only NAME`).", ""] + [variant_section(name) for name in ran]
    DOC.write_text("\n".join(parts))
    return DOC


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", help="variant names (default: all four)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--duration", type=float, default=RAMP_DURATION_S,
                    help="simulated seconds (default the whole ramp, 0.8 s)")
    ap.add_argument("--report", action="store_true", help="only rewrite docs/seed-reproduction.md")
    ap.add_argument("--table", metavar="RUN_DIR",
                    help="only print the section of one run folder of the same ramp (e.g. the prototype's)")
    ap.add_argument("--figures", action="store_true",
                    help="also draw docs/figures/seed-reproduction/ from the extracts")
    ap.add_argument("--extract", action="store_true",
                    help="also write the classifier's columns of the finished runs to tests/data/seed-reproduction/")
    args = ap.parse_args(argv)
    if args.table:
        print(variant_section(Path(args.table).name, Path(args.table)))
        return 0
    if not args.report:

        from erodem.threads import use_threads  # OpenMP first, then the thread count
        use_threads(args.threads)
        paths = write_scenarios(args.duration)
        for name, prep, _ in variants(args.only):
            specimen = specimen_for(prep, paths[name], args.threads)
            run_variant(name, paths[name], specimen)
    if args.extract:
        for path in write_extracts():
            print(f"wrote {path}")
    if args.figures:
        for path in write_figures():
            print(f"wrote {path}")
    reading = SCENARIOS / "READING.md"
    print(f"wrote {write_report(reading.read_text() if reading.exists() else '')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
