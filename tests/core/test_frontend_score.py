"""Front-end scoring rules and the ground-truth hand track, on hand-made cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.core.frontend_score import (
    Span,
    false_segments,
    match_transports,
    median_duration_ratio,
    rest_seconds,
    separability,
    speed_agreement,
)
from carefulness_ros.core.synth.truth import HandTrack, decimate, segments_of

S = 1_000_000_000


def span(a: float, b: float) -> Span:
    return Span(round(a * S), round(b * S), np.ones(max(1, round((b - a) * 15)), np.float32) * 50)


def transport(a: float, b: float, label: str = "C", subject: str = "s1") -> Annotation:
    return Annotation(round(a * S), round(b * S), "transport", label, subject)


def test_detected_split_merged_and_errors_follow_the_stated_rules() -> None:
    ann = [transport(1.0, 3.0), transport(5.0, 7.0, "NC"), Annotation(7.5, 8.5, "return", ""),
           transport(10.0, 12.0)]
    ann[2] = Annotation(round(7.5 * S), round(8.5 * S), "return", "")
    segs = [span(1.1, 2.9),  # detected, 0.1 s late, 0.1 s early
            span(5.0, 5.9), span(6.1, 7.0),  # split in two halves: each covers 45 %, neither half
            span(9.9, 13.0)]  # detected
    m = match_transports(segs, ann)
    assert [x.detected for x in m] == [True, False, True]
    assert [x.pieces for x in m] == [1, 2, 1]
    assert m[0].start_error_s == pytest.approx(0.1) and m[0].end_error_s == pytest.approx(-0.1)
    merged = match_transports([span(5.0, 8.6)], ann)
    assert merged[1].detected and merged[1].merged  # the same segment covers the return too


def test_false_segments_and_rest_time() -> None:
    ann = [transport(1.0, 3.0), transport(5.0, 7.0)]
    assert false_segments([span(1.5, 2.5), span(3.5, 4.6), span(8.0, 9.5)], ann) == 2
    assert rest_seconds(ann, 0, 10 * S) == pytest.approx(6.0)
    assert rest_seconds([transport(1.0, 3.0), transport(2.0, 4.0)], 0, 10 * S) == pytest.approx(7.0)


def test_duration_ratio_is_careful_over_not_careful_medians() -> None:
    ann = [transport(0, 2, "C"), transport(3, 5, "C"), transport(6, 7, "NC"), transport(8, 9, "NC")]
    m = match_transports([span(0, 2), span(3, 5.2), span(6, 7), span(8, 9.2)], ann)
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


def test_ideal_segments_cut_the_true_speed_at_tau_with_the_one_second_rule() -> None:
    stamps = (np.arange(0, 150) * S // 15).astype(np.int64)
    speed = np.zeros(150)
    speed[15:45] = 80.0  # 2 s movement
    speed[60:70] = 80.0  # 0.67 s: dropped
    speed[90:130] = 3.0  # below tau
    assert segments_of(stamps, speed, 5.25) == [(int(stamps[15]), int(stamps[45]))]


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
