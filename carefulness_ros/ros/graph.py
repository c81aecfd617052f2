"""The node graph's table: the nodes' names, modules and executables, and the camera input's choices."""

from __future__ import annotations

from carefulness_ros.io.params_file import FORMER_NAMES

# ROS node name -> its module in carefulness_ros.ros; its executable (console script) is carefulness-<module with
# dashes>. launch_scripts/carefulness.launch.py starts the same nodes (tests/ros/test_launch_file.py checks it).
NODES: dict[str, str] = {
    "carefulness_camera_source": "camera_source",
    "carefulness_optical_flow": "optical_flow",
    "carefulness_velocity": "velocity",
    "carefulness_segmentation": "segmentation",
    "carefulness_classifier": "classifier",
}
CAMERA_SOURCE = "carefulness_camera_source"
OPTICAL_FLOW = "carefulness_optical_flow"
CLASSIFIER = "carefulness_classifier"
PIPELINE = (OPTICAL_FLOW, "carefulness_velocity", "carefulness_segmentation", CLASSIFIER)
ALL_NODES = (CAMERA_SOURCE, *PIPELINE)

# The camera's base topic; image_transport's convention puts every other transport under it (<base>/compressed),
# so remapping the base moves them all.
CAMERA_TOPIC = "camera/image_raw"
TRANSPORTS = ("raw", "compressed")  # the optical flow node's image_transport
RELIABILITIES = ("best_effort", "reliable")  # its camera_reliability
SOURCES = ("none", "synthetic", "bag")  # what `carefulness run --source` and the launch file's source start


def module(node: str) -> str:
    return f"carefulness_ros.ros.{NODES[node]}"


def executable(node: str) -> str:
    return "carefulness-" + NODES[node].replace("_", "-")


def current_name(node: str) -> str:
    """The node's name, also when given by its former name (FORMER_NAMES)."""
    return FORMER_NAMES.get(node, node)
