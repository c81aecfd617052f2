"""One camera stream's labels: the classifier, with the person's running baseline for a model that reads one.

The classifier node and offline evaluation both label a stream through `StreamClassifier`, so a movement's
label depends on the same earlier movements in both: its final label and its provisional ones are computed
with the baseline of the movements that ended before it started (core.baseline), and every final movement
joins the baseline after its label. For a model without a baseline (the paper's V(t) only, or the absolute
inputs) it is the plain classifier. Its provisional labels go through core.early's EarlyLabeller, which ends
every provisional series; `early_labels` is what the node publishes on carefulness/early_labels for a bag's
early-recognition events.
"""

from __future__ import annotations

import numpy as np

from carefulness_ros.core.baseline import Baseline, MovementBaseline
from carefulness_ros.core.early import Cancellation, EarlyEvent, EarlyLabel, EarlyLabeller, FinalSegment, Prefix
from carefulness_ros.core.segmentation import Segment
from carefulness_ros.ml.infer import CarefulnessClassifier, Prediction


class StreamClassifier:
    """Final and provisional labels of one stream's movements, in the order they come."""

    def __init__(self, classifier: CarefulnessClassifier) -> None:
        self.classifier = classifier
        model = classifier.baseline
        self._stage: MovementBaseline | None = model.stage() if model is not None else None
        self._open_start_ns = 0  # the movement whose prefix is being labelled
        self._early = EarlyLabeller(self._predict_open)

    @property
    def reads_baseline(self) -> bool:
        return self._stage is not None

    def baseline_at(self, start_ns: int) -> Baseline | None:
        """The baseline a movement that started at start_ns is classified with (None: the model reads none)."""
        return self._stage.at(start_ns) if self._stage is not None else None

    def final(self, segment: Segment) -> tuple[Prediction, Baseline | None]:
        """The final label of a finished movement, which then joins the baseline."""
        baseline = self.baseline_at(segment.start_ns)
        prediction = self.classifier.predict(segment.speeds, baseline)
        self.observe(segment)
        return prediction, baseline

    def on_prefix(self, prefix: Prefix) -> list[EarlyLabel]:
        """The provisional label of a movement still under way, from its samples so far and the baseline at its
        start (after the cancellation of a series a lost notice left open)."""
        self._open_start_ns = prefix.start_ns
        return self._early.on_prefix(prefix)

    def on_cancellation(self, cancellation: Cancellation) -> list[EarlyLabel]:
        return self._early.on_cancellation(cancellation)

    def on_final(self, segment: Segment) -> list[EarlyLabel]:
        """The final label of `segment` was published: its provisional series has ended."""
        return self._early.on_final(segment.start_ns, segment.ended_by_ns or segment.end_ns)

    def _predict_open(self, speeds: np.ndarray) -> tuple[str, float]:
        prediction = self.classifier.predict(speeds, self.baseline_at(self._open_start_ns))
        return prediction.label, prediction.p_careful

    def observe(self, segment: Segment) -> None:
        if self._stage is not None:
            self._stage.observe(segment.start_ns, segment.end_ns, segment.speeds)

    def reset(self) -> None:
        """Start the baseline over from the model's prior (a new person or scene)."""
        if self._stage is not None:
            self._stage.reset()

    def counters(self) -> dict[str, int]:
        """For diagnostics: the movements the baseline rests on now and how often it started over by itself."""
        if self._stage is None:
            return {}
        return {"baseline_movements": self._stage.window_size, "baseline_resets": self._stage.resets}


def early_labels(events: list[EarlyEvent | FinalSegment], classifier: CarefulnessClassifier) -> list[EarlyLabel]:
    """What the classifier node publishes on carefulness/early_labels for these events (core.early.early_events):
    each final segment joins the baseline where the node would label it."""
    stream = StreamClassifier(classifier)
    out: list[EarlyLabel] = []
    for event in events:
        if isinstance(event, Prefix):
            out += stream.on_prefix(event)
        elif isinstance(event, Cancellation):
            out += stream.on_cancellation(event)
        else:
            stream.observe(event.segment)
            out += stream.on_final(event.segment)
    return out
