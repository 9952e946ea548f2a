"""Supervision of a session's nodes: start-up, the release, the run phase and why it ended.

A :class:`Supervisor` watches the node processes (:mod:`.launch`) and the recorder through the
phases of :mod:`.orchestrator`:

- start-up (:meth:`Supervisor.wait_until_up`): every node of a stage in the ROS graph and each
  of its contract topics delivered once (the error names the nodes that did not come up and
  their silent topics);
- the slave commanded (:meth:`Supervisor.wait_until_commanded`): ``/slave/status`` leaves
  ``stale_command`` (:func:`watch_slave_commands`), so that the slave hears the master before
  the operator moves;
- the release (:meth:`Supervisor.release`): the held parameters set to the session's values
  through the nodes' parameter services;
- the run (:meth:`Supervisor.supervise`), until one of the end reasons of
  :attr:`Supervisor.reason`: ``duration``, ``settled`` (the master's speed below
  ``settle_speed`` and ``settle_angular_speed`` for ``settle_time_s`` after ``min_time_s``, and
  nobody engaged: an operator deciding, :func:`watch_operator_decision`, or a person who may be
  driving the master),
  ``stopped`` (a stop request) or ``node_died``; a :class:`Status` per second, and the CPU
  use and real-time grant of every process.

Each phase returns ``(failed node or None, message)``; a node that dies in any phase is
reported with its exit code or signal and its last stderr lines.
"""
from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..contract import (COST, CUE_WRENCH, DIAGNOSTICS, GRIPPER_POSE, HAPTIC_MASTER, MASTER_TWIST, OBJECT_POSE,
                        OPERATOR_DECIDING, RECORDED_TYPES, SLAVE_ARM, SLAVE_STATUS, STARTUP_TOPICS, TOPICS)
from ..realtime import process_grant
from .config import NodeSpec, SessionSettings, released_parameters
from .launch import NodeProcess
from .processes import cpu_seconds

# Which node publishes each topic of the contract (docs/design.md §4), for start-up errors.
PUBLISHER_OF: dict[str, str] = {topic: TOPICS[topic].publisher for topic in RECORDED_TYPES}


RELEASE_TIMEOUT_S = 15.0  # real-time nodes beside a busy machine can starve the answer's delivery to us


@dataclass
class Status:
    elapsed_s: float
    H: float | None
    force: float | None
    distance: float | None

    def line(self) -> str:
        def value(x: float | None, unit: str, digits: str) -> str:
            return "n/a" if x is None else f"{x:{digits}}{unit}"
        return (f"t={self.elapsed_s:6.1f} s  H={value(self.H, '', '9.4f')}  "
                f"|f|={value(self.force, ' N', '6.3f')}  d={value(self.distance, ' m', '6.3f')}")


def watch_slave_commands(node) -> threading.Event:
    """An event set once ``/slave/status`` says the slave receives commands (any status but
    ``stale_command``: while held, the master's zero twists count)."""
    from diagnostic_msgs.msg import DiagnosticArray

    from ..nodes.qos import offered
    from ..teleop.slave import SlaveStatus

    commanded = threading.Event()

    def on_status(message) -> None:
        for status in message.status:
            if any(kv.key == "status" and kv.value != SlaveStatus.STALE_COMMAND.value for kv in status.values):
                commanded.set()

    node.create_subscription(DiagnosticArray, SLAVE_STATUS, on_status, offered(SLAVE_STATUS))
    return commanded


def watch_operator_decision(node) -> threading.Event:
    """An event set while the master's ``/diagnostics`` say its operator is deciding (a
    re-grasping operator that has yielded to the cue and not yet committed to a grasp)."""
    from diagnostic_msgs.msg import DiagnosticArray

    from ..nodes.qos import offered

    deciding = threading.Event()

    def on_diagnostics(message) -> None:
        for status in message.status:
            if status.hardware_id == HAPTIC_MASTER:
                value = next((kv.value for kv in status.values if kv.key == OPERATOR_DECIDING), "false")
                if value == "true":
                    deciding.set()
                else:
                    deciding.clear()

    node.create_subscription(DiagnosticArray, DIAGNOSTICS, on_diagnostics, offered(DIAGNOSTICS))
    return deciding


