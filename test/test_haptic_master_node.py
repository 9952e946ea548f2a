"""haptic_master node: topics and rates, cue handling, parameter errors (one process per test)."""
from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.time import Time

from floats import most_in_a_window
from tov_shared_control.contract import CUE_WRENCH, MASTER_POSE, MASTER_TWIST, OPERATOR_WRENCH
from tov_shared_control.nodes.conversions import numpy_to_wrench_stamped, pose_stamped_to_matrix
from tov_shared_control.teleop.master import pose_error
from tov_shared_control.nodes.haptic_master import MAX_CATCH_UP, HapticMasterNode
from tov_shared_control.nodes.params import ParameterError

pytestmark = pytest.mark.ros
WAIT = 30.0  # s, bound of every wait: generous, a loaded machine is slow, not wrong


class Harness:
    """A private rclpy context with the node under test and a probe node in one executor."""

    def __init__(self, domain_id: int):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.probe = rclpy.create_node("probe", context=self.context)
        self.executor.add_node(self.probe)
        self.nodes = [self.probe]
        self.subscriptions = {}

    def add(self, node):
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def record(self, message_type, topic: str) -> list:
        received: list = []
        self.subscriptions[topic] = self.probe.create_subscription(
            message_type, topic, lambda m: received.append((time.monotonic(), m)), 50)
        return received

    def stop_recording(self, topic: str) -> None:
        self.probe.destroy_subscription(self.subscriptions.pop(topic))

    def spin_for(self, seconds: float, every: Callable[[], None] | None = None, period: float = 0.01) -> None:
        end, next_call = time.monotonic() + seconds, 0.0
        while time.monotonic() < end:
            if every is not None and time.monotonic() >= next_call:
                every()
                next_call = time.monotonic() + period
            self.executor.spin_once(timeout_sec=0.002)

    def spin_until(self, condition: Callable[[], bool], timeout: float,
                   every: Callable[[], None] | None = None, period: float = 0.01) -> bool:
        end, next_call = time.monotonic() + timeout, 0.0
        while time.monotonic() < end:
            if condition():
                return True
            if every is not None and time.monotonic() >= next_call:
                every()
                next_call = time.monotonic() + period
            self.executor.spin_once(timeout_sec=0.002 if every is not None else 0.01)
        return condition()

    def close(self):
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def harness(ros_domain):
    h = Harness(ros_domain.domain_id)
    yield h
    h.close()


def stamp_seconds(message) -> float:
    return message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec


def stamps_ns(received: list) -> np.ndarray:
    return np.array([Time.from_msg(m.header.stamp).nanoseconds for _, m in received])


def pose_after(harness, poses: list, model_time: float, node) -> object:
    """The first pose stamped at or after ``model_time`` (s of the node's model), waited for."""
    target = node._clock_origin + int(model_time * 1e9)
    assert harness.spin_until(lambda: len(poses) and stamps_ns(poses[-1:])[0] >= target, timeout=WAIT)
    return next(m for _, m in poses if Time.from_msg(m.header.stamp).nanoseconds >= target)


def spin_model(harness, node, seconds: float, **every) -> None:
    """Spin until the master's model has run ``seconds`` more (not a wall time: a loaded machine is slow)."""
    end = node.master.time + seconds
    assert harness.spin_until(lambda: node.master.time >= end, timeout=WAIT, **every)


def test_streams_are_paced_from_the_device_loop(harness):
    """Pose, twist and operator wrench leave the 1 kHz loop at their own rates, stamped with the
    model time: whole model steps apart, strictly increasing, and no window of them holds more than
    ``W · rate + 2`` (pacing.Pacer's bound). How close to the rates a machine keeps them is the
    session benchmark's to measure: a rate needs a quiet machine."""
    node = harness.add(HapticMasterNode(context=harness.context))
    twists = harness.record(TwistStamped, MASTER_TWIST)
    poses = harness.record(PoseStamped, MASTER_POSE)
    wrenches = harness.record(WrenchStamped, OPERATOR_WRENCH)
    assert harness.spin_until(lambda: len(twists) > 300 and len(poses) > 30 and len(wrenches) > 30, timeout=WAIT)
    for _, message in (poses[-1], twists[-1], wrenches[-1]):
        assert message.header.frame_id == "master_base"
    # Passive operator, no cue: the device stays at the origin of master_base.
    pose = poses[-1][1].pose
    assert (pose.position.x, pose.position.y, pose.position.z) == (0.0, 0.0, 0.0)
    assert pose.orientation.w == 1.0
    # The model never runs ahead of the node clock, and it runs.
    elapsed = (node.get_clock().now().nanoseconds - node._clock_origin) * 1e-9
    assert 0.0 < node.master.time <= elapsed + 1e-9
    step = round(1e9 / node.params["rate"])
    for received, parameter in ((twists, "twist_rate"), (poses, "pose_rate"), (wrenches, "wrench_rate")):
        stamps = stamps_ns(received)
        gaps = np.diff(stamps)
        # whole model steps apart, unless a stall was let go (the clock origin then moves on)
        assert np.all(gaps > 0) and np.all((gaps % step == 0) | (gaps > MAX_CATCH_UP * 1e9)), parameter
        period = 1e9 / node.params[parameter]
        for periods in (1, 10):
            assert most_in_a_window(stamps, round(periods * period)) <= periods + 2, (parameter, periods)


