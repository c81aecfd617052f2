"""Importing any video OpenCV can read into a rosbag2 of 320x240 frames with the video's real timing."""

from __future__ import annotations

from pathlib import Path

import cv2
from tqdm import tqdm

from carefulness_ros.io.annotations import read_csv
from carefulness_ros.io.bags import BagWriter
from carefulness_ros.io.errors import VideoError
from carefulness_ros.io.synthetic import EPOCH_NS


def import_video(video: Path, out: Path, fps: float | None = None, annotations: Path | None = None,
                 compressed: bool = False, storage: str = "mcap", progress: bool = True) -> tuple[int, float]:
    """Write `video` to the bag `out`; returns (frames written, duration in s of the written stamps).

    Stamps come from the container's timestamps (CAP_PROP_POS_MSEC), so variable-rate videos keep their
    timing; `fps` overrides them with a fixed rate (for files whose timestamps are broken).
    """
    if not video.is_file():
        raise VideoError(f"{video}: no such video file")
    cap = cv2.VideoCapture(str(video))
    if not cap.isOpened():
        raise VideoError(f"{video}: OpenCV cannot open this video (unknown container or codec)")
    nominal = cap.get(cv2.CAP_PROP_FPS) or 0.0
    total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    if fps is None and nominal <= 0:
        raise VideoError(f"{video}: the video reports no frame rate; give one with --fps")
    gt = read_csv(annotations, EPOCH_NS) if annotations else []
    written, first, last_ns = 0, None, EPOCH_NS
    bar = tqdm(total=total or None, unit="frame", desc=f"import {video.name}",
               disable=None if progress else True, leave=False)
    with BagWriter(out, compressed=compressed, storage=storage) as writer:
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
            if ns <= last_ns and written:  # duplicate or backwards container stamps: fall back to the rate
                ns = last_ns + round(1e9 / (fps or nominal))
            small = cv2.resize(frame, (320, 240), interpolation=cv2.INTER_AREA)
            writer.write_frame(ns, small)
            if written == 0:
                writer.write_camera_info(ns, 320, 240, [256.0, 0, 160.0, 0, 256.0, 120.0, 0, 0, 1])
            last_ns = ns
            written += 1
            index += 1
            bar.update()
        for a in gt:
            writer.write_annotation(a)
    bar.close()
    cap.release()
    if written == 0:
        raise VideoError(f"{video}: no frame could be decoded")
    return written, (last_ns - EPOCH_NS) / 1e9 + 1.0 / (fps or nominal)
