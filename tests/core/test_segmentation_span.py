"""follow_span_s: a followed movement takes the span of every blob's movement around it, within the limit."""

from __future__ import annotations

import numpy as np

from carefulness_ros.core.early import Cancellation, FinalSegment, Prefix, early_events, early_labels
from carefulness_ros.core.segmentation import SegmentationConfig, Segmenter

NS = 1_000_000_000
P = NS // 15
SPAN = SegmentationConfig(follow_fallback=False, follow_span_s=1.0)


def series(*parts: tuple[int, float]) -> np.ndarray:
    return np.concatenate([np.full(n, v, np.float32) for n, v in parts])


def run(config: SegmentationConfig, followed, every) -> list[tuple[int, object]]:
    """(index of the sample that published it, segment) for each movement."""
    segmenter = Segmenter(config)
    out = []
    for i, (v, a) in enumerate(zip(followed, every, strict=True)):
        s = segmenter.update(i * P, float(v), float(a))
        if s is not None:
            out.append((i, s))
    return out


def spans(published) -> list[tuple[int, int]]:
    return [(s.start_ns // P, s.end_ns // P) for _, s in published]


def test_the_movement_starts_and_ends_where_every_blobs_speed_rose_and_fell() -> None:
    # every blob's V(t) rises 8 samples before the followed one and falls 5 samples after it
    followed = series((20, 0.1), (8, 0.1), (20, 40.0), (5, 0.1), (20, 0.1))
    every = series((20, 0.1), (8, 15.0), (20, 45.0), (5, 15.0), (20, 0.1))
    published = run(SPAN, followed, every)
    assert spans(published) == [(19, 53)]  # every blob's onset lead-in (19) to its first sample below tau (53)
    index, segment = published[0]
    assert index == 53 and segment.ended_by_ns == 53 * P  # published when every blob's V(t) fell
    assert segment.speeds.tolist() == series((1, 0.1), (8, 15.0), (20, 40.0), (5, 15.0)).tolist()  # added: every blob's
    # off, the followed movement as the followed V(t) cut it
    assert spans(run(SegmentationConfig(follow_fallback=False, follow_span_s=0.0), followed, every)) == [(27, 48)]


def test_every_blobs_speed_that_rose_long_before_moves_no_start() -> None:
    # a passer-by holds every blob's V(t) above tau 2 s before the arm moves: the start stays the followed one
    followed = series((10, 0.1), (30, 0.1), (20, 40.0), (20, 0.1))
    every = series((10, 0.1), (30, 12.0), (20, 45.0), (20, 0.1))
    published = run(SPAN, followed, every)
    assert spans(published) == [(39, 60)]
    assert published[0][1].speeds.tolist() == series((1, 0.1), (20, 40.0)).tolist()


def test_every_blobs_speed_that_runs_on_past_the_limit_leaves_the_end_as_it_was_and_costs_the_limit() -> None:
    followed = series((10, 0.1), (20, 40.0), (40, 0.1))
    every = series((10, 0.1), (20, 45.0), (25, 12.0), (15, 0.1))
    published = run(SPAN, followed, every)
    assert spans(published) == [(9, 30)]
    index, segment = published[0]
    # the wait ends at the first sample more than 1 s after the followed end
    assert index == 46 and segment.ended_by_ns == 46 * P
    assert len(segment.speeds) == 21


def test_the_movement_before_bounds_how_far_back_a_start_goes() -> None:
    # every blob's V(t) dips at sample 24 and then runs on over the end of the first followed movement (30) into
    # the second one (rising at 36): the second starts after the first's end, not where every blob's rose (25)
    followed = series((10, 0.1), (20, 40.0), (6, 0.1), (20, 40.0), (10, 0.1))
    every = series((10, 0.1), (14, 45.0), (1, 0.1), (31, 45.0), (10, 0.1))
    published = run(SPAN, followed, every)
    assert spans(published) == [(9, 30), (31, 56)]
    # every blob's V(t) did not fall within 1 s of the first end: that one is published as it ended, 1 s on
    assert [i for i, _ in published] == [46, 56]


def test_with_the_same_series_nothing_changes() -> None:
    # without follow_radius speed_all is speed: the every-blob rule sees the same movements
    v = series((10, 0.1), (20, 30.0), (8, 0.1), (30, 12.0), (5, 0.1), (16, 50.0), (10, 0.1))
    plain = run(SegmentationConfig(follow_fallback=False, follow_span_s=0.0), v, v)
    assert [(i, s.start_ns, s.end_ns, s.speeds.tolist()) for i, s in run(SPAN, v, v)] == \
        [(i, s.start_ns, s.end_ns, s.speeds.tolist()) for i, s in plain]


def test_reset_while_waiting_still_publishes_the_movement() -> None:
    followed = series((10, 0.1), (20, 40.0), (3, 0.1))
    every = series((10, 0.1), (20, 45.0), (3, 12.0))
    segmenter = Segmenter(SPAN)
    assert [segmenter.update(i * P, float(v), float(a)) for i, (v, a) in enumerate(zip(followed, every, strict=True))] \
        == [None] * 33  # waiting for every blob's V(t) to fall
    segmenter.reset()
    out = segmenter.update(100 * P, 0.1, 0.1)
    assert out is not None and (out.start_ns // P, out.end_ns // P) == (9, 30)


def test_provisional_labels_follow_the_widened_movement_and_end_with_its_final() -> None:
    speeds = series((20, 0.1), (8, 0.1), (20, 40.0), (5, 0.1), (20, 0.1))
    every = series((20, 0.1), (8, 15.0), (20, 45.0), (5, 15.0), (20, 0.1))
    stamps = np.arange(len(speeds), dtype=np.int64) * P + 7 * NS
    events = early_events(stamps, speeds, SPAN, speeds_all=every)
    finals = [e.segment for e in events if isinstance(e, FinalSegment)]
    assert len(finals) == 1
    prefixes = [e for e in events if isinstance(e, Prefix)]
    assert prefixes and {p.start_ns for p in prefixes} == {finals[0].start_ns}  # one series, the widened start
    assert max(p.stamp_ns for p in prefixes) > int(stamps[48])  # it went on while every blob's V(t) ran on
    assert not [e for e in events[1:] if isinstance(e, Cancellation)]
    labels = early_labels(events, lambda prefix: ("C", 0.7))
    assert labels and not [lab for lab in labels if lab.cancelled]


def test_repeated_and_backwards_stamps_do_not_enter_the_moved_start() -> None:
    followed = series((20, 0.1), (8, 0.1), (20, 40.0), (5, 0.1), (20, 0.1))
    every = series((20, 0.1), (8, 15.0), (20, 45.0), (5, 15.0), (20, 0.1))
    segmenter = Segmenter(SPAN)
    out = []
    for i, (v, a) in enumerate(zip(followed, every, strict=True)):
        for _ in range(2 if 20 <= i < 28 else 1):  # every sample of every blob's rise arrives twice
            s = segmenter.update(i * P, float(v), float(a))
            if s is not None:
                out.append(s)
    assert [(s.start_ns // P, s.end_ns // P) for s in out] == [(19, 53)]
    assert len(out[0].speeds) == 34 and len(set(out[0].speeds[:9].tolist())) == 2  # each stamp once