def cue_message(node, force_x: float, frame: str = "master_base"):
    return numpy_to_wrench_stamped([force_x, 0, 0, 0, 0, 0], frame, node.get_clock().now().to_msg())


def twist_x(twists) -> float:
    return twists[-1][1].twist.linear.x


def test_fresh_cue_drives_the_master_and_stale_nan_or_foreign_cues_do_not(harness):
    timeout = 0.3  # longer than the default so that a loaded machine does not starve the push
    node = harness.add(HapticMasterNode(context=harness.context,
                                        parameter_overrides=[Parameter("cue_timeout", value=timeout)]))
    twists = harness.record(TwistStamped, MASTER_TWIST)
    publisher = harness.probe.create_publisher(WrenchStamped, CUE_WRENCH, 10)
    assert harness.spin_until(lambda: len(twists) > 0 and publisher.get_subscription_count() > 0, timeout=WAIT)
    steady = 0.5 / node.params["damping_linear"]  # f / B for a 0.5 N cue (time constant m / B = 0.1 s)

    # A fresh cue: the velocity rises to f / B and no further (ten time constants of the model).
    first = len(twists)
    spin_model(harness, node, 1.0, every=lambda: publisher.publish(cue_message(node, 0.5)))
    peak = max(m.twist.linear.x for _, m in twists[first:])
    assert steady * 0.95 <= peak <= steady * (1 + 1e-9)

    # NaN cues and cues in another frame count as no cue: the master coasts to rest.
    nan = cue_message(node, 0.0)
    nan.wrench.force.x = math.nan
    bad = iter([nan, cue_message(node, -1.0, frame="world")] * 1000)
    spin_model(harness, node, 1.0, every=lambda: publisher.publish(next(bad)))
    spin_model(harness, node, 0.01)  # a twist of the model time reached
    assert abs(twist_x(twists)) < 0.01 * steady

    # One cue, then silence: ignored after cue_timeout, so the push lasts at most that long.
    first = len(twists)
    publisher.publish(cue_message(node, -0.5))
    sent = node.get_clock().now().nanoseconds
    assert harness.spin_until(lambda: stamps_ns(twists[-1:])[0] > sent + (timeout + 0.2) * 1e9, timeout=WAIT)
    peak = min(m.twist.linear.x for _, m in twists[first:])
    # A late tick integrates the steps it missed under the cue it then holds, so the push can
    # outlast the timeout by the longest gap between two ticks.
    stamps = [Time.from_msg(m.header.stamp).nanoseconds * 1e-9 for _, m in twists[first:]]
    longest = timeout + max(np.diff(stamps), default=0.0)
    assert -steady * (1 - math.exp(-longest / 0.1)) * (1 + 1e-6) <= peak < -0.3 * steady
    spin_model(harness, node, 0.8)
    spin_model(harness, node, 0.01)
    assert abs(twist_x(twists)) < 0.02 * steady


def test_goal_operator_pulls_towards_its_goal_and_reports_its_wrench(harness):
    node = harness.add(HapticMasterNode(context=harness.context, parameter_overrides=[
        Parameter("operator", value="goal"),
        Parameter("operator_goal", value=[0.03, -0.02, 0.0, 0.0, 0.0, 0.0, 1.0])]))
    poses = harness.record(PoseStamped, MASTER_POSE)
    wrenches = harness.record(WrenchStamped, OPERATOR_WRENCH)
    assert harness.spin_until(lambda: len(wrenches) > 0, timeout=WAIT)
    first = wrenches[0][1].wrench.force
    assert first.x > 0.0 and first.y < 0.0
    position = pose_after(harness, poses, 2.0, node).pose.position
    assert position.x == pytest.approx(0.03, abs=1e-3) and position.y == pytest.approx(-0.02, abs=1e-3)


def console_script(name: str) -> str:
    path = Path(sys.executable).parent / name
    assert path.is_file(), f"{name} is not installed next to {sys.executable}"
    return str(path)


@pytest.mark.parametrize("override, parameter, says", [
    ("mass:=-1", "mass", ""), ("operator:=lazy", "operator", ""),
    # a file written before the streams had rates of their own
    ("publish_rate:=1000.0", "publish_rate", "not a parameter of haptic_master any more "
                                             "(replaced by twist_rate and pose_rate)")])
def test_bad_parameter_exits_2_with_one_line(ros_domain, override, parameter, says):
    result = subprocess.run([console_script("haptic_master_sim"), "--ros-args", "-p", override],
                            capture_output=True, text=True, timeout=60, env=ros_domain.environment())
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"parameter {parameter}: {says}" in lines[0], result.stderr


