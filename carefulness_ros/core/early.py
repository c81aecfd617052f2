"""Early recognition: when the movement under way is classified, and how each provisional series ends.

Two small stages, so the live graph and offline evaluation decide the same things from the same stamps:

- `EarlyRecognition` runs beside the segmenter (segmentation node, offline replay of V(t)). After every
  sample it looks at the open movement and says *classify this prefix now* (`Prefix`: every `period_s` of
  stamp time once `min_elapsed_s` of movement has passed) or *that movement is gone* (`Cancellation`: it was
  aborted by a gap, a reset, a backwards jump, too short or too long, so no final label will come).
- `EarlyLabeller` runs beside the classifier. It turns prefixes into provisional labels with the predictor
  it is given and makes sure every provisional series ends: with the final label of its movement, or with
  one cancelled label (also when a restart upstream made a notice go missing and a newer movement appears).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from carefulness_ros.core.config import field, validate
from carefulness_ros.core.flow import NS_PER_S
from carefulness_ros.core.segmentation import (
    STAMP_TOLERANCE_S,
    OpenSegment,
    Segment,
    SegmentationConfig,
    Segmenter,
    asymmetry,
    readable_speed,
)

ANY_SERIES = 0  # Cancellation.start_ns of a restarted stage: whatever its predecessor had open is gone


@dataclass(frozen=True)
class EarlyConfig:
    """When provisional labels are produced while a movement is under way."""

    period_s: float = field(0.2, "Stamp time between two provisional labels of one movement [s]", 0.01, 10.0)
    min_elapsed_s: float = field(0.5, "Movement time before the first provisional label [s]", 0.0, 60.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Prefix:
    """Classify the movement that started at start_ns, as seen up to the sample stamped stamp_ns."""

    start_ns: int
    stamp_ns: int
    speeds: np.ndarray  # float32, px/s, from the start up to stamp_ns

    @property
    def elapsed_s(self) -> float:
        return (self.stamp_ns - self.start_ns) / NS_PER_S


@dataclass(frozen=True)
class Cancellation:
    """The movement that started at start_ns (ANY_SERIES: any) was aborted; the sample at stamp_ns showed it."""

    start_ns: int
    stamp_ns: int


EarlyEvent = Prefix | Cancellation


class EarlyRecognition:
    """Segmenter's open movement after each sample in; prefixes to classify and cancellations out."""

    def __init__(self, config: EarlyConfig | None = None, announce_restart: bool = True) -> None:
        self.config = config or EarlyConfig()
        self._announce = announce_restart  # the first sample tells downstream a new stage has started
        self._start: int | None = None  # the open movement followed
        self._next_tick = 0  # index of its next provisional label (tick k is due at min_elapsed + k * period)
        self._announced = 0  # provisional labels asked for it

    def update(self, stamp_ns: int, open_segment: OpenSegment | None, ended: Segment | None) -> list[EarlyEvent]:
        """Feed the segmenter's state after the sample at stamp_ns and the segment that sample ended (if any)."""
        events: list[EarlyEvent] = []
        if self._announce:
            self._announce = False
            events.append(Cancellation(ANY_SERIES, stamp_ns))
        start = open_segment.start_ns if open_segment is not None else None
        if self._start is not None and start != self._start:
            finished = ended is not None and ended.start_ns == self._start
            if self._announced and not finished:
                events.append(Cancellation(self._start, stamp_ns))
            self._start = None
        if open_segment is None:
            return events
        if start != self._start:
            self._start, self._next_tick, self._announced = start, 0, 0
        c = self.config
        due = c.min_elapsed_s + self._next_tick * c.period_s
        elapsed = open_segment.elapsed_s
        if elapsed >= due - STAMP_TOLERANCE_S:
            events.append(Prefix(open_segment.start_ns, open_segment.last_ns, open_segment.speeds()))
            self._announced += 1
            # ticks missed in a sampling hole are skipped, not caught up: the grid stays anchored at the start
            self._next_tick = math.floor((elapsed - c.min_elapsed_s + STAMP_TOLERANCE_S) / c.period_s) + 1
        return events

    def reset(self) -> None:
        """Forget the followed movement (the segmenter was reset too); the next sample announces a restart."""
        self._start = None
        self._announce = True


