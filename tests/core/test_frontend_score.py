"""Front-end scoring rules and the ground-truth hand track, on hand-made cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.frontend_score import (
    kinematic_features,
    median_duration_ratio,
    rest_seconds,
    separability,
    speed_agreement,
)
from carefulness_ros.core.matching import best_transport, false_segments, match, other_kind
from carefulness_ros.core.segmentation import Segment
from carefulness_ros.synth.truth import HandTrack, decimate

S = 1_000_000_000


def span(a: float, b: float) -> Segment:
    return Segment(round(a * S), round(b * S), np.ones(max(1, round((b - a) * 15)), np.float32) * 50, 1 / 15, 0)


def transport(a: float, b: float, label: str = "C", subject: str = "s1") -> Annotation:
    return Annotation(round(a * S), round(b * S), "transport", label, subject)


def test_detected_split_merged_and_errors_follow_the_stated_rules() -> None:
    ann = [transport(1.0, 3.0), transport(5.0, 7.0, "NC"), Annotation(7.5, 8.5, "return", ""),
           transport(10.0, 12.0)]
    ann[2] = Annotation(round(7.5 * S), round(8.5 * S), "return", "")
    segs = [span(1.1, 2.9),  # detected, 0.1 s late, 0.1 s early
            span(5.0, 5.9), span(6.1, 7.0),  # split in two halves: each covers 45 %, neither half
            span(9.9, 13.0)]  # detected
    m = match(segs, ann).transports
    assert [x.detected for x in m] == [True, False, True]
    assert [x.pieces for x in m] == [1, 2, 1]
    assert m[0].start_error_s == pytest.approx(0.1) and m[0].end_error_s == pytest.approx(-0.1)
    merged = match([span(5.0, 8.6)], ann).transports
    assert merged[1].detected and merged[1].merged  # the same segment covers the return too


def test_one_segment_detects_one_transport_the_best_covered_first() -> None:
    ann = [transport(0.0, 2.0), transport(2.5, 3.5, "NC")]
    both = match([span(1.0, 3.5)], ann)  # covers half of the first, all of the second
    assert both.transport_to_segment == {1: 0} and both.segment_to_transport == [1]
    assert [m.detected for m in both.transports] == [False, True] and both.transports[1].merged
    # the live demo's form of the rule: one segment at a time, transports already taken skipped
    assert best_transport(round(1.0 * S), round(3.5 * S), ann) == 1
    assert best_transport(round(1.0 * S), round(3.5 * S), ann, {1}) == 0
    assert best_transport(round(1.5 * S), round(2.4 * S), ann) is None


def test_a_segment_that_detects_no_transport_is_the_movement_it_covers() -> None:
    ann = [Annotation(0, 1 * S, "reach", ""), transport(1.2, 3.0), Annotation(round(3.2 * S), 4 * S, "return", "")]
    assert other_kind(0, round(0.9 * S), ann) == "reach"
    assert other_kind(round(3.1 * S), 4 * S, ann) == "return"
    assert other_kind(round(0.5 * S), round(2.0 * S), ann) is None  # most of it lies inside the transport
    assert other_kind(round(5.0 * S), 6 * S, ann) is None


def test_kinematic_features_are_the_papers_md_path_and_ad_md() -> None:
    seg = Segment(0, 2 * S, np.array([10, 30, 60, 20], np.float32), 0.5, 1)
    assert kinematic_features(seg).tolist() == pytest.approx([2.0, 60.0, 0.5])


def test_false_segments_and_rest_time() -> None:
    ann = [transport(1.0, 3.0), transport(5.0, 7.0)]
    assert false_segments([span(1.5, 2.5), span(3.5, 4.6), span(8.0, 9.5)], ann) == 2
    assert rest_seconds(ann, 0, 10 * S) == pytest.approx(6.0)
    assert rest_seconds([transport(1.0, 3.0), transport(2.0, 4.0)], 0, 10 * S) == pytest.approx(7.0)


def test_duration_ratio_is_careful_over_not_careful_medians() -> None:
    ann = [transport(0, 2, "C"), transport(3, 5, "C"), transport(6, 7, "NC"), transport(8, 9, "NC")]
    m = match([span(0, 2), span(3, 5.2), span(6, 7), span(8, 9.2)], ann).transports
    assert median_duration_ratio(m) == pytest.approx(2.1 / 1.1)


def test_separability_sees_a_clean_difference_and_not_noise() -> None:
    rng = np.random.default_rng(0)
    careful = np.repeat([True, False], 40)
    groups = [f"s{i % 5}" for i in range(80)]
    clear = np.stack([np.where(careful, 2.0, 1.4) + rng.normal(0, 0.1, 80), rng.normal(0, 1, 80)], axis=1)
    assert separability(clear, careful, groups) >= 0.95
    noise = rng.normal(0, 1, (80, 2))
    assert 0.3 <= (separability(noise, careful, groups) or 0) <= 0.7
    assert separability(clear[:5], careful[:5], groups[:5]) is None


def test_true_image_speed_is_taken_on_the_flow_stages_stamp_grid() -> None:
    stamps = (np.arange(0, 60) * S // 30).astype(np.int64)  # 30 fps
    x = np.where(np.arange(60) < 30, 0.0, np.arange(60) - 30.0) * 2.0  # 60 px/s from frame 30 on
    track = HandTrack(stamps, np.stack([x, np.zeros(60)], axis=1), np.ones(60))
    assert list(decimate(stamps, 15.0)) == list(range(0, 60, 2))
    t, v = track.image_speed(15.0)
    assert len(t) == 29
    assert v[:14] == pytest.approx(0.0) and v[-10:] == pytest.approx(60.0)


def test_speed_agreement_pairs_samples_by_stamp() -> None:
    stamps = (np.arange(0, 100) * S // 15).astype(np.int64)
    truth = np.where(np.arange(100) % 30 < 15, 100.0, 0.0)
    good = speed_agreement(stamps + 3_000_000, truth * 0.9, stamps, truth, 5.25)
    assert good["paired"] == 100 and good["moving_ratio_median"] == pytest.approx(0.9)
    assert good["rest_above_tau"] == 0.0
    far = speed_agreement(stamps + 40_000_000, truth, stamps, truth, 5.25)
    assert far["paired"] == 0
