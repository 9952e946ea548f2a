"""The approach trials of experiments 1, 2 and 3: scene, operator variation and node parameters.

Everything a trial needs is fixed here so that the report can print it (``setup()``): the
scene (:class:`..grasps.scene.Scene`: the object start, the trajectories and the arm's seed
configuration, whose IK branch every start configuration keeps; ``paper`` by default,
``original`` on request); the gripper is the Viper s850 tool frame ``gripper`` (0.130 m past
the flange).

Experiment 2 operator (one simulated user, seeded per trial ``i`` of trajectory ``j``,
identical with and without guidance so that the pairs differ only by the cue):

* intended grasp: the intuitive top grasp ``TOP_GRASP`` moved over the face by ``±GOAL_SPREAD`` m
  along the gripper's x and y and tilted by ``±GOAL_TILT`` rad about the same axes (uniform,
  independent). A yaw about the approach axis would not change H on the Viper (the tool point
  is on the last joint's axis), a tilt and a shift do;
* start: the gripper ``START_DISTANCE`` m from the intended grasp in a random direction of
  the upper half space, same orientation;
* stiffness: ``Impedance`` defaults scaled by a factor uniform in ``STIFFNESS_RANGE``.

Experiment 3 uses experiment 2's operator variations, with the cue shaped beyond the paper
(:class:`.simulation.Shaping`).

Experiment 1 starts from the scene's ``exp1_start`` (``TOP_GRASP · exp(ξ)``), a grasp poor for
T2, with the passive operator: in the original scene the top grasp tilted about the gripper's
y axis (H ≈ 54 against 1.8 at the top grasp), in the paper scene the top grasp itself (H ≈ 34,
its T2 path passes close to a singularity).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..teleop.cue import CueSettings
from ..geometry.lie import exp6
from ..teleop.master import Impedance, MasterParameters
from ..teleop.regrasp import RegraspSettings
from ..grasps.scene import TOP_GRASP, Scene
from ..teleop.slave import SlaveSettings
from . import simulation

GOAL_SPREAD = 0.01
GOAL_TILT = 0.10
START_DISTANCE = 0.08
STIFFNESS_RANGE = (0.7, 1.3)
CUE = CueSettings()
MASTER = MasterParameters()
SLAVE = SlaveSettings()
OPERATOR = Impedance()
REGRASP = RegraspSettings()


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
    shift = np.concatenate([rng.uniform(-GOAL_SPREAD, GOAL_SPREAD, 2), [0.0],
                            rng.uniform(-GOAL_TILT, GOAL_TILT, 2), [0.0]])
    goal = TOP_GRASP @ exp6(shift)
    direction = rng.normal(size=3)
    direction[2] = abs(direction[2])
    start = goal.copy()
    start[:3, 3] += START_DISTANCE * direction / np.linalg.norm(direction)  # object axes = base axes
    return OperatorVariation(start, goal, float(rng.uniform(*STIFFNESS_RANGE)), trial_seed)


def trial(variation_: OperatorVariation | None, duration: float, guidance: bool,
          gradient: str = "exact", shaping: simulation.Shaping = simulation.Shaping(),
          operator: str = "goal", exp1_start: np.ndarray | None = None) -> simulation.Trial:
    """A trial of the goal or re-grasping ``operator`` (``variation_``) or, for ``None``,
    experiment 1's passive one from ``exp1_start`` (default: the original scene's)."""
    if variation_ is None:
        start = Scene.original().exp1_start if exp1_start is None else exp1_start
        return simulation.Trial(start, duration, guidance, None, OPERATOR, gradient, CUE, MASTER, SLAVE,
                                shaping=shaping)
    return simulation.Trial(variation_.start_grasp, duration, guidance, variation_.goal_grasp,
                            variation_.impedance, gradient, CUE, MASTER, SLAVE, variation_.seed, shaping,
                            operator, REGRASP)


def scene_setup(scene: Scene) -> dict:
    """``setup.json``'s ``scene``: enough to recompute H from a row's ``q_final``."""
    return {"name": scene.name, "object_start": np.round(scene.object_start, 9).tolist(),
            "arm_seed_configuration": [float(x) for x in scene.arm_seed_configuration],
            "exp1_start_xi": [float(x) for x in scene.exp1_start_xi],
            "top_grasp_oTg": np.round(TOP_GRASP, 9).tolist(),
            "trajectories": {name: {"waypoints": path.to_dict()["waypoints"]}
                             for name, path in scene.trajectories.items()}}


def setup(scene: Scene | None = None) -> dict:
    """The parameters of experiments 1 and 2 for the report."""
    def plain(value):
        if isinstance(value, np.ndarray):
            return np.round(value, 6).tolist()
        if isinstance(value, (tuple, list)):
            return [plain(v) for v in value]
        return value

    scene = scene or Scene.original()
    return {
        "scene": scene_setup(scene),
        "gripper": "Viper s850 tool frame 'gripper', 0.130 m past the flange",
        "exp2_goal_spread_m": GOAL_SPREAD, "exp2_goal_tilt_rad": GOAL_TILT,
        "exp2_start_distance_m": START_DISTANCE, "exp2_stiffness_scale": list(STIFFNESS_RANGE),
        "cue": {k: plain(v) for k, v in asdict(CUE).items()},
        "master": {k: plain(v) for k, v in asdict(MASTER).items()},
        "slave": {k: plain(v) for k, v in asdict(SLAVE).items()},
        "operator_impedance": asdict(OPERATOR),
        "regrasp_operator": asdict(REGRASP),
        "rates_hz": {"master": simulation.MASTER_RATE, "slave": simulation.SLAVE_RATE,
                     "cue": simulation.CUE_RATE},
        "tov_samples": simulation.SAMPLES,
    }
