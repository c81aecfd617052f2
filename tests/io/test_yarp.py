"""import-yarp: yarpdatadumper dumps in every form the dumper has written, damaged ones too, become bags whose
frames keep the log's stamps, their native size and encoding; lost frames and skipped files are counted."""

from __future__ import annotations

from collections.abc import Sequence
from decimal import Decimal
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from carefulness_ros.io.bags import open_reader, read_annotations
from carefulness_ros.io.errors import ImporterError, YarpDumpError
from carefulness_ros.io.image_folder import BagOptions
from carefulness_ros.io.images import message_to_gray, stamp_ns
from carefulness_ros.io.yarp import import_yarp, lost_frames, read_dump

T0 = 1_700_000_000.0  # seconds, as yarp's Time::now() gives them


def frame(i: int, width: int = 80, height: int = 60, mono: bool = False) -> np.ndarray:
    """A textured frame with a square that moves one pixel a frame (BGR, or 2-D for mono)."""
    yy, xx = np.mgrid[0:height, 0:width]
    img = np.stack([(xx * 3) % 256, (yy * 4) % 256, ((xx + yy) * 2) % 256], axis=2).astype(np.uint8)
    img[10:25, i % (width - 15):i % (width - 15) + 15] = (20, 40, 250)
    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if mono else img


def write_dump(folder: Path, frames: Sequence[np.ndarray], *, ext: str = ".ppm", form: str = "info",
               times: Sequence[float] | None = None, rx_offset: float = 0.004, counters: Sequence[int] | None = None,
               fps: float = 30.0, quality: int = 95) -> list[float]:
    """Write `frames` as yarpdatadumper does; returns the sender times [s] of the lines.

    form: info (info.log with Type/Stamp/source lines, `counter tx file [code]`), txrx (both times on each line,
    Stamp: tx+rx), rx (receiver time only, Stamp: rx), old (2012: `Type: Image:ppm;` and a Source line at the top
    of data.log, tab separated, no pixel code), bare (data.log lines only).
    """
    folder.mkdir(parents=True)
    times = list(times) if times is not None else [T0 + i / fps for i in range(len(frames))]
    counters = list(counters) if counters is not None else list(range(100, 100 + len(frames)))
    lines = []
    if form == "old":
        lines += ["Type: Image:ppm;", "", "Source: /icub/cam/left [connected]"]
    for i, (img, t) in enumerate(zip(frames, times, strict=True)):
        name = f"{i:08d}{'.pgm' if ext == '.ppm' and img.ndim == 2 else ext}"
        params = [cv2.IMWRITE_JPEG_QUALITY, quality] if ext == ".jpg" else []
        assert cv2.imwrite(str(folder / name), img, params)
        code = "[mono]" if img.ndim == 2 else "[rgb]"
        if form == "old":
            lines.append(f"{counters[i]}\t{t:.6f}\t{name}")
        elif form == "txrx":
            lines.append(f"{counters[i]} {t:.6f} {t + rx_offset:.6f} {name} {code}")
        elif form == "rx":
            lines.append(f"{counters[i]} {t + rx_offset:.6f} {name} {code}")
        else:
            lines.append(f"{counters[i]} {t:.6f} {name} {code}")
    (folder / "data.log").write_text("\n".join(lines) + "\n")
    kind = {".jpg": "Image:jpg", ".png": "Image:png"}.get(ext, "Image")
    stamp = {"txrx": "tx+rx", "rx": "rx"}.get(form, "tx")
    if form in ("info", "txrx", "rx"):
        (folder / "info.log").write_text(f"Type: {kind};\nStamp: {stamp};\n[{T0 - 1:.6f}] /icub/cam/left "
                                         "[connected]\n")
    return times


def log_ns(t: float) -> int:
    """The stamp a time written into data.log stands for (the dumper writes microseconds)."""
    return int(Decimal(f"{t:.6f}") * 1_000_000_000)


def read_bag(path: Path) -> dict[str, list[tuple[int, Any]]]:
    """topic -> [(header stamp, message)] of every image and camera-info topic of the bag."""
    reader = open_reader(path)
    try:
        out: dict[str, list[tuple[int, Any]]] = {}
        for connection, _, raw in reader.messages():
            if connection.msgtype.startswith("sensor_msgs"):
                msg: Any = reader.deserialize(raw, connection.msgtype)
                out.setdefault(connection.topic, []).append((stamp_ns(msg.header), msg))
        return out
    finally:
        reader.close()


