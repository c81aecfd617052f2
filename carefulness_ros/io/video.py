"""Importing any video OpenCV can read into a rosbag2 with the video's real timing, its aspect ratio kept."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from carefulness_ros.core.annotations import Annotation
from carefulness_ros.io.annotations import read_csv
from carefulness_ros.io.bags import BagWriter
from carefulness_ros.io.errors import VideoError
from carefulness_ros.io.image_folder import ImportSummary, TopicSummary, staged_output
from carefulness_ros.io.synthetic import EPOCH_NS

FITS = ("pad", "crop", "none")
OUTPUT_SIZE = (320, 240)  # the iCub eye's frame, the front end's working size
# focal length assumed for a video that does not state one, as a fraction of its width (a 64 degree field of view)
FOCAL_WIDTH_FRACTION = 0.8


@dataclass(frozen=True)
class Fit:
    """How a source frame becomes the written one: scaled by `scale` to (width, height) of the scaled frame,
    then padded (negative offsets) or cropped (positive offsets) to the output size."""

    mode: str  # one of FITS
    source: tuple[int, int]
    output: tuple[int, int]
    scaled: tuple[int, int]
    scale: float

    def apply(self, frame: np.ndarray) -> np.ndarray:
        if self.scaled != self.source:
            shrinking = self.scale < 1.0
            frame = cv2.resize(frame, self.scaled, interpolation=cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR)
        (w, h), (sw, sh) = self.output, self.scaled
        if (sw, sh) == (w, h):
            return frame
        if sw >= w and sh >= h:  # crop the middle
            x, y = (sw - w) // 2, (sh - h) // 2
            return np.ascontiguousarray(frame[y:y + h, x:x + w])
        left, top = (w - sw) // 2, (h - sh) // 2  # pad with black around the middle
        return cv2.copyMakeBorder(frame, top, h - sh - top, left, w - sw - left, cv2.BORDER_CONSTANT, value=0)

    def camera_matrix(self, focal_px: float | None) -> list[float]:
        """K of the written frame: the source's focal length scaled with it, the principal point in its middle."""
        f = (focal_px if focal_px is not None else FOCAL_WIDTH_FRACTION * self.source[0]) * self.scale
        w, h = self.output
        return [f, 0.0, w / 2, 0.0, f, h / 2, 0.0, 0.0, 1.0]

    def describe(self) -> str:
        """How the written frame was made from the source's, for the summary ('' when it is the source's)."""
        w, h = self.source
        if self.output == self.source:
            return ""
        if self.scaled == self.output:
            return f"scaled from {w}x{h}"
        return f"{'padded' if self.mode == 'pad' else 'cropped'} from {w}x{h} to keep its aspect ratio"


def fit_frame(source: tuple[int, int], output: tuple[int, int], fit: str) -> Fit:
    """Scale that keeps the aspect ratio: `pad` shows the whole frame inside the output size, `crop` fills it
    and cuts the overhang, `none` keeps the native size."""
    if fit not in FITS:
        raise VideoError(f"--fit {fit!r} is not one of {', '.join(FITS)}")
    w, h = source
    if fit == "none":
        return Fit(fit, source, source, source, 1.0)
    ow, oh = output
    scale = min(ow / w, oh / h) if fit == "pad" else max(ow / w, oh / h)
    scaled = (min(ow, round(w * scale)), min(oh, round(h * scale))) if fit == "pad" else (
        max(ow, round(w * scale)), max(oh, round(h * scale)))
    return Fit(fit, source, output, scaled, scale)


