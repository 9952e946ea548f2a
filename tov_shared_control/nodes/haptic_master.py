"""``haptic_master_sim`` (node ``haptic_master``): a simulated haptic master and its operator.

Its device loop (:mod:`.device_loop`) runs at ``rate`` (1 kHz), inside the process as a real
device's does: every cycle integrates :class:`~tov_shared_control.master.HapticMaster` (eq. 22)
with the operator and the latest cue, kept in step with the node clock (a late cycle runs as many
``1/rate`` steps as the clock advanced). The streams leave at what their consumers need
(docs/design.md §7, :mod:`..pacing`): ``/master/twist`` at ``twist_rate`` (500 Hz, the slave's
loop), ``/master/pose`` at ``pose_rate`` and ``/operator/wrench`` at ``wrench_rate`` (100 Hz,
recording and display), each stamped with the model time of its state. The twist is the mean
over the interval since the previous twist (:func:`~tov_shared_control.master.mean_twist`), so
the twists integrate to the motion made whatever the steps between them. Messages go out as
pre-built CDR (:mod:`.messaging`); the loop asks for real-time scheduling (priority order in
docs/design.md §7).

- subscribes ``/master/cue_wrench`` (WrenchStamped, frame ``master_base``): the cue ``f``.
  A cue received more than ``cue_timeout`` ago (on the node's ROS clock), a non-finite one or
  one in another frame gives ``f = 0``; and ``/operator/teleop`` (Twist, ``master_base``, m/s and
  rad/s): the command of the ``teleop`` operator (:class:`~tov_shared_control.master.TeleopOperator`),
  a person driving the hand from the Foxglove app;
- publishes ``/master/pose`` (PoseStamped), ``/master/twist`` (TwistStamped) and
  ``/operator/wrench`` (WrenchStamped, the simulated human ``τ_h``), all in ``master_base``,
  and ``/diagnostics`` (the operator, whether a cue is rendered and, as ``operator_deciding``,
  whether a re-grasping operator has yielded and not yet decided; :mod:`.diagnostics`).

The operator's goal (``operator_goal``) and script (``script_waypoints``) are displacements
of the master from its start pose, in ``master_base``: ``p = p₀ + Δp``, ``R = ΔR·R₀``. A
goal known as a grasp relative to the object has to be mapped to master coordinates by the
caller (the session does). Operator parameters and ``cue_timeout`` may change at run time
(a new script starts when it is set; goals stay relative to the start pose, so a session can
hold the operator with a zero goal and release it later); the device model is fixed at start-up.

Replacing this simulator with a real device driver (same topics, nothing else changes):

1. Name the node ``haptic_master`` and express everything in ``master_base`` (the device's
   base frame; ``world`` is reached through the nodes' ``master_base_rotation`` rRm).
2. Publish the end-effector pose on ``/master/pose`` (PoseStamped) and its velocity
   ``(v, ω)`` — ω in the base frame, not the body frame — on ``/master/twist`` (TwistStamped)
   at ≥ 250 Hz (500 Hz feeds the slave's loop; the mean velocity since the previous twist is
   best), stamped with the time of the reading; the slave halts after 0.1 s of silence.
3. Subscribe ``/master/cue_wrench`` (WrenchStamped) and render it as ``f`` in eq. 22 on top
   of the device's own gravity compensation and damping ``B_m``; drop cues older than
   ~0.1 s, non-finite or in another frame, and keep the device's own force limits.
4. Publish the measured operator wrench on ``/operator/wrench`` (zeros if the device cannot
   measure it): the session waits for it at start-up and records it; no control loop uses it.
5. Run the device loop at its own rate (≥ 1 kHz is usual); only the topics above at their
   rates are the contract (a twist at 500 Hz or more keeps the slave's 500 Hz loop fed).
"""
from __future__ import annotations

import math
import threading
from typing import Any, Mapping

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped, WrenchStamped
from rclpy.context import Context
from rclpy.node import Node

from ..contract import (CUE_WRENCH, HAPTIC_MASTER, MASTER_BASE, MASTER_LOOP_RATE_HZ, MASTER_POSE, MASTER_POSE_RATE_HZ,
                        MASTER_TWIST, MASTER_TWIST_RATE_HZ, OPERATOR_DECIDING, OPERATOR_WRENCH,
                        OPERATOR_WRENCH_RATE_HZ, TELEOP)
