"""Bags as other tools write them, for the interoperability tests: rosbags' Writer used directly, the mcap
library's writers, metadata.yaml in the older versions rosbag2 wrote, split bags. Nothing here uses the
project's BagWriter or typestore."""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
EPOCH_NS = 1_700_000_000 * 1_000_000_000
STORE = get_typestore(Stores.ROS2_JAZZY)

STILL_S = 0.5  # the pattern rests this long before and after it moves
MOVE_S = 1.5


def moving_pattern(width: int, height: int, fps: float, moves: int = 1) -> list[np.ndarray]:
    """BGR frames: a bright rectangle at rest for 0.5 s, sliding across a textured background for 1.5 s, at rest
    again; with `moves` > 1 it slides back and forth, resting 1 s between movements (see movement_spans)."""
    rng = np.random.default_rng(7)
    texture = cv2.GaussianBlur(rng.integers(30, 150, (height, width), dtype=np.uint8), (0, 0), 1.5)
    background = cv2.cvtColor(texture, cv2.COLOR_GRAY2BGR)
    w, h = width // 5, height // 3
    x0, x1 = width // 10, width - width // 10 - w
    y = height // 3
    spans = movement_spans(moves)
    frames = []
    for i in range(round((spans[-1][1] + STILL_S) * fps)):
        x = round(x0 + (x1 - x0) * _across(i / fps, spans))
        frame = background.copy()
        frame[y:y + h, x:x + w] = (235, 245, 250)
        frames.append(frame)
    return frames


def _across(t: float, spans: list[tuple[float, float]]) -> float:
    """How far across the rectangle is at time t: 0 at the left, 1 at the right; movements alternate."""
    share = 0.0
    for k, (start, end) in enumerate(spans):
        goal = 1.0 if k % 2 == 0 else 0.0
        if t < start:
            break
        if t < end:
            return share + (goal - share) * (t - start) / (end - start)
        share = goal
    return share


def movement_spans(moves: int = 1) -> list[tuple[float, float]]:
    """(start, end) [s from the first frame] of each movement of moving_pattern."""
    return [(STILL_S + k * (MOVE_S + 1.0), STILL_S + k * (MOVE_S + 1.0) + MOVE_S) for k in range(moves)]


def _time(ns: int) -> Any:
    return STORE.types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(ns: int) -> Any:
    return STORE.types["std_msgs/msg/Header"](stamp=_time(ns), frame_id="camera")


def image_fields(bgr: np.ndarray, encoding: str, pad: int = 0, big_endian: bool = False) -> dict[str, Any]:
    """sensor_msgs/Image fields of a BGR frame in `encoding`, each row followed by `pad` bytes."""
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    pixels = {"mono8": gray, "mono16": gray.astype(np.uint16) * 257, "bgr8": bgr,
              "rgb8": cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), "bgra8": cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA),
              "rgba8": cv2.cvtColor(bgr, cv2.COLOR_BGR2RGBA)}[encoding]
    if pixels.dtype == np.uint16:
        pixels = pixels.astype(">u2" if big_endian else "<u2")
    height, width = pixels.shape[:2]
    rows = np.ascontiguousarray(pixels).view(np.uint8).reshape(height, -1)
    if pad:
        rows = np.hstack([rows, np.full((height, pad), 0xAB, np.uint8)])
    return {"height": height, "width": width, "encoding": encoding, "is_bigendian": int(big_endian),
            "step": rows.shape[1], "data": rows.reshape(-1)}


def compressed_fields(bgr: np.ndarray, fmt: str) -> dict[str, Any]:
    """sensor_msgs/CompressedImage fields as image_transport's compressed plugin writes them for `fmt`."""
    image = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY) if fmt.startswith("mono") else bgr
    ext = ".png" if "png" in fmt else ".jpg"
    ok, buf = cv2.imencode(ext, image)
    assert ok
    return {"format": fmt, "data": buf.reshape(-1)}


@dataclass
class Stream:
    """One topic's messages: (log time, header stamp, message fields without the header)."""

    topic: str
    msgtype: str
    messages: list[tuple[int, int, dict[str, Any]]] = field(default_factory=list)