def pixels(msg: Any) -> np.ndarray:
    """A raw Image message's pixels as written (H x W x 3 RGB, or H x W)."""
    data = np.frombuffer(msg.data, np.uint8)
    channels = {"rgb8": 3, "mono8": 1}[msg.encoding]
    img = data.reshape(msg.height, msg.width, channels)
    return img[:, :, 0] if channels == 1 else img


@pytest.mark.parametrize("form", ["info", "txrx", "rx", "old", "bare"])
def test_every_log_form_gives_the_logged_stamps_and_the_native_frames(tmp_path: Path, form: str) -> None:
    frames = [frame(i) for i in range(12)]
    times = write_dump(tmp_path / "left", frames, form=form)
    summary = import_yarp([("camera/image_raw", tmp_path / "left")], tmp_path / "bag", progress=False)
    written = read_bag(tmp_path / "bag")["camera/image_raw"]
    offset = 0.004 if form == "rx" else 0.0  # a receiver-only dump is stamped by the receiver
    assert [ns for ns, _ in written] == [log_ns(t + offset) for t in times]
    assert all((m.width, m.height, m.encoding) == (80, 60, "rgb8") for _, m in written)
    assert np.array_equal(pixels(written[5][1]), cv2.cvtColor(frames[5], cv2.COLOR_BGR2RGB))  # PPM is lossless
    topic = summary.topics[0]
    assert (topic.frames, topic.lost, topic.skipped) == (12, 0, {})
    assert "12 frames 80x60 rgb8, 0.37 s" in summary.paragraph() and "no frame lost" in summary.paragraph()
    if form == "rx":
        assert "only the receiver's times" in summary.paragraph()
    if form in ("old", "bare"):
        assert "does not say whose clock" in summary.paragraph()


@pytest.mark.parametrize(("ext", "mono", "encoding"), [(".ppm", True, "mono8"), (".png", False, "png"),
                                                       (".png", True, "png"), (".jpg", False, "jpeg")])
def test_mono_png_and_jpeg_dumps_keep_their_encoding(tmp_path: Path, ext: str, mono: bool, encoding: str) -> None:
    frames = [frame(i, 96, 72, mono=mono) for i in range(6)]
    write_dump(tmp_path / "d", frames, ext=ext)
    import_yarp([("eye/image_raw", tmp_path / "d")], tmp_path / "bag", progress=False)
    topics = read_bag(tmp_path / "bag")
    if encoding == "mono8":
        written = topics["eye/image_raw"]
        assert all((m.encoding, m.width, m.height) == ("mono8", 96, 72) for _, m in written)
        assert np.array_equal(pixels(written[3][1]), frames[3])
        return
    written = topics["eye/image_raw/compressed"]  # JPEG and PNG files go into the bag as they are
    assert [m.format for _, m in written] == [encoding] * 6
    name = tmp_path / "d" / f"{3:08d}{ext}"
    assert bytes(written[3][1].data) == name.read_bytes()
    gray = message_to_gray(written[3][1])
    assert gray.shape == (72, 96)


def test_raw_and_compressed_options_override_the_stored_encoding(tmp_path: Path) -> None:
    write_dump(tmp_path / "jpg", [frame(i) for i in range(4)], ext=".jpg")
    write_dump(tmp_path / "ppm", [frame(i) for i in range(4)], ext=".ppm", times=[T0 + 0.01 + i / 30 for i in range(4)])
    import_yarp([("a/image_raw", tmp_path / "jpg")], tmp_path / "raw", options=BagOptions("raw"), progress=False)
    import_yarp([("a/image_raw", tmp_path / "ppm")], tmp_path / "packed", options=BagOptions("compressed"),
                progress=False)
    assert {m.encoding for _, m in read_bag(tmp_path / "raw")["a/image_raw"]} == {"rgb8"}
    assert {m.format for _, m in read_bag(tmp_path / "packed")["a/image_raw/compressed"]} == {"jpeg"}


def test_rx_time_chooses_the_receivers_clock_and_is_refused_where_none_was_logged(tmp_path: Path) -> None:
    times = write_dump(tmp_path / "both", [frame(i) for i in range(5)], form="txrx", rx_offset=0.25)
    import_yarp([("c/image_raw", tmp_path / "both")], tmp_path / "rx", rx_time=True, progress=False)
    assert [ns for ns, _ in read_bag(tmp_path / "rx")["c/image_raw"]] == [log_ns(t + 0.25) for t in times]
    write_dump(tmp_path / "tx", [frame(i) for i in range(5)], form="info")
    with pytest.raises(YarpDumpError, match=r"--rx-time: .*tx logs only the sender's times \(Stamp: tx\); leave out"):
        import_yarp([("c/image_raw", tmp_path / "tx")], tmp_path / "no", rx_time=True, progress=False)
    assert not (tmp_path / "no").exists()


