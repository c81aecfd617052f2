"""Optical-flow stage: known-answer speeds, decimation by stamps, sizes and stamps."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from carefulness_ros.core.errors import ConfigError
from carefulness_ros.core.flow import FlowConfig, OpticalFlowStage, to_gray
from carefulness_ros.core.velocity import VelocityStage

NS = 1_000_000_000


def textured(width: int = 640, height: int = 480, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = rng.random((height // 4, width // 4)).astype(np.float32)
    return (cv2.resize(cv2.GaussianBlur(noise, (0, 0), 1.0), (width, height)) * 255).astype(np.uint8)


def translated_stream(speed_px_s: float, fps: float, seconds: float, jitter_s: float = 0.0, seed: int = 0):
    """Frames of a large texture moving right at `speed_px_s` (in 320x240 pixels), with their stamps."""
    rng = np.random.default_rng(seed)
    big = textured(1600, 480, seed)
    scale = 2.0  # frames are 640x480, the stage works at 320x240
    t = 0.0
    while t < seconds:
        stamp = t + (rng.uniform(-jitter_s, jitter_s) if jitter_s and t > 0 else 0.0)
        shift = speed_px_s * stamp * scale
        m = np.float32([[1, 0, -shift], [0, 1, 0]])
        frame = cv2.warpAffine(big, m, (640, 480), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        yield round(stamp * NS), frame
        t += 1.0 / fps


# The whole image moving is what the change gate is not for (it measures the noise on the still part of the
# image); these known-answer tests of the flow itself turn it off. Gate tests are in test_change_gate.py.
WHOLE_FRAME = FlowConfig(change_gate=0.0)


@pytest.mark.parametrize(("fps", "jitter"), [(30.0, 0.0), (25.0, 0.0), (30.0, 0.004)])
def test_translation_speed_is_measured_within_5_percent_at_15_hz(fps: float, jitter: float) -> None:
    speed = 60.0
    flow_stage, velocity = OpticalFlowStage(WHOLE_FRAME), VelocityStage()
    speeds, stamps = [], []
    for stamp, frame in translated_stream(speed, fps, 3.0, jitter):
        sample = flow_stage.update(stamp, frame)
        if sample is not None:
            speeds.append(velocity.update(sample.stamp_ns, sample.flow, sample.dt_s).speed)
            stamps.append(sample.stamp_ns)
    rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / NS)
    assert rate == pytest.approx(15.0, rel=0.08)
    assert np.median(speeds) == pytest.approx(speed, rel=0.05)


def test_any_input_size_and_color_is_brought_to_320x240() -> None:
    stage = OpticalFlowStage()
    color = cv2.cvtColor(textured(1280, 720), cv2.COLOR_GRAY2BGR)
    assert stage.update(0, color) is None
    sample = stage.update(NS // 15, color)
    assert sample is not None
    assert sample.flow.shape == (240, 320, 2)
    assert sample.dt_s == pytest.approx(1 / 15)


def test_duplicate_backwards_and_gap_stamps_never_make_a_pair() -> None:
    stage = OpticalFlowStage()
    img = textured(320, 240)
    assert stage.update(NS, img) is None
    assert stage.update(NS, img) is None
    assert stage.counters.duplicate_stamps == 1
    assert stage.update(NS // 2, img) is None  # backwards: a new start
    assert stage.counters.backwards_resets == 1
    assert stage.update(NS // 2 + 5 * NS, img) is None  # a 5 s camera gap
    assert stage.counters.gaps == 1
    assert stage.update(NS // 2 + 5 * NS + NS // 15, img) is not None


def test_frames_are_decimated_by_stamp_not_by_count() -> None:
    stage = OpticalFlowStage()
    img = textured(320, 240)
    kept = sum(stage.update(round(i * NS / 60), img) is not None for i in range(120))  # 60 fps for 2 s
    assert kept == pytest.approx(29, abs=1)


def test_flow_configuration_is_validated() -> None:
    with pytest.raises(ConfigError, match="winsize"):
        FlowConfig(winsize=1)
    with pytest.raises(ConfigError, match="method"):
        FlowConfig(method="lucas")


def test_dis_method_measures_the_same_speed() -> None:
    flow_stage, velocity = OpticalFlowStage(FlowConfig(method="dis", change_gate=0.0)), VelocityStage()
    speeds = []
    for stamp, frame in translated_stream(60.0, 30.0, 2.0):
        sample = flow_stage.update(stamp, frame)
        if sample is not None:
            speeds.append(velocity.update(sample.stamp_ns, sample.flow, sample.dt_s).speed)
    assert np.median(speeds) == pytest.approx(60.0, rel=0.1)


def test_a_frame_rate_change_mid_stream_keeps_the_15_hz_series() -> None:
    stage = OpticalFlowStage()
    img = textured(320, 240)
    stamps, t = [], 0.0
    for fps, seconds in ((30.0, 2.0), (60.0, 2.0), (25.0, 2.0), (15.0, 2.0)):
        end = t + seconds
        while t < end - 1e-9:
            sample = stage.update(round(t * NS), img)
            if sample is not None:
                stamps.append(sample.stamp_ns)
                # at least one camera period, never across more than two feature periods
                assert 1 / 60 - 1e-6 <= sample.dt_s <= 2.1 / 15
            t += 1.0 / fps
    rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / NS)
    assert rate == pytest.approx(15.0, rel=0.1)


def test_the_stage_rounds_flow_to_half_floats_within_their_precision() -> None:
    """Offline and live see the same numbers: the stage itself rounds to what the FlowField carries."""
    (t0, a), _, (t1, b) = list(translated_stream(45.0, 30.0, 0.1))
    stage = OpticalFlowStage(WHOLE_FRAME)
    assert stage.update(t0, a) is None
    sample = stage.update(t1, b)
    assert sample is not None and sample.flow.dtype == np.float16
    gray_a, gray_b = (to_gray(x, 320, 240) for x in (a, b))
    exact = cv2.calcOpticalFlowFarneback(gray_a, gray_b, None, 0.5, 3, 15, 3, 5, 1.2, 0) / np.float32(sample.dt_s)
    error = np.abs(sample.flow.astype(np.float32) - exact)
    assert 0.0 < float(error.max()) <= float(np.abs(exact).max()) * 2.0**-11  # rounded, by half a unit at most


def test_the_fast_half_float_conversions_round_exactly_as_numpy() -> None:
    """to_half / to_float32 (OpenCV) must give numpy's bits, or offline features would drift from the model's."""
    from carefulness_ros.core.flow import to_float32, to_half

    every_half = np.arange(65536, dtype=np.uint16).view(np.float16).reshape(256, 128, 2)
    assert np.array_equal(to_float32(every_half), every_half.astype(np.float32), equal_nan=True)
    finite = every_half.astype(np.float32).ravel()
    finite = finite[np.isfinite(finite)]
    ordered = np.sort(finite)
    candidates = np.concatenate([finite, np.nextafter(finite, np.float32(np.inf)),
                                 np.nextafter(finite, np.float32(-np.inf)),
                                 (ordered[:-1] + ordered[1:]) / 2,  # ties: round to even
                                 np.array([65519.0, 65520.0, 1e6, -1e6, np.inf, -np.inf, np.nan, -0.0, 1e-9],
                                          np.float32)]).astype(np.float32)
    field = candidates[: candidates.size // 2 * 2].reshape(-1, 1, 2)
    with np.errstate(over="ignore"):
        expected = field.astype(np.float16)
    assert np.array_equal(to_half(field).view(np.uint16), expected.view(np.uint16))