@dataclass(frozen=True)
class EarlyLabel:
    """A provisional label (label "C"/"NC") or the cancellation of a series (label None)."""

    start_ns: int
    stamp_ns: int
    label: str | None
    p_careful: float
    asymmetry: float = 0.0

    @property
    def cancelled(self) -> bool:
        return self.label is None

    @property
    def elapsed_s(self) -> float:
        return max(0, self.stamp_ns - self.start_ns) / NS_PER_S  # a backwards jump of the stamps reads as 0


Predict = Callable[[np.ndarray], tuple[str, float]]  # V(t) prefix -> ("C" or "NC", p_careful)


class EarlyLabeller:
    """Prefixes, cancellations and final labels in; provisional and cancelled labels out, no series left open."""

    def __init__(self, predict: Predict) -> None:
        self._predict = predict
        self.open_start_ns: int | None = None  # the series a subscriber has seen and that has not ended
        self._finished_ns: int | None = None  # start of the movement whose final label came last

    def on_prefix(self, prefix: Prefix) -> list[EarlyLabel]:
        if prefix.start_ns == self._finished_ns:
            return []  # overtaken by its own final label (two topics, no order between them): nothing to add
        out = self._supersede(prefix.start_ns, prefix.stamp_ns)
        label, p_careful = self._predict(prefix.speeds)
        out.append(EarlyLabel(prefix.start_ns, prefix.stamp_ns, label, p_careful, asymmetry(prefix.speeds)))
        self.open_start_ns = prefix.start_ns
        return out

    def on_cancellation(self, cancellation: Cancellation) -> list[EarlyLabel]:
        start = self.open_start_ns
        if start is None or cancellation.start_ns not in (ANY_SERIES, start):
            return []
        self.open_start_ns = None
        return [EarlyLabel(start, cancellation.stamp_ns, None, 0.5)]

    def on_final(self, start_ns: int, stamp_ns: int) -> list[EarlyLabel]:
        """The final label of the movement that started at start_ns was published: its series has ended."""
        out = self._supersede(start_ns, stamp_ns)
        self.open_start_ns = None
        self._finished_ns = start_ns
        return out

    def _supersede(self, start_ns: int, stamp_ns: int) -> list[EarlyLabel]:
        """A newer movement while another series is open: its cancellation notice was lost (a restart)."""
        start = self.open_start_ns
        if start is None or start == start_ns:
            return []
        self.open_start_ns = None
        return [EarlyLabel(start, stamp_ns, None, 0.5)]


@dataclass(frozen=True)
class FinalSegment:
    """A finished segment in the order of the early events (what the classifier's final path receives)."""

    segment: Segment


def early_events(stamps: np.ndarray, speeds: np.ndarray, segmentation: SegmentationConfig | None = None,
                 early: EarlyConfig | None = None,
                 speeds_all: np.ndarray | None = None) -> list[EarlyEvent | FinalSegment]:
    """What the segmentation node publishes for this V(t) series (and every blob's, for follow_fallback), in
    order: finals, prefixes, cancellations."""
    segmenter = Segmenter(segmentation)
    stage = EarlyRecognition(early)
    out: list[EarlyEvent | FinalSegment] = []
    every = speeds if speeds_all is None else speeds_all
    for stamp, raw, raw_all in zip(stamps.tolist(), speeds.tolist(), every.tolist(), strict=True):
        segment = segmenter.update(int(stamp), readable_speed(raw), readable_speed(raw_all))
        if segment is not None:
            out.append(FinalSegment(segment))
        out += stage.update(int(stamp), segmenter.open_segment, segment)
    return out


def early_labels(events: list[EarlyEvent | FinalSegment], predict: Predict) -> list[EarlyLabel]:
    """What the classifier node publishes on carefulness/early_labels for these events."""
    labeller = EarlyLabeller(predict)
    out: list[EarlyLabel] = []
    for event in events:
        if isinstance(event, Prefix):
            out += labeller.on_prefix(event)
        elif isinstance(event, Cancellation):
            out += labeller.on_cancellation(event)
        else:
            out += labeller.on_final(event.segment.start_ns, event.segment.ended_by_ns or event.segment.end_ns)
    return out
