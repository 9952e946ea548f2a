"""Record ROS topics, serialized, into a :class:`~.bag.BagWriter` (a small ``ros2 bag record``).

The recorder is an rclpy node that subscribes with ``raw=True`` (the CDR bytes go straight
into the bag, nothing is deserialised). Like rosbag2 it subscribes to a topic once a
publisher of it appears, with a QoS adapted to the offers (reliable only if every publisher
is reliable, transient-local only if every publisher is), and stores the publishers' offered
profiles in the bag. A timer finishes the MCAP chunk every ``flush_period`` seconds so that a
killed recorder loses at most that much.

It also keeps, per topic, the message count and the last message (bytes) for the session's
status line and start-up checks; callbacks run in the executor's thread, and
:meth:`Recorder.latest` and :meth:`Recorder.counts` are safe to call from another thread.
"""
from __future__ import annotations

import threading
import time
from typing import Any, Callable, Mapping

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from ..contract import RECORDED_TYPES
from .bag import BagWriter, QosProfile, message_class

DISCOVERY_PERIOD_S = 0.05
SUBSCRIPTION_DEPTH = 100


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


class Recorder:
    """Records ``topics`` (name -> type) of ``node``'s graph into ``writer``."""

    def __init__(self, node: Node, writer: BagWriter, topics: Mapping[str, str] = RECORDED_TYPES,
                 flush_period: float = 0.5, clock: Callable[[], int] = time.time_ns):
        """``clock()``: the receive time (ns) written into the bag; the wall clock by default."""
        if flush_period <= 0.0 or flush_period > 1.0:
            raise ValueError(f"flush_period: expected a value in (0, 1] s, got {flush_period}")
        self._node = node
        self._writer = writer
        self._types = dict(topics)
        self._clock = clock
        self._subscriptions: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._counts = {topic: 0 for topic in self._types}
        self._latest: dict[str, tuple[int, bytes]] = {}
        self._closed = False
        self._discovery = node.create_timer(DISCOVERY_PERIOD_S, self._discover)
        self._flusher = node.create_timer(flush_period, self._flush)

    def _discover(self) -> None:
        for topic, type_name in self._types.items():
            if topic in self._subscriptions:
                continue
            offers = [offered_profile(info.qos_profile)
                      for info in self._node.get_publishers_info_by_topic(topic)]
            if not offers:
                continue
            self._writer.add_topic(topic, type_name, offers)
            self._subscriptions[topic] = self._node.create_subscription(
                message_class(type_name), topic,
                lambda data, topic=topic: self._on_message(topic, data), adapted_qos(offers), raw=True)
        if len(self._subscriptions) == len(self._types):
            self._discovery.cancel()

    def _on_message(self, topic: str, data: bytes) -> None:
        if self._closed:
            return
        t_ns = self._clock()
        self._writer.write(topic, t_ns, data)
        with self._lock:
            self._counts[topic] += 1
            self._latest[topic] = (t_ns, data)

    def _flush(self) -> None:
        if not self._closed:
            self._writer.flush()

    @property
    def subscribed(self) -> set[str]:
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
        """Stop recording (call from the executor's thread or after the executor stopped)."""
        self._closed = True
        for timer in (self._discovery, self._flusher):
            timer.cancel()
        for subscription in self._subscriptions.values():
            self._node.destroy_subscription(subscription)
        self._subscriptions.clear()
