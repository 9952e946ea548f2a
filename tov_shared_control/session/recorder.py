"""Record ROS topics, serialized, into a :class:`~.bag.BagWriter` (a small ``ros2 bag record``),
and hand them to a live server (:class:`~.live.LiveServer`) beside it.

The recorder subscribes with ``raw=True`` (the CDR bytes go straight into the bag, nothing is
deserialised). Like rosbag2 it subscribes to a topic once a publisher of it appears, with a QoS
adapted to the offers (reliable only if every publisher is reliable, transient-local only if
every publisher is), and stores the publishers' offered profiles in the bag.

It takes every message of a session (about 1,700 a second), so it does not take them one by
one: a callback per message through an executor costs about 96 µs of CPU here, where taking
the messages queued on each subscription every :data:`POLL_PERIOD_S` costs about 47 µs (one
wake-up for every ten or so). Its subscriptions belong to a node of their own that no
executor serves (``<node>_streams``); a thread of its own (the ``recorder`` thread, at the
recorder's real-time priority where allowed) takes what they queued, writes it into its sinks
(the bag, a live server: :class:`Sink`) in receive-time order and finishes the MCAP chunk every
``flush_period`` seconds, so that a killed
recorder loses at most that much and the compression never delays a reception. The receive
time of a message is its reception by the middleware (the ``received_timestamp`` of its message
info, on the system clock), not the time the thread took it: a latency ``receive − stamp``
measured from the bag is the delivery latency, whatever the recorder's own schedule. The
queue of each subscription is :data:`SUBSCRIPTION_DEPTH` deep, two seconds at 500 Hz.

It also keeps, per topic, the message count and the last message (bytes) for the session's
status line and start-up checks; :meth:`Recorder.latest` and :meth:`Recorder.counts` are safe to
call from any thread.
"""
from __future__ import annotations

import threading
import time
from typing import Any, Iterable, Mapping, Protocol, Sequence

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from .. import realtime
from ..contract import RECORDED_TYPES
from .bag import QosProfile, message_class

DISCOVERY_PERIOD_S = 0.05
POLL_PERIOD_S = 0.01
SUBSCRIPTION_DEPTH = 1000


def offered_profile(qos: QoSProfile) -> QosProfile:
    """A publisher's offered rclpy QoS profile in rosbag2's metadata words."""
    return QosProfile(
        reliability="best_effort" if qos.reliability == ReliabilityPolicy.BEST_EFFORT else "reliable",
        durability="transient_local" if qos.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile",
        history="keep_all" if qos.history == HistoryPolicy.KEEP_ALL else "keep_last",
        depth=int(qos.depth))


def adapted_qos(offers: list[QosProfile]) -> QoSProfile:
    """A subscription QoS that matches every offer and loses nothing the offers keep."""
    reliable = all(o.reliability == "reliable" for o in offers)
    latched = bool(offers) and all(o.durability == "transient_local" for o in offers)
    return QoSProfile(
        depth=max([SUBSCRIPTION_DEPTH] + [o.depth for o in offers]),
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class Sink(Protocol):
    """Where the recorder writes: a :class:`~.bag.BagWriter`, a :class:`~.live.LiveServer`."""

    def add_topic(self, topic: str, type_name: str, offers: Iterable[QosProfile] = ()) -> None: ...

    def write(self, topic: str, t_ns: int, data: bytes) -> None: ...

    def flush(self) -> None: ...


class Recorder:
    """Records ``topics`` (name -> type) of ``node``'s graph into ``sinks`` (module docstring)."""

    def __init__(self, node: Node, sinks: Sequence[Sink], topics: Mapping[str, str] = RECORDED_TYPES,
                 flush_period: float = 0.5):
        if flush_period <= 0.0 or flush_period > 1.0:
            raise ValueError(f"flush_period: expected a value in (0, 1] s, got {flush_period}")
        self._node = node
        self._streams = Node(f"{node.get_name()}_streams", context=node.context)
        self._sinks = tuple(sinks)
        self._types = dict(topics)
        self._flush_period = flush_period
        self._subscriptions: dict[str, Any] = {}
        self._lock = threading.Lock()  # subscriptions, counts, latest and the sinks
        self._counts = {topic: 0 for topic in self._types}
        self._latest: dict[str, tuple[int, bytes]] = {}
        self._stopping = threading.Event()
        self.grant: realtime.Grant | None = None  # the recorder thread's scheduling
        self._discovery = node.create_timer(DISCOVERY_PERIOD_S, self._discover)
        self._thread = threading.Thread(target=self._record, name="recorder", daemon=True)
        self._thread.start()

    def _discover(self) -> None:
        for topic, type_name in self._types.items():
            if topic in self._subscriptions:
                continue
            offers = [offered_profile(info.qos_profile)
                      for info in self._node.get_publishers_info_by_topic(topic)]
            if not offers:
                continue
            # Never called: the recorder thread takes the messages (module docstring).
            subscription = self._streams.create_subscription(
                message_class(type_name), topic, _never_called, adapted_qos(offers), raw=True)
            with self._lock:
                for sink in self._sinks:
                    sink.add_topic(topic, type_name, offers)
                self._subscriptions[topic] = subscription
        if len(self._subscriptions) == len(self._types):
            self._discovery.cancel()

    def _record(self) -> None:
        self.grant = realtime.request("recorder")
        flush_at = time.monotonic() + self._flush_period
        while not self._stopping.wait(POLL_PERIOD_S):
            self._take()
            if time.monotonic() >= flush_at:
                flush_at += self._flush_period
                with self._lock:
                    for sink in self._sinks:
                        sink.flush()
        self._take()  # what arrived before the stop

    def _take(self) -> None:
        """Every queued message of every subscription into the sinks, in receive-time order."""
        with self._lock:
            subscriptions = list(self._subscriptions.items())
        taken: list[tuple[int, str, bytes]] = []
        for topic, subscription in subscriptions:
            with subscription.handle:
                while (message := subscription.handle.take_message(subscription.msg_type, True)) is not None:
                    data, info = message
                    received = info.get("received_timestamp") or time.time_ns()  # 0: not provided
                    taken.append((received, topic, data))
        if not taken:
            return
        taken.sort(key=lambda message: message[0])  # stable: each topic keeps its order
        with self._lock:
            for t_ns, topic, data in taken:
                for sink in self._sinks:
                    sink.write(topic, t_ns, data)
                self._counts[topic] += 1
                self._latest[topic] = (t_ns, data)

    @property
    def subscribed(self) -> set[str]:
        with self._lock:
            return set(self._subscriptions)

    def counts(self) -> dict[str, int]:
        """Messages recorded so far, per topic."""
        with self._lock:
            return dict(self._counts)

    def latest(self, topic: str) -> tuple[int, Any] | None:
        """(receive time ns, deserialised message) of the last message on ``topic``, or None."""
        with self._lock:
            entry = self._latest.get(topic)
        if entry is None:
            return None
        return entry[0], deserialize_message(entry[1], message_class(self._types[topic]))

    def stop(self) -> None:
        """Record what is queued, then stop (call from the executor's thread or after the executor stopped)."""
        self._discovery.cancel()
        self._stopping.set()
        self._thread.join()
        with self._lock:
            for subscription in self._subscriptions.values():
                self._streams.destroy_subscription(subscription)
            self._subscriptions.clear()
        self._streams.destroy_node()


def _never_called(_: bytes) -> None:
    raise AssertionError("the recorder's subscriptions are taken by its thread, not by an executor")
