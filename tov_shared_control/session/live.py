"""Serve a session live to the Foxglove app, over Foxglove's WebSocket protocol (``foxglove-sdk``).

The Foxglove app (desktop or web) connects to ``ws://HOST:PORT`` (subprotocol ``foxglove.sdk.v1``)
as it does to ``foxglove_bridge``, and the layout of ``config/foxglove/session.json`` shows the
same panels as on a bag. A :class:`LiveServer` is a sink of the recorder (:mod:`.recorder`) beside
the bag, with the bag's own interface (``add_topic``, ``write``, ``flush``):

- every recorded topic is a channel in ROS 2 encoding: message encoding ``cdr``, schema encoding
  ``ros2msg``, the schema named by the message type and holding its definition (the bag's own,
  :func:`.bag.message_definition`). A channel carries the CDR bytes the recorder took, as they are:
  nothing is subscribed to twice or serialised again. A message goes out only to the clients
  subscribed to its channel; with none it costs a check of ``has_sinks`` (about 0.2 µs here), with
  one a copy into the server's queue (about 2 µs);
- ``/tf`` and ``/tf_static`` (``tf2_msgs/msg/TFMessage``), derived as the bag's are after a run
  (:mod:`.transforms`), but live: ``/tf_static`` once ``/robot_description`` arrives; the moving
  joints from the newest joint state at most at ``tf_rate``, stamped with its header stamp (so the
  chain ``world → gripper`` at a stamp is the ``/slave/gripper_pose`` of that stamp); ``world →
  object`` from the newest object pose, at most at ``tf_rate`` too. ``/tf`` is computed only
  while a client subscribes to it (about 0.4 ms per joint state here, 1.3 % of a core at 30 Hz);
- a latched topic (``/robot_description``, ``/object/path``, ``/tf_static``) is sent again when a
  client subscribes, so that a late client gets it, as a transient-local subscriber does (clients
  already subscribed get it twice: harmless for a latched topic);
- the server's time (``time`` capability) follows the newest receive time, at ``tf_rate``;
- with ``teleop`` (a callable that takes ``geometry_msgs/msg/Twist`` CDR bytes), clients may publish
  (``clientPublish``): a client channel on :data:`..contract.TELEOP` with the schema
  ``geometry_msgs/msg/Twist`` in ``cdr`` or ``json`` (what the app's Teleop panel sends) reaches it
  as CDR. Any other client channel is refused with one line on stderr.

:attr:`LiveServer.clients` counts the clients that subscribe to a channel or publish on one
(the session does not end on a resting master while a person may be driving it).
"""
from __future__ import annotations

import json
import sys
import threading
from typing import Any, Callable, Iterable, Sequence

from rclpy.serialization import deserialize_message, serialize_message

from ..contract import (JOINT_STATES, LATCHED_TOPICS, OBJECT_POSE, ROBOT_DESCRIPTION, TELEOP, TF, TF_STATIC,
                        TOPICS)
from ..geometry.link_tree import LinkTree
from .bag import message_class, message_definition
from .transforms import TfEncoder, joint_messages, joint_state, object_message, static_transforms

DEFAULT_PORT = 8765
DEFAULT_HOST = "127.0.0.1"
TF_RATE_HZ = 30.0  # a view needs no more
TWIST_TYPE = TOPICS[TELEOP].type
TWIST_SCHEMAS = (TWIST_TYPE, "geometry_msgs/Twist")  # ROS 2 and ROS 1 names of the Teleop panel's schema
_STRING, _POSE, _JOINT_STATE = (message_class(TOPICS[topic].type) for topic in (ROBOT_DESCRIPTION, OBJECT_POSE,
                                                                                JOINT_STATES))


class ServeError(OSError):
    """The server cannot listen on its address (the port is taken, the address is not this machine's)."""


