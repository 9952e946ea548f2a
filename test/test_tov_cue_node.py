"""tov_cue node in process (private rclpy Context, own DDS domain): cue direction, staleness,
garbage input, IK failure, guidance off, parameters at start-up and at run time."""
from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path as FilePath
from typing import Callable

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Path
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from visualization_msgs.msg import Marker, MarkerArray

from tov_shared_control.contract import (COST, CUE_WRENCH, DIAGNOSTICS, GRIPPER_POSE, JOINT_STATES, MARKERS,
                                         OBJECT_PATH, OBJECT_POSE, SUGGESTION)
from tov_shared_control import contract
from tov_shared_control.nodes.conversions import matrix_to_pose_stamped, object_path_to_path
from tov_shared_control.costs.effort import EffortProblem
from tov_shared_control.experiments.simulation import start_configuration
from tov_shared_control.grasps.grasp_set import ObjectModel
from tov_shared_control.geometry.lie import exp6, make_transform
from tov_shared_control.nodes.qos import offered
from tov_shared_control.nodes.tov_cue import ERROR_STATES, TOVCueNode
from tov_shared_control.geometry.path import load_path
from tov_shared_control.grasps.scene import OBJECT_START, TOP_GRASP, TOP_GRASP_Q
from tov_shared_control.costs.tov import TOVProblem

pytestmark = pytest.mark.ros
WAIT = 30.0  # s, bound of every wait loop: generous, a loaded machine is slow, not wrong
# s: the node and the test share one thread, which a loaded machine (or the node's own first,
# cold cycle: 150 ms with the effort cost) stalls for longer than the default 0.1 s
STALE_TIMEOUT = 1.0
REPOSITORY = FilePath(__file__).resolve().parent.parent


