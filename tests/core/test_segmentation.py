"""Segmentation: exactly the known movements, the 1 s rule, gaps, backwards stamps, overflow, hold-off, lead-in."""

from __future__ import annotations

import numpy as np
import pytest

from carefulness_ros.core.segmentation import SegmentationConfig, Segmenter, asymmetry

NS = 1_000_000_000
P = NS // 15
PAPER = SegmentationConfig(onset_lead_samples=0)  # a movement starts at the crossing of tau


def feed(segmenter: Segmenter, speeds, start_index: int = 0, period: int = P):
    out = []
    for i, v in enumerate(speeds):
        s = segmenter.update((start_index + i) * period, float(v))
        if s is not None:
            out.append(s)
    return out


def series(*parts: tuple[int, float]) -> np.ndarray:
    """Concatenate (samples, value) runs."""
    return np.concatenate([np.full(n, v, np.float32) for n, v in parts])


def test_known_movements_give_exactly_those_segments() -> None:
    v = series((10, 0.1), (20, 30.0), (8, 0.1), (30, 12.0), (5, 0.1), (16, 50.0), (10, 0.1))
    segments = feed(Segmenter(PAPER), v)
    assert [(s.start_ns // P, s.end_ns // P) for s in segments] == [(10, 30), (38, 68), (73, 89)]
    assert [len(s.speeds) for s in segments] == [20, 30, 16]
    assert segments[1].duration_s == pytest.approx(2.0)
    assert [s.sequence for s in segments] == [1, 2, 3]


def test_movements_shorter_than_one_second_are_dropped_and_counted() -> None:
    v = series((5, 0.0), (14, 20.0), (5, 0.0), (15, 20.0), (5, 0.0))
    segmenter = Segmenter(PAPER)
    segments = feed(segmenter, v)
    assert len(segments) == 1 and len(segments[0].speeds) == 15
    assert segmenter.counters.too_short == 1


def test_a_gap_aborts_an_open_movement_instead_of_bridging_it() -> None:
    segmenter = Segmenter(PAPER)
    feed(segmenter, series((5, 0.0), (10, 20.0)))
    # the stream resumes 2 s later, still moving, then stops: the interrupted movement is not merged
    out = feed(segmenter, series((20, 20.0), (3, 0.0)), start_index=15 + 30)
    assert segmenter.counters.gap_aborted == 1
    assert out == []  # after a gap the stage waits for rest before a new movement can start
    out = feed(segmenter, series((20, 20.0), (3, 0.0)), start_index=15 + 30 + 23)
    assert len(out) == 1 and len(out[0].speeds) == 20


def test_backwards_stamps_reset_the_stage() -> None:
    segmenter = Segmenter(PAPER)
    feed(segmenter, series((5, 0.0), (10, 20.0)), start_index=100)
    out = feed(segmenter, series((5, 0.0), (20, 20.0), (2, 0.0)), start_index=0)
    assert segmenter.counters.backwards_resets == 1
    assert len(out) == 1 and out[0].start_ns == 5 * P


def test_a_movement_that_never_ends_is_bounded() -> None:
    segmenter = Segmenter(SegmentationConfig(onset_lead_samples=0, max_duration_s=3.0))
    out = feed(segmenter, series((5, 0.0), (200, 20.0), (5, 0.0), (20, 20.0), (2, 0.0)))
    assert segmenter.counters.too_long == 1
    assert len(out) == 1 and len(out[0].speeds) == 20


def test_a_movement_under_way_at_start_is_not_emitted() -> None:
    out = feed(Segmenter(PAPER), series((30, 20.0), (5, 0.0), (20, 20.0), (2, 0.0)))
    assert len(out) == 1 and out[0].start_ns == 35 * P


def test_paper_behaviour_is_available_without_the_start_guard() -> None:
    out = feed(Segmenter(SegmentationConfig(onset_lead_samples=0, wait_for_rest=False)), series((30, 20.0), (5, 0.0)))
    assert len(out) == 1 and out[0].start_ns == 0


def test_end_hold_merges_a_one_sample_dip() -> None:
    v = series((5, 0.0), (10, 20.0), (1, 0.0), (10, 20.0), (3, 0.0))
    assert [len(s.speeds) for s in feed(Segmenter(PAPER), v)] == []  # two halves under 1 s each
    held = feed(Segmenter(SegmentationConfig(onset_lead_samples=0, end_hold_samples=2)), v)
    assert [len(s.speeds) for s in held] == [21]
    assert held[0].end_ns == 26 * P and held[0].ended_by_ns == 27 * P


def test_nan_speed_reads_as_rest() -> None:
    v = series((5, 0.0), (20, 20.0))
    out = feed(Segmenter(PAPER), [*v, float("nan")])
    assert len(out) == 1


def test_asymmetry_is_peak_index_over_length() -> None:
    assert asymmetry(np.array([1, 2, 5, 3, 2, 1, 1, 1, 1, 1], np.float32)) == pytest.approx(0.2)


def test_the_lead_in_moves_the_start_back_over_the_rest_samples_before_the_crossing() -> None:
    v = series((10, 0.1), (20, 30.0), (5, 0.1))
    (segment,) = feed(Segmenter(SegmentationConfig(onset_lead_samples=2)), v)
    assert segment.start_ns == 8 * P and segment.end_ns == 30 * P
    assert segment.speeds.tolist()[:3] == pytest.approx([0.1, 0.1, 30.0])
    assert len(segment.speeds) == 22
    (one,) = feed(Segmenter(), v)  # the default: one sample
    assert one.start_ns == 9 * P and len(one.speeds) == 21


def test_the_one_second_rule_still_counts_from_the_crossing() -> None:
    segmenter = Segmenter()
    assert feed(segmenter, series((5, 0.0), (14, 20.0), (5, 0.0))) == []  # 16 samples with lead, 14 above tau
    assert segmenter.counters.too_short == 1


def test_the_lead_in_never_takes_samples_of_the_previous_movement_or_across_a_gap() -> None:
    lead = SegmentationConfig(onset_lead_samples=2)
    first, second = feed(Segmenter(lead), series((5, 0.0), (20, 30.0), (1, 0.1), (20, 30.0), (3, 0.0)))
    assert first.start_ns == 3 * P and first.end_ns == 25 * P
    assert second.start_ns == 26 * P  # sample 25 ended the first movement: no lead-in
    segmenter = Segmenter(lead)
    feed(segmenter, series((5, 0.0), (1, 0.0)))
    # 2 s without samples, then one rest sample and a movement: only the sample after the gap leads in
    out = feed(segmenter, series((1, 0.0), (20, 30.0), (2, 0.0)), start_index=6 + 30)
    assert len(out) == 1 and out[0].start_ns == 36 * P


def test_a_broken_sample_is_no_lead_in() -> None:
    lead = Segmenter(SegmentationConfig(onset_lead_samples=2))
    out = feed(lead, [0.0, 0.0, float("nan"), *series((20, 30.0), (2, 0.0))])
    assert len(out) == 1 and out[0].start_ns == 3 * P and len(out[0].speeds) == 20


FALLBACK = SegmentationConfig(follow_fallback=True, follow_span_s=0.0)  # the fallback alone


def feed_both(segmenter: Segmenter, followed, every) -> list:
    out = []
    for i, (v, a) in enumerate(zip(followed, every, strict=True)):
        s = segmenter.update(i * P, float(v), float(a))
        if s is not None:
            out.append(s)
    return out


def test_the_fallback_keeps_a_movement_only_every_blobs_speed_saw() -> None:
    # the followed V(t) sees the first movement; the second began away from the followed point: only every blob's
    followed = series((10, 0.1), (20, 40.0), (15, 0.1), (25, 0.1), (10, 0.1))
    every = series((10, 0.1), (20, 40.0), (15, 0.1), (25, 30.0), (10, 0.1))
    segments = feed_both(Segmenter(FALLBACK), followed, every)
    assert [(s.start_ns // P, s.end_ns // P) for s in segments] == [(9, 30), (44, 70)]
    assert [s.sequence for s in segments] == [1, 2]
    assert segments[1].speeds[1:].tolist() == [30.0] * 25  # its V(t) is every blob's
    segmenter = Segmenter(FALLBACK)
    feed_both(segmenter, followed, every)
    assert segmenter.counters.fallback_segments == 1 and segmenter.counters.segments == 2
    # off, the second movement is lost, as with follow_radius alone
    assert len(feed_both(Segmenter(SegmentationConfig(follow_fallback=False)), followed, every)) == 1


def test_the_fallback_drops_a_movement_the_followed_speed_has_a_part_of() -> None:
    # a walker holds every blob's V(t) above tau around the arm's movement: the long movement it makes is not kept
    followed = series((10, 0.1), (5, 0.1), (20, 60.0), (5, 0.1), (10, 0.1))
    every = series((10, 0.1), (5, 25.0), (20, 60.0), (5, 25.0), (10, 0.1))
    segments = feed_both(Segmenter(FALLBACK), followed, every)
    assert [(s.start_ns // P, s.end_ns // P) for s in segments] == [(14, 35)]


def test_the_fallback_waits_for_an_open_followed_movement_and_keeps_its_own_if_that_one_is_too_short() -> None:
    # every blob's movement ends while the followed one is open; the followed one then ends under 1 s
    followed = series((10, 0.1), (18, 0.1), (10, 50.0), (10, 0.1))
    every = series((10, 0.1), (20, 30.0), (8, 0.1), (10, 0.1))
    followed[25:28] = 50.0  # the followed movement starts 3 samples before every blob's ends, lasts 13 samples
    segmenter = Segmenter(FALLBACK)
    out = [segmenter.update(i * P, float(v), float(a)) for i, (v, a) in enumerate(zip(followed, every, strict=True))]
    ended = [(i, s) for i, s in enumerate(out) if s is not None]
    assert [(s.start_ns // P, s.end_ns // P) for _, s in ended] == [(9, 30)]
    assert ended[0][0] == 38  # published when the followed movement ended too short, not when it ended itself
    # had the followed one lasted a second, it would have been kept instead
    longer = followed.copy()
    longer[38:45] = 50.0
    segments = feed_both(Segmenter(FALLBACK), longer, every)
    assert [(s.start_ns // P, s.end_ns // P) for s in segments] == [(24, 45)]


def test_without_speed_all_the_fallback_changes_nothing() -> None:
    v = series((10, 0.1), (20, 30.0), (8, 0.1), (30, 12.0), (5, 0.1), (16, 50.0), (10, 0.1))
    plain = feed(Segmenter(SegmentationConfig()), v)
    assert [(s.start_ns, s.end_ns, s.sequence) for s in feed(Segmenter(FALLBACK), v)] == \
        [(s.start_ns, s.end_ns, s.sequence) for s in plain]


def test_reset_forgets_a_waiting_fallback_movement() -> None:
    followed = series((10, 0.1), (18, 0.1), (10, 50.0))
    every = series((10, 0.1), (20, 30.0), (8, 0.1))
    segmenter = Segmenter(FALLBACK)
    assert feed_both(segmenter, followed, every) == []  # waiting on the open followed movement
    segmenter.reset()
    assert feed_both(segmenter, series((10, 0.1)), series((10, 0.1))) == []
