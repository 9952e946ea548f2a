"""``slave_arm_sim`` (node ``slave_arm``): the simulated velocity-controlled slave arm.

Every ``1/rate`` (500 Hz, its device loop inside the process) it integrates
:class:`~tov_shared_control.slave.SlaveArm` under the latest ``/master/twist`` (TwistStamped,
frame ``master_base``; eq. 23: the gripper twist in ``world`` is ``Λ · rRm ·`` master twist),
with every guard and the drift correction, and at ``publish_rate`` (250 Hz, the cue's cycle;
:mod:`..pacing`) publishes the state of that step, both with its stamp:

- ``/slave/joint_states`` (JointState, the URDF's joint names, positions and velocities),
- ``/slave/gripper_pose`` (PoseStamped, frame ``world``),
- ``/robot_description`` (String, reliable + transient-local, once): the URDF text, as
  ``robot_state_publisher`` offers it (Foxglove and RViz draw the robot from it),
- ``/slave/status`` (DiagnosticArray, at 10 Hz and on every change of status): the
  :class:`~tov_shared_control.slave.SlaveStatus` and why (stale command, singularity,
  joint limit, joint speed), the Jacobian condition number and the joint positions.

Redundant arm (more than 6 joints, docs/design.md §8): with ``nullspace_gain`` > 0 the node
also takes ``/object/path`` (latched) and, every ``NULLSPACE_PERIOD`` in a worker thread (so
the integration timer never waits for it), the null-space gradient ``∇_N H`` of the grasp it
holds (the gripper relative to the path's start pose, the path from the current
configuration; :class:`~tov_shared_control.redundant.NullSpaceObjective`, ``NULLSPACE_SAMPLES``
samples); the arm then moves its elbow down that gradient without moving the tool
(:mod:`~tov_shared_control.slave`). ``nullspace_gain = 0`` (the default) changes nothing.

A twist in another frame or with non-finite numbers is dropped (the arm halts when no valid
command arrived for ``command_timeout``). The step runs on the node's device loop
(:mod:`.device_loop`, real-time scheduling where allowed) and uses the node-clock time since
the last step, in steps of at most ``CATCH_UP_STEPS`` periods and for at most
``command_timeout`` (a starved loop catches up on the commanded motion); a twist is dated by
its arrival on the node's clock (:func:`command_from_twist` says why not by its stamp), and its
stamp interval to the previous twist moves the drift correction's reference
(``drift_gain``, :mod:`~tov_shared_control.slave`: motion the arm did not integrate is made up,
what a guard refused is not; ``/slave/status`` reports the deficit as ``drift_m``); the
hot messages are pre-built CDR (:mod:`.messaging`). ``/diagnostics``: the status at 1 Hz and
on every change (:mod:`.diagnostics`). Scaling, frames, limits and thresholds may change at run time;
the robot and its start configuration are fixed at start-up.
"""
from __future__ import annotations

import threading
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Path
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from ..contract import (GRIPPER_POSE, JOINT_STATES, MASTER_BASE, MASTER_TWIST, OBJECT_PATH, ROBOT_DESCRIPTION,
                        SLAVE_ARM, SLAVE_LOOP_RATE_HZ, SLAVE_STATE_RATE_HZ, SLAVE_STATUS, WORLD)
from .conversions import (checked_quaternion, nanoseconds_to_time, path_to_object_path, time_to_nanoseconds,
                          twist_stamped_to_numpy)
from ..geometry.lie import matrix_to_quaternion, quaternion_to_matrix
from ..pacing import Pacer
from ..costs.redundant import NullSpaceObjective, RedundantTOVProblem
from ..resources import DEFAULT_TIP, DEFAULT_URDF
from ..grasps.scene import TOP_GRASP_Q
from ..teleop.slave import SlaveArm, SlaveSettings, SlaveStatus, SlaveStep
from .device_loop import DeviceLoop
from .diagnostics import Diagnostics
from .messaging import JointStateTemplate, StampedTemplate, decode_stamped, deserialize
from .qos import deeper, offered
from .params import (ParameterError, ParameterSpec, Parameters, check_quaternion, check_urdf, load_robot,
                     named_problem, run_node, urdf_file)