@pytest.mark.parametrize("name, value", [
    ("mass", -1.0), ("damping_angular", 0.0), ("workspace_upper", [0.1, 0.1]),
    ("workspace_upper", [0.1, 0.1, -0.2]), ("initial_pose", [0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]),
    ("operator_goal", [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0]), ("twist_rate", 2000.0),
    ("pose_rate", 1500.0), ("wrench_rate", 1001.0),
    ("script_waypoints", [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0] * 2),
    ("operator_stiffness_linear", 9000.0)])  # with mass 0.01 below: too stiff for the 1 ms step
def test_bad_parameters_are_refused_naming_the_parameter(harness, name, value):
    overrides = [Parameter(name, value=value), Parameter("operator", value="none")]
    if name == "operator_stiffness_linear":
        overrides.append(Parameter("mass", value=0.01))
    with pytest.raises(ParameterError, match=f"^parameter {name}: "):
        HapticMasterNode(context=harness.context, parameter_overrides=overrides)


def test_operator_can_change_at_run_time_and_bad_values_are_refused(harness):
    node = harness.add(HapticMasterNode(context=harness.context))
    poses = harness.record(PoseStamped, MASTER_POSE)
    assert harness.spin_until(lambda: len(poses) > 0, timeout=WAIT)
    refused = node.set_parameters([Parameter("operator_max_force", value=-1.0)])[0]
    assert not refused.successful and "operator_max_force" in refused.reason
    refused = node.set_parameters([Parameter("mass", value=2.0)])[0]
    assert not refused.successful  # the device model is fixed at start-up
    accepted = node.set_parameters([Parameter("operator_goal", value=[0.0, 0.04, 0.0, 0.0, 0.0, 0.0, 1.0]),
                                    Parameter("operator", value="goal")])
    assert all(result.successful for result in accepted)
    assert pose_after(harness, poses, node.master.time + 2.0, node).pose.position.y == pytest.approx(0.04, abs=1e-3)


def test_a_script_set_at_run_time_starts_when_it_is_set(harness):
    node = harness.add(HapticMasterNode(context=harness.context))
    poses = harness.record(PoseStamped, MASTER_POSE)
    assert harness.spin_until(lambda: node.master.time > 0.5, timeout=WAIT)
    before = node.master.time
    script = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0,
              1.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0]  # 5 cm up in the script's first second
    assert all(r.successful for r in node.set_parameters([Parameter("script_waypoints", value=script),
                                                          Parameter("operator", value="none")]))
    # The device loop runs on while the parameters are set: the script starts at the model time
    # of the change, which is after `before` and before now.
    set_at = float(node.operator.times[0])
    assert before <= set_at <= node.master.time
    assert harness.spin_until(lambda: node.master.time > set_at + 0.5, timeout=WAIT)
    now = node.master.time
    reference, _ = node.operator.reference(now)
    assert reference[2, 3] == pytest.approx(0.05 * min(now - set_at, 1.0), abs=1e-9)
    assert pose_after(harness, poses, set_at + 2.5, node).pose.position.z == pytest.approx(0.05, abs=1e-3)


def test_twists_integrate_over_their_stamp_intervals_to_the_motion_made(harness):
    """Each twist is the mean velocity since the previous one and both are stamped with the model
    time: ``pose_k ⊖ pose_{k−1} = Δt_k · twist_k``. With the twist at half the model rate every
    twist spans two steps, where the model's last velocity would miss the accelerating goal
    operator's motion by about 1e-7 m per twist."""
    harness.add(HapticMasterNode(context=harness.context, parameter_overrides=[
        Parameter("rate", value=2000.0), Parameter("twist_rate", value=1000.0), Parameter("pose_rate", value=1000.0),
        Parameter("operator", value="goal"),
        Parameter("operator_goal", value=[0.04, -0.03, 0.02, 0.0, 0.0, 0.0, 1.0])]))
    poses, twists = {}, []
    harness.probe.create_subscription(PoseStamped, MASTER_POSE,
                                      lambda m: poses.__setitem__(Time.from_msg(m.header.stamp).nanoseconds, m), 5000)
    harness.probe.create_subscription(TwistStamped, MASTER_TWIST, twists.append, 5000)
    assert harness.spin_until(lambda: len(twists) > 600, timeout=WAIT), f"{len(twists)} twists"
    checked = matched = 0
    for previous, current in zip(twists, twists[1:]):
        t0, t1 = (Time.from_msg(m.header.stamp).nanoseconds for m in (previous, current))
        if t0 not in poses or t1 not in poses:
            continue
        before, after = (pose_stamped_to_matrix(poses[t], MASTER_POSE) for t in (t0, t1))
        expected = pose_error(after, before)
        twist = current.twist
        integrated = (t1 - t0) * 1e-9 * np.array([twist.linear.x, twist.linear.y, twist.linear.z,
                                                   twist.angular.x, twist.angular.y, twist.angular.z])
        checked += 1
        matched += bool(np.allclose(integrated, expected, rtol=0.0, atol=1e-10))
        assert (t1 - t0) % 500_000 == 0 or t1 - t0 > 50_000_000  # whole model steps, unless a stall was let go
    assert checked > 500 and matched >= 0.95 * checked, f"{matched} of {checked} intervals integrate to the motion"
