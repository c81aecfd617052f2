"""Ground truth of the front end: where the drawn hand is in the image, and how fast it moves there."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from carefulness_ros.core.flow import NS_PER_S, Decimator, FlowConfig


class _PosedRenderer(Protocol):
    def pose_at(self, t_s: float) -> Any: ...


@dataclass(frozen=True)
class HandTrack:
    """The hand's image position per camera frame (pixels of the rendered image, y down) and its depth."""

    stamps_ns: np.ndarray  # int64
    position_px: np.ndarray  # (N, 2) float64: x, y
    depth_m: np.ndarray  # (N,) float64, distance from the camera along its axis

    def __len__(self) -> int:
        return len(self.stamps_ns)

    def image_speed(self, rate_hz: float = 15.0) -> tuple[np.ndarray, np.ndarray]:
        """(stamps, speed px/s) of the hand on a `rate_hz` grid of frames: what an ideal flow would measure.

        Frames are kept on the same stamp grid as the optical-flow stage keeps them (the first frame,
        then every frame at or after the next tick), so samples line up with the pipeline's V(t).
        """
        keep = decimate(self.stamps_ns, rate_hz)
        stamps = self.stamps_ns[keep]
        pos = self.position_px[keep]
        if len(stamps) < 2:
            return stamps[:0], np.zeros(0)
        dt = np.diff(stamps) / NS_PER_S
        speed = np.linalg.norm(np.diff(pos, axis=0), axis=1) / dt
        return stamps[1:], speed


def decimate(stamps_ns: np.ndarray, rate_hz: float, tolerance: float = 0.25) -> np.ndarray:
    """Indices of the frames the optical-flow stage's decimator keeps (its own rule, core.flow.Decimator)."""
    decimator = Decimator(FlowConfig(feature_rate_hz=rate_hz, decimation_tolerance=tolerance))
    keep: list[int] = []
    for i, s in enumerate(int(x) for x in stamps_ns):
        if decimator.accepts(s):
            decimator.take(s)
            keep.append(i)
    return np.asarray(keep, np.int64)


def hand_track(renderer: _PosedRenderer, camera: Any, times_s: Sequence[float], origin_ns: int = 0,
               scale: float = 1.0) -> HandTrack:
    """Project the hand that `renderer` draws at each time through the `camera` that draws it."""
    hands = np.stack([np.asarray(renderer.pose_at(float(t)).hand, float) for t in times_s])
    uv, depth = camera.project(hands)
    stamps = origin_ns + np.round(np.asarray(times_s, float) * NS_PER_S).astype(np.int64)
    return HandTrack(stamps, np.asarray(uv, float) * scale, np.asarray(depth, float))
