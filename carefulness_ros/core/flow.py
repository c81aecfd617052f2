"""Optical-flow stage: decimate frames to the feature rate by their stamps, then dense flow in px/s."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from carefulness_ros.core.config import field, validate

NS_PER_S = 1_000_000_000
# The stage's output precision: half floats (11-bit mantissa: 0.05 % relative, +-65504 px/s). The live graph
# carries the field between processes at this precision (half the bytes of float32, which keeps it on
# Fast DDS's shared-memory path); rounding here, in the stage, gives offline evaluation the same numbers.
FLOW_DTYPE = np.float16
_ONES = (1.0, 1.0, 1.0, 1.0)
_GATE_UNITS = 8.0  # the change gate measures frame differences in 1/8 grey levels
NOISE_QUANTILE = 0.95
NOISE_RISE = 1.02


def to_half(flow: np.ndarray) -> np.ndarray:
    """float32 → float16 exactly as numpy's astype rounds (nearest even, ±inf beyond 65504, NaN kept), in
    OpenCV's vectorised conversion: 0.4 ms instead of 1.0 ms for a 320x240 field."""
    return cv2.multiply(flow, _ONES, dtype=cv2.CV_16F)


def to_float32(flow: np.ndarray) -> np.ndarray:
    """float16 → float32 (exact), 0.02 ms instead of numpy's 0.4 ms for a 320x240 field; float32 is returned
    as it is, anything else converted by numpy."""
    if flow.dtype == np.float16 and flow.ndim == 3 and flow.shape[2] <= 4:
        return cv2.multiply(flow, _ONES, dtype=cv2.CV_32F)
    return np.asarray(flow, np.float32)


@dataclass(frozen=True)
class FlowConfig:
    """Parameters of the optical-flow stage (defaults: the paper's 320x240 at 15 Hz, OpenCV's Farnebäck)."""

    feature_rate_hz: float = field(15.0, "Rate of the feature series; frames are decimated to it by stamp [Hz]",
                                   1.0, 60.0)
    width: int = field(320, "Width every frame is resized to before flow [px]", 32, 1280)
    height: int = field(240, "Height every frame is resized to before flow [px]", 24, 960)
    method: str = field("farneback", "Dense optical flow: farneback (the paper's) or dis (several times faster; it "
                        "needs the model trained on it)", choices=("farneback", "dis"))
    pyr_scale: float = field(0.5, "Farnebäck: scale between pyramid levels [ratio]", 0.1, 0.9)
    levels: int = field(3, "Farnebäck: pyramid levels [levels]", 1, 8)
    winsize: int = field(15, "Farnebäck averaging window [px]", 3, 63)
    iterations: int = field(3, "Farnebäck: iterations per pyramid level [iterations]", 1, 20)
    poly_n: int = field(5, "Farnebäck: neighbourhood of the polynomial expansion [px]", 3, 9)
    poly_sigma: float = field(1.2, "Farnebäck: Gaussian sigma of the polynomial expansion [px]", 0.5, 3.0)
    dis_preset: str = field("fast", "DIS preset when method is dis", choices=("ultrafast", "fast", "medium"))
    max_pair_gap_s: float = field(0.5, "Frames further apart than this are not differenced; the later one "
                                  "starts a new pair (camera gap) [s]", 0.05, 10.0)
    decimation_tolerance: float = field(0.25, "A frame is kept when it arrives no earlier than this fraction "
                                        "of a period before the next feature tick, absorbing jitter [periods]",
                                        0.0, 0.5)
    brightness_compensation: bool = field(True, "Map the earlier frame of each pair onto the later one's "
                                          "brightness by a tone curve fitted on the pair (exposure and lighting "
                                          "changes); false is the paper's front end")
    change_gate: float = field(8.0, "Keep flow only where the smoothed frame difference exceeds this many robust "
                               "noise deviations, so still edges and compression give no flow; 0 disables it "
                               "(the paper's front end) [deviations]", 0.0, 50.0)
    change_blur: int = field(5, "Side of the box filter that smooths the frame difference before the change gate "
                             "[px]", 1, 11)
    change_dilation: int = field(7, "The change mask is dilated by this square before it gates the flow, so "
                                 "the inside of a moving limb keeps its flow [px]; 0 disables", 0, 63)
    change_floor: float = field(2.0, "Smallest smoothed frame difference the change gate ever accepts, for "
                                "noise-free video [grey levels]", 0.0, 255.0)

    def __post_init__(self) -> None:
        validate(self)

    @property
    def period_ns(self) -> int:
        return round(NS_PER_S / self.feature_rate_hz)


@dataclass(frozen=True)
class FlowSample:
    """Dense flow between two kept frames, in px/s, stamped with the later frame."""

    stamp_ns: int
    dt_s: float
    flow: np.ndarray  # (H, W, 2) FLOW_DTYPE, px/s; [..., 0] horizontal, [..., 1] vertical
    previous_ns: int = 0  # stamp of the earlier frame of the pair


