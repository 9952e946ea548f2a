"""The topic contract between the nodes, the session and the tools (docs/design.md §4, §7).

Every part of the system that publishes, subscribes to, records or reads a topic takes its
name from here, so that the contract is written once: a renamed topic is one edit. The module
is core (no rclpy, no message package): message types are named by their type strings
(``geometry_msgs/msg/PoseStamped``), which the bag code resolves itself and the nodes import as
classes; QoS profiles are plain data (:class:`Qos`) that ``nodes/qos.py`` turns into rclpy
profiles and the recorder compares with what publishers offer.

What it holds:

- the topic names (:data:`ROBOT_DESCRIPTION` … :data:`TF_STATIC`) and, per topic, a
  :class:`TopicSpec` in :data:`TOPICS`: message type, publishing node, frame, the QoS the
  publisher offers, nominal rate and the node parameter that sets it, and whether a session
  records it (the rows of the table of docs/design.md §4);
- :data:`RECORDED_TYPES` (what a session bag holds), :data:`DERIVED_TYPES` (the transform tree
  the session writes into the bag after the run) and :data:`LATCHED_TOPICS`;
- the frames :data:`WORLD` (the robot base), :data:`MASTER_BASE` and :data:`OBJECT`;
- the node names, which are also the ``hardware_id`` of each node's status on
  :data:`DIAGNOSTICS`;
- the cue's status words (the ``state`` key of its diagnostics; the joint-path words of
  :mod:`.geometry.ik` — ``unreachable``, ``ik_failed``, ``branch_jump``, ``singular``,
  ``joint_limits`` — are states too); the slave's words are :class:`.teleop.slave.SlaveStatus`;
- the nominal rates (docs/design.md §7), the defaults of the nodes' rate parameters: the device
  loops run fast inside their processes, and each stream between processes runs at the rate its
  consumer needs (:data:`STREAM_RATES` says which consumer).
"""
from __future__ import annotations

from dataclasses import dataclass

# -- frames --------------------------------------------------------------------------------------
WORLD = "world"              # the robot base: every pose on the slave side and the object path
MASTER_BASE = "master_base"  # the haptic device's base: master pose, twist and the cue wrench
OBJECT = "object"            # the object, child of WORLD in the transform tree

# -- node names (and hardware_id of their diagnostics) ------------------------------------------
HAPTIC_MASTER = "haptic_master"
SLAVE_ARM = "slave_arm"
PATH_PROVIDER = "path_provider"
TOV_CUE = "tov_cue"

# -- nominal rates (docs/design.md §7) -----------------------------------------------------------
# One publication costs about 130 µs of CPU in rclpy with Fast DDS and one reception about 140 µs,
# so the device loops stay inside their processes and each stream runs at what its consumer needs,
# as real drivers do. Every rate is a node parameter: real-time cores may run the streams faster.
MASTER_LOOP_RATE_HZ = 1000.0     # the master's device loop: model, cue, damping, walls, operator (internal)
MASTER_TWIST_RATE_HZ = 500.0     # /master/twist, the mean twist since the previous one: the slave's loop
MASTER_POSE_RATE_HZ = 100.0      # /master/pose: recording and display
OPERATOR_WRENCH_RATE_HZ = 100.0  # /operator/wrench: recording and display
SLAVE_LOOP_RATE_HZ = 500.0       # the slave's loop: guards, DLS step, drift correction (internal)
SLAVE_STATE_RATE_HZ = 250.0      # /slave/joint_states and /slave/gripper_pose (same stamp): the cue's cycle
CUE_RATE_HZ = 250.0              # the cue cycle, /master/cue_wrench and /tov/cost: the master's rendering
OBJECT_POSE_RATE_HZ = 50.0       # /object/pose: the cue
MARKER_RATE_HZ = 5.0             # /tov/markers: display
DIAGNOSTICS_PERIOD_S = 1.0       # /diagnostics, and on every change of state
OPERATOR_DECIDING = "operator_deciding"
"""Key of the master's /diagnostics ("true"/"false") that the session reads: a re-grasping operator
has yielded to the cue and not yet decided on a grasp, so a resting master is not the end."""

# -- the cue's status words (its diagnostics' ``state``) -----------------------------------------
OK = "ok"
STALE = "stale"
INVALID_INPUT = "invalid_input"
GUIDANCE_OFF = "guidance_off"
NO_GRADIENT = "no_gradient"


# -- QoS -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Qos:
    """A QoS profile in rosbag2's words (keep-last history); ``nodes/qos.py`` makes it rclpy's."""

    reliability: str = "reliable"  # reliable | best_effort
    durability: str = "volatile"   # volatile | transient_local
    depth: int = 10


