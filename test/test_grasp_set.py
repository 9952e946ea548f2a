"""Admissible grasps: the object file, the set's nearest point, tangent space and the constrained cue.

References are independent: brute-force sampling of the set for the nearest point and the
roll intervals, the group logarithm of finite parameter steps for the tangent space, a
generic weighted least-squares projection for the tangent gradient, and H itself (by IK
and the TOV of each grasp) for the passive following of the cue.
"""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings, strategies as st

from tov_shared_control.errors import InputError
from tov_shared_control.grasps.grasp_set import ObjectModel, opening_width, roll_intervals
from tov_shared_control.geometry.lie import exp6, inverse, log6, make_transform
from tov_shared_control.geometry.path import load_path
from tov_shared_control.resources import config_file
from tov_shared_control.grasps.scene import TOP_GRASP
from tov_shared_control.grasps.suggestion import GraspSearch
from tov_shared_control.costs.tov import TOVProblem

BOX = config_file("objects", "box.yaml")
RAW = yaml.safe_load(BOX.read_text())
MODEL = ObjectModel.from_yaml(BOX)  # roll steps along the edges, each with the hand's turn
LEGACY = ObjectModel.load("box_face_normal")  # the set of earlier releases: free roll, no turn


def sample_chart_point(model: ObjectModel, rng: np.random.Generator, chart_index: int | None = None):
    index = int(rng.integers(len(model.charts))) if chart_index is None else chart_index
    chart = model.charts[index]
    lower, upper = chart.lower.copy(), chart.upper.copy()
    if chart.circular:
        lower[2], upper[2] = -math.pi, math.pi
    return chart, rng.uniform(lower, upper)


def shifted_model() -> ObjectModel:
    """The default box with its CoM off the centre and turned: exercises B = com_pose⁻¹."""
    data = copy.deepcopy(RAW)
    data["box"]["com_pose"] = {"position": [0.01, -0.005, -0.02],
                               "orientation": [0.0, 0.0, math.sin(0.2), math.cos(0.2)]}
    return ObjectModel.from_dict(data, "shifted")


MODELS = [MODEL, shifted_model(), LEGACY]
MODEL_IDS = ["centred", "shifted", "face-normal"]


def chart_at_roll(model: ObjectModel, face: str, roll: float):
    """The chart of ``face`` that holds ``roll``."""
    return next(c for c in model.charts if c.face.name == face
                and (c.circular or c.lower[2] - 1e-12 <= roll <= c.upper[2] + 1e-12))


# -- the object file --------------------------------------------------------------------------
def test_default_object_contains_the_scene_top_grasp():
    point = MODEL.nearest(TOP_GRASP)
    assert point.face == "+z" and point.distance < 1e-12
    np.testing.assert_allclose(point.p, [0.0, 0.0, math.pi / 2, -0.02, 0.0], atol=1e-12)
    np.testing.assert_allclose(point.pose, TOP_GRASP, atol=1e-12)


def test_bottom_face_is_not_graspable_and_side_rolls_are_limited_by_the_opening():
    for model in (MODEL, LEGACY):
        assert {chart.face.name for chart in model.charts} == {"+z", "+x", "-x", "+y", "-y"}
    # 0.06 x 0.05 top face: any roll fits the 0.08 m opening (diagonal 0.078 m)
    assert all(chart.circular for chart in LEGACY.charts if chart.face.name == "+z")
    assert not any(chart.circular for chart in LEGACY.charts if chart.face.name != "+z")
    assert all(chart.upper[4] == chart.lower[4] == 0.0 for chart in LEGACY.charts)
    # roll steps: four on the top, on a side face only the two whose opening spans 0.05 (not 0.10)
    rolls = {face: sorted(round(math.degrees(c.lower[2])) for c in MODEL.charts if c.face.name == face)
             for face in ("+z", "+x", "+y")}
    assert rolls == {"+z": [-90, 0, 90, 180], "+x": [0, 180], "+y": [-90, 90]}
    assert all(chart.roll_step and chart.lower[4] < 0.0 < chart.upper[4] for chart in MODEL.charts)