def spin_until(executor: SingleThreadedExecutor, condition: Callable[[], bool], timeout: float = WAIT) -> bool:
    """Spin until ``condition()`` holds; False after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
        if condition():
            return True
    return False


class Bench:
    """The tov_cue node fed by a test node: good inputs at 100 Hz unless ``inputs`` is changed."""

    def __init__(self, domain_id: int, robot, overrides: list[Parameter] = ()):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        overrides = [Parameter("stale_timeout", value=STALE_TIMEOUT), *overrides]
        self.cue = TOVCueNode(context=self.context, parameter_overrides=overrides)
        self.node = Node("bench", context=self.context)
        self.robot = robot
        self.q = TOP_GRASP_Q.copy()
        self.object_pose = OBJECT_START.copy()
        node = self.node
        self.publishers = {
            "gripper": node.create_publisher(PoseStamped, GRIPPER_POSE, 10),
            "object": node.create_publisher(PoseStamped, OBJECT_POSE, 10),
            "joints": node.create_publisher(JointState, JOINT_STATES, 10),
            "path": node.create_publisher(Path, OBJECT_PATH, offered(OBJECT_PATH)),
        }
        self.inputs = {"gripper": self.good_gripper, "object": self.good_object, "joints": self.good_joints}
        self.wrenches: list[np.ndarray] = []
        self.wrench_stamps: list[float] = []
        self.costs: list[float] = []
        self.diagnostics: list[DiagnosticStatus] = []
        self.markers: list[MarkerArray] = []
        node.create_subscription(WrenchStamped, CUE_WRENCH, self._on_wrench, 100)
        node.create_subscription(Float64, COST, lambda m: self.costs.append(m.data), 100)
        node.create_subscription(DiagnosticArray, DIAGNOSTICS,
                                 lambda m: self.diagnostics.extend(m.status), 100)
        node.create_subscription(MarkerArray, MARKERS, self.markers.append, 10)
        node.create_timer(0.01, self._publish)
        self.publish_path(object_path_to_path(load_path("t2"), Time()))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.cue)
        self.executor.add_node(node)

    def _on_wrench(self, message: WrenchStamped) -> None:
        assert message.header.frame_id == "master_base"
        f, t = message.wrench.force, message.wrench.torque
        self.wrenches.append(np.array([f.x, f.y, f.z, t.x, t.y, t.z]))
        self.wrench_stamps.append(message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec)

    def publish_path(self, message: Path) -> None:
        message.header.frame_id = message.header.frame_id or "world"
        self.publishers["path"].publish(message)

    def good_gripper(self) -> PoseStamped:
        return matrix_to_pose_stamped(self.robot.tip_pose(self.q[None])[0], "world", self.stamp())

    def good_object(self) -> PoseStamped:
        return matrix_to_pose_stamped(self.object_pose, "world", self.stamp())

    def good_joints(self) -> JointState:
        return JointState(name=list(self.robot.joint_names), position=[float(v) for v in self.q])

    def stamp(self):
        return self.node.get_clock().now().to_msg()

    def _publish(self) -> None:
        for key, make in self.inputs.items():
            if make is not None:
                self.publishers[key].publish(make())

    def spin_until(self, condition: Callable[[], bool], timeout: float = WAIT) -> bool:
        return spin_until(self.executor, condition, timeout)

    def now(self) -> float:
        """The test node's clock (s), the clock of the input stamps the cues carry."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def wait_cue_after(self, time_s: float) -> None:
        """Until a cue arrived whose cycle ran after ``time_s``: it carries the stamp of a gripper
        pose published later (an older cue may still be in flight, on a loaded machine)."""
        assert self.spin_until(lambda: bool(self.wrench_stamps) and self.wrench_stamps[-1] > time_s), self.describe()

    def wait_cues(self, count: int) -> None:
        """Until ``count`` more cues arrived: cycles, not seconds (a loaded machine runs fewer)."""
        target = len(self.wrenches) + count
        assert self.spin_until(lambda: len(self.wrenches) >= target), self.describe()

    def last_status(self) -> DiagnosticStatus | None:
        return self.diagnostics[-1] if self.diagnostics else None

    def status_is(self, level: bytes, text: str = "") -> bool:
        status = self.last_status()
        return status is not None and status.level == level and text in status.message

    def wait_engaged(self) -> None:
        """Until the cue is on (diagnostics OK and a non-zero wrench)."""
        assert self.spin_until(lambda: self.status_is(DiagnosticStatus.OK) and bool(self.wrenches)
                               and np.linalg.norm(self.wrenches[-1]) > 0.1), self.describe()

    def wait_settled(self, **expected: str) -> None:
        """Past the rate limit's ramp: until the latest diagnostics (1 Hz) report the wrench at its
        target (not rate-limited) with the ``expected`` values (state ok unless given) and a cue of
        a cycle after that report arrived (the target holds while the inputs do), however long the
        ramp took."""
        expected = {"state": contract.OK, **expected, "rate_limited": "false"}
        settled_at: float | None = None

        def settled() -> bool:
            nonlocal settled_at
            status = self.last_status()
            if status is None or not expected.items() <= _values(status).items():
                settled_at = None
                return False
            settled_at = self.now() if settled_at is None else settled_at
            return bool(self.wrench_stamps) and self.wrench_stamps[-1] > settled_at

        assert self.spin_until(settled), self.describe()

    def describe(self) -> str:
        status = self.last_status()
        return "no diagnostics" if status is None else f"{status.level!r} {status.message}"

    def close(self) -> None:
        self.executor.shutdown()
        self.cue.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def bench(ros_domain, viper):
    bench = Bench(ros_domain.domain_id, viper)
    yield bench
    bench.close()


