"""import-video: real footage becomes a bag with the clip's frame count and duration."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import pytest

from carefulness_ros.io.bags import ReadReport, choose_image_topic, iter_frames, open_reader
from carefulness_ros.io.errors import VideoError
from carefulness_ros.io.video import import_video
from tests.conftest import realworld


def test_bottle_clip_keeps_its_frames_and_timing(tmp_path: Path) -> None:
    clip = realworld("bottle-detection.mp4")
    cap = cv2.VideoCapture(str(clip))
    count, fps = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), cap.get(cv2.CAP_PROP_FPS)
    cap.release()
    frames, duration = import_video(clip, tmp_path / "bottle", progress=False)
    assert frames == count == 1189
    assert duration == pytest.approx(count / fps, abs=0.05)  # 39.9 s
    reader = open_reader(tmp_path / "bottle")
    try:
        topic, _ = choose_image_topic(reader, tmp_path / "bottle", None)
        stamps = [f.stamp_ns for f in iter_frames(reader, topic, ReadReport(tmp_path))]
    finally:
        reader.close()
    assert len(stamps) == count
    assert (stamps[-1] - stamps[0]) / 1e9 == pytest.approx((count - 1) / fps, abs=0.05)
    assert stamps == sorted(stamps)


def test_a_file_that_is_not_a_video_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "notes.mp4"
    bad.write_text("this is not a video")
    with pytest.raises(VideoError, match="cannot open"):
        import_video(bad, tmp_path / "out", progress=False)


def _wide_video(path: Path, size: tuple[int, int] = (160, 90), frames: int = 20) -> Path:
    """A 16:9 MJPG clip at 25 fps: a bright frame with a moving dark bar."""
    import numpy as np

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 25.0, size)
    for i in range(frames):
        img = np.full((size[1], size[0], 3), 200, np.uint8)
        img[:, 4 * i:4 * i + 10] = 30
        writer.write(img)
    writer.release()
    return path


def _frames_and_info(bag: Path) -> tuple[list[Any], list[Any]]:
    reader = open_reader(bag)
    try:
        frames: list[Any] = []
        infos: list[Any] = []
        for connection, _, raw in reader.messages():
            msg: Any = reader.deserialize(raw, connection.msgtype)
            (infos if connection.msgtype.endswith("CameraInfo") else frames).append(msg)
        return frames, infos
    finally:
        reader.close()


@pytest.mark.parametrize(("fit", "size", "focal"), [("pad", (320, 240), 0.8 * 160 * 2),
                                                    ("crop", (320, 240), 0.8 * 160 * 240 / 90),
                                                    ("none", (160, 90), 0.8 * 160)])
def test_fit_keeps_the_aspect_ratio_and_camera_info_describes_the_written_frame(
        tmp_path: Path, fit: str, size: tuple[int, int], focal: float) -> None:
    import numpy as np

    from carefulness_ros.io.video import video_to_bag

    clip = _wide_video(tmp_path / "wide.avi")
    summary = video_to_bag(clip, tmp_path / "bag", fit=fit, progress=False)
    frames, infos = _frames_and_info(tmp_path / "bag")
    assert len(frames) == summary.topics[0].frames == 20
    first = frames[0]
    assert (first.width, first.height, first.encoding) == (*size, "rgb8")
    rgb = np.frombuffer(first.data, np.uint8).reshape(size[1], size[0], 3)
    if fit == "pad":  # 160x90 scaled by 2 is 320x180: 30 black rows above and below
        assert rgb[:29].max() < 10 and rgb[-29:].max() < 10 and rgb[40:200, 100].min() > 150
        assert "padded from 160x90 to keep its aspect ratio" in summary.paragraph()
    if fit == "crop":  # scaled by 2.67 to 427x240, the middle 320 columns: no black bars
        assert rgb[:, 200].min() > 150
    assert infos and len(infos) == 1  # one a second: the clip lasts 0.8 s
    info = infos[0]
    assert (info.width, info.height) == size
    k = list(info.k)
    assert k[0] == pytest.approx(focal, rel=1e-3) and k[4] == k[0]
    assert (k[2], k[5]) == (size[0] / 2, size[1] / 2)


def test_video_outputs_are_refused_when_present_and_rewritten_with_force(tmp_path: Path) -> None:
    from carefulness_ros.io.errors import ImporterError
    from carefulness_ros.io.video import video_to_bag

    clip = _wide_video(tmp_path / "wide.avi", frames=5)
    video_to_bag(clip, tmp_path / "bag", progress=False)
    with pytest.raises(ImporterError, match="already exists; give --force"):
        video_to_bag(clip, tmp_path / "bag", progress=False)
    summary = video_to_bag(clip, tmp_path / "bag", fit="none", force=True, progress=False)
    assert summary.topics[0].sizes == {(160, 90): 5}
    bad = tmp_path / "bad.avi"
    bad.write_bytes(b"RIFF" + bytes(64))
    with pytest.raises(VideoError):
        video_to_bag(bad, tmp_path / "bad_bag", progress=False)
    assert not (tmp_path / "bad_bag").exists() and not (tmp_path / "bad_bag.partial").exists()
