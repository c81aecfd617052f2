"""Offline evaluation: the stage code directly on the bags' frames, in parallel, then the classifier.

Besides the final labels: the provisional labels the graph would publish on carefulness/early_labels
(the same early-recognition stages over the bag's V(t)), and each segment's labels from prefixes of it
(the early-recognition table of the results).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.baseline import Baseline
from carefulness_ros.core.early import EarlyConfig, EarlyLabel, early_events
from carefulness_ros.core.front_end import FrontEndConfig
from carefulness_ros.core.segmentation import STAMP_TOLERANCE_S, Segment
from carefulness_ros.eval.results import EARLY_FRACTIONS, EARLY_TIMES_S, LabelledSegment, PrefixLabels
from carefulness_ros.io.extract import BagFeatures, ExtractOutcome, Interrupted, extract_many

if TYPE_CHECKING:
    from carefulness_ros.ml.infer import CarefulnessClassifier


@dataclass
class BagOutcome:
    """One bag's labelled segments, or why it could not be read."""

    path: Path
    segments: list[LabelledSegment] = field(default_factory=list)
    annotations: list[Annotation] = field(default_factory=list)
    origin_ns: int = 0
    features: BagFeatures | None = None
    error: str = ""
    summary: str = ""
    partial: bool = False
    notes: list[str] = field(default_factory=list)  # how the bag was read (stamps chosen, empty topics)
    provisional: list[EarlyLabel] = field(default_factory=list)  # what carefulness/early_labels carries


def label_features(features: BagFeatures, classifier: CarefulnessClassifier) -> list[LabelledSegment]:
    """Classify every segment of a bag, in order, as the classifier node does (ml.stream: with the person's
    baseline for a model that reads one); recognition time = the stamp time from the movement's end to the
    frame that released it (segmentation.end_hold_samples, follow_span_s) + stage time on that frame +
    inference."""
    from carefulness_ros.ml.stream import StreamClassifier  # torch: only when labelling

    stream = StreamClassifier(classifier)
    out = []
    for segment, stage_ms in zip(features.segments, features.processing_ms, strict=True):
        t0 = time.perf_counter()
        prediction, baseline = stream.final(segment)
        infer_ms = (time.perf_counter() - t0) * 1e3
        wait_ms = max(0, (segment.ended_by_ns or segment.end_ns) - segment.end_ns) / 1e6
        out.append(LabelledSegment(str(features.path), segment.start_ns, segment.end_ns, prediction.label,
                                   prediction.p_careful, wait_ms + stage_ms + infer_ms, segment.speeds,
                                   prefix_labels(segment, features.stamps, prediction.label, classifier, baseline)))
    return out


def prefix_labels(segment: Segment, stamps: np.ndarray, final: str, classifier: CarefulnessClassifier,
                  baseline: Baseline | None = None) -> PrefixLabels:
    """Labels from the samples seen by each time since onset and each fraction of the movement."""
    n = len(segment.speeds)

    def label(count: int) -> str:
        return final if count >= n else classifier.predict(segment.speeds[:count], baseline).label

    first = int(np.searchsorted(stamps, segment.start_ns, side="left"))
    seen = [int(np.searchsorted(stamps, segment.start_ns + round((t + STAMP_TOLERANCE_S) * 1e9), side="right"))
            - first for t in EARLY_TIMES_S]
    return PrefixLabels(tuple(label(max(1, c)) for c in seen), tuple(c < n for c in seen),
                        tuple(label(max(1, round(f * n))) for f in EARLY_FRACTIONS))


def provisional_labels(features: BagFeatures, classifier: CarefulnessClassifier,
                       config: FrontEndConfig | None = None, early: EarlyConfig | None = None) -> list[EarlyLabel]:
    """The provisional series the node graph publishes on this bag: the same stages over its V(t) samples."""

    from carefulness_ros.ml.stream import early_labels  # torch: only when labelling

    segmentation = (config or FrontEndConfig()).segmentation
    return early_labels(early_events(features.stamps, features.speeds, segmentation, early,
                                     features.every_blob_speeds), classifier)


def provisional_json(outcomes: Sequence[BagOutcome]) -> list[dict[str, object]]:
    """The `provisional` list of the results: every provisional and cancelled label, bag by bag."""
    return [{"bag": str(o.path), "start_s": round((x.start_ns - o.origin_ns) / 1e9, 4),
             "elapsed_s": round(x.elapsed_s, 4), "status": "cancelled" if x.cancelled else "provisional",
             "label": x.label, "p_careful": round(x.p_careful, 4)} for o in outcomes for x in o.provisional]


def evaluate_offline(bags: Sequence[Path], classifier: CarefulnessClassifier, config: FrontEndConfig | None = None,
                     topic: str | None = None, annotations: Sequence[Path] | None = None, workers: int = 2,
                     progress: bool = True) -> list[BagOutcome]:
    try:
        extracted = extract_many(list(bags), config, topic, list(annotations) if annotations else None, workers,
                                 progress=progress, desc="evaluate")
    except Interrupted as stop:
        raise Interrupted([_outcome(item, classifier, config) for item in stop.partial]) from None
    return [_outcome(item, classifier, config) for item in extracted]


def _outcome(item: ExtractOutcome, classifier: CarefulnessClassifier,
             config: FrontEndConfig | None = None) -> BagOutcome:
    """Labelled segments (and provisional labels) of one extracted bag, or its error."""
    if item.features is None:
        return BagOutcome(item.path, error=item.error, partial=True)
    f = item.features
    return BagOutcome(item.path, label_features(f, classifier), f.annotations, f.origin_ns, f,
                      summary=f.report.summary(), partial=f.report.partial, notes=f.report.notes,
                      provisional=provisional_labels(f, classifier, config))
