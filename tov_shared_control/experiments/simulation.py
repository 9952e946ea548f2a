"""One shared-control trial simulated in one process with the classes the nodes run.

The loop is the node system's data flow, at the node rates, without DDS:

* ``haptic_master``: :class:`~..master.HapticMaster` (eq. 22) at ``MASTER_RATE`` with the
  operator model (:class:`~..master.PassiveOperator`, :class:`~..master.GoalOperator` or
  :class:`~..regrasp.RegraspOperator`, who feels the cue) and the latest cue wrench held
  between cue cycles;
* ``slave_arm``: :class:`~..slave.SlaveArm` (eq. 23) at ``SLAVE_RATE``, commanded by the
  master twist of every master step (its interval moves the drift correction's reference; the
  node gets the mean twist of every two steps, 500 Hz, which moves that reference the same way
  and differs only in the feed-forward the slave holds between twists);
* ``tov_cue``: at ``CUE_RATE``, the grasp ``oTg = rTo(0)⁻¹ rTg`` of the current gripper pose
  (the node's cycle takes each gripper pose of the slave's 250 Hz stream),
  :meth:`~..tov.TOVProblem.evaluate` with the arm's configuration as the start of the joint
  path (warm-started from the previous cycle) and :class:`~..cue.CueShaper` (eq. 21);
  what it renders is :func:`~..cue.descent_gradient` (∇H, or the way back into the joint
  limits); with guidance off the shaper gets no gradient (``guidance_off``) and renders zero.
  Beyond the paper, the node's own :class:`~..shaping.CueShaping` (``constraint`` /
  ``suggest``): ∇H projected onto the object's admissible grasps, or the spring to a
  ``suggestion`` (the grasp the node's global search finds, computed before the trial: the
  node's search runs in the background and its spring starts once the search is done).

Redundant arm (docs/design.md §8): with ``slave.nullspace_gain > 0`` the slave gets the
null-space gradient ``∇_N H`` of each cue cycle's evaluation (the grasp it holds, its
configuration as the start of the path); the ``slave_arm`` node computes the same quantity
itself, in a worker thread at ``NULLSPACE_PERIOD`` with ``NULLSPACE_SAMPLES`` samples.

The object stays at the path start ``rTo(0)`` during the approach. A goal operator aims at a
grasp ``oTg*``; it is mapped to the master pose that puts the gripper there under the
velocity coupling, as the session maps it (:func:`~..slave.master_displacement`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..contract import GUIDANCE_OFF, OK
from ..teleop.cue import CueSettings, CueShaper, descent_gradient
from ..grasps.grasp_set import ObjectModel
from ..geometry.ik import PathIK
from ..geometry.kinematics import RobotModel
from ..geometry.lie import inverse
from ..teleop.master import GoalOperator, HapticMaster, Impedance, MasterParameters, PassiveOperator, displaced
from ..geometry.path import ObjectPath
from ..costs.redundant import MinimumNormPathIK
from ..teleop.regrasp import RegraspOperator, RegraspSettings, coupling_for
from ..teleop.shaping import CueShaping
from ..teleop.slave import GUARD_REFUSALS, SlaveArm, SlaveSettings, SlaveStatus, master_displacement
from ..costs.tov import TOVProblem

MASTER_RATE = 1000.0
SLAVE_RATE = 500.0  # the slave_arm node's default rate
CUE_RATE = 250.0  # the tov_cue node's default rate
SAMPLES = 100


OPERATORS = ("goal", "regrasp")


@dataclass(frozen=True)
class Shaping(CueShaping):
    """The ``tov_cue`` parameters a trial sets beyond the paper: the node's shaping (the core's
    :class:`~..shaping.CueShaping`) and the cost it descends (same names, the node's defaults)."""

    obstacles: str = ""
    cost: str = "tov"
    collision_weight: float = 10.0

    @property
    def paper(self) -> bool:
        """The paper's cue: ∇H as it is, no obstacles."""
        return super().paper and not self.obstacles and self.cost == "tov"


@dataclass(frozen=True)
class Trial:
    """One approach: the start grasp (where the gripper is at t = 0), the operator and the cue."""

    start_grasp: np.ndarray
    duration: float
    guidance: bool = True
    goal_grasp: np.ndarray | None = None
    """``None``: passive operator (follows the cues); a 4x4 ``oTg``: goal operator."""
    impedance: Impedance = Impedance()
    gradient: str = "exact"
    cue: CueSettings = CueSettings()
    master: MasterParameters = MasterParameters()
    slave: SlaveSettings = SlaveSettings()
    seed: int = 0
    shaping: Shaping = Shaping()
    operator: str = "goal"
    """With a ``goal_grasp``: ``goal`` or ``regrasp`` (:class:`~..regrasp.RegraspOperator` of
    ``regrasp_object``, starting at the same intent)."""
    regrasp: RegraspSettings = RegraspSettings()
    regrasp_object: str = "box"

    def __post_init__(self) -> None:
        if self.operator not in OPERATORS:
            raise ValueError(f"operator must be one of {OPERATORS}, got {self.operator!r}")


@dataclass
class Trace:
    """The trial along time at the cue rate, and its final grasp."""

    t: list[float] = field(default_factory=list)
    H: list[float] = field(default_factory=list)
    joint_velocity_integral: list[float] = field(default_factory=list)
    force_norm: list[float] = field(default_factory=list)
    speed_t: list[float] = field(default_factory=list)
    """Times of the master speeds (its own time base: the session records them apart)."""
    linear_speed: list[float] = field(default_factory=list)
    angular_speed: list[float] = field(default_factory=list)
    suggestion_t: float | None = None
    """When the spring to the global suggestion took over the cue (speed_t's time base)."""
    final_grasp: np.ndarray | None = None
    final_H: float = float("inf")
    final_joint_velocity_integral: float = float("inf")
    max_cue_force: float = 0.0
    """Largest |f| rendered over the trial (N)."""
    q_final: np.ndarray | None = None
    """The slave's joint values at the end."""
    lost_motion: float = float("nan")
    """``|Δp_M − Δp_g|`` over the trial (m): master motion the gripper did not follow (Λ = I, rRm = I)."""
    refused_time: float = float("nan")
    """Time (s) the slave's guards refused motion on purpose over the trial (singular stop, joint
    limit): lost motion that is the guards' doing, not a stall's."""
    halted_time: float = float("nan")
    """Time (s) the slave stood halted on a stale command over the trial: a stall of the twists
    longer than ``command_timeout``, whose motion the drift correction does not make up."""
    status: str = "no_grasp"
    """Status of the final grasp's joint path from ``q_final``."""


def start_configuration(robot: RobotModel, object_start: np.ndarray, grasp: np.ndarray,
                        seed_configuration: np.ndarray) -> np.ndarray:
    """The arm configuration with the gripper at ``object_start · grasp``, on the seed's branch."""
    ik = MinimumNormPathIK(robot) if robot.nq > 6 else PathIK(robot)
    q, _, _, _, converged, _ = ik.newton(seed_configuration[None], (object_start @ grasp)[None])
    if not converged[0]:
        raise ValueError("the start grasp is not reachable from the seed configuration")
    return q[0]


def master_goal(gripper_start: np.ndarray, gripper_goal: np.ndarray, master_start: np.ndarray,
                coupling: SlaveSettings) -> np.ndarray:
    """The master pose that brings the gripper from ``gripper_start`` to ``gripper_goal``: the
    session's own mapping (:func:`..teleop.slave.master_displacement`) applied to the master's start."""
    return displaced(master_start, *master_displacement(gripper_start, gripper_goal, coupling))


def simulate(trial: Trial, robot: RobotModel, path: ObjectPath, q_seed: np.ndarray,
             problem: TOVProblem | None = None, suggestion: np.ndarray | None = None,
             cue_rate: float = CUE_RATE) -> Trace:
    """Run ``trial`` for ``trial.duration`` seconds of simulated time; ``suggestion``: the
    globally best admissible grasp ``oTg`` for ``trial.shaping.suggest = global``; ``cue_rate``:
    the cue node's rate (a divisor of ``MASTER_RATE``)."""
    problem = problem or TOVProblem(robot, path, samples=SAMPLES)
    if trial.shaping.suggest == "global" and suggestion is None:
        raise ValueError("suggest = global needs the suggested grasp")
    model = None if trial.shaping.paper else ObjectModel.load(trial.shaping.object)
    object_start = path.pose(0.0)
    slave = SlaveArm(robot, start_configuration(robot, object_start, trial.start_grasp, q_seed), trial.slave)
    master = HapticMaster(trial.master)
    if trial.goal_grasp is None:
        operator = PassiveOperator()
    else:
        goal = master_goal(slave.tip_pose, object_start @ trial.goal_grasp, master.pose, trial.slave)
        if trial.operator == "regrasp":
            coupling = coupling_for(inverse(object_start) @ slave.tip_pose, master.pose, object_start)
            operator = RegraspOperator(goal, ObjectModel.load(trial.regrasp_object), coupling, trial.impedance,
                                       trial.regrasp, seed=trial.seed)
        else:
            operator = GoalOperator(goal, trial.impedance, seed=trial.seed)
    shaper = CueShaper(trial.cue)
    slave_every = int(round(MASTER_RATE / SLAVE_RATE))
    cue_every = int(round(MASTER_RATE / cue_rate))
    null_space = trial.slave.nullspace_gain > 0.0
    steps = int(round(trial.duration * MASTER_RATE))
    dt_slave, dt_cue = slave_every / MASTER_RATE, cue_every / MASTER_RATE
    object_inverse = inverse(object_start)
    trace, previous, wrench, refused_steps, halted_steps = Trace(), None, np.zeros(6), 0, 0
    master_start, gripper_start = master.pose[:3, 3].copy(), slave.tip_pose[:3, 3].copy()
    if suggestion is not None:
        trace.suggestion_t = 0.0
    for k in range(steps + 1):
        time = k / MASTER_RATE
        if k % cue_every == 0:
            grasp = object_inverse @ slave.tip_pose
            mode = trial.gradient if trial.guidance else ("exact" if null_space else "none")
            result = problem.evaluate(grasp, slave.q, mode, warm_start=previous)
            previous = result if np.isfinite(result.H) else None  # as the node: any joint path seeds the next
            if null_space:
                slave.set_null_space_gradient(result.gradient_nullspace if result.status == "ok" else None)
            if trial.guidance:
                descent = descent_gradient(result)
                gradient = descent if model is None else trial.shaping.shape(model, grasp, descent, suggestion)[0]
                output = shaper.update(gradient, slave.tip_pose[:3, :3], dt_cue,
                                       OK if result.ik_ok else result.status)
            else:
                output = shaper.update(None, None, dt_cue, GUIDANCE_OFF)
            wrench = output.wrench
            trace.t.append(time)
            trace.H.append(result.H)
            trace.joint_velocity_integral.append(result.joint_velocity_integral)
            trace.force_norm.append(float(np.linalg.norm(wrench[:3])))
            trace.speed_t.append(time)
            trace.linear_speed.append(float(np.linalg.norm(master.twist[:3])))
            trace.angular_speed.append(float(np.linalg.norm(master.twist[3:])))
            trace.final_grasp = grasp
            trace.final_H, trace.final_joint_velocity_integral = result.H, result.joint_velocity_integral
            trace.status = result.status
        if k == steps:
            break
        human = operator.wrench(master.time, master.pose, master.twist, wrench)
        master.step(wrench, human)
        slave.command(master.twist, time, master.time)  # every master step, as the node publishes
        if (k + 1) % slave_every == 0:
            status = slave.step(time, dt_slave).status
            refused_steps += status in GUARD_REFUSALS
            halted_steps += status is SlaveStatus.STALE_COMMAND
    trace.refused_time, trace.halted_time = refused_steps * dt_slave, halted_steps * dt_slave
    trace.max_cue_force = max(trace.force_norm, default=0.0)
    trace.q_final = slave.q.copy()
    trace.lost_motion = float(np.linalg.norm((master.pose[:3, 3] - master_start)
                                             - (slave.tip_pose[:3, 3] - gripper_start)))
    return trace
