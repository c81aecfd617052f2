"""import-images: folders of image files become bags in name order at a rate or at CSV stamps, frames at their
native size; outputs are staged so a failed import leaves nothing that looks complete."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from carefulness_ros.io.errors import ImporterError
from carefulness_ros.io.image_folder import BagOptions, import_images, natural_key, staged_output
from carefulness_ros.io.synthetic import EPOCH_NS
from tests.io.test_yarp import frame, pixels, read_bag


def _folder(tmp_path: Path, names: list[str], size: tuple[int, int] = (80, 60)) -> Path:
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, name in enumerate(names):
        assert cv2.imwrite(str(folder / name), frame(i, *size, mono=name.endswith(".pgm")))
    return folder


def test_files_go_in_natural_name_order_at_the_rate_and_native_size(tmp_path: Path) -> None:
    names = [f"frame_{i}.png" for i in (10, 2, 1, 11, 3)]
    folder = _folder(tmp_path, names, size=(64, 48))
    (folder / "notes.txt").write_text("not an image")
    summary = import_images(folder, tmp_path / "bag", rate_hz=20.0, options=BagOptions("raw"), progress=False)
    written = read_bag(tmp_path / "bag")["camera/image_raw"]
    assert [ns for ns, _ in written] == [EPOCH_NS + i * 50_000_000 for i in range(5)]
    assert all((m.width, m.height, m.encoding) == (64, 48, "rgb8") for _, m in written)
    order = sorted(names, key=natural_key)
    assert order == ["frame_1.png", "frame_2.png", "frame_3.png", "frame_10.png", "frame_11.png"]
    expected = cv2.cvtColor(frame(0, 64, 48), cv2.COLOR_BGR2RGB)  # frame_10.png holds the first frame drawn
    assert np.array_equal(pixels(written[3][1]), expected)
    assert "5 frames 64x48 rgb8, 0.20 s" in summary.paragraph()
    assert "1 files that are not images ignored (.txt)" in summary.paragraph()


def test_mixed_formats_and_sizes_each_keep_theirs(tmp_path: Path) -> None:
    folder = _folder(tmp_path, ["a.ppm", "b.pgm", "c.bmp"])
    assert cv2.imwrite(str(folder / "d.jpg"), frame(3, 160, 120))
    summary = import_images(folder, tmp_path / "bag", rate_hz=10.0, progress=False)
    written = read_bag(tmp_path / "bag")["camera/image_raw"]  # not all JPEG/PNG: raw frames
    assert [(m.encoding, m.width, m.height) for _, m in written] == [("rgb8", 80, 60), ("mono8", 80, 60),
                                                                     ("rgb8", 80, 60), ("rgb8", 160, 120)]
    assert dict(summary.topics[0].sizes) == {(80, 60): 3, (160, 120): 1}


def test_stamps_from_a_csv_order_the_frames_and_unlisted_files_are_skipped(tmp_path: Path) -> None:
    folder = _folder(tmp_path, ["a.jpg", "b.jpg", "c.jpg", "extra.jpg"])
    stamps = tmp_path / "stamps.csv"
    stamps.write_text("file,stamp_s\nb.jpg,1700000000.100\na.jpg,1700000000.250\nc.jpg,1700000000.300\n"
                      "gone.jpg,1700000000.400\n")
    summary = import_images(folder, tmp_path / "bag", stamps=stamps, progress=False)
    written = read_bag(tmp_path / "bag")["camera/image_raw/compressed"]  # JPEG files kept as they are
    assert [ns for ns, _ in written] == [1_700_000_000_100_000_000, 1_700_000_000_250_000_000,
                                         1_700_000_000_300_000_000]
    assert bytes(written[0][1].data) == (folder / "b.jpg").read_bytes()
    assert summary.topics[0].skipped == {"not in the stamps file": ["extra.jpg"], "missing": ["gone.jpg"]}
    relative = tmp_path / "relative.csv"
    relative.write_text("file,stamp_s\na.jpg,0.0\nb.jpg,0.5\n")
    summary = import_images(folder, tmp_path / "rel", stamps=relative, progress=False)
    assert [ns for ns, _ in read_bag(tmp_path / "rel")["camera/image_raw/compressed"]] == [EPOCH_NS,
                                                                                          EPOCH_NS + 500_000_000]
    assert "read as seconds from the recording's start" in summary.paragraph()


@pytest.mark.parametrize(("text", "problem"), [("name,time\na.jpg,1\n", "the first line must be the header"),
                                               ("file,stamp_s\na.jpg,soon\n", ":2: expected a file name and a stamp"),
                                               ("file,stamp_s\na.jpg,1\nb.jpg,-2\n", ":3: expected a file name"),
                                               ("file,stamp_s\na.jpg,1\na.jpg,2\n", ":3: a.jpg is listed twice"),
                                               ("file,stamp_s\na.jpg,1\nb.jpg,1\n", ":3: stamp 1 repeats line 2"),
                                               ("file,stamp_s\n", "lists no file")])
def test_a_malformed_stamps_file_is_one_sentence_naming_the_line(tmp_path: Path, text: str, problem: str) -> None:
    folder = _folder(tmp_path, ["a.jpg", "b.jpg"])
    stamps = tmp_path / "stamps.csv"
    stamps.write_text(text)
    with pytest.raises(ImporterError) as err:
        import_images(folder, tmp_path / "bag", stamps=stamps, progress=False)
    assert problem in str(err.value) and str(stamps) in str(err.value)
    assert not (tmp_path / "bag").exists()


def test_folders_without_images_and_unreadable_files(tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "readme.md").write_text("no frames here")
    with pytest.raises(ImporterError, match="holds no image files"):
        import_images(empty, tmp_path / "bag", rate_hz=10, progress=False)
    with pytest.raises(ImporterError, match="no such folder"):
        import_images(tmp_path / "nowhere", tmp_path / "bag", rate_hz=10, progress=False)
    folder = _folder(tmp_path, ["1.png", "2.png", "3.png"])
    (folder / "2.png").write_bytes(b"\x89PNG broken")
    summary = import_images(folder, tmp_path / "bag", rate_hz=10, progress=False)
    assert summary.topics[0].frames == 2 and summary.topics[0].skipped == {"unreadable": ["2.png"]}
    assert not (tmp_path / "bag.partial").exists()


def test_a_failing_import_leaves_neither_output_nor_partial(tmp_path: Path) -> None:
    out = tmp_path / "bag"
    with pytest.raises(RuntimeError), staged_output(out) as target:
        target.mkdir()
        (target / "metadata.yaml").write_text("half written")
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    stale = tmp_path / "bag.partial"
    stale.mkdir()
    (stale / "junk").write_text("left by a killed run")
    folder = _folder(tmp_path, ["a.png"])
    import_images(folder, out, rate_hz=5, progress=False)
    assert (out / "metadata.yaml").is_file() and not stale.exists()
