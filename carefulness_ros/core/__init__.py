"""The method of the paper as ROS-free stages: optical flow, velocity, segmentation, metrics, synthesis."""