def test_counter_jumps_and_time_gaps_are_reported_as_lost_frames(tmp_path: Path) -> None:
    n = 30
    counters = [i + (4 if i >= 10 else 0) + (2 if i >= 20 else 0) for i in range(n)]  # 4 and 2 frames lost
    times = [T0 + (c - counters[0]) / 30 for c in counters]  # the times jump with the counter
    write_dump(tmp_path / "d", [frame(i) for i in range(n)], times=times, counters=counters)
    summary = import_yarp([("camera/image_raw", tmp_path / "d")], tmp_path / "bag", progress=False)
    topic = summary.topics[0]
    assert topic.lost == 6 and topic.frames == n
    assert topic.lost_detail.startswith("6 frames lost: the counter jumps twice (by up to 5)")
    assert "exceeds 1.5 periods of 33.3 ms twice (longest 0.17 s" in topic.lost_detail
    assert [ns for ns, _ in read_bag(tmp_path / "bag")["camera/image_raw"]] == [log_ns(t) for t in times]


def test_a_downsampled_or_restarted_counter_and_a_counter_that_does_not_count() -> None:
    ns = [round(i * 1e9 / 15) for i in range(10)]
    assert lost_frames([2 * i for i in range(10)], ns).count == 0  # yarpdatadumper --downsample 2
    restarted = lost_frames([5, 6, 7, 0, 1, 2, 3, 4, 5, 6], ns)
    assert restarted.count == 0 and restarted.restarts == 1 and "restarts once" in restarted.sentence()
    still = lost_frames([0] * 10, [*ns[:5], *(t + 10**9 for t in ns[5:])])  # no envelope: only time tells
    assert not still.counter_usable and still.count == 15 and still.gaps == 1


def test_missing_and_unreadable_image_files_are_counted_and_skipped(tmp_path: Path) -> None:
    write_dump(tmp_path / "d", [frame(i) for i in range(10)])
    (tmp_path / "d" / "00000003.ppm").unlink()
    (tmp_path / "d" / "00000006.ppm").write_bytes(b"P6\n80 60\n255\n" + bytes(100))  # cut short
    (tmp_path / "d" / "00000007.ppm").write_bytes(b"")
    summary = import_yarp([("camera/image_raw", tmp_path / "d")], tmp_path / "bag", progress=False)
    topic = summary.topics[0]
    assert topic.frames == 7 and topic.skipped_count == 3
    assert topic.skipped == {"missing": ["00000003.ppm"], "unreadable": ["00000006.ppm", "00000007.ppm"]}
    assert "3 image files skipped (1 missing: 00000003.ppm; 2 unreadable: 00000006.ppm, 00000007.ppm)" in \
        summary.paragraph()
    assert len(read_bag(tmp_path / "bag")["camera/image_raw"]) == 7


@pytest.mark.parametrize(("line", "problem"), [("12 1700000000.5", "expected 'counter time"),
                                               ("x 1700000000.5 00000009.ppm", "expected 'counter time"),
                                               ("9 1700000000.5 1700000000.6 00000009.ppm", "has 2 times where"),
                                               ("9 1700000000.5 00000009.txt", "not an image file"),
                                               ("9 1700000000.5 00000009.ppm trailing", "expected 'counter time")])
def test_a_malformed_log_line_is_one_sentence_naming_file_and_line(tmp_path: Path, line: str, problem: str) -> None:
    write_dump(tmp_path / "d", [frame(i) for i in range(8)])
    log = tmp_path / "d" / "data.log"
    rows = log.read_text().splitlines()
    rows.insert(4, line)
    log.write_text("\n".join(rows) + "\n")
    with pytest.raises(YarpDumpError) as err:
        import_yarp([("camera/image_raw", tmp_path / "d")], tmp_path / "bag", progress=False)
    assert str(err.value).startswith(f"{log}:5: ") and problem in str(err.value)
    assert "\n" not in str(err.value)
    assert not (tmp_path / "bag").exists() and not (tmp_path / "bag.partial").exists()


def test_a_last_line_cut_off_by_a_stopped_dumper_is_left_out_and_said(tmp_path: Path) -> None:
    write_dump(tmp_path / "d", [frame(i) for i in range(8)])
    log = tmp_path / "d" / "data.log"
    log.write_text(log.read_text() + "108 1700000000.2")  # no newline: the dumper died mid-line
    summary = import_yarp([("camera/image_raw", tmp_path / "d")], tmp_path / "bag", progress=False)
    assert summary.topics[0].frames == 8
    assert "the last line of data.log (9) is cut off and was left out" in summary.paragraph()