RELIABLE = Qos()  # what rclpy's create_publisher(..., 10) offers: every stream of the contract
LATCHED = Qos(durability="transient_local", depth=1)  # late subscribers get the last message
LATEST = Qos(reliability="best_effort", depth=1)  # subscribers that want only the newest sample


# -- topics --------------------------------------------------------------------------------------
ROBOT_DESCRIPTION = "/robot_description"
OBJECT_PATH = "/object/path"
OBJECT_POSE = "/object/pose"
JOINT_STATES = "/slave/joint_states"
GRIPPER_POSE = "/slave/gripper_pose"
SLAVE_STATUS = "/slave/status"
MASTER_POSE = "/master/pose"
MASTER_TWIST = "/master/twist"
CUE_WRENCH = "/master/cue_wrench"
OPERATOR_WRENCH = "/operator/wrench"
COST = "/tov/cost"
DIAGNOSTICS = "/diagnostics"
MARKERS = "/tov/markers"
SUGGESTION = "/tov/suggestion"
TF = "/tf"
TF_STATIC = "/tf_static"
LEGACY_DIAGNOSTICS = "/tov/diagnostics"  # the cue's diagnostics in bags recorded before DIAGNOSTICS
CLOCK = "/clock"  # ROS time, published by tov_replay --clock
PARAMETER_EVENTS = "/parameter_events"  # every rclpy node's parameter changes (rcl_interfaces)
TELEOP = "/operator/teleop"  # a person's velocity command for the master's hand (Foxglove's Teleop panel)


@dataclass(frozen=True)
class TopicSpec:
    """One row of the contract (docs/design.md §4)."""

    type: str                    # message type string, e.g. geometry_msgs/msg/PoseStamped
    publisher: str               # the node that publishes it ("session": written into the bag)
    qos: Qos = RELIABLE          # what the publisher offers
    frame: str | None = None     # header.frame_id, where the message has one fixed frame
    rate_hz: float | None = None  # nominal rate (None: on change, latched or irregular)
    rate_parameter: str | None = None  # the publisher's parameter that sets the rate
    recorded: bool = True        # in every session bag as published
    derived: bool = False        # computed by the session from recorded topics after the run
    at_startup: bool = True      # a recorded topic that delivers before the session starts


TOPICS: dict[str, TopicSpec] = {
    ROBOT_DESCRIPTION: TopicSpec("std_msgs/msg/String", SLAVE_ARM, LATCHED),
    OBJECT_PATH: TopicSpec("nav_msgs/msg/Path", PATH_PROVIDER, LATCHED, WORLD),
    OBJECT_POSE: TopicSpec("geometry_msgs/msg/PoseStamped", PATH_PROVIDER, RELIABLE, WORLD,
                           OBJECT_POSE_RATE_HZ, "pose_rate"),
    JOINT_STATES: TopicSpec("sensor_msgs/msg/JointState", SLAVE_ARM, RELIABLE, None, SLAVE_STATE_RATE_HZ,
                            "publish_rate"),
    GRIPPER_POSE: TopicSpec("geometry_msgs/msg/PoseStamped", SLAVE_ARM, RELIABLE, WORLD, SLAVE_STATE_RATE_HZ,
                            "publish_rate"),
    SLAVE_STATUS: TopicSpec("diagnostic_msgs/msg/DiagnosticArray", SLAVE_ARM, recorded=False),
    MASTER_POSE: TopicSpec("geometry_msgs/msg/PoseStamped", HAPTIC_MASTER, RELIABLE, MASTER_BASE,
                           MASTER_POSE_RATE_HZ, "pose_rate"),
    MASTER_TWIST: TopicSpec("geometry_msgs/msg/TwistStamped", HAPTIC_MASTER, RELIABLE, MASTER_BASE,
                            MASTER_TWIST_RATE_HZ, "twist_rate"),
    CUE_WRENCH: TopicSpec("geometry_msgs/msg/WrenchStamped", TOV_CUE, RELIABLE, MASTER_BASE, CUE_RATE_HZ, "rate"),
    OPERATOR_WRENCH: TopicSpec("geometry_msgs/msg/WrenchStamped", HAPTIC_MASTER, RELIABLE, MASTER_BASE,
                               OPERATOR_WRENCH_RATE_HZ, "wrench_rate"),
    # Published only while a joint path exists for the current grasp: it may be silent at start-up.
    COST: TopicSpec("std_msgs/msg/Float64", TOV_CUE, RELIABLE, None, CUE_RATE_HZ, "rate", at_startup=False),
    # Every node publishes its status here; the session waits for the cue's (the last to report).
    DIAGNOSTICS: TopicSpec("diagnostic_msgs/msg/DiagnosticArray", TOV_CUE),
    MARKERS: TopicSpec("visualization_msgs/msg/MarkerArray", TOV_CUE, RELIABLE, None, MARKER_RATE_HZ,
                       "marker_rate"),
    SUGGESTION: TopicSpec("geometry_msgs/msg/PoseStamped", TOV_CUE, RELIABLE, WORLD, recorded=False),
    # tf2_msgs may have no Python package here: these go through rosbags' typestore.
    TF: TopicSpec("tf2_msgs/msg/TFMessage", "session", recorded=False, derived=True),
    TF_STATIC: TopicSpec("tf2_msgs/msg/TFMessage", "session", LATCHED, recorded=False, derived=True),
    # Best effort, depth 1: what rclpy's TimeSource subscribes with.
    CLOCK: TopicSpec("rosgraph_msgs/msg/Clock", "tov_replay", LATEST, recorded=False),
    # rclpy's own (reliable, depth 1000): the session's release and any change at run time, which
    # tov_replay --rerun-cue applies at their recorded times.
    PARAMETER_EVENTS: TopicSpec("rcl_interfaces/msg/ParameterEvent", "every node", Qos(depth=1000),
                                at_startup=False),
    # Published by the live server for a client of the Foxglove app (tov_session --foxglove,
    # tov_foxglove), read by haptic_master with operator teleop; recorded by sessions that use it.
    TELEOP: TopicSpec("geometry_msgs/msg/Twist", "foxglove", recorded=False),
}

