"""Reading camera frames and annotations from rosbag2 files, and writing synthetic sessions, with rosbags."""

from __future__ import annotations

import hashlib
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from carefulness_ros.core.annotations import Annotation, kind_code, kind_name, label_code, label_name
from carefulness_ros.io.errors import BagError
from carefulness_ros.io.images import stamp_ns, time_ns
from carefulness_ros.io.typestore import msgtype, typestore

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ANNOTATION = "carefulness_msgs/msg/MovementAnnotation"
IMAGE_TYPES = (IMAGE, COMPRESSED)


@dataclass
class ReadReport:
    """How much of a bag was read, and what went wrong, for one-line user messages."""

    path: Path
    topic: str = ""
    expected: int = 0
    read: int = 0
    undecodable: int = 0
    unconvertible: int = 0  # deserialized, but not an image the pipeline can use
    conversion_error: str = ""  # the first such reason
    error: str = ""
    notes: list[str] = field(default_factory=list)  # how the bag was read where it differs from the rule
    damage: str = ""  # what the recovering reader found lost in a damaged bag (one line)

    @property
    def partial(self) -> bool:
        return bool(self.error or self.damage) or self.undecodable > 0 or self.unconvertible > 0

    def unusable(self, reason: str) -> None:
        """Count a frame that cannot be converted to an image."""
        self.unconvertible += 1
        self.conversion_error = self.conversion_error or reason

    def note(self, text: str) -> None:
        """Record something the user should know about the reading (once, however often it is said)."""
        if text not in self.notes:
            self.notes.append(text)

    def summary(self) -> str:
        text = f"{self.path}: read {self.read} of {self.expected} messages on {self.topic}"
        if self.undecodable:
            text += f", {self.undecodable} could not be decoded"
        if self.unconvertible:
            text += f", {self.unconvertible} could not be converted ({self.conversion_error})"
        if self.error:
            text += f"; stopped: {self.error}"
        if self.damage:
            text += f"; {self.damage}"
        return text + "".join(f"; {note}" for note in self.notes)


def _describe(err: BaseException) -> str:
    text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    return f"{type(err).__name__}: {text}"


CHECKSUM_KEY = "carefulness_ros.sha256"  # in metadata custom_data: "file=size:hex;..."


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def seal(path: Path) -> None:
    """Record the SHA-256 of each data file in metadata.yaml (rosbags writes MCAP without CRCs)."""
    meta_path = path / "metadata.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    info = meta["rosbag2_bagfile_information"]
    sums = ";".join(f"{name}={(path / name).stat().st_size}:{_sha256(path / name)}"
                    for name in info["relative_file_paths"])
    info["custom_data"] = {**(info.get("custom_data") or {}), CHECKSUM_KEY: sums}
    meta_path.write_text(yaml.safe_dump(meta, sort_keys=False))


def verify(path: Path) -> list[str]:
    """How the data files differ from the checksums recorded when the bag was written ([] if they match)."""
    try:
        meta = yaml.safe_load((path / "metadata.yaml").read_text())
        sums = (meta["rosbag2_bagfile_information"].get("custom_data") or {}).get(CHECKSUM_KEY)
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return []  # the recovering reader says what is wrong with metadata.yaml
    if not sums:
        return []  # bags from other tools carry no checksum
    problems = []
    for item in str(sums).split(";"):
        name, _, recorded = item.partition("=")
        size_text, _, digest = recorded.rpartition(":") if ":" in recorded else ("", "", recorded)
        data = path / name
        if not data.is_file():
            problems.append(f"the data file {name} is missing")
            continue
        size = data.stat().st_size
        if size_text.isdigit() and size != int(size_text):
            change = "truncated" if size < int(size_text) else "extended"
            problems.append(f"{name} is {change} ({size} bytes; {size_text} when written)")
        elif _sha256(data) != digest:
            problems.append(f"{name} does not match the SHA-256 recorded when it was written (bytes overwritten), "
                            "so recovered messages may carry changed bytes")
    return problems