def camera_stream(topic: str, frames: Sequence[np.ndarray], fps: float, *, encoding: str = "bgr8", pad: int = 0,
                  compressed: str | None = None, stamp_offset_ns: int = 0, stamps: str = "header",
                  start_ns: int = EPOCH_NS, big_endian: bool = False) -> Stream:
    """Frames at `fps` logged from `start_ns`; header stamps equal to the log times plus `stamp_offset_ns`,
    or all zero (`stamps="zero"`), or running backwards from the first frame (`"reversed"`), or jumping 5 s
    back 40 % into the recording (`"jump_back"`, a camera clock reset)."""
    stream = Stream(topic, COMPRESSED if compressed else IMAGE)
    n = len(frames)
    for i, bgr in enumerate(frames):
        log_ns = start_ns + round(i * 1e9 / fps)
        header_ns = {"header": log_ns + stamp_offset_ns, "zero": 0,
                     "reversed": start_ns - round(i * 1e9 / fps),
                     "jump_back": log_ns - (5_000_000_000 if i >= 0.4 * n else 0)}[stamps]
        body = compressed_fields(bgr, compressed) if compressed else image_fields(bgr, encoding, pad, big_endian)
        stream.messages.append((log_ns, header_ns, body))
    return stream


def _merged(streams: Sequence[Stream]) -> list[tuple[int, int, Stream, int, dict[str, Any]]]:
    """All streams' messages in log-time order: (log time, index in its stream, stream, header stamp, fields)."""
    items = [(log_ns, i, s, header_ns, body) for s in streams for i, (log_ns, header_ns, body) in enumerate(s.messages)]
    return sorted(items, key=lambda item: (item[0], item[1]))


def _message(stream: Stream, header_ns: int, body: dict[str, Any]) -> Any:
    return STORE.types[stream.msgtype](header=_header(header_ns), **body)


def write_rosbags(path: Path, streams: Sequence[Stream], *, storage: str = "mcap", version: int = 9,
                  compression: str | None = None) -> Path:
    """A rosbag2 directory written by rosbags' Writer; compression "file", "message" (zstd) or "storage"
    (MCAP chunks in zstd); version 4 to 7 rewrite the metadata as rosbag2 of that version wrote it."""
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(path, version=9 if version == 9 else 8, storage_plugin=plugin)
    if compression:
        mode = {"file": CompressionMode.FILE, "message": CompressionMode.MESSAGE,
                "storage": CompressionMode.STORAGE}[compression]
        writer.set_compression(mode, CompressionFormat.ZSTD)
    with writer:
        connections = {s.topic: writer.add_connection(s.topic, s.msgtype, typestore=STORE) for s in streams}
        merged = _merged(streams)
        for log_ns, _, s, header_ns, body in merged:
            writer.write(connections[s.topic], log_ns, STORE.serialize_cdr(_message(s, header_ns, body), s.msgtype))
    if version < 8:
        downgrade_metadata(path, version)
    return path


def downgrade_metadata(path: Path, version: int) -> None:
    """Rewrite a version 8 metadata.yaml as rosbag2 wrote version 4 to 7 (each dropped what it added)."""
    meta_path = path / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    info = meta["rosbag2_bagfile_information"]
    assert info["version"] == 8
    info["version"] = version
    info.pop("ros_distro", None)  # added in 8
    if version < 7:
        for topic in info["topics_with_message_count"]:
            topic["topic_metadata"].pop("type_description_hash", None)
    if version < 6:
        info.pop("custom_data", None)
    if version < 5:
        info.pop("files", None)
    meta_path.write_text(yaml.safe_dump(meta, sort_keys=False))


