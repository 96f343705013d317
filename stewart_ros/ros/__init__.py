"""rclpy glue: message <-> numpy conversions and one file per node. The physics is in stewart_ros.model."""
