"""A device-rate loop on its own thread: ``step(now_ns)`` at absolute deadlines (docs/design.md §7).

rclpy timers cost most of a core at 1 kHz (each tick goes through the executor's wait set and
Python dispatch) and drift: a late tick pushes the next one. The haptic master and the slave arm
run their cycle here instead, on a thread of their own,

    deadline_k = start + k·period,   sleep until deadline_k, then step(node clock now)

so a late cycle does not delay the following ones; a lag beyond :data:`MAX_LAG_S` (the process was
suspended or starved) restarts the schedule from now instead of running the missed cycles back
to back. The thread inherits the scheduling of the node's process (real-time where the system
allows it, :mod:`..realtime`, asked by ``run_node``) and reports it as :attr:`DeviceLoop.grant`. The node's
subscriptions and parameter services stay on the executor's thread: what they share with the step is handed over
under the node's lock.

An exception in ``step`` stops the loop and is raised again on the executor's thread (a
:data:`CHECK_PERIOD_S` timer), so the node ends as it did when the cycle ran in a timer.
"""
from __future__ import annotations

import threading
import time
from typing import Callable

from rclpy.node import Node

from .. import realtime

MAX_LAG_S = 0.05
CHECK_PERIOD_S = 0.1


class DeviceLoop:
    """Runs ``step(now_ns)`` every ``period_s`` on a thread, for ``node`` (role: :data:`..realtime.PRIORITIES`)."""

    def __init__(self, node: Node, period_s: float, step: Callable[[int], None], role: str):
        self._node = node
        self._period_ns = int(round(period_s * 1e9))
        self._step = step
        self._role = role
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self.grant: realtime.Grant | None = None
        self._started = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"{role} loop", daemon=True)
        self._watch = node.create_timer(CHECK_PERIOD_S, self._raise_failure)

    def start(self) -> None:
        """Start the loop (once the node is complete: the first step may follow at once)."""
        self._thread.start()
        self._started.wait(1.0)

    def _run(self) -> None:
        self.grant = realtime.current(self._role)
        self._started.set()
        clock = self._node.get_clock()
        context = self._node.context
        deadline = time.monotonic_ns()
        try:
            while not self._stop.is_set() and context.ok():
                deadline += self._period_ns
                delay = deadline - time.monotonic_ns()
                if delay > 0:
                    time.sleep(delay * 1e-9)
                elif -delay > MAX_LAG_S * 1e9:
                    deadline = time.monotonic_ns()
                if self._stop.is_set():
                    break
                self._step(clock.now().nanoseconds)
        except BaseException as error:  # handed to the executor's thread, which ends the node
            if context.ok() and not self._stop.is_set():
                self._error = error

    def _raise_failure(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def stop(self) -> None:
        """Stop the loop and wait for the step in progress (call before destroying the node)."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._watch.cancel()
