"""Bags of stewart_ros runs (being split into one module per job; for now all in
stewart_ros.ros.bag_recorder)."""

from stewart_ros.ros.bag_recorder import *  # noqa: F401,F403
