"""The import commands as a user runs them: defaults in --help, a one-paragraph summary on success, one line and a
non-zero exit on bad input, never a traceback or a partial output."""

from __future__ import annotations

import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.conftest import cli
from tests.io.test_yarp import frame, write_dump

IMPORTS = ["import-video", "import-yarp", "import-images", "import-dataset"]


def _one_line_failure(result: subprocess.CompletedProcess[str]) -> str:
    """The one line a failed command printed (exit status 1, no traceback)."""
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr and result.stderr.strip().count("\n") == 0, result.stderr
    return result.stderr


@pytest.mark.parametrize("command", IMPORTS)
def test_help_states_every_default(command: str) -> None:
    result = cli(command, "--help")
    assert result.returncode == 0 and f"usage: carefulness {command}" in result.stdout
    text = " ".join(result.stdout.split())
    assert "--force" in text and "(default: refuse)" in text and "(default: mcap)" in text
    if command == "import-video":
        assert "(default: none)" in text and "(default: 320x240" in text
    if command in ("import-yarp", "import-images", "import-dataset"):
        assert "default: frames as stored" in text


def test_import_yarp_prints_one_paragraph_and_refuses_to_overwrite(tmp_path: Path) -> None:
    write_dump(tmp_path / "left", [frame(i) for i in range(6)], form="txrx")
    write_dump(tmp_path / "right", [frame(i, mono=True) for i in range(6)], form="txrx")
    out = tmp_path / "bag"
    args = ["import-yarp", str(tmp_path / "left"), str(out), "--image-topic", "left/image_raw", "--topic",
            f"right/image_raw={tmp_path / 'right'}", "--rx-time", "--storage", "sqlite3"]
    result = cli(*args)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"wrote {out} (sqlite3): left/image_raw from ")
    assert "right/image_raw from" in lines[0] and "6 frames 80x60 mono8" in lines[0]
    assert list(out.glob("*.db3"))
    err = _one_line_failure(cli(*args))
    assert f"carefulness import-yarp: {out} already exists; give --force to replace it" in err
    assert cli(*args, "--force").returncode == 0


def test_import_yarp_bad_input_is_one_line(tmp_path: Path) -> None:
    write_dump(tmp_path / "d", [frame(i) for i in range(4)])
    log = tmp_path / "d" / "data.log"
    log.write_text(log.read_text().replace("102 ", "102x ", 1))
    err = _one_line_failure(cli("import-yarp", str(tmp_path / "d"), str(tmp_path / "bag")))
    assert f"{log}:3: expected 'counter time [time] file [code]'" in err
    assert not (tmp_path / "bag").exists() and not (tmp_path / "bag.partial").exists()
    usage = cli("import-yarp", str(tmp_path / "d"), str(tmp_path / "bag"), "--topic", "right")
    assert usage.returncode == 2 and "is not NAME=DIR" in usage.stderr


def test_import_images_needs_a_rate_or_stamps(tmp_path: Path) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(3):
        cv2.imwrite(str(folder / f"f{i}.png"), frame(i))
    usage = cli("import-images", str(folder), str(tmp_path / "bag"))
    assert usage.returncode == 2 and "one of the arguments --rate --stamps is required" in usage.stderr
    result = cli("import-images", str(folder), str(tmp_path / "bag"), "--rate", "10", "--raw")
    assert result.returncode == 0, result.stderr
    assert "camera/image_raw from" in result.stdout and "3 frames 80x60 rgb8, 0.20 s" in result.stdout


def test_import_video_fits_and_reports(tmp_path: Path) -> None:
    clip = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(clip), cv2.VideoWriter.fourcc(*"MJPG"), 25.0, (160, 90))
    for i in range(10):
        img = np.full((90, 160, 3), 180, np.uint8)
        img[:, 5 * i:5 * i + 8] = 20
        writer.write(img)
    writer.release()
    result = cli("import-video", str(clip), str(tmp_path / "bag"), "--fit", "crop", "--size", "200x150")
    assert result.returncode == 0, result.stderr
    assert "10 frames 200x150 rgb8" in result.stdout and "cropped from 160x90" in result.stdout
    usage = cli("import-video", str(clip), str(tmp_path / "b2"), "--size", "wide")
    assert usage.returncode == 2 and "is not WIDTHxHEIGHT" in usage.stderr
    err = _one_line_failure(cli("import-video", str(tmp_path / "none.mp4"), str(tmp_path / "b3")))
    assert "no such video file" in err


def test_import_dataset_reads_the_layout_and_workbook_before_writing(tmp_path: Path) -> None:
    root = tmp_path / "root"
    write_dump(root / "cam_0" / "P01" / "trial_01", [frame(i) for i in range(4)])
    out = tmp_path / "bags"
    err = _one_line_failure(cli("import-dataset", str(root), str(out), "--camera", "3"))
    assert "has no cam_3 (it has cam_0); choose a camera with --camera" in err
    err = _one_line_failure(cli("import-dataset", str(root), str(out), "--trials", str(tmp_path / "trials.xlsx")))
    assert "no such workbook" in err
    err = _one_line_failure(cli("import-dataset", str(root), str(out), "--participants", "P01,P09"))
    assert "has no participant P09 (participants: P01)" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["root"]
