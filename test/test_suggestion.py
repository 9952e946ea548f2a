"""Global grasp suggestion: the gradient over the set, the descent, the ranking and the workers.

H is checked against itself: dH/dp against central differences of H along each parameter
(each grasp with its own IK solution), descent end points against their admissible
neighbours, the suggestion against every start and against the scene's top grasp (which is
in the set), the parallel search against the sequential one.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from test_cli_eval import call as run_eval

from tov_shared_control.contract import SUGGESTION
from tov_shared_control.grasps.grasp_set import PARAMETERS, ObjectModel
from tov_shared_control.geometry.lie import inverse as inverse_pose, make_transform, quaternion_to_matrix
from tov_shared_control.geometry.path import load_path
from tov_shared_control.resources import config_file, robot_file
from tov_shared_control.grasps.scene import TOP_GRASP
from tov_shared_control.grasps.suggestion import GraspSearch, SearchSettings, SearchSetup, Start, suggest
from tov_shared_control.costs.tov import TOVProblem

MODEL = ObjectModel.from_yaml(config_file("objects", "box.yaml"))
LEGACY = ObjectModel.load("box_face_normal")
SAMPLES = 20


@pytest.fixture(scope="module")
def search(viper) -> GraspSearch:
    return GraspSearch(TOVProblem(viper, load_path("t2"), samples=SAMPLES), MODEL)


def chart_of(face: str, roll: float, model: ObjectModel = MODEL):
    return next(i for i, c in enumerate(model.charts)
                if c.face.name == face and (c.circular or c.lower[2] - 1e-12 <= roll <= c.upper[2] + 1e-12))


def setup(path="t2", **settings) -> SearchSetup:
    return SearchSetup(str(robot_file("viper_s850")), "gripper", load_path(path) if isinstance(path, str) else path,
                       SAMPLES, MODEL, settings=SearchSettings(**settings))


@pytest.mark.parametrize("legacy, face, p", [
    (False, "+z", [0.005, -0.004, math.pi / 2, -0.02, 0.3]),
    (False, "-y", [0.01, -0.01, -math.pi / 2, -0.02, 0.1]),
    (True, "+z", [0.005, -0.004, 1.3, -0.02, 0.0]),
    (True, "-y", [0.01, -0.01, -1.5, -0.02, 0.0]),
], ids=["+z", "-y", "+z-face-normal", "-y-face-normal"])
def test_gradient_over_the_set_matches_finite_differences_of_H(search, legacy, face, p):
    model = LEGACY if legacy else MODEL
    search = GraspSearch(search.problem, model)
    chart = model.charts[chart_of(face, p[2], model)]
    p = np.array(p)
    result, gradient, q = search.evaluate(chart, p)
    assert result.status == "ok"
    h = 1e-5
    for k in range(5):
        step = np.zeros(5)
        step[k] = h
        plus, _, _ = search.evaluate(chart, p + step, q)
        minus, _, _ = search.evaluate(chart, p - step, q)
        reference = (plus.H - minus.H) / (2 * h)
        assert gradient[k] == pytest.approx(reference, rel=1e-5, abs=1e-6), PARAMETERS[k]


def test_descent_ends_at_a_local_minimum_over_its_chart(search):
    index = chart_of("+z", 0.0)
    chart = MODEL.charts[index]
    start = Start(index, np.array([-0.01, 0.01, 0.0, -0.015, 0.1]))
    start_H = search.evaluate(chart, start.p)[0].H
    end = search.descend(start)
    assert end.status == "ok" and end.H < start_H
    np.testing.assert_array_equal(chart.clip(end.p), end.p)
    for k in range(5):
        for sign in (1.0, -1.0):
            delta = np.zeros(5)
            delta[k] = sign * (0.001 if k in (0, 1, 3) else 0.01)
            neighbour = chart.clip(end.p + delta)
            if np.array_equal(neighbour, end.p):
                continue
            other, _, _ = search.evaluate(chart, neighbour, end.q_start)
            assert other.H >= end.H - 1e-9


def test_unreachable_starts_are_rejected_not_descended(viper):
    far = load_path("t2").moved_to(np.array([[1, 0, 0, 3.0], [0, 1, 0, 0], [0, 0, 1, 0.1], [0, 0, 0, 1]]))
    result = suggest(setup(far), workers=1)
    assert result.best is None and result.runners_up == []
    assert result.rejected == len(result.descents) > 0
    assert {d.status for d in result.descents} == {"unreachable"}


def test_suggestion_is_the_best_of_all_starts_and_beats_the_top_grasp(search):
    result = suggest(setup(), workers=1)
    feasible = [d for d in result.descents if math.isfinite(d.H)]
    # the smallest H (ties to 1e-9 in start order, so the same search gives the same answer)
    assert result.best is not None and result.best.H == pytest.approx(min(d.H for d in feasible), abs=1e-9)
    assert result.best is next(d for d in feasible if d.H - min(e.H for e in feasible) < 1e-9)
    ranked = [result.best, *result.runners_up]
    assert all(b.H > a.H - 1e-9 for a, b in zip(ranked, ranked[1:]))
    for i, a in enumerate(ranked):
        for b in ranked[i + 1:]:
            assert MODEL.distance(a.grasp, b.grasp) > SearchSettings().distinct
    # the top grasp is admissible, so the global suggestion can only be better
    top = search.problem.evaluate(TOP_GRASP, search.configuration(TOP_GRASP))
    assert result.best.H <= top.H
    # and it is what it says: its grasp, configuration and H agree with a fresh evaluation
    again = search.problem.evaluate(result.best.grasp, result.best.q_start)
    assert again.status == "ok" and again.H == pytest.approx(result.best.H, rel=1e-9)
    assert MODEL.nearest(result.best.grasp).distance < 1e-9


def test_parallel_search_gives_the_sequential_result():
    config = setup(max_iterations=3)
    starts = GraspSearch.from_setup(config).starts()[-3:]
    sequential = suggest(config, workers=1, starts=starts)
    parallel = suggest(config, workers=2, starts=starts)
    assert [d.H for d in parallel.descents] == [d.H for d in sequential.descents]
    np.testing.assert_array_equal(parallel.best.p, sequential.best.p)


# -- tov_eval --best ------------------------------------------------------------------------------


def test_tov_eval_best_reports_an_admissible_grasp_better_than_the_top_grasp(capsys):
    code, out, err = run_eval(capsys, "--best", "--object", "box", "--samples", str(SAMPLES), "--workers", "1",
                              "--json")
    assert code == 0, err
    report = json.loads(out)
    best, runners_up = report["best"], report["runners_up"]
    assert best["rank"] == 1 and [r["rank"] for r in runners_up] == list(range(2, len(runners_up) + 2))
    assert [best["H"]] + [r["H"] for r in runners_up] == sorted([best["H"]] + [r["H"] for r in runners_up])
    assert 0 <= report["rejected"] < report["starts"]
    # the plain evaluation of the scene's top grasp (in the set) is not better
    code, out, _ = run_eval(capsys, "--samples", str(SAMPLES), "--json")
    assert code == 0 and best["H"] <= json.loads(out)["H"]
    # the reported grasp is on the reported face, at the reported parameters
    grasp = make_transform(quaternion_to_matrix(np.array(best["grasp"]["quaternion_xyzw"])),
                           np.array(best["grasp"]["position"]))
    point = MODEL.nearest(grasp)
    assert point.distance < 1e-6 and point.face == best["face"]
    np.testing.assert_allclose(point.p[[0, 1, 3]], [best["u"], best["v"], best["standoff"]], atol=1e-6)
    code, text, _ = run_eval(capsys, "--best", "--object", "box", "--samples", str(SAMPLES), "--workers", "1")
    assert code == 0 and f"{best['H']:.6g}" in text and best["face"] in text


@pytest.mark.parametrize("args, message", [
    (["--best"], "tov_eval: --best: needs --object FILE"),
    (["--object", "box"], "tov_eval: --object: only used with --best"),
    (["--best", "--object", "no_such_object.yaml"], "tov_eval: no_such_object.yaml: cannot read"),
    (["--best", "--object", "box", "--task-axes", "0 1"], "tov_eval: --best: needs the full 6-dof task"),
    (["--best", "--object", "box", "--workers", "0"], "tov_eval: --workers: must be ≥ 1"),
    (["--best", "--object", "box", "--random-starts", "-1"], "tov_eval: --random-starts: must be ≥ 0"),
    (["--best", "--object", "box", "--q0", "1 2"], "tov_eval: --q0: expected 6 joint values"),
])
def test_tov_eval_best_bad_input_is_one_line_and_exit_code_2(capsys, args, message):
    code, out, err = run_eval(capsys, *args)
    assert code == 2 and out == ""
    assert err.startswith(message) and err.count("\n") == 1


def test_tov_eval_best_names_the_bad_key_of_an_object_file(capsys, tmp_path):
    data = yaml.safe_load(config_file("objects", "box.yaml").read_text())
    data["faces"]["+z"]["standoff"] = [0.0]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    code, _, err = run_eval(capsys, "--best", "--object", str(bad))
    assert code == 2 and err.startswith(f"tov_eval: {bad}: faces.+z.standoff: expected a list of 2 numbers")


# -- the tov_cue node with suggest: global -----------------------------------------------------------
@pytest.mark.ros
def test_cue_node_suggests_the_core_suggestion_and_springs_towards_it(ros_domain, viper):
    from geometry_msgs.msg import PoseStamped
    from rclpy.parameter import Parameter

    from test_tov_cue_node import Bench
    from tov_shared_control.nodes.conversions import pose_stamped_to_matrix

    bench = Bench(ros_domain.domain_id, viper, [Parameter("suggest", value="global"),
                                                Parameter("samples", value=SAMPLES)])
    suggestions = []
    bench.node.create_subscription(PoseStamped, SUGGESTION, suggestions.append, 10)
    try:
        expected = suggest(setup(), workers=1).best  # the node's search: same path, samples, seed
        assert bench.spin_until(lambda: bool(suggestions), timeout=60.0), bench.describe()
        message = suggestions[-1]
        assert message.header.frame_id == "world"
        np.testing.assert_allclose(pose_stamped_to_matrix(message, "suggestion"), bench.object_pose @ expected.grasp,
                                   atol=1e-6)
        def status() -> dict[str, str]:
            return {kv.key: kv.value for kv in bench.last_status().values}

        # /diagnostics comes at 1 Hz (and on a change of state): a later one reports the search done
        # and the spring past the rate limit's ramp
        bench.wait_settled(suggestion="ready", cue="suggestion")
        values = status()
        assert float(values["suggestion_H"]) == pytest.approx(expected.H, rel=1e-8)  # printed to 9 digits
        gripper = viper.tip_pose(bench.q[None])[0]
        spring = MODEL.spring(inverse_pose(bench.object_pose) @ gripper, expected.grasp, 100.0, 0.05)
        descent = -np.concatenate([gripper[:3, :3] @ spring[:3], gripper[:3, :3] @ spring[3:]])
        wrench = bench.wrenches[-1]
        for part in (slice(0, 3), slice(3, 6)):
            cosine = wrench[part] @ descent[part] / (np.linalg.norm(wrench[part]) * np.linalg.norm(descent[part]))
            assert cosine >= 0.99
        assert bench.spin_until(lambda: bool(bench.markers) and any(
            m.ns == "suggestion" for m in bench.markers[-1].markers))
    finally:
        bench.close()
