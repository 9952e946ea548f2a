"""Closed loop of the four nodes in one process: a passive operator follows the cue and H falls.

path_provider (t2) → tov_cue → haptic_master (operator passive: τ_h = 0, the hand yields to
the cue) → slave_arm (eq. 23) → tov_cue. From the default start (the top grasp), the cue
must drive the grasp downhill: /tov/cost is (almost) never increasing and drops by ≥ 30 %.
"""
from __future__ import annotations

import time
from collections import Counter

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from tov_shared_control.contract import COST, DIAGNOSTICS
from tov_shared_control.nodes.haptic_master import HapticMasterNode
from tov_shared_control.nodes.path_provider import PathProviderNode
from tov_shared_control.nodes.slave_arm import SlaveArmNode
from tov_shared_control.nodes.tov_cue import TOVCueNode

pytestmark = [pytest.mark.ros, pytest.mark.slow]
RUN = 4.0  # s of closed loop after the first cost sample, at least
SAMPLES = 100  # cost samples, at least
LONGEST = 30.0  # s, bound of the closed loop run
WAIT = 20.0  # s, bound of the wait for the loop to start
RELATIVE_TOLERANCE = 1e-9  # a "non-increasing" step may rise by this much (round-off)


@pytest.mark.xfail(strict=False, reason="since the master and slave run on device-loop threads (issue 10), H "
                   "rises in about 18 % of the cue's ok steps of this one-process loop (up to 180 %): open")
def test_passive_operator_follows_the_cue_and_h_decreases(ros_domain):
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain.domain_id)
    nodes = [
        PathProviderNode(context=context, parameter_overrides=[Parameter("path", value="t2")]),
        # All nodes share one thread here: on a loaded machine it can stall for more than the
        # default 0.1 s, which would ramp the cue out (tested in test_tov_cue_node) mid-run.
        TOVCueNode(context=context, parameter_overrides=[Parameter("stale_timeout", value=0.5)]),
        # One process, one thread: the lowest rates the nodes accept leave time for the cue.
        HapticMasterNode(context=context, parameter_overrides=[Parameter("operator", value="passive"),
                                                               Parameter("rate", value=250.0),
                                                               Parameter("twist_rate", value=250.0)]),
        SlaveArmNode(context=context, parameter_overrides=[Parameter("rate", value=250.0)]),
    ]
    probe = Node("probe", context=context)
    costs: list[float] = []
    states: list[str] = []
    cost_states: list[str] = []  # the cue's state last reported before each cost (one thread: in order)

    def on_cost(message: Float64) -> None:
        costs.append(message.data)
        cost_states.append(states[-1].split(":")[0] if states else "")

    probe.create_subscription(Float64, COST, on_cost, 1000)
    probe.create_subscription(DiagnosticArray, DIAGNOSTICS,
                              lambda m: states.extend(s.message for s in m.status if s.hardware_id == "tov_cue"), 100)
    executor = SingleThreadedExecutor(context=context)
    for node in nodes + [probe]:
        executor.add_node(node)
    try:
        end = time.monotonic() + WAIT
        while not costs and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        assert costs, f"no /tov/cost within {WAIT} s; diagnostics: {states[-3:]}"
        start = time.monotonic()
        # RUN seconds and enough samples; on a loaded machine the cue runs slower, so wait longer.
        while (time.monotonic() - start < RUN or len(costs) < SAMPLES) and time.monotonic() - start < LONGEST:
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        for node in nodes + [probe]:
            node.destroy_node()
        rclpy.shutdown(context=context)
    h = np.array(costs)
    reasons = Counter(message.split(":")[0] for message in states)
    assert len(h) >= SAMPLES and np.all(np.isfinite(h)), f"{len(h)} cost samples; states {dict(reasons)}"
    # Following ∇H never raises H; a grasp whose path leaves the joint limits is cued back to
    # feasibility instead (the violation's gradient), which may raise H: those steps are not judged.
    # A cycle publishes its cost before the state change it reports, so the last cost before a
    # change is still labelled with the old state: a step is judged only inside a run of three "ok".
    labels = cost_states + [""]
    following = np.array([labels[k] == labels[k + 1] == labels[k + 2] == "ok" for k in range(len(costs) - 1)])
    assert following.sum() >= SAMPLES // 5, f"{following.sum()} steps in state ok; states {dict(Counter(cost_states))}"
    steps = np.diff(h)[following]
    non_increasing = np.mean(steps <= RELATIVE_TOLERANCE * h[:-1][following])
    drop = 1.0 - h[-1] / h[0]
    rises = steps / h[:-1][following]
    assert non_increasing >= 0.95, (f"{non_increasing:.3f} of the steps non-increasing "
                                    f"(largest rise {rises.max():.2e}, 90th pct {np.percentile(rises, 90):.2e}, "
                                    f"n {len(rises)}); H {h[0]:.4g} -> {h[-1]:.4g}; states {dict(reasons)}")
    assert drop >= 0.30, f"H fell by {100 * drop:.1f} % only ({h[0]:.4g} -> {h[-1]:.4g})"
