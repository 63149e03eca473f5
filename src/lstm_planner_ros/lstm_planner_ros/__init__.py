"""lstm_planner_ros: thin ROS 2 shells around lstm_planner_core objects."""
