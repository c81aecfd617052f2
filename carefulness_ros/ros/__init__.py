"""rclpy nodes: one thin node per stage, plus the camera source, launcher, echo and demo."""
