"""Velocity stage: the moving region of a flow field and its tangential velocity V(t) (paper Eq. 1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from carefulness_ros.core.config import field, validate
from carefulness_ros.core.errors import ConfigError
from carefulness_ros.core.flow import NS_PER_S, to_float32

REVERSAL_SPAN = 3  # reversal_test compares with a previous sample at most this many frame intervals back
# follow_radius moves the followed point only once the region has moved this many samples in a row: a flicker
# of a sample or two (noise, a compression artefact) does not take it away from the hand
FOLLOW_SETTLE_SAMPLES = 3


@dataclass(frozen=True)
class RegionConfig:
    """How the moving region is cut out of the flow field (docs/front_end.md explains each part)."""

    magnitude_threshold: float = field(
        6.0, "A pixel starts to count as moving when its flow magnitude exceeds this [px/s]", 0.0, 10000.0)
    release_threshold: float = field(
        3.0, "While the previous sample had a moving region, pixels above this count (hysteresis that keeps slow "
        "decelerations); equal to magnitude_threshold disables it [px/s]", 0.0, 10000.0)
    opening_kernel: int = field(
        5, "Side of the square morphological opening that removes noise speckles; 0 disables it [px]", 0, 31)
    min_component_area: int = field(
        150, "Connected moving blobs smaller than this are dropped as noise [px]", 0, 76800)
    min_area_fraction: float = field(
        0.001, "Below this fraction of the image moving, the scene is at rest [fraction]", 0.0, 1.0)
    region_speed: str = field(
        "quantile", "How the region's speed is read: quantile (speed_quantile of the flow magnitude over the region, "
        "which follows the hand) or signed (the paper: the norm of the mean of u, v)",
        choices=("quantile", "signed"))
    speed_quantile: float = field(
        0.9, "The quantile of the flow magnitude that region_speed quantile reads [fraction]", 0.0, 1.0)
    reversal_test: bool = field(
        True, "Drop pixels whose flow points back against their own flow of the previous sample (over 120 "
        "degrees): an outline that toggles in place, as a resting arm does under compression, is no movement")
    follow_radius: float = field(
        30.0, "Follow the hand: keep only the moving blobs within this distance of where the region last moved "
        "fastest, so motion elsewhere (a passer-by) neither holds V(t) up nor glues movements; 0 keeps every blob "
        "[px of the flow image]", 0.0, 10000.0)
    follow_timeout_s: float = field(
        3.0, "With follow_radius: after this long with blobs moving only away from the followed point, or a gap "
        "this long, the point is given up and every blob counts until the region moves again [s]", 0.0, 3600.0)

    def __post_init__(self) -> None:
        validate(self)
        if self.release_threshold > self.magnitude_threshold:
            raise ConfigError(f"release_threshold={self.release_threshold} must not exceed "
                              f"magnitude_threshold={self.magnitude_threshold}.")


@dataclass(frozen=True)
class VelocitySample:
    """One sample of the feature series."""

    stamp_ns: int
    u: float  # px/s, signed mean over the region
    v: float  # px/s
    speed: float  # V = sqrt(s^2 + dt^2), s = the region's speed (region_speed; sqrt(u^2 + v^2) when signed)
    dt_s: float
    moving_fraction: float
    # where the region lies and how big it is, as fractions of the image width / height (0 when at rest):
    # what the image says about the person's distance and the target place (a classifier may read them)
    centroid_x: float = 0.0
    centroid_y: float = 0.0
    extent_x: float = 0.0  # the width of the region's bounding box
    extent_y: float = 0.0
    # V of every kept blob, where follow_radius left some out (what segmentation.follow_fallback reads); None:
    # the same as speed
    speed_all: float | None = None

    @property
    def every_blob_speed(self) -> float:
        """V over every kept blob: speed_all where follow_radius left some out, else speed."""
        return self.speed if self.speed_all is None else self.speed_all

    @property
    def geometry(self) -> tuple[float, float, float, float, float]:
        """(moving_fraction, centroid_x, centroid_y, extent_x, extent_y)."""
        return (self.moving_fraction, self.centroid_x, self.centroid_y, self.extent_x, self.extent_y)


@dataclass
class VelocityCounters:
    samples: int = 0
    non_finite_flows: int = 0


def tangential_velocity(u: float, v: float, dt_s: float) -> float:
    """The paper's Eq. 1."""
    return math.sqrt(u * u + v * v + dt_s * dt_s)


