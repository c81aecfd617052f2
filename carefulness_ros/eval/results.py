"""Labelled segments + ground truth → the paper's numbers, overall and per scenario and subject.

JSON schema (schema "carefulness_ros.evaluation/1"); every group (overall, per_scenario[name],
per_subject[name]) has the same fields:
  transports.total / .detected            annotated transports; those covered >= 50% by one segment
  classifier_invocations                  segments classified
  classification.accuracy/f1/precision/recall   NC is the positive class (as the paper), null if undefined
  classification.confusion                {"C": {"C": n, "NC": n}, "NC": {"C": n, "NC": n}}, rows = truth
  classification.per_class                {"C": {...}, "NC": {...}} precision/recall/f1 with that class positive
  recognition_time_ms.median / .mad       median and median absolute deviation
  other_movements.detected / .nc_fraction segments matching no transport, and the share labelled NC
  calibration.ece / .n / .bins[{lo, hi, count, confidence, accuracy}]   reliability of p_careful on the
                                          detected transports: 10 equal bins of p_careful, confidence = mean
                                          p_careful in the bin, accuracy = fraction truly careful; ECE =
                                          count-weighted mean |confidence - accuracy|
  kinematics.MD / .AD_MD                  per class medians, quartiles, n, and the rank-test p-value
  early_recognition.by_time_since_onset_s["0.5"|"0.75"|"1"|"1.5"] / .by_fraction_seen["0.25"|...|"1"]
                                          accuracy on detected transports of the label from the V(t) seen
                                          so far (the final label once the movement has ended), n,
                                          of_final (accuracy / final accuracy); by time also still_moving
                                          and accuracy_still_moving (those not yet ended)
plus, at the top level: partial (bool), bags (per-bag read reports), segments (list of
{bag, start_s, end_s, label, p_careful, matched, truth, subject, scenario, recognition_time_ms}),
provisional (list of {bag, start_s, elapsed_s, status, label, p_careful}: carefulness/early_labels).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.evaluation import Confusion, median_mad
from carefulness_ros.core.matching import match
from carefulness_ros.core.segmentation import asymmetry
from carefulness_ros.ml.calibration import reliability

SCHEMA = "carefulness_ros.evaluation/1"
EARLY_TIMES_S = (0.5, 0.75, 1.0, 1.5)  # time since onset at which early recognition is scored
EARLY_FRACTIONS = (0.25, 0.5, 0.75, 1.0)  # fraction of the movement's samples seen


@dataclass(frozen=True)
class PrefixLabels:
    """Labels of a segment from the V(t) seen up to each of EARLY_TIMES_S and EARLY_FRACTIONS."""

    by_time: tuple[str, ...]  # the final label once the movement had ended
    still_moving: tuple[bool, ...]  # per EARLY_TIMES_S: the movement was still under way
    by_fraction: tuple[str, ...]


@dataclass(frozen=True)
class LabelledSegment:
    bag: str
    start_ns: int
    end_ns: int
    label: str
    p_careful: float
    recognition_ms: float
    speeds: np.ndarray
    prefixes: PrefixLabels | None = None  # offline evaluation only


@dataclass(frozen=True)
class ScoredSegment:
    segment: LabelledSegment
    origin_ns: int
    transport: Annotation | None
    subject: str
    scenario: str

    @property
    def md(self) -> float:
        return (self.segment.end_ns - self.segment.start_ns) / 1e9

    @property
    def ad_md(self) -> float:
        return asymmetry(self.segment.speeds)

    def as_json(self) -> dict[str, object]:
        return {"bag": self.segment.bag, "start_s": round((self.segment.start_ns - self.origin_ns) / 1e9, 4),
                "end_s": round((self.segment.end_ns - self.origin_ns) / 1e9, 4), "label": self.segment.label,
                "p_careful": round(self.segment.p_careful, 4), "matched": self.transport is not None,
                "truth": self.transport.label if self.transport else None, "subject": self.subject,
                "scenario": self.scenario, "recognition_time_ms": round(self.segment.recognition_ms, 3)}


def score_bag(segments: Sequence[LabelledSegment], annotations: Sequence[Annotation], origin_ns: int
              ) -> tuple[list[ScoredSegment], list[Annotation]]:
    """Match a bag's segments to its transports; returns scored segments and the bag's transports."""
    matching = match(segments, annotations)
    scored = []
    for i, seg in enumerate(segments):
        ti = matching.segment_to_transport[i]
        near = annotations[ti] if ti is not None else _nearest(annotations, seg)
        scored.append(ScoredSegment(seg, origin_ns, annotations[ti] if ti is not None else None,
                                    near.subject if near else "", near.scenario if near else ""))
    return scored, [a for a in annotations if a.is_transport]


def _nearest(annotations: Sequence[Annotation], seg: LabelledSegment) -> Annotation | None:
    if not annotations:
        return None
    mid = (seg.start_ns + seg.end_ns) // 2
    return min(annotations, key=lambda a: abs((a.start_ns + a.end_ns) // 2 - mid))


def _rank_p(a: Sequence[float], b: Sequence[float]) -> float | None:
    if len(a) < 3 or len(b) < 3:
        return None
    from scipy.stats import mannwhitneyu
    return float(mannwhitneyu(a, b, alternative="two-sided").pvalue)


def _describe(values: Sequence[float]) -> dict[str, float | int | None]:
    if not values:
        return {"n": 0, "median": None, "q1": None, "q3": None}
    q1, med, q3 = np.percentile(values, [25, 50, 75])
    return {"n": len(values), "median": round(float(med), 4), "q1": round(float(q1), 4), "q3": round(float(q3), 4)}


def _early_table(matched: Sequence[ScoredSegment], final_accuracy: float | None) -> dict[str, object]:
    """Accuracy of what was known at each time since onset and each fraction of the movement seen."""
    rows = [s for s in matched if s.segment.prefixes is not None and s.transport is not None]
    truth = [s.transport.label for s in rows if s.transport is not None]

    def score(labels: Sequence[str], moving: Sequence[bool] | None = None) -> dict[str, object]:
        correct = [lab == t for lab, t in zip(labels, truth, strict=True)]
        acc = sum(correct) / len(correct) if correct else None
        out: dict[str, object] = {"n": len(correct), "accuracy": None if acc is None else round(acc, 4),
                                  "of_final": round(acc / final_accuracy, 4)
                                  if acc is not None and final_accuracy else None}
        if moving is not None:
            still = [c for c, m in zip(correct, moving, strict=True) if m]
            out["still_moving"] = len(still)
            out["accuracy_still_moving"] = round(sum(still) / len(still), 4) if still else None
        return out

    p = [s.segment.prefixes for s in rows if s.segment.prefixes is not None]
    return {"by_time_since_onset_s": {f"{t:g}": score([x.by_time[i] for x in p], [x.still_moving[i] for x in p])
                                      for i, t in enumerate(EARLY_TIMES_S)},
            "by_fraction_seen": {f"{f:g}": score([x.by_fraction[i] for x in p]) for i, f in enumerate(EARLY_FRACTIONS)}}


def summarize(scored: Iterable[ScoredSegment], transports: Iterable[Annotation],
              annotated: bool = True) -> dict[str, object]:
    scored, transports = list(scored), list(transports)
    matched = [s for s in scored if s.transport is not None]
    others = [s for s in scored if s.transport is None]
    med, mad = median_mad([s.segment.recognition_ms for s in scored])
    out: dict[str, object] = {
        "classifier_invocations": len(scored),
        "recognition_time_ms": {"median": None if med is None else round(med, 3),
                                "mad": None if mad is None else round(mad, 3)},
        "labels": {lab: sum(s.segment.label == lab for s in scored) for lab in ("C", "NC")},
    }
    if not annotated:
        return out
    confusion = Confusion.from_pairs([s.transport.label for s in matched if s.transport],
                                     [s.segment.label for s in matched])
    scores = confusion.scores("NC")
    by_class = {lab: [s for s in matched if s.transport and s.transport.label == lab] for lab in ("C", "NC")}
    md = {lab: [s.md for s in v] for lab, v in by_class.items()}
    ad = {lab: [s.ad_md for s in v] for lab, v in by_class.items()}
    out.update({
        "transports": {"total": len(transports), "detected": len(matched)},
        "classification": {**{k: None if v is None else round(v, 4) for k, v in scores.items()},
                           "confusion": confusion.as_dict(),
                           "per_class": {lab: {k: None if v is None else round(v, 4)
                                               for k, v in confusion.scores(lab).items() if k != "accuracy"}
                                         for lab in ("C", "NC")}},
        "early_recognition": _early_table(matched, scores["accuracy"]),
        "calibration": reliability([s.segment.p_careful for s in matched],
                                   [s.transport is not None and s.transport.label == "C" for s in matched]),
        "other_movements": {"detected": len(others),
                            "nc_fraction": round(sum(s.segment.label == "NC" for s in others) / len(others), 4)
                            if others else None},
        "kinematics": {"MD": {"C": _describe(md["C"]), "NC": _describe(md["NC"]),
                              "p_value": _rank_p(md["C"], md["NC"])},
                       "AD_MD": {"C": _describe(ad["C"]), "NC": _describe(ad["NC"]),
                                 "p_value": _rank_p(ad["C"], ad["NC"])},
                       "test": "Mann-Whitney U (Wilcoxon rank-sum), two-sided"},
    })
    return out


def build_results(per_bag: Sequence[tuple[list[ScoredSegment], list[Annotation]]], annotated: bool
                  ) -> dict[str, object]:
    scored = [s for segs, _ in per_bag for s in segs]
    transports = [t for _, ts in per_bag for t in ts]
    groups: dict[str, dict[str, tuple[list[ScoredSegment], list[Annotation]]]] = {
        "per_scenario": defaultdict(lambda: ([], [])), "per_subject": defaultdict(lambda: ([], []))}
    for s in scored:
        groups["per_scenario"][s.scenario or "unknown"][0].append(s)
        groups["per_subject"][s.subject or "unknown"][0].append(s)
    for t in transports:
        groups["per_scenario"][t.scenario or "unknown"][1].append(t)
        groups["per_subject"][t.subject or "unknown"][1].append(t)
    result: dict[str, object] = {"schema": SCHEMA, "annotated": annotated, **summarize(scored, transports, annotated)}
    if annotated:
        for key, table in groups.items():
            result[key] = {name: summarize(segs, trs) for name, (segs, trs) in sorted(table.items())}
    result["segments"] = [s.as_json() for s in scored]
    return result
