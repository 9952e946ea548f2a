"""The default scene of the paper's experiments (§V): where the object is and how it is held.

The object (its CoM frame, axes parallel to the robot base) starts on the table in front of
the Viper s850 at ``OBJECT_START``; the trajectories ``config/trajectories/t{1,2,3}.yaml``
start there. The "intuitive" grasp is from the top: the gripper's approach axis (z) points
down, its tool point 3 cm above the CoM. ``TOP_GRASP_Q`` is the arm configuration (elbow up)
that puts the gripper there.

The redundant arm (docs/design.md §8) is the Franka Panda (``config/robots/panda.urdf``) with
its base at the Viper's: T1–T3 are within its reach from the same top grasp, held at
``PANDA_TOP_GRASP_Q`` (reached by minimum-norm Gauss–Newton from Franka's "ready"
configuration ``(0, −π/4, 0, −3π/4, 0, π/2, π/4)``).
"""
from __future__ import annotations

import numpy as np

from .lie import exp3, make_transform

OBJECT_START_POSITION = np.array([0.40, -0.20, 0.10])
OBJECT_START = make_transform(np.eye(3), OBJECT_START_POSITION)
TOP_GRASP = make_transform(exp3(np.array([np.pi, 0.0, 0.0])), np.array([0.0, 0.0, 0.03]))
TOP_GRASP_Q = np.array([-0.463648, -1.208687, 3.943448, 0.0, 0.406832, 2.677945])
PANDA = "panda"
PANDA_TOP_GRASP_Q = np.array([-0.047335, 0.085913, -0.405612, -2.577023, 0.072457, 2.65491, 0.269721])
