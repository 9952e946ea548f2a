"""haptic_master node: topics and rates, cue handling, parameter errors (one process per test)."""
from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from tov_shared_control.conversions import numpy_to_wrench_stamped
from tov_shared_control.nodes.haptic_master import HapticMasterNode

pytestmark = pytest.mark.ros


class Harness:
    """A private rclpy context with the node under test and a probe node in one executor."""

    def __init__(self, domain_id: int):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.probe = rclpy.create_node("probe", context=self.context)
        self.executor.add_node(self.probe)
        self.nodes = [self.probe]

    def add(self, node):
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def record(self, message_type, topic: str) -> list:
        received: list = []
        self.probe.create_subscription(message_type, topic, lambda m: received.append((time.monotonic(), m)), 50)
        return received

    def spin_for(self, seconds: float, every: Callable[[], None] | None = None, period: float = 0.01) -> None:
        end, next_call = time.monotonic() + seconds, 0.0
        while time.monotonic() < end:
            if every is not None and time.monotonic() >= next_call:
                every()
                next_call = time.monotonic() + period
            self.executor.spin_once(timeout_sec=0.002)

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.01)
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


def test_publishes_pose_twist_and_operator_wrench_at_rate(harness):
    node = harness.add(HapticMasterNode(context=harness.context))
    twists = harness.record(TwistStamped, "/master/twist")
    assert harness.spin_until(lambda: len(twists) > 0, timeout=10.0), "no /master/twist"
    start = len(twists)
    harness.spin_for(2.0)
    window = twists[start:]
    span = stamp_seconds(window[-1][1]) - stamp_seconds(window[0][1])
    assert span > 1.5 and (len(window) - 1) / span >= 250.0, f"{len(window)} twists in {span:.2f} s"
    # The pose and the operator wrench go out in the same tick as the twist.
    poses = harness.record(PoseStamped, "/master/pose")
    wrenches = harness.record(WrenchStamped, "/operator/wrench")
    assert harness.spin_until(lambda: len(poses) > 50 and len(wrenches) > 50, timeout=5.0)
    for _, message in (poses[-1], twists[-1], wrenches[-1]):
        assert message.header.frame_id == "master_base"
    # Passive operator, no cue: the device stays at the origin of master_base.
    pose = poses[-1][1].pose
    assert (pose.position.x, pose.position.y, pose.position.z) == (0.0, 0.0, 0.0)
    assert pose.orientation.w == 1.0
    # The model keeps up with the node clock: it has simulated (about) as long as it has run.
    elapsed = (node.get_clock().now().nanoseconds - node._clock_origin) * 1e-9
    assert elapsed - 0.05 <= node.master.time <= elapsed + 1e-9


def cue_message(node, force_x: float, frame: str = "master_base"):
    return numpy_to_wrench_stamped([force_x, 0, 0, 0, 0, 0], frame, node.get_clock().now().to_msg())


def twist_x(twists) -> float:
    return twists[-1][1].twist.linear.x


def test_fresh_cue_drives_the_master_and_stale_nan_or_foreign_cues_do_not(harness):
    node = harness.add(HapticMasterNode(context=harness.context))
    twists = harness.record(TwistStamped, "/master/twist")
    publisher = harness.probe.create_publisher(WrenchStamped, "/master/cue_wrench", 10)
    assert harness.spin_until(lambda: len(twists) > 0 and publisher.get_subscription_count() > 0, timeout=10.0)
    damping = node.params["damping_linear"]

    # A fresh cue of 1 N: steady velocity f / B = 0.2 m/s (time constant m / B = 0.1 s).
    harness.spin_for(0.6, every=lambda: publisher.publish(cue_message(node, 1.0)))
    assert twist_x(twists) == pytest.approx(1.0 / damping, rel=0.05)

    # NaN cues and cues in another frame count as no cue: the master coasts to rest.
    nan = cue_message(node, 0.0)
    nan.wrench.force.x = math.nan
    bad = iter([nan, cue_message(node, -1.0, frame="world")] * 1000)
    harness.spin_for(0.6, every=lambda: publisher.publish(next(bad)))
    assert abs(twist_x(twists)) < 0.01

    # One cue, then silence: ignored after cue_timeout (0.1 s), so at most 0.1 s of push.
    publisher.publish(cue_message(node, -1.0))
    harness.spin_for(0.15)
    peak = min(m.twist.linear.x for _, m in twists[-100:])
    assert -1.0 / damping * (1 - math.exp(-1.5)) <= peak < -0.05
    harness.spin_for(0.6)
    assert abs(twist_x(twists)) < 0.01


