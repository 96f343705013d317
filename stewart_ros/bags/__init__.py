"""ROS 2 bags of stewart_ros runs, offline (no ROS import): ``stewart-ros bag info``, ``to-rrd`` and
``report``, and the bag files the recorder writes. One job per module:

* ``store``: the bag format (rosbag2, MCAP, Jazzy messages), BagError, reading a bag (``read_bag``)
  and its metadata (``info``, as ``ros2 bag info``);
* ``writer``: a new bag opened and closed (complete with checksums, or moved aside);
* ``checksums``: the chunk CRCs rosbags leaves out, filled into its MCAP files;
* ``series``: a bag's run as numpy series by message stamp, and the tracking error;
* ``rrd``: a bag converted to a Rerun recording (``to_rrd``);
* ``reporting``: the text table and PNG plots of a run (``report``, ``overview``);
* ``outputs``: output files written whole or not at all.

The recorder and the player need rclpy and live beside the nodes: stewart_ros.ros.bag_recorder
(``record``) and stewart_ros.ros.bag_player (``play``).
"""

from stewart_ros.bags.checksums import write_chunk_crcs
from stewart_ros.bags.reporting import overview, report, report_text
from stewart_ros.bags.rrd import to_rrd
from stewart_ros.bags.series import RunSeries, TrackingError, run_series, tracking_error
from stewart_ros.bags.store import Bag, BagError, BagFailure, BagTopic, info, read_bag, typestore

__all__ = [
    "Bag",
    "BagError",
    "BagFailure",
    "BagTopic",
    "RunSeries",
    "TrackingError",
    "info",
    "overview",
    "read_bag",
    "report",
    "report_text",
    "run_series",
    "to_rrd",
    "tracking_error",
    "typestore",
    "write_chunk_crcs",
]