from .conversions import checked_quaternion, wrench_stamped_to_numpy
from ..geometry.lie import matrix_to_quaternion, quaternion_to_matrix
from ..grasps.grasp_set import ObjectModel
from ..teleop.master import (GoalOperator, HapticMaster, Impedance, MasterParameters, Operator,
                             PassiveOperator, ScriptedOperator, TeleopOperator, advance, displaced, mean_twist)
from .device_loop import DeviceLoop
from .diagnostics import OK, WARN, Diagnostics
from .messaging import StampedTemplate, decode_stamped, deserialize
from ..pacing import Pacer
from ..teleop.regrasp import GraspCoupling, RegraspOperator, RegraspSettings
from .params import ParameterSpec, Parameters, check_quaternion, named_problem, run_node
from .qos import offered

FRAME = MASTER_BASE
NODE_NAME = HAPTIC_MASTER
SCRIPT_STRIDE = 8  # t, Δx, Δy, Δz, Δqx, Δqy, Δqz, Δqw
MAX_CATCH_UP = 0.05  # s of simulated time run in one tick at most; beyond that the clock is let go
DEVICE = MasterParameters()
HAND = Impedance()
REGRASP = RegraspSettings()
TELEOP_DEFAULTS = TeleopOperator(np.eye(4))
REGRASP_DESCRIPTIONS = {  # the reasons are in tov_shared_control/teleop/regrasp.py
    "update_period": ("how often the operator re-aims (s)", (1e-4, 1.0)),
    "force_threshold": ("smallest cue force the operator notices (N)", (1e-6, 100.0)),
    "torque_threshold": ("smallest cue torque the operator notices (N·m)", (1e-6, 10.0)),
    "yield_time": ("time the intent takes to accept a steady cue (s)", (1e-3, 100.0)),
    "max_intent_speed": ("largest speed of the intent while yielding (m/s)", (1e-6, 10.0)),
    "max_intent_rate": ("largest rotation rate of the intent while yielding (rad/s)", (1e-6, 10.0)),
    "max_offset": ("farthest the aim may go from an admissible grasp (m, object-model grasp distance)",
                   (1e-6, 1.0)),
    "settle_distance": ("the aim moving less than this (m, object-model grasp distance) ...", (1e-6, 1.0)),
    "settle_time": ("... for this long is a decision: the operator commits (s)", (1e-3, 100.0)),
    "decision_time": ("the operator commits at the latest this long after it first yielded (s)", (1e-3, 1000.0)),
}


def _pose_problem(values: list[float]) -> str | None:
    problem = check_quaternion(values[3:7])
    return None if problem is None else f"quaternion: {problem}"


def _script_problem(values: list[float]) -> str | None:
    if len(values) == 0 or len(values) % SCRIPT_STRIDE:
        return f"expected groups of {SCRIPT_STRIDE} numbers (t, dx, dy, dz, qx, qy, qz, qw), got {len(values)}"
    for k in range(0, len(values), SCRIPT_STRIDE):
        problem = _pose_problem(values[k + 1:k + SCRIPT_STRIDE])
        if problem is not None:
            return f"waypoint {k // SCRIPT_STRIDE}: {problem}"
    return None


PACED_STREAMS = ("twist_rate", "pose_rate", "wrench_rate")  # paced from the device loop by the model time


def _positive_range(high: float) -> tuple[float, float]:
    return (1e-6, high)


