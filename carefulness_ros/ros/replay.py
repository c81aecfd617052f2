"""Bag replay (what `ros2 bag play` does, for pip users) and recording of the pipeline's topics to MCAP."""

from __future__ import annotations

import importlib
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

from carefulness_ros.io.bags import (
    CAMERA_INFO,
    IMAGE_TYPES,
    FrameClock,
    ReadReport,
    damage_of,
    messages_of,
    open_reader,
    raw_header_stamp,
    with_header_stamp,
)
from carefulness_ros.io.errors import BagError
from carefulness_ros.io.msg_versions import recorded_converter
from carefulness_ros.ros import qos
from carefulness_ros.ros.convert import to_time


def message_class(msgtype: str) -> Any:
    """rclpy class of a rosbags type name such as sensor_msgs/msg/Image."""
    package, kind, name = msgtype.split("/")
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), name)
    except (ImportError, AttributeError) as err:
        raise BagError(f"message type {msgtype} is not installed in this environment") from err


def qos_for(msgtype: str) -> QoSProfile:
    return qos.CAMERA_OUT if msgtype in (*IMAGE_TYPES, CAMERA_INFO) else qos.LABELS


class BagPlayer(Node):
    """Publishes a bag's messages (serialized, untouched) on their topics at `rate` x real time."""

    def __init__(self, path: Path, topics: Sequence[str] | None = None, rate: float = 1.0, loop: bool = False,
                 clock: bool = False, remap: dict[str, str] | None = None,
                 on_published: Callable[[str, bytes, float], None] | None = None, **kwargs: Any) -> None:
        super().__init__("bag_player", **kwargs)
        self.path, self.rate, self.loop = path, rate, loop
        self._reader = open_reader(path)
        wanted = set(topics) if topics else None
        self._connections = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
        if wanted:
            missing = wanted - {c.topic for c in self._connections}
            if missing:
                raise BagError(f"{path}: has no topic {', '.join(sorted(missing))}")
        if not self._connections:
            raise BagError(f"{path}: has no messages to play")
        remap = remap or {}
        self._bag_publishers: dict[str, Any] = {}
        unknown = []
        for c in self._connections:
            try:
                cls = message_class(c.msgtype)
            except BagError:
                unknown.append(f"{c.topic} ({c.msgtype})")
                continue
            self._bag_publishers[c.topic] = self.create_publisher(cls, remap.get(c.topic, c.topic), qos_for(c.msgtype))
        self._connections = [c for c in self._connections if c.topic in self._bag_publishers]
        if not self._connections:
            raise BagError(f"{path}: no topic to play has a message type installed here ({', '.join(unknown)})")
        if unknown:
            self.get_logger().warning(f"not playing topics of unknown types: {', '.join(unknown)}")
        self._clock_pub = self.create_publisher(Clock, "/clock", 10) if clock else None
        self._on_published = on_published
        self.report = ReadReport(path, topic=", ".join(sorted(self._bag_publishers)))
        self.report.expected = sum(c.msgcount for c in self._connections)
        if self.report.expected == 0:
            raise BagError(f"{path}: {self.report.topic} hold no messages; there is nothing to play")
        for name in sorted({c.topic for c in self._connections}):
            if sum(c.msgcount for c in self._connections if c.topic == name) == 0:
                self.report.note(f"{name} holds no messages")
        self._images = {c.topic for c in self._connections if c.msgtype in IMAGE_TYPES}
        # topics of our own types recorded with an older definition: converted, or refused here
        self._converters: dict[int, Callable[[bytes], bytes]] = {}
        for c in self._connections:
            try:
                convert, note = recorded_converter(c)
            except BagError as err:
                raise BagError(f"{path}: {err}") from None
            if convert is not None and note is not None:
                self._converters[c.id] = convert
                self.report.note(note)
        self._noted = 0
        self.finished = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def publisher_for(self, topic: str) -> Any:
        return self._bag_publishers[topic]

    def publish_first(self) -> None:
        """Publish the bag's first message once (to prime a best-effort link before playback), stamped as
        playback will stamp it."""
        clocks = {t: FrameClock(t, ReadReport(self.path)) for t in self._images}
        for connection, t_ns, raw in messages_of(self._reader, self._connections):
            sent = self._restamped(clocks, connection.topic, t_ns, self._converted(connection, raw))
            self._bag_publishers[connection.topic].publish(sent)
            return

    def _converted(self, connection: Any, raw: bytes) -> bytes:
        convert = self._converters.get(connection.id)
        return raw if convert is None else convert(raw)

    def _restamped(self, clocks: dict[str, FrameClock], topic: str, t_ns: int, raw: bytes) -> bytes:
        """The message as published: camera frames carry the stamp FrameClock chooses (their header stamp
        unless those are zero or go backwards, so the live stages can time them)."""
        clock = clocks.get(topic)
        header_ns = raw_header_stamp(raw) if clock is not None else None
        if clock is None or header_ns is None:
            return bytes(raw)
        stamp = clock.stamp(header_ns, t_ns)
        return bytes(raw) if stamp == header_ns else with_header_stamp(raw, stamp)

    def start(self) -> None:
        self._thread = threading.Thread(target=self._play, name="bag_player", daemon=True)
        self._thread.start()

    def _play(self) -> None:
        try:
            while not self._stop.is_set():
                self._play_once()
                if not self.loop:
                    break
        except Exception as err:  # damage inside the bag: stop, and say how much was played
            self.report.error = f"{type(err).__name__}: {err}"
            self.get_logger().error(self.report.summary())
        finally:
            self.report.damage = damage_of(self._reader)  # what a damaged bag lost, for the summary line
            self.finished.set()

    def _play_once(self) -> None:
        start_wall, start_bag = None, None
        clocks = {t: FrameClock(t, self.report) for t in self._images}  # each pass of a loop starts afresh
        for connection, t_ns, raw in messages_of(self._reader, self._connections):
            if self._stop.is_set():
                return
            if start_wall is None:
                start_wall, start_bag = time.monotonic(), t_ns
            due = start_wall + (t_ns - start_bag) / 1e9 / self.rate  # type: ignore[operator]
            delay = due - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                return
            sent = self._restamped(clocks, connection.topic, t_ns, self._converted(connection, raw))
            self._bag_publishers[connection.topic].publish(sent)
            self.report.read += 1
            while self._noted < len(self.report.notes):  # said once, as it happens
                self.get_logger().warning(self.report.notes[self._noted])
                self._noted += 1
            if self._clock_pub is not None:
                self._clock_pub.publish(Clock(clock=to_time(t_ns)))
            if self._on_published is not None:
                self._on_published(connection.msgtype, sent, time.monotonic())

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._reader.close()