def test_dumps_that_are_not_image_dumps_or_not_dumps_are_refused(tmp_path: Path) -> None:
    bottle = tmp_path / "joints"
    bottle.mkdir()
    (bottle / "info.log").write_text("Type: Bottle;\nStamp: tx;\n")
    (bottle / "data.log").write_text("1 1700000000.000000 0.1 0.2 0.3\n")
    with pytest.raises(YarpDumpError, match="expected 'counter time"):
        read_dump(bottle)
    (bottle / "data.log").write_text("1 1700000000.000000 00000000.ppm [rgb]\n")
    with pytest.raises(YarpDumpError, match=r"holds Bottle data \(Type: Bottle\), not images"):
        read_dump(bottle)
    session = tmp_path / "session"
    write_dump(session / "left", [frame(0)])
    write_dump(session / "right", [frame(0)])
    with pytest.raises(YarpDumpError, match=r"has no data\.log but holds the dumps left, right; import them as "
                       r"topics with --topic NAME=DIR"):
        read_dump(session)
    with pytest.raises(YarpDumpError, match="no such folder"):
        read_dump(tmp_path / "nowhere")


def test_several_dumps_go_on_their_topics_in_time_order(tmp_path: Path) -> None:
    left = write_dump(tmp_path / "left", [frame(i) for i in range(10)])
    right = write_dump(tmp_path / "right", [frame(i, mono=True) for i in range(10)],
                       times=[T0 + 0.015 + i / 30 for i in range(10)])
    write_dump(tmp_path / "view", [frame(i, 160, 120) for i in range(5)], ext=".jpg",
               times=[T0 + 0.01 + i / 15 for i in range(5)])
    summary = import_yarp([("left/image_raw", tmp_path / "left"), ("right/image_raw", tmp_path / "right"),
                           ("left/annotated", tmp_path / "view")], tmp_path / "bag", progress=False)
    topics = read_bag(tmp_path / "bag")
    assert [ns for ns, _ in topics["left/image_raw"]] == [log_ns(t) for t in left]
    assert [ns for ns, _ in topics["right/image_raw"]] == [log_ns(t) for t in right]
    assert {m.encoding for _, m in topics["right/image_raw"]} == {"mono8"}
    assert len(topics["left/annotated/compressed"]) == 5
    assert [t.topic for t in summary.topics] == ["left/image_raw", "right/image_raw", "left/annotated/compressed"]
    reader = open_reader(tmp_path / "bag")
    try:
        log_times = [t for _, t, _ in reader.messages()]
        assert log_times == sorted(log_times)
        assert read_annotations(reader) == []
    finally:
        reader.close()
    with pytest.raises(YarpDumpError, match="two dumps are given the topic left/image_raw"):
        import_yarp([("left/image_raw", tmp_path / "left"), ("left/image_raw", tmp_path / "right")],
                    tmp_path / "two", progress=False)
    with pytest.raises(ImporterError, match="'left eye' is not a ROS topic name"):
        import_yarp([("left eye", tmp_path / "left")], tmp_path / "three", progress=False)


def test_an_existing_output_is_refused_and_force_rewrites_it_identically(tmp_path: Path) -> None:
    write_dump(tmp_path / "d", [frame(i) for i in range(6)])
    out = tmp_path / "bag"
    import_yarp([("camera/image_raw", tmp_path / "d")], out, progress=False)
    first = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(ImporterError, match="already exists; give --force to replace it"):
        import_yarp([("camera/image_raw", tmp_path / "d")], out, progress=False)
    import_yarp([("camera/image_raw", tmp_path / "d")], out, force=True, progress=False)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == first  # the same dump gives the same bag
    other = tmp_path / "notes"
    other.mkdir()
    (other / "mine.txt").write_text("keep")
    with pytest.raises(ImporterError, match="is not an output of this importer"):
        import_yarp([("camera/image_raw", tmp_path / "d")], other, force=True, progress=False)
    assert (other / "mine.txt").read_text() == "keep"


def test_a_dump_whose_files_are_all_unreadable_leaves_no_bag(tmp_path: Path) -> None:
    write_dump(tmp_path / "d", [frame(i) for i in range(3)])
    for p in (tmp_path / "d").glob("*.ppm"):
        p.write_bytes(b"broken")
    with pytest.raises(ImporterError, match="none of its image files could be read"):
        import_yarp([("camera/image_raw", tmp_path / "d")], tmp_path / "bag", progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]
