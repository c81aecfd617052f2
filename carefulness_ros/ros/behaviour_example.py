"""Example robot behaviour: adapt a handling profile to the carefulness the person showed.

After a CAREFUL label the robot handles the next object slower and more gently; after a confident
NOT_CAREFUL label it returns to its normal profile. The profile is published as a
std_msgs/String JSON on `behaviour/handling_profile` for a motion controller to pick up.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any

from carefulness_msgs.msg import CarefulnessLabel
from rclpy.node import Node
from std_msgs.msg import String

from carefulness_ros.ros import qos
from carefulness_ros.ros.params import declare
from carefulness_ros.ros.spin import main_for


@dataclass(frozen=True)
class HandlingProfile:
    name: str
    max_speed_m_s: float
    max_acceleration_m_s2: float
    grip_force_n: float


NORMAL = HandlingProfile("normal", 0.50, 1.5, 8.0)
GENTLE = HandlingProfile("gentle", 0.20, 0.4, 4.0)


class BehaviourExample(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("carefulness_behaviour_example", **kwargs)
        self._confidence = declare(self, "min_confidence", 0.6, "Probability a label needs before the robot "
                                   "changes its profile", low=0.5, high=1.0)
        self._profile = NORMAL
        self._pub = self.create_publisher(String, "behaviour/handling_profile", qos.LABELS)
        self.create_subscription(CarefulnessLabel, "carefulness/labels", self._on_label, qos.LABELS)
        self._publish()

    def _on_label(self, msg: CarefulnessLabel) -> None:
        careful = msg.label == CarefulnessLabel.CAREFUL
        confidence = msg.p_careful if careful else 1.0 - msg.p_careful
        if confidence < self._confidence:
            return
        new = GENTLE if careful else NORMAL
        if new != self._profile:
            self._profile = new
            self.get_logger().info(f"person was {'careful' if careful else 'not careful'} "
                                   f"(p={confidence:.2f}): switching to the {new.name} handling profile")
            self._publish()

    def _publish(self) -> None:
        self._pub.publish(String(data=json.dumps(asdict(self._profile))))

    @property
    def profile(self) -> HandlingProfile:
        return self._profile


main = main_for(BehaviourExample)

if __name__ == "__main__":
    main()