def open_reader(path: Path) -> AnyReader:
    """Open a bag directory (or file) with the project's typestore; BagError with the reason otherwise.

    A damaged bag (checksum mismatch, unreadable by rosbags, or failing while read) is read by the
    RecoveringReader, which yields every intact message and says in `damage` what was lost.
    """
    from carefulness_ros.io.recovery import GuardedReader, RecoveringReader

    if not path.exists():
        raise BagError(f"{path}: no such bag; give the bag directory written by rosbag2 or carefulness synth")
    holds_data = path.is_dir() and any(p.suffix in (".mcap", ".db3") for p in path.iterdir())
    if path.is_dir() and not (path / "metadata.yaml").exists() and not holds_data:
        raise BagError(f"{path}: metadata.yaml is missing, so this is not a readable rosbag2 directory")
    problems = verify(path) if path.is_dir() else []
    cause: Exception | None = None
    if not problems:
        try:
            reader = AnyReader([path], default_typestore=typestore())
            reader.open()
            return GuardedReader(path, reader)  # type: ignore[return-value]
        except Exception as err:  # rosbags, sqlite (apsw), yaml and OS errors all mean the same to the user
            cause = err
    recovering = RecoveringReader(path, warnings=problems,
                                  notes=[f"rosbags cannot open it ({_describe(cause)})"] if cause else [])
    try:
        recovering.open()
    except Exception as err:
        recovering.close()
        reason = _describe(cause or err)
        raise BagError(f"{path}: cannot be opened as a bag ({reason}), and no intact record was found") from err
    if not recovering.connections:
        recovering.close()
        damage = recovering.damage
        found = "; ".join([*problems, *damage.notes, *(f"{loss.file} {loss.what}" for loss in damage.losses[:2])])
        raise BagError(f"{path}: cannot be opened as a bag, and no intact topic definition was found "
                       f"({found or 'the data files hold no Schema/Channel or topics table'})") from cause
    return recovering  # type: ignore[return-value]


def damage_of(reader: AnyReader) -> str:
    """The recovering reader's one-line account of a damaged bag ('' for an intact one)."""
    damage = getattr(reader, "damage", None)
    return damage.summary() if damage is not None else ""


def messages_of(reader: AnyReader, connections: Iterable[Any]) -> Iterator[tuple[Any, int, bytes]]:
    """(connection, log time, raw) of these connections only: none for an empty list, where rosbags'
    messages() would yield every connection of the bag."""
    wanted = list(connections)
    if wanted:
        yield from reader.messages(connections=wanted)


def image_topics(reader: AnyReader) -> list[tuple[str, str]]:
    return sorted({(c.topic, c.msgtype) for c in reader.connections if c.msgtype in IMAGE_TYPES})


def message_count(reader: AnyReader, topic: str) -> int:
    return sum(c.msgcount for c in reader.connections if c.topic == topic)


def choose_image_topic(reader: AnyReader, path: Path, topic: str | None) -> tuple[str, str]:
    """The topic to read frames from: the one given, or the only image topic of the bag holding messages."""
    topics = image_topics(reader)
    listing = ", ".join(f"{t} ({message_count(reader, t)} messages)" for t, _ in topics) or "none"
    if topic is not None:
        chosen = [(name, kind) for name, kind in topics if name == topic]
        if not chosen:
            raise BagError(f"{path}: has no image topic {topic!r} (image topics: {listing})")
        if len(chosen) > 1:
            raise BagError(f"{path}: the topic {topic} carries both {' and '.join(k for _, k in chosen)}; "
                           "this bag cannot be read as one camera")
        if message_count(reader, topic) == 0:
            raise BagError(f"{path}: the image topic {topic} holds no messages (image topics: {listing}); "
                           "choose a topic that has messages with --image-topic")
        return chosen[0]
    filled = [(name, kind) for name, kind in topics if message_count(reader, name) > 0]
    if not filled:
        raise BagError(f"{path}: no image topic holds messages (image topics: {listing}); "
                       "record a sensor_msgs/Image or CompressedImage topic")
    if len(filled) > 1:
        raise BagError(f"{path}: {len(filled)} image topics hold messages ({listing}); "
                       "choose one with --image-topic")
    return filled[0]


