"""Early recognition: when prefixes are classified, and that every provisional series ends."""

from __future__ import annotations

import math

import numpy as np
import pytest

from carefulness_ros.core.early import (
    ANY_SERIES,
    Cancellation,
    EarlyConfig,
    EarlyLabeller,
    FinalSegment,
    Prefix,
    early_events,
    early_labels,
)
from carefulness_ros.core.errors import ConfigError
from carefulness_ros.core.segmentation import SegmentationConfig

NS = 1_000_000_000
T0 = 40 * NS + 123_456  # stamps as a camera gives them, not multiples of the period
PAPER = SegmentationConfig(onset_lead_samples=0)  # movements start at the crossing: sample positions read plainly


def series(speeds: list[float], hz: float = 15.0, t0: int = T0) -> tuple[np.ndarray, np.ndarray]:
    stamps = np.array([t0 + round(i * NS / hz) for i in range(len(speeds))], np.int64)
    return stamps, np.asarray(speeds, np.float32)


def kinds(events: list) -> list[str]:
    return [type(e).__name__ for e in events]


def test_a_movement_gets_a_prefix_every_200_ms_after_half_a_second_then_its_final_segment() -> None:
    profile = [20.0 + i for i in range(30)]  # 30 samples above tau: a 2 s movement at 15 Hz
    stamps, speeds = series([0.0] * 5 + profile + [0.0] * 5)
    events = early_events(stamps, speeds, PAPER)
    assert isinstance(events[0], Cancellation) and events[0].start_ns == ANY_SERIES  # a fresh stage announces itself
    prefixes = [e for e in events if isinstance(e, Prefix)]
    # sample k of the movement is k/15 s in: the first at or after 0.5 s is k=8, then every 3 samples (200 ms)
    assert [len(p.speeds) - 1 for p in prefixes] == [8, 11, 14, 17, 20, 23, 26, 29]
    start = int(stamps[5])
    for p in prefixes:
        assert p.start_ns == start
        assert p.stamp_ns == int(stamps[5 + len(p.speeds) - 1])
        np.testing.assert_array_equal(p.speeds, np.float32(profile[: len(p.speeds)]))
    assert kinds(events[1:]) == ["Prefix"] * 8 + ["FinalSegment"]
    final = events[-1]
    assert isinstance(final, FinalSegment) and final.segment.start_ns == start and len(final.segment.speeds) == 30


def test_period_and_first_label_are_taken_from_the_config() -> None:
    stamps, speeds = series([0.0] * 3 + [30.0] * 40 + [0.0] * 3)
    prefixes = [e for e in early_events(stamps, speeds, PAPER, early=EarlyConfig(period_s=0.1, min_elapsed_s=1.0))
                if isinstance(e, Prefix)]
    elapsed = [p.elapsed_s for p in prefixes]
    assert elapsed[0] == pytest.approx(1.0, abs=1e-3)  # sample 15 is exactly 1 s in
    # each label is the first sample at or after 1.0 + 0.1 j s: 0.1 s is 1.5 samples, so steps of 2, 1, 2, 1 ...
    expected = [15, 17, 18, 20, 21, 23, 24, 26, 27, 29, 30, 32, 33, 35, 36, 38, 39]  # 40 samples: 0..39
    assert [round(e * 15) for e in elapsed] == expected


def test_a_movement_shorter_than_the_first_label_leaves_no_trace_downstream() -> None:
    stamps, speeds = series([0.0] * 3 + [30.0] * 6 + [0.0] * 3)  # 0.4 s
    assert kinds(early_events(stamps, speeds, PAPER)) == ["Cancellation"]  # only the restart notice


@pytest.mark.parametrize(("case", "speeds", "stamp_of"), [
    ("too short", [0.0] * 3 + [30.0] * 12 + [0.0] * 5, 15),  # 0.8 s: dropped when V falls below tau
    ("too long", [0.0] * 3 + [30.0] * 30, 3 + 16),  # max_duration_s=1 s below: dropped on the sample after 1 s
])
def test_a_dropped_movement_ends_its_series_with_a_cancellation(case: str, speeds: list[float], stamp_of: int) -> None:
    stamps, v = series(speeds)
    config = SegmentationConfig(onset_lead_samples=0, max_duration_s=1.0) if case == "too long" else PAPER
    events = early_events(stamps, v, config)
    assert kinds(events[1:]).count("Prefix") >= 2
    last = events[-1]
    assert isinstance(last, Cancellation), case
    assert last.start_ns == int(stamps[3]) and last.stamp_ns == int(stamps[stamp_of])
    assert not any(isinstance(e, FinalSegment) for e in events)


def test_a_gap_in_the_samples_cancels_the_open_movement() -> None:
    before_stamps, before = series([0.0] * 3 + [30.0] * 12)
    after_stamps, after = series([30.0] * 10 + [0.0] * 3, t0=int(before_stamps[-1]) + 2 * NS)  # 2 s gap
    events = early_events(np.concatenate([before_stamps, after_stamps]), np.concatenate([before, after]), PAPER)
    assert kinds(events) == ["Cancellation", "Prefix", "Prefix", "Cancellation"]
    assert events[-1].start_ns == int(before_stamps[3]) and events[-1].stamp_ns == int(after_stamps[0])


