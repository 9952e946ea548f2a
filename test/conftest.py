"""Shared fixtures. Every test that touches DDS runs in its own ROS_DOMAIN_ID, localhost only."""
from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from tov_shared_control.geometry.kinematics import RobotModel
from tov_shared_control.resources import robot_file
from tov_shared_control.session.domain import claim_domain

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# Sessions and nodes in tests run at normal priority: several at once, real-time, would starve
# the test process and each other's start-up on a 2-core machine (docs/design.md §7).
os.environ["TOV_REALTIME"] = "off"
os.environ.setdefault("MPLBACKEND", "Agg")

# No deadline and no too_slow health check: both time the machine, and a loaded one fails them.
# A failing draw can be re-run: CI's draws are derived from each test (derandomize: every run
# draws the same examples), locally a failure is saved to .hypothesis/ and replayed first on the
# next run, and print_blob prints the @reproduce_failure line that replays it anywhere.
settings.register_profile("dev", deadline=None, print_blob=True, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("ci", settings.get_profile("dev"), derandomize=True)
settings.load_profile("ci" if "CI" in os.environ else "dev")  # CI runs with CI=true


@pytest.fixture
def ros_domain(monkeypatch):
    """A DomainLease for this test; ROS_DOMAIN_ID is set in os.environ for its duration."""
    lease = claim_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(lease.domain_id))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    yield lease
    lease.release()


@pytest.fixture(scope="session")
def viper() -> RobotModel:
    return RobotModel.from_urdf(robot_file("viper_s850"), "gripper")


@pytest.fixture(scope="session")
def planar() -> RobotModel:
    return RobotModel.from_urdf(robot_file("planar_2link"), "gripper")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
