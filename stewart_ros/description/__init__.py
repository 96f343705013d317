"""Robot descriptions of a platform for ROS tools (URDF for robot_state_publisher, RViz, Foxglove)."""