@settings(max_examples=40, deadline=None)
@given(a=st.floats(0.01, 0.2), b=st.floats(0.01, 0.2), opening=st.floats(0.02, 0.25))
def test_roll_intervals_are_exactly_the_rolls_the_gripper_spans(a, b, opening):
    intervals = roll_intervals(a, b, opening)
    rolls = np.linspace(-math.pi, math.pi, 721)
    fits = opening_width(a, b, rolls) <= opening

    def inside(roll):
        return any(lo - 1e-9 <= roll <= hi + 1e-9 or lo - 1e-9 <= roll + 2 * math.pi <= hi + 1e-9
                   for lo, hi in intervals)

    margin = 1e-6  # the grid may land on an interval end
    for roll, fit in zip(rolls, fits):
        width = opening_width(a, b, roll)
        if abs(width - opening) > margin:
            assert inside(roll) == fit, (roll, width)
    for lo, hi in intervals:
        if math.isfinite(lo):  # the ends are where the width is the opening
            assert opening_width(a, b, lo) == pytest.approx(opening, abs=1e-9)
            assert opening_width(a, b, hi) == pytest.approx(opening, abs=1e-9)


@pytest.mark.parametrize("change, key", [
    (lambda d: d.pop("box"), "box: missing"),
    (lambda d: d["box"].update(size=[0.1, 0.1]), "box.size: expected a list of 3 numbers"),
    (lambda d: d["box"].update(size=[0.1, -0.1, 0.1]), "box.size: edge lengths must be > 0"),
    (lambda d: d["box"]["com_pose"].update(orientation=[0, 0, 0, 2]), "box.com_pose.orientation"),
    (lambda d: d["gripper"].update(max_opening=0), "gripper.max_opening: must be > 0"),
    (lambda d: d["faces"].update({"top": {"standoff": [0, 0]}}), "faces.top: unknown face"),
    (lambda d: d["faces"]["+z"].update(standoff=[0.0, -0.01]), "faces.+z.standoff"),
    (lambda d: d["faces"]["+z"].update(standoff=[-0.2, 0.0]), "faces.+z.standoff: min must be"),
    (lambda d: d["faces"]["+z"].update(margin=0.03), "faces.+z.margin"),
    (lambda d: d["faces"]["+x"].update(roll={"step_deg": 70}), "faces.+x.roll.step_deg: must divide 360"),
    (lambda d: d["faces"]["+x"].update(colour="red"), "faces.+x.colour: unknown key"),
    (lambda d: d["gripper"].update(max_opening=0.01), "faces: no admissible grasp"),
    (lambda d: d["box"].update(mass=0.0), "box.mass: must be > 0"),
    (lambda d: d["box"].update(inertia=[1e-3, 0.0, 1e-3]), "box.inertia: principal moments must be > 0"),
    (lambda d: (d["box"].pop("mass"), d["box"].update(inertia=[1e-3, 1e-3, 1e-3])), "box.inertia: needs box.mass"),
    (lambda d: d["box"].update(support="down"), "box.support: expected the face the box rests on"),
    (lambda d: d["faces"].update({"-z": {"standoff": [-0.02, -0.01]}}), "faces.-z: the box rests on this face"),
    (lambda d: d["faces"]["+x"].update(turn="free"), "faces.+x.turn: expected one of none, hand"),
    (lambda d: d["faces"]["+x"].update(roll="free"), "faces.+x.turn: needs roll steps along the box's edges"),
    (lambda d: d["faces"]["+z"].update(roll={"step_deg": 45}), "faces.+z.turn: needs roll steps"),
    (lambda d: d["gripper"].pop("palm"), "gripper.palm: missing"),
    (lambda d: d["gripper"].update(palm=[0.03, 0.0]), "gripper.palm: extents must be > 0"),
    (lambda d: [d["gripper"].pop(k) for k in ("palm", "finger_length", "hand_length")],
     "faces.+z.turn: needs the hand"),
    (lambda d: d["faces"]["+z"].update(standoff=[-0.06, -0.01]), "faces.+z.turn: standoff -0.06 puts the palm"),
])
def test_bad_object_files_name_the_key(change, key):
    data = copy.deepcopy(RAW)
    change(data)
    with pytest.raises(InputError) as error:
        ObjectModel.from_dict(data, "box.yaml")
    assert str(error.value).startswith("box.yaml: ") and key in str(error.value)
    assert "\n" not in str(error.value)


