"""`--report DIR`: Markdown with PNG figures — confusion matrices, MD and AD/MD box plots, V(t) timelines."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from carefulness_ros.core.segmentation import asymmetry
from carefulness_ros.eval.offline import BagOutcome
from carefulness_ros.eval.table import format_table


def _confusion_png(group: dict[str, Any], title: str, path: Path) -> None:
    c = group["classification"]["confusion"]
    m = np.array([[c["C"]["C"], c["C"]["NC"]], [c["NC"]["C"], c["NC"]["NC"]]])
    fig, ax = plt.subplots(figsize=(3.6, 3.2))
    ax.imshow(m, cmap="Blues")
    for i in range(2):
        for j in range(2):
            ax.text(j, i, str(m[i, j]), ha="center", va="center", color="white" if m[i, j] > m.max() / 2 else "black")
    ax.set_xticks([0, 1], ["C", "NC"])
    ax.set_yticks([0, 1], ["C", "NC"])
    ax.set_xlabel("predicted")
    ax.set_ylabel("truth")
    acc = group["classification"]["accuracy"]
    ax.set_title(f"{title}\naccuracy {100 * acc:.1f}%" if acc is not None else title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _boxplots_png(outcomes: Sequence[BagOutcome], scored: dict[str, list[tuple[str, float, float]]],
                  scenario: str, path: Path) -> None:
    rows = scored.get(scenario, [])
    fig, axes = plt.subplots(1, 2, figsize=(6.4, 3.0))
    for ax, idx, name in ((axes[0], 1, "MD [s]"), (axes[1], 2, "AD/MD")):
        data = [[r[idx] for r in rows if r[0] == lab] for lab in ("C", "NC")]
        ax.boxplot(data, tick_labels=["C", "NC"], medianprops={"color": "red"})
        ax.set_title(name, fontsize=9)
    fig.suptitle(f"{scenario}: transports detected by segmentation", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _timeline_png(outcome: BagOutcome, path: Path, seconds: float = 90.0) -> None:
    f = outcome.features
    if f is None or not len(f.stamps):
        return
    t = (f.stamps - f.origin_ns) / 1e9
    keep = t <= seconds
    fig, ax = plt.subplots(figsize=(11, 3.2))
    ax.plot(t[keep], f.speeds[keep], lw=0.8, color="black", label="V(t)")
    for a in outcome.annotations:
        s, e = (a.start_ns - f.origin_ns) / 1e9, (a.end_ns - f.origin_ns) / 1e9
        if s > seconds:
            break
        color = {"C": "tab:green", "NC": "tab:orange"}.get(a.label, "lightgray")
        ax.axvspan(s, e, ymin=0.0, ymax=0.08, color=color, alpha=0.9)
    top = float(np.percentile(f.speeds[keep], 99)) * 1.1 if keep.any() else 1.0
    for seg in outcome.segments:
        s, e = (seg.start_ns - f.origin_ns) / 1e9, (seg.end_ns - f.origin_ns) / 1e9
        if s > seconds:
            break
        ax.axvspan(s, e, ymin=0.1, color="tab:green" if seg.label == "C" else "tab:orange", alpha=0.18)
        ax.text((s + e) / 2, top * 0.95, seg.label, ha="center", fontsize=7)
    ax.axhline(5.25, color="red", lw=0.6, ls="--", label="τ")
    ax.set_ylim(0, top)
    ax.set_xlabel("time from first frame [s]")
    ax.set_ylabel("V [px/s]")
    ax.set_title(f"{Path(outcome.path).name}: shaded = segments with predicted label; bottom bar = truth "
                 "(green C, orange NC, grey reach/return)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _early_png(results: dict[str, Any], path: Path) -> bool:
    """Accuracy of what was known against time since onset and against the fraction of the movement seen."""
    groups = {"all": results, **{f"{name}": g for name, g in results.get("per_scenario", {}).items()}}
    fig, axes = plt.subplots(1, 2, figsize=(8.0, 3.2), sharey=True)
    drawn = False
    for ax, key, xlabel in ((axes[0], "by_time_since_onset_s", "time since onset [s]"),
                            (axes[1], "by_fraction_seen", "fraction of the movement seen")):
        for name, group in groups.items():
            table = group.get("early_recognition", {}).get(key, {})
            points = [(float(x), row["accuracy"]) for x, row in table.items() if row.get("accuracy") is not None]
            if points:
                xs, ys = zip(*points, strict=True)
                ax.plot(xs, [100 * y for y in ys], marker="o", lw=1.6 if name == "all" else 0.9, label=name)
                drawn = True
        final = results.get("classification", {}).get("accuracy")
        if final is not None:
            ax.axhline(100 * final, color="gray", ls="--", lw=0.8, label="final label (all)")
            ax.axhline(90 * final, color="gray", ls=":", lw=0.8, label="90% of final")
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("accuracy on detected transports [%]")
    axes[0].set_ylim(0, 105)
    axes[1].legend(fontsize=7, loc="lower right")
    fig.suptitle("Early recognition: the label from the V(t) seen so far (the final one once the movement ended)",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return drawn


def _early_markdown(results: dict[str, Any]) -> list[str]:
    """The early_recognition table of the results as Markdown: accuracy [%] (n) per group."""
    groups = {"all": results, **results.get("per_scenario", {}), **results.get("per_subject", {})}
    first = results.get("early_recognition", {})
    times, fractions = list(first.get("by_time_since_onset_s", {})), list(first.get("by_fraction_seen", {}))
    head = ["group", *(f"{t} s" for t in times), *(f"{100 * float(f):.0f}% seen" for f in fractions)]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, group in groups.items():
        table = group.get("early_recognition")
        if not table:
            continue
        cells = [table["by_time_since_onset_s"][t] for t in times] + [table["by_fraction_seen"][f] for f in fractions]
        out.append("| " + " | ".join([name, *(f"{100 * c['accuracy']:.1f} ({c['n']})" if c["accuracy"] is not None
                                              else "-" for c in cells)]) + " |")
    return out


def _reliability_png(results: dict[str, Any], path: Path) -> bool:
    """Reliability diagram of p_careful on the detected transports: fraction careful against mean p_careful."""
    bins = [b for b in results.get("calibration", {}).get("bins", []) if b["count"]]
    if not bins:
        return False
    fig, ax = plt.subplots(figsize=(3.8, 3.6))
    ax.plot([0, 1], [0, 1], color="gray", ls="--", lw=0.8, label="calibrated")
    ax.bar([(b["lo"] + b["hi"]) / 2 for b in bins], [b["accuracy"] for b in bins], width=0.09, alpha=0.6,
           color="tab:green", label="fraction truly careful")
    ax.plot([b["confidence"] for b in bins], [b["accuracy"] for b in bins], marker="o", color="black", lw=0.8,
            label="at the bin's mean p_careful")
    for b in bins:
        ax.text((b["lo"] + b["hi"]) / 2, 0.02, str(b["count"]), ha="center", fontsize=6)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("p_careful")
    ax.set_ylabel("fraction careful")
    ax.set_title(f"reliability of p_careful, ECE {results['calibration']['ece']}", fontsize=9)
    ax.legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def write_report(results: dict[str, Any], outcomes: Sequence[BagOutcome], out: Path,
                 timelines: int = 3) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# carefulness_ros evaluation report", "", "```", format_table(results), "```", ""]
    if results.get("partial"):
        lines += ["**Partial results:** some bags were damaged or the run was interrupted; see `bags` in the JSON.", ""]
    if results.get("annotated"):
        _confusion_png(results, "all scenarios", out / "confusion_all.png")
        lines += ["## Confusion matrices (rows truth, columns prediction)", "", "![all](confusion_all.png)"]
        scored: dict[str, list[tuple[str, float, float]]] = {}
        for seg in results["segments"]:
            if seg["matched"]:
                s = next(o for o in outcomes if str(o.path) == seg["bag"])
                match = next(x for x in s.segments if round((x.start_ns - s.origin_ns) / 1e9, 4) == seg["start_s"])
                speeds = match.speeds
                scored.setdefault(seg["scenario"], []).append(
                    (seg["truth"], seg["end_s"] - seg["start_s"], asymmetry(speeds)))
        for name, group in results.get("per_scenario", {}).items():
            if group.get("transports", {}).get("detected"):
                _confusion_png(group, name, out / f"confusion_{name}.png")
                lines.append(f"![{name}](confusion_{name}.png)")
        lines += ["", "## Movement duration (MD) and asymmetry (AD/MD) per class", ""]
        for name in results.get("per_scenario", {}):
            if scored.get(name):
                _boxplots_png(outcomes, scored, name, out / f"kinematics_{name}.png")
                k = results["per_scenario"][name]["kinematics"]
                lines += [f"![{name}](kinematics_{name}.png)", "",
                          f"{name}: MD p = {k['MD']['p_value']}, AD/MD p = {k['AD_MD']['p_value']} "
                          f"({k['test']})", ""]
    if results.get("annotated") and _early_png(results, out / "early_recognition.png"):
        lines += ["## Early recognition (accuracy against time since onset and fraction seen)", "",
                  "![early recognition](early_recognition.png)", "", *_early_markdown(results), ""]
    if results.get("annotated") and _reliability_png(results, out / "reliability.png"):
        lines += ["## Calibration of p_careful (reliability diagram; bar labels are counts)", "",
                  "![reliability](reliability.png)", ""]
    lines += ["## V(t) timelines", ""]
    for i, o in enumerate([o for o in outcomes if o.features is not None][:timelines]):
        _timeline_png(o, out / f"timeline_{i}.png")
        lines += [f"![timeline {i}](timeline_{i}.png)", ""]
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report
