"""Change gate, brightness compensation and the region's speed: the front end's answers to noise on still
straight edges, flicker, compression, and limbs moving in opposite directions."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from carefulness_ros.core.flow import FlowConfig, OpticalFlowStage, match_brightness, match_tone
from carefulness_ros.core.front_end import FrontEndConfig, preset
from carefulness_ros.core.pipeline import FeaturePipeline
from carefulness_ros.core.velocity import RegionConfig, VelocityStage

NS = 1_000_000_000


def edge_scene(seed: int = 0) -> np.ndarray:
    """A light wall with long dark straight boards and a door frame (the aperture problem's worst case)."""
    rng = np.random.default_rng(seed)
    img = np.full((240, 320), 185, np.uint8)
    for y in (40, 75, 110):
        cv2.line(img, (10, y), (310, y), 35, 4, cv2.LINE_8)
    for x in (30, 290):
        cv2.line(img, (x, 0), (x, 200), 50, 5, cv2.LINE_8)
    cv2.rectangle(img, (0, 160), (320, 240), 120, -1)
    texture = cv2.GaussianBlur(rng.normal(0, 4, img.shape).astype(np.float32), (0, 0), 1.0)
    return np.clip(img + texture, 0, 255).astype(np.uint8)


def camera(img: np.ndarray, rng: np.random.Generator, sigma: float, quality: int, gain: float = 1.0) -> np.ndarray:
    noisy = np.clip(img.astype(np.float32) * gain + rng.normal(0, sigma, img.shape), 0, 255).astype(np.uint8)
    _, buf = cv2.imencode(".jpg", noisy, [cv2.IMWRITE_JPEG_QUALITY, quality])
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)


def rest_speeds(config_name: str, sigma: float, quality: int, flicker: float, seconds: float = 6.0) -> list[float]:
    rng = np.random.default_rng(3)
    scene = edge_scene()
    pipeline = FeaturePipeline(preset(config_name))
    speeds = []
    for i in range(int(seconds * 30)):
        t = i / 30
        gain = 1.0 + flicker * math.sin(2 * math.pi * 7.3 * t) + flicker * 0.5 * rng.normal()
        result = pipeline.update(round(t * NS), camera(scene, rng, sigma, quality, gain))
        if result is not None and result.velocity is not None:
            speeds.append(result.velocity.speed)
            assert result.segment is None
    return speeds


@pytest.mark.parametrize(("sigma", "quality", "flicker"), [(6.0, 30, 0.0), (3.0, 60, 0.05)])
def test_a_still_scene_of_straight_edges_under_noise_jpeg_and_flicker_reads_as_rest(
        sigma: float, quality: int, flicker: float) -> None:
    speeds = rest_speeds("default", sigma, quality, flicker)
    assert len(speeds) >= 85
    assert max(speeds) < 5.25, np.round(speeds, 1)


def test_without_the_gate_the_same_still_edges_move() -> None:
    """The case the gate exists for: with fixed low thresholds and no gate, noise moves the edges."""
    rng = np.random.default_rng(3)
    scene = edge_scene()
    ungated = OpticalFlowStage(FlowConfig(change_gate=0.0))
    gated = OpticalFlowStage(FlowConfig())
    region = VelocityStage(RegionConfig())
    ungated_region = VelocityStage(RegionConfig())
    moving_ungated = moving_gated = 0
    for i in range(90):
        frame = camera(scene, rng, 6.0, 30)
        a, b = ungated.update(round(i * NS / 30), frame), gated.update(round(i * NS / 30), frame)
        if a is not None and b is not None:
            moving_ungated += ungated_region.update(a.stamp_ns, a.flow, a.dt_s).speed > 5.25
            moving_gated += region.update(b.stamp_ns, b.flow, b.dt_s).speed > 5.25
    assert moving_gated == 0
    assert moving_ungated >= 10


