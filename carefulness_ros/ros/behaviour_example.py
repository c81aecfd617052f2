"""Example robot behaviour: adapt a handling profile to the carefulness the person showed.

After a CAREFUL label the robot handles the next object slower and more gently; after a confident
NOT_CAREFUL label it returns to its normal profile. It does not wait for the movement to end: a confident
provisional CAREFUL label (carefulness/early_labels) already switches to the gentle profile while the
person is still moving the object; if that movement is then cancelled (aborted, no final label will come)
the robot goes back to the profile it had before. Provisional NOT_CAREFUL labels change nothing: leaving
the gentle profile waits for the final label. The profile is published as a std_msgs/String JSON on
`behaviour/handling_profile` for a motion controller to pick up.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any

from carefulness_msgs.msg import CarefulnessLabel
from rclpy.node import Node
from std_msgs.msg import String

from carefulness_ros.io.images import time_ns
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
        self._early_confidence = declare(self, "min_early_confidence", 0.8, "Probability a provisional "
                                         "CAREFUL label needs before the robot turns gentle while the movement "
                                         "is still under way", low=0.5, high=1.0)
        self._profile = NORMAL
        self._before_early: tuple[int, HandlingProfile] | None = None  # (movement start, profile it replaced)
        self._pub = self.create_publisher(String, "behaviour/handling_profile", qos.LABELS)
        self.create_subscription(CarefulnessLabel, "carefulness/labels", self._on_label, qos.LABELS)
        self.create_subscription(CarefulnessLabel, "carefulness/early_labels", self._on_early_label, qos.LABELS)
        self._publish()

    def _on_early_label(self, msg: CarefulnessLabel) -> None:
        start = time_ns(msg.segment_start)
        if msg.status == CarefulnessLabel.CANCELLED:
            if self._before_early is not None and self._before_early[0] == start:
                self._switch(self._before_early[1], f"movement cancelled after {msg.elapsed:.2f} s")
                self._before_early = None
            return
        if msg.label != CarefulnessLabel.CAREFUL or msg.p_careful < self._early_confidence:
            return
        if self._profile != GENTLE:
            self._before_early = (start, self._profile)
            self._switch(GENTLE, f"person is being careful (provisional, p={msg.p_careful:.2f} after "
                         f"{msg.elapsed:.2f} s)")

    def _on_label(self, msg: CarefulnessLabel) -> None:
        careful = msg.label == CarefulnessLabel.CAREFUL
        confidence = msg.p_careful if careful else 1.0 - msg.p_careful
        self._before_early = None  # the movement has its final label: no cancellation will come for it
        if confidence < self._confidence:
            return
        self._switch(GENTLE if careful else NORMAL,
                     f"person was {'careful' if careful else 'not careful'} (p={confidence:.2f})")

    def _switch(self, new: HandlingProfile, why: str) -> None:
        if new != self._profile:
            self._profile = new
            self.get_logger().info(f"{why}: switching to the {new.name} handling profile")
            self._publish()

    def _publish(self) -> None:
        self._pub.publish(String(data=json.dumps(asdict(self._profile))))

    @property
    def profile(self) -> HandlingProfile:
        return self._profile


main = main_for(BehaviourExample)

if __name__ == "__main__":
    main()