@dataclass
class FlowCounters:
    """What the stage skipped, and why."""

    frames: int = 0
    decimated: int = 0
    duplicate_stamps: int = 0
    backwards_resets: int = 0
    gaps: int = 0


class Decimator:
    """Keeps frames on a feature-rate grid by their stamps, so any camera rate gives the same series."""

    def __init__(self, config: FlowConfig) -> None:
        self._period = config.period_ns
        self._tolerance = round(config.period_ns * config.decimation_tolerance)
        self._next_tick: int | None = None

    def accepts(self, stamp_ns: int) -> bool:
        return self._next_tick is None or stamp_ns >= self._next_tick - self._tolerance

    def take(self, stamp_ns: int) -> None:
        """Record that the frame at `stamp_ns` was kept and advance the grid past it."""
        tick = stamp_ns if self._next_tick is None else self._next_tick
        tick += self._period
        if tick <= stamp_ns - self._tolerance:  # after a gap the grid restarts at this frame
            tick = stamp_ns + self._period
        self._next_tick = tick

    def reset(self) -> None:
        self._next_tick = None


def match_brightness(previous: np.ndarray, current: np.ndarray) -> np.ndarray:
    """`previous` scaled to `current`'s mean brightness (a global gain change is not motion)."""
    m0, m1 = cv2.mean(previous)[0], cv2.mean(current)[0]
    if m0 < 1.0 or abs(m1 / m0 - 1.0) < 1e-3:
        return previous
    return cv2.convertScaleAbs(previous, alpha=m1 / m0)


TONE_SHIFT = 3  # bands of 2**3 = 8 grey levels
TONE_BANDS = 256 >> TONE_SHIFT
TONE_MIN_PIXELS = 30  # a band with fewer pixels of the earlier frame is interpolated from its neighbours
_LEVELS = np.arange(256, dtype=np.float64)


def match_tone(previous: np.ndarray, current: np.ndarray) -> np.ndarray:
    """`previous` mapped onto `current` by a monotone tone curve (a global photometric change is not motion).

    One global gain leaves a residual wherever a camera's response is not one factor: a bright colour clipping
    in one channel brightens less than the mean, a tone curve's shoulder compresses. The curve is read off the
    pair itself: for each band of 8 earlier grey levels, the median of its pixels' earlier levels is mapped to the
    median of their later ones (robust to the few a movement changes), interpolated between bands and made
    non-decreasing. A curve may depart from the global gain g at level x by at most |g - 1| x (a clipped channel
    loses at most the whole brightening), so without a brightness change it is the identity and a moving limb
    that fills a band cannot pull that band's levels.
    """
    m0, m1 = cv2.mean(previous)[0], cv2.mean(current)[0]
    if m0 < 1.0:
        return previous
    gain = m1 / m0
    # OpenCV's histograms (counts exact in float32): a third of numpy's bincount time
    joint = cv2.calcHist([previous, current], [0, 1], None, [TONE_BANDS, 256], [0, 256, 0, 256])
    counts = joint.sum(1)
    half = (counts[:, None] + 1) // 2
    # a monotone curve maps the median of a band's earlier levels to the median of their later ones
    per_level = cv2.calcHist([previous], [0], None, [256], [0, 256]).reshape(TONE_BANDS, -1)
    earlier = np.argmax(np.cumsum(per_level, 1) >= half, axis=1) + (np.arange(TONE_BANDS) << TONE_SHIFT)
    later = np.argmax(np.cumsum(joint, 1) >= half, axis=1)
    known = counts >= TONE_MIN_PIXELS
    if known.sum() < 2:
        return match_brightness(previous, current)
    x = earlier[known].astype(np.float64)
    bound = abs(gain - 1.0) * x
    departure = np.clip(later[known] - gain * x, -bound, bound)
    curve = np.maximum.accumulate(np.clip(gain * _LEVELS + np.interp(_LEVELS, x, departure), 0.0, 255.0))
    return cv2.LUT(previous, np.round(curve).astype(np.uint8))


