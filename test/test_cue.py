"""CueShaper: gains and frames against a hand computation, saturation, rate limit, fault ramp, fuzz."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from tov_shared_control.contract import INVALID_INPUT, NO_GRADIENT, OK, STALE
from tov_shared_control.teleop.cue import FAULT_RAMP_CYCLES, CueSettings, CueShaper

DT = 0.004
# Written out by hand: 90° about z (gripper in world) and 90° about x (master_base in world).
RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
RX90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
LOOSE = dict(max_force=1e6, max_torque=1e6, max_force_rate=1e12, max_torque_rate=1e12)


def test_gains_and_frames_match_a_hand_computation():
    shaper = CueShaper(CueSettings(gain_force=2.0, gain_torque=0.5, master_rotation=RX90, **LOOSE))
    gradient = np.array([1.0, 2.0, 3.0, -1.0, 0.5, 2.0])
    # rRg g_v = (-2, 1, 3); mRr = RX90ᵀ maps (a, b, c) -> (a, c, -b): (-2, 3, -1); times -2:
    expected_force = np.array([4.0, -6.0, 2.0])
    # rRg g_ω = (-0.5, -1, 2) -> (-0.5, 2, 1); times -0.5:
    expected_torque = np.array([0.25, -1.0, -0.5])
    out = shaper.update(gradient, RZ90, DT)
    assert out.state == OK and not out.saturated and not out.rate_limited
    np.testing.assert_allclose(out.wrench, np.concatenate([expected_force, expected_torque]), atol=1e-12)


def test_default_master_frame_is_world():
    shaper = CueShaper(CueSettings(gain_force=1.0, gain_torque=1.0, **LOOSE))
    out = shaper.update(np.array([1.0, 0, 0, 0, 0, 1.0]), np.eye(3), DT)
    np.testing.assert_allclose(out.wrench, [-1, 0, 0, 0, 0, -1], atol=1e-15)


def test_saturation_keeps_the_direction_and_caps_the_norm():
    cue = CueSettings(gain_force=1.0, gain_torque=1.0, max_force=2.0, max_torque=0.1,
                      max_force_rate=1e12, max_torque_rate=1e12)
    gradient = np.array([30.0, -40.0, 0.0, 0.0, 3.0, 4.0])
    out = CueShaper(cue).update(gradient, np.eye(3), DT)
    assert out.saturated
    np.testing.assert_allclose(out.wrench[:3], [-1.2, 1.6, 0.0], atol=1e-12)
    np.testing.assert_allclose(out.wrench[3:], [0.0, -0.06, -0.08], atol=1e-12)


def test_huge_finite_gradient_saturates_along_its_direction():
    cue = CueSettings(gain_force=1e3, gain_torque=1e3, max_force=2.0, max_torque=1.0,
                      max_force_rate=1e12, max_torque_rate=1e12)
    gradient = np.array([1e308, 1e308, 0.0, -1e308, 0.0, 0.0])
    out = CueShaper(cue).update(gradient, np.eye(3), DT)
    np.testing.assert_allclose(out.wrench[:3], [-np.sqrt(2), -np.sqrt(2), 0.0], rtol=1e-12)
    np.testing.assert_allclose(out.wrench[3:], [1.0, 0.0, 0.0], rtol=1e-12)


def test_rate_limit_bounds_every_change():
    cue = CueSettings(gain_force=1.0, gain_torque=1.0, max_force=3.0, max_torque=1.0,
                      max_force_rate=100.0, max_torque_rate=10.0)
    shaper = CueShaper(cue)
    gradient = np.array([0.0, 0.0, -3.0, 1.0, 0.0, 0.0])  # target f = (0, 0, 3), τ = (-1, 0, 0)
    forces = [np.zeros(3)]
    for _ in range(20):
        out = shaper.update(gradient, np.eye(3), DT)
        forces.append(out.wrench[:3])
    steps = np.linalg.norm(np.diff(forces, axis=0), axis=1)
    # 100 N/s · 4 ms = 0.4 N per cycle: 7 full steps, then the rest (0.2 N), then none.
    np.testing.assert_allclose(steps[:7], 0.4, rtol=1e-12)
    np.testing.assert_allclose(steps[7], 0.2, rtol=1e-9)
    np.testing.assert_allclose(forces[-1], [0, 0, 3.0], atol=1e-12)
    # torque: 10 N·m/s · 4 ms = 0.04 per cycle → after 20 cycles 0.8 of the way to 1.
    np.testing.assert_allclose(shaper.wrench[3:], [-0.8, 0.0, 0.0], atol=1e-12)


def _saturated_shaper() -> CueShaper:
    cue = CueSettings(gain_force=1.0, gain_torque=1.0, max_force=3.0, max_torque=0.5,
                      max_force_rate=50.0, max_torque_rate=5.0)
    shaper = CueShaper(cue)
    for _ in range(200):
        shaper.update(np.array([-10.0, 0.0, 0.0, 0.0, -10.0, 0.0]), np.eye(3), DT)
    np.testing.assert_allclose(shaper.wrench, [3.0, 0, 0, 0, 0.5, 0], atol=1e-12)
    return shaper


@pytest.mark.parametrize("gradient, rotation, state, reported", [
    (None, None, STALE, STALE),
    (None, np.eye(3), "ik_failed", "ik_failed"),
    (None, np.eye(3), OK, NO_GRADIENT),
    (np.array([np.nan, 0, 0, 0, 0, 0]), np.eye(3), OK, INVALID_INPUT),
    (np.array([np.inf, 0, 0, 0, 0, 0]), np.eye(3), OK, INVALID_INPUT),
    (np.ones(6), np.full((3, 3), np.nan), OK, INVALID_INPUT),
    (np.ones(6), 2.0 * np.eye(3), OK, INVALID_INPUT),
    (np.ones(6), -np.eye(3), OK, INVALID_INPUT),
    (np.ones(5), np.eye(3), OK, INVALID_INPUT),
])
def test_faults_ramp_the_wrench_to_zero_within_two_cycles(gradient, rotation, state, reported):
    shaper = _saturated_shaper()
    before = np.linalg.norm(shaper.wrench[:3])
    first = shaper.update(gradient, rotation, DT, state)
    assert first.state == reported
    # a ramp, not a step: the first fault cycle is half way, the second is zero
    assert 0.0 < np.linalg.norm(first.wrench[:3]) <= before / 2 + 1e-12
    assert np.linalg.norm(first.wrench[3:]) > 0.0
    for _ in range(FAULT_RAMP_CYCLES - 1):
        last = shaper.update(gradient, rotation, DT, state)
    assert np.array_equal(last.wrench, np.zeros(6))
    assert shaper.update(gradient, rotation, DT, state).state == reported


def test_recovers_rate_limited_after_a_fault():
    shaper = _saturated_shaper()
    for _ in range(3):
        shaper.update(None, None, DT, STALE)
    out = shaper.update(np.array([-10.0, 0.0, 0.0, 0.0, 0.0, 0.0]), np.eye(3), DT)
    assert out.state == OK and out.rate_limited
    np.testing.assert_allclose(out.wrench[:3], [50.0 * DT, 0, 0], atol=1e-12)


def test_lowering_a_limit_at_run_time_applies_at_once():
    shaper = _saturated_shaper()
    shaper.configure(shaper.settings.with_changes(max_force=1.0))
    out = shaper.update(np.array([-10.0, 0.0, 0.0, 0.0, 0.0, 0.0]), np.eye(3), DT)
    assert np.linalg.norm(out.wrench[:3]) <= 1.0 + 1e-12


@pytest.mark.parametrize("field, value", [
    ("gain_force", -1.0), ("gain_torque", np.nan), ("max_force", 0.0), ("max_torque", -1.0),
    ("max_force_rate", np.inf), ("max_torque_rate", 0.0), ("master_rotation", 2 * np.eye(3)),
])
def test_bad_settings_are_refused_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        CueSettings(**{field: value})


garbage = st.floats(allow_nan=True, allow_infinity=True, width=64)
unit_quaternions = arrays(float, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1)


def _rotation(q: np.ndarray) -> np.ndarray:
    from tov_shared_control.geometry.lie import quaternion_to_matrix
    return quaternion_to_matrix(q / np.linalg.norm(q))


@settings(max_examples=150, deadline=None)
@given(steps=st.lists(st.tuples(
    st.one_of(st.none(), arrays(float, 6, elements=garbage),
              arrays(float, 6, elements=st.floats(-1e300, 1e300))),
    st.one_of(st.none(), unit_quaternions.map(_rotation), arrays(float, (3, 3), elements=garbage)),
    st.one_of(st.just(DT), garbage),
    st.sampled_from([OK, STALE, "ik_failed"])), min_size=1, max_size=30),
    master=unit_quaternions.map(_rotation),
    gains=st.tuples(st.floats(0, 1e6), st.floats(0, 1e6)))
def test_fuzz_output_is_finite_and_within_limits(steps, master, gains):
    cue = CueSettings(gain_force=gains[0], gain_torque=gains[1], max_force=3.0, max_torque=0.4,
                      max_force_rate=40.0, max_torque_rate=4.0, master_rotation=master)
    shaper = CueShaper(cue)
    previous = np.zeros(6)
    for gradient, rotation, dt, state in steps:
        out = shaper.update(gradient, rotation, dt, state)
        assert np.all(np.isfinite(out.wrench)) and np.all(np.isfinite(out.target))
        assert np.linalg.norm(out.wrench[:3]) <= cue.max_force * (1 + 1e-12)
        assert np.linalg.norm(out.wrench[3:]) <= cue.max_torque * (1 + 1e-12)
        # per cycle at most the rate limit, or half the fault-start wrench while ramping out
        step_dt = dt if np.isfinite(dt) and dt > 0 else 0.0
        bound_force = max(cue.max_force_rate * step_dt, cue.max_force / FAULT_RAMP_CYCLES)
        assert np.linalg.norm(out.wrench[:3] - previous[:3]) <= bound_force * (1 + 1e-9) + 1e-12
        previous = out.wrench
