"""Segmentation stage: threshold V(t) at tau into movements; drop those under 1 s (paper Sec. 2).

Optionally (valley_depth > 0) a movement still above tau is also cut at a valley: V stayed low for
valley_samples samples, well below the movement's peak, then rose again. Something moving steadily in the
background, such as a passer-by at the back of the room, holds V above tau between two arm movements; its
level is the valley's floor, and the arm's next movement is the rise out of it.

Where the velocity stage follows the hand (region.follow_radius), each sample also carries V(t) over every moving
blob, and the same rule runs on it beside: follow_fallback keeps its movements that no followed movement overlaps,
and follow_span_s gives a followed movement the span of every blob's movement around it.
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

    tau: float = field(5.25, "A movement starts when V rises above tau and ends when it falls below [px/s]",
                       0.0, 10000.0)
    min_duration_s: float = field(1.0, "Movements shorter than this are discarded [s]", 0.0, 60.0)
    end_hold_samples: int = field(1, "Consecutive samples below tau needed to end a movement; 1 is the "
                                  "paper's behaviour, each extra sample adds one period (67 ms) of latency",
                                  1, 30)
    max_gap_s: float = field(0.5, "A gap between samples longer than this aborts an open movement [s]",
                             0.05, 60.0)
    max_duration_s: float = field(20.0, "An open movement longer than this is dropped and the stage waits "
                                  "for V to fall below tau [s]", 1.0, 600.0)
    sample_period_s: float = field(1.0 / 15.0, "Nominal period of the feature series [s]", 0.001, 1.0)
    onset_lead_samples: int = field(
        1, "Rest samples just before V rises above tau that are counted as the movement's first samples: the "
        "front end sees a movement only once its image speed clears the moving-region thresholds, a median "
        "120 ms after it began on the training subjects (one sample back halves that and keeps the C/NC "
        "duration ratio within 3 % of the ideal front end's; two overshoot the ratio); the 1 s rule and "
        "max_duration_s still apply from the crossing of tau. 0 is the paper's rule", 0, 15)
    wait_for_rest: bool = field(True, "After a start, reset or gap, ignore a movement already under way until "
                                "V has fallen below tau once (so a restarted stage never emits half a movement)")
    valley_depth: float = field(
        0.0, "Cut a movement that is still above tau at a valley: V stayed for valley_samples samples below this "
        "fraction of the movement's peak, then rose to valley_rise times the valley's level (something moving "
        "steadily in the background, e.g. a passer-by, holds V above tau between two arm movements). The movement "
        "ends at the valley's lowest sample and the next one starts there; the 1 s rule counts from it. 0 (the "
        "default, and the paper's rule) leaves ending to tau: the slow middle of a long careful transport can make "
        "such a valley too, and 0.45 split 6 of 126 transports of the held-out passer-by set while it halved the "
        "merged ones", 0.0, 1.0)
    valley_samples: int = field(
        7, "Samples V must stay low to make a valley; shorter dips are the jitter of one movement", 1, 60)
    valley_rise: float = field(
        1.25, "How far V must rise above the valley's level (the highest V of its samples) to cut there", 1.0, 100.0)
    follow_fallback: bool = field(
        True, "With region.follow_radius: also keep a movement of V(t) over every moving blob (the velocity "
        "sample's speed_all) that no movement of the followed V(t) overlapped, so a movement that begins away "
        "from the followed point is not lost; it is published when it ends, without provisional labels. Without "
        "follow_radius the two series are the same and nothing changes (README 'The front end')")
    follow_span_s: float = field(
        1.0, "With region.follow_radius: a followed movement takes the span of every blob's movement around it. "
        "It starts where every blob's V(t) (speed_all) rose above tau, when that was at most this long before the "
        "followed V(t) rose and V over every blob stayed above tau since; it ends where every blob's V(t) falls "
        "below tau, when that comes at most this long after the followed end and that movement of every blob's "
        "rose at most this long before the followed one (else the label is not held). The added samples are "
        "every blob's V(t); neighbouring movements bound both ends. Following loses the first and last part of a "
        "movement whose blobs are away from the point left by the movement before; a passer-by keeps every "
        "blob's V(t) above tau for longer and is left out by the limit. The final label comes up to this much "
        "later when every blob's V(t) runs on. 0 turns it off; without follow_radius the two series are the "
        "same and nothing changes (README 'The front end')", 0.0, 10.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Segment:
    """A movement: its V(t) samples from its onset (the lead-in, then the first above tau) up to the frame that
    ended it."""

    start_ns: int
    end_ns: int  # stamp of the first sample below tau, or of a valley's lowest sample (the frame that ended it)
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
    valley_cuts: int = 0  # movements ended at a valley above tau (valley_depth)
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
    peak: float = 0.0  # highest V since the start, or since the last valley cut
    valley: float = math.inf  # the lowest valley since the peak: the highest V of valley_samples samples in a row
    valley_at: int = -1  # index in speeds of that valley's lowest sample (-1: none since the peak)


@dataclass
class _Tail:
    """follow_span_s: a followed movement that has ended while every blob's V(t) is still above tau."""

    segment: Segment
    stamps: list[int] = dc_field(default_factory=list)  # every blob's samples from the followed end on
    speeds: list[float] = dc_field(default_factory=list)
    below: int = 0  # consecutive samples of every blob's V(t) below tau at the tail
    first_below_ns: int = 0


