"""Task-oriented velocity manipulability (TOV) force cues for haptic shared-control grasping.

The package's folders are its layers (docs/design.md §3); a module imports only from its own
layer and the layers below it, and no module of the core (the top-level modules and
``geometry``, ``costs``, ``grasps``, ``teleop``) imports ROS:

- :mod:`.geometry`     rigid motions, serial arms from URDF, object paths, joint paths by IK
- :mod:`.costs`        TOV ``H`` and its exact gradient, redundant arms, effort and collision terms
- :mod:`.grasps`       the admissible grasps of an object, the global suggestion, the scenes
- :mod:`.teleop`       haptic master and simulated operators, the slave's step, the force cue
- :mod:`.nodes`        the ROS 2 nodes (message conversions, parameters, timers)
- :mod:`.session`      the orchestrated session, its recorder and bag, replay and re-run
- :mod:`.cli`, :mod:`.experiments`   ``tov_eval``, ``tov_bench``, ``tov_experiment``

The library's entry points are re-exported here (``from tov_shared_control import RobotModel,
ObjectPath, TOVProblem``); they are imported on first use, so that a process that needs only
the contract does not load Pinocchio.
"""

from importlib import import_module as _import_module
from importlib import metadata as _metadata

# name -> the module that defines it
_PUBLIC = {
    "RobotModel": "geometry.kinematics",
    "ObjectPath": "geometry.path",
    "load_path": "geometry.path",
    "TOVProblem": "costs.tov",
    "TOVResult": "costs.tov",
    "RedundantTOVProblem": "costs.redundant",
    "tov_problem": "costs.redundant",
    "Cost": "costs.registry",
    "CostSpec": "costs.registry",
    "EffortSettings": "costs.effort",
    "Payload": "costs.effort",
    "CollisionSettings": "costs.collision",
    "ObstacleScene": "costs.obstacles",
    "ObjectModel": "grasps.grasp_set",
    "Scene": "grasps.scene",
}
__all__ = sorted(_PUBLIC)


def __getattr__(name: str):
    if name not in _PUBLIC:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(_import_module(f"{__name__}.{_PUBLIC[name]}"), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))


def _version() -> str:
    """The version written in package.xml (installed metadata, else the checkout's package.xml)."""
    try:
        return _metadata.version("tov_shared_control")
    except _metadata.PackageNotFoundError:
        from pathlib import Path
        from xml.etree import ElementTree

        return ElementTree.parse(Path(__file__).resolve().parent.parent / "package.xml").getroot().findtext("version")


__version__ = _version()
