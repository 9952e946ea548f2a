"""tov_eval: the JSON and text figures, ranking of a grasps file, and one-line input errors.

The planar arm's figures are checked against closed-form two-link kinematics; the Viper's
against the default scene's definition and against properties (yaw invariance, Jensen
bounds, exact vs. finite-difference gradient).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from kinematics_reference import pinocchio_jacobian
from tov_shared_control.cli.eval import main
from tov_shared_control.geometry.kinematics import RobotModel
from tov_shared_control.resources import config_file, robot_file
from tov_shared_control.grasps.scene import TOP_GRASP_Q

REPO = Path(__file__).resolve().parent.parent
EXAMPLE = config_file("grasps", "viper_t2_candidates.yaml")
PLANAR = str(robot_file("planar_2link"))
SUMMARY_KEYS = {"H", "gradient_body", "joint_velocity_integral", "a_min", "a_mean", "samples",
                "ik_ok", "status", "message", "grasp", "q0"}
# q of a grasp from behind, approach horizontal: joint 5 leaves its limits early along T2.
INFEASIBLE_Q = "-0.302885 -0.277963 3.007902 -0.328622 1.96266 3.012095"


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``tov_eval`` as a process, on this source tree."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "tov_shared_control.cli.eval", *args], cwd=cwd or REPO,
                          env=env, capture_output=True, text=True, timeout=60)


def call(capsys, *args: str) -> tuple[int, str, str]:
    """``tov_eval`` in this process: (exit code, stdout, stderr)."""
    try:
        code = main(list(args))
    except SystemExit as stop:  # argparse usage errors
        code = stop.code
    out, err = capsys.readouterr()
    return code, out, err


def figures(capsys, *args: str):
    code, out, err = call(capsys, *args, "--json")
    assert code == 0, err
    return json.loads(out)


def test_default_is_the_top_grasp_of_the_scene_on_t2(tmp_path):
    done = cli("--json", cwd=tmp_path)  # not from the checkout: finds the packaged config
    assert done.returncode == 0, done.stderr
    record = json.loads(done.stdout)
    assert SUMMARY_KEYS <= set(record)
    assert record["status"] == "ok" and record["ik_ok"] is True and record["samples"] == 100
    np.testing.assert_allclose(record["q0"], TOP_GRASP_Q)
    # Top grasp: tool point 3 cm above the CoM, approach (z) down: a half turn about x.
    np.testing.assert_allclose(record["grasp"]["position"], [0.0, 0.0, 0.03], atol=1e-5)
    assert abs(abs(record["grasp"]["quaternion_xyzw"][0]) - 1.0) < 1e-6
    gradient = np.array(record["gradient_body"])
    assert gradient.shape == (6,) and np.all(np.isfinite(gradient)) and np.linalg.norm(gradient) > 0
    # h = 1/a²: max h ≥ H = mean h ≥ 1/mean(a)² (Jensen).
    H, a_min, a_mean = record["H"], record["a_min"], record["a_mean"]
    assert 0 < a_min <= a_mean
    assert 1 / a_mean ** 2 <= H <= 1 / a_min ** 2
    assert record["joint_velocity_integral"] > 0


def test_the_paper_scene_is_the_top_grasp_at_its_own_object_start(capsys):
    """--scene paper: the paper scene's T2 from its top grasp (the scene file read here directly),
    the figures of the core library for that path and configuration."""
    import yaml

    from tov_shared_control.costs.tov import TOVProblem
    from tov_shared_control.geometry.kinematics import RobotModel
    from tov_shared_control.geometry.path import ObjectPath
    from tov_shared_control.resources import config_file, robot_file

    scene = yaml.safe_load(config_file("scenes", "paper.yaml").read_text())
    record = figures(capsys, "--scene", "paper")
    np.testing.assert_allclose(record["q0"], scene["arm_seed_configuration"])
    np.testing.assert_allclose(record["grasp"]["position"], [0.0, 0.0, 0.03], atol=1e-5)  # the top grasp
    problem = TOVProblem(RobotModel.from_urdf(robot_file("viper_s850"), "gripper"),
                         ObjectPath.from_dict(scene["trajectories"]["t2"]), samples=100)
    q0 = np.array(scene["arm_seed_configuration"])
    assert record["H"] == pytest.approx(problem.evaluate(problem.grasp_at(q0), q0).H, rel=1e-9)
    assert record["H"] > 10 * figures(capsys)["H"]  # the scene whose T2 passes near a singularity
    code, _, err = call(capsys, "--scene", "paper", "--urdf", "panda")
    assert code == 2 and "--q0: required with --scene paper" in err
    code, _, err = call(capsys, "--scene", "nowhere")
    assert code == 2 and "nowhere: no such scene file, nor a packaged scene (original, paper)" in err


def test_text_output_shows_the_same_figures(capsys):
    record = figures(capsys, "--samples", "30")
    code, out, _ = call(capsys, "--samples", "30")
    assert code == 0
    assert f"{record['H']:.6g}" in out and "status                   ok" in out
    assert "gradient translation" in out and "gradient rotation" in out
    assert f"{np.linalg.norm(record['gradient_body'][:3]):.4g}" in out


def test_exact_gradient_agrees_with_finite_differences(capsys):
    exact = figures(capsys, "--samples", "25", "--gradient", "exact")
    fd = figures(capsys, "--samples", "25", "--gradient", "fd")
    paper = figures(capsys, "--samples", "25", "--gradient", "paper")
    assert exact["H"] == pytest.approx(fd["H"], rel=1e-12) and exact["samples"] == 25
    reference = np.array(fd["gradient_body"])
    assert np.linalg.norm(np.array(exact["gradient_body"]) - reference) <= 1e-6 * np.linalg.norm(reference)
    assert paper["gradient_method"] == "paper" and np.all(np.isfinite(paper["gradient_body"]))


def two_link(q: np.ndarray, l1: float = 0.50, l2: float = 0.40):
    """Tip position and position Jacobian of the planar arm (closed form)."""
    c1, s1, c12, s12 = np.cos(q[0]), np.sin(q[0]), np.cos(q[0] + q[1]), np.sin(q[0] + q[1])
    tip = np.array([l1 * c1 + l2 * c12, l1 * s1 + l2 * s12])
    jacobian = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
    return tip, jacobian


def two_link_ik(p: np.ndarray, elbow_sign: float, l1: float = 0.50, l2: float = 0.40) -> np.ndarray:
    q2 = elbow_sign * np.arccos((p @ p - l1 ** 2 - l2 ** 2) / (2 * l1 * l2))
    q1 = np.arctan2(p[1], p[0]) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    return np.array([q1, q2])


def test_planar_arm_from_its_own_urdf_matches_closed_form(capsys, tmp_path):
    move = np.array([0.05, 0.30, 0.10])  # the object translates; z is outside the planar task
    path = tmp_path / "slide.yaml"
    path.write_text(yaml.safe_dump({"frame_id": "world", "waypoints": [
        {"position": [0.4, -0.2, 0.1], "orientation": [0, 0, 0, 1]},
        {"position": (np.array([0.4, -0.2, 0.1]) + move).tolist(), "orientation": [0, 0, 0, 1]}]}))
    q0 = np.array([-1.0, 1.5])
    samples = 40
    record = figures(capsys, "--urdf", PLANAR, "--path", str(path), "--q0", "-1 1.5",
                     "--task-axes", "0 1", "--samples", str(samples))
    assert record["status"] == "ok" and record["gradient_method"] == "fd"
    # Independent: the tip translates with the object; elbow-up closed-form IK at the midpoints.
    s = (np.arange(samples) + 0.5) / samples
    start, _ = two_link(q0)
    u = move[:2]
    h, speed = [], []
    for sk in s:
        _, jacobian = two_link(two_link_ik(start + sk * u, np.sign(q0[1])))
        h.append(np.sum(np.linalg.solve(jacobian, u / np.linalg.norm(u)) ** 2))
        speed.append(np.linalg.norm(np.linalg.solve(jacobian, u)))
    assert record["H"] == pytest.approx(np.mean(h), rel=1e-9)
    assert record["joint_velocity_integral"] == pytest.approx(np.mean(speed), rel=1e-9)
    assert record["a_min"] == pytest.approx(np.min(1 / np.sqrt(h)), rel=1e-9)
    # A rotation about the gripper point, or a move along z, does not change a planar position task.
    np.testing.assert_allclose(record["gradient_body"][2:], 0.0, atol=1e-6)
    assert np.linalg.norm(record["gradient_body"][:2]) > 0.1


def test_grasps_file_is_ranked_by_H_with_infeasible_last(capsys):
    done = cli("--grasps", str(EXAMPLE), "--samples", "40", "--json")  # worker processes
    assert done.returncode == 0, done.stderr
    records = json.loads(done.stdout)
    entries = yaml.safe_load(EXAMPLE.read_text())
    assert [r["rank"] for r in records] == list(range(1, len(entries) + 1))
    assert sorted(r["name"] for r in records) == sorted(e["name"] for e in entries)
    feasible = [r for r in records if r["status"] == "ok"]
    assert records[:len(feasible)] == feasible, "an infeasible grasp ranked before a feasible one"
    assert [r["H"] for r in feasible] == sorted(r["H"] for r in feasible)
    assert len(feasible) >= 3 and len(feasible) < len(records)  # the example shows both
    by_name = {r["name"]: r for r in records}
    for entry in entries:  # every candidate holds the object, and is the same as a --q0 run
        record = by_name[entry["name"]]
        assert np.linalg.norm(record["grasp"]["position"]) < 0.05
        single = figures(capsys, "--samples", "40", "--q0", " ".join(map(str, entry["q"])))
        assert single["H"] == record["H"] and single["status"] == record["status"]
    # Turning the grasp about the approach axis turns only joint 6: H does not change.
    assert by_name["top_yaw_90"]["H"] == pytest.approx(by_name["top"]["H"], rel=1e-9)


def test_text_ranking_lists_every_candidate_in_order(capsys):
    code, out, _ = call(capsys, "--grasps", str(EXAMPLE), "--samples", "20")
    assert code == 0
    lines = out.strip().splitlines()[2:]
    ranked = figures(capsys, "--grasps", str(EXAMPLE), "--samples", "20")
    assert [line.split()[1] for line in lines] == [r["name"] for r in ranked]


def test_an_infeasible_grasp_is_a_result_not_an_error(capsys):
    code, out, err = call(capsys, "--q0", INFEASIBLE_Q, "--samples", "40", "--json")
    assert code == 0, err
    record = json.loads(out)
    assert record["status"] == "joint_limits" and "joint_5" in record["message"]
    code, out, _ = call(capsys, "--q0", INFEASIBLE_Q, "--samples", "40")
    assert code == 0 and "joint_limits" in out


def write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


SIX = "0.1 -1.2 3.9 0 0.4 2.6"
BAD_INPUT = {
    "missing urdf": (lambda t: ["--urdf", str(t / "nowhere.urdf"), "--q0", SIX], ["nowhere.urdf", "not found"]),
    "unknown frame": (lambda t: ["--tip", "hand"], ["viper_s850.urdf", "tip", "'hand'"]),
    "wrong joint count": (lambda t: ["--q0", "0.1 0.2 0.3"], ["--q0", "expected 6", "got 3"]),
    "non-numeric q0": (lambda t: ["--q0", "0.1 0.2 x 0 0 0"], ["--q0", "'x' is not a number"]),
    "malformed path": (lambda t: ["--path", write(t, "bad.yaml", "waypoints: [\n  - {position: [")],
                       ["bad.yaml", "malformed YAML"]),
    "path without waypoints": (lambda t: ["--path", write(t, "empty.yaml", "frame_id: world\n")],
                               ["empty.yaml", "waypoints"]),
    "unknown path": (lambda t: ["--path", "t7"], ["t7", "no such path file"]),
    "grasps malformed": (lambda t: ["--grasps", write(t, "g.yaml", "- name: a\n  q: [1, 2\n")],
                         ["g.yaml", "malformed YAML"]),
    "grasps not a list": (lambda t: ["--grasps", write(t, "g.yaml", "top: [1, 2]\n")], ["g.yaml", "list"]),
    "grasp without q": (lambda t: ["--grasps", write(t, "g.yaml", f"- name: a\n  q: [{SIX.replace(' ', ',')}]\n"
                                                                    "- name: b\n")], ["g.yaml", "[1].q", "missing"]),
    "grasp joint count": (lambda t: ["--grasps", write(t, "g.yaml", "- name: a\n  q: [1, 2]\n")],
                          ["g.yaml", "[0].q", "expected 6", "got 2"]),
    "grasp non-numeric": (lambda t: ["--grasps", write(t, "g.yaml", "- name: a\n  q: [1, 2, a, 4, 5, 6]\n")],
                          ["g.yaml", "[0].q", "numbers"]),
    "duplicate name": (lambda t: ["--grasps", write(t, "g.yaml", f"- {{name: a, q: [{SIX.replace(' ', ',')}]}}\n" * 2)],
                       ["g.yaml", "[1].name", "duplicate"]),
    "unknown key": (lambda t: ["--grasps", write(t, "g.yaml", "- {name: a, qq: [1]}\n")], ["g.yaml", "[0].qq"]),
    "q0 and grasps": (lambda t: ["--q0", SIX, "--grasps", str(EXAMPLE)], ["--q0", "--grasps"]),
    "own urdf without q0": (lambda t: ["--urdf", PLANAR, "--task-axes", "0 1"], ["--q0", "required"]),
    "exact gradient on a position task": (lambda t: ["--urdf", PLANAR, "--q0", "-1 1.5", "--task-axes", "0 1",
                                                     "--gradient", "exact"], ["--gradient", "fd"]),
    "planar arm without task axes": (lambda t: ["--urdf", PLANAR, "--q0", "-1 1.5"],
                                     ["planar_2link.urdf", "--task-axes", "2 joints"]),
    "bad task axis": (lambda t: ["--task-axes", "0 5"], ["--task-axes", "'5'"]),
    "samples": (lambda t: ["--samples", "0"], ["--samples", "positive"]),
    "redundant arm joint count": (lambda t: ["--urdf", "panda", "--q0", SIX], ["--q0", "expected 7", "got 6"]),
    "tip not moved by a joint": (lambda t: ["--urdf", "panda", "--tip", "panda_link0", "--q0", SIX + " 0"],
                                 ["panda.urdf", "tip", "not moved by any joint"]),
    "paper gradient on a redundant arm": (lambda t: ["--urdf", "panda", "--gradient", "paper"],
                                          ["--gradient", "six joints"]),
    "best on a redundant arm": (lambda t: ["--urdf", "panda", "--best", "--object", "box"], ["--best", "six joints"]),
    "unknown gradient": (lambda t: ["--gradient", "newton"], ["--gradient", "newton"]),
    "unknown cost": (lambda t: ["--cost", "comfort"], ["--cost", "comfort"]),
    "non-positive mass": (lambda t: ["--cost", "effort", "--object-mass", "0"], ["--object-mass", "> 0"]),
    "inertia not positive definite": (lambda t: ["--cost", "effort", "--object-mass", "1", "--object-inertia",
                                                 "0.01", "-0.01", "0.01"], ["--object-inertia", "positive definite"]),
    "non-positive duration": (lambda t: ["--cost", "effort", "--duration", "-1"], ["--duration", "> 0"]),
    "effort on a urdf without inertials": (lambda t: ["--cost", "effort", "--urdf", bare_urdf(t), "--tip", "tool",
                                                      "--q0", SIX], ["bare.urdf", "no mass"]),
    "mass without effort": (lambda t: ["--object-mass", "2"], ["--object-mass", "--cost effort"]),
    "best with effort": (lambda t: ["--best", "--object", "box", "--cost", "effort"], ["--best", "H only"]),
}


def bare_urdf(directory: Path) -> str:
    """A random 6-joint arm (test_kinematics) without <inertial> elements."""
    from test_kinematics import random_serial_urdf
    return write(directory, "bare.urdf", random_serial_urdf(np.random.default_rng(3), finger=False))


@pytest.mark.parametrize("case", sorted(BAD_INPUT))
def test_bad_input_is_one_line_and_exit_code_2(capsys, tmp_path, case):
    arguments, expected = BAD_INPUT[case]
    code, out, err = call(capsys, *arguments(tmp_path), "--json")
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tov_eval: "), err
    for text in expected:
        assert text in lines[0]


def test_bad_files_never_show_a_traceback(tmp_path):
    urdf = write(tmp_path, "broken.urdf", "<robot name='x'><link name='a'>")
    for arguments in (["--urdf", urdf, "--q0", SIX], ["--grasps", write(tmp_path, "g.yaml", ": : :\n")]):
        done = cli(*arguments)
        assert done.returncode == 2 and done.stdout == ""
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("tov_eval: ") and "Traceback" not in done.stderr, done.stderr
        assert Path(arguments[1]).name in lines[0]


def test_redundant_arm_gives_the_exact_and_the_null_space_gradient(capsys):
    """The Panda (7 joints): ∇H agrees with the CLI's own central differences, and the
    null-space gradient is orthogonal to the rows of Pinocchio's Jacobian at q0."""
    exact = figures(capsys, "--urdf", "panda", "--samples", "20")
    fd = figures(capsys, "--urdf", "panda", "--samples", "20", "--gradient", "fd")
    assert exact["status"] == "ok" and exact["H"] == pytest.approx(fd["H"], rel=1e-12)
    gradient = np.array(exact["gradient_body"])
    assert np.linalg.norm(gradient - fd["gradient_body"]) < 1e-6 * np.linalg.norm(gradient)
    panda = RobotModel.from_urdf(robot_file("panda"), "gripper")
    null = np.array(exact["gradient_nullspace"])
    assert null.shape == (7,) and np.linalg.norm(null) > 0
    assert np.linalg.norm(pinocchio_jacobian(panda, np.array(exact["q0"])) @ null) < 1e-9 * np.linalg.norm(null)