class Segmenter:
    """V(t) samples in, finished movements of at least min_duration_s out."""

    def __init__(self, config: SegmentationConfig | None = None) -> None:
        self.config = config or SegmentationConfig()
        self.counters = SegmentationCounters()
        self._open: _Open | None = None
        self._last_ns: int | None = None
        self._suppressed = self.config.wait_for_rest  # until V falls below tau
        self._sequence = 0
        # the rest samples since the last segment, reset or gap: the lead-in of the next movement
        self._rest: deque[tuple[int, float]] = deque(maxlen=max(1, self.config.onset_lead_samples))
        # follow_fallback and follow_span_s read every blob's V(t) through the same rule, run beside this one
        c = self.config
        self._every = (Segmenter(dataclasses.replace(c, follow_fallback=False, follow_span_s=0.0))
                       if c.follow_fallback or c.follow_span_s > 0 else None)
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
        self._opened_from_rest = False  # set by _update: this sample opened a movement after rest
        self._published = 0  # with every blob's V(t) read, sequence numbers are given in the order published
        # movements finished on one sample (the overlap test makes it all but impossible): the later ones come
        # out with the next samples
        self._ready: deque[Segment] = deque()

    def update(self, stamp_ns: int, speed: float, speed_all: float | None = None) -> Segment | None:
        """Feed one sample (speed_all: V over every blob, read with follow_fallback and follow_span_s; None: the
        same as speed); returns a segment when this sample ends a long-enough movement."""
        self._opened_from_rest = False
        segment = self._update(stamp_ns, speed)
        if self._every is None:
            return segment
        every = speed if speed_all is None else speed_all
        candidate = self._every.update(stamp_ns, every)
        if segment is not None:
            self._followed_spans.append((segment.start_ns, segment.end_ns))
        if self._tail is not None:
            if segment is not None:  # (follow_span_s over 1 s) the next followed movement has ended meanwhile
                self._end_tail(sum(1 for t in self._tail.stamps if t < segment.start_ns), segment.start_ns)
            else:
                self._follow_tail(stamp_ns, every)
        if self._span_ns and self._opened_from_rest:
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
        e = self._every._open if self._every is not None else None
        return (self._span_ns > 0 and self._open is None and every > self.config.tau and e is not None
                and e.start_ns < segment.end_ns
                and segment.start_ns - e.start_ns <= self._span_ns + STAMP_TOLERANCE_S * NS_PER_S)

    def _start_at_every_blob(self) -> None:
        """follow_span_s: the movement just opened starts where every blob's V(t) rose, if that was recent."""
        o, e = self._open, self._every._open if self._every is not None else None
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
        if self._open is not None and keep and end_ns > self._open.start_ns:
            keep = sum(1 for s in t.stamps[:keep] if s < self._open.start_ns)
            end_ns = self._open.start_ns
        segment = t.segment
        if keep > 0:
            self.counters.span_ends += 1
            speeds = np.concatenate([segment.speeds, np.asarray(t.speeds[:keep], np.float32)])
            segment = dataclasses.replace(segment, end_ns=end_ns, speeds=speeds)
        self._ready.append(dataclasses.replace(segment, ended_by_ns=self._last_ns or segment.ended_by_ns))

    def _check_fallback(self, candidate: Segment | None) -> None:
        """follow_fallback: keep every-blob movements that no followed movement overlaps (waiting while one is
        open that may still become a movement)."""
        if candidate is not None:
            self._pending.append(candidate)
        waiting = []
        for pending in self._pending:
            if any(s < pending.end_ns and pending.start_ns < e for s, e in self._followed_spans):
                continue  # the followed V(t) has this movement
            if self._open is not None and self._open.start_ns < pending.end_ns:
                waiting.append(pending)  # the open followed movement overlaps it and may still become one
            else:
                self._release(pending)
        self._pending = waiting

    def _release(self, segment: Segment) -> None:
        self.counters.segments += 1
        self.counters.fallback_segments += 1
        self._ready.append(segment)

    def _update(self, stamp_ns: int, speed: float) -> Segment | None:
        c = self.config
        self.counters.samples += 1
        last, self._last_ns = self._last_ns, stamp_ns
        if last is not None and stamp_ns == last:
            self.counters.duplicate_stamps += 1
            self._last_ns = last
            return None
        if last is not None and stamp_ns < last:
            self.counters.backwards_resets += 1
            self._drop_open()
        elif last is not None and (stamp_ns - last) / NS_PER_S > c.max_gap_s:
            if self._open is not None:
                self.counters.gap_aborted += 1
            self._drop_open()
        moving = speed > c.tau  # NaN compares False: a broken sample reads as rest
        if self._suppressed:
            self._suppressed = moving
            if not moving:
                self._remember_rest(stamp_ns, speed)
            return None
        segment = self._open
        if segment is None:
            if moving:
                lead = list(self._rest)  # empty when onset_lead_samples is 0 (_remember_rest keeps none)
                self._rest.clear()
                stamps = [s for s, _ in lead] + [stamp_ns]
                self._open = _Open(start_ns=stamps[0], crossed_ns=stamp_ns, stamps=stamps,
                                   speeds=[v for _, v in lead] + [speed], peak=speed)
                self._opened_from_rest = True
            else:
                self._remember_rest(stamp_ns, speed)
            return None
        if moving:
            if c.valley_depth > 0.0 and self._rises_from_valley(segment, speed):
                return self._cut_at_valley(segment, stamp_ns, speed)
            segment.below = 0
            segment.stamps.append(stamp_ns)
            segment.speeds.append(speed)
            if c.valley_depth > 0.0:
                self._follow_valley(segment, speed)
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
            self._open = None
            self._suppressed = True
        return None

    @property
    def open_segment(self) -> OpenSegment | None:
        """The movement under way, or None at rest (what early recognition classifies)."""
        o, t = self._open, self._tail
        if t is not None:  # follow_span_s: the followed movement has ended and waits; a newer one shows after it
            speeds = [*t.segment.speeds.tolist(), *t.speeds]
            return OpenSegment(t.segment.start_ns, t.stamps[-1], speeds, len(speeds))
        return None if o is None else OpenSegment(o.start_ns, o.stamps[-1], o.speeds, len(o.speeds))

    def _rises_from_valley(self, segment: _Open, speed: float) -> bool:
        c = self.config
        return (segment.valley_at >= 0 and speed >= c.valley_rise * segment.valley
                and segment.valley <= c.valley_depth * segment.peak)

    def _follow_valley(self, segment: _Open, speed: float) -> None:
        """Track the peak and, after it, the lowest run of valley_samples samples (by its highest V)."""
        n = self.config.valley_samples
        if speed > segment.peak:
            segment.peak, segment.valley, segment.valley_at = speed, math.inf, -1
            return
        if len(segment.speeds) < n:
            return
        level = max(segment.speeds[-n:])
        if level < segment.valley:
            lowest = min(range(len(segment.speeds) - n, len(segment.speeds)), key=segment.speeds.__getitem__)
            segment.valley, segment.valley_at = level, lowest

    def _cut_at_valley(self, segment: _Open, stamp_ns: int, speed: float) -> Segment | None:
        """End the movement at its valley's lowest sample; the next one starts there and includes this sample."""
        i = segment.valley_at
        stamps, speeds = [*segment.stamps[i:], stamp_ns], [*segment.speeds[i:], speed]
        self.counters.valley_cuts += 1
        ended = self._close(segment, i, segment.stamps[i], stamp_ns)
        self._open = _Open(start_ns=stamps[0], crossed_ns=stamps[0], stamps=stamps, speeds=speeds, peak=max(speeds))
        return ended

    def _close(self, segment: _Open, keep: int, end_ns: int, stamp_ns: int) -> Segment | None:
        """Finish the movement with its first `keep` samples, ended at end_ns; stamp_ns confirmed the end."""
        self._open = None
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
        self._open = None
        self._rest.clear()
        self._suppressed = self.config.wait_for_rest

    def reset(self) -> None:
        """Forget any open movement (e.g. after the upstream was restarted)."""
        self._drop_open()
        self._last_ns = None
        if self._every is not None:
            self._every.reset()
            self._followed_spans.clear()
            self._pending = []
            self._recent.clear()
            if self._tail is not None:  # it had ended: it comes out, as it ended, with the next sample
                self._end_tail(0, self._tail.segment.end_ns)
