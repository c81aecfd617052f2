"""Segmentation stage: threshold V(t) at tau into movements; drop those under 1 s (paper Sec. 2).

Optionally (valley_depth > 0) a movement still above tau is also cut at a valley: V stayed low for
valley_samples samples, well below the movement's peak, then rose again. Something moving steadily in the
background, such as a passer-by at the back of the room, holds V above tau between two arm movements; its
level is the valley's floor, and the arm's next movement is the rise out of it.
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
        # follow_fallback: the same rule on every blob's V(t), the followed movements' spans it is checked against,
        # its movement that waits for the open followed one to end, and what is ready to be returned
        self._fallback = (Segmenter(dataclasses.replace(self.config, follow_fallback=False))
                          if self.config.follow_fallback else None)
        self._followed_spans: deque[tuple[int, int]] = deque(maxlen=FOLLOWED_SPANS)
        self._pending: list[Segment] = []
        # two movements ending on one sample (the overlap test makes it all but impossible): the second
        # comes out with the next sample
        self._ready: deque[Segment] = deque()

    def update(self, stamp_ns: int, speed: float, speed_all: float | None = None) -> Segment | None:
        """Feed one sample (speed_all: V over every blob, read with follow_fallback; None: the same as speed);
        returns a segment when this sample ends a long-enough movement."""
        segment = self._update(stamp_ns, speed)
        if self._fallback is None:
            return segment
        self._check_fallback(segment, self._fallback.update(stamp_ns, speed if speed_all is None else speed_all))
        if segment is not None:
            self._ready.appendleft(segment)
        return self._ready.popleft() if self._ready else None

    def _check_fallback(self, followed: Segment | None, candidate: Segment | None) -> None:
        """follow_fallback: keep every-blob movements that no followed movement overlaps (waiting while one is
        open that may still become a movement)."""
        if followed is not None:
            self._followed_spans.append((followed.start_ns, followed.end_ns))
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
        self._sequence += 1
        self.counters.segments += 1
        self.counters.fallback_segments += 1
        self._ready.append(dataclasses.replace(segment, sequence=self._sequence))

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
        o = self._open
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
        if self._fallback is not None:
            self._fallback.reset()
            self._followed_spans.clear()
            self._pending = []
            self._ready.clear()
