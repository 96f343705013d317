"""The ROS 2 adapters: one file per node, and what they share."""

import os

# rerun_viz writes its file without Rerun's footer while it runs and adds it at stop
# (stewart_ros.viz.recording.add_footer); Rerun's logger, set up when rerun is first imported, would
# warn of the missing footer at every start. A RUST_LOG of the user's own is kept.
os.environ.setdefault("RUST_LOG", "warn,re_log_encoding::rrd::file_sink=error")
