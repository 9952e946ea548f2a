"""Standard ROS diagnostics and message ages, shared by the nodes.

:class:`Diagnostics` publishes a node's state on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray,
what rqt_robot_monitor and Foxglove's Diagnostics panel read): one ``DiagnosticStatus`` per
node, ``hardware_id`` = the node name, ``name`` = ``"<node>: <what>"``, level OK/WARN/ERROR
with the reason as its message, and key values; every ``period`` (1 s) and at once when the
level or the message changes. The node gives a ``report()`` callback that returns
``(level, message, values)``; :meth:`Diagnostics.changed` (cheap: a comparison) takes the
node's state name each cycle and publishes when it changes; :meth:`Diagnostics.tick` counts
the node's cycles, reported as ``rate_hz``.

:func:`message_time` is when a message's data was taken: its header stamp, on the node's ROS
clock (so ages are right with ``use_sim_time``), or its arrival on that clock when the
publisher left the stamp at zero (a stamp that cannot be trusted).
"""
from __future__ import annotations

from typing import Callable, Hashable, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from ..contract import DIAGNOSTICS, DIAGNOSTICS_PERIOD_S
from .conversions import nanoseconds_to_time, time_to_nanoseconds
from .qos import offered

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

Report = Callable[[], "tuple[int, str, Mapping[str, str]]"]


def message_time(node: Node, stamp) -> int:
    """Node-clock time (ns) of a message with header ``stamp``: the stamp, or now if it is zero."""
    stamp_ns = time_to_nanoseconds(stamp)
    return stamp_ns if stamp_ns > 0 else node.get_clock().now().nanoseconds


class Diagnostics:
    """``/diagnostics`` of one node (module docstring)."""

    def __init__(self, node: Node, what: str, report: Report, period: float = DIAGNOSTICS_PERIOD_S):
        self._node = node
        self._name = f"{node.get_name()}: {what}"
        self._report = report
        self._publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS, offered(DIAGNOSTICS))
        self._state: Hashable | None = None
        self._ticks = 0
        self._window_start = node.get_clock().now().nanoseconds
        node.create_timer(period, self.publish)

    def tick(self) -> None:
        """One cycle of the node (its rate is reported)."""
        self._ticks += 1

    def changed(self, state: Hashable) -> None:
        """The node's state (a name, e.g. its status, or a tuple of them): published at once when it
        differs from the last."""
        if state != self._state:
            self._state = state
            self.publish()

    def publish(self) -> None:
        level, message, values = self._report()
        now = self._node.get_clock().now().nanoseconds
        elapsed = (now - self._window_start) * 1e-9
        pairs = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        if elapsed > 0:
            pairs.append(KeyValue(key="rate_hz", value=f"{self._ticks / elapsed:.1f}"))
        self._ticks, self._window_start = 0, now
        status = DiagnosticStatus(level=level, name=self._name, message=message,
                                  hardware_id=self._node.get_name(), values=pairs)
        array = DiagnosticArray(status=[status])
        array.header.stamp = nanoseconds_to_time(now)
        self._publisher.publish(array)