class ChangeGate:
    """Where the frame difference says something changed: a uint8 mask (1 = changed) at the frame's size.

    Along a still straight edge the flow is unconstrained (the aperture problem), so sensor noise moves it
    coherently; the frame difference there stays at the noise level. The noise level is measured on each
    pair from the smoothed difference itself (robust: most of the image is still), so the gate follows the
    camera's noise and compression without tuning.
    """

    def __init__(self, config: FlowConfig) -> None:
        self._k = config.change_gate
        self._blur = (config.change_blur, config.change_blur)
        self._floor = config.change_floor
        d = config.change_dilation
        self._dilate = cv2.getStructuringElement(cv2.MORPH_RECT, (d, d)) if d > 1 else None
        self._noise: float | None = None

    def reset(self) -> None:
        """Forget the noise level (a new stream)."""
        self._noise = None

    def mask(self, previous: np.ndarray, current: np.ndarray) -> np.ndarray:
        diff = cv2.subtract(current, previous, dtype=cv2.CV_16S)
        # |box mean of the difference| in 1/8 grey levels as uint8 (saturating at 32 levels, far above any noise
        # level): the unnormalised box sum is exact in int16 for boxes up to 11 px, so nothing is rounded away
        total = cv2.boxFilter(diff, -1, self._blur, normalize=False, borderType=cv2.BORDER_REFLECT)
        smooth = cv2.convertScaleAbs(total, alpha=_GATE_UNITS / (self._blur[0] * self._blur[1]))
        # The noise level: the 95th percentile of |difference| (1.960 sigma for Gaussian noise), high because
        # compression leaves most of a flat image's difference exactly zero and puts its noise in a heavy tail.
        hist = cv2.calcHist([smooth], [0], None, [256], [0, 256]).ravel()
        noise = float(np.searchsorted(np.cumsum(hist), NOISE_QUANTILE * smooth.size)) / 1.960
        # A movement filling part of the image inflates it: the level follows a fall at once but a rise only by
        # NOISE_RISE a pair, so a movement keeps the still scene's threshold while a real change of the camera's
        # noise is followed within seconds
        if self._noise is not None:
            noise = min(noise, max(self._noise, _GATE_UNITS / 8) * NOISE_RISE)
        self._noise = noise
        threshold = max(self._k * noise, self._floor * _GATE_UNITS)
        mask: np.ndarray = (smooth > threshold).view(np.uint8)
        if self._dilate is not None:
            mask = cv2.dilate(mask, self._dilate)
        return mask


def to_gray(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """Any uint8 gray/BGR image to a `width` x `height` uint8 grayscale image."""
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if image.dtype != np.uint8:
        image = cv2.convertScaleAbs(image, alpha=255.0 / 65535.0) if image.dtype == np.uint16 else \
            np.clip(image, 0, 255).astype(np.uint8)
    if image.shape[1] != width or image.shape[0] != height:
        shrinking = image.shape[1] > width
        image = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR)
    return np.ascontiguousarray(image)


class OpticalFlowStage:
    """Frames in (any size, any rate), dense flow in px/s out at the feature rate."""

    def __init__(self, config: FlowConfig | None = None) -> None:
        self.config = config or FlowConfig()
        self.counters = FlowCounters()
        self._decimator = Decimator(self.config)
        self._previous: np.ndarray | None = None
        self._previous_stamp: int | None = None
        self._dis = None
        self._gate = ChangeGate(self.config) if self.config.change_gate > 0 else None
        if self.config.method == "dis":
            preset = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST, "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
                      "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}[self.config.dis_preset]
            self._dis = cv2.DISOpticalFlow_create(preset)  # type: ignore[attr-defined]

    def accepts(self, stamp_ns: int) -> bool:
        """Whether a frame with this stamp would be used; lets callers skip decoding dropped frames."""
        last = self._previous_stamp
        if last is not None and stamp_ns <= last:
            return True  # duplicates and backwards stamps are handled (counted) in update()
        return self._decimator.accepts(stamp_ns)

    def skip(self) -> None:
        """Count a frame the caller did not decode because accepts() said it would be decimated."""
        self.counters.frames += 1
        self.counters.decimated += 1

    def update(self, stamp_ns: int, image: np.ndarray) -> FlowSample | None:
        """Feed one frame; returns the flow to the previous kept frame when this one is kept."""
        self.counters.frames += 1
        last = self._previous_stamp
        if last is not None and stamp_ns == last:
            self.counters.duplicate_stamps += 1
            return None
        if last is not None and stamp_ns < last:
            self.counters.backwards_resets += 1
            self.reset()
        if not self._decimator.accepts(stamp_ns):
            self.counters.decimated += 1
            return None
        self._decimator.take(stamp_ns)
        gray = to_gray(image, self.config.width, self.config.height)
        previous, self._previous, self._previous_stamp = self._previous, gray, stamp_ns
        if previous is None or last is None:
            return None
        dt_s = (stamp_ns - last) / NS_PER_S
        if dt_s > self.config.max_pair_gap_s:
            self.counters.gaps += 1
            return None
        if self.config.brightness_compensation:
            previous = match_tone(previous, gray)
        flow = self._flow(previous, gray)
        if self._gate is not None:  # flow where nothing changed is zeroed (bitwise: 0.3 ms, a boolean index 2.7)
            flow = cv2.bitwise_and(flow, flow, mask=self._gate.mask(previous, gray))
        flow *= np.float32(1.0 / dt_s)
        # beyond 65504 px/s becomes inf: counted by the velocity stage
        return FlowSample(stamp_ns=stamp_ns, dt_s=dt_s, flow=to_half(flow), previous_ns=last)

    def _flow(self, previous: np.ndarray, current: np.ndarray) -> np.ndarray:
        c = self.config
        if self._dis is not None:
            return self._dis.calc(previous, current, None)
        return cv2.calcOpticalFlowFarneback(previous, current, None, c.pyr_scale, c.levels, c.winsize,
                                            c.iterations, c.poly_n, c.poly_sigma, 0)

    def reset(self) -> None:
        self._decimator.reset()
        self._previous = None
        self._previous_stamp = None
        if self._gate is not None:
            self._gate.reset()
