"""Segmentation stage: threshold V(t) at tau into movements; drop those under 1 s (paper Sec. 2)."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np

from carefulness_ros.core.config import field, validate
from carefulness_ros.core.flow import NS_PER_S

STAMP_TOLERANCE_S = 1e-3  # 15 samples of a 15 Hz camera are "1 s" even when stamps round down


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

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Segment:
    """A movement: its V(t) samples from its onset (the lead-in, then the first above tau) up to the frame that
    ended it."""

    start_ns: int
    end_ns: int  # stamp of the first sample below tau (the frame that ended the movement)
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

    def update(self, stamp_ns: int, speed: float) -> Segment | None:
        """Feed one sample; returns a segment when this sample ends a long-enough movement."""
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
                                   speeds=[v for _, v in lead] + [speed])
            else:
                self._remember_rest(stamp_ns, speed)
            return None
        if moving:
            segment.below = 0
            segment.stamps.append(stamp_ns)
            segment.speeds.append(speed)
        else:
            if segment.below == 0:
                segment.first_below_ns = stamp_ns
            segment.below += 1
            if segment.below >= c.end_hold_samples:
                return self._close(segment, stamp_ns)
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

    def _close(self, segment: _Open, stamp_ns: int) -> Segment | None:
        self._open = None
        keep = len(segment.speeds) - (segment.below - 1)  # samples below tau held at the tail are not kept
        speeds = np.asarray(segment.speeds[:keep], dtype=np.float32)
        end_ns = segment.first_below_ns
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