NODE_NAME = SLAVE_ARM
STATUS_PERIOD = 0.1  # s
CATCH_UP_STEPS = 2  # a late tick integrates its gap in steps of at most this many periods
TWIST_QUEUE_DEPTH = 200  # twists kept while the process is not scheduled: 0.4 s at 500 Hz, > command_timeout
NULLSPACE_PERIOD = 0.05  # s between two null-space gradients (each takes milliseconds)
NULLSPACE_SAMPLES = 50
DEFAULTS = SlaveSettings()
LEVELS = {SlaveStatus.OK: DiagnosticStatus.OK, SlaveStatus.STALE_COMMAND: DiagnosticStatus.WARN,
          SlaveStatus.NEAR_SINGULARITY: DiagnosticStatus.WARN, SlaveStatus.VELOCITY_LIMITED: DiagnosticStatus.OK,
          SlaveStatus.JOINT_LIMIT: DiagnosticStatus.WARN, SlaveStatus.SINGULAR_STOP: DiagnosticStatus.ERROR}


SPECS = [
    ParameterSpec("urdf", DEFAULT_URDF, "robot: a URDF file or a packaged robot name", read_only=True,
                  check=check_urdf),
    ParameterSpec("tip_frame", DEFAULT_TIP, "tool frame the master commands", read_only=True),
    ParameterSpec("initial_joint_positions", [float(v) for v in TOP_GRASP_Q],
                  "start configuration (rad, URDF joint order)", read_only=True),
    ParameterSpec("rate", SLAVE_LOOP_RATE_HZ, "rate of the device loop: guards, DLS step, drift correction (Hz)",
                  range=(250.0, 2000.0), read_only=True),
    ParameterSpec("publish_rate", SLAVE_STATE_RATE_HZ, f"rate of {JOINT_STATES} and {GRIPPER_POSE} (Hz; at most rate)",
                  range=(10.0, 2000.0), read_only=True),
    ParameterSpec("linear_scale", DEFAULTS.linear_scale, "Λ, translation: gripper m/s per master m/s",
                  range=(1e-3, 100.0)),
    ParameterSpec("angular_scale", DEFAULTS.angular_scale, "Λ, rotation: gripper rad/s per master rad/s",
                  range=(1e-3, 100.0)),
    ParameterSpec("master_base_rotation", [0.0, 0.0, 0.0, 1.0],
                  "rRm: orientation of master_base in world (qx, qy, qz, qw)", length=4, check=check_quaternion),
    ParameterSpec("command_timeout", DEFAULTS.command_timeout, "halt when the last twist is older (s)",
                  range=(0.001, 10.0)),
    ParameterSpec("dls_damping", DEFAULTS.dls_damping, "damped least squares λ", range=(0.0, 1.0)),
    ParameterSpec("joint_limit_margin", DEFAULTS.joint_limit_margin, "stay this far inside the joint limits (rad)",
                  range=(0.0, 0.5)),
    ParameterSpec("velocity_scale", DEFAULTS.velocity_scale, "fraction of the URDF joint velocity limits",
                  range=(0.01, 1.0)),
    ParameterSpec("singularity_decelerate", DEFAULTS.singularity_decelerate,
                  "cond(J) above which motion towards a singularity slows down", range=(1.0, 1e4)),
    ParameterSpec("singularity_hard_stop", DEFAULTS.singularity_hard_stop,
                  "cond(J) at which motion towards a singularity stops", range=(1.0, 1e4)),
    ParameterSpec("drift_gain", DEFAULTS.drift_gain,
                  "drift correction K_d: the arm makes up motion it did not integrate (stalls, dropped twists) "
                  "at this rate (1/s; 0 = plain velocity coupling)", range=(0.0, 100.0)),
    ParameterSpec("max_drift", DEFAULTS.max_drift, "largest translation deficit the drift correction makes up (m)",
                  range=(1e-4, 1.0)),
    ParameterSpec("max_drift_angle", DEFAULTS.max_drift_angle,
                  "largest rotation deficit the drift correction makes up (rad)", range=(1e-4, 3.14)),
    ParameterSpec("nullspace_gain", DEFAULTS.nullspace_gain,
                  "redundant arm: gain k of the self-motion -k N grad_N H that lowers H of the grasp held "
                  "along /object/path without moving the tool (rad/s per unit; 0 = off)", range=(0.0, 100.0)),
]


