"""Velocity stage: Eq. 1, the moving region under camera noise and compression."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from carefulness_ros.core.errors import ConfigError
from carefulness_ros.core.flow import OpticalFlowStage
from carefulness_ros.core.segmentation import Segmenter
from carefulness_ros.core.velocity import FOLLOW_SETTLE_SAMPLES, RegionConfig, VelocityStage, tangential_velocity

NS = 1_000_000_000


def test_tangential_velocity_is_equation_1() -> None:
    assert tangential_velocity(3.0, 4.0, 0.0) == pytest.approx(5.0)
    assert tangential_velocity(0.0, 0.0, 1 / 15) == pytest.approx(1 / 15)


def test_no_moving_region_gives_zero_components() -> None:
    stage = VelocityStage()
    sample = stage.update(0, np.zeros((240, 320, 2), np.float32), 1 / 15)
    assert (sample.u, sample.v, sample.moving_fraction) == (0.0, 0.0, 0.0)
    assert sample.speed == pytest.approx(1 / 15)


def test_a_coherent_moving_patch_reads_as_its_speed() -> None:
    flow = np.zeros((240, 320, 2), np.float32)
    flow[100:160, 100:180] = (30.0, -40.0)
    sample = VelocityStage().update(0, flow, 1 / 15)
    assert sample.u == pytest.approx(30.0)
    assert sample.v == pytest.approx(-40.0)
    assert sample.speed == pytest.approx(50.0, rel=1e-3)
    assert sample.moving_fraction == pytest.approx(60 * 80 / (240 * 320))
    # rows 100-159, columns 100-179: centroid at (139.5, 129.5) px, an 80 x 60 px box
    assert sample.geometry == pytest.approx((60 * 80 / (240 * 320), 139.5 / 320, 129.5 / 240, 80 / 320, 60 / 240))


def test_no_moving_region_has_no_geometry() -> None:
    assert VelocityStage().update(0, np.zeros((240, 320, 2), np.float32), 1 / 15).geometry == (0.0,) * 5


def test_isolated_noise_pixels_are_not_a_moving_region() -> None:
    rng = np.random.default_rng(0)
    flow = np.zeros((240, 320, 2), np.float32)
    ys, xs = rng.integers(0, 240, 300), rng.integers(0, 320, 300)
    flow[ys, xs] = (80.0, 0.0)
    assert VelocityStage().update(0, flow, 1 / 15).moving_fraction == 0.0


def test_non_finite_flow_is_cleaned_and_counted() -> None:
    flow = np.zeros((240, 320, 2), np.float32)
    flow[:10, :10] = np.nan
    flow[50:100, 50:100] = (np.inf, 0.0)
    stage = VelocityStage()
    sample = stage.update(0, flow, 1 / 15)
    assert np.isfinite(sample.speed)
    assert stage.counters.non_finite_flows == 1


def test_release_threshold_above_start_threshold_is_refused() -> None:
    with pytest.raises(ConfigError, match="release_threshold"):
        RegionConfig(magnitude_threshold=10.0, release_threshold=15.0)


@pytest.mark.parametrize(("sigma", "quality"), [(3.0, 75), (5.0, 60)])
def test_a_still_noisy_jpeg_scene_gives_no_segment(sigma: float, quality: int) -> None:
    rng = np.random.default_rng(1)
    scene = np.full((240, 320, 3), 120, np.uint8)
    cv2.rectangle(scene, (40, 130), (280, 240), (90, 110, 140), -1)
    cv2.circle(scene, (160, 70), 30, (60, 80, 200), -1)
    texture = cv2.GaussianBlur(rng.normal(0, 6, (240, 320)).astype(np.float32), (0, 0), 1.2)
    scene = np.clip(scene + texture[..., None], 0, 255).astype(np.uint8)
    flow, velocity, segmenter = OpticalFlowStage(), VelocityStage(), Segmenter()
    rest = []
    for i in range(300):  # 10 s at 30 fps
        noisy = np.clip(scene + rng.normal(0, sigma, scene.shape), 0, 255).astype(np.uint8)
        _, buf = cv2.imencode(".jpg", noisy, [cv2.IMWRITE_JPEG_QUALITY, quality])
        sample = flow.update(round(i * NS / 30), cv2.imdecode(buf, cv2.IMREAD_COLOR))
        if sample is None:
            continue
        v = velocity.update(sample.stamp_ns, sample.flow, sample.dt_s)
        rest.append(v.speed)
        assert segmenter.update(v.stamp_ns, v.speed) is None
    assert np.median(rest) < 5.25
    assert segmenter.counters.segments == 0


def _toggling_bar(frames: int) -> list[np.ndarray]:
    """A bright diagonal bar drawn in whole pixels, one pixel to the right on every other frame: an edge that
    flickers in place as a resting arm's does when it sways by less than a pixel."""
    out = []
    for i in range(frames):
        image = np.full((240, 320, 3), 90, np.uint8)
        shift = i % 2
        pts = np.array([[100 + shift, 60], [112 + shift, 60], [202 + shift, 180], [190 + shift, 180]], np.int32)
        cv2.fillConvexPoly(image, pts, (220, 220, 220), lineType=cv2.LINE_8)
        out.append(image)
    return out


