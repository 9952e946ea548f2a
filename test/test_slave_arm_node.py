"""slave_arm node: the gripper moves as commanded, halts on stale commands, parameter errors."""
from __future__ import annotations

import subprocess

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.parameter import Parameter
from rclpy.time import Time
from sensor_msgs.msg import JointState
from floats import most_in_a_window
from test_haptic_master_node import Harness, console_script

from tov_shared_control.contract import GRIPPER_POSE, JOINT_STATES, MASTER_TWIST, SLAVE_STATUS
from tov_shared_control.nodes.conversions import numpy_to_twist_stamped, pose_stamped_to_matrix
from tov_shared_control.nodes.params import ParameterError
from tov_shared_control.nodes.slave_arm import SlaveArmNode
from tov_shared_control.grasps.scene import TOP_GRASP_Q

pytestmark = pytest.mark.ros
WAIT = 30.0  # s, bound of the waits for motion and halts: generous, a loaded machine is slow, not wrong


@pytest.fixture
def harness(ros_domain):
    h = Harness(ros_domain.domain_id)
    yield h
    h.close()


def latest_status(statuses) -> str:
    values = {kv.key: kv.value for kv in statuses[-1][1].status[0].values}
    return values["status"]


def stamp_ns(message) -> int:
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def test_twist_moves_the_gripper_that_way_and_a_stale_command_halts_it(harness, viper):
    # master_base turned 90° about z: master +x is world +y.
    node = harness.add(SlaveArmNode(context=harness.context, parameter_overrides=[
        Parameter("master_base_rotation", value=[0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)]),
        Parameter("linear_scale", value=2.0),
        Parameter("command_timeout", value=0.3)]))  # a loaded machine may stall the probe for > 0.1 s
    poses = harness.record(PoseStamped, GRIPPER_POSE)
    joints = harness.record(JointState, JOINT_STATES)
    statuses = harness.record(DiagnosticArray, SLAVE_STATUS)
    publisher = harness.probe.create_publisher(TwistStamped, MASTER_TWIST, 10)
    assert harness.spin_until(lambda: poses and joints and statuses and publisher.get_subscription_count() > 0,
                              timeout=10.0)
    assert latest_status(statuses) == "stale_command"  # nothing commanded yet
    assert joints[-1][1].name == viper.joint_names
    np.testing.assert_allclose(joints[-1][1].position, TOP_GRASP_Q)
    start = pose_stamped_to_matrix(poses[-1][1])
    np.testing.assert_allclose(start, viper.tip_pose(TOP_GRASP_Q), atol=1e-9)

    def command():  # stamped with the time of the reading, as a master does: the slave dates it so
        return numpy_to_twist_stamped([0.02, 0.0, 0.0, 0.0, 0.0, 0.0], "master_base", node.get_clock().now().to_msg())

    # The status comes from the device-loop thread: wait for it rather than for a fixed time.
    def moved_1_cm() -> bool:  # at 0.04 m/s
        return (latest_status(statuses) == "ok"
                and np.linalg.norm(pose_stamped_to_matrix(poses[-1][1])[:3, 3] - start[:3, 3]) > 0.01)

    assert harness.spin_until(moved_1_cm, timeout=WAIT, every=lambda: publisher.publish(command()))
    moved = pose_stamped_to_matrix(poses[-1][1])
    displacement = moved[:3, 3] - start[:3, 3]
    assert displacement @ np.array([0.0, 1.0, 0.0]) > 0.999 * np.linalg.norm(displacement)
    np.testing.assert_allclose(moved[:3, :3], start[:3, :3], atol=1e-4)  # Euler drift of the joint integration

    # No more commands: after command_timeout the arm stops where it is.
    assert harness.spin_until(lambda: latest_status(statuses) == "stale_command", timeout=WAIT)
    halt = stamp_ns(statuses[-1][1])  # the step that halted
    assert harness.spin_until(lambda: stamp_ns(poses[-1][1]) >= halt, timeout=WAIT)  # the pose published after it
    first = len(poses) - 1
    halted = pose_stamped_to_matrix(poses[first][1])
    assert harness.spin_until(lambda: len(poses) > first + 50, timeout=WAIT)  # 50 states on, not a time
    for _, pose in poses[first:]:
        np.testing.assert_array_equal(pose_stamped_to_matrix(pose), halted)
    assert np.all(np.array(joints[-1][1].velocity) == 0.0)
    np.testing.assert_allclose(viper.tip_pose(np.array(joints[-1][1].position)), halted, atol=1e-9)
    assert poses[-1][1].header.frame_id == "world"


def test_commands_in_a_wrong_frame_or_with_nan_are_dropped(harness):
    node = harness.add(SlaveArmNode(context=harness.context))
    poses = harness.record(PoseStamped, GRIPPER_POSE)
    publisher = harness.probe.create_publisher(TwistStamped, MASTER_TWIST, 10)
    assert harness.spin_until(lambda: poses and publisher.get_subscription_count() > 0, timeout=10.0)
    wrong_frame = numpy_to_twist_stamped([0.05, 0, 0, 0, 0, 0], "world", node.get_clock().now().to_msg())
    nan = numpy_to_twist_stamped([0.0, 0, 0, 0, 0, 0], "master_base", node.get_clock().now().to_msg())
    nan.twist.linear.y = float("nan")
    messages = iter([wrong_frame, nan] * 1000)
    harness.spin_for(0.4, every=lambda: publisher.publish(next(messages)))
    np.testing.assert_array_equal(node.arm.q, TOP_GRASP_Q)
    assert node.last_step.status.value == "stale_command"


