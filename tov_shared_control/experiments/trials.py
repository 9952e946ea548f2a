"""The approach trials of experiments 1, 2 and 3: scene, operator variation and node parameters.

Everything a trial needs is fixed here so that the report can print it (``setup()``):
the object starts at ``scene.OBJECT_START`` (CoM at (0.40, −0.20, 0.10) m, axes parallel to
the base) and the trajectories are ``config/trajectories/t{1,2,3}.yaml``; the gripper is the
Viper s850 tool frame ``gripper`` (0.130 m past the flange); the arm starts on the elbow-up
branch of ``scene.TOP_GRASP_Q``.

Experiment 2 operator (one simulated user, seeded per trial ``i`` of trajectory ``j``,
identical with and without guidance so that the pairs differ only by the cue):

* intended grasp: the intuitive top grasp ``TOP_GRASP`` moved by ``±GOAL_SPREAD`` m along the
  object's x and y and turned by ``±GOAL_YAW`` rad about the approach axis (uniform);
* start: the gripper ``START_DISTANCE`` m from the intended grasp in a random direction of
  the upper half space, same orientation;
* stiffness: ``Impedance`` defaults scaled by a factor uniform in ``STIFFNESS_RANGE``.

Experiment 3 uses experiment 2's operator variations, with the cue shaped beyond the paper
(:class:`.simulation.Shaping`).

Experiment 1 starts from ``EXP1_START`` (``TOP_GRASP · exp(ξ)``), a grasp tilted about the
gripper's y axis that is poor for T2 (H ≈ 54 against 1.8 at the top grasp), with the passive
operator.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..cue import CueSettings
from ..lie import exp6
from ..master import Impedance, MasterParameters
from ..scene import OBJECT_START, TOP_GRASP, TOP_GRASP_Q
from ..slave import SlaveSettings
from . import simulation

GOAL_SPREAD = 0.01
GOAL_YAW = 0.10
START_DISTANCE = 0.08
STIFFNESS_RANGE = (0.7, 1.3)
EXP1_XI = np.array([0.02, -0.02, 0.01, -0.16, 0.46, -0.41])
EXP1_START = TOP_GRASP @ exp6(EXP1_XI)
CUE = CueSettings()
MASTER = MasterParameters()
SLAVE = SlaveSettings()
OPERATOR = Impedance()


@dataclass(frozen=True)
class OperatorVariation:
    """One simulated user's approach: where it starts, what it aims at, how stiff it is."""

    start_grasp: np.ndarray
    goal_grasp: np.ndarray
    stiffness_scale: float
    seed: int

    @property
    def impedance(self) -> Impedance:
        base = OPERATOR
        return Impedance(stiffness_linear=base.stiffness_linear * self.stiffness_scale,
                         stiffness_angular=base.stiffness_angular * self.stiffness_scale,
                         damping_linear=base.damping_linear, damping_angular=base.damping_angular,
                         max_force=base.max_force, max_torque=base.max_torque, noise=base.noise)


def variation(trajectory_index: int, trial: int, seed: int = 2017) -> OperatorVariation:
    """The seeded approach of ``trial`` for the ``trajectory_index``-th trajectory."""
    trial_seed = seed * 1000 + 100 * trajectory_index + trial
    rng = np.random.default_rng(trial_seed)
    shift = np.concatenate([rng.uniform(-GOAL_SPREAD, GOAL_SPREAD, 2), [0.0, 0.0, 0.0],
                            rng.uniform(-GOAL_YAW, GOAL_YAW, 1)])
    goal = TOP_GRASP @ exp6(shift)
    direction = rng.normal(size=3)
    direction[2] = abs(direction[2])
    start = goal.copy()
    start[:3, 3] += START_DISTANCE * direction / np.linalg.norm(direction)  # object axes = base axes
    return OperatorVariation(start, goal, float(rng.uniform(*STIFFNESS_RANGE)), trial_seed)


def trial(variation_: OperatorVariation | None, duration: float, guidance: bool,
          gradient: str = "exact", shaping: simulation.Shaping = simulation.Shaping()) -> simulation.Trial:
    """A goal-operator trial (``variation_``) or, for ``None``, experiment 1's passive one."""
    if variation_ is None:
        return simulation.Trial(EXP1_START, duration, guidance, None, OPERATOR, gradient, CUE, MASTER, SLAVE,
                                shaping=shaping)
    return simulation.Trial(variation_.start_grasp, duration, guidance, variation_.goal_grasp,
                            variation_.impedance, gradient, CUE, MASTER, SLAVE, variation_.seed, shaping)


def setup() -> dict:
    """The parameters of experiments 1 and 2 for the report."""
    def plain(value):
        if isinstance(value, np.ndarray):
            return np.round(value, 6).tolist()
        if isinstance(value, (tuple, list)):
            return [plain(v) for v in value]
        return value

    return {
        "object_start": plain(OBJECT_START),
        "top_grasp_oTg": plain(TOP_GRASP),
        "arm_seed_configuration": plain(TOP_GRASP_Q),
        "gripper": "Viper s850 tool frame 'gripper', 0.130 m past the flange",
        "exp1_start_xi": plain(EXP1_XI),
        "exp2_goal_spread_m": GOAL_SPREAD, "exp2_goal_yaw_rad": GOAL_YAW,
        "exp2_start_distance_m": START_DISTANCE, "exp2_stiffness_scale": list(STIFFNESS_RANGE),
        "cue": {k: plain(v) for k, v in asdict(CUE).items()},
        "master": {k: plain(v) for k, v in asdict(MASTER).items()},
        "slave": {k: plain(v) for k, v in asdict(SLAVE).items()},
        "operator_impedance": asdict(OPERATOR),
        "rates_hz": {"master": simulation.MASTER_RATE, "slave": simulation.SLAVE_RATE,
                     "cue": simulation.CUE_RATE},
        "tov_samples": simulation.SAMPLES,
    }
