"""One-call grading assessment: :func:`assess` -> :class:`Assessment`; of a packed
specimen, :func:`assess_specimen` -> :class:`SpecimenAssessment`.

The run report calls ``assess(curve, porosity=n, specific_gravity=Gs).table()``; the CLI
prints the same table or ``to_dict()`` as JSON. For a specimen file the command line
measures the partition of its effective stress by fraction
(:func:`erodem.specimen.stress.stress_partition`, docs/assessment.md "The fines' share
of the stress") and hands it here with the specimen's grading; this module does not
read specimens itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from erodem.assess import criteria as cr
from erodem.assess.grading import (
    DEFAULT_SPECIFIC_GRAVITY,
    M_PER_MM,
    GradingCurve,
    GradingError,
)

#: D-values reported [% finer].
D_VALUE_PERCENTS = (5, 10, 15, 20, 30, 50, 60, 85, 90)

#: Verdict keys, in report order.
CRITERIA = (
    "kezdi",
    "kenney_lau_1985",
    "kenney_lau_1986",
    "li_fannin",
    "burenkova",
    "wan_fell_ssg",
    "wan_fell_sg",
    "chang_zhang",
)


@dataclass(frozen=True, eq=False)
class Assessment:
    """Internal-stability indices and verdicts of one grading curve.

    Sizes are in metres, percentages in percent. ``None`` marks a value the curve cannot
    give (e.g. D10 of a sieve table that stops above 10 % passing); the criteria that
    need it are then "not covered", with the reason in ``notes``.

    Attributes
    ----------
    curve : GradingCurve
        The assessed curve.
    d_values_m : dict[int, float | None]
        D_p [m] for p in :data:`D_VALUE_PERCENTS`.
    cu, cc : float or None
        D60/D10 and D30^2/(D10 D60).
    fines_content : float or None
        Percent finer than 0.075 mm.
    gap : criteria.Gap or None
        Widest flat part of the curve (:func:`criteria.find_gap`); ``None``: no gap.
    kezdi : criteria.KezdiResult or None
    kenney_lau : criteria.KenneyLauResult or None
    li_fannin : criteria.LiFanninResult or None
    burenkova_h1, burenkova_h2 : float or None
        h' = D90/D60, h'' = D90/D15.
    wan_fell_p_ssg, wan_fell_p_sg : float or None
        Wan & Fell (2008) probabilities, silt-sand-gravel and sand-gravel forms.
    porosity : float or None
        n used for Terzaghi's i_c.
    specific_gravity : float
        G_s used for Terzaghi's i_c.
    terzaghi_ic : float or None
        (G_s - 1)(1 - n); ``None`` without a porosity.
    verdicts : dict[str, str]
        Criterion (:data:`CRITERIA`) -> "stable" / "unstable" / "not covered".
    notes : dict[str, str]
        Criterion -> band, validity remark or reason for "not covered".
    """

    curve: GradingCurve
    d_values_m: dict[int, float | None]
    cu: float | None
    cc: float | None
    fines_content: float | None
    gap: cr.Gap | None
    kezdi: cr.KezdiResult | None
    kenney_lau: cr.KenneyLauResult | None
    li_fannin: cr.LiFanninResult | None
    burenkova_h1: float | None
    burenkova_h2: float | None
    wan_fell_p_ssg: float | None
    wan_fell_p_sg: float | None
    porosity: float | None
    specific_gravity: float
    terzaghi_ic: float | None
    verdicts: dict[str, str] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)

    @property
    def kezdi_ratio(self) -> float | None:
        return None if self.kezdi is None else self.kezdi.ratio

    @property
    def kenney_lau_hf_min(self) -> float | None:
        return None if self.kenney_lau is None else self.kenney_lau.hf_min

    @property
    def gap_ratio(self) -> float | None:
        return None if self.gap is None else self.gap.ratio

    def to_dict(self) -> dict:
        """JSON-ready dict: the keys of issue 6 first, then details (sizes in mm)."""
        kl, kz, lf, gap = self.kenney_lau, self.kezdi, self.li_fannin, self.gap
        return {
            "kezdi_ratio": self.kezdi_ratio,
            "kenney_lau_hf_min": self.kenney_lau_hf_min,
            "burenkova_h1": self.burenkova_h1,
            "burenkova_h2": self.burenkova_h2,
            "wan_fell_p_ssg": self.wan_fell_p_ssg,
            "wan_fell_p_sg": self.wan_fell_p_sg,
            "cu": self.cu,
            "fines_content": self.fines_content,
            "terzaghi_ic": self.terzaghi_ic,
            "verdicts": dict(self.verdicts),
            "cc": self.cc,
            "gap_ratio": self.gap_ratio,
            "gap_mm": None if gap is None else [gap.size_min_m / M_PER_MM, gap.size_max_m / M_PER_MM],
            "kezdi_split_percent": None if kz is None else kz.split_percent,
            "kenney_lau_percent_at_min": None if kl is None else kl.percent_at_min,
            "kenney_lau_size_at_min_mm": None if kl is None else kl.size_at_min_m / M_PER_MM,
            "kenney_lau_f_limit": None if kl is None else kl.f_limit,
            "li_fannin_margin": None if lf is None else lf.margin,
            "porosity": self.porosity,
            "specific_gravity": self.specific_gravity,
            "d_values_mm": {
                f"D{p}": None if d is None else d / M_PER_MM for p, d in self.d_values_m.items()
            },
            "notes": dict(self.notes),
            "source": self.curve.source,
        }

    def table(self) -> str:
        """Plain-text table: criterion, value, threshold, verdict; then D-values and notes."""
        rows = self._rows()
        head = ("criterion", "value", "threshold", "verdict")
        widths = [max(len(r[i]) for r in [head, *rows]) for i in range(4)]
        line = "  ".join("-" * w for w in widths)

        def fmt(row):
            return "  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()

        out = [f"Grading assessment: {self.curve.source or 'grading curve'}", fmt(head), line]
        out += [fmt(r) for r in rows]
        dv = ", ".join(
            f"D{p} = {_num(None if d is None else d / M_PER_MM)}" for p, d in self.d_values_m.items()
        )
        out += ["", f"D-values [mm]: {dv}"]
        if self.notes:
            out += ["Notes:"] + [f"  {k}: {v}" for k, v in self.notes.items()]
        return "\n".join(out)

    def _rows(self) -> list[tuple[str, str, str, str]]:
        v = self.verdicts
        kz, kl, lf, gap = self.kezdi, self.kenney_lau, self.li_fannin, self.gap
        f_lim = "" if kl is None else f" over F <= {kl.f_limit:g} %"
        kl_value = "n/a" if kl is None else f"{_num(kl.hf_min)} at F = {kl.percent_at_min:.3g} %"
        if self.burenkova_h2 is not None:
            lo, hi = cr.burenkova_bounds(self.burenkova_h2)
            b_thr = f"{lo:.3f} < h' < {hi:.3f}"
        else:
            b_thr = "0.76 log h'' + 1 < h' < 1.86 log h'' + 1"
        gap_value = "no gap" if gap is None else (
            f"{gap.ratio:.3g} ({gap.size_min_m / M_PER_MM:.4g}-{gap.size_max_m / M_PER_MM:.4g} mm)"
        )
        ic_value = "n/a (give --porosity)" if self.terzaghi_ic is None else (
            f"{self.terzaghi_ic:.3f} (n = {self.porosity:g}, G_s = {self.specific_gravity:g})"
        )
        return [
            ("Cu = D60/D10", _num(self.cu), "", ""),
            ("Cc = D30^2/(D10 D60)", _num(self.cc), "", ""),
            ("fines content (< 0.075 mm) [%]", _num(self.fines_content), "", ""),
            ("gap ratio G_r", gap_value, "", ""),
            (
                "Kezdi (1979) max D'15/d'85",
                "n/a" if kz is None else f"{_num(kz.ratio)} at S = {kz.split_percent:g} %",
                f"<= {cr.KEZDI_LIMIT:g}",
                v["kezdi"],
            ),
            ("Kenney & Lau (1985) (H/F)min", kl_value, f">= {cr.KENNEY_LAU_LIMIT_1985:g}{f_lim}",
             v["kenney_lau_1985"]),
            ("Kenney & Lau (1986) (H/F)min", kl_value, f">= {cr.KENNEY_LAU_LIMIT_1986:g}{f_lim}",
             v["kenney_lau_1986"]),
            (
                "Li & Fannin (2008) min H - min(F, 15)",
                "n/a" if lf is None else f"{_num(lf.margin)} at F = {lf.percent_at_min:.3g} %",
                f">= 0{f_lim}",
                v["li_fannin"],
            ),
            (
                "Burenkova (1993) h', h''",
                f"{_num(self.burenkova_h1)}, {_num(self.burenkova_h2)}",
                b_thr,
                v["burenkova"],
            ),
            ("Wan & Fell (2008) P, silt-sand-gravel", _num(self.wan_fell_p_ssg),
             f"<= {cr.WAN_FELL_PROBABILITY_LIMIT:g}", v["wan_fell_ssg"]),
            ("Wan & Fell (2008) P, sand-gravel", _num(self.wan_fell_p_sg),
             f"<= {cr.WAN_FELL_PROBABILITY_LIMIT:g}", v["wan_fell_sg"]),
            ("Chang & Zhang (2013)", self.notes.get("chang_zhang", ""), "", v["chang_zhang"]),
            ("Terzaghi i_c = (G_s - 1)(1 - n)", ic_value, "", ""),
        ]


def assess(
    curve: GradingCurve,
    porosity: float | None = None,
    specific_gravity: float = DEFAULT_SPECIFIC_GRAVITY,
) -> Assessment:
    """Compute every index and verdict of :mod:`erodem.assess.criteria` for ``curve``.

    Parameters
    ----------
    curve : GradingCurve
        The grading.
    porosity : float, optional
        n [-] for Terzaghi's i_c (0 < n < 1); without it i_c is ``None``.
    specific_gravity : float
        G_s [-] for i_c (> 1), default 2.65.
    """
    if porosity is not None and not (0.0 < porosity < 1.0):
        raise GradingError(f"porosity = {porosity:g}: must lie strictly between 0 and 1")
    if not (math.isfinite(specific_gravity) and specific_gravity > 1.0):
        raise GradingError(
            f"specific_gravity = {specific_gravity:g}: must be > 1 (grains denser than water)"
        )
    notes: dict[str, str] = {}
    d = {p: _try(lambda p=p: curve.size_at(p)) for p in D_VALUE_PERCENTS}
    missing = [f"D{p}" for p, x in d.items() if x is None]
    if missing:
        notes["d_values"] = (
            f"{', '.join(missing)} below the curve, which starts at {curve.min_percent:g} % "
            f"passing at {curve.size_m[0] / M_PER_MM:g} mm"
        )
    d10, d15, d30, d60, d90 = d[10], d[15], d[30], d[60], d[90]
    cu = None if None in (d10, d60) else cr.uniformity_coefficient(d10, d60)
    cc = None if None in (d10, d30, d60) else cr.curvature_coefficient(d10, d30, d60)
    fines = _try(lambda: curve.percent_finer(cr.FINES_SIZE_M))
    gap = cr.find_gap(curve)

    verdicts: dict[str, str] = {}
    kezdi = _try(lambda: cr.kezdi_max_ratio(curve))
    verdicts["kezdi"] = cr.NOT_COVERED if kezdi is None else cr.kezdi_verdict(kezdi.ratio)
    if kezdi is None:
        notes["kezdi"] = "no split of the known curve"

    kl = lf = None
    if cu is not None:
        f_limit = cr.kenney_lau_f_limit(cu)
        kl = _try(lambda: cr.kenney_lau_hf_min(curve, f_limit))
        lf = _try(lambda: cr.li_fannin_margin(curve, f_limit))
    for key, limit in (("kenney_lau_1985", cr.KENNEY_LAU_LIMIT_1985),
                       ("kenney_lau_1986", cr.KENNEY_LAU_LIMIT_1986)):
        verdicts[key] = cr.NOT_COVERED if kl is None else cr.kenney_lau_verdict(kl.hf_min, limit)
    verdicts["li_fannin"] = cr.NOT_COVERED if lf is None else cr.li_fannin_verdict(lf.margin)
    if kl is None:
        notes["kenney_lau"] = "needs Cu and the curve down to F > 0 within the F range"

    h1 = h2 = p_ssg = p_sg = None
    if None not in (d15, d60, d90):
        h1, h2 = cr.burenkova_ratios(d15, d60, d90)
        p_ssg = cr.wan_fell_probability(h1, h2, cr.WAN_FELL_SSG)
        p_sg = cr.wan_fell_probability(h1, h2, cr.WAN_FELL_SG)
    if h1 is None:
        verdicts["burenkova"] = verdicts["wan_fell_ssg"] = verdicts["wan_fell_sg"] = cr.NOT_COVERED
        notes["burenkova"] = "needs D15, D60 and D90"
    else:
        verdicts["burenkova"] = cr.burenkova_verdict(h1, h2)
        outside = []
        if cu is not None and cu > cr.BURENKOVA_MAX_CU:
            outside.append(f"Cu = {cu:.3g} > {cr.BURENKOVA_MAX_CU:g}")
        if curve.max_size_m > cr.BURENKOVA_MAX_SIZE_M:
            outside.append(
                f"d_max = {curve.max_size_m / M_PER_MM:.4g} mm > "
                f"{cr.BURENKOVA_MAX_SIZE_M / M_PER_MM:g} mm"
            )
        if outside:
            verdicts["burenkova"] = cr.NOT_COVERED
            notes["burenkova"] = "outside validity (sandy gravels, Cu <= 200, d_max <= 100 mm): " + "; ".join(outside)
        verdicts["wan_fell_ssg"], verdicts["wan_fell_sg"] = cr.wan_fell_verdict(p_ssg), cr.wan_fell_verdict(p_sg)
        if fines is None:
            verdicts["wan_fell_ssg"] = verdicts["wan_fell_sg"] = cr.NOT_COVERED
            notes["wan_fell"] = "fines content unknown: cannot tell which form applies"
        else:
            if fines <= 0.0:
                verdicts["wan_fell_ssg"] = cr.NOT_COVERED
                notes["wan_fell_ssg"] = (
                    "outside validity: no fines (< 0.075 mm), not a silt-sand-gravel soil"
                )
            else:
                notes["wan_fell_ssg"] = "assumes fines of limited clay content and plasticity"
            if fines > cr.WAN_FELL_SG_MAX_FINES:
                verdicts["wan_fell_sg"] = cr.NOT_COVERED
                notes["wan_fell_sg"] = (
                    f"outside validity: fines content {fines:.3g} % > "
                    f"{cr.WAN_FELL_SG_MAX_FINES:g} %"
                )
            else:
                notes["wan_fell_sg"] = "assumes non-plastic fines"

    if fines is None:
        verdicts["chang_zhang"] = cr.NOT_COVERED
        notes["chang_zhang"] = "fines content unknown"
    else:
        verdicts["chang_zhang"], notes["chang_zhang"] = cr.chang_zhang_verdict(
            fines, gap, None if kl is None else kl.hf_min
        )

    ic = None if porosity is None else cr.terzaghi_critical_gradient(specific_gravity, porosity)
    return Assessment(
        curve=curve, d_values_m=d, cu=cu, cc=cc, fines_content=fines, gap=gap,
        kezdi=kezdi, kenney_lau=kl, li_fannin=lf, burenkova_h1=h1, burenkova_h2=h2,
        wan_fell_p_ssg=p_ssg, wan_fell_p_sg=p_sg, porosity=porosity,
        specific_gravity=specific_gravity, terzaghi_ic=ic,
        verdicts={k: verdicts[k] for k in CRITERIA}, notes=notes,
    )


@dataclass(frozen=True, eq=False)
class SpecimenAssessment:
    """A packed specimen's assessment: the partition of its effective stress by fraction,
    and the grading criteria of its grading at its measured porosity and G_s.

    Attributes
    ----------
    stress : StressPartition
        :func:`erodem.specimen.stress.stress_partition` of the specimen (anything with
        ``to_dict()``, ``table()``, ``porosity`` and ``specific_gravity``).
    grading : Assessment
        :func:`assess` of the specimen's grading curve.
    source : str
        The specimen file.
    free_fines : dict or None
        :func:`erodem.coupling.flotation.free_fines` of its fines: the gradients at which
        those touching nothing float under the run's coupling, and their share of the drag.
    """

    stress: object
    grading: Assessment
    source: str = ""
    free_fines: dict | None = None

    def to_dict(self) -> dict:
        """One JSON object: the stress keys of issue 22 (``stress_share_by_fraction``,
        ``alpha``, ``terzaghi_gradient``, ``skempton_brogan_gradient``, ...) and the
        grading's keys (:meth:`Assessment.to_dict`) beside them."""
        out = self.grading.to_dict()
        out.update(self.stress.to_dict())
        if self.free_fines is not None:
            out["free_fines"] = dict(self.free_fines)
        out["source"] = self.source
        return out

    def table(self) -> str:
        """The stress partition's table, the free fines' gradients, then the grading's."""
        parts = [f"Specimen: {self.source}", self.stress.table()]
        if self.free_fines is not None:
            parts.append(free_fines_line(self.free_fines))
        return "\n\n".join(parts + [self.grading.table()])


