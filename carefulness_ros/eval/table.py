"""The results as a readable table next to the paper's figures."""

from __future__ import annotations

from typing import Any

PAPER = {  # the paper's online results (Lastrico et al.), per scenario
    "shelves": {"f1": 0.729, "transports": 352, "other_nc": 0.893, "time": 136.6},
    "simple_table": {"f1": 0.6609, "transports": 160, "other_nc": 0.961, "time": 137.8},
    "advanced_table": {"f1": 0.824, "transports": 96, "other_nc": 0.979, "time": 145.3},
}


def _pct(x: Any) -> str:
    return "   -  " if x is None else f"{100 * x:5.1f}%"


def _row(name: str, g: dict[str, Any]) -> str:
    t = g.get("transports", {})
    c = g.get("classification", {})
    o = g.get("other_movements", {})
    r = g.get("recognition_time_ms", {})
    time_txt = "-" if r.get("median") is None else f"{r['median']:.1f}±{r['mad']:.1f}"
    return (f"{name:<16} {t.get('detected', 0):>4}/{t.get('total', 0):<4} {_pct(c.get('accuracy'))} "
            f"{_pct(c.get('f1'))} {_pct(c.get('precision'))} {_pct(c.get('recall'))} "
            f"{o.get('detected', 0):>5} {_pct(o.get('nc_fraction'))} {time_txt:>12}")


def format_table(results: dict[str, Any]) -> str:
    lines = []
    if not results.get("annotated"):
        lines.append(f"{results['classifier_invocations']} segments classified: {results['labels']['C']} C, "
                     f"{results['labels']['NC']} NC (no ground truth, so no accuracy)")
        return "\n".join(lines)
    header = (f"{'group':<16} {'detected':>9} {'acc':>6} {'F1(NC)':>6} {'prec':>6} {'recall':>6} "
              f"{'other':>5} {'oth.NC':>6} {'time ms':>12}")
    lines += [header, "-" * len(header), _row("all", results)]
    for name, g in results.get("per_scenario", {}).items():
        lines.append(_row(name, g))
    subjects = results.get("per_subject", {})
    if 1 < len(subjects) <= 40:
        lines.append("-" * len(header))
        lines += [_row(name, g) for name, g in subjects.items()]
    c = results["classification"]["confusion"]
    lines += ["", "confusion (rows truth, columns prediction):   C      NC",
              f"                                       C  {c['C']['C']:5d}  {c['C']['NC']:5d}",
              f"                                       NC {c['NC']['C']:5d}  {c['NC']['NC']:5d}"]
    k = results.get("kinematics", {})
    for metric in ("MD", "AD_MD"):
        m = k.get(metric, {})
        if m:
            p = m.get("p_value")
            lines.append(f"{metric:<6} median C {m['C']['median']}  NC {m['NC']['median']}  "
                         f"rank-test p = {'-' if p is None else f'{p:.2g}'}")
    cal = results.get("calibration", {})
    if cal.get("ece") is not None:
        lines.append(f"calibration of p_careful: expected calibration error {cal['ece']:.3f} over {cal['n']} "
                     "transports (10 bins; the report draws the reliability diagram)")
    lines += _early_lines(results.get("early_recognition", {}))
    present = [s for s in results.get("per_scenario", {}) if s in PAPER]
    if present:
        lines += ["", "the paper (online, Lastrico et al. Sec. 4):"]
        for s in present:
            p = PAPER[s]
            lines.append(f"  {s:<16} F1(NC) {100 * p['f1']:.1f}%  other movements NC {100 * p['other_nc']:.1f}%  "
                         f"recognition time {p['time']} ms (median)")
    return "\n".join(lines)


def _early_lines(early: dict[str, Any]) -> list[str]:
    """Provisional-label accuracy against time since onset and fraction of the movement seen."""
    by_time, by_fraction = early.get("by_time_since_onset_s", {}), early.get("by_fraction_seen", {})
    if not by_time and not by_fraction:
        return []

    def cell(c: dict[str, Any]) -> str:
        if c.get("accuracy") is None:
            return "-"
        ratio = c.get("of_final")  # None when the final labels are all wrong
        return f"{100 * c['accuracy']:.1f}%" + ("" if ratio is None else f" ({ratio:.2f})")

    return ["", "early recognition: accuracy (of the final label's) on the detected transports",
            "  since onset   " + "  ".join(f"{t} s {cell(c)}" for t, c in by_time.items()),
            "  movement seen " + "  ".join(f"{100 * float(f):.0f}% {cell(c)}" for f, c in by_fraction.items())]