def test_stamps_jumping_backwards_cancel_the_open_movement() -> None:
    s1, v1 = series([0.0] * 3 + [30.0] * 12)
    s2, v2 = series([0.0] * 3 + [30.0] * 20 + [0.0] * 2, t0=T0 - 100 * NS)  # a bag looped
    events = early_events(np.concatenate([s1, s2]), np.concatenate([v1, v2]), PAPER)
    cancel = events[3]
    assert isinstance(cancel, Cancellation) and cancel.start_ns == int(s1[3]) and cancel.stamp_ns == int(s2[0])
    assert isinstance(events[-1], FinalSegment) and events[-1].segment.start_ns == int(s2[3])


def test_a_hole_in_the_sampling_skips_labels_instead_of_catching_up() -> None:
    stamps, speeds = series([0.0] * 3 + [30.0] * 40 + [0.0] * 3)
    keep = np.ones(len(stamps), bool)
    keep[3 + 9: 3 + 15] = False  # samples 9..14 of the movement lost (0.4 s, under max_gap_s)
    prefixes = [e for e in early_events(stamps[keep], speeds[keep], PAPER) if isinstance(e, Prefix)]
    ticks = [round(p.elapsed_s * 15) for p in prefixes]
    assert ticks[:4] == [8, 15, 17, 20]  # 0.733 and 0.933 s were not seen; 1.0 s (sample 15) is the next one


def test_the_labeller_ends_every_series_once() -> None:
    calls: list[int] = []

    def predict(speeds: np.ndarray) -> tuple[str, float]:
        calls.append(len(speeds))
        return ("C", 0.8) if speeds.mean() < 25 else ("NC", 0.3)

    labeller = EarlyLabeller(predict)
    assert labeller.on_cancellation(Cancellation(ANY_SERIES, 5)) == []  # nothing open: nothing to say
    a = labeller.on_prefix(Prefix(100, 200, np.full(8, 20.0, np.float32)))
    assert [(x.start_ns, x.label, x.p_careful) for x in a] == [(100, "C", 0.8)]
    b = labeller.on_prefix(Prefix(900, 1000, np.full(8, 30.0, np.float32)))  # a newer movement: 100's notice lost
    assert [(x.start_ns, x.stamp_ns, x.cancelled) for x in b] == [(100, 1000, True), (900, 1000, False)]
    assert labeller.on_final(900, 1200) == []  # ended by its final label
    assert labeller.on_prefix(Prefix(900, 1100, np.full(9, 30.0, np.float32))) == []  # overtaken by its final
    assert labeller.on_cancellation(Cancellation(900, 1300)) == []
    labeller.on_prefix(Prefix(2000, 2500, np.full(8, 20.0, np.float32)))
    assert labeller.on_cancellation(Cancellation(1999, 2600)) == []  # another movement's notice
    [cancel] = labeller.on_cancellation(Cancellation(ANY_SERIES, 2700))  # a restart upstream
    assert (cancel.start_ns, cancel.stamp_ns, cancel.label, cancel.elapsed_s) == (2000, 2700, None, 700 / NS)
    assert calls == [8, 8, 8]


def test_offline_labels_of_a_session_end_every_series() -> None:
    rng = np.random.default_rng(4)
    speeds: list[float] = []
    for _ in range(12):
        speeds += [0.0] * int(rng.integers(3, 10)) + list(rng.uniform(10, 60, int(rng.integers(4, 40))))
    stamps, v = series([*speeds, 0.0])  # ends at rest (a stream cut mid-movement leaves its series open)
    events = early_events(stamps, v, SegmentationConfig(onset_lead_samples=0, max_duration_s=2.0))
    labels = early_labels(events, lambda s: ("C", 0.9) if len(s) % 2 else ("NC", 0.2))
    finals = {e.segment.start_ns for e in events if isinstance(e, FinalSegment)}
    by_start: dict[int, list] = {}
    for x in labels:
        by_start.setdefault(x.start_ns, []).append(x)
    assert by_start, "the session must have movements long enough for provisional labels"
    for start, xs in by_start.items():
        assert all(not x.cancelled for x in xs[:-1])  # nothing after a cancellation
        assert (start in finals) != xs[-1].cancelled  # ended by the final label or by one cancellation
        stamps_of = [x.stamp_ns for x in xs]
        assert stamps_of == sorted(stamps_of)
    assert any(x.cancelled for x in labels) and finals & set(by_start)


@pytest.mark.parametrize("bad", [{"period_s": 0.0}, {"min_elapsed_s": -1.0}, {"period_s": math.nan}])
def test_out_of_range_timing_is_refused(bad: dict[str, float]) -> None:
    with pytest.raises(ConfigError):
        EarlyConfig(**bad)


def test_with_a_lead_in_every_prefix_starts_where_the_final_segment_starts() -> None:
    stamps, speeds = series([0.0] * 5 + [30.0] * 30 + [0.0] * 5)
    events = early_events(stamps, speeds, SegmentationConfig(onset_lead_samples=2))
    prefixes = [e for e in events if isinstance(e, Prefix)]
    final = events[-1]
    assert isinstance(final, FinalSegment) and final.segment.start_ns == int(stamps[3])
    assert prefixes and all(p.start_ns == int(stamps[3]) for p in prefixes)
    assert prefixes[0].elapsed_s == pytest.approx(8 / 15, abs=1e-3)  # elapsed counts from the lead-in