def _run(frames: list[np.ndarray], config: RegionConfig, fps: float = 15.0) -> tuple[list[float], list[float]]:
    """V(t) of the frames after 10 at rest, and the durations of the segments cut from it."""
    flow, velocity, segmenter = OpticalFlowStage(), VelocityStage(config), Segmenter()
    speeds, durations = [], []
    frames = [frames[0]] * 10 + frames  # the scene at rest first: the segmenter waits for rest
    for i, image in enumerate(frames):
        sample = flow.update(round(i * NS / fps), image)
        if sample is None:
            continue
        v = velocity.update(sample.stamp_ns, sample.flow, sample.dt_s)
        if i >= 10:
            speeds.append(v.speed)
        if (segment := segmenter.update(v.stamp_ns, v.speed)) is not None:
            durations.append(segment.duration_s)
    for k in range(20):  # then nothing moves: an open movement ends
        stamp = round((len(frames) + k) * NS / fps)
        v = velocity.update(stamp, np.zeros((240, 320, 2), np.float32), 1 / fps)
        if (segment := segmenter.update(v.stamp_ns, v.speed)) is not None:
            durations.append(segment.duration_s)
    return speeds, durations


def test_an_edge_toggling_in_place_is_a_movement_without_the_reversal_test_and_none_with_it() -> None:
    frames = _toggling_bar(45)  # 3 s at 15 Hz
    speeds, segments = _run(frames, RegionConfig(reversal_test=False))
    assert np.mean(np.array(speeds) > 5.25) > 0.9 and len(segments) == 1  # 15 px/s for 3 s: a movement
    speeds, segments = _run(frames, RegionConfig(reversal_test=True))
    assert np.mean(np.array(speeds) > 5.25) < 0.1 and segments == []  # only the first toggle passes


def test_the_reversal_test_keeps_a_patch_that_moves_on_and_turns_back() -> None:
    rng = np.random.default_rng(2)
    texture = rng.integers(40, 220, (60, 60, 3)).astype(np.uint8)
    texture = cv2.GaussianBlur(texture, (0, 0), 1.5)
    frames = []
    for i in range(60):  # 2 s to the right at 60 px/s, 2 s back
        x = 60 + round(4 * (i if i < 30 else 60 - i))
        image = np.full((240, 320, 3), 100, np.uint8)
        image[90:150, x:x + 60] = texture
        frames.append(image)
    plain, plain_segments = _run(frames, RegionConfig(reversal_test=False))
    tested, tested_segments = _run(frames, RegionConfig(reversal_test=True))
    assert np.mean(np.array(plain) > 5.25) > 0.9 and plain_segments == [pytest.approx(4.0, abs=0.15)]
    # the same speeds wherever the patch keeps its direction; only the sample of the turn is lost
    assert np.sum(np.abs(np.array(tested) - np.array(plain)) > 1e-3) == 1
    # so a turn without a stop (a real hand stops to turn, and tau cuts there anyway) cuts it into its strokes
    assert tested_segments == [pytest.approx(2.0, abs=0.15)] * 2


