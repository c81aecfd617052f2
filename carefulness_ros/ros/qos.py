"""QoS profiles, named once: best-effort sensor data for the camera, reliable downstream."""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)


def camera_in(depth: int = 1) -> QoSProfile:
    """Camera input: what camera drivers publish (best effort), holding `depth` frames that arrive while the
    node's callback is busy."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


# Depth 1: the newest frame wins.
CAMERA_IN = camera_in(1)
# What the camera source publishes: the standard sensor-data profile.
CAMERA_OUT = qos_profile_sensor_data
# Pipeline topics between our nodes: reliable, a few samples of slack.
STAGE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=30, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)
# Labels: reliable, keep last 50 (>= 10 as promised to subscribers).
LABELS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
# Debug images and plots: best effort, never slow the pipeline.
DEBUG = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2, reliability=ReliabilityPolicy.BEST_EFFORT,
                   durability=DurabilityPolicy.VOLATILE)
