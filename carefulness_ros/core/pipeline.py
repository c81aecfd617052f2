"""The stages chained in one process: frames in, velocity samples and segments out (offline and in tests)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from carefulness_ros.core.flow import FlowConfig, OpticalFlowStage
from carefulness_ros.core.segmentation import Segment, SegmentationConfig, Segmenter
from carefulness_ros.core.velocity import RegionConfig, VelocitySample, VelocityStage


@dataclass(frozen=True)
class PipelineConfig:
    """Configuration of all feature stages together."""

    flow: FlowConfig = field(default_factory=FlowConfig)
    region: RegionConfig = field(default_factory=RegionConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)


@dataclass(frozen=True)
class FrameResult:
    velocity: VelocitySample | None
    segment: Segment | None


class FeaturePipeline:
    """Flow → velocity → segmentation, exactly as the three live nodes run them."""

    def __init__(self, config: PipelineConfig | None = None) -> None:
        self.config = config or PipelineConfig()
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


# Named front ends. "default" is the dataclass defaults: the change gate, the tone curve, the 0.9-quantile region
# speed and the reversal test, following the hand (region.follow_radius 30, chosen on vtune) with the fallback to
# every blob's movements that the followed V(t) did not see (segmentation.follow_fallback); "every-blob" is that
# front end without following (the default until the shipped models were retrained on following): V(t) over every
# moving blob; "paper" is the paper's rule as this project shipped it before the change gate: fixed magnitude
# thresholds (20 px/s, 12 px/s while moving), the signed mean of u, v over the region, tau on V (a movement starts
# at the crossing), no brightness compensation, no change gate and no following.
FRONT_ENDS = ("default", "every-blob", "paper")
# names model cards may record from before a front end was renamed
_FORMER_NAMES = {"follow": "default"}


def front_end(name: str, flow_method: str = "farneback") -> PipelineConfig:
    """The named front-end configuration (see FRONT_ENDS)."""
    name = _FORMER_NAMES.get(name, name)
    if name == "default":
        return PipelineConfig(flow=FlowConfig(method=flow_method))
    if name == "every-blob":
        return PipelineConfig(flow=FlowConfig(method=flow_method), region=RegionConfig(follow_radius=0.0),
                              segmentation=SegmentationConfig(follow_fallback=False))
    if name == "paper":
        return PipelineConfig(
            flow=FlowConfig(method=flow_method, brightness_compensation=False, change_gate=0.0),
            region=RegionConfig(magnitude_threshold=20.0, release_threshold=12.0, min_component_area=60,
                                min_area_fraction=0.003, region_speed="signed", reversal_test=False,
                                follow_radius=0.0),
            segmentation=SegmentationConfig(onset_lead_samples=0, follow_fallback=False))
    raise ValueError(f"unknown front end {name!r}; use one of {', '.join(FRONT_ENDS)}")
