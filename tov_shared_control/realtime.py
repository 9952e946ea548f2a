"""Real-time scheduling of the device-rate loops, where the system allows it (docs/design.md §7).

A process asks for ``SCHED_FIFO`` at the priority of its role (:data:`PRIORITIES`) with
:func:`request` from its main thread before it starts rclpy, so that every thread it starts
later inherits it, the DDS threads that receive its messages and the device loops too (on
Linux ``sched_setscheduler(0, …)`` sets the calling thread, and new threads inherit the
creator's policy; :func:`current` tells a thread what it got). Nodes built inside another
program (tests) run at that program's priority. The order follows what a late cycle costs:

    haptic_master 80 > slave_arm 70 > tov_cue 60 > path_provider 55 > recorder 50

the master's 1 kHz device loop first (a late master step is felt by the operator and delays the
slave's command), then the slave's control loop, then the cue, then the object pose (50 Hz, but
the cue goes stale without it), then the recording. All of them
sleep between cycles, so a FIFO thread never holds a core for longer than one cycle's work (and
the kernel's real-time throttling, ``sched_rt_runtime_us``, bounds it anyway).

Real-time scheduling is never required: without the privilege (``CAP_SYS_NICE`` or an
``RLIMIT_RTPRIO`` ≥ the priority) the request is refused, the loop runs at normal priority and
the refusal is reported (:class:`Grant`). :func:`thread_policies` reads, from outside, what each
thread of a process was granted (``/proc/<pid>/task/<tid>/stat``, fields 40–41), so the session
can report it without trusting the node's word.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

PRIORITIES = {"haptic_master": 80, "slave_arm": 70, "tov_cue": 60, "path_provider": 55, "recorder": 50}
ENVIRONMENT = "TOV_REALTIME"
POLICY_NAMES = {0: "SCHED_OTHER", 1: "SCHED_FIFO", 2: "SCHED_RR", 3: "SCHED_BATCH", 5: "SCHED_IDLE",
                6: "SCHED_DEADLINE"}


@dataclass(frozen=True)
class Grant:
    """The outcome of a request: ``granted`` and, if not, why."""

    role: str
    priority: int
    granted: bool
    reason: str = ""

    def describe(self) -> str:
        if self.granted:
            return f"real-time scheduling: SCHED_FIFO priority {self.priority} ({self.role})"
        return f"real-time scheduling not granted ({self.reason}): normal priority ({self.role})"


def request(role: str) -> Grant:
    """Ask SCHED_FIFO at the priority of ``role`` for the calling thread; never raises.

    Opt-in: only with ``TOV_REALTIME=on`` in the environment. Granted on this 2-core machine,
    the FIFO device loops took 72–73 % of a core each and starved the recorder's normal-priority
    DDS threads (every topic recorded at 8 Hz, idle machine), so by default nothing is asked."""
    priority = PRIORITIES[role]
    if os.environ.get(ENVIRONMENT, "off").lower() != "on":
        return Grant(role, priority, False, f"{ENVIRONMENT} is not on")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as error:  # EPERM without the privilege; no SCHED_FIFO off Linux
        return Grant(role, priority, False, getattr(error, "strerror", None) or str(error))
    return Grant(role, priority, True)


def current(role: str) -> Grant:
    """What the calling thread runs at, as a :class:`Grant` for ``role`` (a thread inherits the
    policy of the thread that started it)."""
    try:
        policy, priority = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    except (OSError, AttributeError) as error:
        return Grant(role, PRIORITIES[role], False, getattr(error, "strerror", None) or str(error))
    if policy in (getattr(os, "SCHED_FIFO", None), getattr(os, "SCHED_RR", None)):
        return Grant(role, priority, True)
    return Grant(role, PRIORITIES[role], False, f"running {POLICY_NAMES.get(policy, str(policy))}")


def reset() -> None:
    """Back to normal scheduling for the calling thread (always allowed)."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        pass


def thread_policies(pid: int) -> dict[int, tuple[str, int]]:
    """``{tid: (policy name, real-time priority)}`` of every thread of ``pid`` (empty if gone)."""
    policies = {}
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        return {}
    for task in tasks:
        try:
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        # After the command name, field 3 (state) is index 0: rt_priority is field 40, policy 41.
        priority, policy = int(fields[37]), int(fields[38])
        policies[int(task.name)] = (POLICY_NAMES.get(policy, str(policy)), priority)
    return policies


def process_grant(pid: int) -> str:
    """What the threads of ``pid`` run at: ``"SCHED_FIFO 80"`` (the highest), or ``"none"``."""
    granted = [(priority, policy) for policy, priority in thread_policies(pid).values()
               if policy in ("SCHED_FIFO", "SCHED_RR")]
    if not granted:
        return "none"
    priority, policy = max(granted)
    return f"{policy} {priority}"
