"""Recordings of our own topics made with an older message definition: converted when only fields were added,
refused in one sentence otherwise, and played to subscribers of today's type."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from carefulness_ros.io.bags import open_reader
from carefulness_ros.io.errors import BagError
from carefulness_ros.io.msg_versions import recorded_converter
from carefulness_ros.io.typestore import msg_dir

VELOCITY = "carefulness_msgs/msg/TangentialVelocity"
# TangentialVelocity before speed_all was added
BEFORE_SPEED_ALL = """std_msgs/Header header
float32 u
float32 v
float32 speed
float32 dt
float32 moving_fraction
"""


def _store(definition: str) -> Any:
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(definition, VELOCITY))
    return store


def _velocity_bag(path: Path, definition: str, count: int = 5) -> Path:
    """A bag of carefulness/velocity written by rosbags with `definition` as TangentialVelocity's."""
    store = _store(definition)
    cls, header, stamp = (store.types[t] for t in (VELOCITY, "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    fields = [name for name, _ in store.fielddefs[VELOCITY][1] if name != "header"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/carefulness/velocity", VELOCITY, typestore=store)
        for i in range(count):
            ns = 1_000_000_000 + i * 66_666_667
            values = {name: float(i + k) for k, name in enumerate(fields)}
            msg = cls(header=header(stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="cam"), **values)
            writer.write(conn, ns, store.serialize_cdr(msg, VELOCITY))
    return path


def _connection(bag: Path) -> tuple[Any, Any]:
    reader = open_reader(bag)
    return reader, reader.connections[0]


def test_a_recording_of_todays_definition_is_played_as_it_is(tmp_path: Path) -> None:
    reader, conn = _connection(_velocity_bag(tmp_path / "now", (msg_dir() / "TangentialVelocity.msg").read_text()))
    try:
        assert recorded_converter(conn) == (None, None)
    finally:
        reader.close()


def test_an_older_recording_gets_the_fields_added_since_as_zero(tmp_path: Path) -> None:
    from carefulness_ros.io.typestore import typestore

    bag = _velocity_bag(tmp_path / "old", BEFORE_SPEED_ALL)
    reader, conn = _connection(bag)
    try:
        convert, note = recorded_converter(conn)
        assert convert is not None
        assert note == (f"/carefulness/velocity was recorded with another {VELOCITY}, without speed_all: played "
                        "with speed_all 0")
        raws = [raw for _, _, raw in reader.messages(connections=[conn])]
    finally:
        reader.close()
    with pytest.raises(SerdeError):  # the reason for converting: today's type cannot read the old bytes
        typestore().deserialize_cdr(raws[1], VELOCITY)
    msg = typestore().deserialize_cdr(convert(raws[1]), VELOCITY)
    assert (msg.u, msg.v, msg.speed, msg.dt, msg.moving_fraction, msg.speed_all) == (1.0, 2.0, 3.0, 4.0, 5.0, 0.0)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (1, 66_666_667, "cam")


def test_a_recording_whose_fields_changed_is_refused_in_one_sentence(tmp_path: Path) -> None:
    bag = _velocity_bag(tmp_path / "other", BEFORE_SPEED_ALL.replace("float32 speed\n", "float64 speed\n"))
    reader, conn = _connection(bag)
    try:
        with pytest.raises(BagError) as err:
            recorded_converter(conn)
    finally:
        reader.close()
    assert str(err.value) == (f"/carefulness/velocity was recorded with another {VELOCITY}, whose speed this release "
                              "defines otherwise or not at all; play it with the release that recorded it")


def test_replay_plays_an_older_recording_to_todays_subscribers(tmp_path: Path) -> None:
    from carefulness_msgs.msg import TangentialVelocity

    from carefulness_ros.ros import qos
    from carefulness_ros.ros.replay import BagPlayer
    from tests.ros.harness import ros

    bag = _velocity_bag(tmp_path / "old", BEFORE_SPEED_ALL)
    with ros() as h:
        player = h.add(BagPlayer(bag, context=h.context))
        assert isinstance(player, BagPlayer)
        received = h.collect(TangentialVelocity, "/carefulness/velocity", qos.STAGE)
        assert h.spin_until(lambda: player.publisher_for("/carefulness/velocity").get_subscription_count() >= 1)
        player.start()
        assert h.spin_until(lambda: player.finished.is_set() and len(received) == 5, 30.0), \
            (len(received), player.report.summary())
    assert [(m.speed, m.speed_all) for m in received] == [(float(i + 2), 0.0) for i in range(5)]
    assert player.report.notes == [f"/carefulness/velocity was recorded with another {VELOCITY}, without "
                                   "speed_all: played with speed_all 0"]


def test_recordings_without_a_comparable_definition_and_other_packages_types_are_played_as_they_are() -> None:
    from types import SimpleNamespace

    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat

    def conn(msgtype: str, definition: str | None, kind: MessageDefinitionFormat = MessageDefinitionFormat.MSG) -> Any:
        msgdef = None if definition is None else MessageDefinition(kind, definition)
        return SimpleNamespace(topic="/t", msgtype=msgtype, msgdef=msgdef)

    assert recorded_converter(conn(VELOCITY, None)) == (None, None)  # older rosbag2 stored none
    assert recorded_converter(conn(VELOCITY, "")) == (None, None)
    assert recorded_converter(conn(VELOCITY, "module carefulness_msgs {};", MessageDefinitionFormat.IDL)) == (None,
                                                                                                               None)
    assert recorded_converter(conn("sensor_msgs/msg/Image", "uint32 height")) == (None, None)  # not ours to judge
