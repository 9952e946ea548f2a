"""Run approach trials on one of two backends, both returning a :class:`.simulation.Trace`.

``simulation``: in one process with the nodes' core classes (:mod:`.simulation`); one robot
model and one TOV problem per trajectory, shared by the trials.

``session``: through the node system — one ``tov_session`` run per trial (four node
processes talking over DDS in their own domain, recorded to an MCAP bag). The trial is given
to it as parameter overrides: the start grasp as ``slave_arm.initial_joint_positions`` (the
IK solution on the experiments' branch), the intended grasp as ``tov_session.goal_grasp``,
the operator stiffness, the seed, the gradient form and, beyond the paper's cue, the
``tov_cue`` parameters of :class:`.simulation.Shaping` (``constraint``, ``suggest``, ``object``
and the gains: the node then runs its own suggestion search). The trace is read back from
the bag: ``H`` from ``/tov/cost`` as recorded, the joint velocity integral recomputed with the
core library at up to ``TRACE_POINTS`` recorded grasps, ``|f|`` from ``/master/cue_wrench``,
the master speeds from ``/master/twist`` within the run phase (``released_s`` to ``ended_s`` of
``summary.json``: a trial that ends by its duration is not seen settling in the shutdown), when the cue switched to the suggestion from
the cue's ``/diagnostics`` (``cue: suggestion``); the final grasp and its cost from ``summary.json``.

With ``suggest = global`` the simulation backend searches the suggestion once per trajectory
and object (:func:`..suggestion.suggest` from the scene's top-grasp configuration, the cue
node's default seed) and hands it to every trial.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..grasp_set import ObjectModel
from ..kinematics import RobotModel
from ..lie import make_transform, matrix_to_quaternion, quaternion_to_matrix
from ..path import load_path
from ..resources import robot_file
from ..scene import TOP_GRASP_Q
from ..suggestion import Descent, SearchSetup, suggest
from ..tov import TOVProblem
from . import simulation

BACKENDS = ("session", "simulation")
TRACE_POINTS = 400
STARTUP_ALLOWANCE_S = 120.0


@lru_cache(maxsize=1)
def viper() -> RobotModel:
    return RobotModel.from_urdf(robot_file("viper_s850"), "gripper")


@lru_cache(maxsize=None)
def _problem(trajectory: str) -> TOVProblem:
    return TOVProblem(viper(), load_path(trajectory), samples=simulation.SAMPLES)


@lru_cache(maxsize=None)
def suggestion(trajectory: str, object_name: str = "box", workers: int = 1) -> Descent | None:
    """The globally best admissible grasp of ``object_name`` for ``trajectory`` (``None``: no
    admissible grasp has a feasible joint path)."""
    setup = SearchSetup(str(robot_file("viper_s850")), "gripper", _problem(trajectory).path, simulation.SAMPLES,
                        ObjectModel.load(object_name), tuple(float(x) for x in TOP_GRASP_Q))
    return suggest(setup, workers).best


class Runner:
    """``runner(trial, trajectory, name) -> Trace``; ``work`` keeps the session bags."""

    def __init__(self, backend: str = "simulation", work: Path | None = None, suggestion_workers: int = 1):
        """``backend``: ``session`` (the node system, the CLI's default) or ``simulation``;
        ``suggestion_workers``: processes of the suggestion search (both backends)."""
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
        if backend == "session" and work is None:
            raise ValueError("the session backend needs a directory for its bags")
        self.backend = backend
        self.work = None if work is None else Path(work)
        self.suggestion_workers = int(suggestion_workers)

    def __call__(self, trial: simulation.Trial, trajectory: str, name: str) -> simulation.Trace:
        problem = _problem(trajectory)
        if self.backend == "simulation":
            if trial.shaping.cost != "tov":
                raise ValueError(f"the {trial.shaping.cost} cost runs through the node system only (--backend session)")
            best = None
            if trial.shaping.suggest == "global":
                best = suggestion(trajectory, trial.shaping.object, self.suggestion_workers)
                if best is None:
                    raise RuntimeError(f"no admissible grasp of {trial.shaping.object!r} has a joint path "
                                       f"along {trajectory}: nothing to suggest")
            return simulation.simulate(trial, viper(), problem.path, TOP_GRASP_Q, problem,
                                       None if best is None else best.grasp)
        return self._session(trial, trajectory, problem, self.work / name)

    # -- through tov_session ------------------------------------------------------------------
    def _session(self, trial: simulation.Trial, trajectory: str, problem: TOVProblem, bag: Path) -> simulation.Trace:
        q0 = simulation.start_configuration(viper(), problem.path.pose(0.0), trial.start_grasp, TOP_GRASP_Q)
        command = session_command(trial, trajectory, q0, bag, self.suggestion_workers)
        try:
            done = subprocess.run(command, capture_output=True, text=True,
                                  timeout=trial.duration + STARTUP_ALLOWANCE_S, env=dict(os.environ))
        except subprocess.TimeoutExpired:
            raise RuntimeError(f"tov_session did not finish within {trial.duration + STARTUP_ALLOWANCE_S:.0f} s "
                               f"(bag {bag})") from None
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["no message"])[-1]
            raise RuntimeError(f"tov_session exited with {done.returncode} for {bag.name}: {last}")
        return trace_from_bag(bag, problem)


def session_command(trial: simulation.Trial, trajectory: str, q0: np.ndarray, bag: Path,
                    suggestion_workers: int = 1) -> list[str]:
    """The ``tov_session`` command line of ``trial`` (same interpreter and package as this one)."""
    def numbers(values) -> str:
        return "[" + ", ".join(repr(float(v)) for v in values) + "]"

    command = [sys.executable, "-m", "tov_shared_control.session.cli",
               "--trajectory", trajectory, "--operator", "passive" if trial.goal_grasp is None else "goal",
               "--guidance", "on" if trial.guidance else "off", "--duration", repr(float(trial.duration)),
               "--bag", str(bag), "--seed", str(int(trial.seed)), "--quiet", "--no-plot",
               "--set", f"slave_arm.initial_joint_positions={numbers(q0)}",
               "--set", f"tov_cue.gradient={trial.gradient}"]
    if trial.goal_grasp is not None:
        goal = np.concatenate([trial.goal_grasp[:3, 3], matrix_to_quaternion(trial.goal_grasp[:3, :3])])
        command += ["--set", f"tov_session.goal_grasp={numbers(goal)}",
                    "--set", f"haptic_master.operator_stiffness_linear={trial.impedance.stiffness_linear!r}",
                    "--set", f"haptic_master.operator_stiffness_angular={trial.impedance.stiffness_angular!r}"]
    shaping = trial.shaping
    if not shaping.paper:
        # strings quoted: the session reads the values as YAML, where a bare off is false
        command += [item for name in ("constraint", "suggest", "object")
                    for item in ("--set", f"tov_cue.{name}={json.dumps(getattr(shaping, name))}")]
        command += [item for name in ("pull_gain", "pull_limit", "boundary_gain", "suggestion_gain", "suggestion_limit")
                    for item in ("--set", f"tov_cue.{name}={float(getattr(shaping, name))!r}")]
        if shaping.suggest == "global":
            command += ["--set", f"tov_cue.suggestion_workers={int(suggestion_workers)}"]
        if shaping.obstacles:
            command += ["--set", f"tov_cue.obstacles={json.dumps(shaping.obstacles)}",
                        "--set", f"tov_cue.cost={json.dumps(shaping.cost)}",
                        "--set", f"tov_cue.collision_weight={float(shaping.collision_weight)!r}"]
    return command


def trace_from_bag(bag: Path, problem: TOVProblem) -> simulation.Trace:
    from ..session.analysis import load_session, recompute_cost

    summary = json.loads((bag / "summary.json").read_text())
    data = load_session(bag)
    recomputed = recompute_cost(data, viper(), simulation.SAMPLES, max_points=TRACE_POINTS)
    trace = simulation.Trace()
    cue_index = np.searchsorted(data.cue_t, recomputed.t, side="right") - 1
    force = np.where(cue_index >= 0, np.linalg.norm(data.cue[np.maximum(cue_index, 0), :3], axis=-1)
                     if len(data.cue) else 0.0, 0.0)
    trace.t = [float(t) for t in recomputed.t]
    trace.H = [float(h) for h in recomputed.H_recorded]
    trace.joint_velocity_integral = [float(j) if np.isfinite(j) else float("inf")
                                     for j in recomputed.joint_velocity_integral]
    trace.force_norm = [float(f) for f in force]
    # the trial is the run phase: the start-up hold and the shutdown are not part of it
    released, ended = summary.get("released_s"), summary.get("ended_s")
    in_trial = np.ones(len(data.master_twist_t), dtype=bool)
    if released is not None:
        in_trial &= data.master_twist_t >= released
    if ended is not None:
        in_trial &= data.master_twist_t <= ended
    twist = data.master_twist[in_trial]
    trace.speed_t = [float(t) for t in data.master_twist_t[in_trial]]
    trace.linear_speed = [float(v) for v in np.linalg.norm(twist[:, :3], axis=-1)]
    trace.angular_speed = [float(w) for w in np.linalg.norm(twist[:, 3:], axis=-1)]
    trace.suggestion_t = next((float(t) for t, values in zip(data.diagnostics_t, data.diagnostics)
                               if values.get("cue") == "suggestion"), None)
    final = summary.get("final_grasp")
    if final is not None:
        trace.final_grasp = make_transform(quaternion_to_matrix(np.asarray(final["orientation"], dtype=float)),
                                           np.asarray(final["position"], dtype=float))
    trace.final_H = float(summary["H_end"]) if summary.get("H_end") is not None else float("inf")
    jvi = summary.get("joint_velocity_integral")
    trace.final_joint_velocity_integral = float(jvi) if jvi is not None else float("inf")
    return trace