def parameter_clients(node, parameters: dict[str, Any]) -> dict[str, Any]:
    """A parameter client per node whose parameters :meth:`Supervisor.release` sets, made on the
    recorder's node before its executor spins."""
    from rclpy.parameter_client import AsyncParameterClient

    return {target: AsyncParameterClient(node, f"/{target}") for target in released_parameters(parameters)}


def died(processes: list[NodeProcess], when: str) -> tuple[str | None, str]:
    """The first process that ended, and what to say about it (``when``: in which phase)."""
    for process in processes:
        code = process.poll()
        if code is not None:
            how = f"was killed by signal {-code}" if code < 0 else f"exited with code {code}"
            tail = process.stderr_tail()
            text = f"node {process.name} {how} {when}"
            if tail:
                text += "; last stderr lines:\n  " + "\n  ".join(tail)
            return process.name, text
    return None, ""


class Supervisor:
    """The phases of one session (module docstring); ``stop`` is the session's stop request."""

    def __init__(self, settings: SessionSettings, duration: float, stop: threading.Event,
                 log: Callable[[str], None], status_sink: Callable[[Status], None] | None = None):
        self.settings = settings
        self.duration = duration
        self._stop = stop
        self._log = log
        self._status_sink = status_sink
        self.reason = "stopped"
        """Why the run ended: duration | settled | stopped | node_died | startup_failed."""
        self.cpu: dict[str, float] = {}
        """CPU use during the run phase, in % of one core, per process (the recorder is ``tov_session``)."""
        self.realtime: dict[str, str] = {}
        """Per process, the real-time scheduling its threads were granted."""

    def wait_until_up(self, node, recorder, processes: list[NodeProcess], specs: list[NodeSpec],
                      deadline: float) -> tuple[str | None, str]:
        """Until every node of ``specs`` is in the graph and each of its topics has delivered."""
        while not self._stop.is_set():
            failed, text = died(processes, "during start-up")
            if failed is not None:
                return failed, text
            names = set(node.get_node_names())
            counts = recorder.counts()
            silent = [topic for topic in STARTUP_TOPICS if counts[topic] == 0]
            down = [spec.name for spec in specs
                    if spec.name not in names or any(PUBLISHER_OF[t] == spec.name for t in silent)]
            if not down:
                return None, ""
            if time.monotonic() > deadline:
                first = down[0]
                details = []
                for name in down:
                    quiet = [t for t in silent if PUBLISHER_OF[t] == name]
                    why = "not in the ROS graph" if name not in names else "no messages on " + ", ".join(quiet)
                    details.append(f"{name} ({why})")
                return first, (f"node {first} did not come up within {self.settings.startup_timeout_s:g} s: "
                               + "; ".join(details))
            time.sleep(0.05)
        return None, ""

    def wait_until_commanded(self, commanded: threading.Event, processes: list[NodeProcess],
                             deadline: float) -> tuple[str | None, str]:
        """Until the slave receives the master's twists (or a node dies, or the start-up deadline)."""
        while not self._stop.is_set():
            failed, text = died(processes, "during start-up")
            if failed is not None:
                return failed, text
            if commanded.wait(0.05):
                return None, ""
            if time.monotonic() > deadline:
                return SLAVE_ARM, (f"node {SLAVE_ARM} received no {MASTER_TWIST} within "
                                   f"{self.settings.startup_timeout_s:g} s (its {SLAVE_STATUS} says stale_command): "
                                   "the master and the slave did not match")
        return None, ""

    def release(self, clients: dict[str, Any], parameters: dict[str, Any]) -> tuple[str | None, str]:
        """Set the held parameters to the session's own values (parameter services)."""
        from rclpy.parameter import Parameter

        for target, values in released_parameters(parameters).items():
            client = clients[target]
            if not client.wait_for_services(timeout_sec=RELEASE_TIMEOUT_S):
                return target, f"node {target} offers no parameter services: cannot start the session"
            future = client.set_parameters([Parameter(name, value=value) for name, value in values.items()])
            deadline = time.monotonic() + RELEASE_TIMEOUT_S
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.01)
            if not future.done():
                return target, f"node {target} did not answer the parameter change that starts the session"
            # One result per parameter, in the order of the request.
            refused = [(name, r.reason) for name, r in zip(values, future.result().results) if not r.successful]
            if refused:
                return target, f"node {target} refused the session's parameter {refused[0][0]}: {refused[0][1]}"
        return None, ""

    def supervise(self, recorder, processes: list[NodeProcess],
                  engaged: Callable[[], bool] | None = None) -> tuple[str | None, str]:
        """The run phase: the grants of every process, then :meth:`_run_phase` (which does not
        call the run settled while ``engaged()``: an operator that has not chosen its grasp, a
        person who may be driving the master)."""
        start = time.monotonic()
        cpu_start = self._cpu_sample(processes)
        self.realtime = {p.name: process_grant(p.pid) for p in processes}
        self.realtime["tov_session"] = process_grant(os.getpid())
        refused = [name for name, grant in self.realtime.items() if grant == "none"]
        self._log("real-time scheduling: " + ", ".join(f"{name} {grant}" for name, grant in self.realtime.items())
                  + (f" (not allowed for {', '.join(refused)}: normal priority)" if refused else ""))
        return self._run_phase(recorder, processes, start, cpu_start, engaged or (lambda: False))

    def _run_phase(self, recorder, processes: list[NodeProcess], start: float, cpu_start: dict[str, float | None],
                   engaged: Callable[[], bool]) -> tuple[str | None, str]:
        settings = self.settings
        next_status = start
        rest_since: float | None = None
        while True:
            now = time.monotonic()
            elapsed = now - start
            failed, text = died(processes, f"{elapsed:.1f} s into the session")
            if failed is not None:
                self.reason = "node_died"
                return failed, text
            self.cpu = self._cpu_use(cpu_start, self._cpu_sample(processes), elapsed)
            if self._stop.is_set():
                self.reason = "stopped"
                return None, ""
            if elapsed >= self.duration:
                self.reason = "duration"
                return None, ""
            twist = recorder.latest(MASTER_TWIST)
            if twist is not None:
                linear = twist[1].twist.linear
                angular = twist[1].twist.angular
                at_rest = (math.sqrt(linear.x ** 2 + linear.y ** 2 + linear.z ** 2) < settings.settle_speed
                           and math.sqrt(angular.x ** 2 + angular.y ** 2 + angular.z ** 2)
                           < settings.settle_angular_speed)
                # a master at rest while its operator still decides is not the end of the trial
                rest_since = (rest_since or now) if at_rest and not engaged() else None
                if rest_since is not None and elapsed >= settings.min_time_s \
                        and now - rest_since >= settings.settle_time_s:
                    self.reason = "settled"
                    return None, ""
            if self._status_sink is not None and now >= next_status:
                self._status_sink(self._status(recorder, elapsed))
                next_status += 1.0
            self._stop.wait(0.1)

    @staticmethod
    def _cpu_sample(processes: list[NodeProcess]) -> dict[str, float | None]:
        sample = {p.name: cpu_seconds(p.pid) for p in processes}
        sample["tov_session"] = cpu_seconds(os.getpid())
        return sample

    @staticmethod
    def _cpu_use(start: dict[str, float | None], end: dict[str, float | None], wall: float) -> dict[str, float]:
        if wall <= 0:
            return {}
        return {name: 100.0 * (end[name] - start[name]) / wall for name in start
                if start[name] is not None and end.get(name) is not None}

    @staticmethod
    def _status(recorder, elapsed: float) -> Status:
        from ..nodes.conversions import pose_stamped_to_matrix

        cost = recorder.latest(COST)
        cue = recorder.latest(CUE_WRENCH)
        gripper = recorder.latest(GRIPPER_POSE)
        target = recorder.latest(OBJECT_POSE)
        force = None
        if cue is not None:
            f = cue[1].wrench.force
            force = math.sqrt(f.x ** 2 + f.y ** 2 + f.z ** 2)
        distance = None
        if gripper is not None and target is not None:
            try:
                distance = float(np.linalg.norm(pose_stamped_to_matrix(gripper[1])[:3, 3]
                                                - pose_stamped_to_matrix(target[1])[:3, 3]))
            except ValueError:
                distance = None
        return Status(elapsed, None if cost is None else float(cost[1].data), force, distance)
