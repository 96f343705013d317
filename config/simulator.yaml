# Defaults of the simulator node (ros2 run stewart_ros simulator --ros-args --params-file config/simulator.yaml).
# Meaning, units and choices: msg_docs/README.md, or --help. Written by python -m stewart_ros.contract_docs --write.
/**/simulator:
  ros__parameters:
    platform_file: ""  # platform YAML file; empty = the installed config/paper_platform.yaml
    payload: []  # payload fixed to the platform: [mass kg, cx, cy, cz m in the platform frame], optionally followed by [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] kg*m^2 about its centre of mass; empty = the platform file's; [0, 0, 0, 0] = none (docs/payload.md)
    initial_position: []  # m, platform origin in the base frame; empty = the platform's home
    initial_orientation: [0.0, 0.0, 0.0, 1.0]  # quaternion x, y, z, w
    mode: "realtime"  # realtime: paced by the wall clock; lockstep: one control_period per leg_forces message (or, with controller computed_torque, as fast as it goes)
    controller: "external"  # external: leg_forces from another node; computed_torque: the inverse-dynamics controller in this process (its parameters below), taking platform/trajectory and platform/pose_setpoint
    physics_step: 0.001  # s, fixed integration step
    integrator: "rk4"  # integration scheme
    control_period: 0.001  # s, simulated time advanced per command (lockstep; the in-process controller's period)
    publish_rate: 1000.0  # Hz, state publishing in realtime mode
    real_time_factor: 1.0  # simulated seconds per wall-clock second (realtime mode)
    command_timeout: 0.1  # s of simulated time after which a command is stale (realtime mode)
    wrench_timeout: 0.0  # s of simulated time a platform/wrench is applied; 0 = until the next one
    timeout_policy: "zero"  # forces when the command is stale
    force_limit_policy: "clamp"  # a force beyond the platform's max_force
    hold_until_first_command: true  # keep the platform locked at its initial pose until the first valid command (realtime: simulated time runs; lockstep: it advances one held period at a time for a controller on simulation time)
    actuator_delay: 0.0  # s, transport delay of the leg force commands (whole physics steps)
    actuator_time_constant: 0.0  # s, first-order response of each leg's force to its command; 0 = at once
    actuator_rate_limit: 0.0  # N/s, fastest change of a leg's force; 0 = none
    actuator_min_force: []  # N per leg, the least force each actuator exerts; empty = no limit
    actuator_max_force: []  # N per leg, the greatest force each actuator exerts; empty = no limit
    joint_viscous_friction: 0.0  # N*s/m, viscous friction b l' in each leg's prismatic joint
    joint_coulomb_friction: 0.0  # N, Coulomb friction F_c tanh(l' / joint_coulomb_velocity) in each leg's prismatic joint
    joint_coulomb_velocity: 0.001  # m/s, the leg rate over which the Coulomb friction builds up
    sensor_seed: 0  # seed of the sensors' noise: a lockstep run with one seed is the same run again
    sensor_length_noise: 0.0  # m, standard deviation of the measured leg lengths
    sensor_length_bias: []  # m per leg, added to the measured leg lengths; empty = none
    sensor_length_quantum: 0.0  # m, resolution of the measured leg lengths; 0 = none
    sensor_rate_noise: 0.0  # m/s, standard deviation of the measured leg rates
    sensor_position_noise: 0.0  # m, standard deviation per axis of the measured position
    sensor_orientation_noise: 0.0  # rad, standard deviation per axis of the measured orientation's error
    sensor_velocity_noise: 0.0  # m/s, standard deviation per axis of the measured velocity
    sensor_angular_velocity_noise: 0.0  # rad/s, standard deviation per axis of the measured angular velocity
    sensor_delay: 0.0  # s, age of the measured state when it is published (whole physics steps)
    publish_clock: true  # publish /clock with the simulation time
    lockstep_resend_period: 0.2  # s of wall time: lockstep re-sends the state while no command arrives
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
    base_frame: "base"  # frame id of the base
    platform_frame: "platform"  # frame id of the platform
    viewer_rate: 20.0  # Hz of wall time: platform/markers and description/joint_states for RViz and Foxglove, while subscribed; 0 = off
    viewer_stream_rate: 100.0  # Hz of simulation time: the viewer/ topics (the state, the commands applied and, with controller computed_torque, the desired motion, for rerun_viz), while subscribed; 0 = off
