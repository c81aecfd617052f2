"""The stages chained in one process: frames in, velocity samples and segments out (offline and in tests)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from carefulness_ros.core.flow import OpticalFlowStage
from carefulness_ros.core.front_end import FrontEndConfig
from carefulness_ros.core.segmentation import Segment, Segmenter
from carefulness_ros.core.velocity import VelocitySample, VelocityStage


@dataclass(frozen=True)
class FrameResult:
    velocity: VelocitySample | None
    segment: Segment | None


class FeaturePipeline:
    """Flow → velocity → segmentation, exactly as the three live nodes run them."""

    def __init__(self, config: FrontEndConfig | None = None) -> None:
        self.config = config or FrontEndConfig()
        self.flow = OpticalFlowStage(self.config.flow)
        self.velocity = VelocityStage(self.config.region)
        self.segmenter = Segmenter(self.config.segmentation)

    def accepts(self, stamp_ns: int) -> bool:
        return self.flow.accepts(stamp_ns)

    def sample(self, stamp_ns: int, image: np.ndarray) -> VelocitySample | None:
        """Flow and velocity only: the V(t) sample of this frame, when its flow pair is complete."""
        flow = self.flow.update(stamp_ns, image)
        if flow is None:
            return None
        return self.velocity.update(flow.stamp_ns, flow.flow, flow.dt_s)

    def update(self, stamp_ns: int, image: np.ndarray) -> FrameResult | None:
        """Feed one frame; returns the velocity sample (and a finished segment) when one is produced."""
        sample = self.sample(stamp_ns, image)
        if sample is None:
            return None
        return FrameResult(sample, self.segmenter.update(sample.stamp_ns, sample.speed, sample.speed_all))

    def reset(self) -> None:
        self.flow.reset()
        self.velocity.reset()
        self.segmenter.reset()