def test_goal_operator_pulls_towards_its_goal_and_reports_its_wrench(harness):
    node = harness.add(HapticMasterNode(context=harness.context, parameter_overrides=[
        Parameter("operator", value="goal"),
        Parameter("operator_goal", value=[0.03, -0.02, 0.0, 0.0, 0.0, 0.0, 1.0])]))
    poses = harness.record(PoseStamped, "/master/pose")
    wrenches = harness.record(WrenchStamped, "/operator/wrench")
    assert harness.spin_until(lambda: len(wrenches) > 0, timeout=10.0)
    first = wrenches[0][1].wrench.force
    assert first.x > 0.0 and first.y < 0.0
    harness.spin_until(lambda: node.master.time > 2.0, timeout=10.0)
    harness.spin_for(0.05)
    position = poses[-1][1].pose.position
    assert position.x == pytest.approx(0.03, abs=1e-3) and position.y == pytest.approx(-0.02, abs=1e-3)


def console_script(name: str) -> str:
    path = Path(sys.executable).parent / name
    assert path.is_file(), f"{name} is not installed next to {sys.executable}"
    return str(path)


@pytest.mark.parametrize("override, parameter", [("mass:=-1.0", "mass"), ("mass:=-1", "mass"),
                                                 ("operator:=lazy", "operator"),
                                                 ("workspace_upper:=[0.1,0.1]", "workspace_upper")])
def test_bad_parameter_exits_2_with_one_line(ros_domain, override, parameter):
    result = subprocess.run([console_script("haptic_master_sim"), "--ros-args", "-p", override],
                            capture_output=True, text=True, timeout=60, env=ros_domain.environment())
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and f"parameter {parameter}:" in lines[0], result.stderr


def test_operator_can_change_at_run_time_and_bad_values_are_refused(harness):
    node = harness.add(HapticMasterNode(context=harness.context))
    poses = harness.record(PoseStamped, "/master/pose")
    assert harness.spin_until(lambda: len(poses) > 0, timeout=10.0)
    refused = node.set_parameters([Parameter("operator_max_force", value=-1.0)])[0]
    assert not refused.successful and "operator_max_force" in refused.reason
    refused = node.set_parameters([Parameter("mass", value=2.0)])[0]
    assert not refused.successful  # the device model is fixed at start-up
    accepted = node.set_parameters([Parameter("operator_goal", value=[0.0, 0.04, 0.0, 0.0, 0.0, 0.0, 1.0]),
                                    Parameter("operator", value="goal")])
    assert all(result.successful for result in accepted)
    start = node.master.time
    harness.spin_until(lambda: node.master.time > start + 2.0, timeout=10.0)
    harness.spin_for(0.05)
    assert poses[-1][1].pose.position.y == pytest.approx(0.04, abs=1e-3)


def test_a_script_set_at_run_time_starts_when_it_is_set(harness):
    node = harness.add(HapticMasterNode(context=harness.context))
    poses = harness.record(PoseStamped, "/master/pose")
    assert harness.spin_until(lambda: node.master.time > 0.5, timeout=10.0)
    set_at = node.master.time
    script = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0,
              1.0, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0]  # 5 cm up in the script's first second
    assert all(r.successful for r in node.set_parameters([Parameter("script_waypoints", value=script),
                                                          Parameter("operator", value="none")]))
    harness.spin_until(lambda: node.master.time > set_at + 0.5, timeout=10.0)
    reference, _ = node.operator.reference(node.master.time)
    assert reference[2, 3] == pytest.approx(0.05 * (node.master.time - set_at), abs=2e-3)
    harness.spin_until(lambda: node.master.time > set_at + 2.5, timeout=10.0)
    harness.spin_for(0.05)
    assert poses[-1][1].pose.position.z == pytest.approx(0.05, abs=1e-3)