class VelocityStage:
    """Flow field in, (u, v, V) of the moving region out."""

    def __init__(self, config: RegionConfig | None = None) -> None:
        self.config = config or RegionConfig()
        self.counters = VelocityCounters()
        k = self.config.opening_kernel
        self._kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k)) if k > 1 else None
        self._was_moving = False
        self._squared: np.ndarray = np.zeros((0, 0), np.float32)
        self._previous: np.ndarray | None = None  # the last flow field and its stamp, for reversal_test
        self._previous_ns = 0
        self.mask: np.ndarray | None = None  # the moving region of the last update (uint8, 1 = moving)
        self.follow: tuple[float, float] | None = None  # follow_radius: where the region last moved fastest (x, y)
        self._away_ns: int | None = None  # follow_radius: stamp of the first sample with blobs only away from it
        self._last_ns: int | None = None
        self._moving_run = 0
        self._blobs: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # moving_region's labels, stats, kept
        self._level = 0.0  # the squared speed_quantile of the last region's magnitude (region_speed quantile)

    def moving_region(self, flow: np.ndarray, threshold: float | None = None,
                      previous: np.ndarray | None = None) -> np.ndarray:
        """uint8 mask (1 = moving) of the pixels that belong to significant motion; with `previous` (the last
        flow field) pixels whose motion reverses against it are left out (RegionConfig.reversal_test)."""
        c = self.config
        flow = to_float32(flow)  # no copy when update() already converted it
        # squared magnitudes in numpy: exactly rounded elementwise, so the same field gives the same bits
        # wherever its memory lies (OpenCV's magnitude differs by an ulp between its vector and scalar paths)
        u, v = flow[..., 0], flow[..., 1]
        squared = self._squared = u * u + v * v  # kept for _region_speed
        limit = np.float32(c.magnitude_threshold if threshold is None else threshold)
        mask: np.ndarray = (squared > limit * limit).view(np.uint8)
        if self._kernel is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._kernel)
        if previous is not None and previous.shape == flow.shape and mask.any():
            x, y, w, h = cv2.boundingRect(mask)  # only the region's pixels can leave it
            box = (slice(y, y + h), slice(x, x + w))
            u, v, pu, pv = u[box], v[box], previous[box][..., 0], previous[box][..., 1]
            dot = u * pu + v * pv
            before = pu * pu + pv * pv
            # cos(angle) < -0.5 without a square root: dot < 0 and dot^2 > 0.25 |flow|^2 |previous|^2
            back = (dot < 0) & (dot * dot > np.float32(0.25) * squared[box] * before) & (before > limit * limit)
            mask[box] &= (~back).view(np.uint8)
        self._blobs = None
        if c.min_component_area > 1 and mask.any():
            _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
            keep = stats[:, cv2.CC_STAT_AREA] >= c.min_component_area
            keep[0] = False  # the background
            if not keep[1:].all():
                mask = keep.view(np.uint8)[np.asarray(labels)]  # one lookup per pixel instead of a set test
            self._blobs = labels, stats, keep  # follow_radius reads the kept blobs from here
        return mask

    def update(self, stamp_ns: int, flow: np.ndarray, dt_s: float) -> VelocitySample:
        """Feed one flow field (px/s, float16 or float32) and the time between its frames."""
        self.counters.samples += 1
        flow = to_float32(flow)  # OpenCV's magnitude and mean need float32
        if not np.isfinite(flow).all():
            self.counters.non_finite_flows += 1
            flow = np.nan_to_num(flow, nan=0.0, posinf=0.0, neginf=0.0)
        c = self.config
        previous = self._previous
        if previous is not None and not 0 < stamp_ns - self._previous_ns <= REVERSAL_SPAN * dt_s * NS_PER_S:
            previous = None  # only the sample just before says where this motion came from, not one from before a gap
        if c.reversal_test:
            self._previous, self._previous_ns = flow.copy(), stamp_ns  # the next sample compares with this one
        mask = self.moving_region(flow, c.release_threshold if self._was_moving else c.magnitude_threshold, previous)
        every_blob = mask
        if c.follow_radius > 0:
            mask = self._followed(mask, stamp_ns)
        self._last_ns = stamp_ns
        self.mask = mask
        area = int(cv2.countNonZero(mask))
        fraction = area / mask.size
        u = v = s = 0.0
        geometry = (0.0, 0.0, 0.0, 0.0)
        self._was_moving = area > 0 and fraction >= c.min_area_fraction
        if self._was_moving:
            u, v = (float(x) for x in cv2.mean(flow, mask=mask)[:2])
            s = self._region_speed(flow, mask, u, v)
            geometry = _geometry(mask, area)
            if c.follow_radius > 0:
                self._moving_run += 1
                if self._moving_run >= FOLLOW_SETTLE_SAMPLES:
                    point = self._fastest_point(mask)
                    # near the border the hand is leaving the picture: it may come back anywhere
                    self.follow = None if _near_border(point, mask.shape, c.follow_radius) else point
        else:
            fraction = 0.0
            self._moving_run = 0
        speed_all = None
        if mask is not every_blob:  # follow_radius left blobs out (or all of them): their V too
            speed_all = tangential_velocity(self._speed_of_all(flow, every_blob), 0.0, dt_s)
        return VelocitySample(stamp_ns, u, v, tangential_velocity(s, 0.0, dt_s), dt_s, fraction, *geometry,
                              speed_all=speed_all)

    def _speed_of_all(self, flow: np.ndarray, mask: np.ndarray) -> float:
        """The region speed of every kept blob (0 below min_area_fraction), leaving the followed region's state."""
        area = int(cv2.countNonZero(mask))
        if area == 0 or area / mask.size < self.config.min_area_fraction:
            return 0.0
        u = v = 0.0  # only the signed mean reads them
        if self.config.region_speed == "signed":
            u, v = (float(x) for x in cv2.mean(flow, mask=mask)[:2])
        return self._region_speed(flow, mask, u, v, keep_level=False)

    def _region_speed(self, flow: np.ndarray, mask: np.ndarray, u: float, v: float, keep_level: bool = True) -> float:
        """The region's speed by region_speed (u, v: its signed mean); keep_level keeps the quantile for
        _fastest_point."""
        c = self.config
        if c.region_speed == "signed":
            return math.hypot(u, v)
        level = self._quantile(self._squared[mask.view(bool)])  # squared magnitudes from moving_region
        if keep_level:
            self._level = level
        return math.sqrt(level)

    def _quantile(self, values: np.ndarray) -> float:
        """The speed_quantile of `values` (nearest rank), the value _fastest_point reads too."""
        k = min(len(values) - 1, int(self.config.speed_quantile * (len(values) - 1) + 0.5))
        return float(np.partition(values, k)[k])

    def _followed(self, mask: np.ndarray, stamp_ns: int) -> np.ndarray:
        """follow_radius: the blobs of `mask` near the followed point (all of them while no point is followed)."""
        c = self.config
        if self._last_ns is not None and stamp_ns - self._last_ns > c.follow_timeout_s * NS_PER_S:
            self._drop_follow()  # after a gap the person may be anywhere
        if self.follow is None or not mask.any():
            return mask
        if self._blobs is not None:  # the blobs moving_region labelled, and which of them it kept
            labels, stats, kept = self._blobs
        else:
            _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
            kept = np.ones(len(stats), bool)
            kept[0] = False
        x, y, w, h = (stats[:, i].astype(np.float64) for i in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP,
                                                                 cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
        fx, fy = self.follow
        dx = np.maximum(np.maximum(x - fx, fx - (x + w - 1)), 0.0)  # from the point to each blob's bounding box
        dy = np.maximum(np.maximum(y - fy, fy - (y + h - 1)), 0.0)
        near = (np.hypot(dx, dy) <= c.follow_radius) & kept
        if (near == kept).all():
            self._away_ns = None
            return mask
        if not near.any():
            if self._away_ns is None:
                self._away_ns = stamp_ns
            if stamp_ns - self._away_ns >= c.follow_timeout_s * NS_PER_S:  # a wrong point, or the person moved
                self._drop_follow()
                return mask
            return np.zeros_like(mask)
        self._away_ns = None
        return near.view(np.uint8)[labels]

    def _fastest_point(self, mask: np.ndarray) -> tuple[float, float]:
        """Centroid of the region's pixels moving at least 0.95 times its speed_quantile of the magnitude (0.9
        of its square): the fast part, the hand while the arm moves. Computed inside the region's bounding box."""
        x, y, w, h = cv2.boundingRect(mask)
        inside = mask[y:y + h, x:x + w].view(bool)
        squared = self._squared[y:y + h, x:x + w]
        # _region_speed took it already when it reads the quantile
        level = self._level if self.config.region_speed == "quantile" else self._quantile(squared[inside])
        ys, xs = np.nonzero((squared >= np.float32(0.9 * level)) & inside)  # never empty: the quantile's pixel is in
        return x + float(xs.mean()), y + float(ys.mean())

    def reset(self) -> None:
        """Forget whether the previous sample was moving, its flow and the followed point."""
        self._was_moving = False
        self._previous = None
        self._drop_follow()
        self._last_ns = None

    def _drop_follow(self) -> None:
        """follow_radius: no point is followed; every blob counts until the region has moved again."""
        self.follow, self._away_ns, self._moving_run = None, None, 0


def _near_border(point: tuple[float, float], shape: tuple[int, ...], margin: float) -> bool:
    x, y = point
    return min(x, y, shape[1] - 1 - x, shape[0] - 1 - y) < margin


def _geometry(mask: np.ndarray, area: int) -> tuple[float, float, float, float]:
    """Centroid (x, y) and bounding-box extent (x, y) of a non-empty mask, as fractions of the image size."""
    height, width = mask.shape
    moments = cv2.moments(mask, binaryImage=True)
    _, _, w, h = cv2.boundingRect(mask)
    return (moments["m10"] / area / width, moments["m01"] / area / height, w / width, h / height)
