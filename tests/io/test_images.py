"""Image messages to grayscale: every encoding, step padding, and every malformed message refused."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from carefulness_ros.io.errors import ImageError
from carefulness_ros.io.images import compressed_to_gray, image_to_gray, message_to_gray


def bgr_image(h: int = 24, w: int = 32) -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.integers(0, 255, (h, w, 3), dtype=np.uint8)


def msg(encoding: str, data: bytes, h: int, w: int, step: int, big: int = 0) -> SimpleNamespace:
    return SimpleNamespace(encoding=encoding, data=data, height=h, width=w, step=step, is_bigendian=big)


def packed(bgr: np.ndarray, encoding: str) -> bytes:
    if encoding == "rgb8":
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).tobytes()
    if encoding == "bgr8":
        return bgr.tobytes()
    if encoding == "rgba8":
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGBA).tobytes()
    if encoding == "bgra8":
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA).tobytes()
    if encoding == "mono8":
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).tobytes()
    if encoding == "mono16":
        return (cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(np.uint16) * 257).astype("<u2").tobytes()
    raise AssertionError(encoding)


@pytest.mark.parametrize(("encoding", "channels"),
                         [("rgb8", 3), ("bgr8", 3), ("rgba8", 4), ("bgra8", 4), ("mono8", 1), ("mono16", 2)])
def test_encodings_give_the_same_gray(encoding: str, channels: int) -> None:
    bgr = bgr_image()
    expected = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(int)
    gray = image_to_gray(msg(encoding, packed(bgr, encoding), 24, 32, 32 * channels))
    if gray.dtype == np.uint16:
        gray = (gray // 257)
    assert gray.shape == (24, 32)
    assert np.abs(gray.astype(int) - expected).max() <= 1


@pytest.mark.parametrize("encoding", ["yuv422", "uyvy", "yuv422_yuy2", "yuyv"])
def test_yuv422_variants_read_the_luma(encoding: str) -> None:
    h, w = 8, 16
    luma = np.arange(h * w, dtype=np.uint8).reshape(h, w)
    data = np.zeros((h, w, 2), np.uint8)
    y_first = encoding in ("yuv422_yuy2", "yuyv")
    data[..., 0 if y_first else 1] = luma
    data[..., 1 if y_first else 0] = 128
    gray = image_to_gray(msg(encoding, data.tobytes(), h, w, w * 2))
    assert np.array_equal(gray, luma)


def test_step_padding_is_dropped() -> None:
    bgr = bgr_image()
    rows = np.zeros((24, 32 * 3 + 8), np.uint8)
    rows[:, : 32 * 3] = bgr.reshape(24, -1)
    gray = image_to_gray(msg("bgr8", rows.tobytes(), 24, 32, 32 * 3 + 8))
    assert np.array_equal(gray, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))


def test_big_endian_mono16() -> None:
    values = np.array([[0, 65535], [256, 1]], dtype=">u2")
    gray = image_to_gray(msg("mono16", values.tobytes(), 2, 2, 4, big=1))
    assert gray.tolist() == [[0, 65535], [256, 1]]


@pytest.mark.parametrize(("m", "words"), [
    (msg("bgr8", b"\0" * 100, 24, 32, 96), "data has 100 bytes"),
    (msg("bgr8", b"\0" * (96 * 24 + 5), 24, 32, 96), "data has"),
    (msg("bgr8", b"", 0, 0, 0), "both sides must be positive"),
    (msg("bgr8", b"", 100_000, 100_000, 300_000), "more than"),
    (msg("bgr8", b"\0" * 100, 10, 10, 10), "step 10 is shorter"),
    (msg("32FC1", b"\0" * 400, 10, 10, 40), "unsupported image encoding"),
])
def test_malformed_images_are_refused_with_a_reason(m: SimpleNamespace, words: str) -> None:
    with pytest.raises(ImageError, match=words):
        image_to_gray(m)


@pytest.mark.parametrize("ext", [".jpg", ".png"])
def test_compressed_images(ext: str) -> None:
    bgr = bgr_image(48, 64)
    ok, buf = cv2.imencode(ext, bgr)
    gray = message_to_gray(SimpleNamespace(format="jpeg" if ext == ".jpg" else "png", data=buf.tobytes()))
    assert gray.shape == (48, 64)


@pytest.mark.parametrize(("fmt", "data", "words"), [
    ("jpeg", b"", "no data"),
    ("jpeg", b"not a jpeg at all", "does not decode"),
    ("tiff", b"II*\0", "unsupported compressed format"),
])
def test_bad_compressed_images(fmt: str, data: bytes, words: str) -> None:
    with pytest.raises(ImageError, match=words):
        compressed_to_gray(SimpleNamespace(format=fmt, data=data))


def test_a_png_claiming_a_gigantic_size_is_refused_not_allocated() -> None:
    ok, buf = cv2.imencode(".png", np.zeros((4, 4), np.uint8))
    data = bytearray(buf.tobytes())
    data[16:24] = (200_000).to_bytes(4, "big") + (200_000).to_bytes(4, "big")  # IHDR width, height
    with pytest.raises(ImageError):
        compressed_to_gray(SimpleNamespace(format="png", data=bytes(data)))
