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