def test_states_are_paced_to_the_publish_rate(harness):
    """The states come from every few steps of the faster device loop, paced to ``publish_rate``:
    stamped with their step's time, no window of them holds more than ``W · rate + 2``
    (pacing.Pacer's bound). How close to the rate a machine keeps them is the soak's to measure
    (``tov_bench --soak``): a rate needs a quiet machine."""
    node = harness.add(SlaveArmNode(context=harness.context))
    joints = harness.record(JointState, JOINT_STATES)
    poses = harness.record(PoseStamped, GRIPPER_POSE)
    assert harness.spin_until(lambda: len(joints) > 300 and len(poses) > 50, timeout=WAIT)
    stamps = np.array([stamp_ns(m) for _, m in joints])
    assert np.all(np.diff(stamps) > 0)
    period = 1e9 / node.params["publish_rate"]
    for periods in (1, 10, 100):
        assert most_in_a_window(stamps, round(periods * period)) <= periods + 2, periods


def test_bad_parameter_exits_2_with_one_line(ros_domain):
    result = subprocess.run([console_script("slave_arm_sim"), "--ros-args", "-p", "tip_frame:=nowhere"],
                            capture_output=True, text=True, timeout=60, env=ros_domain.environment())
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "parameter tip_frame:" in lines[0], result.stderr


@pytest.mark.parametrize("name, value", [
    ("rate", -1.0), ("urdf", "missing.urdf"), ("initial_joint_positions", [0.0, 0.0]),
    ("initial_joint_positions", [0.0, 0.0, 0.0, 0.0, 3.0, 0.0]), ("singularity_hard_stop", 5.0),
    ("master_base_rotation", [0.0, 0.0, 0.0, 3.0]), ("velocity_scale", 0.0)])
def test_bad_parameters_are_refused_naming_the_parameter(harness, name, value):
    with pytest.raises(ParameterError, match=f"^parameter {name}: "):
        SlaveArmNode(context=harness.context, parameter_overrides=[Parameter(name, value=value)])


def test_run_time_changes_are_validated_and_applied(harness):
    node = harness.add(SlaveArmNode(context=harness.context))
    refused = node.set_parameters([Parameter("singularity_decelerate", value=50.0)])[0]  # above hard_stop
    assert not refused.successful and "singularity" in refused.reason
    assert node.set_parameters([Parameter("linear_scale", value=3.0)])[0].successful
    assert node.arm.settings.linear_scale == 3.0


def test_the_arm_makes_up_the_motion_its_twists_stamp_intervals_carry(harness):
    """Twists sent every 10 ms but stamped 20 ms apart carry twice the motion their holding moves
    the arm by: the drift correction makes it up (the gripper ends where ``Σ Δt_k v_k`` says, not
    at half of it), and the status reports the deficit once it has been made up."""
    node = harness.add(SlaveArmNode(context=harness.context, parameter_overrides=[
        Parameter("command_timeout", value=0.3)]))  # a stalled probe would halt the arm, dropping the deficit
    poses = harness.record(PoseStamped, GRIPPER_POSE)
    statuses = harness.record(DiagnosticArray, SLAVE_STATUS)
    publisher = harness.probe.create_publisher(TwistStamped, MASTER_TWIST, 10)
    assert harness.spin_until(lambda: poses and publisher.get_subscription_count() > 0, timeout=10.0)
    start = pose_stamped_to_matrix(poses[-1][1])[:3, 3]
    origin = node.get_clock().now().nanoseconds
    sent: list[tuple[int, float]] = []  # (stamp ns, v_x)

    def command(speed: float, spacing_ns: int):
        def publish():
            stamp = sent[-1][0] + spacing_ns if sent else origin
            sent.append((stamp, speed))
            publisher.publish(numpy_to_twist_stamped([speed, 0.0, 0.0, 0.0, 0.0, 0.0], "master_base",
                                                     Time(nanoseconds=stamp).to_msg()))
        return publish

    # 30 twists of 20 ms at 0.02 m/s: 1.16 cm (a count, not a time: a loaded machine sends fewer a second)
    assert harness.spin_until(lambda: len(sent) >= 30, timeout=WAIT, every=command(0.02, 20_000_000))
    commanded = sum((b[0] - a[0]) * 1e-9 * b[1] for a, b in zip(sent, sent[1:]))
    assert commanded > 0.01

    def made_up() -> bool:  # the gripper where Σ Δt_k v_k says, and the status says the deficit is gone
        moved = pose_stamped_to_matrix(poses[-1][1])[:3, 3] - start
        drift = {kv.key: kv.value for kv in statuses[-1][1].status[0].values}["drift_m"]
        return abs(moved[0] - commanded) < 5e-4 and np.linalg.norm(moved[1:]) < 5e-4 and float(drift) < 1e-4

    hold = command(0.0, 10_000_000)
    assert harness.spin_until(made_up, timeout=WAIT, every=hold), (poses[-1][1].pose.position, commanded)
    count = len(poses)  # and it stays there: 50 states on
    assert harness.spin_until(lambda: len(poses) > count + 50, timeout=WAIT, every=hold)
    assert made_up(), (poses[-1][1].pose.position, commanded)