def slave_settings(values: Mapping[str, Any]) -> SlaveSettings:
    return SlaveSettings(
        linear_scale=values["linear_scale"], angular_scale=values["angular_scale"],
        master_base_rotation=quaternion_to_matrix(checked_quaternion(values["master_base_rotation"])),
        command_timeout=values["command_timeout"], dls_damping=values["dls_damping"],
        joint_limit_margin=values["joint_limit_margin"], velocity_scale=values["velocity_scale"],
        singularity_decelerate=values["singularity_decelerate"],
        singularity_hard_stop=values["singularity_hard_stop"], nullspace_gain=values["nullspace_gain"],
        drift_gain=values["drift_gain"], max_drift=values["max_drift"], max_drift_angle=values["max_drift_angle"])


def _cross_check(values: Mapping[str, Any]) -> tuple[str, str] | None:
    if values.get("publish_rate", 0.0) > values["rate"]:  # the bridge has no publish_rate
        return "publish_rate", f"must not exceed rate ({values['rate']:g} Hz)"
    try:
        slave_settings(values)
    except ValueError as error:
        return named_problem(error)
    return None


class SlaveArmNode(Node):
    def __init__(self, context: Context | None = None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        self.params = Parameters(self, SPECS, on_change=self._on_change, cross_check=_cross_check)
        values = self.params.values()
        robot = load_robot(values["urdf"], values["tip_frame"])
        try:
            self.arm = SlaveArm(robot, values["initial_joint_positions"], slave_settings(values))
        except ValueError as error:
            raise ParameterError("initial_joint_positions", str(error).partition(": ")[2]) from None
        self.last_step: SlaveStep | None = None
        self._last_time: int | None = None  # node-clock ns of the last step
        self._last_status_time = 0
        self._lock = threading.Lock()  # the arm, shared by the device loop and the command callback
        self._joint_message = JointStateTemplate(JointState, robot.joint_names)
        self._pose_message = StampedTemplate(PoseStamped, WORLD, 7)
        self.joint_state_publisher = self.create_publisher(JointState, JOINT_STATES, offered(JOINT_STATES))
        self.pose_publisher = self.create_publisher(PoseStamped, GRIPPER_POSE, offered(GRIPPER_POSE))
        self.status_publisher = self.create_publisher(DiagnosticArray, SLAVE_STATUS, offered(SLAVE_STATUS))
        self.create_subscription(TwistStamped, MASTER_TWIST, self._on_twist, deeper(MASTER_TWIST, TWIST_QUEUE_DEPTH),
                                 raw=True)
        self._objective: NullSpaceObjective | None = None
        self._pending: Future | None = None
        self._worker: ThreadPoolExecutor | None = None
        if robot.nq > 6:
            self._worker = ThreadPoolExecutor(max_workers=1)
            self.create_subscription(Path, OBJECT_PATH, self._on_path, offered(OBJECT_PATH))
            self.create_timer(NULLSPACE_PERIOD, self._update_null_space)
        self.description_publisher = publish_robot_description(self, values["urdf"])
        self.diagnostics = Diagnostics(self, "arm", self._report)
        self._period = 1.0 / values["rate"]
        self._publishing = Pacer(1e9 / values["publish_rate"])  # node-clock ns
        self.loop = DeviceLoop(self, self._period, self._tick, NODE_NAME)
        self.loop.start()
        self.get_logger().info(f"{robot.nq}-joint arm, tip {values['tip_frame']!r}, {values['rate']:g} Hz loop, "
                               f"states at {values['publish_rate']:g} Hz; "
                               f"{self.loop.grant.describe() if self.loop.grant else 'real-time scheduling not known'}")

    def destroy_node(self):
        self.loop.stop()
        if self._worker is not None:
            self._worker.shutdown(wait=True, cancel_futures=True)
        return super().destroy_node()

    def _on_change(self, changed: dict[str, Any]) -> None:
        with self._lock:
            self.arm.configure(slave_settings(self.params.values()))

    def _on_path(self, message: Path) -> None:
        try:
            path = path_to_object_path(message, OBJECT_PATH)
        except ValueError as error:
            self.get_logger().warn(f"{OBJECT_PATH} ignored: {error}", throttle_duration_sec=1.0)
            return
        self._objective = NullSpaceObjective(RedundantTOVProblem(self.arm.robot, path, NULLSPACE_SAMPLES))

    def _update_null_space(self) -> None:
        """Hand the finished ∇_N H to the arm, then start the next one (at the current q)."""
        if self._pending is not None:
            if not self._pending.done():
                return
            gradient, self._pending = self._pending.result(), None
            with self._lock:
                self.arm.set_null_space_gradient(gradient if self.params["nullspace_gain"] > 0.0 else None)
        if self._objective is not None and self.params["nullspace_gain"] > 0.0:
            with self._lock:
                q = self.arm.q.copy()
            self._pending = self._worker.submit(self._objective.gradient, q)
        else:
            with self._lock:
                self.arm.set_null_space_gradient(None)

    def _on_twist(self, data: bytes) -> None:
        decoded = decode_stamped(data, 6)
        if decoded is not None and decoded[1] == MASTER_BASE:
            stamp, twist = decoded[0], decoded[2]
        else:  # the message-object path says what is wrong
            message = deserialize(data, TwistStamped)
            try:
                if message.header.frame_id != MASTER_BASE:
                    raise ValueError(f"frame {message.header.frame_id!r}, expected {MASTER_BASE!r}")
                twist = twist_stamped_to_numpy(message, "twist")
            except ValueError as error:
                self.get_logger().warn(f"{MASTER_TWIST} ignored: {error}", throttle_duration_sec=1.0)
                return
            stamp = time_to_nanoseconds(message.header.stamp)
        now = self.get_clock().now().nanoseconds * 1e-9
        with self._lock:
            self.arm.command(twist, now, stamp_seconds(stamp))

    def _tick(self, now: int) -> None:
        gap = self._period if self._last_time is None else max(1e-6, (now - self._last_time) * 1e-9)
        self._last_time = now
        with self._lock:
            # A stall is caught up in short steps, for at most command_timeout: an arm that had
            # run on time would have halted by then without a newer command.
            span = min(gap, self.arm.settings.command_timeout)
            step = self.arm.advance(now * 1e-9, span, CATCH_UP_STEPS * self._period)
            q, pose = self.arm.q.copy(), self.arm.tip_pose
        if self._publishing.take(now):
            self.joint_state_publisher.publish(self._joint_message.fill(now, q, step.joint_velocity))
            self.pose_publisher.publish(self._pose_message.fill(now, (*pose[:3, 3],
                                                                      *matrix_to_quaternion(pose[:3, :3]))))
        changed = self.last_step is None or step.status is not self.last_step.status
        if changed:
            if step.status is SlaveStatus.OK:
                self.get_logger().info("ok")
            else:
                self.get_logger().warn(f"{step.status.value}: {step.message}")
        self.last_step = step
        self.diagnostics.tick()
        self.diagnostics.changed(step.status.value)
        if changed or now - self._last_status_time >= STATUS_PERIOD * 1e9:
            self._last_status_time = now
            with self._lock:
                drift = self.arm.drift[0]
            self.status_publisher.publish(status_array(self.arm, step, nanoseconds_to_time(now), q,
                                                       {"realtime": self._realtime(), "drift_m": f"{drift:.5f}"}))

    def _report(self) -> tuple[int, str, dict[str, str]]:
        with self._lock:  # from the device loop and the executor's diagnostics timer
            return arm_report(self.arm, self.last_step)

    def _realtime(self) -> str:
        grant = self.loop.grant
        if grant is None:
            return "unknown"
        return f"SCHED_FIFO {grant.priority}" if grant.granted else f"normal priority ({grant.reason})"




def command_from_twist(node: Node, arm: SlaveArm, message: TwistStamped) -> str | None:
    """Hand ``/master/twist`` to the arm as its command, dated by its arrival on the node's ROS
    clock (so ``command_timeout`` holds with ``use_sim_time``); why not, if refused.

    Not by its stamp: a velocity command is followed from when it arrives, and dating it by
    its stamp halts the arm whenever delivery takes longer than ``command_timeout`` (on the
    loaded 2-core machine it stopped the arm for a whole trial)."""
    try:
        if message.header.frame_id != MASTER_BASE:
            raise ValueError(f"frame {message.header.frame_id!r}, expected {MASTER_BASE!r}")
        arm.command(twist_stamped_to_numpy(message, "twist"), node.get_clock().now().nanoseconds * 1e-9,
                    stamp_seconds(time_to_nanoseconds(message.header.stamp)))
    except ValueError as error:
        return str(error)
    return None


def stamp_seconds(stamp_ns: int) -> float | None:
    """A twist's stamp for the drift correction (s), or None for a zero stamp, which cannot be trusted."""
    return stamp_ns * 1e-9 if stamp_ns > 0 else None


def arm_report(arm: SlaveArm | None, step: SlaveStep | None) -> tuple[int, str, dict[str, str]]:
    """``/diagnostics`` of the slave: the step's status and why, cond(J), the drift correction's deficit."""
    if arm is None or step is None:
        return DiagnosticStatus.WARN, "no step yet", {}
    return LEVELS[step.status], f"{step.status.value}: {step.message}", {
        "status": step.status.value, "condition_number": f"{step.condition:.3f}", "robot": arm.robot.model.name,
        "drift_m": f"{arm.drift[0]:.5f}"}


def status_array(arm: SlaveArm, step: SlaveStep, stamp, q=None, extra: dict[str, str] | None = None) -> DiagnosticArray:
    """``/slave/status``: the step's status and why, cond(J), ``extra`` values and the joint
    positions (``q``, by default the arm's)."""
    values = [KeyValue(key="status", value=step.status.value),
              KeyValue(key="condition_number", value=f"{step.condition:.3f}")]
    values += [KeyValue(key=key, value=value) for key, value in (extra or {}).items()]
    values += [KeyValue(key=name, value=f"{angle:.6f}")
               for name, angle in zip(arm.robot.joint_names, arm.q if q is None else q)]
    status = DiagnosticStatus(level=LEVELS[step.status], name=NODE_NAME, message=step.message,
                              hardware_id=arm.robot.model.name, values=values)
    message = DiagnosticArray(status=[status])
    message.header.stamp = stamp
    return message


def publish_robot_description(node: Node, urdf: str):
    """Offer the URDF text of the ``urdf`` parameter on ``/robot_description`` (latched); the publisher."""
    publisher = node.create_publisher(String, ROBOT_DESCRIPTION, offered(ROBOT_DESCRIPTION))
    publisher.publish(String(data=urdf_file(urdf).read_text()))
    return publisher


def main(args: list[str] | None = None) -> int:
    return run_node(SlaveArmNode, args, realtime_role=NODE_NAME)


if __name__ == "__main__":
    raise SystemExit(main())
