"""Rerun visualisation of the platform, without ROS: the scene (``scene``), the per-state rows as Arrow
columns (``batching``), the paths (``paths``), commands matched to the states that applied them
(``matching``), the blueprint (``blueprint``), .rrd files (``recording``), the viewer server
(``server``) and screenshots of the web viewer (``screenshot``)."""
