"""``path_provider`` node: the object path and the object pose (docs/design.md §4).

Publishes ``/object/path`` (nav_msgs/Path, frame ``world``, reliable + transient-local depth
1, so late subscribers get it) once from the ``path`` parameter (a YAML file of docs/design.md §5
or one of the paper's trajectories ``t1|t2|t3`` in the ``scene``: ``original``, ``paper`` or a
scene file, docs/design.md §11), and ``/object/pose`` at ``pose_rate``:
the path start ``rTo(0)``, where the object sits before the grasp. A path or scene that does
not load stops the node at start-up with one line naming the file and the key (exit code 2).
``/diagnostics``: the path and the pose rate at 1 Hz (:mod:`.diagnostics`).
"""
from __future__ import annotations

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node

from ..contract import OBJECT_PATH, OBJECT_POSE, OBJECT_POSE_RATE_HZ, PATH_PROVIDER, WORLD
from .conversions import matrix_to_pose_stamped, object_path_to_path
from ..errors import InputError
from ..geometry.path import PAPER_TRAJECTORIES
from ..grasps.scene import ORIGINAL, scene_path
from .diagnostics import OK, Diagnostics
from .params import ParameterError, ParameterSpec, Parameters, run_node
from .qos import offered

NODE_NAME = PATH_PROVIDER

SPECS = (
    ParameterSpec("path", "t2", "object path: a YAML file or t1|t2|t3 of the scene", read_only=True,
                  aliases=("trajectory",)),
    ParameterSpec("scene", ORIGINAL, "the scene of t1|t2|t3: original, a packaged scene (paper) or a scene YAML",
                  read_only=True),
    ParameterSpec("pose_rate", OBJECT_POSE_RATE_HZ,
                  f"{OBJECT_POSE} rate [Hz] (5 poses per default stale_timeout of the cue)",
                  range=(10.0, 1000.0), read_only=True),
)


class PathProviderNode(Node):
    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        self.params = Parameters(self, SPECS)
        try:
            path = scene_path(self.params["scene"], self.params["path"])
        except InputError as error:  # t1|t2|t3 are the scene file's, a path file is its own
            raise ParameterError("scene" if self.params["path"] in PAPER_TRAJECTORIES else "path", str(error)) from None
        if path.frame_id != WORLD:
            raise ParameterError("path", f"{path.source}: frame_id: {path.frame_id!r}, expected {WORLD!r}")
        self.path = path
        self.start = path.pose(0.0)
        self.path_publisher = self.create_publisher(Path, OBJECT_PATH, offered(OBJECT_PATH))
        self.pose_publisher = self.create_publisher(PoseStamped, OBJECT_POSE, offered(OBJECT_POSE))
        self.path_publisher.publish(object_path_to_path(path, self.get_clock().now().to_msg()))
        self.create_timer(1.0 / self.params["pose_rate"], self._publish_pose)
        self.diagnostics = Diagnostics(self, "object", lambda: (OK, f"path {self._path_name()}", {
            "waypoints": len(self.path.waypoint_poses()), "pose_rate_nominal_hz": self.params["pose_rate"]}))

    def _path_name(self) -> str:
        name = self.params["path"]
        return f"{name} of scene {self.params['scene']}" if name in PAPER_TRAJECTORIES else name

    def _publish_pose(self) -> None:
        self.pose_publisher.publish(matrix_to_pose_stamped(self.start, WORLD, self.get_clock().now().to_msg()))
        self.diagnostics.tick()


def main(args=None) -> int:
    return run_node(PathProviderNode, args, "path_provider", realtime_role=NODE_NAME)
