"""`carefulness frontend`: the front end scored against ground truth on annotated bags, beside the ideal one.

The ideal front end is the hand's true image speed (from the bag's `NAME.truth.csv`, written by the synthetic
renderers) cut at the same tau with the same 1 s rule: a perfect V(t) that knows nothing of depth. Where a
bag has no truth file, only the annotation-based figures are given.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from carefulness_ros.core.front_end import FrontEndConfig
from carefulness_ros.core.frontend_score import (
    kinematic_features,
    median_duration_ratio,
    rest_seconds,
    separability,
    speed_agreement,
)
from carefulness_ros.core.matching import TransportMatch, false_segments, match
from carefulness_ros.core.segmentation import Segment, ThresholdSegmenter
from carefulness_ros.io.errors import IoError
from carefulness_ros.io.extract import BagFeatures, extract_many
from carefulness_ros.io.truth import read_truth, truth_path
from carefulness_ros.synth.scene import WIDTH


@dataclasses.dataclass
class BagScore:
    """One bag: what the pipeline and the ideal front end found."""

    features: BagFeatures
    pipeline: list[TransportMatch[Segment]]
    ideal: list[TransportMatch[Segment]] | None
    true_stamps: np.ndarray | None
    true_speeds: np.ndarray | None
    ideal_segments: list[Segment]
    false_pipeline: int
    false_ideal: int | None
    rest_s: float
    annotated: bool  # has ground truth, even if it is "nobody moved" (a still recording's empty CSV)

    @property
    def name(self) -> str:
        return self.features.path.name


def _ideal(features: BagFeatures, config: FrontEndConfig) -> tuple[np.ndarray, np.ndarray, list[Segment]] | None:
    path = truth_path(features.path)
    if not path.is_file():
        return None
    track = read_truth(path, features.origin_ns)
    stamps, speeds = track.image_speed(config.flow.feature_rate_hz)
    # the pipeline resizes every frame to the flow size: the truth is scaled the same way
    speeds = speeds * _scale(config)
    # the paper's rule on the true speed: tau from the crossing, no lead-in, no wait for rest, no length limit
    segmenter = ThresholdSegmenter(dataclasses.replace(config.segmentation, onset_lead_samples=0,
                                                       wait_for_rest=False, max_duration_s=600.0))
    found = (segmenter.update(int(t), float(v)) for t, v in zip(stamps, speeds, strict=True))
    return stamps, speeds, [s for s in found if s is not None]


def ideal_features(features: BagFeatures, config: FrontEndConfig) -> BagFeatures | None:
    """The bag's features with the ideal front end's segments in place of the pipeline's (None without truth)."""
    ideal = _ideal(features, config)
    if ideal is None:
        return None
    return dataclasses.replace(features, segments=ideal[2])


def _scale(config: FrontEndConfig) -> float:
    """Truth pixels (of the rendered WIDTH-wide frame, io.truth) to the flow stage's pixels."""
    return config.flow.width / WIDTH


def score_bag(features: BagFeatures, config: FrontEndConfig) -> BagScore:
    segments = features.segments
    ann = features.annotations
    annotated = bool(ann) or features.path.with_name(features.path.name + ".csv").is_file()
    end_ns = int(features.stamps[-1]) if len(features.stamps) else features.origin_ns
    rest = rest_seconds(ann, features.origin_ns, end_ns) if annotated else 0.0
    false = false_segments(segments, ann) if annotated else 0
    ideal = _ideal(features, config)
    if ideal is None:
        return BagScore(features, match(segments, ann).transports, None, None, None, [], false, None, rest,
                        annotated)
    stamps, speeds, ideal_segments = ideal
    return BagScore(features, match(segments, ann).transports, match(ideal_segments, ann).transports, stamps, speeds,
                    ideal_segments, false, false_segments(ideal_segments, ann) if annotated else None, rest, annotated)


def _pct(values: Sequence[float], q: float) -> float | None:
    return float(np.quantile(np.abs(values), q)) if len(values) else None


def _summary(matches: Sequence[TransportMatch[Segment]], false: int, rest_s: float) -> dict[str, Any]:
    found = [m for m in matches if m.detected]
    starts = [m.start_error_s for m in found]
    ends = [m.end_error_s for m in found]
    n = len(matches)
    return {
        "transports": n,
        "detected": len(found),
        "detected_fraction": len(found) / n if n else None,
        "split": sum(m.pieces >= 2 for m in matches),
        "split_fraction": sum(m.pieces >= 2 for m in matches) / n if n else None,
        "merged": sum(m.merged for m in matches),
        "false_segments": false,
        "rest_minutes": rest_s / 60.0,
        "false_per_10_min": false / (rest_s / 600.0) if rest_s > 0 else None,
        "start_error_ms": {"median_abs": _ms(_pct(starts, 0.5)), "p90_abs": _ms(_pct(starts, 0.9)),
                           "median": _ms(float(np.median(starts)) if starts else None)},
        "end_error_ms": {"median_abs": _ms(_pct(ends, 0.5)), "p90_abs": _ms(_pct(ends, 0.9)),
                         "median": _ms(float(np.median(ends)) if ends else None)},
        "duration_ratio_C_NC": median_duration_ratio(matches),
        "separability": _separability(found),
    }


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else round(seconds * 1e3, 1)


def _separability(found: Sequence[TransportMatch[Segment]]) -> float | None:
    found = [m for m in found if m.annotation.label in ("C", "NC") and m.segment is not None]
    if not found:
        return None
    x = np.stack([kinematic_features(m.segment) for m in found if m.segment is not None])
    y = np.array([m.annotation.label == "C" for m in found])
    return separability(x, y, [m.annotation.subject or "?" for m in found])


