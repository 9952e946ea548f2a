"""The default scene of the paper's experiments (§V): where the object is and how it is held.

The object (its CoM frame, axes parallel to the robot base) starts on the table in front of
the Viper s850 at ``OBJECT_START``; the trajectories ``config/trajectories/t{1,2,3}.yaml``
start there. The "intuitive" grasp is from the top: the gripper's approach axis (z) points
down, its tool point 3 cm above the CoM. ``TOP_GRASP_Q`` is the arm configuration (elbow up)
that puts the gripper there.
"""
from __future__ import annotations

import numpy as np

from .lie import exp3, make_transform

OBJECT_START_POSITION = np.array([0.40, -0.20, 0.10])
OBJECT_START = make_transform(np.eye(3), OBJECT_START_POSITION)
TOP_GRASP = make_transform(exp3(np.array([np.pi, 0.0, 0.0])), np.array([0.0, 0.0, 0.03]))
TOP_GRASP_Q = np.array([-0.463648, -1.208687, 3.943448, 0.0, 0.406832, 2.677945])
