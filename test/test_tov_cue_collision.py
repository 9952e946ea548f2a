"""tov_cue with obstacles: the cue renders the gradient of H + w_c C computed by the core, the
diagnostics carry the cost and the clearance, the markers the obstacles and the closest points."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.parameter import Parameter
from visualization_msgs.msg import Marker

from test_tov_cue_node import REPOSITORY, Bench, _cosine, _values
from tov_shared_control.costs.collision import CollisionSettings
from tov_shared_control.nodes.conversions import object_path_to_path
from tov_shared_control.costs.registry import Cost, CostSpec
from tov_shared_control.costs.obstacles import ObstacleScene
from tov_shared_control.geometry.path import load_path
from tov_shared_control.grasps.scene import OBJECT_START, TOP_GRASP_Q
from tov_shared_control.costs.tov import TOVProblem

pytestmark = pytest.mark.ros
WEIGHT = 10.0


@pytest.fixture
def shelf_bench(ros_domain, viper):
    overrides = [Parameter("obstacles", value="shelf"), Parameter("cost", value="tov+collision"),
                 Parameter("collision_weight", value=WEIGHT)]
    bench = Bench(ros_domain.domain_id, viper, overrides)
    bench.publish_path(object_path_to_path(load_path("t1"), Time()))
    yield bench
    bench.close()


def test_the_cue_renders_the_combined_gradient_and_reports_the_collision(shelf_bench, viper):
    bench = shelf_bench
    assert bench.spin_until(lambda: bench.last_status() is not None
                            and _values(bench.last_status()).get("cost_name") == "tov+collision"
                            and float(_values(bench.last_status())["H"]) < 13.0), bench.describe()  # T1, not T2
    assert bench.spin_until(lambda: bool(bench.wrenches) and np.linalg.norm(bench.wrenches[-1]) > 0.1)
    bench.wait_settled()
    gripper = viper.tip_pose(TOP_GRASP_Q[None])[0]
    problem = TOVProblem(viper, load_path("t1"), 100)
    cost = Cost(CostSpec.parse("tov+collision", {"collision": WEIGHT}), problem,
                {"collision": CollisionSettings(ObstacleScene.load("shelf"))})
    result = cost.evaluate(np.linalg.inv(OBJECT_START) @ gripper, TOP_GRASP_Q)
    descent = -np.concatenate([gripper[:3, :3] @ result.gradient[:3], gripper[:3, :3] @ result.gradient[3:]])
    wrench = bench.wrenches[-1]
    assert _cosine(wrench[:3], descent[:3]) >= 0.99 and _cosine(wrench[3:], descent[3:]) >= 0.99
    values = _values(bench.last_status())
    assert float(values["cost"]) == pytest.approx(result.value, rel=1e-6)
    clearance = result.terms["collision"].detail.min_clearance
    assert clearance < 0 and float(values["min_clearance"]) == pytest.approx(clearance, abs=1e-6)
    assert bench.costs[-1] == pytest.approx(result.H, rel=1e-6)  # /tov/cost stays H
    assert bench.last_status().level == DiagnosticStatus.OK
    assert bench.spin_until(lambda: bool(bench.markers)
                            and any(m.ns == "closest_points" for m in bench.markers[-1].markers))
    markers = bench.markers[-1].markers
    assert sorted(m.id for m in markers if m.ns == "obstacles" and m.type == Marker.CUBE) == [0, 1, 2]
    line = next(m for m in markers if m.ns == "closest_points" and m.type == Marker.LINE_LIST)
    worst = result.terms["collision"].detail.worst
    ends = np.array([[p.x, p.y, p.z] for p in line.points])
    np.testing.assert_allclose(ends, [worst.arm_point, worst.obstacle_point], atol=1e-6)
    assert line.color.r == 1.0 and line.color.g == 0.0  # red: penetrating


@pytest.mark.parametrize("arguments, expected", [
    (["cost:=collision"], "parameter cost: collision needs obstacles"),
    (["obstacles:=nowhere"], "parameter obstacles: nowhere: no such obstacle file"),
])
def test_bad_collision_parameters_exit_2_with_one_line(ros_domain, arguments, expected):
    code = "import sys; from tov_shared_control.nodes.tov_cue import main; sys.exit(main())"
    flags = [part for argument in arguments for part in ("-p", argument)]
    run = subprocess.run([sys.executable, "-c", code, "--ros-args", *flags], capture_output=True,
                         text=True, timeout=60, cwd=REPOSITORY)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tov_cue_node: " + expected), run.stderr
