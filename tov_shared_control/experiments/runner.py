"""Run approach trials: in one process (:mod:`.simulation`) — one robot model and one TOV
problem per trajectory, shared by the trials."""
from __future__ import annotations

from functools import lru_cache

from ..kinematics import RobotModel
from ..path import load_path
from ..resources import robot_file
from ..scene import TOP_GRASP_Q
from ..tov import TOVProblem
from . import simulation

BACKENDS = ("simulation",)


@lru_cache(maxsize=1)
def viper() -> RobotModel:
    return RobotModel.from_urdf(robot_file("viper_s850"), "gripper")


@lru_cache(maxsize=None)
def _problem(trajectory: str) -> TOVProblem:
    return TOVProblem(viper(), load_path(trajectory), samples=simulation.SAMPLES)


def run_trial(trial: simulation.Trial, trajectory: str) -> simulation.Trace:
    problem = _problem(trajectory)
    return simulation.simulate(trial, viper(), problem.path, TOP_GRASP_Q, problem)
