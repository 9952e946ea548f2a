"""Haptic master dynamics (eq. 22) and the simulated operators."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from tov_shared_control.geometry.lie import exp3, log3, make_transform
from tov_shared_control.teleop.master import (GoalOperator, HapticMaster, Impedance, MasterParameters, TeleopOperator,
                                              PassiveOperator, ScriptedOperator, advance)

DEFAULT = MasterParameters()
vectors = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array).filter(
    lambda v: np.linalg.norm(v) > 0.1)


def run(master: HapticMaster, seconds: float, cue=None, operator=None, check=None):
    cue = np.zeros(6) if cue is None else cue
    operator = PassiveOperator() if operator is None else operator
    for _ in range(int(round(seconds / master.parameters.dt))):
        advance(master, operator, cue)
        if check is not None:
            check(master)


@given(linear=vectors, angular=vectors, offset=st.floats(0.0, 0.145))
@settings(max_examples=15, deadline=None)
def test_energy_decays_without_forces(linear, angular, offset):
    # Start anywhere along x, including inside the wall zone, moving at up to ~0.9 m/s and ~2.6 rad/s.
    master = HapticMaster(initial_pose=make_transform(np.eye(3), [offset, 0.0, 0.0]))
    master.twist = np.concatenate([linear, 3.0 * angular])
    energies = [master.energy()]
    run(master, 1.5, check=lambda m: energies.append(m.energy()))
    energies = np.array(energies)
    assert energies[0] > 1e-3
    assert np.all(np.diff(energies) <= 1e-9 * energies[0])
    assert energies[-1] < 1e-4 * energies[0]
    rotation = master.pose[:3, :3]
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)


@pytest.mark.parametrize("cue", [np.array([1.0, -0.5, 0.2, 0.01, 0.0, -0.005]),
                                 np.array([0.0, 0.3, -0.6, 0.0, 0.008, 0.004])])
def test_constant_cue_gives_steady_velocity_f_over_b(cue):
    master = HapticMaster()
    run(master, 0.7, cue=cue)  # 7 time constants m/B = I/B = 0.1 s
    expected = cue / np.array([DEFAULT.damping_linear] * 3 + [DEFAULT.damping_angular] * 3)
    np.testing.assert_allclose(master.twist, expected, rtol=2e-3, atol=1e-6)
    # The pose moved by ∫v dt = f/B (t − τ(1 − e^{−t/τ})) (continuous-time solution).
    tau, t = 0.1, 0.7
    travel = expected * (t - tau * (1.0 - np.exp(-t / tau)))
    np.testing.assert_allclose(master.pose[:3, 3], travel[:3], rtol=2e-2, atol=1e-9)
    np.testing.assert_allclose(log3(master.pose[:3, :3]), travel[3:], rtol=2e-2, atol=1e-9)


@given(direction=vectors, magnitude=st.floats(5.0, 200.0))
@settings(max_examples=10, deadline=None)
def test_workspace_is_never_left(direction, magnitude):
    cue = np.concatenate([magnitude * direction / np.linalg.norm(direction), 2.0 * direction])
    lower, upper = np.array(DEFAULT.workspace_lower), np.array(DEFAULT.workspace_upper)

    def inside(master):
        assert np.all(master.pose[:3, 3] >= lower) and np.all(master.pose[:3, 3] <= upper)
        assert np.linalg.norm(log3(master.pose[:3, :3])) <= DEFAULT.max_angle + 1e-12

    run(HapticMaster(), 1.5, cue=cue, check=inside)


def test_wall_is_a_spring_at_its_face():
    force, torque = 10.0, 0.5
    master = HapticMaster()
    run(master, 2.0, cue=np.array([force, 0, 0, 0, 0, torque]))
    # Equilibrium: the wall spring balances the push, k·depth = f.
    face = DEFAULT.workspace_upper[0] - DEFAULT.wall_width
    assert master.pose[0, 3] == pytest.approx(face + force / DEFAULT.wall_stiffness, abs=1e-5)
    angle_face = DEFAULT.max_angle - DEFAULT.wall_width_angular
    angle = log3(master.pose[:3, :3])
    assert angle[2] == pytest.approx(angle_face + torque / DEFAULT.wall_angular_stiffness, abs=1e-4)


def goal_pose():
    return make_transform(exp3(np.array([0.1, -0.2, 0.15])), [0.05, -0.03, 0.02])


def test_goal_operator_converges_to_its_goal():
    goal = goal_pose()
    master = HapticMaster()
    operator = GoalOperator(goal)
    forces = []
    for _ in range(3000):
        forces.append(advance(master, operator, np.zeros(6)))
    np.testing.assert_allclose(master.pose, goal, atol=1e-4)
    forces = np.array(forces)
    assert np.linalg.norm(forces[:, :3], axis=1).max() <= Impedance().max_force + 1e-12
    assert np.linalg.norm(forces[:, 3:], axis=1).max() <= Impedance().max_torque + 1e-12


@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_goal_operator_yields_to_a_cue_in_proportion(scale):
    goal = goal_pose()
    impedance = Impedance()
    cue = scale * np.array([1.0, -0.5, 0.0, 0.0, 0.02, 0.0])
    master = HapticMaster()
    run(master, 4.0, cue=cue, operator=GoalOperator(goal, impedance))
    displacement = master.pose[:3, 3] - goal[:3, 3]
    np.testing.assert_allclose(displacement, cue[:3] / impedance.stiffness_linear, atol=1e-5)
    rotation = log3(master.pose[:3, :3] @ goal[:3, :3].T)
    np.testing.assert_allclose(rotation, cue[3:] / impedance.stiffness_angular, atol=1e-4)


def test_scripted_operator_tracks_with_the_predicted_lag():
    start = np.eye(4)
    middle = make_transform(exp3(np.array([0.0, 0.0, 0.4])), [0.10, 0.0, 0.0])
    end = make_transform(np.eye(3), [0.10, 0.08, 0.0])
    operator = ScriptedOperator([0.0, 2.0, 3.0], [start, middle, end])
    master = HapticMaster()
    run(master, 1.5, operator=operator)
    reference, reference_twist = operator.reference(master.time)
    np.testing.assert_allclose(reference_twist, [0.05, 0, 0, 0, 0, 0.2], atol=1e-12)
    # On a ramp the device damping needs a constant lag: K_h e = B_m v_ref.
    impedance = Impedance()
    lag = reference[:3, 3] - master.pose[:3, 3]
    assert lag[0] == pytest.approx(DEFAULT.damping_linear * 0.05 / impedance.stiffness_linear, rel=0.05)
    angular_lag = log3(reference[:3, :3] @ master.pose[:3, :3].T)[2]
    assert angular_lag == pytest.approx(DEFAULT.damping_angular * 0.2 / impedance.stiffness_angular, rel=0.05)
    run(master, 3.0, operator=operator)
    np.testing.assert_allclose(master.pose, end, atol=1e-4)


@pytest.mark.parametrize("name, value", [("mass", 0.0), ("mass", -1.0), ("inertia", 0.0),
                                         ("inertia", [0.01, -0.01, 0.01]), ("damping_linear", 0.0),
                                         ("damping_angular", -0.1), ("wall_stiffness", float("nan"))])
def test_bad_device_parameters_name_the_parameter(name, value):
    with pytest.raises(ValueError, match=f"^{name}:"):
        MasterParameters(**{name: value})


def test_bad_operator_parameters_name_the_parameter():
    with pytest.raises(ValueError, match="^operator_max_force:"):
        Impedance(max_force=0.0)
    with pytest.raises(ValueError, match="^script_waypoints:.*increasing"):
        ScriptedOperator([0.0, 0.0], [np.eye(4), np.eye(4)])
    with pytest.raises(ValueError, match="^initial_pose:.*outside"):
        HapticMaster(initial_pose=make_transform(np.eye(3), [0.5, 0.0, 0.0]))


def test_a_device_coriolis_model_enters_the_dynamics():
    # C(x, ẋ) = c·I acts like extra damping: the steady velocity becomes f / (B + c).
    extra = 3.0
    master = HapticMaster(coriolis=lambda pose, twist: extra * np.eye(6))
    run(master, 0.7, cue=np.array([1.0, 0, 0, 0, 0, 0]))
    assert master.twist[0] == pytest.approx(1.0 / (DEFAULT.damping_linear + extra), rel=1e-3)


def test_parameters_the_explicit_step_cannot_integrate_are_refused():
    # dt·√(k/m) = 0.001·√(2000/0.001) ≈ 1.4: the wall spring would ring or diverge.
    with pytest.raises(ValueError, match="^wall_stiffness:"):
        MasterParameters(mass=0.001)
    with pytest.raises(ValueError, match="^operator_damping_linear:"):
        Impedance(damping_linear=400.0).check_stable(DEFAULT)  # dt·d/m = 0.8
    Impedance().check_stable(DEFAULT)


def _no_coriolis(pose: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """A zero Coriolis model: it adds nothing but sends every step through the general form."""
    return np.zeros((6, 6))


@given(position=st.lists(st.floats(-0.15, 0.15), min_size=3, max_size=3).map(np.array),
       rotation=st.lists(st.floats(-0.7, 0.7), min_size=3, max_size=3).map(np.array),
       twist=st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6).map(np.array),
       wrench=st.lists(st.floats(-20.0, 20.0), min_size=6, max_size=6).map(np.array))
@settings(max_examples=60, deadline=None)
def test_the_scalar_free_step_equals_the_general_step(position, rotation, twist, wrench):
    """Inside the walls the scalar step runs; near and in them the general one. Both must give the
    same motion as the general form alone, over steps that cross the wall zones."""
    assume(np.linalg.norm(rotation) <= DEFAULT.max_angle)
    start = make_transform(exp3(rotation), position)
    fast, general = HapticMaster(DEFAULT, start), HapticMaster(DEFAULT, start, coriolis=_no_coriolis)
    fast.twist, general.twist = twist.copy(), twist.copy()
    for _ in range(40):
        fast.step(wrench[:3].tolist() + [0.1 * w for w in wrench[3:]], np.full(6, 0.5))
        general.step(wrench[:3].tolist() + [0.1 * w for w in wrench[3:]], np.full(6, 0.5))
        np.testing.assert_allclose(fast.pose, general.pose, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast.twist, general.twist, rtol=1e-12, atol=1e-12)
    assert fast.time == general.time


# -- the teleop operator: a person's twist drives the hand --------------------------------------
def _teleop_run(operator: TeleopOperator, master: HapticMaster, seconds: float, command=None,
                every: float = 0.05):
    """Run ``seconds`` of master time, the command re-sent every ``every`` s (as the Teleop panel
    does while a key is held); returns the master poses."""
    poses = []
    next_send = master.time
    for _ in range(int(round(seconds / master.parameters.dt))):
        if command is not None and master.time >= next_send:
            operator.command(master.time, command)
            next_send += every
        advance(master, operator, np.zeros(6))
        poses.append(master.pose.copy())
    return poses


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-0.08, 0.08), min_size=3, max_size=3), st.lists(st.floats(-0.8, 0.8), min_size=3,
                                                                                 max_size=3))
def test_teleop_hand_moves_at_the_commanded_twist(linear, angular):
    """Held at a twist within the limits, the hand moves at it once the impedance has caught up:
    the master's velocity is the command, within 1 % of the larger of its parts."""
    command = np.array(linear + angular)
    assume(np.linalg.norm(command[:3]) > 0.01 or np.linalg.norm(command[3:]) > 0.1)
    master = HapticMaster(MasterParameters(), np.eye(4))
    operator = TeleopOperator(master.pose)
    _teleop_run(operator, master, 0.6, command)
    expected = command.copy()  # within the limits, each part scaled down to its limit if beyond
    for part, limit in ((slice(0, 3), operator.max_speed), (slice(3, 6), operator.max_rate)):
        expected[part] *= min(1.0, limit / max(np.linalg.norm(command[part]), 1e-300))
    scale = np.array([max(np.linalg.norm(expected[:3]), 1e-3)] * 3 + [max(np.linalg.norm(expected[3:]), 1e-2)] * 3)
    assert np.all(np.abs(master.twist - expected) <= 0.01 * scale + 1e-4), (master.twist, expected)


