"""The turn about the closing axis: the closed-form ranges of grasps/hand.py against brute force.

The reference is independent of the module's derivation: points of the hand's block and of its
axis, placed by the chart's pose, and the plain tests "inside the box" and "past the table".
"""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings, strategies as st

from tov_shared_control.grasps.grasp_set import ObjectModel
from tov_shared_control.grasps.hand import Hand, support_interval
from tov_shared_control.resources import config_file

RAW = yaml.safe_load(config_file("objects", "box.yaml").read_text())
MODEL = ObjectModel.from_dict(RAW, "box.yaml")
TOLERANCE = 1e-9


def hand_points(hand: Hand, spacing: float = 0.004) -> tuple[np.ndarray, np.ndarray]:
    """``(block, axis)``: a grid of the block behind the palm and points of the hand's axis
    from its end to the tool point, in the gripper frame."""
    def grid(lo, hi):
        return np.linspace(lo, hi, max(2, int(math.ceil((hi - lo) / spacing)) + 1))

    xs, ys = grid(-hand.palm[0] / 2, hand.palm[0] / 2), grid(-hand.palm[1] / 2, hand.palm[1] / 2)
    zs = grid(-hand.reach, -hand.finger_length)
    block = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
    line = grid(-hand.reach, 0.0)
    return block, np.column_stack([np.zeros_like(line), np.zeros_like(line), line])


def clashes(model: ObjectModel, hand: Hand, chart, p: np.ndarray) -> bool:
    """The hand at ``X(p)`` has a point strictly inside the box, or its axis goes below the table
    (the box stands on its −z face, at z = −size_z/2 in the box frame)."""
    block, axis = hand_points(hand)
    pose = chart.face.box_pose(p)
    inside = np.all(np.abs(block @ pose[:3, :3].T + pose[:3, 3]) < 0.5 * model.size - TOLERANCE, axis=1)
    below = (axis @ pose[:3, :3].T + pose[:3, 3])[:, 2] < -0.5 * model.size[2] - TOLERANCE
    return bool(inside.any() or below.any())


def corner_translations(chart):
    """The chart's extreme tool points, at its deepest and shallowest standoff."""
    for u in (chart.lower[0], chart.upper[0]):
        for v in (chart.lower[1], chart.upper[1]):
            for d in (chart.lower[3], chart.upper[3]):
                yield u, v, d


def model_hand(data: dict) -> Hand:
    gripper = data["gripper"]
    return Hand(gripper["finger_length"], tuple(gripper["palm"]), gripper["hand_length"])


def lowest_palm_point_over_the_face(model: ObjectModel, hand: Hand, chart, p: np.ndarray) -> bool:
    """The block's deepest point along the face normal lies within the face's extent."""
    block, _ = hand_points(hand)
    face, pose = chart.face, chart.face.box_pose(p)
    points = block @ pose[:3, :3].T + pose[:3, 3] - face.centre
    lowest = points[np.argmin(points @ face.normal)]
    return abs(lowest @ face.e1) < face.width[0] / 2 and abs(lowest @ face.e2) < face.width[1] / 2


def test_the_packaged_ranges_clear_box_and_table_and_are_tight_where_the_palm_stays_over_the_face(rng):
    hand = model_hand(RAW)
    tight = set()
    for chart in MODEL.charts:
        for turn in np.linspace(chart.lower[4], chart.upper[4], 9):
            for u, v, d in corner_translations(chart):
                assert not clashes(MODEL, hand, chart, np.array([u, v, chart.lower[2], d, turn]))
            for _ in range(10):
                p = rng.uniform(chart.lower, chart.upper)
                p[4] = turn
                assert not clashes(MODEL, hand, chart, p)
        # one degree past either end some tool point of the chart puts the hand into box or table,
        # unless (the range is then only sufficient) the palm's lowest corner is past the face's edge
        for beyond in (chart.lower[4] - math.radians(1.0), chart.upper[4] + math.radians(1.0)):
            corners = [np.array([u, v, chart.lower[2], d, beyond]) for u, v, d in corner_translations(chart)]
            if any(clashes(MODEL, hand, chart, p) for p in corners):
                tight.add((chart.face.name, round(math.degrees(chart.lower[2]))))
            else:
                assert not any(lowest_palm_point_over_the_face(MODEL, hand, chart, p) for p in corners)
    # tight everywhere but on the top face closing along x (roll 0, 180), where the face is only
    # 0.05 across the hand's lean and the palm corner leaves it first
    every = {(chart.face.name, round(math.degrees(chart.lower[2]))) for chart in MODEL.charts}
    assert tight == every - {("+z", 0), ("+z", 180)}