def _values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _cosine(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


def test_wrench_is_minus_the_gradient_of_the_core_library(bench, viper):
    bench.wait_engaged()
    bench.wait_settled()
    gripper = viper.tip_pose(TOP_GRASP_Q[None])[0]
    problem = TOVProblem(viper, load_path("t2"), 100)
    result = problem.evaluate(np.linalg.inv(OBJECT_START) @ gripper, TOP_GRASP_Q, gradient="exact")
    descent = -np.concatenate([gripper[:3, :3] @ result.gradient[:3], gripper[:3, :3] @ result.gradient[3:]])
    wrench = bench.wrenches[-1]
    assert _cosine(wrench[:3], descent[:3]) >= 0.99
    assert _cosine(wrench[3:], descent[3:]) >= 0.99
    assert np.linalg.norm(wrench[:3]) <= 3.0 + 1e-9  # default max_force
    assert bench.costs[-1] == pytest.approx(result.H, rel=1e-6)
    values = _values(bench.last_status())
    assert {"H", "a_min", "joint_velocity_integral", "compute_ms", "samples", "ik_ok"} <= values.keys()
    assert float(values["H"]) == pytest.approx(result.H, rel=1e-6)
    assert values["ik_ok"] == "true" and values["samples"] == "100"
    assert float(values["a_min"]) == pytest.approx(result.a_min, rel=1e-6)
    assert bench.spin_until(lambda: bool(bench.markers) and len(bench.markers[-1].markers) > 2)
    kinds = {(m.ns, m.type) for m in bench.markers[-1].markers}
    assert {("path", Marker.LINE_STRIP), ("ellipsoids", Marker.SPHERE), ("cue", Marker.ARROW)} <= kinds


@pytest.fixture
def effort_bench(ros_domain, viper):
    bench = Bench(ros_domain.domain_id, viper, [Parameter("cost", value="effort"), Parameter("object_mass", value=3.0),
                                                Parameter("rate", value=50.0)])
    yield bench
    bench.close()


def test_effort_cost_renders_minus_the_effort_gradient_of_the_core(effort_bench, viper):
    """``cost: effort``: the wrench follows −∇E of the core (object 3 kg, the box's size, 4 s),
    /tov/cost is still H and the diagnostics add E."""
    effort_bench.wait_engaged()
    effort_bench.wait_settled()
    gripper = viper.tip_pose(TOP_GRASP_Q[None])[0]
    grasp = np.linalg.inv(OBJECT_START) @ gripper
    payload = ObjectModel.load("box").payload(3.0)
    reference = EffortProblem(viper, load_path("t2"), payload, 4.0, 100).evaluate(grasp, TOP_GRASP_Q)
    descent = -np.concatenate([gripper[:3, :3] @ reference.gradient[:3], gripper[:3, :3] @ reference.gradient[3:]])
    wrench = effort_bench.wrenches[-1]
    assert _cosine(wrench[:3], descent[:3]) >= 0.99 and _cosine(wrench[3:], descent[3:]) >= 0.99
    tov = TOVProblem(viper, load_path("t2"), 100).evaluate(grasp, TOP_GRASP_Q)
    assert effort_bench.costs[-1] == pytest.approx(tov.H, rel=1e-6)
    values = _values(effort_bench.last_status())
    assert float(values["cost"]) == pytest.approx(reference.E, rel=1e-6)


MAX_FORCE_RATE = 30.0  # N/s, the node's default


def _assert_ramped_to_zero(bench, start: int) -> None:
    """From ``wrenches[start]`` on: finite, exactly zero at the end, and no step larger than
    half of the initial force or than the rate limit over the time between the two cues (a
    starved machine stretches a cycle; the rate limit then still holds in N/s)."""
    tail = np.array(bench.wrenches[start:])
    stamps = np.array(bench.wrench_stamps[start:])
    assert np.all(np.isfinite(tail))
    steps = np.linalg.norm(np.diff(tail[:, :3], axis=0), axis=1)
    allowed = np.maximum(0.5 * np.linalg.norm(tail[0, :3]), MAX_FORCE_RATE * np.diff(stamps))
    assert np.all(steps <= allowed + 1e-9)
    assert np.array_equal(tail[-1], np.zeros(6))


@pytest.mark.parametrize("silent", ["gripper", "object", "joints"])
def test_stale_input_ramps_the_wrench_to_zero(bench, silent):
    bench.wait_engaged()
    bench.wait_settled()
    start = len(bench.wrenches) - 1
    assert np.linalg.norm(bench.wrenches[start][:3]) > 2.0
    good = bench.inputs[silent]
    bench.inputs[silent] = None
    topic = {"gripper": GRIPPER_POSE, "object": OBJECT_POSE, "joints": JOINT_STATES}[silent]
    assert bench.spin_until(lambda: bench.status_is(DiagnosticStatus.WARN, topic)), bench.describe()
    assert "stale" in bench.last_status().message
    assert bench.spin_until(lambda: np.array_equal(bench.wrenches[-1], np.zeros(6)))
    _assert_ramped_to_zero(bench, start)
    bench.inputs[silent] = good
    bench.wait_engaged()


def _pose(position, quaternion, frame="world") -> PoseStamped:
    message = PoseStamped()
    message.header.frame_id = frame
    p, o = message.pose.position, message.pose.orientation
    p.x, p.y, p.z = position
    o.x, o.y, o.z, o.w = quaternion
    return message


GARBAGE = {
    "nan position": ("gripper", lambda b: _pose((math.nan, 0.0, 0.3), (1.0, 0.0, 0.0, 0.0)), "non-finite"),
    "inf orientation": ("object", lambda b: _pose((0.4, -0.2, 0.1), (0.0, 0.0, math.inf, 1.0)), "non-finite"),
    "zero quaternion": ("object", lambda b: _pose((0.4, -0.2, 0.1), (0.0, 0.0, 0.0, 0.0)), "zero quaternion"),
    "non-unit quaternion": ("gripper", lambda b: _pose((0.4, -0.2, 0.1), (0.0, 0.0, 0.0, 1.2)), "norm 1.2"),
    "wrong frame": ("gripper", lambda b: _pose((0.4, -0.2, 0.1), (0.0, 0.0, 0.0, 1.0), "map"), "'map'"),
    "missing joint": ("joints", lambda b: JointState(name=["joint_1"], position=[0.0]), "missing joint"),
    "nan joint": ("joints", lambda b: JointState(name=list(b.robot.joint_names), position=[math.nan] * 6),
                  "non-finite"),
}


@pytest.mark.parametrize("case", sorted(GARBAGE))
def test_garbage_input_is_reported_zeroes_the_wrench_and_recovers(bench, case):
    topic, make, reason = GARBAGE[case]
    bench.wait_engaged()
    good = bench.inputs[topic]
    bench.inputs[topic] = lambda: make(bench)
    assert bench.spin_until(lambda: bench.status_is(DiagnosticStatus.ERROR, reason)), bench.describe()
    assert "invalid_input" in bench.last_status().message
    assert bench.spin_until(lambda: np.array_equal(bench.wrenches[-1], np.zeros(6)))
    bench.wait_cues(10)
    assert np.array_equal(bench.wrenches[-1], np.zeros(6))
    assert np.all(np.isfinite(np.array(bench.wrenches)))
    bench.inputs[topic] = good
    bench.wait_engaged()


@pytest.mark.parametrize("poses, reason", [
    ([], "empty path"),
    ([(0.4, -0.2, 0.1)] * 3, "at least 2 distinct"),
    ([(0.4, -0.2, 0.1), (math.nan, 0.0, 0.0)], "non-finite"),
])
def test_bad_path_is_reported_and_a_good_one_recovers(bench, poses, reason):
    bench.wait_engaged()
    bench.publish_path(Path(poses=[_pose(p, (0.0, 0.0, 0.0, 1.0)) for p in poses]))
    assert bench.spin_until(lambda: bench.status_is(DiagnosticStatus.ERROR, reason)), bench.describe()
    assert bench.spin_until(lambda: np.array_equal(bench.wrenches[-1], np.zeros(6)))
    bench.publish_path(object_path_to_path(load_path("t2"), Time()))
    bench.wait_engaged()


def test_path_in_another_frame_is_refused(bench):
    bench.wait_engaged()
    message = object_path_to_path(load_path("t2"), Time())
    message.header.frame_id = "map"
    bench.publish_path(message)
    assert bench.spin_until(lambda: bench.status_is(DiagnosticStatus.ERROR, "'map'")), bench.describe()


def _far_object(bench: Bench) -> None:
    # The object is said to be 1.5 m away: the grasp relative to it puts the gripper path
    # far outside the workspace.
    bench.object_pose = make_transform(np.eye(3), np.array([1.9, -0.2, 0.1]))


def _wrist_singular(bench: Bench) -> None:
    bench.q = TOP_GRASP_Q.copy()
    bench.q[4] = 0.0  # q5 = 0: wrist singularity at s = 0


@pytest.mark.parametrize("make_infeasible, reason", [(_far_object, ""), (_wrist_singular, "singular")])
def test_infeasible_grasp_gives_no_cost_and_a_zero_wrench(bench, make_infeasible, reason):
    bench.wait_engaged()
    make_infeasible(bench)
    assert bench.spin_until(lambda: bench.status_is(DiagnosticStatus.ERROR, reason)
                            and _values(bench.last_status())["ik_ok"] == "false"), bench.describe()
    assert _values(bench.last_status())["H"] == "inf"
    assert bench.spin_until(lambda: np.array_equal(bench.wrenches[-1], np.zeros(6)))
    bench.wait_cues(5)  # a cost published before the fault may still be in flight
    count = len(bench.costs)
    bench.wait_cues(20)
    assert len(bench.costs) == count  # H unavailable: /tov/cost is not published
    assert np.all(np.isfinite(np.array(bench.wrenches)))
    bench.object_pose, bench.q = OBJECT_START.copy(), TOP_GRASP_Q.copy()
    bench.wait_engaged()


def test_guidance_off_gives_zero_wrench_and_still_publishes_the_cost(bench):
    bench.wait_engaged()
    assert bench.cue.set_parameters([Parameter("guidance", value=False)])[0].successful
    assert bench.spin_until(lambda: bench.status_is(DiagnosticStatus.WARN, "guidance_off"))
    assert bench.spin_until(lambda: np.array_equal(bench.wrenches[-1], np.zeros(6)))
    count = len(bench.costs)
    assert bench.spin_until(lambda: len(bench.costs) > count), bench.describe()
    assert math.isfinite(bench.costs[-1])


LIMIT_XI = np.array([0.006, -0.01, -0.007, 0.624, -0.437, 0.197])  # a T2 grasp whose path leaves joint_5's limits


def _limit_configuration(viper) -> np.ndarray:
    grasp = TOP_GRASP @ exp6(LIMIT_XI)
    return start_configuration(viper, OBJECT_START, grasp, TOP_GRASP_Q)


@pytest.fixture
def unguided(ros_domain, viper):
    bench = Bench(ros_domain.domain_id, viper, [Parameter("guidance", value=False)])
    yield bench
    bench.close()


def _state_is(bench: Bench, state: str) -> bool:
    status = bench.last_status()
    return status is not None and _values(status).get("state") == state


def test_guidance_off_gives_exactly_zero_wrench_in_every_state(unguided, viper, monkeypatch):
    """Every state the node can report, each given a large finite gradient to render (the
    worst case), then the real inputs of three of them and a suggestion's spring: not one
    non-zero wrench, ever."""
    bench, node = unguided, unguided.cue
    assert bench.spin_until(lambda: _state_is(bench, contract.GUIDANCE_OFF)), bench.describe()
    states = sorted(ERROR_STATES | {contract.OK, contract.STALE, "joint_limits"})
    real = node._evaluate
    for state in states:
        monkeypatch.setattr(node, "_evaluate", lambda now, state=state: (
            np.full(6, 10.0), np.eye(3), state, "injected", None))
        expected = contract.GUIDANCE_OFF if state == contract.OK else state
        assert bench.spin_until(lambda expected=expected: _state_is(bench, expected)), (state, bench.describe())
        bench.wait_cues(5)
    monkeypatch.setattr(node, "_evaluate", real)
    bench.q = _limit_configuration(viper)  # a real joint_limits grasp: ∇V would be rendered
    assert bench.spin_until(lambda: _state_is(bench, "joint_limits")), bench.describe()
    bench.q = TOP_GRASP_Q.copy()
    far = make_transform(np.eye(3), np.array([0.0, 0.0, 0.2])) @ TOP_GRASP
    monkeypatch.setattr(node, "_suggested_grasp", lambda: far)  # the spring needs no gradient
    monkeypatch.setattr(node, "suggestion_publisher", node.create_publisher(PoseStamped, SUGGESTION, 10))
    assert bench.spin_until(lambda: _state_is(bench, contract.GUIDANCE_OFF)), bench.describe()
    bench.wait_cues(10)
    bench.inputs["joints"] = None
    assert bench.spin_until(lambda: _state_is(bench, contract.STALE)), bench.describe()
    bench.wait_cues(5)
    wrenches = np.array(bench.wrenches)
    assert len(wrenches) > 50 and np.array_equal(wrenches, np.zeros_like(wrenches))
    assert bench.costs and all(math.isfinite(c) for c in bench.costs)  # H is still published


def test_path_beyond_the_joint_limits_is_cued_back_to_feasibility(bench, viper):
    bench.wait_engaged()
    bench.q = _limit_configuration(viper)
    bench.wait_settled(state="joint_limits")
    gripper = viper.tip_pose(bench.q[None])[0]
    problem = TOVProblem(viper, load_path("t2"), 100)
    result = problem.evaluate(np.linalg.inv(OBJECT_START) @ gripper, bench.q, gradient="exact")
    assert result.status == "joint_limits" and result.limit_gradient is not None
    back = -np.concatenate([gripper[:3, :3] @ result.limit_gradient[:3], gripper[:3, :3] @ result.limit_gradient[3:]])
    uphill = -np.concatenate([gripper[:3, :3] @ result.gradient[:3], gripper[:3, :3] @ result.gradient[3:]])
    wrench = bench.wrenches[-1]
    assert _cosine(wrench[:3], back[:3]) >= 0.99 and _cosine(wrench[3:], back[3:]) >= 0.99
    assert _cosine(wrench[:3], uphill[:3]) < 0.9  # not the ∇H cue
    assert bench.status_is(DiagnosticStatus.WARN, "joint_5")


@pytest.mark.parametrize("name, value, reason", [
    ("gradient", "bogus", "one of exact|paper"),
    ("max_force", -1.0, "max_force"),
    ("samples", 0, "samples"),
    ("gain_force", math.nan, "gain_force"),
    ("master_base_rotation", [0.0, 0.0, 0.0, 0.0], "zero quaternion"),
    ("rate", 300.0, "read-only"),
    ("stale_timeout", "soon", "Wrong parameter type"),  # rclpy refuses another type itself
])
def test_bad_run_time_parameter_is_refused(bench, name, value, reason):
    before = bench.cue.get_parameter(name).value
    result = bench.cue.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and reason in result.reason
    assert bench.cue.get_parameter(name).value == before


def test_good_run_time_parameter_change_takes_effect(bench):
    bench.wait_engaged()
    bench.wait_settled()
    assert np.linalg.norm(bench.wrenches[-1][:3]) > 1.5
    changes = [Parameter("max_force", value=1.0), Parameter("gradient", value="paper"), Parameter("samples", value=50)]
    assert all(r.successful for r in bench.cue.set_parameters(changes))
    changed = bench.now()
    assert bench.spin_until(lambda: _values(bench.last_status())["samples"] == "50")
    bench.wait_cue_after(changed)
    assert np.linalg.norm(bench.wrenches[-1][:3]) <= 1.0 + 1e-9
    assert bench.status_is(DiagnosticStatus.OK)


@pytest.mark.parametrize("argument, expected", [
    ("gradient:=fd", "parameter gradient: unknown value 'fd': expected one of exact|paper"),
    ("urdf:=/nonexistent/robot.urdf", "parameter urdf: URDF file '/nonexistent/robot.urdf' not found"),
    ("max_force:=-2.0", "parameter max_force: out of range: expected a number in [0.01, 50]"),
    ("cost:=comfort", "parameter cost: unknown value 'comfort': expected one of tov|effort|weighted"),
])
def test_bad_start_up_parameter_exits_2_with_one_line(ros_domain, argument, expected):
    code = "import sys; from tov_shared_control.nodes.tov_cue import main; sys.exit(main())"
    run = subprocess.run([sys.executable, "-c", code, "--ros-args", "-p", argument], capture_output=True,
                         text=True, timeout=60, cwd=REPOSITORY)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tov_cue_node: " + expected), run.stderr
