"""``erodem report RUN_DIR``: PNG figures of every series, versus time and versus
gradient, and ``report.md`` with the critical gradients, the stages and how they
were found, plus the grading assessment of the run's specimen."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from erodem.io.outputs import read_series
from erodem.report.critical import (
    MEASURED_OUTLET,
    BaselineError,
    StageThresholds,
    conclude,
    subtract_baseline,
    summarise_steps,
    thresholds_dict,
)

FIGURES = {
    "porosity": (["porosity_region_1", "porosity_region_2", "porosity_region_3", "porosity_mean",
                  "skeleton_porosity_mean", "porosity_middle_cells"], "porosity [-]"),
    "outlet_velocity": (["outlet_velocity", MEASURED_OUTLET], "mean outlet velocity [m/s]"),
    "seepage_velocity": (["seepage_velocity_1", "seepage_velocity_2", "seepage_velocity_3"],
                         "seepage velocity of chosen cells [m/s]"),
    "mass_loss": (["mass_loss_percent", "mass_loss_coarse_percent", "mass_loss_fine_percent"],
                  "mass loss [%]"),
    "coarse_speeds": ([f"speed_C{k}" for k in range(1, 7)], "tracked coarse grain speed [m/s]"),
    "fine_speeds": ([f"speed_F{k}" for k in range(1, 7)], "tracked fine grain speed [m/s]"),
    "contacts": (["coordination_number"], "coordination number [-]"),
    "normal_force": (["mean_normal_force", "max_normal_force"], "normal force [N]"),
}


class ReportError(ValueError):
    """The folder is not a run folder (no time series)."""


def _read_run_series(run_dir: Path) -> dict:
    csv = run_dir / "timeseries.csv"
    if not csv.exists():
        raise ReportError(f"{run_dir}: no timeseries.csv (is it a run folder?)")
    series = read_series(csv)
    if series["time"].size == 0:
        raise ReportError(f"{csv}: no rows yet")
    return series


def write_report(run_dir: str | Path, baseline: str | Path | None = None) -> Path:
    """Draw the figures into ``run_dir/figures`` and write ``run_dir/report.md``.

    With ``baseline`` (the folder of a still run of the same specimen from the same state,
    :func:`~erodem.report.critical.subtract_baseline`) the outlet velocity the report reads
    is the run's less the baseline's: the gradient's own flow."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    series = _read_run_series(run_dir)
    if baseline is not None:
        try:
            series = subtract_baseline(series, _read_run_series(Path(baseline)))
        except BaselineError as err:
            raise ReportError(f"--baseline {baseline}: {err}") from None
    figdir = run_dir / "figures"
    figdir.mkdir(exist_ok=True)
    made = []
    t, g = series["time"], series["gradient"]
    for name, (cols, label) in FIGURES.items():
        cols = [c for c in cols if c in series and np.any(np.isfinite(series[c]))]
        if not cols:
            continue
        for xname, x in (("time", t), ("gradient", g)):
            fig, ax = plt.subplots(figsize=(6, 4))
            for c in cols:
                ax.plot(x, series[c], ".-" if xname == "gradient" else "-", ms=3, label=c)
            if name == "outlet_velocity" and xname == "gradient":
                steps, _, _ = summarise_steps(series)
                if steps:
                    gg = np.array([s.gradient for s in steps])
                    ax.plot(gg, [s.darcy_velocity for s in steps], "k--", label="Darcy trend")
            ax.set_xlabel("time [s]" if xname == "time" else "hydraulic gradient i [-]")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
            fig.tight_layout()
            path = figdir / f"{name}_vs_{xname}.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            made.append(path)
    from erodem.report.pictures import write_pictures

    pictures = write_pictures(run_dir, figdir, series)
    md = _markdown(run_dir, series, made, pictures, baseline)
    out = run_dir / "report.md"
    out.write_text(md)
    return out


#: what each picture of the grains shows (report/pictures.py)
PICTURE_TITLES = {
    "section": "Vertical section of the specimen (grains in a slab one coarse diameter thick, by "
               "fraction), with the measurement regions, the fluid cell grid and the container",
    "displacement_steps": "The section at the end of each gradient step, coloured by the displacement "
                          "since the ramp began",
    "force_network": "Contact-force network in the slab at the start and at the end of each step "
                     "(width and colour proportional to the normal force)",
}


