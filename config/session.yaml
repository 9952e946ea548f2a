# One shared-control session: the parameters of every node (ROS 2 params-file format, one
# section per node name) and of the orchestrator. `tov_session --config FILE` reads it; each
# node section also works alone: `<exe> --ros-args --params-file config/session.yaml`.

path_provider:
  ros__parameters:
    path: t2                  # a path YAML file or t1|t2|t3 of the scene
    scene: original           # original | paper | a scene YAML (tov_session --scene also starts the arm there)
    pose_rate: 50.0           # /object/pose [Hz], 10..1000 (5 per 0.1 s stale_timeout of tov_cue)

slave_arm:
  ros__parameters:
    urdf: viper_s850          # a URDF file or a packaged robot
    tip_frame: gripper
    initial_joint_positions: [-0.463648, -1.208687, 3.943448, 0.0, 0.406832, 2.677945]   # rad (scene.TOP_GRASP_Q)
    rate: 500.0               # Hz, 250..2000: the device loop (500 or more keeps the DLS steps small)
    publish_rate: 250.0       # Hz, 10..rate: /slave/joint_states and /slave/gripper_pose (tov_cue's cycle)
    linear_scale: 1.0         # Λ translation, 0.001..100
    angular_scale: 1.0        # Λ rotation, 0.001..100
    master_base_rotation: [0.0, 0.0, 0.0, 1.0]   # master_base in world, x y z w
    command_timeout: 0.1      # s, 0.001..10: halt when /master/twist is older
    dls_damping: 0.01         # damped least squares λ, 0..1
    joint_limit_margin: 0.02  # rad, 0..0.5
    velocity_scale: 0.5       # fraction of the URDF joint speed limits, 0.01..1
    singularity_decelerate: 17.0   # cond(J): slow down towards a singularity above, 1..1e4
    singularity_hard_stop: 30.0    # cond(J): stop towards a singularity at, 1..1e4
    drift_gain: 10.0          # 1/s, 0..100: make up motion a stall kept from the arm (0 = plain velocity coupling)
    max_drift: 0.05           # m, 1e-4..1: the largest translation deficit made up
    max_drift_angle: 0.5      # rad, 1e-4..3.14: the largest rotation deficit made up
    nullspace_gain: 0.0       # redundant arm: self-motion -k N grad_N H lowering H of the grasp held, 0..100 (0 = off)

haptic_master:
  ros__parameters:
    # operator: passive|goal|none (none = scripted: script_waypoints); left out, tov_session
    # uses its --operator option (default goal) and the node alone its default, passive.
    rate: 1000.0              # Hz, 250..5000: the device loop (model, cue, damping, walls, operator)
    twist_rate: 500.0         # Hz, 10..rate: /master/twist, the mean twist since the previous one (slave_arm's loop)
    pose_rate: 100.0          # Hz, 1..rate: /master/pose (recording, display)
    wrench_rate: 100.0        # Hz, 1..rate: /operator/wrench (recording, display; no loop uses it)
    cue_timeout: 0.1          # s, 0.001..10: older cues count as zero
    mass: 0.5                 # kg, 0.01..100
    inertia: 0.005            # kg m^2, 1e-4..10
    damping_linear: 5.0       # N s/m, >0..1000
    damping_angular: 0.05     # N m s/rad, >0..100
    workspace_lower: [-0.15, -0.15, -0.15]   # m, master_base
    workspace_upper: [0.15, 0.15, 0.15]
    max_angle: 1.2            # rad from the master_base axes, 0.01..3.1
    initial_pose: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]     # x y z qx qy qz qw in master_base
    # operator_goal: [dx, dy, dz, qx, qy, qz, qw]: displacement from the start pose (master_base);
    # left out, tov_session derives it from tov_session.goal_grasp (the grasp on the object).
    script_waypoints: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]   # t dx dy dz qx qy qz qw, repeated
    operator_stiffness_linear: 100.0   # N/m, >0..1e4 (and dt·sqrt(K/m) <= 0.5)
    operator_stiffness_angular: 1.0    # N m/rad, >0..100
    operator_damping_linear: 10.0      # N s/m, 0..1000
    operator_damping_angular: 0.1      # N m s/rad, 0..10
    operator_max_force: 5.0            # N, >0..100: bounded, above the cue's 3 N (the person decides)
    operator_max_torque: 0.5           # N m, >0..10: 5 N at 0.1 m, above the cue's 0.3 N m
    operator_noise: 0.0                # N (standard deviation), 0..10
    seed: 0

tov_cue:
  ros__parameters:
    urdf: viper_s850          # a URDF file or a packaged robot
    tip_frame: gripper
    samples: 100              # 10..2000
    gradient: exact           # exact|paper
    gain_force: 0.5           # N per unit of grad_v H, 0..100
    gain_torque: 0.05         # N m per unit of grad_w H, 0..10
    max_force: 3.0            # N, 0.01..50
    max_torque: 0.3           # N m, 0.001..5
    max_force_rate: 30.0      # N/s, 0.1..10000
    max_torque_rate: 3.0      # N m/s, 0.01..1000
    stale_timeout: 0.1        # s, 0.005..10
    master_base_rotation: [0.0, 0.0, 0.0, 1.0]   # master_base in world, x y z w
    guidance: true            # false: an exactly zero wrench in every state
    limit_gain: 1000.0        # cue on grad V (joint-limit violation) of a path leaving the limits, 0..1e6
    rate: 250.0               # Hz, 10..1000: cycles, /master/cue_wrench and /tov/cost (one per gripper pose at most)
    marker_rate: 5.0          # Hz, 0.1..30

tov_session:                  # the orchestrator (not a node); `--set tov_session.KEY=VALUE` works too
  ros__parameters:
    startup_timeout_s: 30.0     # every node up and every topic flowing within this, ...
    hold_s: 2.0                 # ... then the master is held still this long before the operator
                                # and the cue start (DDS matching between the nodes may lag)
    settle_speed: 0.002         # m/s: master at rest below this linear speed ...
    settle_angular_speed: 0.02  # rad/s: ... and this angular speed
    settle_time_s: 2.0          # at rest this long ends the session, ...
    min_time_s: 5.0             # ... but not before this
    stop_timeout_s: 3.0         # SIGINT to the nodes, SIGTERM after this, ...
    kill_timeout_s: 2.0         # ... SIGKILL after this
    flush_period_s: 0.5         # bag chunks reach the disk at least this often (≤ 1 s)
    robot: viper_s850           # robot for the summary's recomputation of the final grasp
    goal_grasp: [0.0, -0.015, 0.026, -0.96593, 0.0, 0.0, 0.25882]   # goal operator's intended oTg
                                # (x y z qx qy qz qw): the top grasp tilted 30° about x (tilt_x_+30)
