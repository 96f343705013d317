# Defaults of the simulator node (ros2 run stewart_ros simulator --ros-args --params-file config/simulator.yaml).
# Meaning, units and choices: msg_docs/README.md, or --help.
simulator:
  ros__parameters:
    platform_file: ""  # platform YAML file; empty = the installed config/paper_platform.yaml
    initial_position: []  # m, platform origin in the base frame; empty = the platform's home
    initial_orientation: [0.0, 0.0, 0.0, 1.0]  # quaternion x, y, z, w
    mode: "realtime"  # realtime: paced by the wall clock; lockstep: one control_period per leg_forces message
    physics_step: 0.001  # s, fixed integration step
    integrator: "rk4"  # integration scheme
    control_period: 0.001  # s, simulated time advanced per command in lockstep
    publish_rate: 1000.0  # Hz, state publishing in realtime mode
    real_time_factor: 1.0  # simulated seconds per wall-clock second (realtime mode)
    command_timeout: 0.1  # s of simulated time after which a command is stale (realtime mode)
    timeout_policy: "zero"  # forces when the command is stale
    force_limit_policy: "clamp"  # a force beyond the platform's max_force
    hold_until_first_command: true  # realtime: keep the platform locked at its initial pose until the first valid command (simulated time runs)
    publish_clock: true  # publish /clock with the simulation time
    lockstep_resend_period: 0.2  # s of wall time: lockstep re-sends the state while no command arrives
    max_jacobian_condition: 500.0  # cond(J) above this is reported as near a singularity (WARN)
    base_frame: "base"  # frame id of the base
    platform_frame: "platform"  # frame id of the platform