class Recorder(Node):
    """Subscribes to topics as they appear and writes their serialized messages to an MCAP bag."""

    def __init__(self, out: Path, topics: Sequence[str], **kwargs: Any) -> None:
        super().__init__("carefulness_recorder", **kwargs)
        from rosbags.rosbag2 import StoragePlugin, Writer

        from carefulness_ros.io.typestore import typestore

        if out.exists():
            raise BagError(f"{out} already exists; choose a new output path")
        self._store = typestore()
        self._writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._wanted = [self.resolve_topic_name(t) for t in topics]
        self._connections: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self._lock = threading.Lock()
        self.create_timer(0.5, self._discover)
        self._discover()

    def _discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name in self._wanted and name not in self._connections and types:
                msgtype = types[0]
                if msgtype not in self._store.types:
                    self.get_logger().warning(f"cannot record {name}: type {msgtype} unknown to the bag typestore")
                    self._connections[name] = None
                    continue
                self._connections[name] = self._writer.add_connection(name, msgtype, typestore=self._store)
                self.counts[name] = 0
                self.create_subscription(message_class(msgtype), name, self._writer_for(name), qos_for(msgtype),
                                         raw=True)
                self.get_logger().info(f"recording {name} ({msgtype})")

    def _writer_for(self, name: str) -> Callable[[bytes], None]:
        def write(raw: bytes) -> None:
            self._write(name, raw)

        return write

    def _write(self, name: str, raw: bytes) -> None:
        with self._lock:
            self._writer.write(self._connections[name], self.get_clock().now().nanoseconds, raw)
            self.counts[name] += 1

    def close(self) -> None:
        with self._lock:
            self._writer.close()