def test_stepped_roll_keeps_only_the_steps_the_gripper_spans():
    data = copy.deepcopy(RAW)
    data["faces"] = {"+x": {"standoff": [-0.02, -0.01], "roll": {"step_deg": 90}}}
    model = ObjectModel.from_dict(data)
    # +x face: 0.05 (y, roll 0 and π) by 0.10 (z, roll ±π/2, too wide for 0.08)
    assert sorted(round(chart.lower[2], 9) for chart in model.charts) == [0.0, round(math.pi, 9)]
    assert all(chart.lower[4] == chart.upper[4] == 0.0 for chart in model.charts)  # turn: none
    assert all(chart.lower[2] == chart.upper[2] for chart in model.charts)


# -- the set: poses, nearest point, tangent space ---------------------------------------------------
def check_admissible(model: ObjectModel, grasp: np.ndarray):
    """Independent test of the set's definition: the opening in a face's plane and the approach
    into that face, within the largest turn of its charts (0 without a turn), along a box edge
    when turned; the tool point over the face."""
    box = inverse(model.box_in_object) @ grasp
    approach, opening, point = box[:3, 2], box[:3, 1], box[:3, 3]
    for face in model.faces:
        largest_turn = max(max(-lo, hi) for lo, hi in face.turns)
        tilt = math.acos(min(1.0, -approach @ face.normal))
        if abs(opening @ face.normal) < 1e-9 and tilt <= largest_turn + 1e-9:
            if largest_turn > 0:
                assert np.isclose(np.abs(opening).max(), 1.0, atol=1e-9)  # along an edge
            a, b = face.width
            offset = point - face.centre
            assert abs(offset @ face.e1) <= a / 2 - face.margin + 1e-9
            assert abs(offset @ face.e2) <= b / 2 - face.margin + 1e-9
            assert face.standoff[0] - 1e-9 <= offset @ face.normal <= face.standoff[1] + 1e-9
            span = a * abs(opening @ face.e1) + b * abs(opening @ face.e2)
            assert span <= model.max_opening + 1e-9
            return
    raise AssertionError("approach axis is not into any graspable face")


@pytest.mark.parametrize("model", MODELS, ids=MODEL_IDS)
def test_points_of_the_set_are_their_own_nearest_point(model, rng):
    for _ in range(50):
        chart, p = sample_chart_point(model, rng)
        pose = model.pose(chart, p)
        check_admissible(model, pose)
        point = model.nearest(pose)
        assert point.distance < 1e-9
        np.testing.assert_allclose(point.pose, pose, atol=1e-9)


@pytest.mark.parametrize("model", MODELS, ids=MODEL_IDS)
def test_nearest_point_beats_a_dense_sample_of_the_set(model, rng):
    candidates = [model.pose(*sample_chart_point(model, rng, i)) for i in range(len(model.charts))
                  for _ in range(150)]
    for _ in range(8):
        grasp = TOP_GRASP @ exp6(np.concatenate([rng.normal(0, 0.03, 3), rng.normal(0, 0.8, 3)]))
        point = model.nearest(grasp)
        check_admissible(model, point.pose)
        assert point.distance == pytest.approx(model.distance(grasp, point.pose))
        best_sampled = min(model.distance(grasp, candidate) for candidate in candidates)
        assert point.distance <= best_sampled + 1e-12


@pytest.mark.parametrize("model", MODELS, ids=MODEL_IDS)
def test_tangent_columns_are_the_logarithm_of_parameter_steps(model, rng):
    h = 1e-6
    for _ in range(20):
        chart, p = sample_chart_point(model, rng)
        pose = model.pose(chart, p)
        basis = model.tangent(chart, pose)
        for k in range(5):
            step = np.zeros(5)
            step[k] = h
            column = (log6(inverse(model.pose(chart, p - step)) @ model.pose(chart, p + step))) / (2 * h)
            np.testing.assert_allclose(basis[:, k], column, atol=1e-8)


# -- the constrained cue ---------------------------------------------------------------------------
def weighted_projection(basis: np.ndarray, metric: np.ndarray, gradient: np.ndarray) -> np.ndarray:
    """W-orthogonal projection of −W⁻¹∇ onto span(basis), returned as a covector (generic)."""
    root = np.sqrt(metric)
    direction, *_ = np.linalg.lstsq(root @ basis, -root @ np.linalg.solve(metric, gradient), rcond=None)
    return -(metric @ basis @ direction)


