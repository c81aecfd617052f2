"""The segmentation node with follow_fallback: a movement only every blob's V(t) (speed_all) carries is kept."""

from __future__ import annotations

import pytest
from carefulness_msgs.msg import MotionSegment, TangentialVelocity

from carefulness_ros.core.segmentation import SegmentationCounters
from carefulness_ros.ros import qos
from carefulness_ros.ros.segmentation import SegmentationNode
from tests.ros.harness import ros

NS = 1_000_000_000
pytestmark = pytest.mark.ros

# the followed V(t) sees the first movement; the second began away from the followed point
FOLLOWED = [0.1] * 10 + [40.0] * 20 + [0.1] * 40 + [0.1] * 5
EVERY = [0.1] * 10 + [40.0] * 20 + [0.1] * 15 + [30.0] * 25 + [0.1] * 5


def _segments(args: list[str], followed: list[float] = FOLLOWED, every: list[float] = EVERY,
              expected: int = 2) -> tuple[list[MotionSegment], SegmentationCounters]:
    with ros(args) as h:
        node = h.add(SegmentationNode(context=h.context))
        out = h.collect(MotionSegment, "carefulness/segments", qos.STAGE)
        pub = h.publisher(TangentialVelocity, "carefulness/velocity", qos.STAGE)
        h.publish_speeds(pub, followed, speeds_all=every)
        h.spin_until(lambda: len(out) >= expected, timeout=3.0)
        counters = node._stage.counters  # what the diagnostics report
        return [*out], counters


def test_the_node_keeps_the_movement_only_speed_all_carries() -> None:
    out, counters = _segments(["test"])  # follow_fallback is on by default
    assert [(s.start.sec * NS + s.start.nanosec, len(s.speed)) for s in out] == [(9 * NS // 15, 21),
                                                                                 (44 * NS // 15, 26)]
    assert [s.sequence for s in out] == [1, 2] and counters.fallback_segments == 1


def test_without_follow_fallback_the_node_reads_speed_only() -> None:
    out, counters = _segments(["test", "--ros-args", "-p", "segmentation.follow_fallback:=false"])
    assert len(out) == 1 and counters.fallback_segments == 0


# every blob's V(t) rises 8 samples before the followed one and falls 5 samples after it
SPAN_FOLLOWED = [0.1] * 20 + [0.1] * 8 + [40.0] * 20 + [0.1] * 25
SPAN_EVERY = [0.1] * 20 + [15.0] * 8 + [45.0] * 20 + [15.0] * 5 + [0.1] * 20


@pytest.mark.parametrize(("span", "expected"), [("1.0", (19, 53)), ("0.0", (27, 48))])
def test_the_node_gives_a_followed_movement_every_blobs_span(span: str, expected: tuple[int, int]) -> None:
    out, counters = _segments(["test", "--ros-args", "-p", f"segmentation.follow_span_s:={span}"], SPAN_FOLLOWED,
                              SPAN_EVERY, expected=1)
    assert len(out) == 1
    start = out[0].start.sec * NS + out[0].start.nanosec
    assert (round(start * 15 / NS), len(out[0].speed)) == (expected[0], expected[1] - expected[0])
    assert (counters.span_starts, counters.span_ends) == ((1, 1) if span == "1.0" else (0, 0))
