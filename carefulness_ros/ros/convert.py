"""Stage results ↔ messages, written once for all nodes (tobytes in, frombuffer out)."""

from __future__ import annotations

from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from carefulness_msgs.msg import CarefulnessLabel, FlowField, MotionSegment, TangentialVelocity

from carefulness_ros.core.early import Cancellation, EarlyEvent, EarlyLabel, Prefix
from carefulness_ros.core.flow import FlowSample
from carefulness_ros.core.segmentation import Segment, asymmetry
from carefulness_ros.core.velocity import VelocitySample
from carefulness_ros.io.errors import ImageError
from carefulness_ros.io.images import time_ns

MAX_FLOW_PIXELS = 1280 * 960
# FlowField.encoding -> element type
FLOW_ENCODINGS: dict[str, np.dtype[Any]] = {"16FC2": np.dtype("<f2"), "32FC2": np.dtype("<f4")}


def to_time(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def flow_to_msg(sample: FlowSample, frame_id: str) -> FlowField:
    msg = FlowField()
    msg.header.stamp = to_time(sample.stamp_ns)
    msg.header.frame_id = frame_id
    msg.previous_stamp = to_time(sample.previous_ns)
    msg.dt = float(sample.dt_s)
    msg.height, msg.width = int(sample.flow.shape[0]), int(sample.flow.shape[1])
    dtype = np.dtype(sample.flow.dtype).newbyteorder("<")
    msg.encoding = next(name for name, d in FLOW_ENCODINGS.items() if d == dtype)
    msg.data = np.ascontiguousarray(sample.flow, dtype=dtype).tobytes()
    return msg


def msg_to_flow(msg: Any) -> tuple[int, np.ndarray, float]:
    """(stamp_ns, (H, W, 2) px/s, dt_s) of a FlowField; ImageError when it is inconsistent."""
    h, w = int(msg.height), int(msg.width)
    if h <= 0 or w <= 0 or h * w > MAX_FLOW_PIXELS:
        raise ImageError(f"flow field of {w}x{h} pixels is empty or too large")
    dtype: np.dtype[Any] | None = FLOW_ENCODINGS.get(msg.encoding)
    if dtype is None:
        raise ImageError(f"flow field encoding {msg.encoding!r} is not one of {', '.join(FLOW_ENCODINGS)}")
    if len(msg.data) != h * w * 2 * dtype.itemsize:
        raise ImageError(f"flow field has {len(msg.data)} bytes, {w}x{h} {msg.encoding} needs "
                         f"{h * w * 2 * dtype.itemsize}")
    dt = float(msg.dt)
    if not (0.0 < dt < 60.0):
        raise ImageError(f"flow field dt={dt} s is not a positive time between frames")
    flow = np.frombuffer(msg.data, dtype=dtype).reshape(h, w, 2)
    return time_ns(msg.header.stamp), flow, dt


def velocity_to_msg(sample: VelocitySample, frame_id: str) -> TangentialVelocity:
    msg = TangentialVelocity(u=sample.u, v=sample.v, speed=sample.speed, dt=sample.dt_s,
                             moving_fraction=sample.moving_fraction,
                             speed_all=sample.every_blob_speed)
    msg.header.stamp = to_time(sample.stamp_ns)
    msg.header.frame_id = frame_id
    return msg


def segment_to_msg(segment: Segment, frame_id: str) -> MotionSegment:
    msg = MotionSegment(sample_period=float(segment.sample_period_s), asymmetry=segment.asymmetry,
                        sequence=segment.sequence)
    msg.header.stamp = to_time(segment.ended_by_ns or segment.end_ns)
    msg.header.frame_id = frame_id
    msg.start, msg.end = to_time(segment.start_ns), to_time(segment.end_ns)
    msg.speed = segment.speeds.astype(np.float32).tolist()
    return msg


def msg_to_segment(msg: Any) -> Segment:
    speeds = np.asarray(msg.speed, dtype=np.float32)
    return Segment(start_ns=time_ns(msg.start), end_ns=time_ns(msg.end), speeds=speeds,
                   sample_period_s=float(msg.sample_period), sequence=int(msg.sequence),
                   ended_by_ns=time_ns(msg.header.stamp))


def label_msg(segment_msg: Any, careful: bool, p_careful: float, model_name: str, model_hash: str,
              duration_s: float, asymmetry: float) -> CarefulnessLabel:
    msg = CarefulnessLabel(duration=float(duration_s), asymmetry=float(asymmetry),
                           label=CarefulnessLabel.CAREFUL if careful else CarefulnessLabel.NOT_CAREFUL,
                           p_careful=float(p_careful), model_name=model_name, model_hash=model_hash,
                           sequence=int(segment_msg.sequence), status=CarefulnessLabel.FINAL)
    msg.header = segment_msg.header
    msg.segment_start, msg.segment_end = segment_msg.start, segment_msg.end
    msg.elapsed = float(time_ns(msg.header.stamp) - time_ns(msg.segment_start)) / 1e9
    return msg


def early_to_msg(event: EarlyEvent, frame_id: str, sample_period_s: float) -> MotionSegment:
    """On carefulness/open_segment: the open movement's prefix, or (no samples) the notice that it was aborted.

    A notice's start is the aborted movement's; a start of 0 means "whatever was open" (the stage restarted).
    """
    msg = MotionSegment(sample_period=float(sample_period_s), sequence=0)
    msg.header.stamp = to_time(event.stamp_ns)
    msg.header.frame_id = frame_id
    msg.start, msg.end = to_time(event.start_ns), to_time(event.stamp_ns)
    if isinstance(event, Prefix):
        msg.speed = event.speeds.astype(np.float32).tolist()
        msg.asymmetry = asymmetry(event.speeds)
    return msg


def msg_to_early(msg: Any) -> EarlyEvent:
    start, stamp = time_ns(msg.start), time_ns(msg.header.stamp)
    if not len(msg.speed):
        return Cancellation(start, stamp)  # start 0 (ANY_SERIES): the upstream stage restarted
    return Prefix(start, stamp, np.asarray(msg.speed, dtype=np.float32))


def early_label_msg(label: EarlyLabel, frame_id: str, model_name: str, model_hash: str) -> CarefulnessLabel:
    """On carefulness/early_labels: a PROVISIONAL label, or the CANCELLED end of a provisional series."""
    msg = CarefulnessLabel(duration=label.elapsed_s, asymmetry=float(label.asymmetry), p_careful=float(label.p_careful),
                           model_name=model_name, model_hash=model_hash, sequence=0, elapsed=label.elapsed_s)
    if label.cancelled:
        msg.status, msg.label = CarefulnessLabel.CANCELLED, 0
    else:
        msg.status = CarefulnessLabel.PROVISIONAL
        msg.label = CarefulnessLabel.CAREFUL if label.label == "C" else CarefulnessLabel.NOT_CAREFUL
    msg.header.stamp = to_time(label.stamp_ns)
    msg.header.frame_id = frame_id
    msg.segment_start, msg.segment_end = to_time(label.start_ns), to_time(label.stamp_ns)
    return msg
