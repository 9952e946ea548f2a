"""``tov_foxglove`` (node ``tov_foxglove``): the live Foxglove server for nodes started by hand.

``tov_session --foxglove`` serves its own session; this node does the same for any running
system in the current ``ROS_DOMAIN_ID`` (the four nodes started with ``ros2 run``, a real arm
behind ``slave_arm_bridge``): it subscribes to every topic of the contract that a session records
(raw, as the session's recorder does: :mod:`.recorder`, with no bag), serves them with ``/tf``
and ``/tf_static`` derived live on ``ws://host:port`` (:mod:`.live`), and, with ``teleop``,
publishes what the app's Teleop panel sends on ``/operator/teleop`` (for ``haptic_master``
with ``operator:=teleop``).

    ros2 run tov_shared_control tov_foxglove --ros-args -p port:=8765

Exit codes: 0 stopped by SIGINT/SIGTERM, 2 a bad parameter or the port in use (one line on stderr).
"""
from __future__ import annotations

from rclpy.node import Node

from ..contract import RECORDED_TYPES, TELEOP, TOPICS
from ..nodes.params import ParameterError, ParameterSpec, Parameters, check_quaternion, run_node
from ..nodes.qos import offered
from .bag import message_class
from .live import DEFAULT_HOST, DEFAULT_PORT, TF_RATE_HZ, LiveServer, ServeError
from .recorder import Recorder

NODE_NAME = "tov_foxglove"
SPECS = (
    ParameterSpec("port", DEFAULT_PORT, "WebSocket port the Foxglove app connects to (0: any free port)",
                  range=(0, 65535), read_only=True),
    ParameterSpec("host", DEFAULT_HOST, "address the server listens on (127.0.0.1: this machine only)",
                  read_only=True),
    ParameterSpec("tf_rate", TF_RATE_HZ, "largest rate of the moving joints' /tf (Hz)", range=(1.0, 1000.0),
                  read_only=True),
    ParameterSpec("master_base_rotation", [0.0, 0.0, 0.0, 1.0],
                  "orientation of master_base in world, quaternion x y z w (/tf_static world -> master_base)",
                  length=4, read_only=True, check=check_quaternion),
    ParameterSpec("teleop", True, f"publish the clients' twists (the app's Teleop panel) on {TELEOP}",
                  read_only=True),
)


class FoxgloveNode(Node):
    """The recorder's subscriptions, with the live server as their only sink (module docstring)."""

    def __init__(self, *, context=None, parameter_overrides=None):
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        self.params = Parameters(self, SPECS)
        try:
            self.live = LiveServer(self.params["port"], self.params["host"], name=NODE_NAME,
                                   master_base_rotation=self.params["master_base_rotation"],
                                   tf_rate=self.params["tf_rate"])
        except ServeError as error:
            raise ParameterError("port", str(error)) from None
        if self.params["teleop"]:
            self.live.teleop = self.create_publisher(message_class(TOPICS[TELEOP].type), TELEOP,
                                                     offered(TELEOP)).publish
        self.recorder = Recorder(self, [self.live], RECORDED_TYPES)
        self.get_logger().info(f"serving on ws://{self.live.host}:{self.live.port} (Foxglove)")

    def destroy_node(self):
        self.recorder.stop()
        self.live.close()
        return super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(FoxgloveNode, args, "tov_foxglove")


if __name__ == "__main__":
    raise SystemExit(main())
