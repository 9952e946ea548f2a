"""``slave_arm_bridge`` (node ``slave_arm``): a real velocity-controlled arm in place of the simulator.

Towards our nodes it is ``slave_arm_sim``: it takes ``/master/twist`` and publishes
``/slave/joint_states``, ``/slave/gripper_pose`` (forward kinematics of the measured joints,
with the measurement's stamp), ``/robot_description`` and ``/slave/status``. Towards the robot
it reads the robot's own ``sensor_msgs/JointState`` (``joint_states_topic``, default
``/joint_states``; names in any order, extra joints ignored) and, every ``1/rate``, sends

- ``output: ros2_control``: the joint velocities as ``std_msgs/Float64MultiArray`` to a
  forward velocity controller (``command_topic``, default
  ``/forward_velocity_controller/commands``), in the order of ``controller_joints`` (the
  controller's ``joints`` parameter; default the URDF's chain order);
- ``output: servo``: the gripper twist ``u = J(q) q̇`` as ``geometry_msgs/TwistStamped`` in the
  tool frame (``command_topic``, default ``/servo_node/delta_twist_cmds``) for MoveIt Servo.

``q̇`` is the simulator's: :class:`~tov_shared_control.slave.SlaveArm` observes the measured
configuration (:meth:`~tov_shared_control.slave.SlaveArm.observe`) and takes one step, so every
guard of the simulator applies (eq. 23 coupling, damped least squares, slow-down and stop near
singularities, joint speed limits, joint-limit margins, halt on a twist older than
``command_timeout``; the drift correction only if ``drift_gain`` is set, off by default here).
Besides, the command is zero while the joint states are older than
``joint_states_timeout``: judged from their header stamp against the node's clock (so it
works with ``use_sim_time``), or from their arrival time when the robot leaves the stamp at
zero (a stamp that cannot be trusted).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..contract import GRIPPER_POSE, JOINT_STATES, MASTER_TWIST, SLAVE_STATE_RATE_HZ, SLAVE_STATUS, WORLD
from .conversions import (joint_state_to_q, matrix_to_pose_stamped, nanoseconds_to_time, numpy_to_twist_stamped,
                          q_to_joint_state, time_to_nanoseconds)
from ..teleop.slave import SlaveArm, SlaveStatus
from .diagnostics import ERROR, Diagnostics
from .qos import deeper, offered
from .params import ParameterError, ParameterSpec, Parameters, load_robot, run_node
from .slave_arm import (NODE_NAME, SPECS as SIMULATOR_SPECS, STATUS_PERIOD, TWIST_QUEUE_DEPTH, _cross_check,
                        arm_report, command_from_twist, publish_robot_description, slave_settings, status_array)

OUTPUTS = ("ros2_control", "servo")
DEFAULT_COMMAND_TOPICS = {"ros2_control": "/forward_velocity_controller/commands",
                          "servo": "/servo_node/delta_twist_cmds"}
STALE_JOINT_STATES = "stale_joint_states"
# s: the longest step of the guards' prediction q + dt·q̇. The real arm moves itself: a stall is
# not caught up here, the next step starts from the measured joint states.
MAX_STEP = 0.02

SPECS = [spec for spec in SIMULATOR_SPECS
         if spec.name not in ("initial_joint_positions", "rate", "publish_rate", "drift_gain")] + [
    # One rate: every command cycle relays the measured state (the contract's 250 Hz by default).
    ParameterSpec("rate", SLAVE_STATE_RATE_HZ, f"command rate, and the rate of {JOINT_STATES} and {GRIPPER_POSE} "
                  "(Hz)", range=(10.0, 2000.0), read_only=True),
    # Off on a real arm: its deficit would include the robot controller's own tracking error and
    # an arm held by its driver (a protective stop) would lurch towards the master when released.
    ParameterSpec("drift_gain", 0.0, "drift correction K_d on the measured pose (1/s; 0 = off, the default on a "
                  "real arm: tune it with the robot's controller first)", range=(0.0, 100.0)),
    ParameterSpec("joint_states_topic", "/joint_states", "the robot's sensor_msgs/JointState", read_only=True),
    ParameterSpec("output", "ros2_control", "what to command: a forward velocity controller or MoveIt Servo",
                  choices=OUTPUTS, read_only=True),
    ParameterSpec("command_topic", "", "where the commands go (empty: the output's usual topic)", read_only=True),
    ParameterSpec("controller_joints", "", "joint order of the velocity controller, space or comma separated "
                  "(empty: the URDF chain order)", read_only=True),
    ParameterSpec("joint_states_timeout", 0.1, "zero command when the joint states are older (s)",
                  range=(0.001, 10.0)),
]


def controller_order(text: str, joint_names: list[str]) -> list[int]:
    """Indices into ``joint_names`` of the controller's joints (``text``: names, space/comma separated)."""
    names = [name for name in text.replace(",", " ").split() if name]
    if not names:
        return list(range(len(joint_names)))
    unknown = [name for name in names if name not in joint_names]
    if unknown or sorted(names) != sorted(joint_names):
        problem = f"unknown joint {unknown[0]!r}" if unknown else "must name each chain joint once"
        raise ParameterError("controller_joints", f"{problem} (chain joints: {' '.join(joint_names)})")
    return [joint_names.index(name) for name in names]