def _markdown(run_dir: Path, series, figures, pictures=(), baseline=None) -> str:
    th = StageThresholds()
    conclusion = conclude(series, th)
    steps = conclusion.steps
    summary = {}
    if (run_dir / "summary.json").exists():
        summary = json.loads((run_dir / "summary.json").read_text())
    lines = [f"# erodem run report: {summary.get('name', run_dir.name)}", ""]
    lines += [f"- status: {summary.get('status', 'unknown')}",
              f"- simulated time: {series['time'][-1]:.4g} s, final mass loss "
              f"{series['mass_loss_percent'][-1]:.3g} % (fines {series['mass_loss_fine_percent'][-1]:.3g} %)",
              f"- **initiation gradient**: {conclusion.initiation.describe()}",
              f"- **skeleton-deformation (critical) gradient**: {conclusion.skeleton_deformation.describe()}",
              f"- conclusion: {conclusion.headline}", ""]
    if baseline is not None:
        lines[-1:-1] = [f"- outlet velocity: this run's less the baseline run `{baseline}`'s (a still run from the "
                        f"same state: the gradient's own flow, by superposition), up to t = {series['time'][-1]:.4g} s, "
                        f"as far as the baseline has run; the measured velocity is `{MEASURED_OUTLET}`"]
    lines += ["## Stage per gradient step", "",
              "| gradient | stage | fine loss in step [%] | mean fine speed [m/s] | mean coarse speed [m/s] "
              "| outlet velocity [m/s] | Darcy trend [m/s] | porosity change |",
              "|---|---|---|---|---|---|---|---|"]
    for s in steps:
        lines.append(f"| {s.gradient:g} | {s.stage} | {s.fine_loss_percent:.3g} | {s.mean_fine_speed:.3g} | "
                     f"{s.mean_coarse_speed:.3g} | {s.outlet_velocity:.3g} | {s.darcy_velocity:.3g} | "
                     f"{s.porosity_change:+.4f} |")
    lines += ["", "## How they were found", "",
              "Rows are grouped by applied gradient. Fines migrate when the fine mass lost within a step "
              "exceeds the first step's (surface-grain) loss by `fines_rise` points, or the tracked fines' "
              "mean speed exceeds `fine_speed`. The skeleton deforms when the tracked coarse grains' mean "
              "speed exceeds `coarse_speed`, the outlet velocity departs from the Darcy line (fitted through "
              "the origin on the first `darcy_fit_steps` steps; after a rest at i = 0, with an intercept through "
              "the rest's end as well, the departure measured against its k i part) by more than `darcy_departure`, "
              "or the mean "
              "porosity rises by more than `expansion_porosity`. A step brackets a gradient: first seen at a "
              "later step, it lies between the last step without and the first with (reported as the first "
              "with); seen at the first step it is at or below that gradient, not resolved; never seen, it is "
              "not reached. Thresholds:", "",
              "```json", json.dumps(thresholds_dict(th), indent=2), "```", ""]
    lines += _specimen_lines(summary.get("stress_partition"))
    lines += _assessment(run_dir)
    if pictures:
        lines += ["## Pictures of the grains", ""]
        for p in pictures:
            lines += [f"{PICTURE_TITLES.get(p.stem, p.stem)}:", "", f"![{p.stem}](figures/{p.name})", ""]
    lines += ["## Figures", ""] + [f"![{p.stem}](figures/{p.name})" for p in figures] + [""]
    return "\n".join(lines)


def _specimen_lines(record: dict | None) -> list[str]:
    """The packed specimen's own gradients (summary.json ``stress_partition``): its measured
    porosity and Terzaghi's gradient, α and Skempton–Brogan's, and where its fines touching
    nothing float (docs/assessment.md); nothing when the summary has none."""
    if not record or "porosity" not in record:
        return []

    def num(x, fmt="#.3g"):
        return "n/a" if x is None else format(x, fmt)

    lines = ["## The specimen as packed", "",
             f"- porosity n = {num(record['porosity'], '.4f')}, Terzaghi's gradient (G_s − 1)(1 − n) = "
             f"{num(record.get('terzaghi_gradient'))} (the grading assessment below reads the scenario's "
             f"target porosity)",
             f"- α, the fines' share of the effective stress = {num(record.get('alpha'))}; Skempton–Brogan "
             f"α (G_s − 1)(1 − n) = {num(record.get('skempton_brogan_gradient'))}"]
    free = record.get("free_fines")
    if free and "free_fine_gradient_smallest" in free:
        lo, hi = free["free_fine_gradient_smallest"], free["free_fine_gradient_largest"]
        span = num(lo) if abs(hi - lo) <= 1e-3 * abs(lo) else f"{num(lo)}–{num(hi)}"
        d_lo, d_hi = free["free_fine_diameter_smallest_m"] * 1e3, free["free_fine_diameter_largest_m"] * 1e3
        sizes = f"{d_lo:.3g} mm" if abs(d_hi - d_lo) <= 1e-3 * d_lo else f"{d_lo:.3g}–{d_hi:.3g} mm"
        lines.append(f"- a fine touching nothing floats at i = {span} ({sizes}; the fines take "
                     f"{100 * free['fines_drag_share']:.0f} % of the bed's drag)")
    elif free and "note" in free:
        lines.append(f"- where its free fines float: {free['note']}")
    return lines + [""]


def _assessment(run_dir: Path) -> list[str]:
    scen = run_dir / "scenario.toml"
    if not scen.exists():
        return []
    try:
        from erodem.assess import assess, read_scenario_sample

        s = read_scenario_sample(scen)
        table = assess(s.curve, s.porosity, s.specific_gravity).table()
    except Exception as err:  # the assessment is advisory; say why it is missing
        return ["## Grading assessment", "", f"not available: {err}", ""]
    return ["## Grading assessment (internal-stability criteria)", "", "```", table, "```", ""]