def video_to_bag(video: Path, out: Path, fps: float | None = None, annotations: Path | None = None,
                 compressed: bool = False, storage: str = "mcap", fit: str = "none",
                 size: tuple[int, int] = OUTPUT_SIZE, focal_px: float | None = None, force: bool = False,
                 progress: bool = True) -> ImportSummary:
    """Write `video` to the new bag `out` (frames fitted to `size` by `fit`, CameraInfo of the written frame
    once a second); returns what was written.

    Stamps come from the container's timestamps (CAP_PROP_POS_MSEC), so variable-rate videos keep their
    timing; `fps` overrides them with a fixed rate (for files whose timestamps are broken).
    """
    if not video.is_file():
        raise VideoError(f"{video}: no such video file")
    if fit not in FITS:
        raise VideoError(f"--fit {fit!r} is not one of {', '.join(FITS)}")
    cap = cv2.VideoCapture(str(video))
    try:
        if not cap.isOpened():
            raise VideoError(f"{video}: OpenCV cannot open this video (unknown container or codec)")
        nominal = cap.get(cv2.CAP_PROP_FPS) or 0.0
        if fps is None and nominal <= 0:
            raise VideoError(f"{video}: the video reports no frame rate; give one with --fps")
        gt = read_csv(annotations, EPOCH_NS) if annotations else []
        with staged_output(out, force) as target:
            summary = _write(cap, video, target, fps, nominal, gt, compressed, storage, fit, size, focal_px, progress)
    finally:
        cap.release()
    summary.out = out
    return summary


def _write(cap: cv2.VideoCapture, video: Path, out: Path, fps: float | None, nominal: float, gt: list[Annotation],
           compressed: bool, storage: str, fit: str, size: tuple[int, int], focal_px: float | None,
           progress: bool) -> ImportSummary:
    total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    rate = fps or nominal
    writer = BagWriter(out, compressed=compressed, storage=storage)
    topic = TopicSummary(writer.image_topic + ("/compressed" if compressed else ""), video.name)
    bar = tqdm(total=total or None, unit="frame", desc=f"import {video.name}",
               disable=None if progress else True, leave=False)
    fits: dict[tuple[int, int], Fit] = {}
    first: float | None = None
    last_ns = EPOCH_NS
    info_due, info_size = EPOCH_NS, (0, 0)
    with writer:
        index = 0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            if fps is not None:
                t_s = index / fps
            else:
                pos = cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
                t_s = pos if index == 0 or pos > 0 else index / nominal
            if first is None:
                first = t_s
            ns = EPOCH_NS + round((t_s - first) * 1e9)
            if ns <= last_ns and topic.frames:  # duplicate or backwards container stamps: fall back to the rate
                ns = last_ns + round(1e9 / rate)
            source = (frame.shape[1], frame.shape[0])
            shape = fits.setdefault(source, fit_frame(source, size, fit))
            written = shape.apply(frame)
            writer.write_frame(ns, written)
            if ns >= info_due or shape.output != info_size:  # once a second, and whenever the size changes
                writer.write_camera_info(ns, shape.output[0], shape.output[1], shape.camera_matrix(focal_px))
                info_due, info_size = ns + 1_000_000_000, shape.output
            topic.add(ns, shape.output[0], shape.output[1], "jpeg" if compressed else "rgb8")
            last_ns = ns
            index += 1
            bar.update()
        for a in gt:
            writer.write_annotation(a)
    bar.close()
    if topic.frames == 0:
        raise VideoError(f"{video}: no frame could be decoded")
    topic.notes += [s.describe() for s in fits.values() if s.describe()]
    return ImportSummary(out, storage, [topic], len(gt))


def import_video(video: Path, out: Path, fps: float | None = None, annotations: Path | None = None,
                 compressed: bool = False, storage: str = "mcap", progress: bool = True, fit: str = "none",
                 size: tuple[int, int] = OUTPUT_SIZE, focal_px: float | None = None,
                 force: bool = False) -> tuple[int, float]:
    """video_to_bag(), returning (frames written, duration in s of the written stamps plus one frame)."""
    summary = video_to_bag(video, out, fps=fps, annotations=annotations, compressed=compressed, storage=storage,
                           fit=fit, size=size, focal_px=focal_px, force=force, progress=progress)
    topic = summary.topics[0]
    period = topic.span_s / (topic.frames - 1) if topic.frames > 1 else 0.0
    return topic.frames, topic.span_s + period