def patch_stream(velocities: list[tuple[float, float]], seconds: float, still_s: float = 1.0, size: int = 60,
                 sigma: float = 3.0, seed: int = 0):
    """Textured patches sliding over a still noisy edge scene after `still_s` of rest, 30 fps."""
    rng = np.random.default_rng(seed)
    scene = edge_scene(seed).astype(np.float32)
    patch = cv2.resize(rng.random((size // 4, size // 4)).astype(np.float32), (size, size)) * 200 + 20
    for i in range(int(seconds * 30)):
        t = i / 30
        img = scene.copy()
        moving_t = max(0.0, t - still_s)
        for k, (vx, vy) in enumerate(velocities):
            x0 = 40 + 140 * k + vx * moving_t
            y0 = 90 + vy * moving_t
            m = np.float32([[1, 0, x0], [0, 1, y0]])
            warped = cv2.warpAffine(patch, m, (320, 240), flags=cv2.INTER_LINEAR, borderValue=-1.0)
            img = np.where(warped >= 0, warped, img)
        yield round(t * NS), t, np.clip(img + rng.normal(0, sigma, img.shape), 0, 255).astype(np.uint8)


def moving_speeds(velocities: list[tuple[float, float]], region: RegionConfig, size: int = 60) -> list[float]:
    flow, velocity = OpticalFlowStage(), VelocityStage(region)
    out = []
    for stamp, t, frame in patch_stream(velocities, 3.0, size=size):
        sample = flow.update(stamp, frame)
        if sample is not None:
            speed = velocity.update(sample.stamp_ns, sample.flow, sample.dt_s).speed
            if t > 1.3:
                out.append(speed)
    return out


def test_the_region_speed_follows_a_moving_object_on_a_still_noisy_background() -> None:
    speeds = moving_speeds([(45.0, 0.0)], RegionConfig())
    assert np.median(speeds) == pytest.approx(45.0, rel=0.1)


def test_limbs_moving_in_opposite_directions_do_not_cancel() -> None:
    opposite = [(40.0, 0.0), (-40.0, 0.0)]
    assert np.median(moving_speeds(opposite, RegionConfig())) == pytest.approx(40.0, rel=0.15)
    signed = np.median(moving_speeds(opposite, RegionConfig(region_speed="signed", follow_radius=0.0)))
    assert signed < 10.0  # the paper's signed mean over every blob: the two halves cancel


def test_a_large_movement_that_starts_in_a_still_scene_keeps_its_region() -> None:
    """A moving object covering 40 % of the image inflates the per-pair noise estimate; the level's slow rise
    keeps the still scene's threshold, so the movement is not gated away."""
    speeds = moving_speeds([(30.0, 0.0)], RegionConfig(), size=190)
    assert min(speeds) > 5.25
    assert np.median(speeds) == pytest.approx(30.0, rel=0.15)


def clipping_scene() -> np.ndarray:
    """The edge scene in colour with a bright box whose blue and green channels sit just under saturation."""
    img = cv2.cvtColor(edge_scene(), cv2.COLOR_GRAY2BGR).astype(np.float32)
    img[120:200, 200:260] = (245.0, 245.0, 170.0)  # BGR: a brighter exposure clips two of its channels
    return img


def colour_camera(img: np.ndarray, rng: np.random.Generator, gain: float) -> np.ndarray:
    """Per-channel gain and clipping (as a sensor), noise, JPEG, decoded grey (as the flow node decodes)."""
    noisy = np.clip(img * gain + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8)
    _, buf = cv2.imencode(".jpg", noisy, [cv2.IMWRITE_JPEG_QUALITY, 75])
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)


def flicker_speeds(moving: bool = False) -> list[float]:
    rng = np.random.default_rng(5)
    scene = clipping_scene()
    # every blob: the whole scene slides when moving, so following one point of it would measure the follow rule
    default = FrontEndConfig()
    pipeline = FeaturePipeline(dataclasses.replace(
        default, region=dataclasses.replace(default.region, follow_radius=0.0),
        segmentation=dataclasses.replace(default.segmentation, follow_fallback=False)))
    speeds = []
    for i in range(150):
        t = i / 30
        img = scene
        if moving:  # the bright box slides right at 45 px/s
            img = cv2.warpAffine(scene, np.float32([[1, 0, 45.0 * t - 60], [0, 1, 0]]), (320, 240),
                                 borderMode=cv2.BORDER_REPLICATE)
        gain = 1.0 + 0.09 * math.sin(2 * math.pi * 9.7 * t)  # mains flicker beating with the frame rate
        result = pipeline.update(round(t * NS), colour_camera(img, rng, gain))
        if result is not None and result.velocity is not None and t > 0.5:
            speeds.append(result.velocity.speed)
    return speeds


def test_a_bright_colour_clipping_in_one_channel_under_flicker_reads_as_rest_with_the_tone_curve() -> None:
    """One global gain cannot follow a colour whose red channel clips: its grey level brightens less, and the
    residual along its outline would move; the tone curve follows it (the gain's residual: the test below)."""
    tone = flicker_speeds()
    assert max(tone) < 5.25, np.round(tone, 1)


def test_the_tone_curve_keeps_the_speed_of_a_moving_bright_object_under_flicker() -> None:
    tone = flicker_speeds(moving=True)
    assert min(tone) > 5.25
    assert np.median(tone) == pytest.approx(45.0, rel=0.15)


def test_the_tone_curve_undoes_a_global_gain_and_a_bent_response() -> None:
    rng = np.random.default_rng(1)
    ramp = np.tile(np.linspace(5.0, 250.0, 320), (240, 1))  # every grey level present, as in a real scene
    previous = np.clip(ramp + rng.normal(0, 3.0, ramp.shape), 0, 255).astype(np.uint8)
    levels = previous.astype(np.float64)
    inner = (previous >= 16) & (previous <= 240)  # the ends have too few pixels to pin the curve
    def response(light: np.ndarray) -> np.ndarray:  # a camera's tone curve with a shoulder (concave)
        return 255.0 * (1.0 - np.exp(-light / 120.0)) / (1.0 - np.exp(-255.0 / 120.0))

    light = -120.0 * np.log(1.0 - levels / 255.0 * (1.0 - np.exp(-255.0 / 120.0)))
    darker = np.clip(response(0.85 * light), 0, 255)  # 15 % less exposure through the shoulder
    for current in (np.clip(levels * 0.93, 0, 255), darker):
        current8 = np.round(current).astype(np.uint8)
        tone = match_tone(previous, current8).astype(np.float64)
        assert np.abs(tone - current)[inner].max() <= 1.0
    gain = match_brightness(previous, current8).astype(np.float64)
    assert np.abs(gain - current)[inner].max() > 6  # what one gain leaves of the bent response
