"""lstm_planner_core: the ROS-free core of lstm-planner (no rclpy import anywhere)."""

__version__ = "0.1.0"