def test_teleop_hand_stops_when_the_command_stops_coming():
    """The person lets go (no command for ``timeout``): the reference stops and the hand settles
    within the impedance's reach of where it was, never drifting on."""
    master = HapticMaster(MasterParameters(), np.eye(4))
    operator = TeleopOperator(master.pose, timeout=0.2)
    _teleop_run(operator, master, 0.5, [0.05, 0.0, 0.0, 0.0, 0.0, 0.3])
    let_go = master.pose.copy()
    settled = _teleop_run(operator, master, 2.0)
    reach = operator.impedance.max_force / operator.impedance.stiffness_linear
    travel = settled[-1][:3, 3] - let_go[:3, 3]
    assert 0.0 < travel[0] <= 0.05 * operator.timeout + reach  # what the timeout and the lag still carry
    assert np.linalg.norm(master.twist) < 1e-4 and np.linalg.norm(settled[-1] - settled[-100]) < 1e-6


def test_teleop_commands_are_saturated_and_garbage_is_refused():
    operator = TeleopOperator(np.eye(4), max_speed=0.1, max_rate=1.0)
    operator.command(0.0, [3.0, 4.0, 0.0, 0.0, 0.0, -10.0])
    np.testing.assert_allclose(operator.commanded(0.0), [0.06, 0.08, 0.0, 0.0, 0.0, -1.0])
    for bad in ([np.nan, 0, 0, 0, 0, 0], [0.0] * 5, [np.inf] * 6):
        with pytest.raises(ValueError, match="teleop command"):
            operator.command(0.1, bad)
    np.testing.assert_allclose(operator.commanded(0.1), [0.06, 0.08, 0.0, 0.0, 0.0, -1.0])  # unchanged
    assert not operator.commanded(0.0 + operator.timeout + 1e-9).any()


def test_teleop_reference_never_winds_up_against_a_wall_or_the_cue():
    """Driven into the workspace's end stop, and against a cue, the reference stays within the
    impedance's reach of the hand; reversed, the hand leaves the wall at once."""
    parameters = MasterParameters()
    master = HapticMaster(parameters, np.eye(4))
    operator = TeleopOperator(master.pose)
    impedance = operator.impedance
    reach = impedance.max_force / impedance.stiffness_linear
    next_send = 0.0
    for _ in range(5000):  # 5 s at 0.1 m/s towards +x: the wall at 0.15 m is met after 1.5 s
        if master.time >= next_send:
            operator.command(master.time, [0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
            next_send += 0.05
        advance(master, operator, np.array([-2.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        gap = operator.reference[:3, 3] - master.pose[:3, 3]
        assert np.linalg.norm(gap) <= reach + np.linalg.norm(master.twist[:3]) * parameters.dt + 1e-12  # one step on
    assert master.pose[0, 3] > parameters.workspace_upper[0] - parameters.wall_width
    poses = _teleop_run(operator, master, 0.3, [-0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert poses[-1][0, 3] < poses[0][0, 3] - 0.01  # away from the wall within 0.3 s
