"""``tov_cue`` node (executable ``tov_cue_node``): TOV and its gradient at the current grasp,
rendered as the force cue on the haptic master (docs/design.md §2, §4).

Inputs: ``/slave/gripper_pose`` and ``/object/pose`` (PoseStamped, frame ``world``),
``/object/path`` (nav_msgs/Path, latched; its poses are the waypoints of an
:class:`~tov_shared_control.path.ObjectPath`) and ``/slave/joint_states`` (matched by name
to the URDF). A cycle runs when a ``/slave/gripper_pose`` arrives, paced to ``rate`` by the
poses' own stamps (:class:`~tov_shared_control.pacing.Pacer`: every pose when they come slower,
exactly ``rate`` cycles a second for any faster pose rate; by the stamps, so that a cue starved
of CPU sheds the poses it could not take instead of catching up with cycles back to back, and
a replay paces exactly as the recording did; an unstamped pose by its arrival), and on a
``rate`` timer when no cycle ran for :data:`LATE` periods (the gripper pose is silent: the cue
still ramps out). The cue is stamped with the stamp of the newest gripper pose the node
received (docs/design.md §7), so ``receive time − header.stamp`` of the cue is the latency
from the gripper pose to the force it causes. Each cycle:

    grasp   oTg = (rTo)⁻¹ · rTg                    (/object/pose, /slave/gripper_pose)
    result  = Cost.evaluate(oTg, q, gradient, warm_start=previous result)   (H by default)
    wrench  = CueShaper.update(∇H, rRg, dt)        (gains, frames, saturation, rate limit)

and publishes ``/master/cue_wrench`` (frame ``master_base``), ``/tov/cost`` (H),
``/diagnostics`` (1 Hz and on every state change; docs/design.md §4) and, at ``marker_rate``,
``/tov/markers`` (the path, translational manipulability ellipsoids of ``J_v J_vᵀ`` along the
gripper path, the cue arrow). The cost (:mod:`..costs.registry`) is rebuilt only when the path (or
``samples``) changes.

``cost`` chooses what is rendered (docs/design.md §9): ``tov`` (default, the paper's H), ``effort``
(the torque-level effort E of the object, ``object`` with ``object_mass``, moved along the path
in ``duration`` seconds, :mod:`..costs.effort`) or ``weighted`` (``H/H₀ + effort_weight·E/E₀``, the
normalisers taken at the first grasp evaluated on each path). Every kind is rendered the same
way (feasibility, joint limits, constraint, saturation); ``/tov/cost`` stays H, and the
diagnostics add ``cost``. E costs several times H per cycle: with ``effort`` or ``weighted`` a
cycle may overrun a 250 Hz ``rate`` (the overrun is skipped, not queued; see ``compute_ms``).

Faults never raise out of a callback. A message with non-finite numbers, a zero or
non-unit quaternion, a frame other than ``world``, an empty or degenerate path or a joint
state without the URDF's joints marks its topic as faulty (``invalid_input``, diagnostics
ERROR naming the topic and the problem) until a good message arrives on it. A gripper pose,
object pose or joint state older than ``stale_timeout`` is ``stale`` (WARN); its age is the
node clock minus its header stamp (so the node works with ``use_sim_time``), or minus its
arrival when the stamp is zero (a stamp that cannot be trusted). In both cases,
when no joint path exists along the path (IK failure, singular Jacobian, branch jump:
diagnostics ERROR with the reason), the cue ramps to zero within two cycles (:mod:`..teleop.cue`)
and H is unavailable: ``/tov/cost`` is not published (no fake number enters the logs) and
the diagnostics report ``H = inf``. A joint path that exists but leaves the joint limits
(``joint_limits``, WARN saying which joint leaves its limits where) is not a feasible grasp:
its H is published, but the cue renders ``limit_gain · ∇V``, the exact gradient of the path's
joint-limit violation ``V`` (:mod:`..costs.tov`), instead of ∇H, so that it points back to
feasibility and never deeper into infeasibility (docs/design.md §2). Near a singularity the
gradient is large but finite: the cue is saturated and rate-limited.

``guidance: false`` renders nothing in every state: one decision, before the shaper, replaces
whatever the cycle would render (∇H, ∇V, the suggestion's spring) by no gradient, so the
wrench is exactly zero from the start (switched off at run time, it ramps to zero within two
cycles, as every fault does); H and the diagnostics are still published.

Beyond the paper (both off by default). ``constraint: admissible`` renders, instead of ∇H,
its projection onto the object's admissible grasps (``object``: an object model file or a
packaged name, :mod:`..grasps.grasp_set`) plus a bounded pull back to the set (``pull_gain``,
``pull_limit``), so following the cue never leads away from the object; near a bound of the set
its push towards the bound is capped at ``boundary_gain`` times the clearance, so that the
master settles there instead of chattering across it. ``suggest: global``
searches the globally best admissible grasp in the background (:mod:`..grasps.suggestion`, spawned
worker processes, ``suggestion_workers``), again whenever the path changes, and once it is
known renders a bounded spring towards it (``suggestion_gain``, ``suggestion_limit``)
instead of the local cue; it is published on ``/tov/suggestion`` (PoseStamped, frame
``world``: the current object pose times the suggested grasp) and as the ``suggestion``
marker. Until then the local cue is rendered; diagnostics say which (``cue``).

Collision awareness (docs/design.md §10; off by default). ``obstacles`` (a scene file or a
packaged name such as ``shelf``) places obstacles in the world; ``cost: collision`` or
``cost: tov+collision`` (``H + collision_weight · C``) then makes the cue render the gradient of
that cost instead of ∇H (the same shaping, constraint and joint-limit handling), the global
suggestion minimises it, and the diagnostics add ``cost_name``, ``cost`` and
``min_clearance``. The markers show the obstacles and the closest points of the pair with the
smallest clearance along the post-grasp path (red when they penetrate).

Compute is timed (``compute_ms``); a cycle that overruns its period does not queue: poses that
arrive meanwhile only replace the stored one. The rate limit's ``dt`` is the time between the
samples the cycles were computed from: the stamps of their gripper poses, and one period on for
a timer cycle, so the cue is a function of its inputs, not of when this process got the CPU,
and a re-run on the recorded inputs reproduces it (:mod:`..session.rerun`). The hot
inputs are received raw and decoded from their CDR bytes (:mod:`.messaging`).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields
from typing import Any, Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, Vector3, WrenchStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64, Header
from visualization_msgs.msg import Marker, MarkerArray

from .. import contract
from ..teleop import cue
from ..costs.collision import DEFAULT_D_SAFE, CollisionResult, CollisionSettings, CollisionTerm
from ..contract import (COST, CUE_RATE_HZ, CUE_WRENCH, DIAGNOSTICS, DIAGNOSTICS_PERIOD_S, GRIPPER_POSE,
                        JOINT_STATES, LATEST, MARKER_RATE_HZ, MARKERS, MASTER_BASE, OBJECT_PATH, OBJECT_POSE,
                        SUGGESTION, WORLD)
from .conversions import (checked_quaternion, joint_state_to_q, matrix_to_pose, matrix_to_pose_stamped,
                          path_to_object_path, pose_stamped_to_matrix, time_to_nanoseconds)
from ..costs.registry import Cost, CostResult, CostSpec, term_names
from ..costs.effort import DEFAULT_DURATION, EffortSettings, dynamics_model
from ..errors import InputError
from ..grasps.grasp_set import ObjectModel
from ..geometry.lie import inverse, make_transform, quaternion_to_matrix
from ..costs.obstacles import ObstacleScene
from ..pacing import Pacer
from ..geometry.path import ObjectPath
from ..costs.redundant import tov_problem
from ..resources import DEFAULT_TIP, DEFAULT_URDF
from ..grasps.scene import TOP_GRASP_Q
from ..teleop.shaping import CONSTRAINTS, SOURCE_GRADIENT, SUGGEST, CueShaping
from ..grasps.suggestion import BackgroundSuggestion, SearchSetup
from .messaging import FloatsTemplate, StampedTemplate, decode_joint_state, decode_stamped, deserialize
from .qos import offered, profile
from .params import (ParameterError, ParameterSpec, Parameters, check_quaternion, check_urdf, load_robot,
                     run_node, urdf_file)

NODE_NAME = "tov_cue"
TIMED_INPUTS = (GRIPPER_POSE, OBJECT_POSE, JOINT_STATES)
PATH_MARKER_POINTS = 50
ELLIPSOID_COUNT = 5
ELLIPSOID_SCALE = 0.1  # marker metres per (m/s per rad/s) of ellipsoid semi-axis
ARROW_SCALE = 0.05  # marker metres per newton
SUGGESTION_MARKER_LENGTH = 0.08  # m, the approach arrow of the suggested grasp
SHUTDOWN_WAIT = 5.0  # s, longest wait for a running suggestion search at shutdown
COLLISION_COSTS = ("collision", "tov+collision")
OBSTACLE_MARKERS = {"box": Marker.CUBE, "sphere": Marker.SPHERE, "cylinder": Marker.CYLINDER}
LATE = 1.5  # the timer runs a cycle when none ran for this many periods

ERROR_STATES = {contract.INVALID_INPUT, "internal_error", "unreachable", "ik_failed", "branch_jump", "singular"}



DEFAULT_CUE = cue.CueSettings()
SHAPING = CueShaping()
SPECS = (
    ParameterSpec("urdf", DEFAULT_URDF, "robot URDF: a file or a packaged robot name",
                  read_only=True, check=check_urdf),
    ParameterSpec("tip_frame", DEFAULT_TIP, "gripper frame of the URDF", read_only=True),
    ParameterSpec("samples", 100, "samples N of the path integral (midpoint rule)", range=(10, 2000)),
    ParameterSpec("gradient", "exact", "gradient of H: exact, or the paper's eqs. 13-20",
                  choices=("exact", "paper")),
    ParameterSpec("gain_force", DEFAULT_CUE.gain_force, "K_f [N per unit of grad_v H]", range=(0.0, 100.0)),
    ParameterSpec("gain_torque", DEFAULT_CUE.gain_torque, "K_tau [N m per unit of grad_w H]", range=(0.0, 10.0)),
    ParameterSpec("max_force", DEFAULT_CUE.max_force, "cue force norm limit [N]", range=(0.01, 50.0)),
    ParameterSpec("max_torque", DEFAULT_CUE.max_torque, "cue torque norm limit [N m]", range=(0.001, 5.0)),
    ParameterSpec("max_force_rate", DEFAULT_CUE.max_force_rate, "cue force rate limit [N/s]", range=(0.1, 10000.0)),
    ParameterSpec("max_torque_rate", DEFAULT_CUE.max_torque_rate, "cue torque rate limit [N m/s]",
                  range=(0.01, 1000.0)),
    ParameterSpec("stale_timeout", 0.1, "inputs older than this are stale [s]", range=(0.005, 10.0)),
    ParameterSpec("master_base_rotation", [0.0, 0.0, 0.0, 1.0],
                  "orientation of master_base in world, quaternion x y z w", length=4,
                  check=check_quaternion),
    ParameterSpec("guidance", True, "render the cue (false: zero wrench in every state, H still published)"),
    ParameterSpec("limit_gain", cue.DEFAULT_LIMIT_GAIN, "cue gain on the gradient of the joint-limit violation of a "
                  "path that leaves the limits [units of grad H per rad^2]", range=(0.0, 1e6)),
    ParameterSpec("constraint", SHAPING.constraint, "none: the paper's cue; admissible: projected onto the "
                  "object's admissible grasps, with a pull back to them", choices=CONSTRAINTS),
    ParameterSpec("suggest", SHAPING.suggest, "off; global: a spring towards the best admissible grasp, searched "
                  "in the background", choices=SUGGEST, read_only=True),
    ParameterSpec("object", SHAPING.object, "object model for constraint, suggest and the effort cost: a file or "
                  "a packaged name", read_only=True),
    ParameterSpec("cost", "tov", "the cost whose gradient is rendered: tov (H, the paper's); effort (torque-level "
                  "effort E of the held object along the timed path); weighted (H/H0 + effort_weight E/E0, "
                  "normalised at the first grasp of each path); with obstacles: collision (C) or "
                  "tov+collision (H + collision_weight C)", choices=("tov", "effort", "weighted", *COLLISION_COSTS),
                  read_only=True),
    ParameterSpec("effort_weight", 1.0, "weighted cost: the weight of E/E0", range=(0.0, 1000.0), read_only=True),
    ParameterSpec("object_mass", 0.0, "effort cost: the object's mass [kg]; 0: the object model's",
                  range=(0.0, 100.0), read_only=True),
    ParameterSpec("duration", DEFAULT_DURATION, "effort cost: duration of the post-grasp motion [s]",
                  range=(0.1, 600.0), read_only=True),
    ParameterSpec("pull_gain", SHAPING.pull_gain, "pull back to the admissible set [units of grad H per m]",
                  range=(0.0, 10000.0)),
    ParameterSpec("pull_limit", SHAPING.pull_limit, "distance beyond which the pull stops growing [m]",
                  range=(0.001, 1.0)),
    ParameterSpec("boundary_gain", SHAPING.boundary_gain, "cap on the push towards a bound of the set, per unit "
                  "of clearance [units of grad H per m]; 0: the exact cone, which chatters at the bound",
                  range=(0.0, 10000.0)),
    ParameterSpec("suggestion_gain", SHAPING.suggestion_gain, "spring towards the suggestion [units of grad H "
                  "per m]", range=(0.0, 10000.0)),
    ParameterSpec("suggestion_limit", SHAPING.suggestion_limit, "distance beyond which the spring stops growing "
                  "[m]", range=(0.001, 1.0)),
    ParameterSpec("suggestion_workers", 1, "worker processes of the suggestion search", range=(1, 64),
                  read_only=True),
    ParameterSpec("obstacles", "", "obstacle scene: a file or a packaged name (shelf); empty: none",
                  read_only=True),
    ParameterSpec("collision_weight", 10.0, "w_c of tov+collision [units of H per unit of C]",
                  range=(0.0, 1e6), read_only=True),
    ParameterSpec("d_safe", DEFAULT_D_SAFE, "clearance below which a pair costs [m]", range=(0.001, 1.0),
                  read_only=True),
    ParameterSpec("rate", CUE_RATE_HZ, "cue cycle rate [Hz]", range=(10.0, 1000.0), read_only=True),
    ParameterSpec("marker_rate", MARKER_RATE_HZ, f"{MARKERS} rate [Hz]", range=(0.1, 30.0), read_only=True),
)
SHAPING_PARAMETERS = tuple(field.name for field in fields(CueShaping))
CUE_PARAMETERS = {"gain_force", "gain_torque", "max_force", "max_torque", "max_force_rate",
                  "max_torque_rate", "master_base_rotation"}


@dataclass
class _Input:
    """Latest good value of one topic, when it was taken (node-clock s: its stamp), and a pending fault."""

    value: Any = None
    received: float = -math.inf
    fault: str | None = None
    stamp: int | None = None  # header.stamp (ns) of the latest good message


@dataclass
class _Cycle:
    """What one cycle computed (for diagnostics and markers)."""

    state: str
    message: str
    result: CostResult | None
    output: cue.CueOutput
    compute_ms: float


class TOVCueNode(Node):
    """The ``tov_cue`` node (module docstring); ``parameter_overrides`` as for any rclpy node."""

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        self.params = Parameters(self, SPECS, on_change=self._parameters_changed)
        self.robot = load_robot(self.params["urdf"], self.params["tip_frame"])
        try:
            self.object_model = ObjectModel.load(self.params["object"])
        except InputError as error:
            raise ParameterError("object", str(error)) from None
        self.obstacles = self._obstacle_scene()
        self._cost_spec, self._cost_settings = self._cost_choice()
        self.suggestion = (BackgroundSuggestion(self.params["suggestion_workers"])
                           if self.params["suggest"] == "global" else None)
        self.shaping = self._cue_shaping()
        self._cue_source = SOURCE_GRADIENT
        self.shaper = cue.CueShaper(self._cue_settings())
        self._inputs = {topic: _Input() for topic in (GRIPPER_POSE, OBJECT_POSE, OBJECT_PATH, JOINT_STATES)}
        self._path: ObjectPath | None = None
        self._path_points: list[Point] = []  # the path's marker, built once per path
        self._cost: Cost | None = None
        self._previous: CostResult | None = None
        self._last_sample: int | None = None  # ns: the sample time of the last cycle, the shaper's dt
        self._last_cycle_wall: float | None = None  # monotonic (s): the timer's fallback on this machine
        self.last_cycle_ns: int | None = None
        """Node-clock time (ns) of the last cycle."""
        self.cycle_count = 0
        self._pacer = Pacer(1e9 / self.params["rate"])  # gripper poses to cycles, by their stamps (ns)
        self._cycle: _Cycle | None = None
        self._reported_state: str | None = None
        self._last_diagnostics = -math.inf
        self._window_start = self.get_clock().now().nanoseconds * 1e-9
        self._window_cycles = 0
        self._window_compute_max = 0.0

        self._wrench_message = StampedTemplate(WrenchStamped, MASTER_BASE, 6)
        self.wrench_publisher = self.create_publisher(WrenchStamped, CUE_WRENCH, offered(CUE_WRENCH))
        self._cost_message = FloatsTemplate(Float64, 1)
        self.cost_publisher = self.create_publisher(Float64, COST, offered(COST))
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, DIAGNOSTICS, offered(DIAGNOSTICS))
        self.marker_publisher = self.create_publisher(MarkerArray, MARKERS, offered(MARKERS))
        self._joint_index: tuple[tuple[str, ...], list[int] | None] = ((), None)
        latest = profile(LATEST)
        self.create_subscription(PoseStamped, GRIPPER_POSE, self._on_gripper_pose, latest, raw=True)
        self.create_subscription(PoseStamped, OBJECT_POSE, self._on_object_pose, latest, raw=True)
        self.create_subscription(Path, OBJECT_PATH, self._on_path, offered(OBJECT_PATH))
        self.create_subscription(JointState, JOINT_STATES, self._on_joint_states, latest, raw=True)
        self.create_timer(1.0 / self.params["rate"], self._on_timer)
        self.create_timer(1.0 / self.params["marker_rate"], self.publish_markers)
        self.suggestion_publisher = (self.create_publisher(PoseStamped, SUGGESTION, offered(SUGGESTION))
                                     if self.suggestion is not None else None)

    # -- parameters -------------------------------------------------------------------------
    def _cue_settings(self) -> cue.CueSettings:
        p = self.params
        rotation = quaternion_to_matrix(checked_quaternion(p["master_base_rotation"], "master_base_rotation"))
        return cue.CueSettings(gain_force=p["gain_force"], gain_torque=p["gain_torque"],
                               max_force=p["max_force"], max_torque=p["max_torque"],
                               max_force_rate=p["max_force_rate"], max_torque_rate=p["max_torque_rate"],
                               master_rotation=rotation)

    def _cue_shaping(self) -> CueShaping:
        return CueShaping(**{name: self.params[name] for name in SHAPING_PARAMETERS})

    def _obstacle_scene(self) -> ObstacleScene | None:
        """The ``obstacles`` scene, or ``None`` (docs/design.md §10)."""
        if not self.params["obstacles"]:
            return None
        try:
            return ObstacleScene.load(self.params["obstacles"])
        except InputError as error:
            raise ParameterError("obstacles", str(error)) from None

    def _cost_choice(self) -> tuple[CostSpec, dict[str, Any]]:
        """The cost spec and its settings, checked at start-up (docs/design.md §9, §10)."""
        p = self.params
        kind = p["cost"]
        if kind in COLLISION_COSTS:
            if self.obstacles is None:
                raise ParameterError("cost", f"{kind} needs obstacles (a scene file or a packaged name)")
            weights = {CollisionTerm.name: p["collision_weight"]} if kind == "tov+collision" else None
            return (CostSpec.parse(kind, weights, source="cost"),
                    {CollisionTerm.name: CollisionSettings(self.obstacles, p["d_safe"])})
        spec = CostSpec.parse(kind, {"tov": 1.0, "effort": p["effort_weight"]} if kind == "weighted" else None)
        if kind == "tov":
            return spec, {}
        try:
            payload = self.object_model.payload(p["object_mass"] or None)
        except InputError as error:
            raise ParameterError("object_mass", str(error)) from None
        settings = {"effort": EffortSettings(payload, p["duration"])}
        try:
            dynamics_model(self.robot)
        except InputError as error:  # a URDF without inertials or effort limits
            raise ParameterError("cost", str(error)) from None
        return spec, settings

    def _parameters_changed(self, changed: dict[str, Any]) -> None:
        if CUE_PARAMETERS & changed.keys():
            self.shaper.configure(self._cue_settings())
        if set(SHAPING_PARAMETERS) & changed.keys():
            self.shaping = self._cue_shaping()
        if "samples" in changed and self._path is not None:
            self._use_path(self._path)

    # -- inputs -----------------------------------------------------------------------------
    def _store(self, topic: str, convert: Callable[[], Any], stamp: int | None = None) -> None:
        entry = self._inputs[topic]
        try:
            value = convert()
        except ValueError as error:
            entry.fault = str(error)
            return
        # aged by its header stamp on the node's clock (use_sim_time works); now if unstamped
        received = stamp if stamp else self.get_clock().now().nanoseconds
        entry.value, entry.received, entry.fault, entry.stamp = value, received * 1e-9, None, stamp

    @staticmethod
    def _world_pose(message: PoseStamped, topic: str) -> np.ndarray:
        if message.header.frame_id != WORLD:
            raise ValueError(f"{topic}: frame_id {message.header.frame_id!r}, expected {WORLD!r}")
        return pose_stamped_to_matrix(message, topic)

    def _store_pose(self, topic: str, data: bytes) -> None:
        decoded = decode_stamped(data, 7, pose=True)
        if decoded is not None and decoded[1] == WORLD:
            stamp, _, (x, y, z, *quaternion) = decoded
            rotation = quaternion_to_matrix(np.array(quaternion) / math.sqrt(sum(v * v for v in quaternion)))
            self._store(topic, lambda: make_transform(rotation, np.array([x, y, z])), stamp)
        else:  # the message-object path says what is wrong
            message = deserialize(data, PoseStamped)
            self._store(topic, lambda: self._world_pose(message, topic), time_to_nanoseconds(message.header.stamp))

    def _on_gripper_pose(self, data: bytes) -> None:
        self._store_pose(GRIPPER_POSE, data)
        pose = self._inputs[GRIPPER_POSE]
        if pose.fault is None:
            sample = pose.stamp or self.get_clock().now().nanoseconds
            if self._pacer.take(sample):
                self._on_cycle(sample)

    # -- stepped from outside (session/rerun.py drives the node with no executor) ------------
    def take(self, topic: str, data: bytes, paced: bool = True) -> None:
        """Hand ``data`` (the CDR of a message on ``topic``, one of the inputs) to the callback that
        receives it; a gripper pose runs its paced cycle, or is only stored when not ``paced``."""
        if topic == GRIPPER_POSE and not paced:
            self._store_pose(GRIPPER_POSE, data)
        elif topic == OBJECT_PATH:
            self._on_path(deserialize(data, Path))
        else:
            {GRIPPER_POSE: self._on_gripper_pose, OBJECT_POSE: self._on_object_pose,
             JOINT_STATES: self._on_joint_states}[topic](data)

    def run_cycle(self, sample: int | None = None) -> None:
        """A cycle now, on the gripper pose of stamp ``sample`` (ns), or a timer cycle (None): one
        period after the previous cycle's sample (the clock's now for the first), so that its
        ``dt`` is the timer's period whenever this process gets the CPU."""
        if sample is None:
            last = self._last_sample
            sample = self.get_clock().now().nanoseconds if last is None else last + int(1e9 / self.params["rate"])
        self._on_cycle(sample)

    def _on_object_pose(self, data: bytes) -> None:
        self._store_pose(OBJECT_POSE, data)

    def _on_joint_states(self, data: bytes) -> None:
        decoded = decode_joint_state(data)
        index = None
        if decoded is not None:
            names, index = self._joint_index
            if decoded[1] != names:
                known = {name: k for k, name in enumerate(decoded[1])}
                index = [known[n] for n in self.robot.joint_names] if set(self.robot.joint_names) <= known.keys() \
                    else None
                self._joint_index = (decoded[1], index)
        if index is not None:
            position = decoded[2]
            self._store(JOINT_STATES, lambda: np.array([position[k] for k in index]), decoded[0])
        else:  # the message-object path says what is wrong
            message = deserialize(data, JointState)
            self._store(JOINT_STATES, lambda: joint_state_to_q(message, self.robot, JOINT_STATES),
                        time_to_nanoseconds(message.header.stamp))

    def _on_path(self, message: Path) -> None:
        def convert() -> ObjectPath:
            if message.header.frame_id != WORLD:
                raise ValueError(f"{OBJECT_PATH}: frame_id {message.header.frame_id!r}, expected {WORLD!r}")
            return path_to_object_path(message, OBJECT_PATH)

        self._store(OBJECT_PATH, convert, time_to_nanoseconds(message.header.stamp))
        entry = self._inputs[OBJECT_PATH]
        if entry.fault is not None:
            self._path = self._cost = self._previous = None
        elif self._path is None or not np.array_equal(entry.value.waypoint_poses(), self._path.waypoint_poses()):
            self._use_path(entry.value)

    def _use_path(self, path: ObjectPath) -> None:
        self._path = path
        self._path_points = [_point(p) for p in path.pose(np.linspace(0.0, 1.0, PATH_MARKER_POINTS))[:, :3, 3]]
        self._cost = Cost(self._cost_spec, tov_problem(self.robot, path, self.params["samples"]),  # n ≥ 6 joints
                          self._cost_settings)
        self._previous = None
        if self.suggestion is not None:
            q = self._inputs[JOINT_STATES].value
            seed = tuple(float(x) for x in (q if q is not None else TOP_GRASP_Q))
            self.suggestion.request(SearchSetup(str(urdf_file(self.params["urdf"])), self.params["tip_frame"],
                                                path, self.params["samples"], self.object_model, seed,
                                                cost=self._cost_spec.kind, cost_weights=self._search_weights(),
                                                cost_settings=tuple(self._cost_settings.items())))

    def _search_weights(self) -> tuple[tuple[str, float], ...]:
        """The weights of a combination of terms (weighted, a sum) for the suggestion search."""
        spec = self._cost_spec
        return () if spec.kind in term_names() else tuple(spec.weights.items())

    def destroy_node(self):
        if self.suggestion is not None:
            self.suggestion.cancel()
            self.suggestion.join(SHUTDOWN_WAIT)
        return super().destroy_node()

    # -- the cycle ----------------------------------------------------------------------------
    def _evaluate(self, now: float) -> tuple[np.ndarray | None, np.ndarray | None, str, str, CostResult | None]:
        """``(gradient, rRg, state, message, result)`` of this cycle."""
        for entry in self._inputs.values():
            if entry.fault is not None:
                return None, None, contract.INVALID_INPUT, entry.fault, None
        timeout = self.params["stale_timeout"]
        for topic in TIMED_INPUTS:
            age = now - self._inputs[topic].received
            if not math.isfinite(age):
                return None, None, contract.STALE, f"waiting for {topic}", None
            if age > timeout:
                return None, None, contract.STALE, f"no {topic} for {age:.3f} s (stale_timeout {timeout:g} s)", None
        if self._cost is None:
            return None, None, contract.STALE, f"waiting for {OBJECT_PATH}", None
        gripper = self._inputs[GRIPPER_POSE].value
        grasp = inverse(self._inputs[OBJECT_POSE].value) @ gripper
        try:
            result = self._cost.evaluate(grasp, self._inputs[JOINT_STATES].value,
                                            gradient=self.params["gradient"], warm_start=self._previous)
        except ValueError as error:
            self._previous = None
            return None, None, contract.INVALID_INPUT, str(error), None
        self._previous = result if math.isfinite(result.H) else None
        message = result.message or ("H = %.4g" % result.H)
        gradient = cue.descent_gradient(result, self.params["limit_gain"])
        return self._shaped_gradient(grasp, gradient), gripper[:3, :3], result.status, message, result

    def _shaped_gradient(self, grasp: np.ndarray, gradient: np.ndarray | None) -> np.ndarray | None:
        """What the cue renders (:meth:`..teleop.shaping.CueShaping.shape` with the current parameters)."""
        shaped, self._cue_source = self.shaping.shape(self.object_model, grasp, gradient, self._suggested_grasp())
        return shaped

    def _suggested_grasp(self) -> np.ndarray | None:
        latest = None if self.suggestion is None else self.suggestion.latest()
        return None if latest is None or latest.best is None else latest.best.grasp

    def _on_timer(self) -> None:
        last = self._last_cycle_wall
        if last is None or time.monotonic() - last >= LATE / self.params["rate"]:
            self.run_cycle()

    def _cue_stamp(self) -> int:
        """The stamp (ns) of the newest gripper pose received (docs/design.md §7), else the clock's now."""
        stamp = self._inputs[GRIPPER_POSE].stamp
        return self.get_clock().now().nanoseconds if stamp is None else stamp

    def _on_cycle(self, sample: int) -> None:
        """One cycle on the inputs of time ``sample`` (ns: the gripper pose's stamp, or a timer's:
        :meth:`run_cycle`); the shaper's ``dt`` is the time since the previous cycle's sample (0
        when time went back)."""
        start = time.perf_counter()
        now_ns = self.get_clock().now().nanoseconds  # the clock of the input stamps (sim time too)
        now = now_ns * 1e-9
        dt = 0.0 if self._last_sample is None else max(0.0, (sample - self._last_sample) * 1e-9)
        self._last_sample, self._last_cycle_wall = sample, time.monotonic()
        self.last_cycle_ns = now_ns
        self.cycle_count += 1
        try:
            gradient, rotation, state, message, result = self._evaluate(now)
        except Exception as error:  # a bug must not stop the ramp-out of the cue
            gradient, rotation, state, message, result = (
                None, None, "internal_error", f"{type(error).__name__}: {error}", None)
            self._previous = None
        if not self.params["guidance"]:  # the one place that decides: nothing is rendered, whatever the state
            gradient, message = None, f"guidance off ({message})"
            state = contract.GUIDANCE_OFF if state == contract.OK else state
        output = self.shaper.update(gradient, rotation, dt, state)
        compute_ms = 1e3 * (time.perf_counter() - start)
        self._cycle = _Cycle(output.state, message, result, output, compute_ms)
        wrench = output.wrench.tolist()
        if not all(map(math.isfinite, wrench)):  # the shaper's guarantee, checked where it leaves the node
            raise ValueError(f"cue wrench: non-finite value {wrench}")
        self.wrench_publisher.publish(self._wrench_message.fill(self._cue_stamp(), wrench))
        if result is not None and math.isfinite(result.H):
            self.cost_publisher.publish(self._cost_message.fill((result.H,)))
        self._window_cycles += 1
        self._window_compute_max = max(self._window_compute_max, compute_ms)
        if output.state != self._reported_state or now - self._last_diagnostics >= DIAGNOSTICS_PERIOD_S:
            self._publish_diagnostics(now, self.get_clock().now().to_msg())

    # -- diagnostics and markers ---------------------------------------------------------------
    def _publish_diagnostics(self, now: float, stamp) -> None:
        cycle = self._cycle
        result = cycle.result
        elapsed = now - self._window_start
        level = (DiagnosticStatus.OK if cycle.state == contract.OK
                 else DiagnosticStatus.ERROR if cycle.state in ERROR_STATES else DiagnosticStatus.WARN)
        values = {
            "state": cycle.state,
            "H": f"{result.H:.9g}" if result is not None else "inf",
            "a_min": f"{result.a_min:.9g}" if result is not None else "0",
            "joint_velocity_integral": f"{result.joint_velocity_integral:.9g}" if result is not None else "inf",
            "compute_ms": f"{cycle.compute_ms:.3f}",
            "compute_ms_max": f"{self._window_compute_max:.3f}",
            "rate_hz": f"{self._window_cycles / elapsed:.1f}" if elapsed > 0 else "0",
            "samples": str(self._cost.problem.samples if self._cost is not None else self.params["samples"]),
            "ik_ok": str(bool(result is not None and result.ik_ok)).lower(),
            "force_norm": f"{np.linalg.norm(cycle.output.wrench[:3]):.6g}",
            "torque_norm": f"{np.linalg.norm(cycle.output.wrench[3:]):.6g}",
            "saturated": str(cycle.output.saturated).lower(),
            "rate_limited": str(cycle.output.rate_limited).lower(),
        }
        if self.params["cost"] != "tov":
            values["cost_name"] = self.params["cost"]
            values["cost"] = f"{result.value:.9g}" if result is not None else "inf"
        if self.params["cost"] in COLLISION_COSTS:
            collision = _collision_figures(result)
            values["min_clearance"] = f"{collision.min_clearance:.6g}" if collision is not None else "inf"
        if self.params["constraint"] != "none" or self.suggestion is not None:
            values["cue"] = self._cue_source
        if self.suggestion is not None:
            values.update(self._suggestion_values())
        status = DiagnosticStatus(level=level, name=f"{NODE_NAME}: force cue", hardware_id=NODE_NAME,
                                  message=f"{cycle.state}: {cycle.message}",
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        self.diagnostics_publisher.publish(DiagnosticArray(status=[status], header=_header(stamp)))
        self._reported_state = cycle.state
        self._last_diagnostics = now
        self._window_start, self._window_cycles, self._window_compute_max = now, 0, 0.0

    def _suggestion_values(self) -> dict[str, str]:
        latest = self.suggestion.latest()
        if self.suggestion.error is not None:
            return {"suggestion": f"failed: {self.suggestion.error}"}
        if latest is None:
            return {"suggestion": "searching" if self._path is not None else "waiting for the path"}
        if latest.best is None:
            return {"suggestion": "none: no admissible grasp has a feasible joint path"}
        best = latest.best
        return {"suggestion": "ready", "suggestion_H": f"{best.H:.9g}", "suggestion_face": best.face,
                "suggestion_runners_up": str(len(latest.runners_up))}

    def publish_markers(self) -> None:
        """/tov/markers now (the node's marker timer)."""
        stamp = self.get_clock().now().to_msg()
        markers = [Marker(action=Marker.DELETEALL, header=_header(stamp))]
        if self._path is not None:
            markers.append(_marker(stamp, "path", 0, Marker.LINE_STRIP, (0.2, 0.6, 1.0, 1.0),
                                   scale=Vector3(x=0.005), points=self._path_points))
        cycle = self._cycle
        result = None if cycle is None else cycle.result
        if result is not None and result.joint_path.state is not None:
            state = result.joint_path.state
            for i, row in enumerate(np.linspace(0, len(state.q) - 1, ELLIPSOID_COUNT).round().astype(int)):
                markers.append(_ellipsoid(stamp, i, state.tip_pose[row], state.jacobian[row, :3, :]))
            gripper = self._inputs[GRIPPER_POSE].value
            force = self.shaper.settings.master_rotation @ cycle.output.wrench[:3]  # rRm f
            start = gripper[:3, 3]
            markers.append(_marker(stamp, "cue", 0, Marker.ARROW, (1.0, 0.3, 0.1, 1.0),
                                   scale=Vector3(x=0.008, y=0.016, z=0.02),
                                   points=[_point(start), _point(start + ARROW_SCALE * force)]))
        markers.extend(self._collision_markers(stamp, result))
        best = self._suggested_grasp()
        object_pose = self._inputs[OBJECT_POSE].value
        if best is not None and object_pose is not None:
            pose = object_pose @ best
            self.suggestion_publisher.publish(matrix_to_pose_stamped(pose, WORLD, stamp))
            tool = pose[:3, 3]
            markers.append(_marker(stamp, "suggestion", 0, Marker.ARROW, (0.9, 0.2, 0.9, 1.0),
                                   scale=Vector3(x=0.006, y=0.012, z=0.015),
                                   points=[_point(tool - SUGGESTION_MARKER_LENGTH * pose[:3, 2]), _point(tool)]))
        self.marker_publisher.publish(MarkerArray(markers=markers))

    def _collision_markers(self, stamp, result) -> list[Marker]:
        """The obstacles, and the closest points of the worst pair along the path (red: penetrating)."""
        markers = []
        for index, obstacle in enumerate(() if self.obstacles is None else self.obstacles.obstacles):
            size = obstacle.dimensions if obstacle.shape == "box" else (
                (2 * obstacle.dimensions[0],) * 3 if obstacle.shape == "sphere"
                else (2 * obstacle.dimensions[0], 2 * obstacle.dimensions[0], obstacle.dimensions[1]))
            markers.append(_marker(stamp, "obstacles", index, OBSTACLE_MARKERS[obstacle.shape], (0.6, 0.45, 0.3, 0.6),
                                   pose=matrix_to_pose(obstacle.pose),
                                   scale=Vector3(x=float(size[0]), y=float(size[1]), z=float(size[2]))))
        collision = _collision_figures(result)
        if collision is not None and collision.worst is not None:
            worst = collision.worst
            colour = (1.0, 0.0, 0.0, 1.0) if worst.distance <= 0 else (1.0, 0.6, 0.0, 1.0)
            points = [_point(worst.arm_point), _point(worst.obstacle_point)]
            markers.append(_marker(stamp, "closest_points", 0, Marker.LINE_LIST, colour, scale=Vector3(x=0.004),
                                   points=points))
            markers.append(_marker(stamp, "closest_points", 1, Marker.SPHERE_LIST, colour,
                                   scale=Vector3(x=0.015, y=0.015, z=0.015), points=points))
        return markers


def _collision_figures(result) -> CollisionResult | None:
    """The collision figures of a cycle's result (a cost with the collision term), else ``None``."""
    term = None if result is None else getattr(result, "terms", {}).get(CollisionTerm.name)
    return None if term is None else term.detail


def _header(stamp) -> Header:
    return Header(stamp=stamp, frame_id=WORLD)


def _point(p: np.ndarray) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _marker(stamp, namespace: str, index: int, kind: int, rgba, **fields) -> Marker:
    r, g, b, a = rgba
    return Marker(header=_header(stamp), ns=namespace, id=index, type=kind, action=Marker.ADD,
                  color=ColorRGBA(r=r, g=g, b=b, a=a), **fields)


def _ellipsoid(stamp, index: int, tip_pose: np.ndarray, linear_jacobian: np.ndarray) -> Marker:
    """SPHERE scaled to the translational velocity ellipsoid ``J_v J_vᵀ`` (gripper frame) at ``tip_pose``."""
    eigenvalues, axes = np.linalg.eigh(linear_jacobian @ linear_jacobian.T)
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    pose = np.eye(4)
    pose[:3, :3] = tip_pose[:3, :3] @ axes
    pose[:3, 3] = tip_pose[:3, 3]
    diameters = 2.0 * ELLIPSOID_SCALE * np.sqrt(np.clip(eigenvalues, 0.0, None))
    return _marker(stamp, "ellipsoids", index, Marker.SPHERE, (0.3, 0.9, 0.4, 0.4), pose=matrix_to_pose(pose),
                   scale=Vector3(x=float(diameters[0]), y=float(diameters[1]), z=float(diameters[2])))


def main(args=None) -> int:
    return run_node(TOVCueNode, args, "tov_cue_node", realtime_role=NODE_NAME)
