"""carefulness_classifier node: movements in, C/NC labels out (final on labels, provisional on early_labels).

A finished movement (carefulness/segments) gets its final label first, with nothing else in its way. The
open movement's prefixes (carefulness/open_segment, timed by the segmentation node) get PROVISIONAL labels
on carefulness/early_labels, and every such series ends there with a CANCELLED label unless it ends with
its final label on carefulness/labels.

A model that reads the person's baseline (its card's `baseline`) is given the baseline of the movements this
node labelled before (ml.stream, exactly as offline evaluation). It starts over from the model's prior after
a long pause or a backwards stamp by itself, and when anything is published on carefulness/reset_baseline
(std_msgs/Empty): a behaviour node that knows a new person has come should say so there.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from carefulness_msgs.msg import CarefulnessLabel, MotionSegment
from rclpy.node import Node
from std_msgs.msg import Empty

from carefulness_ros.core.early import EarlyLabel, Prefix
from carefulness_ros.ros import qos
from carefulness_ros.ros.convert import early_label_msg, label_msg, msg_to_early, msg_to_segment
from carefulness_ros.ros.diagnostics import StageMonitor
from carefulness_ros.ros.params import declare
from carefulness_ros.ros.spin import StartupError, main_for

MAX_SAMPLES = 15 * 600  # ten minutes at 15 Hz: longer "movements" are not ours to classify


class ClassifierNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("carefulness_classifier", **kwargs)
        import torch

        from carefulness_ros.ml.errors import ModelError
        from carefulness_ros.ml.infer import CarefulnessClassifier
        from carefulness_ros.ml.shipped import DEFAULT_MODEL
        from carefulness_ros.ml.stream import StreamClassifier

        torch.set_num_threads(1)
        path = declare(self, "model", str(DEFAULT_MODEL), "Model path prefix (NAME for NAME.safetensors + "
                       "NAME.json); default: the shipped model for Farnebäck flow")
        try:
            self._classifier = CarefulnessClassifier(Path(path))
        except ModelError as err:
            raise StartupError(str(err)) from err
        self._stream = StreamClassifier(self._classifier)
        self._invalid = 0
        self._labels = 0
        self._baseline_resets = 0  # asked for on carefulness/reset_baseline
        self._early_counts = {"provisional_labels": 0, "cancelled_series": 0}
        self._pub = self.create_publisher(CarefulnessLabel, "carefulness/labels", qos.LABELS)
        self._early_pub = self.create_publisher(CarefulnessLabel, "carefulness/early_labels", qos.LABELS)
        self.create_subscription(MotionSegment, "carefulness/segments", self._on_segment, qos.STAGE)
        self.create_subscription(MotionSegment, "carefulness/open_segment", self._on_open_segment, qos.STAGE)
        self.create_subscription(Empty, "carefulness/reset_baseline", self._on_reset_baseline, qos.LABELS)
        self._monitor = StageMonitor(self, "classifier", lambda: {"labels": self._labels,
                                                                  "invalid_segments": self._invalid,
                                                                  **self._early_counts,
                                                                  **self._stream.counters(),
                                                                  **({"baseline_resets_asked":
                                                                      self._baseline_resets}
                                                                     if self._stream.reads_baseline else {})})
        self._classifier.predict_batch([np.ones(15, np.float32)])  # warm up so the first label is as fast as the rest
        baseline = (f"; it reads the person's baseline (the last {self._classifier.baseline.config.window} "
                    "movements; carefulness/reset_baseline starts it over)" if self._classifier.baseline else "")
        self.get_logger().info(f"model {self._classifier.name} ({self._classifier.short_hash}) ready; it expects "
                               f"{self._classifier.model.flow_method} flow (flow.method of "
                               f"carefulness_optical_flow){baseline}")

    def _on_segment(self, msg: MotionSegment) -> None:
        t0 = time.perf_counter()
        if not 0 < len(msg.speed) <= MAX_SAMPLES:
            self._invalid += 1
            self._monitor.warn("invalid", f"dropped a segment with {len(msg.speed)} samples")
            return
        segment = msg_to_segment(msg)
        prediction, _ = self._stream.final(segment)
        self._pub.publish(label_msg(msg, prediction.careful, prediction.p_careful, self._classifier.name,
                                    self._classifier.short_hash, segment.duration_s, segment.asymmetry))
        self._labels += 1
        self._monitor.processed(time.perf_counter() - t0)
        self._publish_early(self._stream.on_final(segment), msg.header.frame_id)

    def _on_open_segment(self, msg: MotionSegment) -> None:
        if len(msg.speed) > MAX_SAMPLES:
            self._invalid += 1
            self._monitor.warn("invalid", f"dropped an open segment with {len(msg.speed)} samples")
            return
        event = msg_to_early(msg)
        labels = self._stream.on_prefix(event) if isinstance(event, Prefix) else self._stream.on_cancellation(event)
        self._publish_early(labels, msg.header.frame_id)

    def _on_reset_baseline(self, _msg: Empty) -> None:
        if self._stream.reads_baseline:
            self._stream.reset()
            self._baseline_resets += 1
            self.get_logger().info("the person's baseline starts over from the model's prior "
                                   "(carefulness/reset_baseline)")

    def _publish_early(self, labels: list[EarlyLabel], frame_id: str) -> None:
        for label in labels:
            self._early_pub.publish(early_label_msg(label, frame_id, self._classifier.name,
                                                    self._classifier.short_hash))
            self._early_counts["cancelled_series" if label.cancelled else "provisional_labels"] += 1


main = main_for(ClassifierNode)

if __name__ == "__main__":
    main()