NOTABLE_OFFSET_NS = 1_000_000_000  # header stamps further than this from the log times are worth a note


class FrameClock:
    """The one place a camera frame's time is chosen: its header stamp while the header stamps are usable
    (non-zero and increasing), else its log time.

    After a fallback the log times are shifted to continue from the last usable header stamp, so time runs
    on without a jump. Header stamps seconds away from the log times (a camera clock that is not the
    recorder's) are kept, as the live graph sees them, and the offset is noted once.
    """

    def __init__(self, topic: str, report: ReadReport) -> None:
        self.topic, self.report = topic, report
        self.from_log = False
        self._frames = 0
        self._last_header: int | None = None
        self._last_log = 0
        self._shift = 0  # added to log times after a fallback

    def stamp(self, header_ns: int, log_ns: int) -> int:
        self._frames += 1
        if not self.from_log:
            last = self._last_header
            if header_ns > 0 and (last is None or header_ns > last):
                if last is None and abs(log_ns - header_ns) >= NOTABLE_OFFSET_NS:
                    ahead = "ahead of" if header_ns > log_ns else "behind"
                    self.report.note(f"the header stamps of {self.topic} are {abs(log_ns - header_ns) / 1e9:.2f} s "
                                     f"{ahead} the log times (another clock); the header stamps are used")
                self._last_header, self._last_log = header_ns, log_ns
                return header_ns
            self.from_log = True
            why = "are zero" if header_ns <= 0 else ("repeat" if header_ns == last else "go backwards")
            self.report.note(f"the header stamps of {self.topic} {why} from frame {self._frames} on, so frames "
                             "are timed by the bag's log times from there")
            if last is not None:
                self._shift = last - self._last_log
        return log_ns + self._shift


# CDR: a 4-byte encapsulation header, then the message; a std_msgs/Header's stamp (int32 sec, uint32 nanosec)
# comes first in sensor_msgs/Image and CompressedImage.
_CDR_ORDER = {b"\x00\x00": ">", b"\x00\x01": "<"}


def raw_header_stamp(raw: bytes | memoryview) -> int | None:
    """Header stamp [ns] of a serialized message that starts with a std_msgs/Header, without deserializing it."""
    order = _CDR_ORDER.get(bytes(raw[:2]))
    if order is None or len(raw) < 12:
        return None
    sec, nanosec = struct.unpack_from(f"{order}iI", raw, 4)
    return sec * 1_000_000_000 + nanosec


