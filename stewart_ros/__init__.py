"""Stewart platform simulation with ROS 2 Jazzy interfaces."""
