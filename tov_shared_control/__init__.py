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

from importlib import metadata as _metadata


def _version() -> str:
    """The version written in package.xml (installed metadata, else the checkout's package.xml)."""
    try:
        return _metadata.version("tov_shared_control")
    except _metadata.PackageNotFoundError:
        from pathlib import Path
        from xml.etree import ElementTree

        return ElementTree.parse(Path(__file__).resolve().parent.parent / "package.xml").getroot().findtext("version")


__version__ = _version()