def with_header_stamp(raw: bytes | memoryview, ns: int) -> bytes:
    """A copy of a serialized message starting with a std_msgs/Header, its stamp set to `ns`."""
    order = _CDR_ORDER.get(bytes(raw[:2]))
    if order is None or len(raw) < 12:
        raise BagError("a message to restamp is not little- or big-endian CDR with a header")
    out = bytearray(raw)
    struct.pack_into(f"{order}iI", out, 4, ns // 1_000_000_000, ns % 1_000_000_000)
    return bytes(out)


@dataclass
class Frame:
    stamp_ns: int  # chosen by FrameClock
    msg: Any  # rosbags sensor_msgs Image or CompressedImage
    log_ns: int = 0


def iter_frames(reader: AnyReader, topic: str, report: ReadReport) -> Iterator[Frame]:
    """Frames of `topic` in log order, timed by FrameClock; damage is recorded in `report`."""
    connections = [c for c in reader.connections if c.topic == topic]
    report.topic = topic
    report.expected = sum(c.msgcount for c in connections)
    clock = FrameClock(topic, report)
    try:
        for connection, log_ns, raw in messages_of(reader, connections):
            try:
                msg: Any = reader.deserialize(raw, connection.msgtype)
                header_ns = stamp_ns(msg.header)
            except Exception:  # a damaged record: count it, keep reading
                report.undecodable += 1
                continue
            report.read += 1
            yield Frame(clock.stamp(header_ns, log_ns), msg, log_ns)
    except Exception as err:  # damage past this point (truncation, sqlite corruption)
        report.error = _describe(err)
    report.damage = damage_of(reader)


def first_frame(reader: AnyReader, path: Path, topic: str) -> Frame:
    """The first frame of `topic`, timed as iter_frames times it (its stamp is the origin of annotation CSVs)."""
    report = ReadReport(path)
    for frame in iter_frames(reader, topic, report):
        return frame
    raise BagError(f"{path}: the image topic {topic} has no readable messages"
                   + (f" ({report.error})" if report.error else ""))


def read_annotations(reader: AnyReader) -> list[Annotation]:
    """MovementAnnotation messages of the bag (any topic), in time order; none when it has no such topic."""
    connections = [c for c in reader.connections if c.msgtype == ANNOTATION]
    out = []
    for connection, _, raw in messages_of(reader, connections):
        m: Any = reader.deserialize(raw, connection.msgtype)
        out.append(Annotation(time_ns(m.start), time_ns(m.end), kind_name(m.kind), label_name(m.label),
                              m.subject_id, m.scenario))
    return sorted(out, key=lambda a: a.start_ns)


def _time(ns: int) -> Any:
    return msgtype("builtin_interfaces/msg/Time")(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(ns: int, frame_id: str) -> Any:
    return msgtype("std_msgs/msg/Header")(stamp=_time(ns), frame_id=frame_id)


@dataclass
class BagWriter:
    """Writes camera frames, camera info and annotations of synthetic or imported sessions.

    Frames are BGR (rgb8 in the bag) or 2-D mono (mono8, mono16) of any size; add_camera() adds further image
    topics, written with camera=<their image topic>.
    """

    path: Path
    image_topic: str = "camera/image_raw"
    compressed: bool = False
    storage: str = "mcap"
    frame_id: str = "camera_optical_frame"
    jpeg_quality: int = 90
    _writer: Writer | None = field(default=None, init=False)
    _conns: dict[str, Any] = field(default_factory=dict, init=False)
    _compressed: dict[str, bool] = field(default_factory=dict, init=False)  # extra cameras' image topic -> compressed

    def __enter__(self) -> BagWriter:
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        if self.path.exists():
            raise BagError(f"{self.path} already exists; remove it or choose another output")
        self._writer = Writer(self.path, version=9, storage_plugin=plugin)
        self._writer.open()
        store = typestore()
        topic = f"{self.image_topic}/compressed" if self.compressed else self.image_topic
        kind = COMPRESSED if self.compressed else IMAGE
        self._conns["image"] = self._writer.add_connection(topic, kind, typestore=store)
        info_topic = self.image_topic.rsplit("/", 1)[0] + "/camera_info"
        self._conns["info"] = self._writer.add_connection(info_topic, CAMERA_INFO, typestore=store)
        self._conns["gt"] = self._writer.add_connection("ground_truth/movements", ANNOTATION, typestore=store)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._writer is not None:
            self._writer.close()
            seal(self.path)

    def add_camera(self, image_topic: str, compressed: bool | None = None) -> str:
        """Another camera on `image_topic` (<image_topic>/compressed when compressed; default: as the first);
        returns the topic its frames are written on. Its camera_info topic is added when first written."""
        assert self._writer is not None
        if image_topic == self.image_topic or image_topic in self._compressed:
            raise BagError(f"{self.path}: the camera {image_topic} is written twice; give each camera its own topic")
        packed = self.compressed if compressed is None else compressed
        self._compressed[image_topic] = packed
        topic = f"{image_topic}/compressed" if packed else image_topic
        self._conns[f"image:{image_topic}"] = self._writer.add_connection(topic, COMPRESSED if packed else IMAGE,
                                                                          typestore=typestore())
        return topic

    def _camera(self, camera: str | None) -> tuple[str, bool]:
        """(connection key suffix, compressed) of the camera an image is written to."""
        if camera is None or camera == self.image_topic:
            return "", self.compressed
        if camera not in self._compressed:
            raise BagError(f"{self.path}: no camera {camera}; add it with add_camera() first")
        return f":{camera}", self._compressed[camera]

    def _write(self, key: str, ns: int, msg: Any) -> None:
        assert self._writer is not None
        conn = self._conns[key]
        self._writer.write(conn, ns, typestore().serialize_cdr(msg, conn.msgtype))

    def write_frame(self, ns: int, bgr: np.ndarray, camera: str | None = None) -> None:
        """A BGR (rgb8 in the bag) or 2-D mono8/mono16 frame, JPEG (PNG for 16 bits) on a compressed topic."""
        import cv2

        suffix, packed = self._camera(camera)
        header = _header(ns, self.frame_id)
        if packed:
            if bgr.dtype == np.uint16:
                _ok, buf = cv2.imencode(".png", bgr)
                msg = msgtype(COMPRESSED)(header=header, format="png", data=buf.reshape(-1))
            else:
                _ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
                msg = msgtype(COMPRESSED)(header=header, format="jpeg", data=buf.reshape(-1))
        elif bgr.ndim == 2:
            h, w = bgr.shape
            wide = bgr.dtype == np.uint16
            pixels = np.ascontiguousarray(bgr, "<u2" if wide else np.uint8)
            msg = msgtype(IMAGE)(header=header, height=h, width=w, encoding="mono16" if wide else "mono8",
                                 is_bigendian=0, step=w * (2 if wide else 1), data=pixels.view(np.uint8).reshape(-1))
        else:
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            h, w = rgb.shape[:2]
            msg = msgtype(IMAGE)(header=header, height=h, width=w, encoding="rgb8", is_bigendian=0, step=w * 3,
                                 data=rgb.reshape(-1))
        self._write("image" + suffix, ns, msg)

    def write_compressed(self, ns: int, data: bytes, fmt: str, camera: str | None = None) -> None:
        """An already encoded frame ('jpeg' or 'png' bytes) as it is, on a compressed camera topic."""
        suffix, packed = self._camera(camera)
        if not packed:
            raise BagError(f"{self.path}: {camera or self.image_topic} carries raw Image frames, not {fmt} bytes")
        msg = msgtype(COMPRESSED)(header=_header(ns, self.frame_id), format=fmt,
                                  data=np.frombuffer(data, np.uint8))
        self._write("image" + suffix, ns, msg)

    def write_camera_info(self, ns: int, width: int, height: int, k: list[float], camera: str | None = None) -> None:
        suffix, _ = self._camera(camera)
        if f"info{suffix}" not in self._conns:
            assert self._writer is not None and camera is not None
            self._conns[f"info{suffix}"] = self._writer.add_connection(
                camera.rsplit("/", 1)[0] + "/camera_info", CAMERA_INFO, typestore=typestore())
        info = msgtype(CAMERA_INFO)
        roi = msgtype("sensor_msgs/msg/RegionOfInterest")(x_offset=0, y_offset=0, height=0, width=0,
                                                          do_rectify=False)
        msg = info(header=_header(ns, self.frame_id), height=height, width=width, distortion_model="plumb_bob",
                   d=np.zeros(5), k=np.asarray(k, float), r=np.eye(3).reshape(-1),
                   p=np.array([k[0], 0, k[2], 0, 0, k[4], k[5], 0, 0, 0, 1, 0], float), binning_x=0,
                   binning_y=0, roi=roi)
        self._write(f"info{suffix}", ns, msg)

    def write_annotation(self, a: Annotation) -> None:
        msg = msgtype(ANNOTATION)(header=_header(a.end_ns, self.frame_id), start=_time(a.start_ns),
                                  end=_time(a.end_ns), kind=kind_code(a.kind), label=label_code(a.label),
                                  subject_id=a.subject, scenario=a.scenario)
        self._write("gt", a.end_ns, msg)
