"""One .msg definition, two consumers: rclpy (rosidl build) and the rosbags typestore agree byte for byte."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from carefulness_ros.io.typestore import msgtype, typestore

carefulness_msgs = pytest.importorskip("carefulness_msgs.msg", reason="run launch_scripts/setup.sh first")


def _rclpy_messages() -> list:
    from builtin_interfaces.msg import Time

    m = carefulness_msgs
    label = m.CarefulnessLabel(duration=1.5, asymmetry=0.4, label=m.CarefulnessLabel.CAREFUL, p_careful=0.83,
                               model_name="carefulness_bilstm", model_hash="0123456789abcdef", sequence=7)
    label.header.stamp = Time(sec=12, nanosec=345)
    label.header.frame_id = "cam"
    label.segment_start, label.segment_end = Time(sec=10, nanosec=5), Time(sec=11, nanosec=500_000_000)
    seg = m.MotionSegment(sample_period=1 / 15, speed=[1.0, 2.5, 7.25], asymmetry=0.33, sequence=3)
    seg.start, seg.end = Time(sec=1, nanosec=2), Time(sec=3, nanosec=4)
    vel = m.TangentialVelocity(u=1.5, v=-2.0, speed=2.5, dt=0.0667, moving_fraction=0.04, speed_all=31.5)
    ann = m.MovementAnnotation(kind=m.MovementAnnotation.KIND_TRANSPORT, label=m.MovementAnnotation.LABEL_CAREFUL,
                               subject_id="G1-03", scenario="shelves")
    flow = m.FlowField(dt=0.066, width=2, height=1)
    flow.data = np.arange(16, dtype=np.uint8).tobytes()
    return [label, seg, vel, ann, flow]


def plain(obj):
    """Field values of an rclpy or rosbags message as nested Python values (floats at float32 precision)."""
    if hasattr(obj, "get_fields_and_field_types"):
        return {k: plain(getattr(obj, k)) for k in obj.get_fields_and_field_types()}
    if hasattr(obj, "__dataclass_fields__"):
        return {k: plain(getattr(obj, k)) for k in obj.__dataclass_fields__ if not k.isupper() and k != "__msgtype__"}
    if isinstance(obj, (bytes, bytearray, memoryview)):
        return list(bytes(obj))
    if isinstance(obj, np.ndarray) or hasattr(obj, "tolist"):
        return [plain(x) for x in obj.tolist()]
    if isinstance(obj, (list, tuple)):
        return [plain(x) for x in obj]
    if isinstance(obj, float):
        return float(np.float32(obj))
    return obj


@pytest.mark.parametrize("index", range(5))
def test_rclpy_to_rosbags_and_back(index: int) -> None:
    msg = _rclpy_messages()[index]
    name = f"carefulness_msgs/msg/{type(msg).__name__}"
    store = typestore()
    decoded = store.deserialize_cdr(serialize_message(msg), name)
    assert plain(decoded) == plain(msg)
    back = deserialize_message(bytes(store.serialize_cdr(decoded, name)), type(msg))
    assert plain(back) == plain(msg)


def test_constants_agree() -> None:
    ours = msgtype("carefulness_msgs/msg/CarefulnessLabel")
    assert ours.CAREFUL == carefulness_msgs.CarefulnessLabel.CAREFUL
    assert ours.NOT_CAREFUL == carefulness_msgs.CarefulnessLabel.NOT_CAREFUL


def test_annotation_codes_are_the_message_constants() -> None:
    from carefulness_ros.core.annotations import kind_code, label_code

    a = carefulness_msgs.MovementAnnotation
    assert [kind_code(k) for k in ("transport", "reach", "return", "other")] == [
        a.KIND_TRANSPORT, a.KIND_REACH, a.KIND_RETURN, a.KIND_OTHER]
    assert [label_code(x) for x in ("", "C", "NC")] == [a.LABEL_NONE, a.LABEL_CAREFUL, a.LABEL_NOT_CAREFUL]