def write_split(path: Path, streams: Sequence[Stream], parts: int, storage: str = "mcap") -> Path:
    """One bag directory holding `parts` data files (as `ros2 bag record --max-bag-duration` leaves it)."""
    suffix = ".mcap" if storage == "mcap" else ".db3"
    pieces = []
    for k in range(parts):
        part_streams = [Stream(s.topic, s.msgtype,
                               [m for i, m in enumerate(s.messages) if i * parts // len(s.messages) == k])
                        for s in streams]
        pieces.append(write_rosbags(path.with_name(f"{path.name}.part{k}"), part_streams, storage=storage, version=9))
    path.mkdir()
    metas = [yaml.safe_load((p / "metadata.yaml").read_text())["rosbag2_bagfile_information"] for p in pieces]
    info = metas[0]
    files, names = [], []
    for k, (piece, meta) in enumerate(zip(pieces, metas, strict=True)):
        name = f"{path.name}_{k}{suffix}"
        (piece / meta["relative_file_paths"][0]).rename(path / name)
        names.append(name)
        files.append({**meta["files"][0], "path": name})
        shutil.rmtree(piece)
    start = min(m["starting_time"]["nanoseconds_since_epoch"] for m in metas)
    end = max(m["starting_time"]["nanoseconds_since_epoch"] + m["duration"]["nanoseconds"] for m in metas)
    info["relative_file_paths"] = names
    info["files"] = files
    info["starting_time"] = {"nanoseconds_since_epoch": start}
    info["duration"] = {"nanoseconds": end - start}
    info["message_count"] = sum(m["message_count"] for m in metas)
    for topic in info["topics_with_message_count"]:
        name = topic["topic_metadata"]["name"]
        topic["message_count"] = sum(t["message_count"] for m in metas for t in m["topics_with_message_count"]
                                     if t["topic_metadata"]["name"] == name)
    (path / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
    return path


# The ROS 2 message definitions as MCAP's ros2msg schemas carry them (written out here, not generated).
_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_SEP = "=" * 80 + "\n"
SCHEMAS = {
    IMAGE: ("std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\n"
            "uint32 step\nuint8[] data\n"),
    COMPRESSED: "std_msgs/Header header\nstring format\nuint8[] data\n",
}


def _schema_text(msgtype: str) -> str:
    return (SCHEMAS[msgtype] + _SEP + "MSG: std_msgs/Header\n" + _HEADER + _SEP + "MSG: builtin_interfaces/Time\n"
            + _TIME)


def write_mcap_ros2(file: Path, streams: Sequence[Stream], compression: str = "zstd") -> Path:
    """A bare .mcap file (no metadata.yaml) written and CDR-serialized by mcap-ros2-support."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer as Ros2Writer

    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
    with file.open("wb") as fh:
        writer = Ros2Writer(fh, chunk_size=256 * 1024, compression=kind)
        schemas = {s.msgtype: writer.register_msgdef(s.msgtype, _schema_text(s.msgtype)) for s in streams}
        merged = _merged(streams)
        for log_ns, _, s, header_ns, body in merged:
            header = {"stamp": {"sec": header_ns // 1_000_000_000, "nanosec": header_ns % 1_000_000_000},
                      "frame_id": "camera"}
            message = {"header": header, **{k: (bytes(v) if k == "data" else v) for k, v in body.items()}}
            writer.write_message(s.topic, schemas[s.msgtype], message, log_time=log_ns, publish_time=log_ns)
        writer.finish()
    return file


def write_mcap_plain(file: Path, streams: Sequence[Stream], compression: str = "lz4") -> Path:
    """A bare .mcap file written by the mcap library's own Writer (CDR from rosbags' serializer)."""
    from mcap.writer import CompressionType
    from mcap.writer import Writer as McapWriter

    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
    with file.open("wb") as fh:
        writer = McapWriter(fh, chunk_size=256 * 1024, compression=kind)
        writer.start(profile="ros2", library="interop-test")
        channels = {}
        for s in streams:
            schema = writer.register_schema(s.msgtype, "ros2msg", _schema_text(s.msgtype).encode())
            channels[s.topic] = writer.register_channel(s.topic, "cdr", schema)
        merged = _merged(streams)
        for log_ns, i, s, header_ns, body in merged:
            data = bytes(STORE.serialize_cdr(_message(s, header_ns, body), s.msgtype))
            writer.add_message(channels[s.topic], log_time=log_ns, data=data, publish_time=log_ns, sequence=i)
        writer.finish()
    return file