def test_cue_is_tangent_on_the_set_and_has_no_pull_there(rng):
    for _ in range(30):
        chart, p = sample_chart_point(MODEL, rng)
        bounded = np.isfinite(chart.lower)  # strictly inside: no bound is active
        span = (chart.upper - chart.lower)[bounded]
        p[bounded] = chart.lower[bounded] + rng.uniform(0.1, 0.9, len(span)) * span
        pose = MODEL.pose(chart, p)
        gradient = rng.normal(size=6)
        cue = MODEL.cue_gradient(pose, gradient, pull_gain=50.0, pull_limit=0.05)
        np.testing.assert_allclose(cue.pull, 0.0, atol=1e-9)
        free = chart.upper > chart.lower  # a fixed angle (the roll step) is no direction of the set
        basis = MODEL.tangent(chart, pose)[:, free]
        np.testing.assert_allclose(cue.gradient, weighted_projection(basis, MODEL.metric(), gradient), atol=1e-9)
        # the direction it pushes, −W⁻¹ ∇_T, lies in the tangent space: translations, and the turn
        # about the closing axis (gripper y) only: the roll is a step
        direction = -np.linalg.solve(MODEL.metric(), cue.gradient)
        np.testing.assert_allclose(direction[[3, 5]], 0.0, atol=1e-9)
        np.testing.assert_allclose(direction[4], -gradient[4] / MODEL.rotation_length ** 2, atol=1e-9)
        np.testing.assert_allclose(direction[:3], -gradient[:3], atol=1e-12)


