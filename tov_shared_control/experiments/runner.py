"""Run approach trials on one of two backends, both returning a :class:`.simulation.Trace`.

Both run the trials in a :class:`..grasps.scene.Scene` (the object start, the trajectories, the arm's
seed configuration).

``simulation``: in one process with the nodes' core classes (:mod:`.simulation`); one robot
model and one TOV problem per trajectory, shared by the trials.

``session``: through the node system — one ``tov_session`` run per trial (four node
processes talking over DDS in their own domain, recorded to an MCAP bag). The trial is given
to it as parameter overrides: the start grasp as ``slave_arm.initial_joint_positions`` (the
IK solution on the experiments' branch), the intended grasp as ``tov_session.goal_grasp``,
the operator (goal or regrasp, with the re-grasping operator's settings), its stiffness, the
seed, the gradient form, the scene's trajectory as a path file and, beyond the paper's cue, the
``tov_cue`` parameters of :class:`.simulation.Shaping` (``constraint``, ``suggest``, ``object``
and the gains: the node then runs its own suggestion search). The trace is read back from
the bag: ``H`` from ``/tov/cost`` as recorded, the joint velocity integral recomputed with the
core library at up to ``TRACE_POINTS`` recorded grasps, ``|f|`` from ``/master/cue_wrench``,
the master speeds from ``/master/twist`` within the run phase (``released_s`` to ``ended_s`` of
``summary.json``: a trial that ends by its duration is not seen settling in the shutdown), when
the cue switched to the suggestion from the cue's ``/diagnostics`` (``cue: suggestion``); the
final grasp and its joint velocity integral from ``summary.json``; the largest recorded ``|f|``
over the whole bag (``max_cue_force``), the slave's last joint values (``q_final``), H and the
status of the final grasp's joint path from them, and the lost motion ``|Δp_M − Δp_g|`` (the
experiments couple with Λ = I, rRm = I, so the gripper should move exactly as the master)
between the operator's release (``summary.json``'s ``released_s``) and the end, from
``/master/pose`` and ``/slave/gripper_pose``.

With ``suggest = global`` the simulation backend searches the suggestion once per trajectory
and object (:func:`..grasps.suggestion.suggest` from the scene's top-grasp configuration, the cue
node's default seed) and hands it to every trial.
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict
import subprocess
import sys
from functools import lru_cache
from pathlib import Path
from typing import Iterable

import numpy as np

from ..contract import DIAGNOSTICS_TOPICS, MASTER_POSE, SLAVE_ARM
from ..grasps.grasp_set import ObjectModel
from ..geometry.kinematics import RobotModel
from ..geometry.lie import make_transform, matrix_to_quaternion, quaternion_to_matrix
from ..resources import robot_file
from ..nodes.conversions import joint_state_to_q, pose_stamped_to_matrix
from ..grasps.scene import ORIGINAL, Scene
from ..teleop.slave import GUARD_REFUSALS, SlaveStatus
from ..grasps.suggestion import Descent, SearchSetup, suggest
from ..costs.tov import TOVProblem
from . import simulation

BACKENDS = ("session", "simulation")
TRACE_POINTS = 400
STARTUP_ALLOWANCE_S = 120.0


@lru_cache(maxsize=1)
def viper() -> RobotModel:
    return RobotModel.from_urdf(robot_file("viper_s850"), "gripper")


_PROBLEMS: dict[tuple[str, str], TOVProblem] = {}
_SUGGESTIONS: dict[tuple, Descent | None] = {}


def problem_of(scene: Scene, trajectory: str) -> TOVProblem:
    """The TOV problem of ``trajectory`` in ``scene`` (one per scene and trajectory)."""
    key = (scene.name, trajectory)
    if key not in _PROBLEMS:
        _PROBLEMS[key] = TOVProblem(viper(), scene.path(trajectory), samples=simulation.SAMPLES)
    return _PROBLEMS[key]


def suggestion(scene: Scene, trajectory: str, object_name: str = "box", workers: int = 1) -> Descent | None:
    """The globally best admissible grasp of ``object_name`` for ``trajectory`` (``None``: no
    admissible grasp has a feasible joint path)."""
    key = (scene.name, trajectory, object_name)
    if key not in _SUGGESTIONS:
        setup = SearchSetup(str(robot_file("viper_s850")), "gripper", scene.path(trajectory), simulation.SAMPLES,
                            ObjectModel.load(object_name), tuple(float(x) for x in scene.arm_seed_configuration))
        _SUGGESTIONS[key] = suggest(setup, workers).best
    return _SUGGESTIONS[key]


class Runner:
    """``runner(trial, trajectory, name) -> Trace``; ``work`` keeps the session bags."""

    def __init__(self, backend: str = "simulation", work: Path | None = None, suggestion_workers: int = 1,
                 scene: Scene | None = None, resume: bool = False, startup_timeout: float | None = None):
        """``backend``: ``session`` (the node system, the CLI's default) or ``simulation``;
        ``suggestion_workers``: processes of the suggestion search (both backends); ``scene``:
        default ``original``; ``resume``: a trial whose bag already holds a successful session
        is read back instead of run again (a run cut short goes on where it stopped);
        ``startup_timeout``: the sessions' ``startup_timeout_s`` (default: the session's)."""
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
        if backend == "session" and work is None:
            raise ValueError("the session backend needs a directory for its bags")
        self.backend = backend
        self.work = None if work is None else Path(work)
        self.suggestion_workers = int(suggestion_workers)
        self.scene = scene or Scene.original()
        self.resume = bool(resume)
        self.startup_timeout = startup_timeout
        self._path_files: dict[str, Path] | None = None

    def path_spec(self, trajectory: str) -> str:
        """What ``tov_session --trajectory`` gets: the name in the original scene, else a file."""
        if self.scene.name == ORIGINAL:
            return trajectory
        if self._path_files is None:
            self._path_files = self.scene.write_paths(self.work / "scene")
        return str(self._path_files[trajectory])

    def __call__(self, trial: simulation.Trial, trajectory: str, name: str, history: bool = True) -> simulation.Trace:
        """``history``: also the trace along time (the session backend recomputes the joint velocity
        integral along the recorded grasps); without, only the final figures."""
        problem = problem_of(self.scene, trajectory)
        if self.backend == "simulation":
            if trial.shaping.cost != "tov":
                raise ValueError(f"the {trial.shaping.cost} cost runs through the node system only (--backend session)")
            best = None
            if trial.shaping.suggest == "global":
                best = suggestion(self.scene, trajectory, trial.shaping.object, self.suggestion_workers)
                if best is None:
                    raise RuntimeError(f"no admissible grasp of {trial.shaping.object!r} has a joint path "
                                       f"along {trajectory}: nothing to suggest")
            return simulation.simulate(trial, viper(), problem.path, self.scene.arm_seed_configuration, problem,
                                       None if best is None else best.grasp)
        return self._session(trial, trajectory, problem, self.work / name, history)

    # -- through tov_session ------------------------------------------------------------------
    def _session(self, trial: simulation.Trial, trajectory: str, problem: TOVProblem, bag: Path,
                 history: bool) -> simulation.Trace:
        if self.resume and _succeeded(bag):
            return trace_from_bag(bag, problem, history)
        q0 = simulation.start_configuration(viper(), problem.path.pose(0.0), trial.start_grasp,
                                            self.scene.arm_seed_configuration)
        command = session_command(trial, self.path_spec(trajectory), q0, bag, self.suggestion_workers)
        allowance = STARTUP_ALLOWANCE_S
        if self.startup_timeout is not None:
            command += ["--set", f"tov_session.startup_timeout_s={float(self.startup_timeout)!r}"]
            allowance = max(allowance, 2 * self.startup_timeout + 30.0)
        try:
            done = subprocess.run(command, capture_output=True, text=True,
                                  timeout=trial.duration + allowance, env=dict(os.environ))
        except subprocess.TimeoutExpired:
            raise RuntimeError(f"tov_session did not finish within {trial.duration + STARTUP_ALLOWANCE_S:.0f} s "
                               f"(bag {bag})") from None
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["no message"])[-1]
            raise RuntimeError(f"tov_session exited with {done.returncode} for {bag.name}: {last}")
        return trace_from_bag(bag, problem, history)


def _succeeded(bag: Path) -> bool:
    """A session ran to its end in ``bag`` (summary with exit code 0)."""
    try:
        return json.loads((bag / "summary.json").read_text()).get("exit_code") == 0
    except (OSError, ValueError):
        return False


def session_command(trial: simulation.Trial, trajectory: str, q0: np.ndarray, bag: Path,
                    suggestion_workers: int = 1) -> list[str]:
    """The ``tov_session`` command line of ``trial`` (same interpreter and package as this one)."""
    def numbers(values) -> str:
        return "[" + ", ".join(repr(float(v)) for v in values) + "]"

    command = [sys.executable, "-m", "tov_shared_control.session.cli",
               "--trajectory", trajectory, "--operator", "passive" if trial.goal_grasp is None else trial.operator,
               "--guidance", "on" if trial.guidance else "off", "--duration", repr(float(trial.duration)),
               "--bag", str(bag), "--seed", str(int(trial.seed)), "--quiet", "--no-plot",
               "--set", f"slave_arm.initial_joint_positions={numbers(q0)}",
               "--set", f"tov_cue.gradient={trial.gradient}"]
    if trial.goal_grasp is not None:
        goal = np.concatenate([trial.goal_grasp[:3, 3], matrix_to_quaternion(trial.goal_grasp[:3, :3])])
        command += ["--set", f"tov_session.goal_grasp={numbers(goal)}",
                    "--set", f"haptic_master.operator_stiffness_linear={trial.impedance.stiffness_linear!r}",
                    "--set", f"haptic_master.operator_stiffness_angular={trial.impedance.stiffness_angular!r}"]
        if trial.operator == "regrasp":
            command += ["--set", f"haptic_master.regrasp_object={json.dumps(trial.regrasp_object)}"]
            command += [item for name, value in asdict(trial.regrasp).items()
                        for item in ("--set", f"haptic_master.regrasp_{name}={float(value)!r}")]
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


def trace_from_bag(bag: Path, problem: TOVProblem, history: bool = True) -> simulation.Trace:
    from ..session.analysis import load_session, recompute_cost

    summary = json.loads((bag / "summary.json").read_text())
    data = load_session(bag)
    trace = simulation.Trace()
    if history:
        _history(trace, data, recompute_cost(data, viper(), simulation.SAMPLES, max_points=TRACE_POINTS), summary)
    final = summary.get("final_grasp")
    if final is not None:
        trace.final_grasp = make_transform(quaternion_to_matrix(np.asarray(final["orientation"], dtype=float)),
                                           np.asarray(final["position"], dtype=float))
    jvi = summary.get("joint_velocity_integral")
    trace.final_joint_velocity_integral = float(jvi) if jvi is not None else float("inf")
    trace.max_cue_force = float(np.max(np.linalg.norm(data.cue[:, :3], axis=-1))) if len(data.cue) else 0.0
    if data.joint_states:
        trace.q_final = joint_state_to_q(data.joint_states[-1], viper())
    trace.lost_motion = lost_motion_from_bag(bag, data)
    window = summary.get("released_s"), summary.get("ended_s")
    changes = slave_status_changes(bag)  # one pass over the bag's diagnostics for both times
    trace.refused_time = status_time(changes, data, GUARD_REFUSALS, *window)
    trace.halted_time = status_time(changes, data, (SlaveStatus.STALE_COMMAND,), *window)
    if trace.final_grasp is None or trace.q_final is None:
        trace.status = "no_grasp"
        trace.final_H = float(summary["H_end"]) if summary.get("H_end") is not None else float("inf")
    else:  # as the summary's joint velocity integral: the last /tov/cost may predate the arm's last motion
        final = problem.evaluate(trace.final_grasp, trace.q_final)
        trace.status, trace.final_H = final.status, final.H
    return trace


def _history(trace: simulation.Trace, data, recomputed, summary: dict) -> None:
    """The trace along time: H as recorded, the joint velocity integral recomputed, |f|, speeds."""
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


def slave_status_changes(bag: Path) -> list[tuple[int, str]]:
    """``(receive time ns, status)`` of every ``/diagnostics`` report of the slave in ``bag``."""
    from ..session.bag import node_status, read_messages

    changes = []
    for _, t, message in read_messages(bag, DIAGNOSTICS_TOPICS):
        status = node_status(message, SLAVE_ARM)
        if status is not None:
            changes.append((t, next((kv.value for kv in status.values if kv.key == "status"), "")))
    return changes


def status_time(changes: list[tuple[int, str]], data, statuses: Iterable[SlaveStatus], released_s: float | None,
                ended_s: float | None) -> float:
    """Time (s) between the release and the end of the run in which the slave's status (its
    reports ``changes``, :func:`slave_status_changes`) was one of ``statuses``: it reports on
    every change of status, so a status holds until its next report."""
    start = data.start_ns + int(1e9 * (released_s or 0.0))
    end = data.start_ns + int(1e9 * ended_s) if ended_s is not None else data.end_ns
    wanted = {status.value for status in statuses}
    total = 0
    for (t, status), (t_next, _) in zip(changes, changes[1:] + [(end, "")]):
        if status in wanted:
            total += max(0, min(t_next, end) - max(t, start))
    return total / 1e9


def lost_motion_from_bag(bag: Path, data) -> float:
    """``|Δp_M − Δp_g|`` [m] from the first master pose of the bag to the end.

    Not from the release: the session holds both at rest until then, but the operator may start
    before the release is recorded (the parameter reply comes back later), and the gripper a
    loop latency behind the moving master would count as lost."""
    from ..session.bag import read_messages

    master = [(t, pose_stamped_to_matrix(m, MASTER_POSE)[:3, 3]) for _, t, m in read_messages(bag, (MASTER_POSE,))]
    gripper_t = data.start_ns + (np.asarray(data.gripper_t) * 1e9).astype(np.int64)
    after = np.nonzero(gripper_t >= master[0][0])[0] if master else np.zeros(0, dtype=int)
    if len(master) < 2 or len(after) < 2:
        return float("nan")
    moved_master = master[-1][1] - master[0][1]
    moved_gripper = data.gripper_poses[after[-1]][:3, 3] - data.gripper_poses[after[0]][:3, 3]
    return float(np.linalg.norm(moved_master - moved_gripper))