class LiveServer:
    """A Foxglove WebSocket server fed by the recorder (module docstring)."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = DEFAULT_HOST, *, name: str = "tov_shared_control",
                 derive_tf: bool = True, master_base_rotation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
                 tf_rate: float = TF_RATE_HZ, teleop: Callable[[bytes], None] | None = None):
        import foxglove
        from foxglove.websocket import Capability

        if not 0 <= port <= 65535:
            raise ValueError(f"expected a port 0..65535, got {port}")
        if not tf_rate > 0:
            raise ValueError(f"tf_rate: expected a positive rate, got {tf_rate}")
        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        self._latched: dict[str, tuple[int, bytes]] = {}
        self._lock = threading.Lock()  # channels, latched messages and client bookkeeping
        self._subscribers: set[tuple[int, int]] = set()  # (client id, channel id)
        self._publishers: dict[tuple[int, int], str] = {}  # (client id, client channel id) -> encoding
        self.teleop = teleop
        """Where the clients' twists go (CDR bytes), or None; settable once the server runs."""
        self.host = host
        self._tf_period_ns = int(1e9 / tf_rate)
        self._next_tf = {JOINT_STATES: 0, OBJECT_POSE: 0}  # receive time (ns) of the next one that gives /tf
        self._next_time = 0  # ... and of the next server time sent
        self._rotation = tuple(master_base_rotation)
        self._tree = None
        self._encoder = TfEncoder() if derive_tf else None  # None: the tree comes with the messages (a bag)
        capabilities = [Capability.Time, Capability.ClientPublish]
        try:
            self._server = foxglove.start_server(
                name=name, host=host, port=port, capabilities=capabilities, server_listener=self,
                supported_encodings=["cdr", "json"], context=self._context)
        except RuntimeError as error:  # the SDK's bind error
            raise ServeError(f"cannot serve on {host}:{port}: {error}") from None
        if derive_tf:
            for topic in (TF, TF_STATIC):
                self.add_topic(topic, TOPICS[topic].type)

    @property
    def port(self) -> int:
        return self._server.port

    @property
    def clients(self) -> int:
        with self._lock:
            return len({client for client, _ in self._subscribers} | {client for client, _ in self._publishers})

    # -- the recorder's sink ------------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, offers: Iterable[Any] = ()) -> None:
        """A channel for ``topic`` (once), its schema the type's ``ros2msg`` definition."""
        with self._lock:
            if topic in self._channels:
                return
            definition, _ = message_definition(type_name)
            schema = self._foxglove.Schema(name=type_name, encoding="ros2msg", data=definition.encode())
            self._channels[topic] = self._foxglove.Channel(topic, schema=schema, message_encoding="cdr",
                                                           context=self._context)

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        """One message (CDR) received at ``t_ns``: to the clients subscribed to it, and the tf it gives."""
        channel = self._channels.get(topic)
        if channel is None:
            return
        if topic in LATCHED_TOPICS:
            with self._lock:
                self._latched[topic] = (t_ns, data)
        if channel.has_sinks():
            channel.log(data, log_time=t_ns)
        if self._encoder is not None:
            self._derive_tf(topic, t_ns, data)
        if t_ns >= self._next_time:
            self._next_time = t_ns + self._tf_period_ns
            self._server.broadcast_time(t_ns)

    def flush(self) -> None:
        """Nothing is kept: every message went out as it came."""

    def close(self) -> None:
        self._server.stop()

    # -- the transform tree -------------------------------------------------------------------
    def _derive_tf(self, topic: str, t_ns: int, data: bytes) -> None:
        if topic == ROBOT_DESCRIPTION:
            try:
                self._tree = LinkTree.from_urdf_text(deserialize_message(data, _STRING).data)
            except ValueError as error:
                print(f"tov_foxglove: no {TF}: {error}", file=sys.stderr)
                return
            self.write(TF_STATIC, t_ns, self._encoder.encode(static_transforms(self._tree, self._rotation, t_ns)))
            return
        due = self._next_tf.get(topic)
        if due is None or t_ns < due or not self._channels[TF].has_sinks():
            return
        self._next_tf[topic] = t_ns + self._tf_period_ns
        if topic == OBJECT_POSE:
            messages = [(t_ns, object_message(self._encoder, deserialize_message(data, _POSE)))]
        elif self._tree is not None:
            state = joint_state(deserialize_message(data, _JOINT_STATE), t_ns)
            messages = [] if state is None else [
                (log_time, message) for _, log_time, message in joint_messages(self._tree, [state], self._encoder)]
        else:
            return
        for log_time, message in messages:
            if message is not None:
                self._channels[TF].log(message, log_time=log_time)

    # -- the server's listener: clients (called on the SDK's threads) -------------------------
    def on_subscribe(self, client, channel) -> None:
        with self._lock:
            self._subscribers.add((client.id, channel.id))
            latched = self._latched.get(channel.topic)
            own = self._channels.get(channel.topic)
        if latched is not None and own is not None:
            own.log(latched[1], log_time=latched[0])

    def on_unsubscribe(self, client, channel) -> None:
        with self._lock:
            self._subscribers.discard((client.id, channel.id))

    def on_client_advertise(self, client, channel) -> None:
        accepted = (self.teleop is not None and channel.topic == TELEOP and channel.schema_name in TWIST_SCHEMAS
                    and channel.encoding in ("cdr", "json"))
        if not accepted:
            print(f"tov_foxglove: client {client.id}: refused channel {channel.topic!r} ({channel.schema_name}, "
                  f"{channel.encoding}): clients may publish only {TWIST_TYPE} on {TELEOP}", file=sys.stderr)
            return
        with self._lock:
            self._publishers[(client.id, channel.id)] = channel.encoding

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        with self._lock:
            self._publishers.pop((client.id, client_channel_id), None)

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        with self._lock:
            encoding = self._publishers.get((client.id, client_channel_id))
        if encoding is None:
            return
        try:
            twist = bytes(data) if encoding == "cdr" else twist_from_json(bytes(data))
        except ValueError as error:
            print(f"tov_foxglove: client {client.id}: {TELEOP} ignored: {error}", file=sys.stderr)
            return
        teleop = self.teleop
        if teleop is not None:
            teleop(twist)


def twist_from_json(data: bytes) -> bytes:
    """A ``geometry_msgs/msg/Twist`` in JSON (``{"linear": {"x": …}, "angular": {…}}``, missing
    fields zero) as CDR; ``ValueError`` for anything else."""
    from geometry_msgs.msg import Twist

    try:
        document = json.loads(data)
        twist = Twist()
        for part in ("linear", "angular"):
            values = document.get(part) or {}
            for axis in "xyz":
                setattr(getattr(twist, part), axis, float(values.get(axis, 0.0)))
    except (ValueError, TypeError, AttributeError) as error:
        raise ValueError(f"not a Twist in JSON: {error}") from None
    return serialize_message(twist)
