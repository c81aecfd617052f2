"""Messages of carefulness_msgs recorded with an older definition of their type, brought to this one.

A bag records each topic's message definition. When a later release adds a field to one of the project's own
types (TangentialVelocity gained `speed_all`), the bytes of an older recording no longer deserialize as the type
the nodes subscribe with, and DDS drops them without a word. `recorded_converter` compares the two definitions
and, where the recorded one lacks only fields this one added, re-serializes each message with those fields zero.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

from carefulness_ros.io.errors import BagError
from carefulness_ros.io.typestore import PACKAGE, typestore

# zero of each ROS base type that a field added later takes in an older recording
_ZEROS: dict[str, Any] = {"bool": False, "string": "", "float32": 0.0, "float64": 0.0,
                          **{t: 0 for t in ("byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32",
                                            "int64", "uint64")}}


def recorded_converter(connection: Any) -> tuple[Callable[[bytes], bytes] | None, str | None]:
    """(None, None) when `connection` holds messages of this definition (or not one of our types, or a bag that
    recorded no definition); else (a function converting one serialized message, a note saying what it does).
    BagError when the recorded definition differs in more than fields added since."""
    msgtype = connection.msgtype
    msgdef = getattr(connection, "msgdef", None)
    definition = getattr(msgdef, "data", None)
    kind = getattr(getattr(msgdef, "format", None), "name", "MSG")
    if not msgtype.startswith(f"{PACKAGE}/") or not definition or kind != "MSG":  # an IDL one: nothing to compare
        return None, None
    current = typestore()
    try:
        recorded_types = get_types_from_msg(definition, msgtype)
    except TypesysError:  # an unreadable definition: nothing to compare with; play as recorded
        return None, None
    if msgtype not in recorded_types or msgtype not in current.fielddefs:
        return None, None
    recorded_fields = dict(recorded_types[msgtype][1])
    fields = current.fielddefs[msgtype][1]  # in order: the added ones are filled in where they stand
    known = dict(fields)
    if recorded_fields == known:
        return None, None
    where = f"{connection.topic} was recorded with another {msgtype}"
    changed = [name for name, kind in recorded_fields.items() if known.get(name) != kind]
    if changed:
        raise BagError(f"{where}, whose {', '.join(changed)} this release defines otherwise or not at all; play it "
                       "with the release that recorded it")
    added = [(name, kind) for name, kind in fields if name not in recorded_fields]
    cannot = [name for name, (node, detail) in added if node.name != "BASE" or detail[0] not in _ZEROS]
    if cannot:
        raise BagError(f"{where}, without {', '.join(cannot)}, which have no zero to fill in; play it with the "
                       "release that recorded it")
    old = get_typestore(Stores.ROS2_JAZZY)
    old.register({msgtype: recorded_types[msgtype]})
    cls = current.types[msgtype]
    zeros = {name: _ZEROS[detail[0]] for name, (_, detail) in added}

    def convert(raw: bytes) -> bytes:
        msg = old.deserialize_cdr(raw, msgtype)
        values = {name: getattr(msg, name) for name in recorded_fields} | zeros
        return bytes(current.serialize_cdr(cls(**values), msgtype))

    names = ", ".join(name for name, _ in added)
    return convert, f"{where}, without {names}: played with {names} 0"
