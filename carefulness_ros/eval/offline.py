"""Offline evaluation: the stage code directly on the bags' frames, in parallel, then the classifier."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.pipeline import PipelineConfig
from carefulness_ros.eval.results import LabelledSegment
from carefulness_ros.io.extract import BagFeatures, ExtractOutcome, Interrupted, extract_many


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


def label_features(features: BagFeatures, classifier: object) -> list[LabelledSegment]:
    """Classify every segment of a bag; recognition time = stage time on the ending frame + inference."""
    out = []
    for segment, stage_ms in zip(features.segments, features.processing_ms, strict=True):
        t0 = time.perf_counter()
        prediction = classifier.predict(segment.speeds)  # type: ignore[attr-defined]
        infer_ms = (time.perf_counter() - t0) * 1e3
        out.append(LabelledSegment(str(features.path), segment.start_ns, segment.end_ns, prediction.label,
                                   prediction.p_careful, stage_ms + infer_ms, segment.speeds))
    return out


def evaluate_offline(bags: Sequence[Path], classifier: object, config: PipelineConfig | None = None,
                     topic: str | None = None, annotations: Sequence[Path] | None = None, workers: int = 2,
                     progress: bool = True) -> list[BagOutcome]:
    try:
        extracted = extract_many(list(bags), config, topic, list(annotations) if annotations else None, workers,
                                 progress=progress, desc="evaluate")
    except Interrupted as stop:
        raise Interrupted([_outcome(item, classifier) for item in stop.partial]) from None
    return [_outcome(item, classifier) for item in extracted]


def _outcome(item: ExtractOutcome, classifier: object) -> BagOutcome:
    """Labelled segments of one extracted bag, or its error."""
    if item.features is None:
        return BagOutcome(item.path, error=item.error, partial=True)
    f = item.features
    return BagOutcome(item.path, label_features(f, classifier), f.annotations, f.origin_ns, f,
                      summary=f.report.summary(), partial=f.report.partial, notes=f.report.notes)