def summarize(scores: Sequence[BagScore], config: FrontEndConfig) -> dict[str, Any]:
    """Pooled figures for the pipeline and, where every bag has truth, the ideal front end."""
    pipeline = [m for s in scores for m in s.pipeline]
    rest = sum(s.rest_s for s in scores)
    out: dict[str, Any] = {"bags": len(scores), "front_end": _summary(pipeline, sum(s.false_pipeline for s in scores),
                                                                      rest)}
    with_truth = [s for s in scores if s.ideal is not None]
    if with_truth and len(with_truth) == len(scores):
        ideal = [m for s in with_truth for m in (s.ideal or [])]
        out["ideal"] = _summary(ideal, sum(s.false_ideal or 0 for s in with_truth), rest)
        agreement = [speed_agreement(s.features.stamps, s.features.speeds, s.true_stamps, s.true_speeds,
                                     config.segmentation.tau)
                     for s in with_truth if s.true_stamps is not None and s.true_speeds is not None]
        out["speed_vs_truth"] = {k: _mean([a[k] for a in agreement]) for k in
                                 ("moving_r", "moving_ratio_median", "rest_median", "rest_above_tau")}
        r_fe, r_id = out["front_end"]["duration_ratio_C_NC"], out["ideal"]["duration_ratio_C_NC"]
        out["duration_ratio_vs_ideal"] = r_fe / r_id if r_fe and r_id else None
    return out


def _mean(values: Sequence[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def score_bags(bags: Sequence[Path], config: FrontEndConfig, workers: int = 2,
               progress: bool = True) -> tuple[list[BagScore], list[str]]:
    """Extract and score every bag; per-bag problems are returned as one line each, the rest still scored."""
    outcomes = extract_many(list(bags), config, workers=workers, progress=progress)
    scores, problems = [], []
    for item in outcomes:
        if item.features is None:
            problems.append(item.error or f"{item.path}: no features")
            continue
        try:
            scores.append(score_bag(item.features, config))
        except IoError as err:
            problems.append(str(err))
    return scores, problems


def plot_transports(scores: Sequence[BagScore], out: Path, count: int = 6) -> Path | None:
    """V(t) beside the true image speed for a few transports (the first `count` with truth)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    picks: list[tuple[BagScore, TransportMatch[Segment]]] = []
    for s in scores:
        if s.true_stamps is None or s.true_speeds is None:
            continue
        for m in s.pipeline:
            if len(picks) < count:
                picks.append((s, m))
    if not picks:
        return None
    cols = 2
    rows = (len(picks) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.6 * rows), squeeze=False)
    for ax, (s, m) in zip(axes.ravel(), picks, strict=False):
        a = m.annotation
        t0, t1 = a.start_ns - 700_000_000, a.end_ns + 700_000_000
        f = s.features
        keep = (f.stamps >= t0) & (f.stamps <= t1)
        ax.plot((f.stamps[keep] - a.start_ns) / 1e9, f.speeds[keep], label="V(t), pipeline", color="C0")
        assert s.true_stamps is not None and s.true_speeds is not None
        tk = (s.true_stamps >= t0) & (s.true_stamps <= t1)
        ax.plot((s.true_stamps[tk] - a.start_ns) / 1e9, s.true_speeds[tk], label="true image speed", color="C1")
        ax.axvspan(0, (a.end_ns - a.start_ns) / 1e9, color="0.9", label=f"annotated transport ({a.label})")
        if m.segment is not None:
            ax.axvline((m.segment.start_ns - a.start_ns) / 1e9, color="C2", ls="--", label="segment bounds")
            ax.axvline((m.segment.end_ns - a.start_ns) / 1e9, color="C2", ls="--")
        ax.set_title(f"{s.name}, transport at {(a.start_ns - f.origin_ns) / 1e9:.1f} s", fontsize=9)
        ax.set_xlabel("s from annotated start")
        ax.set_ylabel("px/s")
    axes.ravel()[0].legend(fontsize=7, loc="upper right")
    for ax in axes.ravel()[len(picks):]:
        ax.axis("off")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def format_summary(summary: dict[str, Any], label: str) -> str:
    """A small Markdown table: the front end beside the ideal one."""
    cols = [("front end (" + label + ")", summary["front_end"])]
    if "ideal" in summary:
        cols.append(("ideal (true image speed)", summary["ideal"]))

    def cell(d: dict[str, Any], key: str) -> str:
        if key == "detected":
            return f"{d['detected']} / {d['transports']}"
        if key in ("start", "end"):
            e = d[f"{key}_error_ms"]
            return "–" if e["median_abs"] is None else f"{e['median_abs']:.0f} / {e['p90_abs']:.0f} ms"
        v = d.get(key)
        if v is None:
            return "–"
        if key == "false_per_10_min":
            return f"{v:.2f} ({d['false_segments']})"
        if key in ("separability",):
            return f"{100 * v:.1f} %"
        if key == "duration_ratio_C_NC":
            return f"{v:.3f}"
        return str(v)

    rows = [("transports detected", "detected"), ("split", "split"), ("merged", "merged"),
            ("false segments / 10 min rest", "false_per_10_min"), ("start error median / p90", "start"),
            ("end error median / p90", "end"), ("MD ratio C / NC", "duration_ratio_C_NC"),
            ("C/NC separability (LOSO logistic)", "separability")]
    lines = ["| | " + " | ".join(c for c, _ in cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for title, key in rows:
        lines.append(f"| {title} | " + " | ".join(cell(d, key) for _, d in cols) + " |")
    return "\n".join(lines)
