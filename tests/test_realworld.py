"""Real footage nobody here made: segments only while the arm moves; stills, cuts and compression do no harm."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from carefulness_ros.core.front_end import FrontEndConfig
from carefulness_ros.core.segmentation import SegmentationConfig
from carefulness_ros.io.extract import extract, segment_series
from carefulness_ros.io.video import import_video
from tests.conftest import cli, realworld

# When the arm is in the scene and moving, read off the clip frame by frame (seconds from the first frame;
# the fourth movement ends at 24.7 s: the forearm is still leaving the top left corner at 24.6 s).
BOTTLE_MOVING = [(5.8, 7.4), (11.2, 13.5), (15.8, 18.1), (21.9, 24.7), (27.2, 29.1), (30.8, 32.2), (34.5, 37.1)]
TOLERANCE_S = 0.4
# a segment starts onset_lead_samples before V crossed tau, on purpose (the onset of a movement is slower than
# any threshold, core/segmentation.py): that lead may reach before the motion the eye reads off the clip
LEAD_S = SegmentationConfig().onset_lead_samples / 15.0


def _inside_motion(start: float, end: float) -> bool:
    return any(s - TOLERANCE_S - LEAD_S <= start and end <= e + TOLERANCE_S for s, e in BOTTLE_MOVING)


@pytest.fixture(scope="module")
def bottle_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bottle clip imported once for the tests that extract it under different front ends."""
    bag = tmp_path_factory.mktemp("realworld") / "bottle"
    import_video(realworld("bottle-detection.mp4"), bag, progress=False)
    return bag


@pytest.mark.parametrize("region", [{"reversal_test": False}, {}], ids=["no-reversal-test", "reversal-test"])
def test_every_blobs_speed_on_the_bottle_clip_gives_segments_only_while_the_arm_moves(
        bottle_bag: Path, region: dict[str, object]) -> None:
    """V(t) over every moving blob (following off), with and without the reversal test."""
    config = FrontEndConfig()
    config = dataclasses.replace(config, region=dataclasses.replace(config.region, follow_radius=0.0, **region),
                                 segmentation=dataclasses.replace(config.segmentation, follow_fallback=False))
    f = extract(bottle_bag, config, use_cache=False)
    spans = [((s.start_ns - f.origin_ns) / 1e9, (s.end_ns - f.origin_ns) / 1e9) for s in f.segments]
    assert all(_inside_motion(a, b) for a, b in spans), spans  # none in the still periods
    # exactly one segment for each arm movement
    assert [sum(a < e and b > s for a, b in spans) for s, e in BOTTLE_MOVING] == [1] * len(BOTTLE_MOVING), spans


def test_following_the_hand_without_the_fallback_loses_a_movement_that_starts_elsewhere(bottle_bag: Path) -> None:
    """region.follow_radius alone on real footage where the arm enters and leaves the picture: still nothing in
    the still periods, at most one segment per movement, but movements that start away from where the arm last
    left are lost (docs/front_end.md)."""
    config = FrontEndConfig()
    config = dataclasses.replace(config, segmentation=dataclasses.replace(config.segmentation, follow_fallback=False))
    assert config.region.follow_radius > 0
    f = extract(bottle_bag, config, use_cache=False)
    spans = [((s.start_ns - f.origin_ns) / 1e9, (s.end_ns - f.origin_ns) / 1e9) for s in f.segments]
    assert all(_inside_motion(a, b) for a, b in spans), spans
    found = [sum(a < e and b > s for a, b in spans) for s, e in BOTTLE_MOVING]
    assert max(found) == 1 and sum(found) >= 6, spans  # 6 of 7 when this was written (the first is lost)


def test_the_default_front_end_gives_one_segment_per_arm_movement_on_the_bottle_clip(bottle_bag: Path) -> None:
    """The default front end: follow_radius plus the fallback to every blob's movements that the followed V(t)
    did not see, which gives back the movement that follow_radius alone loses."""
    f = extract(bottle_bag, FrontEndConfig(), use_cache=False)
    spans = [((s.start_ns - f.origin_ns) / 1e9, (s.end_ns - f.origin_ns) / 1e9) for s in f.segments]
    assert all(_inside_motion(a, b) for a, b in spans), spans
    assert [sum(a < e and b > s for a, b in spans) for s, e in BOTTLE_MOVING] == [1] * len(BOTTLE_MOVING), spans
    assert f.counters["segmentation_fallback_segments"] >= 1
    # the span (segmentation.follow_span_s) moved boundaries here; on the clip at its native size (the importer's
    # default) they stay as near to where the eye reads them as without it: about 0.14 s a boundary either way
    assert f.counters["segmentation_span_starts"] + f.counters["segmentation_span_ends"] >= 1
    without = segment_series(f, dataclasses.replace(FrontEndConfig().segmentation, follow_span_s=0.0))
    spans_without = [((s.start_ns - f.origin_ns) / 1e9, (s.end_ns - f.origin_ns) / 1e9) for s in without.segments]
    assert len(spans_without) == len(BOTTLE_MOVING)
    errors = (_boundary_error(spans), _boundary_error(spans_without))
    assert max(errors) < 0.15 * 2 * len(BOTTLE_MOVING) and errors[0] < errors[1] + 0.1, (errors, spans, spans_without)


def _boundary_error(spans: list[tuple[float, float]]) -> float:
    """Sum of |start − eye-read start| + |end − eye-read end| over the movements, each matched by overlap."""
    total = 0.0
    for s, e in BOTTLE_MOVING:
        a, b = next((a, b) for a, b in spans if a < e and b > s)
        total += abs(a - s) + abs(b - e)
    return total


def test_bottle_clip_evaluates_without_error(tmp_path: Path, random_model: Path) -> None:
    bag = tmp_path / "bottle"
    result = cli("import-video", str(realworld("bottle-detection.mp4")), str(bag))
    assert result.returncode == 0, result.stderr
    out = tmp_path / "r.json"
    result = cli("evaluate", str(bag), "--model", str(random_model), "--json", str(out))
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert data["annotated"] is False
    assert all(_inside_motion(s["start_s"], s["end_s"]) for s in data["segments"])


def test_short_sign_language_clips_run_through_the_stages(tmp_path: Path) -> None:
    for name in ("book.mkv", "milk.mkv", "walk.mkv"):
        bag = tmp_path / name
        frames, duration = import_video(realworld(name), bag, progress=False)
        f = extract(bag, use_cache=False)
        assert frames >= 50 and abs(duration - frames / 30.0) < 0.05  # 30 fps clips of 1.7-4 s
        assert len(f.stamps) >= int(duration * 15) - 3  # the 15 Hz series, no sample lost
        assert all(s.duration_s >= 1.0 for s in f.segments)
