"""Front-end ground truth beside a bag: `NAME.truth.csv`, the drawn hand's image position per camera frame.

Positions are pixels of the rendered frame (synth.scene.WIDTH x HEIGHT, 320 x 240, y down), as both
synthetic renderers draw it; the scorer scales them to the flow stage's size.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from carefulness_ros.io.errors import AnnotationError
from carefulness_ros.synth.truth import HandTrack

HEADER = ("t_s", "x_px", "y_px", "depth_m")


def truth_path(bag: Path) -> Path:
    """Where the ground truth of `bag` lives: beside it, like the annotation CSV."""
    return bag.with_name(bag.name + ".truth.csv")


def write_truth(path: Path, tracks: list[HandTrack], origin_ns: int) -> None:
    """Write hand tracks (seconds from `origin_ns`, the first camera frame; pixels of the camera image)."""
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(HEADER)
        for track in tracks:
            for ns, (x, y), d in zip(track.stamps_ns, track.position_px, track.depth_m, strict=True):
                writer.writerow([f"{(int(ns) - origin_ns) / 1e9:.6f}", f"{x:.3f}", f"{y:.3f}", f"{d:.4f}"])


def read_truth(path: Path, origin_ns: int) -> HandTrack:
    """Read a truth CSV; AnnotationError naming the file, line and problem."""
    try:
        rows = list(csv.reader(path.read_text().splitlines()))
    except OSError as err:
        raise AnnotationError(f"cannot read ground truth {path}: {err.strerror}") from err
    if not rows or tuple(c.strip() for c in rows[0][:4]) != HEADER:
        raise AnnotationError(f"{path}: the first line must be the header {','.join(HEADER)}")
    try:
        values = np.array([[float(c) for c in row[:4]] for row in rows[1:] if row], float).reshape(-1, 4)
    except ValueError as err:
        raise AnnotationError(f"{path}: every row must hold four numbers {','.join(HEADER)} ({err})") from err
    if not np.isfinite(values).all():
        raise AnnotationError(f"{path}: holds values that are not finite numbers")
    stamps = origin_ns + np.round(values[:, 0] * 1e9).astype(np.int64)
    if len(stamps) > 1 and (np.diff(stamps) <= 0).any():
        raise AnnotationError(f"{path}: times must increase from row to row")
    return HandTrack(stamps, values[:, 1:3], values[:, 3])
