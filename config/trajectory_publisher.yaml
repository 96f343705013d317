# Defaults of the trajectory_publisher node (ros2 run stewart_ros trajectory_publisher --ros-args --params-file config/trajectory_publisher.yaml).
# Meaning, units and choices: msg_docs/README.md, or --help. Written by python -m stewart_ros.contract_docs --write.
/**/trajectory_publisher:
  ros__parameters:
    trajectory: "section4"  # which motion
    file: ""  # for trajectory file: a CSV (the stewart-ros CSV contract) or YAML list of points
    platform_file: ""  # platform YAML (its home pose starts the analytic motions); empty = the paper's
    sample_period: 0.001  # s between trajectory points of the analytic motions
    duration: 1.0  # s, for quintic
    target_position: []  # m, end of the quintic move; empty = home
    target_orientation: [0.0, 0.0, 0.0, 1.0]  # quaternion x, y, z, w at the end of the quintic move
    stamp_zero: true  # zero header stamp (start on receipt); false: stamp = now + start_delay
    start_delay: 0.0  # s after now when stamp_zero is false
    base_frame: "base"  # frame id
    exit_after_publish: false  # exit once a subscriber has had the trajectory for 2 s
