"""import-video: real footage becomes a bag with the clip's frame count and duration."""

from __future__ import annotations

from pathlib import Path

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
