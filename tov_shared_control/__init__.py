"""Task-oriented velocity manipulability (TOV) force cues for haptic shared-control grasping.

The core library (this package minus ``nodes`` and ``session``) imports no ROS:

- :mod:`.path`        object paths ``rTo(s)``: waypoints, sampling, body twists
- :mod:`.kinematics`  serial arms from URDF (Pinocchio), batched FK / Jacobian / Hessian
- :mod:`.ik`          joint path along the gripper path by continuation
- :mod:`.tov`         TOV cost ``H``, exact gradient, the paper's variant, finite differences
- :mod:`.redundant`   arms with more than 6 joints: minimum-norm joint path, exact and null-space gradients
- :mod:`.cue`         gradient -> force cue on the master
- :mod:`.master`      haptic master dynamics and simulated operators
"""

__version__ = "0.1.0"
