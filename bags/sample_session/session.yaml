path_provider:
  ros__parameters:
    path: t2
    scene: original
    pose_rate: 50.0
slave_arm:
  ros__parameters:
    urdf: viper_s850
    tip_frame: gripper
    initial_joint_positions:
    - -0.463648
    - -1.208687
    - 3.943448
    - 0.0
    - 0.406832
    - 2.677945
    rate: 500.0
    publish_rate: 250.0
    linear_scale: 1.0
    angular_scale: 1.0
    master_base_rotation:
    - 0.0
    - 0.0
    - 0.0
    - 1.0
    command_timeout: 0.1
    dls_damping: 0.01
    joint_limit_margin: 0.02
    velocity_scale: 0.5
    singularity_decelerate: 17.0
    singularity_hard_stop: 30.0
    drift_gain: 10.0
    max_drift: 0.05
    max_drift_angle: 0.5
    nullspace_gain: 0.0
tov_cue:
  ros__parameters:
    urdf: viper_s850
    tip_frame: gripper
    samples: 100
    gradient: exact
    gain_force: 0.5
    gain_torque: 0.05
    max_force: 3.0
    max_torque: 0.3
    max_force_rate: 30.0
    max_torque_rate: 3.0
    stale_timeout: 0.1
    master_base_rotation:
    - 0.0
    - 0.0
    - 0.0
    - 1.0
    guidance: true
    limit_gain: 1000.0
    rate: 250.0
    marker_rate: 5.0
haptic_master:
  ros__parameters:
    rate: 1000.0
    twist_rate: 500.0
    pose_rate: 100.0
    wrench_rate: 100.0
    cue_timeout: 0.1
    mass: 0.5
    inertia: 0.005
    damping_linear: 5.0
    damping_angular: 0.05
    workspace_lower:
    - -0.15
    - -0.15
    - -0.15
    workspace_upper:
    - 0.15
    - 0.15
    - 0.15
    max_angle: 1.2
    initial_pose:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 1.0
    script_waypoints:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 1.0
    operator_stiffness_linear: 100.0
    operator_stiffness_angular: 1.0
    operator_damping_linear: 10.0
    operator_damping_angular: 0.1
    operator_max_force: 5.0
    operator_max_torque: 0.5
    operator_noise: 0.0
    seed: 0
    operator: goal
    operator_goal:
    - 1.2029669077540106e-07
    - -0.014999864648769096
    - -0.0039999495587604295
    - 0.25881675139070387
    - -1.944677954910415e-07
    - 1.2720622265631974e-07
    - 0.9659264408843504
tov_session:
  ros__parameters:
    startup_timeout_s: 30.0
    hold_s: 2.0
    settle_speed: 0.002
    settle_angular_speed: 0.02
    settle_time_s: 2.0
    min_time_s: 10
    stop_timeout_s: 3.0
    kill_timeout_s: 2.0
    flush_period_s: 0.5
    robot: viper_s850
    goal_grasp:
    - 0.0
    - -0.015
    - 0.026
    - -0.96593
    - 0.0
    - 0.0
    - 0.25882
