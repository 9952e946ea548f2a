"""nodes/diagnostics.py: one status per node on /diagnostics, at its period and on every change."""
from __future__ import annotations

import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from test_haptic_master_node import Harness

from tov_shared_control.contract import DIAGNOSTICS
from tov_shared_control.nodes.diagnostics import OK, WARN, Diagnostics, message_time

pytestmark = pytest.mark.ros


@pytest.fixture
def harness(ros_domain):
    h = Harness(ros_domain.domain_id)
    yield h
    h.close()


def test_status_names_the_node_and_is_published_on_change_and_periodically(harness):
    node = harness.add(Node("widget", context=harness.context))
    state = {"level": OK, "message": "fine"}
    diagnostics = Diagnostics(node, "thing", lambda: (state["level"], state["message"], {"k": "v"}), period=1.0)
    received = harness.record(DiagnosticArray, DIAGNOSTICS)
    assert harness.spin_until(lambda: received, timeout=10.0)  # the periodic one
    status = received[-1][1].status[0]
    assert (status.hardware_id, status.name, status.level, status.message) == ("widget", "widget: thing", OK, "fine")
    assert {kv.key for kv in status.values} >= {"k", "rate_hz"}
    before = node.get_clock().now().nanoseconds
    for _ in range(50):
        diagnostics.tick()
        diagnostics.changed("a")  # the same state every cycle: one message, not fifty
    after = node.get_clock().now().nanoseconds  # nothing spun meanwhile: no periodic one in between
    state.update(level=WARN, message="degraded")
    diagnostics.changed("b")
    assert harness.spin_until(lambda: received[-1][1].status[0].level == WARN, timeout=30.0)
    assert received[-1][1].status[0].message == "degraded"
    assert sum(before <= m.header.stamp.sec * 10**9 + m.header.stamp.nanosec <= after for _, m in received) == 1


def test_message_time_is_the_stamp_or_the_arrival_when_unstamped(harness):
    node = harness.add(Node("widget", context=harness.context))
    assert message_time(node, Time(sec=12, nanosec=5)) == 12_000_000_005
    before = node.get_clock().now().nanoseconds
    assert before <= message_time(node, Time()) <= node.get_clock().now().nanoseconds