class SlaveArmBridgeNode(Node):
    def __init__(self, context: Context | None = None, **kwargs):
        super().__init__(NODE_NAME, context=context, **kwargs)
        self.params = Parameters(self, SPECS, on_change=self._on_change, cross_check=_cross_check)
        values = self.params.values()
        self.robot = load_robot(values["urdf"], values["tip_frame"])
        self.order = controller_order(values["controller_joints"], self.robot.joint_names)
        self.output = values["output"]
        self.tip_frame = values["tip_frame"]
        self.arm: SlaveArm | None = None  # made at the first joint state: the arm starts where it is
        self._measured: tuple[int, int] | None = None  # (stamp ns or 0, arrival ns) of the latest joint state
        self._last_time: int | None = None
        self._last_status: tuple[str, int] | None = None
        self.joint_state_publisher = self.create_publisher(JointState, JOINT_STATES, offered(JOINT_STATES))
        self.pose_publisher = self.create_publisher(PoseStamped, GRIPPER_POSE, offered(GRIPPER_POSE))
        self.status_publisher = self.create_publisher(DiagnosticArray, SLAVE_STATUS, offered(SLAVE_STATUS))
        self.description_publisher = publish_robot_description(self, values["urdf"])
        self._step = None
        self._stale: str | None = None  # why the command is zero, while the joint states are stale
        self.diagnostics = Diagnostics(self, "arm", self._report)
        topic = values["command_topic"] or DEFAULT_COMMAND_TOPICS[self.output]
        kind = Float64MultiArray if self.output == "ros2_control" else TwistStamped
        self.command_publisher = self.create_publisher(kind, topic, 10)
        self.joint_states_topic = values["joint_states_topic"]
        self.create_subscription(JointState, self.joint_states_topic, self._on_joint_states, 10)
        self.create_subscription(TwistStamped, MASTER_TWIST, self._on_twist, deeper(MASTER_TWIST, TWIST_QUEUE_DEPTH))
        self._period = 1.0 / values["rate"]
        self.create_timer(self._period, self._tick)
        self.get_logger().info(f"{self.robot.nq}-joint arm, joint states from {values['joint_states_topic']}, "
                               f"{self.output} commands on {topic} at {values['rate']:g} Hz")

    def _on_change(self, changed: dict[str, Any]) -> None:
        if self.arm is not None:
            self.arm.configure(slave_settings(self.params.values()))

    def _now(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_joint_states(self, message: JointState) -> None:
        try:
            q = joint_state_to_q(message, self.robot, self.joint_states_topic)
            if self.arm is None:
                self.arm = SlaveArm(self.robot, q, slave_settings(self.params.values()))
            else:
                self.arm.observe(q)
        except ValueError as error:
            self.get_logger().warn(f"joint states ignored: {error}", throttle_duration_sec=1.0)
            return
        self._measured = (time_to_nanoseconds(message.header.stamp), self._now())
        stamp = message.header.stamp
        self.joint_state_publisher.publish(q_to_joint_state(self.robot.joint_names, q, stamp))
        self.pose_publisher.publish(matrix_to_pose_stamped(self.arm.tip_pose, WORLD, stamp))

    def _on_twist(self, message: TwistStamped) -> None:
        if self.arm is None:
            return  # no joint state yet: the command would have no arm to act on
        problem = command_from_twist(self, self.arm, message)
        if problem is not None:
            self.get_logger().warn(f"{MASTER_TWIST} ignored: {problem}", throttle_duration_sec=1.0)

    def joint_states_age(self, now: int) -> float | None:
        """Age (s) of the latest joint state: by its stamp, by its arrival if unstamped; None if none."""
        if self._measured is None:
            return None
        stamp, arrival = self._measured
        return (now - (stamp if stamp > 0 else arrival)) * 1e-9

    def _tick(self) -> None:
        now = self._now()
        dt = self._period if self._last_time is None else min(MAX_STEP, max(1e-6, (now - self._last_time) * 1e-9))
        self._last_time = now
        self.diagnostics.tick()
        age = self.joint_states_age(now)
        timeout = self.params["joint_states_timeout"]
        if self.arm is None or age is None or age > timeout:
            why = "no joint states yet" if age is None else f"joint states {age:.3f} s old (timeout {timeout:g} s)"
            self._send(np.zeros(self.robot.nq), None)
            self._stale = f"zero command: {why}"
            self.diagnostics.changed(STALE_JOINT_STATES)
            if self._status_due(STALE_JOINT_STATES, f"zero command: {why}", False, now):
                array = DiagnosticArray(status=[DiagnosticStatus(
                    level=DiagnosticStatus.ERROR, name=NODE_NAME, message=f"zero command: {why}",
                    hardware_id=self.robot.model.name, values=[KeyValue(key="status", value=STALE_JOINT_STATES)])])
                array.header.stamp = nanoseconds_to_time(now)
                self.status_publisher.publish(array)
            return
        jacobian = self.arm.jacobian  # at the measured configuration (the step moves the prediction on)
        step = self._step = self.arm.step(now * 1e-9, dt)
        self._stale = None
        self.diagnostics.changed(step.status.value)
        self._send(step.joint_velocity, jacobian)
        if self._status_due(step.status.value, f"{step.status.value}: {step.message}", step.status is SlaveStatus.OK,
                            now):
            self.status_publisher.publish(status_array(self.arm, step, nanoseconds_to_time(now)))

    def _report(self) -> tuple[int, str, dict[str, str]]:
        if self._stale is not None:
            return ERROR, self._stale, {"status": STALE_JOINT_STATES}
        return arm_report(self.arm, self._step)

    def _status_due(self, status: str, message: str, ok: bool, now: int) -> bool:
        """Log a change of status; True when ``/slave/status`` is due (a change, or every STATUS_PERIOD)."""
        changed = self._last_status is None or self._last_status[0] != status
        if changed and ok:  # (rclpy wants one severity per logging call site)
            self.get_logger().info(message)
        elif changed:
            self.get_logger().warn(message)
        if changed or now - self._last_status[1] >= STATUS_PERIOD * 1e9:
            self._last_status = (status, now)
            return True
        return False

    def _send(self, joint_velocity: np.ndarray, jacobian: np.ndarray | None) -> None:
        if self.output == "ros2_control":
            self.command_publisher.publish(Float64MultiArray(data=[float(joint_velocity[i]) for i in self.order]))
            return
        twist = np.zeros(6) if jacobian is None else jacobian @ joint_velocity  # u = J q̇, tool frame
        self.command_publisher.publish(numpy_to_twist_stamped(twist, self.tip_frame,
                                                              nanoseconds_to_time(self._now())))


def main(args: list[str] | None = None) -> int:
    return run_node(SlaveArmBridgeNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
