# Defaults of the rerun_viz node (ros2 run stewart_ros rerun_viz --ros-args --params-file config/rerun_viz.yaml).
# Meaning, units and choices: msg_docs/README.md, or --help. Written by python -m stewart_ros.contract_docs --write.
/**/rerun_viz:
  ros__parameters:
    output: "save"  # spawn: a native viewer (needs a display); save: an .rrd file; connect: a running viewer at url; serve: a web viewer on 127.0.0.1 (web_port)
    rrd_path: "stewart_ros.rrd"  # file for output save
    url: "rerun+http://127.0.0.1:9876/proxy"  # viewer for output connect; for spawn, its port is the new viewer's
    web_port: 9090  # port of the web viewer for output serve (127.0.0.1)
    platform_file: ""  # platform YAML (hinge points, limits); empty = the installed paper platform
    source: "auto"  # viewer: the viewers' stream (viewer/ topics, at the publishers' viewer_stream_rate); full: the 1 kHz topics (platform/pose, joint_states, leg_forces, ...: a played-back bag, another simulator); auto: the stream when it has a publisher, else the 1 kHz topics
    max_rate: 100.0  # Hz of simulation time: states logged at most this often, the first of each 1/max_rate (0 < rate)
    batch: 1000  # states sent to Rerun together at most, as a chunk of columns per entity (1 <= batch)
    flush_period: 0.0  # s of wall time a logged state waits at most before it is sent; 0 = by output: 0.1 (a live viewer), 10 for save
    application_id: "stewart_ros"  # Rerun application id
    queue_depth: 1000  # messages queued per subscribed topic (reliable); what a stall of the logging can absorb before messages are missed