RECORDED_TYPES: dict[str, str] = {name: spec.type for name, spec in TOPICS.items() if spec.recorded}
"""Every topic a session records, and its type."""
DERIVED_TYPES: dict[str, str] = {name: spec.type for name, spec in TOPICS.items() if spec.derived}
"""The transform tree the session derives from the recorded topics and writes into the bag."""
STARTUP_TOPICS: tuple[str, ...] = tuple(name for name, spec in TOPICS.items() if spec.recorded and spec.at_startup)
"""The recorded topics a session waits for before it starts."""
LATCHED_TOPICS = frozenset(name for name, spec in TOPICS.items() if spec.qos.durability == "transient_local")
DIAGNOSTICS_TOPICS = (DIAGNOSTICS, LEGACY_DIAGNOSTICS)
"""Where a bag holds the cue's diagnostics (hardware_id ``tov_cue``): the contract's topic and the old one."""
RATE_PARAMETERS: dict[str, tuple[str, str]] = {
    name: (spec.publisher, spec.rate_parameter) for name, spec in TOPICS.items()
    if spec.rate_parameter is not None and spec.recorded}
"""Recorded topic -> (node, parameter) of its nominal rate, read from a session's parameters."""
LEGACY_RATE_PARAMETERS: dict[tuple[str, str], str] = {
    (HAPTIC_MASTER, "twist_rate"): "publish_rate", (HAPTIC_MASTER, "pose_rate"): "publish_rate",
    (SLAVE_ARM, "publish_rate"): "rate"}
"""(node, rate parameter) -> the parameter that set that rate in sessions recorded before the streams
had rates of their own (the master's pose and twist went out at ``publish_rate``, the slave's
states at its loop ``rate``): how the nominal rates of an old bag are read."""
STREAM_RATES: tuple[tuple[str, float, str], ...] = (
    ("haptic_master device loop (model, cue, damping, walls, operator)", MASTER_LOOP_RATE_HZ, "internal"),
    (MASTER_TWIST + " (mean twist since the previous one)", MASTER_TWIST_RATE_HZ, "slave_arm's loop"),
    (f"{MASTER_POSE}, {OPERATOR_WRENCH}", MASTER_POSE_RATE_HZ, "recording, display"),
    ("slave_arm loop (guards, DLS step, drift correction)", SLAVE_LOOP_RATE_HZ, "internal"),
    (f"{GRIPPER_POSE}, {JOINT_STATES} (same stamp)", SLAVE_STATE_RATE_HZ, "tov_cue's cycle"),
    (f"tov_cue cycle, {CUE_WRENCH}, {COST}", CUE_RATE_HZ, "haptic_master's force rendering"),
    (OBJECT_POSE, OBJECT_POSE_RATE_HZ, "tov_cue"),
)
"""The rates table of docs/design.md §7: (what, nominal rate in Hz, its consumer)."""