def free_fines_line(f: dict) -> str:
    """The free fines' gradients in one sentence (:class:`SpecimenAssessment`'s table)."""
    force = "with the pressure-gradient force" if f["pressure_gradient_force"] else "drag alone"
    low, high = f["free_fine_diameter_smallest_m"] / M_PER_MM, f["free_fine_diameter_largest_m"] / M_PER_MM
    where = (f"i = {f['free_fine_gradient_smallest']:.3g} (the smallest, {low:.3g} mm) to "
             f"{f['free_fine_gradient_largest']:.3g} (the largest, {high:.3g} mm)" if f"{low:.3g}" != f"{high:.3g}"
             else f"i = {f['free_fine_gradient_smallest']:.3g} ({low:.3g} mm)")
    return (f"Fines touching nothing float at {where}: they take {100.0 * f['fines_drag_share']:.3g} % of "
            f"the drag at i = 0.5 ({f['drag']}, {force}; docs/assessment.md, \"Where the seepage force goes\").")


def assess_specimen(stress, fractions, source: str = "", free_fines: dict | None = None) -> SpecimenAssessment:
    """Assess a specimen from its stress partition and its grading.

    Parameters
    ----------
    stress : StressPartition
        The specimen's partition (:func:`erodem.specimen.stress.stress_partition`); its
        measured ``porosity`` and ``specific_gravity`` are used for Terzaghi's i_c.
    fractions : iterable of Fraction
        The specimen's grading (``specimen.spec.grading.fractions``), diameters in m.
    source : str
        The specimen file, kept on the result.
    free_fines : dict, optional
        :func:`erodem.coupling.flotation.free_fines` of the specimen's fines, kept on the result.
    """
    curve = GradingCurve.from_fractions(fractions, source=source, field="grading")
    grading = assess(curve, porosity=stress.porosity, specific_gravity=stress.specific_gravity)
    return SpecimenAssessment(stress=stress, grading=grading, source=source, free_fines=free_fines)


def _try(compute):
    """``compute()``, or ``None`` where the curve does not reach the needed percent."""
    try:
        return compute()
    except GradingError:
        return None


def _num(x: float | None) -> str:
    if x is None:
        return "n/a"
    return f"{x:.4g}"
