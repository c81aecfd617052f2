"""sensor_msgs Image / CompressedImage to grayscale numpy, for rclpy and rosbags messages alike.

Every field is validated: generated message classes do not check that data matches step x height.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from carefulness_ros.io.errors import ImageError

MAX_PIXELS = 8192 * 8192  # larger claims are refused before anything is allocated
MAX_COMPRESSED_BYTES = 64 * 1024 * 1024

# encoding -> (channels, bytes per channel, conversion of the channel-stacked array to gray)
_ENCODINGS: dict[str, tuple[int, int, int | None]] = {
    "mono8": (1, 1, None), "8uc1": (1, 1, None),
    "mono16": (1, 2, None), "16uc1": (1, 2, None),
    "rgb8": (3, 1, cv2.COLOR_RGB2GRAY), "bgr8": (3, 1, cv2.COLOR_BGR2GRAY), "8uc3": (3, 1, cv2.COLOR_BGR2GRAY),
    "rgba8": (4, 1, cv2.COLOR_RGBA2GRAY), "bgra8": (4, 1, cv2.COLOR_BGRA2GRAY), "8uc4": (4, 1, cv2.COLOR_BGRA2GRAY),
    "rgb16": (3, 2, cv2.COLOR_RGB2GRAY), "bgr16": (3, 2, cv2.COLOR_BGR2GRAY),
    # packed 4:2:2, 2 bytes a pixel; the luma is read directly
    "yuv422": (2, 1, cv2.COLOR_YUV2GRAY_UYVY), "uyvy": (2, 1, cv2.COLOR_YUV2GRAY_UYVY),
    "yuv422_yuy2": (2, 1, cv2.COLOR_YUV2GRAY_YUY2), "yuyv": (2, 1, cv2.COLOR_YUV2GRAY_YUY2),
    "bayer_rggb8": (1, 1, cv2.COLOR_BayerRG2GRAY), "bayer_bggr8": (1, 1, cv2.COLOR_BayerBG2GRAY),
    "bayer_gbrg8": (1, 1, cv2.COLOR_BayerGB2GRAY), "bayer_grbg8": (1, 1, cv2.COLOR_BayerGR2GRAY),
}
SUPPORTED_ENCODINGS = tuple(sorted(_ENCODINGS))


def time_ns(t: Any) -> int:
    """Nanoseconds of a builtin_interfaces/Time (rclpy or rosbags)."""
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def stamp_ns(header: Any) -> int:
    """Nanoseconds of a std_msgs/Header stamp (rclpy or rosbags)."""
    return time_ns(header.stamp)


def image_to_gray(msg: Any) -> np.ndarray:
    """A sensor_msgs/Image as a 2-D uint8 (or uint16 for 16-bit encodings) grayscale array."""
    encoding = str(msg.encoding).lower()
    if encoding not in _ENCODINGS:
        raise ImageError(f"unsupported image encoding {msg.encoding!r}; publish one of "
                         f"{', '.join(SUPPORTED_ENCODINGS)}")
    channels, depth, conversion = _ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise ImageError(f"image is {width}x{height}; both sides must be positive")
    if height * width > MAX_PIXELS:
        raise ImageError(f"image claims {width}x{height} pixels, more than the {MAX_PIXELS} this node accepts")
    row = width * channels * depth
    if step < row:
        raise ImageError(f"step {step} is shorter than a {width}-pixel {encoding} row ({row} bytes)")
    data = msg.data
    size = len(data)
    if size != step * height:
        raise ImageError(f"data has {size} bytes but step x height is {step * height} ({step} x {height})")
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data.view(np.uint8)
    rows = buf.reshape(height, step)[:, :row]  # drops the padding at the end of each row
    if depth == 2:
        big_endian = bool(getattr(msg, "is_bigendian", 0))
        pixels = np.ascontiguousarray(rows).view(">u2" if big_endian else "<u2").astype(np.uint16, copy=False)
        pixels = pixels.reshape(height, width, channels)
        gray16: np.ndarray = pixels[..., 0] if channels == 1 else cv2.cvtColor(pixels, conversion)  # type: ignore[arg-type]
        return gray16
    pixels8: np.ndarray = rows.reshape(height, width, channels)
    if conversion is None:
        return pixels8.reshape(height, width)
    return cv2.cvtColor(pixels8, conversion)


def compressed_to_gray(msg: Any) -> np.ndarray:
    """A sensor_msgs/CompressedImage (jpeg, png) as a 2-D uint8 grayscale array."""
    fmt = str(msg.format).lower()
    if "compresseddepth" in fmt:  # image_transport's depth plugin: a header before the PNG, depth not light
        raise ImageError(f"compressed format {msg.format!r} is a depth map, not a camera image; choose the camera's "
                         "image topic with --image-topic")
    if not any(token in fmt for token in ("jpeg", "jpg", "png")):
        raise ImageError(f"unsupported compressed format {msg.format!r}; publish jpeg or png")
    data = msg.data
    if len(data) == 0:
        raise ImageError("compressed image has no data")
    if len(data) > MAX_COMPRESSED_BYTES:
        raise ImageError(f"compressed image of {len(data)} bytes exceeds the {MAX_COMPRESSED_BYTES}-byte limit")
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data.view(np.uint8)
    try:
        gray = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
    except cv2.error as err:
        raise ImageError(f"compressed {msg.format!r} image cannot be decoded: {err.msg.strip()}") from err
    if gray is None or gray.size == 0:
        raise ImageError(f"compressed image does not decode as {msg.format!r} (damaged or wrong format)")
    return gray


def message_to_gray(msg: Any) -> np.ndarray:
    """Image or CompressedImage, whichever `msg` is."""
    return compressed_to_gray(msg) if hasattr(msg, "format") else image_to_gray(msg)