def test_cue_drops_only_components_that_leave_the_set_at_a_bound():
    chart = chart_at_roll(MODEL, "+z", math.pi / 2)
    p = np.array([chart.upper[0], 0.0, math.pi / 2, chart.lower[3], 0.0])  # at u max and the deepest standoff
    pose = MODEL.pose(chart, p)
    # At this roll the gripper axes are x_g = +x (u grows along it), y_g = −y, z_g = −z
    # (the standoff d grows along −z_g). A gradient ∇ = (1, 0, 1) pushes along −∇:
    # −x_g (u decreases) and −z_g (d increases), both into the chart: kept.
    inward = np.array([1.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    cue = MODEL.cue_gradient(pose, inward, 10.0, 0.05)
    np.testing.assert_allclose(cue.gradient, inward, atol=1e-12)
    # The opposite gradient pushes u beyond its maximum and d below its minimum: dropped.
    cue = MODEL.cue_gradient(pose, -inward, 10.0, 0.05)
    np.testing.assert_allclose(cue.gradient, 0.0, atol=1e-12)
    # Mixed: only the outward component goes.
    cue = MODEL.cue_gradient(pose, np.array([1.0, 0.0, -1.0, 0.0, 0.0, 0.0]), 10.0, 0.05)
    np.testing.assert_allclose(cue.gradient, [1.0, 0.0, 0.0, 0.0, 0.0, 0.0], atol=1e-12)


def test_boundary_gain_caps_only_the_push_towards_a_near_bound():
    chart = chart_at_roll(MODEL, "+z", math.pi / 2)
    gain, clearance, turn_clearance = 1000.0, 0.001, 0.004
    p = np.array([chart.upper[0] - clearance, 0.0, math.pi / 2, chart.lower[3] + 0.003,
                  chart.lower[4] + turn_clearance])
    # ∂H/∂u < 0 pushes u up, towards its bound 1 mm away: capped at gain × 1 mm; ∂H/∂d > 0 pushes
    # d down, towards its bound 3 mm away, but slower than gain × 3 mm: kept; v heads for a far
    # bound; ∂H/∂ψ > 0 turns ψ down towards its bound 4 mrad away (G_ψψ = ℓ²): capped
    parameter_gradient = np.array([-5.0, 0.5, 0.0, 2.0, 0.5])
    exact = MODEL.descent_step(chart, p, parameter_gradient)
    capped = MODEL.descent_step(chart, p, parameter_gradient, boundary_gain=gain)
    np.testing.assert_allclose(exact, [5.0, -0.5, 0.0, -2.0, -0.5 / MODEL.rotation_length ** 2])
    np.testing.assert_allclose(capped, [gain * clearance, -0.5, 0.0, -2.0, -gain * turn_clearance])
    # pushing away from the near bounds is not capped
    np.testing.assert_allclose(MODEL.descent_step(chart, p, -parameter_gradient, gain), -exact)
    with pytest.raises(ValueError, match="boundary_gain"):
        MODEL.descent_step(chart, p, parameter_gradient, boundary_gain=-1.0)


@pytest.mark.parametrize("boundary_gain", [0.0, 1000.0])
def test_cue_across_a_bound_jumps_only_with_the_exact_cone(boundary_gain):
    """Along a line through u's upper bound the capped cue is continuous (Lipschitz with
    constant ~ the gain); the exact cone drops its push along u at the bound."""
    chart = chart_at_roll(MODEL, "+z", math.pi / 2)
    gradient = np.array([-50.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # at roll π/2, x_g = +x: pushes u up
    steps = []
    for u in chart.upper[0] + np.linspace(-0.01, 0.01, 2001):
        pose = MODEL.pose(chart, np.array([u, 0.0, math.pi / 2, chart.lower[3], 0.0]))  # off the set for u > max
        steps.append(MODEL.cue_gradient(pose, gradient, 100.0, 0.05, boundary_gain).gradient)
    jumps = np.linalg.norm(np.diff(steps, axis=0), axis=1)
    spacing = 0.02 / 2000
    if boundary_gain == 0.0:
        assert jumps.max() > 40.0  # the full push, gone in one 10 µm step
    else:
        assert jumps.max() <= 1.01 * boundary_gain * spacing


def test_admissible_cue_settles_at_a_bound_where_the_exact_cone_chatters():
    """Experiment 3's first T1 approach, simulated: ∇H pushes the grasp over the edge of the
    top face; the exact cone keeps the master oscillating there, the capped one settles. (On
    the set this test was built on, that of earlier releases: the edge is a translation bound.)"""
    from dataclasses import replace

    from tov_shared_control.experiments import exp3, runner, trials
    from tov_shared_control.geometry.lie import exp3 as rotation_exp

    # the approach this test was built on (experiment 3's first T1 approach while the trials were
    # spread by a yaw about the approach axis): the top grasp yawed by −0.0755 rad, 7.6 cm above its goal
    rotation = TOP_GRASP[:3, :3] @ rotation_exp(np.array([0.0, 0.0, -math.atan2(0.075381441732591023,
                                                                                 0.99715477145843112)]))
    approach = trials.OperatorVariation(
        start_grasp=make_transform(rotation, np.array([0.031797785031902170, -0.0039953047771368062,
                                                       0.10546966117788267])),
        goal_grasp=make_transform(rotation, np.array([0.0090227292211575404, 0.0096291979482127556, 0.03])),
        stiffness_scale=1.2967721727791566, seed=2017000)
    tail_speeds = {}
    for gain in (0.0, 1000.0):
        shaping = replace(exp3.CUES["admissible"], boundary_gain=gain, object="box_face_normal")
        trace = runner.Runner("simulation")(trials.trial(approach, 12.0, True, "exact", shaping), "t1", "settle")
        t, speed = np.asarray(trace.speed_t), np.asarray(trace.linear_speed)
        tail_speeds[gain] = speed[t > t[-1] - 3.0].max()
        # on the object either way: within 2 mm once settled, within the ±4 mm limit cycle across
        # the edge (module docstring of grasp_set) while the exact cone chatters
        assert LEGACY.nearest(trace.final_grasp).distance < (2e-3 if gain else 5e-3)
    threshold = exp3.settle_thresholds()[0]
    assert tail_speeds[0.0] > 10 * threshold and tail_speeds[1000.0] < threshold, tail_speeds


def test_pull_points_to_the_set_and_is_bounded(rng):
    for _ in range(20):
        grasp = TOP_GRASP @ exp6(np.concatenate([rng.normal(0, 0.05, 3), rng.normal(0, 0.3, 3)]))
        cue = MODEL.cue_gradient(grasp, np.zeros(6), pull_gain=100.0, pull_limit=0.02)
        point = MODEL.nearest(grasp)
        direction = -np.linalg.solve(MODEL.metric(), cue.pull)  # what following the cue does
        moved = grasp @ exp6(1e-4 * direction / max(np.linalg.norm(direction), 1e-12))
        assert MODEL.distance(moved, point.pose) < point.distance
        w_norm = math.sqrt(cue.pull @ np.linalg.solve(MODEL.metric(), cue.pull))
        assert w_norm <= 100.0 * 0.02 + 1e-9
        assert w_norm == pytest.approx(100.0 * min(point.distance, 0.02), rel=1e-9)


def test_following_the_cue_passively_ends_on_the_set_at_a_local_minimum_of_H(viper):
    """On the set of earlier releases: on the new one this descent turns the hand into the
    arm's joint limits before it reaches a minimum."""
    MODEL = LEGACY
    problem = TOVProblem(viper, load_path("t2"), samples=20)
    search = GraspSearch(problem, MODEL)  # its IK: the configuration of each grasp
    metric = MODEL.metric()
    grasp = TOP_GRASP @ exp6(np.array([0.02, -0.01, 0.015, 0.25, -0.15, 0.3]))  # off the set
    q = search.configuration(grasp)
    distances, previous = [], None
    for _ in range(200):
        result = problem.evaluate(grasp, q, gradient="exact", warm_start=previous)
        assert result.status == "ok"
        cue = MODEL.cue_gradient(grasp, result.gradient, pull_gain=100.0, pull_limit=0.05)
        distances.append(cue.nearest.distance)
        step = -0.002 * np.linalg.solve(metric, cue.gradient)  # the operator yields to the cue
        if np.linalg.norm(step) < 1e-9:
            break
        grasp, previous = grasp @ exp6(step), result
        q = search.configuration(grasp, q)
    end = MODEL.nearest(grasp)
    assert end.distance < 1e-6 and np.linalg.norm(step) < 1e-6
    assert all(b <= a + 1e-6 for a, b in zip(distances, distances[1:]))  # never away from the object
    # a local minimum over the set: no admissible neighbour is better
    H = problem.evaluate(end.pose, search.configuration(end.pose, q)).H
    for k in range(5):
        for sign in (1.0, -1.0):
            delta = np.zeros(5)
            delta[k] = sign * (0.002 if k in (0, 1, 3) else 0.02)
            neighbour = MODEL.pose(end.chart, end.chart.clip(end.p + delta))
            other = problem.evaluate(neighbour, search.configuration(neighbour, q))
            assert other.status == "ok" and other.H >= H - 1e-9


# -- the tov_cue node with constraint: admissible ---------------------------------------------------
TILTED_Q = np.array([-0.674741, -1.009885, 3.744135, 0.554888, 0.834672, 2.001427])  # top grasp tilted 30° about x


@pytest.mark.ros
def test_cue_node_renders_the_constrained_cue_of_the_core(ros_domain, viper):
    from rclpy.parameter import Parameter

    from test_tov_cue_node import Bench

    bench = Bench(ros_domain.domain_id, viper, [Parameter("constraint", value="admissible"),
                                                Parameter("samples", value=SAMPLES_NODE)])
    try:
        bench.q = TILTED_Q.copy()
        bench.wait_engaged()
        bench.wait_settled(cue="admissible")
        problem = TOVProblem(viper, load_path("t2"), SAMPLES_NODE)
        gripper = viper.tip_pose(TILTED_Q[None])[0]
        grasp = inverse(bench.object_pose) @ gripper
        result = problem.evaluate(grasp, TILTED_Q, gradient="exact")
        expected = MODEL.cue_gradient(grasp, result.gradient, pull_gain=100.0, pull_limit=0.05,
                                      boundary_gain=1000.0)  # the node's defaults
        assert np.linalg.norm(expected.pull) > 0  # off the set: the pull acts
        descent = -np.concatenate([gripper[:3, :3] @ expected.gradient[:3], gripper[:3, :3] @ expected.gradient[3:]])
        wrench = bench.wrenches[-1]
        for part in (slice(0, 3), slice(3, 6)):
            cosine = wrench[part] @ descent[part] / (np.linalg.norm(wrench[part]) * np.linalg.norm(descent[part]))
            assert cosine >= 0.99
        values = {kv.key: kv.value for kv in bench.last_status().values}
        assert values["cue"] == "admissible"
    finally:
        bench.close()


SAMPLES_NODE = 30
