"""tov_experiment: a reduced run of every experiment (few points, one trial), the CSV
columns, the direction of the paper's claims (and of experiment 3's), and the helpers checked
by hand computations."""
from __future__ import annotations

import io

import numpy as np
import pytest
import yaml
from scipy.stats import t as student_t

from tov_shared_control.experiments import accuracy, cli, exp1, exp2, exp3, report, runner, trials, two_link
from tov_shared_control.experiments.progress import ProgressBar
from tov_shared_control.experiments.tables import column, read_csv
from tov_shared_control.grasps.grasp_set import ObjectModel
from tov_shared_control.geometry.lie import log3, make_transform, quaternion_to_matrix
from tov_shared_control.resources import config_file
from tov_shared_control.grasps.scene import TOP_GRASP, TOP_GRASP_Q, Scene

LINKS = (0.50, 0.40)  # planar_2link.urdf


@pytest.fixture(scope="module")
def reduced_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("experiments")
    code = cli.main(["all", "--out", str(out), "--backend", "simulation", "--points", "9", "--grasps", "3",
                     "--trials", "1", "--duration", "4", "--exp1-duration", "3", "--trajectories", "t1"])
    assert code == 0
    return out


def test_csv_columns_figures_and_report(reduced_run):
    out = reduced_run
    expected = {
        "two_link.csv": ["grasp_offset", "a_mean", "joint_velocity_integral", "H"],
        "exp1.csv": ["t", "H", "joint_velocity_integral", "force_norm"],
        "exp1_paper.csv": ["t", "H", "joint_velocity_integral", "force_norm"],
        "exp2.csv": ["trajectory", "guidance", "cue", "trial", "operator", "H", "joint_velocity_integral", "grasp_x",
                     "grasp_y", "grasp_z", "grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw", "max_cue_force", "status",
                     "distance_to_admissible", "lost_motion", "q_final", "refused_time", "halted_time"],
    }
    for name, columns in expected.items():
        assert (out / name).read_text().splitlines()[0].split(",") == columns
    assert len(read_csv(out / "two_link.csv", expected["two_link.csv"])) == 9
    exp2_rows = read_csv(out / "exp2.csv", expected["exp2.csv"])
    # goal and regrasp, each unguided once and guided by each cue
    assert sorted((r["operator"], r["guidance"], r["cue"]) for r in exp2_rows) == sorted(
        (o, g, c) for o in ("goal", "regrasp") for g, c in (("off", ""), ("on", "paper"), ("on", "admissible")))
    for png in ("two_link.png", "exp1.png", "exp2.png", "accuracy.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({png})" in (out / "report.md").read_text()
    text = (out / "report.md").read_text()
    for paper_number in ("40 %", "25 %"):  # T1 only in the reduced run
        assert paper_number in text
    assert "does NOT go through DDS" in text and "## Setup" in text


def test_report_is_regenerated_from_the_csv_files(reduced_run):
    first = (reduced_run / "report.md").read_text()
    (reduced_run / "report.md").unlink()
    (reduced_run / "exp2.png").unlink()
    assert cli.main(["all", "--out", str(reduced_run), "--from-csv"]) == 0
    assert (reduced_run / "report.md").read_text() == first
    assert (reduced_run / "exp2.png").exists()


def test_from_csv_without_csv_is_a_one_line_error(tmp_path, capsys):
    assert cli.main(["exp2", "--out", str(tmp_path), "--from-csv"]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and "exp2.csv" in error


@pytest.mark.parametrize("argument", [["--points", "1"], ["--trials", "0"], ["--duration", "-1"],
                                      ["--trajectories", "t4"], ["--operators", "goal,pilot"],
                                      ["--cues", "paper,global"], ["--cues", "paper,paper"]])
def test_bad_options_exit_2(tmp_path, capsys, argument):
    assert cli.main(["all", "--out", str(tmp_path)] + argument) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1 and argument[0] in error


def test_two_link_claim_direction(reduced_run):
    rows = read_csv(reduced_run / "two_link.csv", two_link.COLUMNS)
    claim = report.two_link_claim(rows)
    jvi = column(rows, "joint_velocity_integral")
    # The grasp of largest mean radius is (within one grid step) the one of least joint motion,
    # and it is strictly better than the worst grasp of the edge.
    assert claim["verdict"] in ("yes", "approximately")
    best = int(np.argmax(column(rows, "a_mean")))
    assert jvi[best] < 0.9 * np.max(jvi)


def test_two_link_ellipses_match_the_closed_form_arm(reduced_run):
    """J Jᵀ and the tool point in two_link_path.csv against the textbook 2-link formulas."""
    l1, l2 = LINKS
    for row in read_csv(reduced_run / "two_link_path.csv", two_link.PATH_COLUMNS):
        q1, q2 = row["q1"], row["q2"]
        jacobian = np.array([[-l1 * np.sin(q1) - l2 * np.sin(q1 + q2), -l2 * np.sin(q1 + q2)],
                             [l1 * np.cos(q1) + l2 * np.cos(q1 + q2), l2 * np.cos(q1 + q2)]])
        jjt = jacobian @ jacobian.T
        assert np.allclose([row["jjt_xx"], row["jjt_xy"], row["jjt_yy"]], [jjt[0, 0], jjt[0, 1], jjt[1, 1]], atol=1e-9)
        assert np.allclose([row["x"], row["y"]], [l1 * np.cos(q1) + l2 * np.cos(q1 + q2),
                                                  l1 * np.sin(q1) + l2 * np.sin(q1 + q2)], atol=1e-9)
        # the tool point is the grasp point: on the object's top edge, carried along the path
        pose = two_link.half_circle_path().pose(row["s"]) @ two_link.grasp(row["grasp_offset"])
        assert np.allclose(pose[:2, 3], [row["x"], row["y"]], atol=1e-9)


def test_half_circle_path_geometry():
    path = two_link.half_circle_path()
    s = np.linspace(0.0, 1.0, 257)
    poses = path.pose(s)
    radius = np.linalg.norm(poses[:, :2, 3] - two_link.CIRCLE_CENTER, axis=-1)
    assert np.allclose(radius[::4], two_link.CIRCLE_RADIUS, atol=1e-12)  # waypoints lie on the circle
    assert np.max(np.abs(radius - two_link.CIRCLE_RADIUS)) < 2e-4  # chords stay close to it
    assert np.allclose(log3(poses[-1, :3, :3]), [0.0, 0.0, two_link.OBJECT_TURN])
    assert np.allclose(poses[-1, :2, 3], two_link.CIRCLE_CENTER + [0.0, two_link.CIRCLE_RADIUS])


def test_exp1_follows_the_cue_downhill(reduced_run):
    H = column(read_csv(reduced_run / "exp1.csv", exp1.COLUMNS), "H")
    force = column(read_csv(reduced_run / "exp1.csv", exp1.COLUMNS), "force_norm")
    summary = exp1.monotonicity(H)
    assert summary["non_increasing"] >= 0.9 and H[-1] < 0.5 * H[0]
    assert np.max(force) > 0 and np.max(force) <= trials.CUE.max_force + 1e-9


def test_exp2_guidance_lowers_H_and_no_guidance_reaches_the_intended_grasp(reduced_run):
    rows = read_csv(reduced_run / "exp2.csv", exp2.COLUMNS)
    off = next(r for r in rows if r["guidance"] == "off")
    on = next(r for r in rows if r["guidance"] == "on")
    assert on["H"] < off["H"] and on["joint_velocity_integral"] < off["joint_velocity_integral"]
    goal = trials.variation(0, 0).goal_grasp[:3, 3]
    assert np.linalg.norm([off["grasp_x"] - goal[0], off["grasp_y"] - goal[1], off["grasp_z"] - goal[2]]) < 0.01
    assert np.isclose(np.linalg.norm([off[k] for k in ("grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw")]), 1.0)


def test_exp2_rows_carry_the_cue_status_and_the_final_configuration(reduced_run):
    """Unguided rows read max_cue_force 0; with guidance off the re-grasping operator's trial is
    the goal operator's, number for number; H of every ok row is recomputed from q_final and the
    scene of setup.json alone."""
    rows = read_csv(reduced_run / "exp2.csv", exp2.COLUMNS)
    assert {r["operator"] for r in rows} == {"goal", "regrasp"}
    for r in rows:
        assert len(str(r["q_final"]).split()) == 6 and r["status"] in ("ok", "joint_limits", "singular", "ik_failed",
                                                                         "branch_jump", "unreachable")
        assert r["distance_to_admissible"] >= 0 and r["lost_motion"] >= 0
        assert (r["max_cue_force"] == 0.0) == (r["guidance"] == "off")
    goal_off, regrasp_off = ({k: v for k, v in r.items() if k != "operator"} for r in rows
                             if r["guidance"] == "off")
    assert goal_off == regrasp_off
    scene = report.load_setup(reduced_run)["node_system"]["scene"]
    assert scene["name"] == "paper" and set(scene["trajectories"]) == {"t1", "t2", "t3"}
    errors = exp2.recomputation_errors(rows, scene)
    assert len(errors) == sum(r["status"] == "ok" for r in rows) and max(errors) < exp2.RECOMPUTATION_TOLERANCE


def test_gradient_accuracy_exact_beats_the_paper_form(reduced_run):
    rows = read_csv(reduced_run / "accuracy.csv", accuracy.COLUMNS)
    assert len(rows) == 9 and {r["trajectory"] for r in rows} == {"t1", "t2", "t3"}
    assert np.max(column(rows, "error_exact")) < 1e-5
    assert np.median(column(rows, "error_paper")) > 1e-3


def test_monotonicity_by_hand():
    summary = exp1.monotonicity(np.array([3.0, 2.0, 2.0, 2.5, 1.0]))
    assert summary["non_increasing"] == pytest.approx(0.75)
    assert summary["drop"] == pytest.approx(2.0) and summary["relative_drop"] == pytest.approx(2 / 3)
    assert summary["largest_increase"] == pytest.approx(0.5)


def test_compare_by_hand():
    rows = [{"trajectory": "t1", "guidance": g, "trial": n, "H": h, "joint_velocity_integral": j}
            for g, n, h, j in (("off", 0, 1.0, 2.0), ("off", 1, 1.2, 2.0), ("off", 2, 0.8, 2.0),
                               ("on", 0, 0.5, 1.0), ("on", 1, 0.6, 1.0), ("on", 2, 0.4, 1.0))]
    result = {c["measure"]: c for c in exp2.compare(rows)}
    assert result["H"]["reduction"] == pytest.approx(0.5)
    assert result["H"]["sd_off"] == pytest.approx(0.2)
    assert result["H"]["welch_p"] < 0.05
    assert result["H"]["paper_reduction"] == 0.40
    # no spread in either group: no test, rather than a meaningless p-value
    assert result["joint_velocity_integral"]["reduction"] == pytest.approx(0.5)
    assert np.isnan(result["joint_velocity_integral"]["welch_p"])


def test_lost_motion_of_each_arm_by_hand():
    def row(trajectory, operator, guidance, lost):
        return {"trajectory": trajectory, "operator": operator, "guidance": guidance, "lost_motion": lost,
                "max_cue_force": 0.0}

    rows = [row("t1", "goal", "off", 0.001), row("t1", "goal", "off", 0.004), row("t1", "goal", "off", 0.0045),
            row("t1", "goal", "on", 0.001), row("t1", "goal", "on", float("nan")), row("t2", "goal", "on", 0.0021)]
    # guided rows of runs before the cue column were guided by the paper's cue
    assert report._lost_motion_by_arm(rows) == {("t1", "goal", "off"): 0.004, ("t1", "goal", "paper"): 0.001,
                                                ("t2", "goal", "paper"): 0.0021}
    checks = report._exp2_checks(rows, None)
    assert checks[-1] == "- Arms whose median lost motion exceeds 2 mm: T1 goal off, T2 goal paper."


def test_slave_status_time_from_its_diagnostics_by_hand(monkeypatch):
    """A status holds until the next report; only the asked statuses count, and only between the
    release (0.5 s) and the end (2.8 s): singular stop 1.0–1.5 s and joint limit 2.0–2.8 s."""
    from types import SimpleNamespace

    from tov_shared_control.session import bag as session_bag
    from tov_shared_control.teleop.slave import GUARD_REFUSALS, SlaveStatus

    def diagnostics(value, node="slave_arm"):
        status = SimpleNamespace(hardware_id=node, values=[SimpleNamespace(key="status", value=value)])
        return SimpleNamespace(status=[status])

    reports = [(0.0, diagnostics("ok")), (0.2, diagnostics("stale_command")), (0.7, diagnostics("ok")),
               (1.0, diagnostics("singular_stop")), (1.2, diagnostics("ok", node="tov_cue")),
               (1.5, diagnostics("velocity_limited")), (2.0, diagnostics("joint_limit")),
               (2.9, diagnostics("stale_command"))]
    monkeypatch.setattr(session_bag, "read_messages", lambda bag, topics: [
        ("/diagnostics", int(1e9 * (10.0 + t)), m) for t, m in reports])
    data = SimpleNamespace(start_ns=int(10e9), end_ns=int(13e9))
    changes = runner.slave_status_changes(None)
    assert [status for _, status in changes] == ["ok", "stale_command", "ok", "singular_stop", "velocity_limited",
                                                 "joint_limit", "stale_command"]
    assert runner.status_time(changes, data, GUARD_REFUSALS, 0.5, 2.8) == pytest.approx(1.3)
    assert runner.status_time(changes, data, GUARD_REFUSALS, None, None) == pytest.approx(0.5 + 0.9)
    halted = (SlaveStatus.STALE_COMMAND,)
    assert runner.status_time(changes, data, halted, 0.5, 2.8) == pytest.approx(0.2)
    assert runner.status_time(changes, data, halted, None, None) == pytest.approx(0.5 + 0.1)


def test_regrasp_discussion_counts_the_grasps_that_hold_the_box_and_says_why_H_rose():
    """Guided grasps within the operator's 2 mm of the admissible set hold the box; a loose one
    counts where it enters the numbers (status ok, its pair ok), a joint_limits one does not; a
    negative reduction is explained by the unguided intents' distance from the set."""
    def row(guidance, trial, distance, status="ok"):
        return {"trajectory": "t2", "operator": "regrasp", "guidance": guidance, "trial": str(trial),
                "status": status, "distance_to_admissible": distance, "grasp_x": 0.0, "grasp_y": 0.0,
                "grasp_z": 0.03, "grasp_qx": 1.0, "grasp_qy": 0.0, "grasp_qz": 0.0, "grasp_qw": 0.0}

    rows = [row("off", 0, 0.006), row("off", 1, 0.007), row("off", 2, 0.009, "joint_limits"),
            row("on", 0, 0.0), row("on", 1, 0.04), row("on", 2, 0.05)]
    comparison = {"mean_off": 18.0, "mean_on": 28.0, "reduction": -0.55, "paper_reduction": 0.87}
    model = ObjectModel.load("box")
    first, why = report._regrasp_discussion("t2", "paper", rows, comparison, model)
    assert "(-55 %, paper 87 %)" in first and "0 of 3 guided trials ended on another face" in first
    assert "1 of 3 on a grasp that holds the box (within 2 mm" in first and "1 of the 3 ok ones" in first
    assert "counts 1 that do not" in first  # trial 1; trial 2's pair is not ok, so not counted
    assert "H rose with guidance" in why and "a median 7.0 mm from an admissible grasp" in why
    comparison["reduction"] = 0.2
    assert len(report._regrasp_discussion("t2", "paper", rows, comparison, model)) == 1


def test_each_cue_is_paired_with_the_same_unguided_trials():
    """Two cues, one unguided run per trial: each cue's pairs are its own rows beside the same
    unguided ones, and a trial whose unguided row is not ok leaves every cue's pairs."""
    def row(cue, trial, H, status="ok"):
        return {"trajectory": "t2", "operator": "regrasp", "guidance": "off" if cue == "" else "on", "cue": cue,
                "trial": trial, "H": H, "joint_velocity_integral": 1.0, "status": status}

    rows = [row("", 0, 10.0), row("paper", 0, 12.0), row("admissible", 0, 4.0),
            row("", 1, 20.0), row("paper", 1, 22.0), row("admissible", 1, 5.0),
            row("", 2, 30.0, "joint_limits"), row("paper", 2, 1.0), row("admissible", 2, 1.0)]
    for cue, expected in (("paper", [12.0, 22.0]), ("admissible", [4.0, 5.0])):
        off, on = exp2.pairs(rows, "t2", "regrasp", "H", cue)
        assert off.tolist() == [10.0, 20.0] and on.tolist() == expected
    entries = {(c["cue"], c["measure"]): c for c in exp2.compare(rows)}
    assert set(entries) == {(c, m) for c in ("paper", "admissible") for m in exp2.MEASURES}
    assert entries[("admissible", "H")]["reduction"] == pytest.approx(1 - 4.5 / 15.0)
    assert entries[("paper", "H")]["not_ok_off"] == 1 and entries[("paper", "H")]["not_ok_on"] == 0


def test_lost_motion_discussion_tells_the_guards_and_halts_from_stalls():
    def row(lost, refused, halted=0.0):
        return {"trajectory": "t2", "operator": "goal", "guidance": "on", "lost_motion": lost,
                "refused_time": refused, "halted_time": halted}

    rows = [row(0.050, 1.2), row(0.030, 0.4, 0.2), row(0.004, 0.0, 0.3), row(0.0002, 0.0), row(0.0004, 0.0),
            row(0.0001, 0.0)]
    (text,) = report._lost_motion_discussion(rows)
    assert "median over all trials is 2.2 mm" in text  # of 50, 30, 4, 0.2, 0.4 and 0.1 mm
    assert "1 of 1 arms have a median above 2 mm" in text
    assert "In 2 trials the slave's guards refused motion" in text and "median 40.0 mm, at most 50.0 mm" in text
    assert "In 1 trial the slave halted on a stale command" in text and "median 4.0 mm, at most 4.0 mm" in text
    assert "In the 3 others the gripper followed the master to a median of 0.20 mm and at most 0.40 mm" in text
    assert "In all 3 trials the gripper followed" in report._lost_motion_discussion(rows[3:])[0]
    assert "within the 2 mm bound" in text
    rows[3]["lost_motion"] = 0.003  # a stall loss beyond the bound is said as such
    assert "1 of them lost more than 2 mm without a refusal or a halt" in report._lost_motion_discussion(rows)[0]
    del rows[0]["halted_time"]  # an older run: the causes cannot be told apart
    assert "cannot be told" in report._lost_motion_discussion(rows)[0]


def test_paired_tests_by_hand():
    """Paired t from its formula, the exact Wilcoxon p of 6 same-sign differences (2/2⁶), Welch's
    t from its formula; a pair with a grasp that is not ok leaves the test."""
    off = np.array([1.0, 1.3, 0.9, 1.6, 1.1, 1.2])
    on = np.array([0.5, 0.9, 0.7, 0.8, 0.6, 1.0])
    result = exp2.tests(off, on)
    d = on - off
    t_paired = d.mean() / (d.std(ddof=1) / np.sqrt(len(d)))
    assert result["paired_t_p"] == pytest.approx(2 * student_t.sf(abs(t_paired), len(d) - 1), rel=1e-9)
    assert result["wilcoxon_p"] == pytest.approx(2 / 2 ** 6)
    v_on, v_off = on.var(ddof=1) / 6, off.var(ddof=1) / 6
    t_welch = (on.mean() - off.mean()) / np.sqrt(v_on + v_off)
    dof = (v_on + v_off) ** 2 / (v_on ** 2 / 5 + v_off ** 2 / 5)
    assert result["welch_p"] == pytest.approx(2 * student_t.sf(abs(t_welch), dof), rel=1e-9)
    rows = [{"trajectory": "t2", "operator": "regrasp", "guidance": g, "trial": n, "status": "ok", "H": h}
            for n in range(6) for g, h in (("off", off[n]), ("on", on[n]))]
    rows[1]["status"] = "joint_limits"  # trial 0, guided
    kept_off, kept_on = exp2.pairs(rows, "t2", "regrasp", "H")
    assert np.array_equal(kept_off, off[1:]) and np.array_equal(kept_on, on[1:])


def test_trial_variation_is_seeded_and_within_its_bounds():
    a, b = trials.variation(1, 3), trials.variation(1, 3)
    assert np.array_equal(a.start_grasp, b.start_grasp) and a.stiffness_scale == b.stiffness_scale
    assert not np.array_equal(a.start_grasp, trials.variation(1, 4).start_grasp)
    for i in range(6):
        v = trials.variation(0, i)
        assert np.linalg.norm(v.start_grasp[:3, 3] - v.goal_grasp[:3, 3]) == pytest.approx(trials.START_DISTANCE)
        assert v.start_grasp[2, 3] >= v.goal_grasp[2, 3]
        assert trials.STIFFNESS_RANGE[0] <= v.stiffness_scale <= trials.STIFFNESS_RANGE[1]


def test_progress_bar_lines():
    stream = io.StringIO()
    bar = ProgressBar(40, "test", stream)
    for _ in range(40):
        bar.update()
    bar.close()
    lines = stream.getvalue().splitlines()
    assert 1 <= len(lines) <= 11 and lines[-1].startswith("[" + "#" * ProgressBar.WIDTH + "]")
    interactive = io.StringIO()
    bar = ProgressBar(3, "test", interactive, always=True)
    bar.update(5)
    bar.close()
    assert interactive.getvalue().count("\r") == 1 and "3/3" in interactive.getvalue()
    with pytest.raises(ValueError):
        ProgressBar(0, "empty")


def test_session_command_sets_the_trial_through_the_session_parameters(tmp_path):
    """The session backend's command line, parsed by tov_session itself, puts the arm at the
    start grasp and the goal operator's master goal where the gripper reaches the intended grasp."""
    config = pytest.importorskip("tov_shared_control.session.config")
    from tov_shared_control.experiments import runner, simulation
    from tov_shared_control.geometry.lie import make_transform, quaternion_to_matrix
    from tov_shared_control.resources import config_file
    from tov_shared_control.session.cli import parser as session_parser

    approach = trials.variation(2, 1)
    trial = trials.trial(approach, 12.0, False, "paper")
    robot = runner.viper()
    object_start = runner.problem_of(Scene.original(), "t3").path.pose(0.0)
    q0 = simulation.start_configuration(robot, object_start, trial.start_grasp, TOP_GRASP_Q)
    command = runner.session_command(trial, "t3", q0, tmp_path / "bag")
    assert command[1:3] == ["-m", "tov_shared_control.session.cli"]
    args = session_parser().parse_args(command[3:])
    options = config.SessionOptions(trajectory=args.trajectory, operator=args.operator, guidance=args.guidance,
                                    duration=args.duration, bag=args.bag, overrides=args.overrides,
                                    seed=args.seed)
    parameters, _, effective = config.session_parameters(
        config.load_config(config_file("session.yaml")), options, "session.yaml")
    assert effective["operator"] == "goal" and effective["guidance"] == "off" and args.duration == 12.0
    slave = parameters["slave_arm"]["ros__parameters"]
    assert np.allclose(slave["initial_joint_positions"], q0)
    assert np.allclose(robot.tip_pose(q0[None])[0], object_start @ trial.start_grasp, atol=1e-9)
    master = parameters["haptic_master"]["ros__parameters"]
    assert master["operator_stiffness_linear"] == pytest.approx(approach.impedance.stiffness_linear)
    assert parameters["tov_cue"]["ros__parameters"]["gradient"] == "paper"
    goal = master["operator_goal"]
    # by hand, for the session's coupling (Λ = I, rRm = I): Δp = Δp_g, ΔR = R_goal R_startᵀ
    start, target = robot.tip_pose(q0[None])[0], object_start @ approach.goal_grasp
    expected = make_transform(target[:3, :3] @ start[:3, :3].T, target[:3, 3] - start[:3, 3])
    moved = make_transform(quaternion_to_matrix(np.array(goal[3:])), np.array(goal[:3]))
    assert np.allclose(moved, expected, atol=1e-9)


@pytest.mark.ros
def test_session_backend_runs_one_trial_through_the_nodes(tmp_path):
    """One short goal-operator approach through tov_session: the trace comes back from the bag."""
    from tov_shared_control.experiments import runner

    trial = trials.trial(trials.variation(0, 0), 6.0, False)
    trace = runner.Runner("session", tmp_path)(trial, "t1", "one")
    assert (tmp_path / "one" / "summary.json").exists()
    assert len(trace.t) > 10 and np.all(np.diff(trace.t) > 0)
    assert np.isfinite(trace.final_H) and np.isfinite(trace.final_joint_velocity_integral)
    assert max(trace.force_norm) == 0.0  # guidance off: no cue
    # the operator brought the gripper towards the intended grasp from 8 cm away
    goal, start = trial.goal_grasp[:3, 3], trial.start_grasp[:3, 3]
    assert np.linalg.norm(trace.final_grasp[:3, 3] - goal) < 0.5 * np.linalg.norm(start - goal)


# -- experiment 3 (beyond the paper) -------------------------------------------------------------
def test_all_leaves_out_experiment_3(reduced_run):
    assert not (reduced_run / "exp3.csv").exists()
    assert "Experiment 3" not in (reduced_run / "report.md").read_text()


@pytest.fixture(scope="module")
def exp3_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp3")
    code = cli.main(["exp3", "--out", str(out), "--backend", "simulation", "--trials", "1", "--duration", "4",
                     "--trajectories", "t1", "--scene", "original"])
    assert code == 0
    return out


def test_exp3_csv_figure_report_and_regeneration(exp3_run):
    out = exp3_run
    assert (out / "exp3.csv").read_text().splitlines()[0].split(",") == [
        "trajectory", "cue", "trial", "H", "joint_velocity_integral", "distance_to_set", "settle_time",
        "grasp_x", "grasp_y", "grasp_z", "grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw"]
    rows = read_csv(out / "exp3.csv", exp3.COLUMNS)
    assert [r["cue"] for r in rows] == ["paper_cue", "admissible", "global"]
    assert (out / "exp3.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (out / "report.md").read_text()
    assert "](exp3.png)" in text and "simulation" in text and "Experiment 1" not in text
    (out / "report.md").unlink()
    assert cli.main(["exp3", "--out", str(out), "--from-csv"]) == 0
    assert (out / "report.md").read_text() == text


def test_exp3_admissible_cue_stays_on_the_object_and_global_goes_to_the_suggestion(exp3_run):
    rows = {r["cue"]: r for r in read_csv(exp3_run / "exp3.csv", exp3.COLUMNS)}
    model = ObjectModel.load("box")

    def grasp(row):
        q = np.array([row[k] for k in ("grasp_qx", "grasp_qy", "grasp_qz", "grasp_qw")])
        return make_transform(quaternion_to_matrix(q), np.array([row["grasp_x"], row["grasp_y"], row["grasp_z"]]))

    for row in rows.values():
        # bounded by the distance to a known admissible grasp: the top grasp is on the +z face
        assert 0.0 <= row["distance_to_set"] <= model.distance(grasp(row), TOP_GRASP) + 1e-12
        assert row["settle_time"] > 0
    # the paper's cue pushes the grasp off the box; the admissible cue keeps it (nearly) on it
    assert rows["admissible"]["distance_to_set"] < 0.5 * rows["paper_cue"]["distance_to_set"]
    # the spring to the suggestion ends nearer to it than the paper's cue, which leaves the box; it
    # is not asserted against the admissible cue: within this 4 s trial the bounded spring (3 N)
    # does not outpull the operator aiming at a tilted top grasp (the session test checks where
    # the spring pushes)
    best = runner.suggestion(Scene.original(), "t1").grasp
    assert model.distance(grasp(rows["global"]), best) < model.distance(grasp(rows["paper_cue"]), best)


def test_settle_time_by_hand():
    t = np.arange(8) * 0.5
    linear = np.array([0.0, 0.1, 0.0005, 0.1, 0.001, 0.0, 0.0, 0.0])
    angular = np.array([0.0, 0.0, 0.0, 0.0, 0.05, 0.01, 0.0, 0.0])
    # moves at t = 0.5 (linear), rests briefly at 1.0, moves on (angular at 2.0), at rest from 2.5
    assert exp3.settle_time(t, linear, angular, 0.002, 0.02) == pytest.approx(2.0)
    assert exp3.settle_time(t, linear, angular, 0.2, 0.1) == 0.0  # never above the thresholds
    moving = linear.copy()
    moving[-1] = 0.01
    assert exp3.settle_time(t, moving, angular, 0.002, 0.02) == np.inf
    with pytest.raises(ValueError):
        exp3.settle_time(t, linear[:-1], angular, 0.002, 0.02)


def test_settle_thresholds_are_the_session_configs():
    config = yaml.safe_load(config_file("session.yaml").read_text())["tov_session"]["ros__parameters"]
    assert exp3.settle_thresholds() == (config["settle_speed"], config["settle_angular_speed"])


def test_exp3_compare_by_hand():
    rows = [{"trajectory": "t2", "cue": cue, "H": h, "joint_velocity_integral": 1.0, "distance_to_set": d,
             "settle_time": s}
            for cue, h, d, s in (("paper_cue", 3.0, 0.02, 2.0), ("paper_cue", 4.0, 0.03, np.inf),
                                 ("paper_cue", 5.0, 0.025, 4.0),
                                 ("admissible", 1.0, 0.0, 3.0), ("admissible", 1.5, 0.0, 3.0),
                                 ("admissible", 2.0, 0.0, 3.0))]
    result = {(c["cue"], c["measure"]): c for c in exp3.compare(rows)}
    assert (result[("paper_cue", "H")]["mean"] == pytest.approx(4.0)
            and result[("paper_cue", "H")]["sd"] == pytest.approx(1.0))
    # Welch by hand: t = (1.5 − 4) / √(0.25/3 + 1/3), ν = (5/12)² / ((1/12)²/2 + (1/3)²/2)
    t = -2.5 / np.sqrt(0.25 / 3 + 1 / 3)
    dof = (5 / 12) ** 2 / ((1 / 12) ** 2 / 2 + (1 / 3) ** 2 / 2)
    assert result[("admissible", "H")]["welch_p"] == pytest.approx(2 * student_t.sf(abs(t), dof), rel=1e-9)
    assert np.isnan(result[("paper_cue", "H")]["welch_p"])  # the reference is not tested against itself
    assert np.isnan(result[("admissible", "settle_time")]["welch_p"])  # not a tested measure
    assert result[("admissible", "distance_to_set")]["welch_p"] < 0.05  # zero spread on one side only
    settle = result[("paper_cue", "settle_time")]
    assert (settle["n"], settle["finite"], settle["mean"]) == (3, 2, pytest.approx(3.0))


def test_exp3_session_command_sets_the_cue_of_each_condition(tmp_path):
    config = pytest.importorskip("tov_shared_control.session.config")
    from tov_shared_control.experiments import simulation
    from tov_shared_control.session.cli import parser as session_parser

    approach = trials.variation(1, 0)
    q0 = simulation.start_configuration(runner.viper(), runner.problem_of(Scene.original(), "t2").path.pose(0.0),
                                        approach.start_grasp, TOP_GRASP_Q)
    cue_parameters = {}
    for name, shaping in exp3.CUES.items():
        command = runner.session_command(trials.trial(approach, 10.0, True, "exact", shaping), "t2", q0,
                                         tmp_path / name, suggestion_workers=2)
        args = session_parser().parse_args(command[3:])
        options = config.SessionOptions(trajectory=args.trajectory, operator=args.operator,
                                        guidance=args.guidance, duration=args.duration, bag=args.bag,
                                        overrides=args.overrides, seed=args.seed)
        parameters, _, effective = config.session_parameters(
            config.load_config(config_file("session.yaml")), options, "session.yaml")
        assert effective["guidance"] == "on"
        cue_parameters[name] = parameters["tov_cue"]["ros__parameters"]
    assert "constraint" not in cue_parameters["paper_cue"] and "suggest" not in cue_parameters["paper_cue"]
    assert cue_parameters["admissible"]["constraint"] == "admissible"
    assert cue_parameters["admissible"].get("suggest") == "off"
    assert cue_parameters["global"]["suggest"] == "global" and cue_parameters["global"]["suggestion_workers"] == 2
    for name in ("admissible", "global"):
        p = cue_parameters[name]
        assert p["object"] == "box"
        assert (p["pull_gain"], p["pull_limit"], p["boundary_gain"], p["suggestion_gain"],
                p["suggestion_limit"]) == (
            exp3.CUES[name].pull_gain, exp3.CUES[name].pull_limit, exp3.CUES[name].boundary_gain,
            exp3.CUES[name].suggestion_gain, exp3.CUES[name].suggestion_limit)


def test_exp3_bad_options_exit_2(tmp_path, capsys):
    for argument in (["--trials", "0"], ["--suggestion-workers", "0"]):
        assert cli.main(["exp3", "--out", str(tmp_path)] + argument) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.ros
def test_exp3_session_backend_runs_the_global_suggestion_through_the_cue_node(tmp_path):
    """One short global-suggestion approach through tov_session: the node's own search finishes
    and its spring takes over the cue, pushing the master towards the suggested grasp.

    The push is checked on the recorded wrench: its force must point from the recorded gripper
    to the suggested grasp on the recorded object (master_base = world here). How far the grasp
    then moves depends on when the search ends and on the operator's stronger pull to its own
    goal, so it is not asserted."""
    from tov_shared_control.session.analysis import load_session
    from tov_shared_control.session.bag import read_summary

    trial = trials.trial(trials.variation(0, 0), 8.0, True, "exact", exp3.CUES["global"])
    trace = runner.Runner("session", tmp_path)(trial, "t1", "global")
    assert trace.suggestion_t is not None
    assert len(trace.speed_t) == len(trace.linear_speed) == len(trace.angular_speed) > 100
    row = exp3.measures(trace, ObjectModel.load("box"), exp3.settle_thresholds())
    # settled or not (that depends on when the search ends), it is measured inside the run phase
    summary = read_summary(tmp_path / "global")
    assert summary["end_reason"] in ("settled", "duration") and np.isfinite(row["H"])
    assert trace.speed_t[0] >= summary["released_s"] and trace.speed_t[-1] <= summary["ended_s"]
    assert row["settle_time"] > 0
    if summary["end_reason"] == "settled":
        assert row["settle_time"] <= summary["ended_s"] - summary["released_s"]

    data = load_session(tmp_path / "global")
    best = runner.suggestion(Scene.original(), "t1").grasp
    pushing = np.linalg.norm(data.cue[:, :3], axis=-1) > 0
    assert pushing.any()
    guidance_on = data.cue_t[np.argmax(pushing)]  # the session holds guidance off until it starts
    # past the cue's rate limit, and not where a stale input (a starved node) ramped it out
    after = (data.cue_t > max(trace.suggestion_t, guidance_on) + 0.5) & pushing
    assert after.sum() > 50
    cosines = []
    for t, wrench in zip(data.cue_t[after], data.cue[after]):
        gripper = data.gripper_poses[np.searchsorted(data.gripper_t, t, side="right") - 1]
        obj = data.object_poses[np.searchsorted(data.object_t, t, side="right") - 1]
        towards = (obj @ best)[:3, 3] - gripper[:3, 3]
        cosines.append(wrench[:3] @ towards / (np.linalg.norm(wrench[:3]) * np.linalg.norm(towards)))
    assert np.median(cosines) > 0.95, np.percentile(cosines, [5, 50, 95])
