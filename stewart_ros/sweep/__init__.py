"""Parameter sweeps and Monte Carlo runs of the closed loop, on the batch kernels, in this process or on
Dask (``stewart-ros sweep SPEC.yaml -o DIR``): stewart_ros.sweep.spec (the spec), .parameters (what can
vary), .metrics (what is measured), .engine (chunks, engines, resume), .summary (summary.png).
No ROS: the parameters are the simulator node's by name, read from stewart_ros.node_parameters."""
