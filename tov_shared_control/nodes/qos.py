"""The contract's QoS descriptions (:class:`..contract.Qos`) as rclpy profiles."""
from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..contract import TOPICS, Qos

_RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {"volatile": DurabilityPolicy.VOLATILE, "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}


@lru_cache(maxsize=None)
def profile(qos: Qos) -> QoSProfile:
    """The rclpy profile of ``qos`` (keep-last history of ``qos.depth``)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=qos.depth,
                      reliability=_RELIABILITY[qos.reliability], durability=_DURABILITY[qos.durability])


def offered(topic: str) -> QoSProfile:
    """The profile the contract's publisher of ``topic`` offers (docs/design.md §4)."""
    return profile(TOPICS[topic].qos)


def deeper(topic: str, depth: int) -> QoSProfile:
    """The offered profile of ``topic`` with a subscriber's own history ``depth``: depth is not
    matched between publisher and subscriber, and a deeper queue keeps what arrived while the
    subscriber's process was not scheduled."""
    return profile(replace(TOPICS[topic].qos, depth=depth))
