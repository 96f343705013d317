# Defaults of the rerun_viz node (ros2 run stewart_ros rerun_viz --ros-args --params-file config/rerun_viz.yaml).
# Meaning, units and choices: msg_docs/README.md, or --help. Written by python -m stewart_ros.ros.parameter_files.
/**/rerun_viz:
  ros__parameters:
    output: "save"  # spawn: a native viewer; save: an .rrd file; connect: a running viewer at url; serve: a web viewer on 127.0.0.1 (web_port)
    rrd_path: "stewart_ros.rrd"  # file for output save
    url: "rerun+http://127.0.0.1:9876/proxy"  # viewer for output connect
    web_port: 9090  # port of the web viewer for output serve (127.0.0.1)
    platform_file: ""  # platform YAML (hinge points, limits); empty = the installed paper platform
    max_rate: 100.0  # Hz of simulation time: states logged at most this often (0 < rate)
    batch: 20  # states sent to Rerun together, as a chunk of columns per entity (1 <= batch); held at most 0.1 s of wall time
    application_id: "stewart_ros"  # Rerun application id
    queue_depth: 1000  # messages queued per subscribed topic (reliable); what a stall of the logging can absorb before messages are missed
