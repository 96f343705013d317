"""The cores' log callback over a node's logger, shared by the nodes (named apart from the standard
library's ``logging``)."""

from __future__ import annotations

from rclpy.node import Node


def node_logger(node: Node):
    """log(level, message) for the cores: warnings throttled (they repeat while a cause lasts)."""
    logger = node.get_logger()

    def log(level: str, message: str) -> None:
        # One call per severity: rclpy refuses a call site that logs at different severities.
        if level == "warning":
            logger.warning(message, throttle_duration_sec=1.0)
        elif level == "error":
            logger.error(message, throttle_duration_sec=1.0)
        else:
            logger.info(message)

    return log