SPECS = [
    ParameterSpec("operator", "passive", "simulated operator: passive (τ_h = 0), goal (impedance pull to "
                  "operator_goal), regrasp (the goal operator yielding to the cue onto an admissible grasp of "
                  "regrasp_object), none (scripted: tracks script_waypoints) or teleop (a person's twist on "
                  f"{TELEOP}, e.g. from the Foxglove app's Teleop panel)",
                  choices=("passive", "goal", "regrasp", "none", "teleop")),
    ParameterSpec("rate", MASTER_LOOP_RATE_HZ, "rate of the device loop and of the model's integration, inside "
                  "the process (Hz)", range=(250.0, 5000.0), read_only=True),
    ParameterSpec("twist_rate", MASTER_TWIST_RATE_HZ, f"rate of {MASTER_TWIST}, the mean twist since the previous "
                  "one (Hz; at most rate)", range=(10.0, 5000.0), read_only=True),
    ParameterSpec("pose_rate", MASTER_POSE_RATE_HZ, f"rate of {MASTER_POSE} (Hz; at most rate)",
                  range=(1.0, 5000.0), read_only=True),
    ParameterSpec("wrench_rate", OPERATOR_WRENCH_RATE_HZ, f"rate of {OPERATOR_WRENCH} (Hz; at most rate)",
                  range=(1.0, 5000.0), read_only=True),
    ParameterSpec("cue_timeout", 0.1, "a cue received longer ago than this is ignored (s)", range=(0.001, 10.0)),
    ParameterSpec("mass", DEVICE.mass, "device mass m (kg)", range=(0.01, 100.0), read_only=True),
    ParameterSpec("inertia", float(DEVICE.inertia), "device rotational inertia (kg·m², isotropic)",
                  range=(1e-4, 10.0), read_only=True),
    ParameterSpec("damping_linear", DEVICE.damping_linear, "rendered damping B_m, translation (N·s/m)",
                  range=_positive_range(1000.0), read_only=True),
    ParameterSpec("damping_angular", DEVICE.damping_angular, "rendered damping B_m, rotation (N·m·s/rad)",
                  range=_positive_range(100.0), read_only=True),
    ParameterSpec("workspace_lower", list(DEVICE.workspace_lower), "workspace box, lower corner (m, master_base)",
                  length=3, read_only=True),
    ParameterSpec("workspace_upper", list(DEVICE.workspace_upper), "workspace box, upper corner (m, master_base)",
                  length=3, read_only=True),
    ParameterSpec("max_angle", DEVICE.max_angle, "largest rotation from the master_base axes (rad)",
                  range=(0.01, 3.1), read_only=True),
    ParameterSpec("wall_width", DEVICE.wall_width, "depth of the virtual wall zone inside the box (m)",
                  range=_positive_range(0.1), read_only=True),
    ParameterSpec("wall_stiffness", DEVICE.wall_stiffness, "virtual wall stiffness (N/m)",
                  range=(1.0, 1e5), read_only=True),
    ParameterSpec("wall_damping", DEVICE.wall_damping, "virtual wall damping (N·s/m)",
                  range=_positive_range(1e3), read_only=True),
    ParameterSpec("initial_pose", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                  "start pose in master_base: x, y, z, qx, qy, qz, qw", length=7, read_only=True,
                  check=_pose_problem),
    ParameterSpec("operator_goal", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                  "goal operator: intended displacement from the start pose (dx, dy, dz, qx, qy, qz, qw; "
                  "master_base)", length=7, check=_pose_problem),
    ParameterSpec("script_waypoints", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                  "scripted operator: waypoints t, dx, dy, dz, qx, qy, qz, qw (s; displacement from the start "
                  "pose), times increasing", check=_script_problem),
    ParameterSpec("operator_stiffness_linear", HAND.stiffness_linear, "operator stiffness K_h (N/m)",
                  range=_positive_range(1e4)),
    ParameterSpec("operator_stiffness_angular", HAND.stiffness_angular, "operator stiffness K_h (N·m/rad)",
                  range=_positive_range(100.0)),
    ParameterSpec("operator_damping_linear", HAND.damping_linear, "operator damping D_h (N·s/m)",
                  range=(0.0, 1e3)),
    ParameterSpec("operator_damping_angular", HAND.damping_angular, "operator damping D_h (N·m·s/rad)",
                  range=(0.0, 10.0)),
    ParameterSpec("operator_max_force", HAND.max_force, "largest operator force (N)", range=_positive_range(100.0)),
    ParameterSpec("operator_max_torque", HAND.max_torque, "largest operator torque (N·m)",
                  range=_positive_range(10.0)),
    ParameterSpec("operator_noise", HAND.noise, "operator force noise, standard deviation (N)", range=(0.0, 10.0)),
    ParameterSpec("seed", 0, "seed of the operator noise", range=(0, 2**31 - 1), read_only=True),
    ParameterSpec("teleop_timeout", TELEOP_DEFAULTS.timeout, f"teleop operator: a {TELEOP} command counts this "
                  "long after it arrived (s)", range=(0.01, 10.0)),
    ParameterSpec("teleop_max_speed", TELEOP_DEFAULTS.max_speed, "teleop operator: largest commanded speed (m/s)",
                  range=(1e-4, 1.0)),
    ParameterSpec("teleop_max_rate", TELEOP_DEFAULTS.max_rate, "teleop operator: largest commanded rotation rate "
                  "(rad/s)", range=(1e-4, 10.0)),
    ParameterSpec("regrasp_object", "box", "regrasp operator: the object model (config/objects/<name>.yaml or a file)"),
    ParameterSpec("regrasp_start_grasp", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                  "regrasp operator: the grasp oTg (x, y, z, qx, qy, qz, qw) when the master is at its start pose",
                  length=7, check=_pose_problem),
    ParameterSpec("regrasp_frame_rotation", [0.0, 0.0, 0.0, 1.0],
                  "regrasp operator: master_base axes in the object frame, oRm = rRo(0)ᵀ rRm (x, y, z, w)",
                  length=4, check=check_quaternion),
    ParameterSpec("regrasp_linear_scale", 1.0, "regrasp operator: the slave's linear_scale Λ", range=(0.001, 100.0)),
    ParameterSpec("regrasp_angular_scale", 1.0, "regrasp operator: the slave's angular_scale Λ",
                  range=(0.001, 100.0)),
    *(ParameterSpec(f"regrasp_{name}", float(getattr(REGRASP, name)), f"regrasp operator: {text}", range=bounds)
      for name, (text, bounds) in REGRASP_DESCRIPTIONS.items()),
]


