"""Segmentation stage: threshold V(t) at tau into movements; drop those under 1 s (paper Sec. 2).

`ThresholdSegmenter` is the paper's rule on one series. Where the velocity stage follows the hand
(region.follow_radius), each sample also carries V(t) over every moving blob; `Segmenter` runs one
ThresholdSegmenter on each series and combines them: follow_fallback keeps the every-blob movements that no
followed movement overlaps, and follow_span_s gives a followed movement the span of every blob's movement around it.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np

from carefulness_ros.core.config import field, validate
from carefulness_ros.core.flow import NS_PER_S

STAMP_TOLERANCE_S = 1e-3  # 15 samples of a 15 Hz camera are "1 s" even when stamps round down
FOLLOWED_SPANS = 16  # follow_fallback checks a movement against this many of the latest followed ones


def readable_speed(raw: float) -> float:
    """A velocity sample's speed as the segmentation stage reads it: NaN, infinite or negative is rest."""
    return raw if math.isfinite(raw) and raw >= 0 else 0.0


@dataclass(frozen=True)
class SegmentationConfig:
    """Threshold segmentation; the defaults are the paper's, plus guards against broken streams."""

    tau: float = field(5.25, "A movement starts when V(t) rises above tau and ends when it falls below [px/s]",
                       0.0, 10000.0)
    min_duration_s: float = field(1.0, "Movements shorter than this are discarded [s]", 0.0, 60.0)
    end_hold_samples: int = field(1, "Consecutive samples below tau that end a movement; 1 is the paper's rule, "
                                  "each extra sample adds one sample period of latency [samples]", 1, 30)
    max_gap_s: float = field(0.5, "A gap between samples longer than this aborts an open movement [s]",
                             0.05, 60.0)
    max_duration_s: float = field(20.0, "An open movement longer than this is dropped, and the stage waits for "
                                  "V(t) to fall below tau [s]", 1.0, 600.0)
    sample_period_s: float = field(1.0 / 15.0, "Nominal period of the V(t) series: 1 / flow.feature_rate_hz [s]",
                                   0.001, 1.0)
    onset_lead_samples: int = field(
        1, "Rest samples just before V(t) rises above tau that count as the movement's first samples, because "
        "the flow sees a movement a little after it began; 0 is the paper's rule [samples]", 0, 15)
    wait_for_rest: bool = field(True, "After a start, reset or gap, ignore a movement already under way until "
                                "V(t) has fallen below tau once, so a restarted stage never emits half a movement")
    follow_fallback: bool = field(
        True, "With region.follow_radius: also keep the movements of V(t) over every moving blob that no followed "
        "movement overlaps, so a movement that begins away from the followed hand is not lost (final label only)")
    follow_span_s: float = field(
        1.0, "With region.follow_radius: widen a followed movement to where V(t) over every blob rose and fell, "
        "by at most this much at each end; the final label waits up to this long; 0 turns it off [s]",
        0.0, 10.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Segment:
    """A movement: its V(t) samples from its onset (the lead-in, then the first above tau) up to the frame that
    ended it."""

    start_ns: int
    end_ns: int  # stamp of the first sample below tau (the frame that ended it)
    speeds: np.ndarray  # float32, px/s
    sample_period_s: float
    sequence: int
    ended_by_ns: int = 0  # stamp of the frame that confirmed the end (== end_ns unless end_hold_samples > 1)

    @property
    def duration_s(self) -> float:
        """Movement duration MD [s]."""
        return (self.end_ns - self.start_ns) / NS_PER_S

    @property
    def asymmetry(self) -> float:
        """AD/MD: index of the velocity peak over the number of samples (paper Eq. 2)."""
        return asymmetry(self.speeds)


def asymmetry(speeds: np.ndarray) -> float:
    """AD/MD of a velocity profile (paper Eq. 2)."""
    return float(np.argmax(speeds)) / len(speeds) if len(speeds) else 0.0


@dataclass
class SegmentationCounters:
    samples: int = 0
    segments: int = 0
    too_short: int = 0
    gap_aborted: int = 0
    too_long: int = 0
    fallback_segments: int = 0  # follow_fallback: movements of every blob's V(t) that no followed one overlapped
    span_starts: int = 0  # follow_span_s: followed movements started earlier, where every blob's V(t) rose
    span_ends: int = 0  # follow_span_s: followed movements ended later, where every blob's V(t) fell
    backwards_resets: int = 0
    duplicate_stamps: int = 0


@dataclass(frozen=True)
class OpenSegment:
    """Read-only view of the movement under way: its start, its newest sample and the samples so far."""

    start_ns: int
    last_ns: int
    _speeds: list[float]
    _count: int

    @property
    def elapsed_s(self) -> float:
        return (self.last_ns - self.start_ns) / NS_PER_S

    def speeds(self) -> np.ndarray:
        """V(t) from the start up to the newest sample (float32; copied, the stage keeps its own)."""
        return np.asarray(self._speeds[: self._count], dtype=np.float32)


@dataclass
class _Open:
    start_ns: int  # the first sample kept: onset_lead_samples before the crossing of tau when there were such
    crossed_ns: int  # the first sample above tau
    stamps: list[int] = dc_field(default_factory=list)
    speeds: list[float] = dc_field(default_factory=list)
    below: int = 0  # consecutive samples below tau at the tail
    first_below_ns: int = 0


@dataclass
class _Tail:
    """follow_span_s: a followed movement that has ended while every blob's V(t) is still above tau."""

    segment: Segment
    stamps: list[int] = dc_field(default_factory=list)  # every blob's samples from the followed end on
    speeds: list[float] = dc_field(default_factory=list)
    below: int = 0  # consecutive samples of every blob's V(t) below tau at the tail
    first_below_ns: int = 0


class ThresholdSegmenter:
    """The paper's rule on one V(t) series: samples in, finished movements of at least min_duration_s out."""

    def __init__(self, config: SegmentationConfig | None = None, counters: SegmentationCounters | None = None) -> None:
        self.config = config or SegmentationConfig()
        self.counters = counters if counters is not None else SegmentationCounters()
        self.open: _Open | None = None  # the movement under way
        self.last_ns: int | None = None  # stamp of the latest sample
        self.opened_from_rest = False  # the latest sample opened a movement after rest
        self._suppressed = self.config.wait_for_rest  # until V falls below tau
        self._sequence = 0
        # the rest samples since the last segment, reset or gap: the lead-in of the next movement
        self._rest: deque[tuple[int, float]] = deque(maxlen=max(1, self.config.onset_lead_samples))

    def update(self, stamp_ns: int, speed: float, speed_all: float | None = None) -> Segment | None:
        """Feed one sample (speed_all is read by Segmenter only); returns a segment when this sample ends a
        long-enough movement."""
        c = self.config
        self.opened_from_rest = False
        self.counters.samples += 1
        last, self.last_ns = self.last_ns, stamp_ns
        if last is not None and stamp_ns == last:
            self.counters.duplicate_stamps += 1
            return None
        if last is not None and stamp_ns < last:
            self.counters.backwards_resets += 1
            self._drop_open()
        elif last is not None and (stamp_ns - last) / NS_PER_S > c.max_gap_s:
            if self.open is not None:
                self.counters.gap_aborted += 1
            self._drop_open()
        moving = speed > c.tau  # NaN compares False: a broken sample reads as rest
        if self._suppressed:
            self._suppressed = moving
            if not moving:
                self._remember_rest(stamp_ns, speed)
            return None
        segment = self.open
        if segment is None:
            if moving:
                lead = list(self._rest)  # empty when onset_lead_samples is 0 (_remember_rest keeps none)
                self._rest.clear()
                stamps = [s for s, _ in lead] + [stamp_ns]
                self.open = _Open(start_ns=stamps[0], crossed_ns=stamp_ns, stamps=stamps,
                                  speeds=[v for _, v in lead] + [speed])
                self.opened_from_rest = True
            else:
                self._remember_rest(stamp_ns, speed)
            return None
        if moving:
            segment.below = 0
        else:
            if segment.below == 0:
                segment.first_below_ns = stamp_ns
            segment.below += 1
            if segment.below >= c.end_hold_samples:
                keep = len(segment.speeds) - (segment.below - 1)  # samples below tau held at the tail are not kept
                return self._close(segment, keep, segment.first_below_ns, stamp_ns)
        segment.stamps.append(stamp_ns)
        segment.speeds.append(speed)
        if (stamp_ns - segment.crossed_ns) / NS_PER_S > c.max_duration_s:
            self.counters.too_long += 1
            self.open = None
            self._suppressed = True
        return None

    @property
    def open_segment(self) -> OpenSegment | None:
        """The movement under way, or None at rest (what early recognition classifies)."""
        o = self.open
        return None if o is None else OpenSegment(o.start_ns, o.stamps[-1], o.speeds, len(o.speeds))

    def _close(self, segment: _Open, keep: int, end_ns: int, stamp_ns: int) -> Segment | None:
        """Finish the movement with its first `keep` samples, ended at end_ns; stamp_ns confirmed the end."""
        self.open = None
        speeds = np.asarray(segment.speeds[:keep], dtype=np.float32)
        if (end_ns - segment.crossed_ns) / NS_PER_S < self.config.min_duration_s - STAMP_TOLERANCE_S:
            self.counters.too_short += 1
            return None
        self._sequence += 1
        self.counters.segments += 1
        return Segment(start_ns=segment.start_ns, end_ns=end_ns, speeds=speeds,
                       sample_period_s=self.config.sample_period_s, sequence=self._sequence,
                       ended_by_ns=stamp_ns)

    def _remember_rest(self, stamp_ns: int, speed: float) -> None:
        if self.config.onset_lead_samples and math.isfinite(speed):
            self._rest.append((stamp_ns, speed))
        else:
            self._rest.clear()  # a broken sample is no lead-in

    def _drop_open(self) -> None:
        self.open = None
        self._rest.clear()
        self._suppressed = self.config.wait_for_rest

    def reset(self) -> None:
        """Forget any open movement (e.g. after the upstream was restarted)."""
        self._drop_open()
        self.last_ns = None


class Segmenter:
    """The segmentation stage: the followed V(t) cut by the paper's rule, and, with follow_fallback or
    follow_span_s, V(t) over every blob cut beside it by the same rule and combined with it."""

    def __init__(self, config: SegmentationConfig | None = None) -> None:
        self.config = c = config or SegmentationConfig()
        self.followed = ThresholdSegmenter(c)
        self.counters = self.followed.counters
        self.every = ThresholdSegmenter(c) if c.follow_fallback or c.follow_span_s > 0 else None
        # follow_fallback: the followed movements' spans its movements are checked against, and those of its
        # movements that wait for the open followed one to end
        self._followed_spans: deque[tuple[int, int]] = deque(maxlen=FOLLOWED_SPANS)
        self._pending: list[Segment] = []
        # follow_span_s: every blob's latest samples (a start is moved back at most follow_span_s), the followed
        # movement that waits for every blob's V(t) to fall, and the end of the latest movement published
        self._span_ns = round(c.follow_span_s * NS_PER_S)
        self._recent: deque[tuple[int, float]] = deque(
            maxlen=math.ceil(c.follow_span_s / c.sample_period_s) + c.onset_lead_samples + 2)
        self._tail: _Tail | None = None
        self._last_end_ns: int | None = None
        self._published = 0  # with every blob's V(t) read, sequence numbers are given in the order published
        # movements finished on one sample (the overlap test makes it all but impossible): the later ones come
        # out with the next samples
        self._ready: deque[Segment] = deque()

    def update(self, stamp_ns: int, speed: float, speed_all: float | None = None) -> Segment | None:
        """Feed one sample (speed_all: V over every blob, read with follow_fallback and follow_span_s; None: the
        same as speed); returns a segment when this sample ends a long-enough movement."""
        segment = self.followed.update(stamp_ns, speed)
        if self.every is None:
            return segment
        every = speed if speed_all is None else speed_all
        candidate = self.every.update(stamp_ns, every)
        if segment is not None:
            self._followed_spans.append((segment.start_ns, segment.end_ns))
        if self._tail is not None:
            if segment is not None:  # (follow_span_s over 1 s) the next followed movement has ended meanwhile
                self._end_tail(sum(1 for t in self._tail.stamps if t < segment.start_ns), segment.start_ns)
            else:
                self._follow_tail(stamp_ns, every)
        if self._span_ns and self.followed.opened_from_rest:
            self._start_at_every_blob()
        if segment is not None and self._waits_for_every_blob(segment, every):
            self._tail = _Tail(segment, [stamp_ns], [every])  # every blob's V(t) runs on: wait for it to fall
            segment = None
        if segment is not None:
            self._ready.append(segment)
        if self.config.follow_fallback:
            self._check_fallback(candidate)
        self._remember_every(stamp_ns, every)
        if not self._ready:
            return None
        self._published += 1
        out = dataclasses.replace(self._ready.popleft(), sequence=self._published)
        self._last_end_ns = out.end_ns if self._last_end_ns is None else max(self._last_end_ns, out.end_ns)
        return out

    @property
    def open_segment(self) -> OpenSegment | None:
        """The movement under way, or None at rest (what early recognition classifies)."""
        t = self._tail
        if t is not None:  # follow_span_s: the followed movement has ended and waits; a newer one shows after it
            speeds = [*t.segment.speeds.tolist(), *t.speeds]
            return OpenSegment(t.segment.start_ns, t.stamps[-1], speeds, len(speeds))
        return self.followed.open_segment

    def _remember_every(self, stamp_ns: int, every: float) -> None:
        """follow_span_s: keep every blob's latest samples, as the stage reads them (a repeated stamp is not a
        sample; a backwards one starts the history afresh)."""
        if self._recent and stamp_ns <= self._recent[-1][0]:
            if stamp_ns == self._recent[-1][0]:
                return
            self._recent.clear()
        self._recent.append((stamp_ns, every))

    def _waits_for_every_blob(self, segment: Segment, every: float) -> bool:
        """follow_span_s: the followed movement has just ended; every blob's V(t) is still above tau in a movement
        that rose no earlier than follow_span_s before this one (one that rose earlier is something else moving:
        waiting for it would only delay the label)."""
        e = self.every.open if self.every is not None else None
        return (self._span_ns > 0 and self.followed.open is None and every > self.config.tau and e is not None
                and e.start_ns < segment.end_ns
                and segment.start_ns - e.start_ns <= self._span_ns + STAMP_TOLERANCE_S * NS_PER_S)

    def _start_at_every_blob(self) -> None:
        """follow_span_s: the movement just opened starts where every blob's V(t) rose, if that was recent."""
        o, e = self.followed.open, self.every.open if self.every is not None else None
        if o is None or e is None or e.start_ns >= o.start_ns:
            return
        if o.start_ns - e.start_ns > self._span_ns + STAMP_TOLERANCE_S * NS_PER_S:
            return  # every blob's V(t) rose long before: something else was moving (a passer-by)
        floor = max(self._last_end_ns or 0, self._tail.segment.end_ns if self._tail is not None else 0)
        # every blob's samples up to the crossing of tau take the place of the followed onset lead-in
        lead = [(t, v) for t, v in self._recent if e.start_ns <= t < o.crossed_ns and t > floor]
        if not lead or lead[0][0] >= o.start_ns:
            return
        own = sum(1 for t in o.stamps if t < o.crossed_ns)
        o.start_ns = lead[0][0]
        o.stamps[:own] = [t for t, _ in lead]
        o.speeds[:own] = [v for _, v in lead]
        self.counters.span_starts += 1

    def _follow_tail(self, stamp_ns: int, every: float) -> None:
        """follow_span_s: extend the waiting movement while every blob's V(t) stays above tau, for at most
        follow_span_s (else it ends as the followed V(t) ended it); a gap or a backwards stamp ends the wait."""
        c, t = self.config, self._tail
        assert t is not None
        last = t.stamps[-1]
        if stamp_ns == last:
            return
        if stamp_ns < last or (stamp_ns - last) / NS_PER_S > c.max_gap_s:
            self._end_tail(0, t.segment.end_ns)  # the stream broke: the followed movement as it ended
            return
        if every > c.tau:
            t.below = 0
        else:
            if t.below == 0:
                t.first_below_ns = stamp_ns
            t.below += 1
            if t.below >= c.end_hold_samples:
                self._end_tail(len(t.stamps) - (t.below - 1), t.first_below_ns)
                return
        t.stamps.append(stamp_ns)
        t.speeds.append(every)
        if (stamp_ns - t.segment.end_ns) > self._span_ns + STAMP_TOLERANCE_S * NS_PER_S:
            self._end_tail(0, t.segment.end_ns)  # still moving: a passer-by, not the followed movement's end

    def _end_tail(self, keep: int, end_ns: int) -> None:
        """Publish the waiting movement with its first `keep` samples of every blob's V(t), ended at end_ns; a
        followed movement opened meanwhile (it may yet become one) bounds it."""
        t = self._tail
        assert t is not None
        self._tail = None
        o = self.followed.open
        if o is not None and keep and end_ns > o.start_ns:
            keep = sum(1 for s in t.stamps[:keep] if s < o.start_ns)
            end_ns = o.start_ns
        segment = t.segment
        if keep > 0:
            self.counters.span_ends += 1
            speeds = np.concatenate([segment.speeds, np.asarray(t.speeds[:keep], np.float32)])
            segment = dataclasses.replace(segment, end_ns=end_ns, speeds=speeds)
        self._ready.append(dataclasses.replace(segment, ended_by_ns=self.followed.last_ns or segment.ended_by_ns))

    def _check_fallback(self, candidate: Segment | None) -> None:
        """follow_fallback: keep every-blob movements that no followed movement overlaps (waiting while one is
        open that may still become a movement)."""
        if candidate is not None:
            self._pending.append(candidate)
        waiting = []
        o = self.followed.open
        for pending in self._pending:
            if any(s < pending.end_ns and pending.start_ns < e for s, e in self._followed_spans):
                continue  # the followed V(t) has this movement
            if o is not None and o.start_ns < pending.end_ns:
                waiting.append(pending)  # the open followed movement overlaps it and may still become one
            else:
                self.counters.segments += 1
                self.counters.fallback_segments += 1
                self._ready.append(pending)
        self._pending = waiting

    def reset(self) -> None:
        """Forget any open movement (e.g. after the upstream was restarted)."""
        self.followed.reset()
        if self.every is not None:
            self.every.reset()
            self._followed_spans.clear()
            self._pending = []
            self._recent.clear()
            if self._tail is not None:  # it had ended: it comes out, as it ended, with the next sample
                self._end_tail(0, self._tail.segment.end_ns)
