"""A rosbags typestore with the carefulness_msgs types, registered from the same .msg files rosidl builds."""

from __future__ import annotations

import sys
from functools import cache
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

PACKAGE = "carefulness_msgs"
TYPES = ("TangentialVelocity", "MotionSegment", "CarefulnessLabel", "MovementAnnotation", "FlowField")


def msg_dir() -> Path:
    """The directory holding the .msg files: the repository's msg_schemas/ or the installed share/."""
    candidates = [Path(__file__).resolve().parents[2] / "msg_schemas" / "msg",
                  Path(sys.prefix) / "share" / PACKAGE / "msg"]
    for path in candidates:
        if all((path / f"{name}.msg").is_file() for name in TYPES):
            return path
    raise FileNotFoundError(f"the {PACKAGE} .msg files are in neither {candidates[0]} nor {candidates[1]}; "
                            "run launch_scripts/setup.sh")


@cache
def typestore() -> Any:
    """ROS 2 Jazzy types plus carefulness_msgs."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for name in TYPES:
        text = (msg_dir() / f"{name}.msg").read_text()
        types.update(get_types_from_msg(text, f"{PACKAGE}/msg/{name}"))
    store.register(types)
    return store


def msgtype(name: str) -> Any:
    """The rosbags dataclass of a message type, e.g. msgtype('sensor_msgs/msg/Image')."""
    return typestore().types[name]