def _displaced(start: np.ndarray, displacement: list[float]) -> np.ndarray:
    """``(p₀ + Δp, ΔR·R₀)`` for a displacement ``(Δp, Δq)`` (quaternion x, y, z, w)."""
    return displaced(start, displacement[:3], quaternion_to_matrix(checked_quaternion(displacement[3:7])))


def device_parameters(values: Mapping[str, Any]) -> MasterParameters:
    return MasterParameters(
        mass=values["mass"], inertia=values["inertia"], damping_linear=values["damping_linear"],
        damping_angular=values["damping_angular"], workspace_lower=values["workspace_lower"],
        workspace_upper=values["workspace_upper"], max_angle=values["max_angle"],
        wall_width=values["wall_width"], wall_stiffness=values["wall_stiffness"],
        wall_damping=values["wall_damping"], dt=1.0 / values["rate"])


def make_master(values: Mapping[str, Any]) -> HapticMaster:
    return HapticMaster(device_parameters(values), _displaced(np.eye(4), values["initial_pose"]))


def make_operator(values: Mapping[str, Any], start: np.ndarray, time_origin: float = 0.0) -> Operator:
    """The operator of ``values``; a script's times count from ``time_origin`` (master time)."""
    impedance = Impedance(
        stiffness_linear=values["operator_stiffness_linear"], stiffness_angular=values["operator_stiffness_angular"],
        damping_linear=values["operator_damping_linear"], damping_angular=values["operator_damping_angular"],
        max_force=values["operator_max_force"], max_torque=values["operator_max_torque"],
        noise=values["operator_noise"])
    impedance.check_stable(device_parameters(values))
    if values["operator"] == "goal":
        return GoalOperator(_displaced(start, values["operator_goal"]), impedance, seed=values["seed"])
    if values["operator"] == "regrasp":
        grasp = values["regrasp_start_grasp"]
        coupling = GraspCoupling(_displaced(np.eye(4), grasp), start,
                                 quaternion_to_matrix(checked_quaternion(values["regrasp_frame_rotation"])),
                                 values["regrasp_linear_scale"], values["regrasp_angular_scale"])
        settings = RegraspSettings(**{name: values[f"regrasp_{name}"] for name in REGRASP_DESCRIPTIONS})
        return RegraspOperator(_displaced(start, values["operator_goal"]), _object_model(values["regrasp_object"]),
                               coupling, impedance, settings, seed=values["seed"])
    if values["operator"] == "teleop":
        return TeleopOperator(start, impedance, timeout=values["teleop_timeout"], max_speed=values["teleop_max_speed"],
                              max_rate=values["teleop_max_rate"], seed=values["seed"])
    if values["operator"] == "none":
        rows = np.asarray(values["script_waypoints"], dtype=float).reshape(-1, SCRIPT_STRIDE)
        poses = [_displaced(start, list(row[1:])) for row in rows]
        return ScriptedOperator(time_origin + rows[:, 0], poses, impedance, seed=values["seed"])
    return PassiveOperator()


