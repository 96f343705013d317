"""The platform model: pure numpy (and numba), no ROS import. Units SI, frames in each module."""