def test_the_top_faces_range_is_the_palm_corner_on_the_face_plane():
    """(a) by hand: the palm corner at L cos ψ − (p_x/2) sin ψ above the tool point, 3 cm deep."""
    bound = math.acos(0.03 / math.hypot(0.05, 0.015)) - math.atan2(0.015, 0.05)
    top = [chart for chart in MODEL.charts if chart.face.name == "+z"]
    assert len(top) == 4
    for chart in top:
        assert chart.lower[4] == pytest.approx(-bound, abs=1e-12) and chart.upper[4] == pytest.approx(bound, abs=1e-12)
    assert math.degrees(bound) == pytest.approx(38.22, abs=0.01)


@settings(max_examples=25, deadline=None)
@given(finger_length=st.floats(0.03, 0.1), palm_x=st.floats(0.01, 0.06), hand_length=st.floats(0.02, 0.15),
       depth=st.floats(0.0, 0.03), margin=st.floats(0.0, 0.02), seed=st.integers(0, 2 ** 16))
def test_every_grasp_of_a_random_hand_clears_box_and_table(finger_length, palm_x, hand_length, depth, margin, seed):
    data = copy.deepcopy(RAW)
    data["gripper"].update(finger_length=finger_length, palm=[palm_x, 0.12], hand_length=hand_length)
    for spec in data["faces"].values():
        spec.update(standoff=[-depth, -depth + 0.005], margin=margin)
    model = ObjectModel.from_dict(data)
    hand, rng = model_hand(data), np.random.default_rng(seed)
    for chart in model.charts:
        for turn in (chart.lower[4], chart.upper[4]):
            for u, v, d in corner_translations(chart):
                assert not clashes(model, hand, chart, np.array([u, v, chart.lower[2], d, turn]))
        p = rng.uniform(chart.lower, chart.upper)
        assert not clashes(model, hand, chart, p)


@settings(max_examples=60, deadline=None)
@given(angle=st.floats(-math.pi, math.pi), length=st.floats(0.0, 1.0), kappa=st.floats(-1.0, 1.5))
def test_support_interval_is_the_arc_around_zero_that_satisfies_the_bound(angle, length, kappa):
    normal, lateral = length * math.cos(angle), length * math.sin(angle)
    value = lambda psi: normal * math.cos(psi) - lateral * math.sin(psi)  # noqa: E731 (−z_g·σ)
    if normal > kappa:
        with pytest.raises(ValueError, match="not allowed"):
            support_interval(normal, lateral, kappa)
        return
    lo, hi = support_interval(normal, lateral, kappa)
    assert lo <= 0.0 <= hi
    for psi in np.linspace(lo, hi, 201):
        assert value(psi) <= kappa + 1e-9
    gap = 2 * math.pi - (hi - lo)  # the forbidden arc
    if gap > 1e-6:  # the ends are where the bound is met, and just past them (inside the arc) it fails
        for end, outward in ((lo, -1.0), (hi, 1.0)):
            assert value(end) == pytest.approx(kappa, abs=1e-9)
            assert value(end + outward * gap / 4) > kappa


def test_a_hand_needs_positive_extents_and_a_palm_clear_of_the_face():
    with pytest.raises(ValueError, match="extents"):
        Hand(0.05, (0.03, 0.0), 0.08)
    with pytest.raises(ValueError, match="palm"):
        Hand(0.05, (0.03, 0.12), 0.08).face_bound(-0.06)
