<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>carefulness_ros</name>
  <!-- the same version as pyproject.toml's [project] version (tests/test_packaging.py checks) -->
  <version>0.1.0</version>
  <description>Online recognition of human carefulness from a robot's camera: optical flow, tangential velocity, segmentation and a BiLSTM classifier as ROS 2 nodes.</description>
  <maintainer email="maintainers@carefulness-ros.org">carefulness_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>carefulness_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <!-- for the launch files installed to share/carefulness_ros/launch (ros2 launch) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Python dependencies by rosdep key; pyproject.toml's [project] dependencies are the pip names and version
       ranges. safetensors has no rosdep key: docs/ros2_workspace.md says how to install it. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-openpyxl</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
