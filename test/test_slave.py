"""Velocity-controlled slave arm: eq. 23 mapping, DLS, limits, staleness, singularities."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tov_shared_control.geometry.lie import exp3, log3, make_transform
from tov_shared_control.teleop.master import mean_twist
from tov_shared_control.grasps.scene import TOP_GRASP_Q
from tov_shared_control.teleop.slave import SlaveArm, SlaveSettings, SlaveStatus, master_displacement

QUARTER_TURN_Z = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
twists = st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).map(np.array)


def fk_twist(robot, q, qdot, h=1e-6):
    """World twist of the gripper (point velocity, angular velocity) by central differences of FK."""
    plus, minus = robot.tip_pose(q + h * qdot), robot.tip_pose(q - h * qdot)
    linear = (plus[:3, 3] - minus[:3, 3]) / (2 * h)
    angular = log3(plus[:3, :3] @ minus[:3, :3].T) / (2 * h)
    return np.concatenate([linear, angular])


@given(master=twists)
@settings(max_examples=30, deadline=None)
def test_dls_gives_the_commanded_twist_far_from_singularities(viper, master):
    arm = SlaveArm(viper, TOP_GRASP_Q, SlaveSettings(linear_scale=0.5, angular_scale=2.0,
                                                     master_base_rotation=QUARTER_TURN_Z, velocity_scale=1.0))
    master = master * np.array([0.1, 0.1, 0.1, 0.3, 0.3, 0.3])
    arm.command(master, 0.0)
    step = arm.step(0.0, 1e-3)
    assert step.status is SlaveStatus.OK
    # Eq. 23 by hand: rRm rotates master x to world y and master y to world −x.
    expected = np.array([-0.5 * master[1], 0.5 * master[0], 0.5 * master[2],
                         -2.0 * master[4], 2.0 * master[3], 2.0 * master[5]])
    achieved = fk_twist(viper, TOP_GRASP_Q, step.joint_velocity)
    # DLS bias ~ λ²/σ_min² = 1e-4/0.22² ≈ 2e-3 of the command.
    np.testing.assert_allclose(achieved, expected, atol=5e-3 * np.linalg.norm(expected) + 1e-9)


@given(offset=st.lists(st.floats(-0.8, 0.8), min_size=6, max_size=6).map(np.array), world=twists,
       damping=st.sampled_from([0.0, 0.01, 0.1]))
@settings(max_examples=40, deadline=None)
def test_dls_and_condition_equal_their_formulas(viper, offset, world, damping):
    """The SVD the step uses gives ``Jᵀ(JJᵀ + λ²I)⁻¹u`` and ``np.linalg.cond(J)``."""
    q = np.clip(np.asarray(TOP_GRASP_Q) + offset, viper.lower + 0.05, viper.upper - 0.05)
    arm = SlaveArm(viper, q, SlaveSettings(dls_damping=damping))
    jacobian = viper.tip_pose_and_jacobian(q)[1]
    rotation_t = viper.tip_pose(q)[:3, :3].T
    u = np.concatenate([rotation_t @ world[:3], rotation_t @ world[3:]])
    expected = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping**2 * np.eye(6), u)
    assume(np.isfinite(expected).all() and np.linalg.cond(jacobian) < 1e8)
    np.testing.assert_allclose(arm.dls_velocity(world), expected, rtol=1e-8, atol=1e-10 * np.linalg.norm(expected))
    assert arm.condition == pytest.approx(np.linalg.cond(jacobian), rel=1e-9)


@given(commands=st.lists(twists, min_size=5, max_size=12), start=st.sampled_from(["grasp", "near_limits"]))
@settings(max_examples=15, deadline=None)
def test_limits_are_never_crossed_and_joint_speed_is_bounded(viper, commands, start):
    margin, scale = 0.05, 0.8
    q0 = TOP_GRASP_Q.copy()
    if start == "near_limits":
        q0[[1, 2, 4]] = [viper.upper[1] - 0.1, viper.lower[2] + 0.12, viper.upper[4] - 0.08]
    arm = SlaveArm(viper, q0, SlaveSettings(joint_limit_margin=margin, velocity_scale=scale))
    dt, time = 0.004, 0.0
    for command in commands:
        arm.command(command * np.array([1.0, 1.0, 1.0, 3.0, 3.0, 3.0]), time)
        for _ in range(40):
            step = arm.step(time, dt)
            time += dt
            assert np.all(arm.q >= viper.lower + margin - 1e-12) and np.all(arm.q <= viper.upper - margin + 1e-12)
            assert np.all(np.abs(step.joint_velocity) <= scale * viper.velocity_limit + 1e-9)


def test_joint_limit_stops_on_the_margin(viper):
    margin = 0.05
    arm = SlaveArm(viper, TOP_GRASP_Q, SlaveSettings(joint_limit_margin=margin))
    # Rotating the gripper about the world z axis through the base turns joint 1 (+ joint 6).
    statuses = []
    for k in range(3000):
        time = k * 0.002
        base_axis_turn = np.zeros(6)
        base_axis_turn[5] = 1.0
        position = arm.tip_pose[:3, 3]
        base_axis_turn[:3] = np.cross(base_axis_turn[3:], position)  # point velocity of a rigid turn
        arm.command(base_axis_turn, time)
        statuses.append(arm.step(time, 0.002).status)
    assert SlaveStatus.JOINT_LIMIT in statuses
    assert np.any(np.isclose(arm.q, viper.upper - margin, atol=1e-12)
                  | np.isclose(arm.q, viper.lower + margin, atol=1e-12))


def test_stale_command_halts(viper):
    arm = SlaveArm(viper, TOP_GRASP_Q, SlaveSettings(command_timeout=0.1))
    assert arm.step(0.0, 0.002).status is SlaveStatus.STALE_COMMAND  # nothing received yet
    np.testing.assert_array_equal(arm.q, TOP_GRASP_Q)
    arm.command(np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0]), 1.0)
    moving = arm.step(1.05, 0.002)
    assert moving.status is SlaveStatus.OK and np.linalg.norm(moving.joint_velocity) > 0.0
    held = arm.q.copy()
    stale = arm.step(1.11, 0.002)
    assert stale.status is SlaveStatus.STALE_COMMAND and "old" in stale.message
    np.testing.assert_array_equal(stale.joint_velocity, 0.0)
    np.testing.assert_array_equal(arm.q, held)


def wrist_configuration(q5):
    q = TOP_GRASP_Q.copy()
    q[4] = q5
    return q


def speed_of_joint_5(viper, q5, direction):
    """Achieved q̇5 when the command asks for q̇5 = direction·0.2 rad/s (others still)."""
    arm = SlaveArm(viper, wrist_configuration(q5))
    requested = np.zeros(6)
    requested[4] = 0.2 * direction
    world = fk_twist(viper, arm.q, requested)
    arm.command(world, 0.0)  # master_base = world, Λ = I
    step = arm.step(0.0, 1e-4)
    return step


def test_singularity_slow_down_is_monotone_and_stops(viper):
    settings_ = SlaveSettings()
    q5_values = np.linspace(0.35, 0.03, 33)  # towards the wrist singularity q5 = 0
    conditions, speeds, statuses = [], [], []
    for q5 in q5_values:
        step = speed_of_joint_5(viper, q5, -1.0)
        conditions.append(step.condition)
        speeds.append(abs(step.joint_velocity[4]))
        statuses.append(step.status)
    conditions, speeds = np.array(conditions), np.array(speeds)
    assert np.all(np.diff(conditions) > 0.0)
    assert np.all(np.diff(speeds) <= 1e-12)
    free = conditions < settings_.singularity_decelerate
    assert np.allclose(speeds[free], 0.2, rtol=0.02)
    stopped = conditions >= settings_.singularity_hard_stop
    assert stopped.any() and np.all(speeds[stopped] == 0.0)
    assert all(s is SlaveStatus.SINGULAR_STOP for s, stop in zip(statuses, stopped) if stop)
    slowed = ~free & ~stopped
    assert slowed.any() and all(s is SlaveStatus.NEAR_SINGULARITY for s, slow in zip(statuses, slowed) if slow)
    # Linear ramp between the thresholds (then DLS damping shaves a little more).
    ramp = (settings_.singularity_hard_stop - conditions[slowed]) / (
        settings_.singularity_hard_stop - settings_.singularity_decelerate)
    np.testing.assert_allclose(speeds[slowed], 0.2 * ramp, rtol=0.03)


def test_motion_away_from_a_singularity_is_free(viper):
    step = speed_of_joint_5(viper, 0.05, +1.0)
    assert step.condition > SlaveSettings().singularity_hard_stop
    assert step.status is not SlaveStatus.SINGULAR_STOP
    assert step.joint_velocity[4] > 0.1


@pytest.mark.parametrize("name, value", [("linear_scale", 0.0), ("command_timeout", -1.0),
                                         ("dls_damping", -0.1), ("velocity_scale", float("nan"))])
def test_bad_settings_name_the_parameter(name, value):
    with pytest.raises(ValueError, match=f"^{name}:"):
        SlaveSettings(**{name: value})


def test_bad_initial_configuration(viper):
    q = TOP_GRASP_Q.copy()
    q[4] = 3.0
    with pytest.raises(ValueError, match="^initial_joint_positions: joint_5"):
        SlaveArm(viper, q)
    with pytest.raises(ValueError, match="^initial_joint_positions"):
        SlaveArm(viper, q[:5])


def test_joint_speed_limit_keeps_the_direction(viper):
    arm = SlaveArm(viper, TOP_GRASP_Q, SlaveSettings(velocity_scale=0.2))
    command = np.array([2.0, -1.0, 0.5, 0.0, 3.0, 1.0])  # far beyond what 20 % of the joint speeds allow
    unlimited = arm.dls_velocity(arm.gripper_twist(command))
    arm.command(command, 0.0)
    step = arm.step(0.0, 1e-3)
    assert step.status is SlaveStatus.VELOCITY_LIMITED
    ratio = np.abs(step.joint_velocity) / (0.2 * viper.velocity_limit)
    assert ratio.max() == pytest.approx(1.0)
    np.testing.assert_allclose(step.joint_velocity * np.linalg.norm(unlimited) / np.linalg.norm(step.joint_velocity),
                               unlimited, rtol=1e-9, atol=1e-12)


def test_a_start_inside_the_margin_may_leave_it_but_not_go_deeper(viper):
    margin = 0.1
    q0 = TOP_GRASP_Q.copy()
    q0[4] = viper.upper[4] - 0.5 * margin  # already inside the margin
    arm = SlaveArm(viper, q0, SlaveSettings(joint_limit_margin=margin))
    deeper = np.zeros(6)
    deeper[4] = 0.3
    world = fk_twist(viper, q0, deeper)
    arm.command(world, 0.0)
    step = arm.step(0.0, 0.01)
    assert step.status is SlaveStatus.JOINT_LIMIT and step.joint_velocity[4] == 0.0
    assert arm.q[4] == q0[4] and np.all(np.isfinite(arm.q))
    arm.command(-world, 0.0)
    step = arm.step(0.0, 0.01)
    assert step.joint_velocity[4] < 0.0 and arm.q[4] < q0[4]
    with pytest.raises(ValueError, match="^dt:"):
        arm.step(0.0, 0.0)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=12, max_size=12), st.floats(0.2, 3.0), st.floats(0.2, 3.0))
def test_master_displacement_drives_the_coupling_to_the_goal(values, linear_scale, angular_scale):
    """Integrating eq. 23 (ẋ_g = Λ rRm ẋ_M) along the straight master motion of
    ``master_displacement`` brings the gripper from its start to the goal."""
    rotation_vectors = 2.5 * np.asarray(values[:9]).reshape(3, 3) / np.sqrt(3)
    r_rm, r_start, r_goal = (exp3(v) for v in rotation_vectors)
    start = make_transform(r_start, np.asarray(values[9:12]))
    goal = make_transform(r_goal, np.asarray(values[9:12])[::-1])
    # a master rotation past π is reached the short way round (the documented limit)
    assume(np.linalg.norm(log3(r_goal @ r_start.T)) / angular_scale < 3.0)
    coupling = SlaveSettings(linear_scale=linear_scale, angular_scale=angular_scale, master_base_rotation=r_rm)
    translation, rotation = master_displacement(start, goal, coupling)
    steps = 2000
    v_master, w_master = translation / steps, log3(rotation) / steps  # per step, in master_base
    position, orientation = start[:3, 3].copy(), start[:3, :3].copy()
    for _ in range(steps):
        position += linear_scale * r_rm @ v_master
        orientation = exp3(angular_scale * r_rm @ w_master) @ orientation
    assert np.allclose(position, goal[:3, 3], atol=1e-9)
    assert np.allclose(orientation, goal[:3, :3], atol=1e-6)


def test_advance_catches_up_a_stall_in_steps_that_each_keep_every_guard(viper):
    """A 60 ms gap in one call moves the arm as the 4 ms steps it is made of, not one clipped step,
    and a command goes stale inside the span at its own time."""
    command = np.array([0.02, -0.01, 0.015, 0.0, 0.05, 0.0])
    caught_up, stepped = SlaveArm(viper, TOP_GRASP_Q), SlaveArm(viper, TOP_GRASP_Q)
    for arm in (caught_up, stepped):
        arm.command(command, 0.0)
    outcome = caught_up.advance(0.06, 0.06, 0.004)
    for k in range(1, 16):
        expected = stepped.step(0.004 * k, 0.004)
    np.testing.assert_allclose(caught_up.q, stepped.q, rtol=0, atol=1e-12)
    assert outcome.status is expected.status is SlaveStatus.OK
    moved = caught_up.tip_pose[:3, 3] - viper.tip_pose(TOP_GRASP_Q)[:3, 3]
    assert np.linalg.norm(moved) == pytest.approx(0.06 * np.linalg.norm(command[:3]), rel=0.02)
    # The command (sent at 0) is stale after command_timeout = 0.1 s: a span to 0.3 s moves
    # only until then.
    late = SlaveArm(viper, TOP_GRASP_Q)
    late.command(command, 0.0)
    assert late.advance(0.3, 0.3, 0.004).status is SlaveStatus.STALE_COMMAND
    on_time = SlaveArm(viper, TOP_GRASP_Q)
    on_time.command(command, 0.0)
    on_time.advance(0.1, 0.1, 0.004)
    np.testing.assert_allclose(late.q, on_time.q, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="^max_step"):
        late.advance(0.3, 0.1, 0.0)


def _rigid_step(pose: np.ndarray, world_twist: np.ndarray, dt: float) -> np.ndarray:
    """``(p + dt v, exp(dt ω) R)``: where a world twist held for ``dt`` carries a pose."""
    return make_transform(exp3(dt * world_twist[3:]) @ pose[:3, :3], pose[:3, 3] + dt * world_twist[:3])


def _drive(arm: SlaveArm, velocities: np.ndarray, master_stalls: set[int], slave_stalls: set[int],
           settle: float = 0.8) -> np.ndarray:
    """Run a 1 kHz master with the per-millisecond ``velocities`` (master_base) through ``arm``,
    stepped every 2 ms as the node steps it; the gripper pose the master's motion commands,
    integrated independently. In the millisecond indices of ``master_stalls`` the master
    publishes nothing, then one twist: the mean since the previous one (as the node does). In
    those of ``slave_stalls`` the slave's process is frozen: it neither steps nor receives; it
    then catches up on the gap (as the node's tick does) before the twists queued meanwhile are
    handed over (the node's subscription keeps ``TWIST_QUEUE_DEPTH`` of them, more than a stall
    shorter than command_timeout holds). The master rests for ``settle`` s at the end."""
    settings = arm.settings
    mapped = np.concatenate([settings.master_base_rotation @ velocities[:, :3].T,
                             settings.master_base_rotation @ velocities[:, 3:].T]).T * settings.scaling
    expected, master = arm.tip_pose.copy(), np.eye(4)
    arm.command(np.zeros(6), 0.0, 0.0)  # the master rests at first
    published, published_at, queue, last_step = np.eye(4), 0.0, [], 0.0
    statuses = set()
    for k in range(1, len(velocities) + int(settle * 1000) + 1):
        time = k * 1e-3
        if k <= len(velocities):
            expected = _rigid_step(expected, mapped[k - 1], 1e-3)
            master = _rigid_step(master, velocities[k - 1], 1e-3)
        if k not in master_stalls:
            queue.append((mean_twist(published, master, time - published_at), time))
            published, published_at = master.copy(), time
        if k in slave_stalls:
            continue
        if k % 2 == 0 or k - 1 in slave_stalls:
            span = min(time - last_step, settings.command_timeout)
            statuses.add(arm.advance(time, span, 4e-3).status)
            last_step = time
        for twist, stamp in queue:
            arm.command(twist, time, stamp)
        queue.clear()
    assert statuses == {SlaveStatus.OK}, statuses  # no guard acted: every bit of motion is owed
    return expected


def _ramps(corners: np.ndarray, count: int = 500) -> np.ndarray:
    """Per-millisecond velocities, linear from corner to corner over ``count`` ms."""
    s = np.linspace(0.0, len(corners) - 1.0, count)[:, None]
    index = np.minimum(s.astype(int), len(corners) - 2)
    return corners[index[:, 0]] + (s - index) * (corners[index[:, 0] + 1] - corners[index[:, 0]])


def _stalls(starts: list[int], lengths: list[int]) -> set[int]:
    return {start + j for start, length in zip(starts, lengths) for j in range(length)}


@given(corners=st.lists(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6), min_size=3, max_size=3),
       master_start=st.integers(20, 150), slave_start=st.integers(260, 400),
       lengths=st.lists(st.integers(3, 90), min_size=2, max_size=2), turn=st.floats(-np.pi, np.pi),
       linear_scale=st.floats(0.5, 2.0))
@settings(max_examples=15, deadline=None)
def test_drift_correction_makes_up_the_motion_of_stalls(
        viper, corners, master_start, slave_start, lengths, turn, linear_scale):
    """Whatever stall the master and then the slave go through (each shorter than
    command_timeout), the gripper ends where the master's motion commands, to 0.05 mm and 5e-4 rad."""
    # |v| ≤ 0.04 m/s, |ω| ≤ 0.15 rad/s per axis
    velocities = _ramps(np.array(corners) * np.array([0.04, 0.04, 0.04, 0.15, 0.15, 0.15]))
    arm = SlaveArm(viper, TOP_GRASP_Q, SlaveSettings(master_base_rotation=exp3(np.array([0.0, 0.0, turn])),
                                                     linear_scale=linear_scale))
    expected = _drive(arm, velocities, _stalls([master_start], lengths[:1]), _stalls([slave_start], lengths[1:]))
    assert np.linalg.norm(arm.tip_pose[:3, 3] - expected[:3, 3]) < 5e-5
    assert np.linalg.norm(log3(arm.tip_pose[:3, :3] @ expected[:3, :3].T)) < 5e-4
    assert arm.drift[0] < 1e-5


def test_a_slave_stall_in_an_acceleration_is_lost_without_the_correction(viper):
    """The stalls the session's bags show: the slave's process frozen for 90 ms twice while the
    operator speeds up. The plain coupling catches up with the velocity it had
    before each stall and loses more than a millimetre; the corrected one loses nothing."""
    corners = np.array([[0.0] * 6, [0.08, -0.04, 0.0, 0.0, 0.0, 0.0], [0.0] * 6])
    stalls = _stalls([40, 140], [90, 90])  # both while the operator speeds up
    errors = {}
    for gain in (0.0, SlaveSettings().drift_gain):
        arm = SlaveArm(viper, TOP_GRASP_Q, SlaveSettings(drift_gain=gain))
        expected = _drive(arm, _ramps(corners), set(), stalls)
        errors[gain] = float(np.linalg.norm(arm.tip_pose[:3, 3] - expected[:3, 3]))
    assert errors[0.0] > 1e-3 and errors[SlaveSettings().drift_gain] < 5e-5, errors


def test_what_a_singular_stop_refused_is_not_made_up_later(viper):
    """With thresholds that put the start past the hard stop, motion towards the singularity is
    refused; once the thresholds are back to normal and the master rests, the arm stays put."""
    strict = SlaveSettings(singularity_decelerate=1.0, singularity_hard_stop=1.5)
    arm = SlaveArm(viper, TOP_GRASP_Q, strict)
    towards = None
    for candidate in np.vstack([np.eye(3), -np.eye(3)]):
        probe = SlaveArm(viper, TOP_GRASP_Q, strict)
        probe.command(np.concatenate([0.05 * candidate, np.zeros(3)]), 0.0, 0.0)
        if probe.step(0.0, 2e-3).status is SlaveStatus.SINGULAR_STOP:
            towards = np.concatenate([0.05 * candidate, np.zeros(3)])
            break
    assert towards is not None, "no translation approaches a singularity from the start"
    start = arm.tip_pose.copy()
    for k in range(1, 201):  # 0.2 s of refused motion: 1 cm
        arm.command(towards, k * 1e-3, k * 1e-3)
        if k % 2 == 0:
            assert arm.step(k * 1e-3, 2e-3).status is SlaveStatus.SINGULAR_STOP
    arm.configure(SlaveSettings())
    for k in range(201, 1001):
        arm.command(np.zeros(6), k * 1e-3, k * 1e-3)
        if k % 2 == 0:
            arm.step(k * 1e-3, 2e-3)
    assert np.linalg.norm(arm.tip_pose[:3, 3] - start[:3, 3]) < 1e-6


def test_the_deficit_is_bounded_and_a_halt_is_not_replayed(viper):
    """A master far faster than the joint speed limits: the arm owes at most ``max_drift`` and,
    once the master rests, moves at most that much further. A twist after a gap longer than
    ``command_timeout`` (the arm halted) moves the reference by nothing."""
    settings_ = SlaveSettings(velocity_scale=0.02, max_drift=0.01)
    arm = SlaveArm(viper, TOP_GRASP_Q, settings_)
    fast = np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    for k in range(1, 501):
        arm.command(fast, k * 1e-3, k * 1e-3)
        if k % 2 == 0:
            arm.step(k * 1e-3, 2e-3)
            assert arm.drift[0] <= settings_.max_drift + 1e-12
    assert arm.drift[0] == pytest.approx(settings_.max_drift)
    resting = arm.tip_pose[:3, 3].copy()
    for k in range(501, 3001):
        arm.command(np.zeros(6), k * 1e-3, k * 1e-3)
        if k % 2 == 0:
            arm.step(k * 1e-3, 2e-3)
    assert np.linalg.norm(arm.tip_pose[:3, 3] - resting) <= settings_.max_drift + 1e-6
    assert arm.drift[0] < 1e-4

    halted = SlaveArm(viper, TOP_GRASP_Q)
    halted.command(np.zeros(6), 0.0, 0.0)
    assert halted.step(0.3, 2e-3).status is SlaveStatus.STALE_COMMAND
    halted.command(fast, 0.3, 0.3)  # 0.3 s after the last stamp: 6 cm if it were integrated
    assert halted.drift[0] == 0.0
