"""Republish a recorded session: every message on its topic at the recorded timing.

The player behind ``tov_replay`` (:mod:`.replay`): :func:`replay` into ROS, :func:`serve` to the
Foxglove app (:mod:`.live`), both paced by :func:`paced`. Each message goes out at its recorded
time scaled by ``rate``. Into ROS, with the QoS its publishers offered (``/object/path`` latched:
reliable + transient-local); header stamps are shifted by the replay's start offset (so
staleness checks see fresh inputs) unless ``restamp`` is off, and ``clock`` also publishes
``/clock`` from the recorded times for nodes with ``use_sim_time``.
"""
from __future__ import annotations

import threading
import time
import warnings
from pathlib import Path
from typing import Callable, Iterator

from ..contract import CLOCK, LATCHED_TOPICS, TOPICS
from .bag import IncompleteBagWarning, bag_info, message_class, read_raw

NANOSECONDS = 1_000_000_000
DISCOVERY_WAIT_S = 0.5  # before the first message, so that subscribers have matched
LATCHED_HOLD_S = 1.0  # after the last message, so that late subscribers get the latched ones
CLOCK_TYPE = TOPICS[CLOCK].type


def _qos(topic: str, offered):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    latched = topic in LATCHED_TOPICS or any(o.durability == "transient_local" for o in offered)
    best_effort = bool(offered) and all(o.reliability == "best_effort" for o in offered)
    return QoSProfile(depth=1 if latched else 100,
                      reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _clock_message(t_ns: int):
    from ..nodes.conversions import nanoseconds_to_time

    return message_class(CLOCK_TYPE)(clock=nanoseconds_to_time(t_ns))


def _restamped(data: bytes, type_name: str, offset_ns: int) -> bytes:
    """``data`` with ``header.stamp`` shifted by ``offset_ns`` (unchanged if it has no header)."""
    from rclpy.serialization import deserialize_message, serialize_message

    from ..nodes.conversions import nanoseconds_to_time, time_to_nanoseconds

    kind = message_class(type_name)
    if "header" not in kind.get_fields_and_field_types():
        return data
    message = deserialize_message(data, kind)
    message.header.stamp = nanoseconds_to_time(time_to_nanoseconds(message.header.stamp) + offset_ns)
    if type_name == "nav_msgs/msg/Path":
        for pose in message.poses:
            pose.header.stamp = nanoseconds_to_time(time_to_nanoseconds(pose.header.stamp) + offset_ns)
    return serialize_message(message)


def paced(bag: Path, rate: float, topics: list[str], stop: threading.Event) -> Iterator[tuple[str, str, int, bytes]]:
    """``(topic, type, recorded time ns, CDR)`` of ``bag``'s messages on ``topics``, each at its
    recorded time scaled by ``rate`` from the first one; ends early when ``stop`` is set."""
    first_ns = start_wall = None
    for topic, type_name, t_ns, data in read_raw(bag, topics):
        if stop.is_set():
            return
        if first_ns is None:  # the clock starts at the first message, once the bag is open
            first_ns, start_wall = t_ns, time.time_ns()
        due = start_wall + int((t_ns - first_ns) / rate)
        delay = (due - time.time_ns()) / NANOSECONDS
        if delay > 0 and stop.wait(delay):
            return
        yield topic, type_name, t_ns, data


def _topics(bag: Path, topics: list[str] | None, rate: float):
    """The bag's info and the topics to play (all by default); ValueError for a bad choice."""
    if not rate > 0:
        raise ValueError(f"--rate: expected a positive factor, got {rate}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteBagWarning)
        info = bag_info(bag)
    if topics:
        unknown = sorted(set(topics) - set(info.topics))
        if unknown:
            raise ValueError(f"{bag}: no topic {unknown[0]!r} in the bag (topics: {', '.join(sorted(info.topics))})")
    return info, [t for t in (topics or info.topics) if t in info.topics]


def serve(bag: Path, port: int, rate: float = 1.0, topics: list[str] | None = None,
          stop: threading.Event | None = None, on_ready: Callable[[int], None] | None = None) -> int:
    """Serve ``bag`` to the Foxglove app at its recorded pace (:mod:`.live`: the same channels as a
    live session, the bag's own ``/tf``); returns the number of messages sent. ``on_ready(port)``
    is called once the server listens."""
    from .live import LiveServer

    stop = stop or threading.Event()
    info, wanted = _topics(bag, topics, rate)
    server = LiveServer(port, derive_tf=False)
    sent = 0
    try:
        for topic in wanted:
            server.add_topic(topic, info.topics[topic].type_name)
        if on_ready is not None:
            on_ready(server.port)
        stop.wait(DISCOVERY_WAIT_S)  # a client that was waiting for the server subscribes
        for topic, _, t_ns, data in paced(bag, rate, wanted, stop):
            server.write(topic, t_ns, data)
            sent += 1
    finally:
        server.close()
    return sent


def replay(bag: Path, rate: float = 1.0, topics: list[str] | None = None, restamp: bool = True,
           stop: threading.Event | None = None, context=None, clock: bool = False,
           on_time: Callable[[int], None] | None = None) -> int:
    """Republish ``bag``; returns the number of messages sent. ``stop`` ends it early.

    ``clock``: publish ``/clock`` (rosgraph_msgs/Clock) with each message's recorded time just
    before the message, so that nodes with ``use_sim_time`` run on the bag's time; the header
    stamps are then kept as recorded. ``on_time(t_ns)`` is called with that time first.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from ..nodes.qos import offered

    stop = stop or threading.Event()
    info, wanted = _topics(bag, topics, rate)
    own_context = context is None
    context = context or Context()
    if own_context:
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("tov_replay", context=context)
    sent = 0
    restamp = restamp and not clock  # on the bag's clock the recorded stamps are current
    try:
        publishers = {t: node.create_publisher(message_class(info.topics[t].type_name), t,
                                               _qos(t, info.topics[t].qos)) for t in wanted}
        clock_publisher = node.create_publisher(message_class(CLOCK_TYPE), CLOCK, offered(CLOCK)) if clock else None
        stop.wait(DISCOVERY_WAIT_S)
        for topic, type_name, t_ns, data in paced(bag, rate, wanted, stop):
            if on_time is not None:
                on_time(t_ns)
            if clock_publisher is not None:
                clock_publisher.publish(_clock_message(t_ns))
            if restamp:
                data = _restamped(data, type_name, time.time_ns() - t_ns)
            publishers[topic].publish(data)
            sent += 1
        if any(t in LATCHED_TOPICS for t in wanted):
            stop.wait(LATCHED_HOLD_S)  # keep latched samples available to late joiners for a moment
    finally:
        node.destroy_node()
        if own_context:
            rclpy.try_shutdown(context=context)
    return sent