def _object_model(name: str) -> ObjectModel:
    try:
        return ObjectModel.load(name)
    except (ValueError, OSError) as error:
        raise ValueError(f"regrasp_object: {error}") from None


def _cross_check(values: Mapping[str, Any]) -> tuple[str, str] | None:
    """Build the core objects; their ``ValueError`` names the parameter (``"name: problem"``)."""
    for name in PACED_STREAMS:
        if values[name] > values["rate"]:
            return name, f"must not exceed rate ({values['rate']:g} Hz)"
    try:
        make_operator(values, make_master(values).pose)
    except ValueError as error:
        return named_problem(error)
    return None


class HapticMasterNode(Node):
    def __init__(self, context: Context | None = None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        self.params = Parameters(self, SPECS, on_change=self._on_change, cross_check=_cross_check)
        values = self.params.values()
        self.master = make_master(values)
        self.start_pose = self.master.pose.copy()
        self.operator = make_operator(values, self.start_pose)
        self.human = np.zeros(6)
        self._dt = self.master.parameters.dt
        self._lock = threading.Lock()  # the operator and the cue, shared with the device loop
        self._cue = np.zeros(6)
        self._cue_received: int | None = None  # node-clock nanoseconds of the cue's arrival
        self._cue_state = "no cue"
        self._clock_origin: int | None = None
        self._last_twist: tuple[int, np.ndarray] | None = None  # stamp and pose of the last /master/twist
        self._pacers = {name: Pacer(1e9 / values[name]) for name in PACED_STREAMS}  # model-time stamps (ns)
        self._pose_message = StampedTemplate(PoseStamped, FRAME, 7)
        self._twist_message = StampedTemplate(TwistStamped, FRAME, 6)
        self._wrench_message = StampedTemplate(WrenchStamped, FRAME, 6)
        self.pose_publisher = self.create_publisher(PoseStamped, MASTER_POSE, offered(MASTER_POSE))
        self.twist_publisher = self.create_publisher(TwistStamped, MASTER_TWIST, offered(MASTER_TWIST))
        self.wrench_publisher = self.create_publisher(WrenchStamped, OPERATOR_WRENCH, offered(OPERATOR_WRENCH))
        self.create_subscription(WrenchStamped, CUE_WRENCH, self._on_cue, offered(CUE_WRENCH), raw=True)
        self.create_subscription(Twist, TELEOP, self._on_teleop, offered(TELEOP))
        self.diagnostics = Diagnostics(self, "device", self._report)
        self.loop = DeviceLoop(self, self._dt, self._tick, NODE_NAME)
        self.loop.start()
        self.get_logger().info(f"operator {values['operator']}, {values['rate']:g} Hz device loop; twist "
                               f"{values['twist_rate']:g} Hz, pose {values['pose_rate']:g} Hz, operator wrench "
                               f"{values['wrench_rate']:g} Hz; "
                               f"{self.loop.grant.describe() if self.loop.grant else 'real-time scheduling not known'}")

    def destroy_node(self):
        self.loop.stop()
        return super().destroy_node()

    def _on_change(self, changed: dict[str, Any]) -> None:
        if any(name.startswith(("operator", "regrasp", "teleop")) or name == "script_waypoints" for name in changed):
            with self._lock:
                values = self.params.values()
                # goals and scripts are displacements from the start pose; a person drives on from where the hand is
                start = self.master.pose if values["operator"] == "teleop" else self.start_pose
                self.operator = make_operator(values, start, self.master.time)
            self.get_logger().info(f"operator now {self.params['operator']}")

    def _on_cue(self, data: bytes) -> None:
        decoded = decode_stamped(data, 6)
        if decoded is not None and decoded[1] == FRAME:
            cue = np.array(decoded[2])
        else:  # the message-object path says what is wrong
            message = deserialize(data, WrenchStamped)
            try:
                if message.header.frame_id != FRAME:
                    raise ValueError(f"frame {message.header.frame_id!r}, expected {FRAME!r}")
                cue = wrench_stamped_to_numpy(message, "cue")
            except ValueError as error:
                with self._lock:
                    self._cue_received = None
                self.get_logger().warn(f"{CUE_WRENCH} ignored: {error}", throttle_duration_sec=1.0)
                return
        received = self.get_clock().now().nanoseconds
        with self._lock:
            self._cue, self._cue_received = cue, received

    def _on_teleop(self, message: Twist) -> None:
        """A person's twist: the command of a teleop operator (ignored by the others)."""
        twist = (message.linear.x, message.linear.y, message.linear.z,
                 message.angular.x, message.angular.y, message.angular.z)
        with self._lock:
            if not isinstance(self.operator, TeleopOperator):
                return
            try:
                self.operator.command(self.master.time, twist)
            except ValueError as error:
                self.get_logger().warn(f"{TELEOP} ignored: {error}", throttle_duration_sec=1.0)

    def current_cue(self, now: int) -> np.ndarray:
        """The cue ``f`` at node-clock time ``now`` (ns): zero when none is fresh."""
        fresh = self._cue_received is not None and now - self._cue_received <= self.params["cue_timeout"] * 1e9
        self._cue_state = "cue rendered" if fresh else "no fresh cue"
        return self._cue if fresh else np.zeros(6)

    @property
    def operator_deciding(self) -> bool:
        """The operator has yielded to the cue and not yet decided on a grasp (a re-grasping one)."""
        return bool(getattr(self.operator, "deciding", False))

    def _tick(self, now: int) -> None:
        if self._clock_origin is None:
            self._clock_origin = now
        behind = (now - self._clock_origin) * 1e-9 - self.master.time
        if behind > MAX_CATCH_UP:  # stalled (suspended, overloaded): do not replay the gap
            self._clock_origin += int((behind - MAX_CATCH_UP) * 1e9)
            behind = MAX_CATCH_UP
        steps = int(behind / self._dt + 1e-9)
        if steps == 0:
            return
        with self._lock:
            self.human = advance(self.master, self.operator, self.current_cue(now), steps)
            deciding = self.operator_deciding
        self.diagnostics.tick()
        self.diagnostics.changed((self._cue_state, deciding))  # no string built per device step
        # Stamped with the model time of the state (origin + simulated time): the time of the reading.
        stamp = self._clock_origin + int(round(self.master.time * 1e9))
        pose = self.master.pose
        if self._pacers["twist_rate"].take(stamp):
            twist = self.master.twist if self._last_twist is None else \
                mean_twist(self._last_twist[1], pose, (stamp - self._last_twist[0]) * 1e-9)
            self._last_twist = (stamp, pose.copy())
            _check_finite("twist", twist)
            self.twist_publisher.publish(self._twist_message.fill(stamp, twist))
        if self._pacers["pose_rate"].take(stamp):
            values = (*pose[:3, 3], *matrix_to_quaternion(pose[:3, :3]))
            _check_finite("pose", values)
            self.pose_publisher.publish(self._pose_message.fill(stamp, values))
        if self._pacers["wrench_rate"].take(stamp):
            self.wrench_publisher.publish(self._wrench_message.fill(stamp, self.human))

    def _report(self) -> tuple[int, str, dict[str, str]]:
        level = OK if self._cue_state == "cue rendered" else WARN
        return level, f"operator {self.params['operator']}, {self._cue_state}", {
            "operator": self.params["operator"], "cue": self._cue_state,
            "cue_force_n": f"{np.linalg.norm(self._cue[:3]):.4f}", "model_time_s": f"{self.master.time:.3f}",
            OPERATOR_DECIDING: "true" if self.operator_deciding else "false"}


def _check_finite(what: str, values) -> None:
    if not all(map(math.isfinite, values)):
        raise ValueError(f"master {what} is not finite: {list(values)}")


def main(args: list[str] | None = None) -> int:
    return run_node(HapticMasterNode, args, realtime_role=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