# -- the effort cost ------------------------------------------------------------------------------
def test_effort_cost_matches_an_independent_rnea_reference_on_an_arm_of_its_own(capsys, tmp_path):
    """On a random arm with inertials (not a packaged one), ``--cost effort`` against a fine time
    grid with Pinocchio's ``rnea`` (test_effort) and the gradient against central differences."""
    from test_effort import RANDOM_CASES, reference_effort, urdf_with_inertials
    from test_tov import random_scene
    from tov_shared_control.costs.effort import EffortProblem, Payload
    from tov_shared_control.geometry.ik import IKSettings
    from tov_shared_control.geometry.kinematics import RobotModel

    arm_seed, scene_seed = RANDOM_CASES[2]  # its joint path stays within the joint limits
    urdf = write(tmp_path, "arm.urdf", urdf_with_inertials(np.random.default_rng(arm_seed), prismatic=arm_seed % 6))
    robot = RobotModel.from_urdf(urdf, "tool")
    path, grasp, q_start = random_scene(robot, scene_seed)
    path_file = write(tmp_path, "path.yaml", yaml.safe_dump(path.to_dict()))
    inertia = (0.004, 0.003, 0.002)
    record = figures(capsys, "--cost", "effort", "--urdf", urdf, "--tip", "tool", "--path", path_file,
                     "--q0", " ".join(f"{x:.17g}" for x in q_start), "--object-mass", "0.8",
                     "--object-inertia", *map(str, inertia), "--duration", "1.5", "--samples", "150")
    assert record["cost_name"] == "effort" and record["status"] == "ok" and record["H"] is not None
    assert record["terms"] == {"effort": record["cost"]}
    payload = Payload(0.8, np.diag(inertia))
    core = EffortProblem(robot, path, payload, 1.5, 150, IKSettings())
    result = core.evaluate(grasp, q_start, gradient=False)
    reference = reference_effort(robot, path, payload, grasp, q_start, 1.5, result.joint_path)
    assert record["cost"] == pytest.approx(reference, rel=1e-3)
    fd = core.finite_difference_gradient(grasp, q_start)
    assert np.linalg.norm(np.array(record["gradient_body"]) - fd) < 1e-6 * np.linalg.norm(fd)


def test_weighted_cost_of_one_grasp_is_one_plus_the_weight_and_tov_is_unchanged(capsys):
    weighted = figures(capsys, "--cost", "weighted", "--object-mass", "3", "--effort-weight", "0.5")
    tov = figures(capsys)
    assert weighted["cost"] == pytest.approx(1.5, rel=1e-12)  # each term at its own normaliser
    assert weighted["H"] == tov["H"] == tov["cost"] and tov["cost_name"] == "tov"
    assert weighted["gradient_body"] != tov["gradient_body"]


def test_grasps_are_ranked_by_the_chosen_cost(capsys):
    records = figures(capsys, "--grasps", str(EXAMPLE), "--cost", "effort", "--object-mass", "3")
    costs = [r["cost"] for r in records if r["status"] == "ok"]
    assert costs == sorted(costs) and len(costs) >= 2 and all(r["cost_name"] == "effort" for r in records)
