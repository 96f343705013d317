# Defaults of the inverse_dynamics node (ros2 run stewart_ros inverse_dynamics --ros-args --params-file config/inverse_dynamics.yaml).
# Meaning, units and choices: msg_docs/README.md, or --help. Written by python -m stewart_ros.contract_docs --write.
/**/inverse_dynamics:
  ros__parameters:
    platform_file: ""  # platform YAML file; empty = the installed config/paper_platform.yaml
    payload: []  # payload fixed to the platform: [mass kg, cx, cy, cz m in the platform frame], optionally followed by [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] kg*m^2 about its centre of mass; empty = the platform file's; [0, 0, 0, 0] = none (docs/payload.md)
    trigger: "state"  # state: one command per new state stamp, at the state's own time (realtime and lockstep, no use_sim_time needed); timer: publish at rate on the node clock (use_sim_time against a simulator)
    state_topic: "odom"  # odom: the measured state from platform/odom (one message a state); pose_twist: from platform/pose and platform/twist (paired by stamp)
    rate: 1000.0  # Hz, command rate for trigger timer (node clock, sim time aware)
    kp: 2500.0  # 1/s^2, proportional gain of the computed-torque law (0 with kd 0: feed-forward only)
    kd: 100.0  # 1/s, derivative gain
    hold_position: []  # m, pose held before the first trajectory; empty = home
    hold_orientation: [0.0, 0.0, 0.0, 1.0]  # quaternion x, y, z, w of the held pose
    setpoint_window: 5  # pose_setpoint samples fitted to estimate velocity and acceleration
    state_timeout: 0.1  # s: an older measured state is not used (feed-forward fallback)
    wait_for_trajectory: false  # lockstep: no step (no command) until a trajectory or setpoint has arrived, so that a lockstep simulation starts with the motion, deterministically
    max_jacobian_condition: 500.0  # trajectories through poses with cond(J) above this are rejected (the paper's motions: 35-39; singular at a 90 deg turn about z)
    max_state_speed: 100.0  # m/s: a measured state moving faster is refused as a broken measurement (no platform of this kind moves so; under max_force for its whole stroke it reaches a few m/s)
    max_state_angular_speed: 1000.0  # rad/s: a measured state turning faster is refused
    feedforward_wrench: []  # known external wrench on the platform, [fx, fy, fz (N), nx, ny, nz (N*m)] at the platform frame's origin in the base frame, left to itself by the forces; empty = none
    base_frame: "base"  # frame id of the published desired pose and twist, and of the motion it takes
    viewer_stream_rate: 100.0  # Hz of simulation time: viewer/platform/desired_pose and desired_twist (the desired motion for rerun_viz), while subscribed; 0 = off
