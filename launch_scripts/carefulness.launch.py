"""`ros2 launch carefulness_ros carefulness.launch.py`: the graph `carefulness run` starts, for a robot's bringup.

Arguments (`ros2 launch carefulness_ros carefulness.launch.py --show-args`): namespace, params_file, image_topic,
image_transport, camera_reliability, model, use_sim_time, source (none, synthetic or bag, as `run --source`), bag
and log_level. Include it from another launch file with IncludeLaunchDescription; PushRosNamespace applies.

The node table and the parameters each node gets are those of carefulness_ros/ros/graph.py and launcher.py's
live_graph(); this file does not import them, so that it loads in any launch process, and
tests/ros/test_launch_file.py checks that the two start the same graph (against stand-ins of launch's classes:
launch is not on pip, so this file has not run under a real `ros2 launch` here). A parameter file that uses the
nodes' former names (optical_flow, ...) is read by each node under its current name, with one warning per node.
"""

from __future__ import annotations

from typing import Any

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "carefulness_ros"
CAMERA_SOURCE = "carefulness_camera_source"
OPTICAL_FLOW = "carefulness_optical_flow"
CLASSIFIER = "carefulness_classifier"
# node name -> executable, in the order they start
EXECUTABLES = {
    CAMERA_SOURCE: "carefulness-camera-source",
    OPTICAL_FLOW: "carefulness-optical-flow",
    "carefulness_velocity": "carefulness-velocity",
    "carefulness_segmentation": "carefulness-segmentation",
    CLASSIFIER: "carefulness-classifier",
}
CAMERA_TOPIC = "camera/image_raw"
CHOICES = {"image_transport": ("raw", "compressed"), "camera_reliability": ("best_effort", "reliable"),
           "source": ("none", "synthetic", "bag"), "use_sim_time": ("true", "false")}
ARGUMENTS = (
    ("namespace", "", "Namespace of every node and topic, e.g. /robot1 (empty: the enclosing one)"),
    ("params_file", "", "A ROS 2 parameter file given to every node (empty: none)"),
    ("image_topic", CAMERA_TOPIC, "The camera's base topic (compressed images on <image_topic>/compressed)"),
    ("image_transport", "raw", "raw (sensor_msgs/Image) or compressed (CompressedImage)"),
    ("camera_reliability", "best_effort", "QoS reliability of the camera subscription: best_effort or reliable"),
    ("model", "", "Model path prefix (empty: the shipped model)"),
    ("use_sim_time", "false", "Take time from /clock (true or false)"),
    ("source", "none", "Also start a camera source: none (use your camera), synthetic, or bag"),
    ("bag", "", "The bag to play with source:=bag"),
    ("log_level", "", "Log level of every node, e.g. debug (empty: the default)"),
)


def _nodes(context: Any) -> list[Node]:
    """The nodes, from the arguments' values (as launcher.live_graph builds them)."""
    arg = {name: LaunchConfiguration(name).perform(context) for name, _default, _description in ARGUMENTS}
    for name, choices in CHOICES.items():
        if arg[name] not in choices:
            raise ValueError(f"{name}:={arg[name]} is not one of {', '.join(choices)}")
    if arg["source"] == "bag" and not arg["bag"]:
        raise ValueError("source:=bag needs bag:=PATH")
    own: dict[str, dict[str, str]] = {
        OPTICAL_FLOW: {"image_transport": arg["image_transport"], "camera_reliability": arg["camera_reliability"]}}
    if arg["source"] != "none":
        own[CAMERA_SOURCE] = {"source": arg["source"], **({"bag": arg["bag"]} if arg["source"] == "bag" else {})}
    if arg["model"]:
        own[CLASSIFIER] = {"model": arg["model"]}
    common: dict[str, Any] = {"use_sim_time": True} if arg["use_sim_time"] == "true" else {}
    files = [arg["params_file"]] if arg["params_file"] else []  # first: the arguments' values win over the file's
    remaps = [(CAMERA_TOPIC, arg["image_topic"])] if arg["image_topic"] != CAMERA_TOPIC else []
    nodes = []
    for name, executable in EXECUTABLES.items():
        if name == CAMERA_SOURCE and arg["source"] == "none":
            continue
        values = {**common, **own.get(name, {})}
        nodes.append(Node(package=PACKAGE, executable=executable, name=name, namespace=arg["namespace"] or None,
                          parameters=[*files, *([values] if values else [])], remappings=remaps,
                          ros_arguments=["--log-level", arg["log_level"]] if arg["log_level"] else None,
                          output="screen"))
    return nodes


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=description)
          for name, default, description in ARGUMENTS),
        OpaqueFunction(function=_nodes),
    ])