def test_reset_forgets_the_previous_flow() -> None:
    flow = np.zeros((240, 320, 2), np.float32)
    flow[100:160, 100:180] = (30.0, 0.0)
    stage = VelocityStage(RegionConfig(reversal_test=True))
    stage.update(0, flow, 1 / 15)
    assert stage.update(NS // 15, -flow, 1 / 15).moving_fraction == 0.0  # straight back: left out
    stage.reset()
    assert stage.update(2 * NS // 15, flow, 1 / 15).moving_fraction > 0.0  # nothing to compare with
    assert stage.mask is not None and stage.mask.sum() == 60 * 80


def test_the_reversal_test_compares_only_with_the_sample_just_before() -> None:
    flow = np.zeros((240, 320, 2), np.float32)
    flow[100:160, 100:180] = (30.0, 0.0)
    stage = VelocityStage(RegionConfig(reversal_test=True))
    stage.update(0, flow, 1 / 15)
    assert stage.update(NS, -flow, 1 / 15).moving_fraction > 0.0  # a second later: not a toggle, a new motion
    assert stage.update(NS + NS // 15, flow, 1 / 15).moving_fraction == 0.0  # the next sample: straight back


def _blobs(*boxes: tuple[int, int, int, int, float]) -> np.ndarray:
    """A flow field with a rightward-moving rectangle per (x, y, w, h, speed px/s)."""
    flow = np.zeros((240, 320, 2), np.float32)
    for x, y, w, h, speed in boxes:
        flow[y:y + h, x:x + w] = (speed, 0.0)
    return flow


HAND = (40, 150, 40, 30, 120.0)  # a fast blob low on the left: the hand moving
WALKER = (250, 20, 20, 60, 40.0)  # a slower blob high on the right: someone walking by far away
DT = 1 / 15


def _following(config: RegionConfig, *boxes: tuple[int, int, int, int, float]) -> VelocityStage:
    """A stage that has seen the boxes move for FOLLOW_SETTLE_SAMPLES samples (stamps 0, 1/15 s, ...)."""
    stage = VelocityStage(config)
    for i in range(FOLLOW_SETTLE_SAMPLES):
        assert stage.follow is None
        stage.update(i * NS // 15, _blobs(*boxes), DT)  # nothing followed yet: every blob counts
    return stage


def test_follow_radius_ignores_motion_away_from_the_hand_at_rest_and_while_it_moves() -> None:
    stage = _following(RegionConfig(follow_radius=30.0), HAND)
    assert stage.follow == pytest.approx((59.5, 164.5))  # the hand's centre
    t = FOLLOW_SETTLE_SAMPLES * NS // 15
    rest = stage.update(t, _blobs(WALKER), DT)  # the hand stops, the walker goes on
    assert rest.speed == pytest.approx(DT) and rest.moving_fraction == 0.0
    both = stage.update(t + NS // 15, _blobs(HAND, WALKER), DT)  # the hand moves again, the walker too
    assert both.speed == pytest.approx(120.0, rel=1e-3)
    assert both.moving_fraction == pytest.approx(40 * 30 / (240 * 320))  # the walker's blob is not in the region
    assert stage.mask is not None and stage.mask[20:80, 250:270].sum() == 0
    # without the rule the walker holds V(t) above tau at rest
    plain = VelocityStage(RegionConfig())
    plain.update(0, _blobs(HAND), DT)
    assert plain.update(NS // 15, _blobs(WALKER), DT).speed == pytest.approx(40.0, rel=1e-3)


def test_follow_radius_keeps_the_blobs_within_the_radius_and_moves_the_point_after_settling() -> None:
    stage = _following(RegionConfig(follow_radius=30.0), HAND)
    t = FOLLOW_SETTLE_SAMPLES * NS // 15
    beside = (100, 150, 20, 30, 50.0)  # starts 40.5 px right of the followed point (59.5, 164.5)
    far = (150, 150, 20, 30, 50.0)
    assert stage.update(t, _blobs(beside, far), DT).moving_fraction == 0.0
    close = (85, 140, 20, 30, 50.0)  # starts 25.5 px right of it
    for i in range(FOLLOW_SETTLE_SAMPLES):
        sample = stage.update(t + (i + 1) * NS // 15, _blobs(close, far), DT)
        assert sample.moving_fraction == pytest.approx(20 * 30 / (240 * 320))
        # the point stays until the kept region has moved FOLLOW_SETTLE_SAMPLES samples in a row
        assert stage.follow == pytest.approx((94.5, 154.5) if i == FOLLOW_SETTLE_SAMPLES - 1 else (59.5, 164.5))


def test_a_flicker_shorter_than_the_settling_does_not_move_the_point() -> None:
    stage = _following(RegionConfig(follow_radius=30.0), HAND)
    t = FOLLOW_SETTLE_SAMPLES * NS // 15
    flicker = (70, 180, 20, 20, 30.0)  # near the hand, after a rest: two samples, then rest again
    stage.update(t, _blobs(), DT)
    for i in range(FOLLOW_SETTLE_SAMPLES - 1):
        assert stage.update(t + (i + 1) * NS // 15, _blobs(flicker), DT).moving_fraction > 0  # kept: it is near
    stage.update(t + FOLLOW_SETTLE_SAMPLES * NS // 15, _blobs(), DT)
    assert stage.follow == pytest.approx((59.5, 164.5))


def test_follow_radius_gives_up_a_point_after_follow_timeout_s_of_motion_only_elsewhere() -> None:
    stage = _following(RegionConfig(follow_radius=30.0, follow_timeout_s=1.0), HAND)
    t = FOLLOW_SETTLE_SAMPLES * NS // 15
    kept = [stage.update(t + i * NS // 15, _blobs(WALKER), DT).moving_fraction > 0 for i in range(20)]
    # the walker alone: ignored for 1 s after its first sample, then kept (and followed once it has settled)
    assert kept == [False] * 15 + [True] * 5
    assert stage.follow is not None and stage.follow[0] > 250


def test_follow_radius_forgets_the_point_after_a_gap_and_on_reset() -> None:
    config = RegionConfig(follow_radius=30.0, follow_timeout_s=1.0)
    stage = _following(config, HAND)
    gap = 3 * NS  # over follow_timeout_s without a frame: the person may be anywhere
    assert stage.update(gap, _blobs(WALKER), DT).moving_fraction > 0 and stage.follow is None
    stage = _following(config, HAND)
    stage.reset()
    assert stage.follow is None
    assert stage.update(0, _blobs(WALKER), DT).moving_fraction > 0


def test_follow_radius_off_keeps_every_blob() -> None:
    sample = VelocityStage(RegionConfig()).update(0, _blobs(HAND, WALKER), DT)
    assert sample.moving_fraction == pytest.approx((40 * 30 + 20 * 60) / (240 * 320))
    assert VelocityStage(RegionConfig()).follow is None


def test_a_hand_leaving_the_picture_is_not_followed() -> None:
    """A point within follow_radius of the border is given up: the hand may come back anywhere."""
    edge = (0, 100, 25, 30, 120.0)  # the fast part 12 px from the left border
    stage = _following(RegionConfig(follow_radius=30.0), edge)
    assert stage.follow is None
    t = FOLLOW_SETTLE_SAMPLES * NS // 15
    assert stage.update(t, _blobs(WALKER), DT).moving_fraction > 0  # nothing followed: every blob counts


def test_speed_all_is_every_blobs_speed_where_follow_radius_leaves_some_out() -> None:
    stage = _following(RegionConfig(follow_radius=30.0), HAND)
    t = FOLLOW_SETTLE_SAMPLES * NS // 15
    rest = stage.update(t, _blobs(WALKER), DT)  # the followed region is still, the walker moves
    assert rest.speed == pytest.approx(DT) and rest.speed_all == pytest.approx(40.0, rel=1e-3)
    both = stage.update(t + NS // 15, _blobs(HAND, WALKER), DT)
    assert both.speed == pytest.approx(120.0, rel=1e-3)
    assert both.speed_all == pytest.approx(120.0, rel=1e-3)  # the 0.9 quantile of both blobs: the hand's speed
    assert stage.follow == pytest.approx((59.5, 164.5))  # reading every blob leaves the followed point alone
    alone = stage.update(t + 2 * NS // 15, _blobs(HAND), DT)
    assert alone.speed_all is None  # nothing left out: the same as speed
    assert VelocityStage(RegionConfig()).update(0, _blobs(HAND, WALKER), DT).speed_all is None
