"""Bags nobody here wrote: the interoperability matrix, read through the offline extraction.

Every bag is written in tmp_path by rosbags' Writer or the mcap libraries (tests/io/foreign_bags.py), never by
the project's BagWriter, and holds only camera topics (no MovementAnnotation topic, as a robot records it).
Each case either yields every frame and the one movement of the test pattern (0.5 s to 2.0 s), or is refused
with one line naming the problem.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from carefulness_ros.core.flow import FlowConfig
from carefulness_ros.core.front_end import FrontEndConfig
from carefulness_ros.io.bags import FrameClock, ReadReport, open_reader, raw_header_stamp, with_header_stamp
from carefulness_ros.io.errors import BagError
from carefulness_ros.io.extract import BagFeatures, extract
from carefulness_ros.io.images import SUPPORTED_ENCODINGS
from tests.io.foreign_bags import (
    EPOCH_NS,
    MOVE_S,
    STILL_S,
    STORE,
    Stream,
    camera_stream,
    movement_spans,
    moving_pattern,
    write_mcap_plain,
    write_mcap_ros2,
    write_rosbags,
    write_split,
)

TOPIC = "/camera/image_raw"
SMALL = (64, 48)


def _stream(fps: float = 25.0, size: tuple[int, int] = SMALL, topic: str = TOPIC, **kwargs: object) -> Stream:
    return camera_stream(topic, moving_pattern(*size, fps), fps, **kwargs)  # type: ignore[arg-type]


def assert_pattern_found(f: BagFeatures, frames: int) -> None:
    """Every frame read, and one segment where the rectangle moves (it starts to move 0.5 s in, for 1.5 s)."""
    assert f.frames == frames == f.report.read == f.report.expected
    assert not f.report.partial, f.report.summary()
    assert f.bad_frames == 0
    spans = [((s.start_ns - f.origin_ns) / 1e9, (s.end_ns - f.origin_ns) / 1e9) for s in f.segments]
    assert len(spans) == 1, spans
    start, end = spans[0]
    assert start == pytest.approx(STILL_S, abs=0.15), spans
    assert end == pytest.approx(STILL_S + MOVE_S, abs=0.2), spans


# What is tested is the reading; DIS ultrafast finds the same segment as Farnebäck here in a quarter of the time
# (the CLI tests run the default Farnebäck).
FAST = FrontEndConfig(flow=FlowConfig(method="dis", dis_preset="ultrafast"))


def _read(bag: Path, topic: str | None = None) -> BagFeatures:
    return extract(bag, FAST, topic=topic, use_cache=False)


Writer = Callable[[Path, list[Stream]], Path]


def _versioned(storage: str, version: int) -> Writer:
    return lambda p, s: write_rosbags(p / "bag", s, storage=storage, version=version)


WRITERS: dict[str, Writer] = {
    "rosbags-sqlite3-v9": lambda p, s: write_rosbags(p / "bag", s, storage="sqlite3"),
    "rosbags-mcap-v9": lambda p, s: write_rosbags(p / "bag", s, storage="mcap"),
    **{f"rosbags-{storage}-v{v}": _versioned(storage, v) for storage in ("sqlite3", "mcap") for v in (4, 5, 6, 7, 8)},
    "split-3-mcap": lambda p, s: write_split(p / "bag", s, 3, "mcap"),
    "split-2-sqlite3": lambda p, s: write_split(p / "bag", s, 2, "sqlite3"),
    "mcap-chunks-zstd-rosbags": lambda p, s: write_rosbags(p / "bag", s, compression="storage"),
    "mcap-chunks-zstd-mcap_ros2": lambda p, s: write_mcap_ros2(p / "cam.mcap", s, "zstd"),
    "mcap-chunks-lz4-mcap_ros2": lambda p, s: write_mcap_ros2(p / "cam.mcap", s, "lz4"),
    "mcap-chunks-lz4-mcap": lambda p, s: write_mcap_plain(p / "cam.mcap", s, "lz4"),
    "mcap-chunks-none-mcap": lambda p, s: write_mcap_plain(p / "cam.mcap", s, "none"),
    "rosbag2-file-zstd-sqlite3": lambda p, s: write_rosbags(p / "bag", s, storage="sqlite3", compression="file"),
    "rosbag2-file-zstd-mcap": lambda p, s: write_rosbags(p / "bag", s, storage="mcap", compression="file"),
    "rosbag2-message-zstd-sqlite3": lambda p, s: write_rosbags(p / "bag", s, storage="sqlite3",
                                                               compression="message"),
    "rosbag2-message-zstd-mcap": lambda p, s: write_rosbags(p / "bag", s, storage="mcap", compression="message"),
}


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_containers(tmp_path: Path, writer: str) -> None:
    if "mcap_ros2" in writer:
        pytest.importorskip("mcap_ros2", reason="mcap-ros2-support (dev extra) is not installed")
    stream = _stream(encoding="mono8")
    bag = WRITERS[writer](tmp_path, [stream])
    assert_pattern_found(_read(bag), len(stream.messages))


def test_rosbag2_compression_rosbags_cannot_read_is_one_line(tmp_path: Path) -> None:
    import yaml

    bag = write_rosbags(tmp_path / "bag", [_stream(encoding="mono8")], storage="sqlite3", compression="file")
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["compression_format"] = "lz4"  # a compressor plugin rosbags lacks
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(BagError) as err:
        _read(bag)
    line = str(err.value)
    assert "\n" not in line and line.startswith(f"{bag}: ") and "Compression format 'lz4' is not supported" in line


@pytest.mark.parametrize("fmt", ["jpeg", "png", "rgb8; jpeg compressed bgr8", "bgr8; png compressed bgr8",
                                 "mono8; jpeg compressed mono8"])
@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_compressed_formats_as_image_transport_writes_them(tmp_path: Path, fmt: str, storage: str) -> None:
    stream = _stream(topic="/camera/image_raw/compressed", compressed=fmt)
    bag = write_rosbags(tmp_path / "bag", [stream], storage=storage)
    assert_pattern_found(_read(bag), len(stream.messages))


@pytest.mark.parametrize(("encoding", "pad", "big_endian"),
                         [("mono8", 0, False), ("mono16", 0, False), ("mono16", 0, True), ("rgb8", 0, False),
                          ("bgr8", 0, False), ("rgba8", 0, False), ("bgra8", 0, False), ("mono8", 3, False),
                          ("mono16", 6, False), ("rgb8", 5, False), ("bgra8", 7, False)])
def test_encodings_and_row_padding(tmp_path: Path, encoding: str, pad: int, big_endian: bool) -> None:
    stream = _stream(encoding=encoding, pad=pad, big_endian=big_endian)
    assert stream.messages[0][2]["step"] == SMALL[0] * {"mono8": 1, "mono16": 2, "rgb8": 3, "bgr8": 3,
                                                        "rgba8": 4, "bgra8": 4}[encoding] + pad
    bag = write_rosbags(tmp_path / "bag", [stream], storage="sqlite3")
    assert_pattern_found(_read(bag), len(stream.messages))


@pytest.mark.parametrize(("fps", "size", "encoding"),
                         [(10, (320, 240), "bgr8"), (25, (320, 240), "rgb8"), (60, (320, 240), "mono8"),
                          (10, (640, 480), "bgr8"), (10, (1280, 720), "mono8")])
def test_rates_and_sizes(tmp_path: Path, fps: float, size: tuple[int, int], encoding: str) -> None:
    stream = _stream(fps, size, encoding=encoding)
    bag = write_rosbags(tmp_path / "bag", [stream])
    f = _read(bag)
    assert_pattern_found(f, len(stream.messages))
    mean_step = (f.stamps[-1] - f.stamps[0]) / (len(f.stamps) - 1)  # the 15 Hz feature rate, or every frame
    assert mean_step == pytest.approx(1e9 / min(fps, 15.0), rel=0.1)


def test_namespaced_topic(tmp_path: Path) -> None:
    stream = _stream(topic="/robot1/camera/image_raw", encoding="mono8")
    bag = write_rosbags(tmp_path / "bag", [stream])
    assert_pattern_found(_read(bag), len(stream.messages))
    assert_pattern_found(_read(bag, "/robot1/camera/image_raw"), len(stream.messages))


def test_several_image_topics_need_a_choice(tmp_path: Path) -> None:
    left = _stream(topic="/robot1/left/image_raw", encoding="mono8")
    right = camera_stream("/robot1/right/image_raw", [f[:, ::-1].copy() for f in moving_pattern(*SMALL, 25)], 25,
                          encoding="bgr8", start_ns=EPOCH_NS + 10_000_000)
    still = camera_stream("/robot1/wide/image_raw/compressed", [moving_pattern(*SMALL, 25)[0]] * 50, 25,
                          compressed="jpeg")
    bag = write_rosbags(tmp_path / "bag", [left, right, still])
    with pytest.raises(BagError) as err:
        _read(bag)
    line = str(err.value)
    assert "\n" not in line
    assert "3 image topics hold messages" in line and "--image-topic" in line
    assert "/robot1/left/image_raw (62 messages)" in line and "/robot1/wide/image_raw/compressed (50 messages)" in line
    assert_pattern_found(_read(bag, "/robot1/left/image_raw"), len(left.messages))
    assert_pattern_found(_read(bag, "/robot1/right/image_raw"), len(right.messages))
    still_read = _read(bag, "/robot1/wide/image_raw/compressed")
    assert still_read.frames == 50 and still_read.segments == []
    with pytest.raises(BagError, match=r"has no image topic '/robot1/left' \(image topics: /robot1/left/image_raw"):
        _read(bag, "/robot1/left")


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_empty_topics(tmp_path: Path, storage: str) -> None:
    empty = Stream("/camera/depth/image_raw", "sensor_msgs/msg/Image")
    only_empty = write_rosbags(tmp_path / "empty", [empty], storage=storage)
    with pytest.raises(BagError) as err:
        _read(only_empty)
    assert str(err.value) == (f"{only_empty}: no image topic holds messages (image topics: /camera/depth/image_raw "
                              "(0 messages)); record a sensor_msgs/Image or CompressedImage topic")
    filled = _stream(encoding="mono8")
    both = write_rosbags(tmp_path / "both", [empty, filled], storage=storage)
    assert_pattern_found(_read(both), len(filled.messages))  # the one topic with messages is the camera
    with pytest.raises(BagError, match=r"^[^\n]*the image topic /camera/depth/image_raw holds no messages"):
        _read(both, "/camera/depth/image_raw")


def _one_note(f: BagFeatures) -> str:
    assert len(f.report.notes) == 1, f.report.notes
    assert f.report.notes[0] in f.report.summary()
    return f.report.notes[0]


@pytest.mark.parametrize(("stamps", "says"), [("zero", "are zero from frame 1 on"),
                                              ("reversed", "go backwards from frame 2 on"),
                                              ("jump_back", "go backwards from frame 26 on")])  # frame index 25 of 62
@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_unusable_header_stamps_fall_back_to_log_times(tmp_path: Path, stamps: str, says: str, storage: str) -> None:
    stream = _stream(encoding="mono8", stamps=stamps)
    bag = write_rosbags(tmp_path / "bag", [stream], storage=storage)
    f = _read(bag)
    assert_pattern_found(f, len(stream.messages))
    assert _one_note(f) == f"the header stamps of {TOPIC} {says}, so frames are timed by the bag's log times from there"
    # time runs on from the last usable stamp: no jump, steady 15 Hz samples
    steps = {round(int(b - a) / 1e6) for a, b in zip(f.stamps[:-1], f.stamps[1:], strict=True)}
    assert steps <= {40, 80}, steps  # 25 fps frames kept on the 15 Hz grid: one or two frame periods apart


@pytest.mark.parametrize("offset_s", [3.0, -7.5])
def test_header_stamps_on_another_clock_are_kept(tmp_path: Path, offset_s: float) -> None:
    stream = _stream(encoding="mono8", stamp_offset_ns=round(offset_s * 1e9))
    bag = write_rosbags(tmp_path / "bag", [stream])
    f = _read(bag)
    assert_pattern_found(f, len(stream.messages))
    assert f.origin_ns == EPOCH_NS + round(offset_s * 1e9)  # the header stamp, not the log time
    side = "ahead of" if offset_s > 0 else "behind"
    assert _one_note(f) == (f"the header stamps of {TOPIC} are {abs(offset_s):.2f} s {side} the log times "
                            "(another clock); the header stamps are used")


def test_small_offsets_and_ordinary_bags_have_no_note(tmp_path: Path) -> None:
    stream = _stream(encoding="mono8", stamp_offset_ns=-40_000_000)  # 40 ms transport latency
    f = _read(write_rosbags(tmp_path / "bag", [stream]))
    assert_pattern_found(f, len(stream.messages))
    assert f.report.notes == []


@pytest.mark.parametrize(("build", "problem"), [
    (lambda: _stream(compressed="h264"), "unsupported compressed format 'h264'; publish jpeg or png"),
    (lambda: _stream(compressed="16UC1; compressedDepth png"), "compressed format '16UC1; compressedDepth png' is a "
     "depth map, not a camera image; choose the camera's image topic with --image-topic"),
    (lambda: _stream(encoding="mono8"), "unsupported image encoding '32FC1'"),
])
def test_unconvertible_frames_are_one_line(tmp_path: Path, build: Callable[[], Stream], problem: str) -> None:
    stream = build()
    if stream.msgtype.endswith("/Image"):
        for _, _, body in stream.messages:
            body["encoding"] = "32FC1"
            body["step"] = body["width"] * 4
            body["data"] = body["data"].repeat(4)
    bag = write_rosbags(tmp_path / "bag", [stream])
    with pytest.raises(BagError) as err:
        _read(bag)
    line = str(err.value)
    assert "\n" not in line
    assert line.startswith(f"{bag}: none of the {len(stream.messages)} frames on {TOPIC} could be converted to an "
                           f"image: {problem}")


def test_some_unconvertible_frames_are_counted_and_the_rest_used(tmp_path: Path) -> None:
    stream = _stream(encoding="mono8")
    stream.messages[40][2]["data"] = stream.messages[40][2]["data"][:-5]  # a short frame, after the movement
    f = _read(write_rosbags(tmp_path / "bag", [stream]))
    assert f.report.partial and f.report.unconvertible == 1 == f.bad_frames
    assert "1 could not be converted (data has 3067 bytes but step x height is 3072 (64 x 48))" in f.report.summary()
    assert len(f.segments) == 1


def test_frame_clock_decides_per_frame_and_says_it_once() -> None:
    report = ReadReport(Path("bag"))
    clock = FrameClock("cam", report)
    s = 1_000_000_000
    assert [clock.stamp(h, log) for h, log in [(10 * s, 10 * s), (11 * s, 11 * s), (11 * s, 12 * s),
                                                (0, 13 * s), (5 * s, 14 * s)]] == [10 * s, 11 * s, 12 * s, 13 * s,
                                                                                   14 * s]
    assert report.notes == ["the header stamps of cam repeat from frame 3 on, so frames are timed by the bag's "
                            "log times from there"]


def test_restamping_serialized_frames() -> None:
    stream = _stream(encoding="mono8")
    _, header_ns, body = stream.messages[0]
    msg = STORE.types[stream.msgtype](header=STORE.types["std_msgs/msg/Header"](
        stamp=STORE.types["builtin_interfaces/msg/Time"](sec=header_ns // 10**9, nanosec=header_ns % 10**9),
        frame_id="camera"), **body)
    for raw in (bytes(STORE.serialize_cdr(msg, stream.msgtype)),
                bytes(STORE.serialize_cdr(msg, stream.msgtype, little_endian=False))):
        assert raw_header_stamp(raw) == header_ns
        moved: Any = STORE.deserialize_cdr(with_header_stamp(raw, 1_234_567_890_123), stream.msgtype)
        assert (moved.header.stamp.sec, moved.header.stamp.nanosec) == (1234, 567_890_123)
        assert bytes(moved.data) == bytes(body["data"]) and moved.header.frame_id == "camera"
    assert raw_header_stamp(b"\x00\x07rest") is None


def test_a_bare_mcap_file_lists_its_topics(tmp_path: Path) -> None:
    pytest.importorskip("mcap_ros2", reason="mcap-ros2-support (dev extra) is not installed")
    file = write_mcap_ros2(tmp_path / "cam.mcap", [_stream(encoding="mono8")], "lz4")
    reader = open_reader(file)
    try:
        assert [(c.topic, c.msgtype, c.msgcount) for c in reader.connections] == [(TOPIC, "sensor_msgs/msg/Image", 62)]
    finally:
        reader.close()


# --- the commands: a representative subset of the matrix through evaluate, evaluate --through-ros, replay, train


def _csv(path: Path, moves: int = 1, labels: tuple[str, ...] = ("C",), subject: str = "") -> Path:
    """An annotation CSV marking each movement of the pattern as a transport (labels cycle through `labels`)."""
    rows = ["start_s,end_s,movement,label" + (",subject" if subject else "")]
    for k, (start, end) in enumerate(movement_spans(moves)):
        rows.append(f"{start},{end},transport,{labels[k % len(labels)]}" + (f",{subject}" if subject else ""))
    path.write_text("\n".join(rows) + "\n")
    return path


def _command(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, list[str]]:
    """Exit status, stdout and the lines of stderr of one `carefulness` command run in this process."""
    from carefulness_ros.cli.main import run

    status = run(list(argv))
    out, err = capsys.readouterr()
    return status, out, [line for line in err.splitlines() if line.strip()]


def _results(path: Path) -> dict[str, Any]:
    import json

    results: dict[str, Any] = json.loads(path.read_text())
    return results


def _spans(results: dict[str, Any]) -> list[tuple[float, float]]:
    return [(s["start_s"], s["end_s"]) for s in results["segments"]]


def _pattern_spans_found(results: dict[str, Any], moves: int = 1) -> None:
    spans = _spans(results)
    assert len(spans) == moves, spans
    for (start, end), (want_start, want_end) in zip(spans, movement_spans(moves), strict=True):
        assert start == pytest.approx(want_start, abs=0.15) and end == pytest.approx(want_end, abs=0.2), spans


def test_evaluate_a_namespaced_sqlite3_v5_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_rosbags(tmp_path / "bag", [_stream(topic="/robot1/camera/image_raw", encoding="mono8", pad=3)],
                        storage="sqlite3", version=5)
    status, _, err = _command(capsys, "evaluate", str(bag), "--annotations", str(_csv(tmp_path / "a.csv")),
                              "--workers", "1", "--json", str(tmp_path / "r.json"))
    assert (status, err) == (0, [])
    results = _results(tmp_path / "r.json")
    _pattern_spans_found(results)
    assert results["segments"][0]["matched"] and results["partial"] is False


def test_evaluate_a_bare_lz4_mcap_with_zero_stamps(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mcap_ros2", reason="mcap-ros2-support (dev extra) is not installed")
    stream = _stream(topic="/camera/image_raw/compressed", compressed="rgb8; jpeg compressed bgr8", stamps="zero")
    file = write_mcap_ros2(tmp_path / "cam.mcap", [stream], "lz4")
    status, _, err = _command(capsys, "evaluate", str(file), "--workers", "1", "--json", str(tmp_path / "r.json"))
    assert status == 0
    assert err == [f"carefulness evaluate: {file}: the header stamps of /camera/image_raw/compressed are zero from "
                   "frame 1 on, so frames are timed by the bag's log times from there"]
    _pattern_spans_found(_results(tmp_path / "r.json"))


def test_evaluate_several_topics_and_one_line_refusals(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    left = _stream(topic="/left/image_raw", encoding="bgra8")
    right = _stream(topic="/right/image_raw", encoding="rgb8")
    several = write_split(tmp_path / "several", [left, right], 2, "mcap")
    status, _, err = _command(capsys, "evaluate", str(several), "--workers", "1")
    assert status == 1
    assert err == [f"carefulness evaluate: {several}: 2 image topics hold messages (/left/image_raw (62 messages), "
                   "/right/image_raw (62 messages)); choose one with --image-topic"]
    status, _, err = _command(capsys, "evaluate", str(several), "--image-topic", "/right/image_raw", "--workers", "1",
                              "--json", str(tmp_path / "r.json"))
    assert (status, err) == (0, [])
    _pattern_spans_found(_results(tmp_path / "r.json"))

    empty = write_rosbags(tmp_path / "empty", [Stream(TOPIC, "sensor_msgs/msg/Image")], storage="sqlite3")
    depth = _stream(encoding="mono8")
    for _, _, body in depth.messages:
        body.update(encoding="32FC1", step=body["width"] * 4, data=body["data"].repeat(4))
    float_depth = write_rosbags(tmp_path / "depth", [depth])
    status, _, err = _command(capsys, "evaluate", str(empty), str(float_depth), "--workers", "1")
    assert status == 1
    assert err == [f"carefulness evaluate: {empty}: no image topic holds messages (image topics: {TOPIC} "
                   "(0 messages)); record a sensor_msgs/Image or CompressedImage topic",
                   f"carefulness evaluate: {float_depth}: none of the 62 frames on {TOPIC} could be converted to an "
                   f"image: unsupported image encoding '32FC1'; publish one of {', '.join(SUPPORTED_ENCODINGS)}"]


def test_train_on_foreign_bags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mcap_ros2", reason="mcap-ros2-support (dev extra) is not installed")
    frames = moving_pattern(*SMALL, 25, moves=2)
    bags = [write_rosbags(tmp_path / "a", [camera_stream(TOPIC, frames, 25, encoding="mono16", stamps="zero")],
                          storage="sqlite3", version=4),
            write_mcap_ros2(tmp_path / "b.mcap", [camera_stream(TOPIC, frames, 25, compressed="png",
                                                                stamp_offset_ns=-4_000_000_000)], "zstd"),
            write_split(tmp_path / "c", [camera_stream(TOPIC, moving_pattern(*SMALL, 10, moves=2), 10,
                                                       encoding="bgr8")], 3)]
    csvs = [_csv(tmp_path / f"{k}.csv", 2, ("C", "NC"), f"s{k}") for k in range(3)]
    per_bag = [a for c in csvs for a in ("--annotations", str(c))]
    status, out, err = _command(capsys, "train", *map(str, bags), *per_bag, "--out", str(tmp_path / "model"),
                                "--epochs", "2", "--workers", "1")
    assert status == 0, err
    assert "3 bags: 6 annotated transports, 6 matched to a segment, 0 unmatched" in out
    assert err == [f"carefulness train: {bags[0]}: the header stamps of {TOPIC} are zero from frame 1 on, so frames "
                   "are timed by the bag's log times from there",
                   f"carefulness train: {bags[1]}: the header stamps of {TOPIC} are 4.00 s behind the log times "
                   "(another clock); the header stamps are used"]
    assert (tmp_path / "model.json").is_file()

    empty = write_rosbags(tmp_path / "empty", [Stream(TOPIC, "sensor_msgs/msg/Image")])
    status, _, err = _command(capsys, "train", str(bags[0]), str(empty), "--out", str(tmp_path / "m2"), "--workers",
                              "1")
    assert status == 1
    assert err[-2:] == [f"carefulness train: {empty}: no image topic holds messages (image topics: {TOPIC} "
                        "(0 messages)); record a sensor_msgs/Image or CompressedImage topic",
                        "carefulness train: 1 of 2 bags could not be read; fix or remove them and run again"]


def test_replay_restamps_frames_whose_header_stamps_are_zero(tmp_path: Path) -> None:
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image

    from carefulness_ros.io.images import stamp_ns
    from carefulness_ros.ros.replay import BagPlayer
    from tests.ros.harness import ros

    stream = _stream(topic="/robot1/camera/image_raw", encoding="mono8", stamps="zero")
    bag = write_rosbags(tmp_path / "bag", [stream], storage="sqlite3")
    with ros() as h:
        player = h.add(BagPlayer(bag, context=h.context))
        assert isinstance(player, BagPlayer)
        keep_all = QoSProfile(depth=len(stream.messages), reliability=ReliabilityPolicy.BEST_EFFORT)
        received = h.collect(Image, "/robot1/camera/image_raw", keep_all)
        assert h.spin_until(lambda: player.publisher_for("/robot1/camera/image_raw").get_subscription_count() >= 1)
        player.start()
        assert h.spin_until(lambda: player.finished.is_set() and len(received) == len(stream.messages), 30.0), \
            (len(received), player.report.summary())
    assert [stamp_ns(m.header) for m in received] == [log_ns for log_ns, _, _ in stream.messages]
    assert player.report.notes == ["the header stamps of /robot1/camera/image_raw are zero from frame 1 on, so "
                                   "frames are timed by the bag's log times from there"]


def test_replay_command(tmp_path: Path) -> None:
    from tests.conftest import cli

    bag = write_rosbags(tmp_path / "bag", [_stream(encoding="mono8", stamps="jump_back")], version=6)
    done = cli("replay", str(bag), "--rate", "4")
    assert done.returncode == 0, done.stderr
    note = (f"the header stamps of {TOPIC} go backwards from frame 26 on, so frames are timed by the bag's log times "
            "from there")
    assert done.stdout.splitlines()[-1] == f"{bag}: read 62 of 62 messages on {TOPIC}; {note}"
    assert done.stderr.count(note) == 1  # logged once, as it happened

    empty = write_rosbags(tmp_path / "empty", [Stream(TOPIC, "sensor_msgs/msg/Image")], storage="sqlite3")
    done = cli("replay", str(empty))
    assert done.returncode == 1
    assert done.stderr.strip().splitlines() == [f"carefulness replay: {empty}: {TOPIC} hold no messages; there is "
                                                "nothing to play"]


@pytest.mark.parametrize("case", ["sqlite3-namespaced-zero-stamps", "mcap-lz4-compressed-two-topics"])
def test_evaluate_through_ros(tmp_path: Path, case: str) -> None:
    from tests.conftest import cli

    if case.startswith("sqlite3"):
        topic = "/robot1/camera/image_raw"
        bag = write_rosbags(tmp_path / "bag", [_stream(topic=topic, encoding="rgba8", pad=1, stamps="zero")],
                            storage="sqlite3", version=7)
        extra = []
        expected_err = [f"carefulness evaluate: {bag}: the header stamps of {topic} are zero from frame 1 on, so "
                        "frames are timed by the bag's log times from there"]
    else:
        pytest.importorskip("mcap_ros2", reason="mcap-ros2-support (dev extra) is not installed")
        topic = "/camera/image_raw/compressed"
        raw = _stream(encoding="mono8")
        bag = write_mcap_ros2(tmp_path / "cam.mcap", [raw, _stream(topic=topic, compressed="mono8; jpeg compressed "
                                                                   "mono8", stamp_offset_ns=2_500_000_000)], "lz4")
        extra = ["--image-topic", topic]
        expected_err = [f"carefulness evaluate: {bag}: the header stamps of {topic} are 2.50 s ahead of the log times "
                        "(another clock); the header stamps are used"]
    done = cli("evaluate", "--through-ros", str(bag), *extra, "--annotations", str(_csv(tmp_path / "a.csv")),
               "--json", str(tmp_path / "r.json"))
    assert done.returncode == 0, done.stderr
    assert [line for line in done.stderr.splitlines() if line.startswith("carefulness")] == expected_err
    results = _results(tmp_path / "r.json")
    _pattern_spans_found(results)
    assert results["segments"][0]["matched"]


def test_evaluate_through_ros_refuses_in_one_line(tmp_path: Path) -> None:
    from tests.conftest import cli

    depth = _stream(encoding="mono8")
    for _, _, body in depth.messages:
        body.update(encoding="32FC1", step=body["width"] * 4, data=body["data"].repeat(4))
    float_depth = write_rosbags(tmp_path / "depth", [depth])
    empty = write_rosbags(tmp_path / "empty", [Stream(TOPIC, "sensor_msgs/msg/Image")], storage="sqlite3")
    done = cli("evaluate", "--through-ros", str(float_depth), str(empty))
    assert done.returncode == 1
    assert [line for line in done.stderr.splitlines() if line.startswith("carefulness")] == [
        f"carefulness evaluate: {float_depth}: the frames on {TOPIC} cannot be converted to an image: unsupported "
        f"image encoding '32FC1'; publish one of {', '.join(SUPPORTED_ENCODINGS)}",
        f"carefulness evaluate: {empty}: no image topic holds messages (image topics: {TOPIC} (0 messages)); record "
        "a sensor_msgs/Image or CompressedImage topic"]
