"""One shared-control session: the four nodes as processes, a recorder, a supervised run.

:class:`Session` runs, in order (configuration in :mod:`.config`, the node processes in
:mod:`.launch`, the watching of start-up and run in :mod:`.supervisor`):

1. configuration: the YAML params file (one ``ros__parameters`` section per node, plus the
   ``tov_session`` section of :class:`.config.SessionSettings`), the session options mapped onto node
   parameters (:data:`.config.OPTION_PARAMETERS`) and ``--set node.param=value`` overrides, merged
   into ``<bag>/session.yaml`` (the exact parameters of the run, kept with the bag; the nodes
   start from ``<bag>/logs/startup.yaml``, the same with the hold of step 5);
2. an unused ``ROS_DOMAIN_ID`` heard only on this machine (:func:`.domain.claim_domain`), so
   concurrent sessions never hear each other;
3. the recorder (:mod:`.recorder`) in this process, before the nodes (their discovery
   announcements then find it at once): its thread takes the messages, its node (discovery,
   parameter clients, watchers) spins on an executor thread; a live server given to the
   session (:mod:`.live`) is the recorder's second sink beside the bag, and with the ``foxglove``
   operator its clients' twists go out on ``/operator/teleop`` (recorded too); in a two-host
   session (:mod:`.network`) the recorder runs on the robot's side of the link;
4. the nodes, each its own process in its own process group, killed by the kernel if this
   process dies (``PR_SET_PDEATHSIG``), stdout/stderr to ``<bag>/logs/<node>.{stdout,stderr}``;
   in a two-host session haptic_master in the operator's namespace, the others in the robot's;
5. start-up, in stages (the haptic master last), with the operator holding the master still
   and the cue off (:data:`.config.HOLD_PARAMETERS`): bounded wait until every node is in the graph and
   every topic has delivered a message (the error names the nodes that did not come up and
   their silent topics), then ``hold_s``, then until the slave reports on ``/slave/status``
   that it receives ``/master/twist`` (its own DDS match with the master, which can lag the
   recorder's by seconds: a velocity-coupled slave that misses the first twists of the
   operator loses that motion for good); then the session's operator and guidance are set
   through the nodes' parameter services, which starts the session;
6. the run, until ``duration`` (from the end of start-up) or until the master has settled
   (speed below ``settle_speed`` for ``settle_time_s`` after ``min_time_s``; never while a
   client of the live server may be driving the ``foxglove`` operator), a stop request
   (SIGINT/SIGTERM: :meth:`Session.request_stop`), or a node dying; a status line per second;
7. the stop: SIGINT to every node, SIGTERM after ``stop_timeout_s``, SIGKILL after
   ``kill_timeout_s``; then the recorder stops and the bag is finalised.

The outcome's exit code is 0 for a completed or requested stop, 1 if a node died or did not
come up (``failed_node`` names it, the message quotes its last stderr lines).
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import yaml

from ..contract import HAPTIC_MASTER, RECORDED_TYPES, TELEOP, TF, TF_STATIC, TOPICS
from .bag import BagWriter
from .config import (LIVE_OPERATOR, NODES, SETTINGS_SECTION, SessionOptions, SessionSettings, held_parameters,
                     master_base_rotation)
from .domain import claim_domain
from .launch import NodeProcess, stop_processes
from .network import OPERATOR, ROBOT, TwoHosts
from .supervisor import Status, Supervisor, parameter_clients, watch_operator_decision, watch_slave_commands

EXIT_OK = 0
EXIT_NODE_FAILED = 1
NETWORK_VARIABLES = ("ROS_STATIC_PEERS", "FASTDDS_BUILTIN_TRANSPORTS")  # set by a two-host session only


@dataclass
class SessionOutcome:
    exit_code: int
    failed_node: str | None
    message: str
    reason: str          # duration | settled | stopped | node_died | startup_failed
    domain_id: int
    bag: Path
    node_pids: dict[str, int]
    cpu: dict[str, float] = field(default_factory=dict)
    """CPU use during the run phase, in % of one core, per process (the recorder is ``tov_session``)."""
    released_ns: int | None = None
    """Wall-clock time (ns, the recorder's clock) the operator and cue were released; None if never."""
    ended_ns: int | None = None
    """Wall-clock time (ns) the run phase ended (before the nodes are stopped); None if it never ran."""
    realtime: dict[str, str] = field(default_factory=dict)
    """Per process, the real-time scheduling its threads were granted (:func:`..realtime.process_grant`)."""


class Session:
    """Runs one session; call :meth:`run` once (from the main thread)."""

    def __init__(self, options: SessionOptions, parameters: dict[str, Any], settings: SessionSettings,
                 status_sink: Callable[[Status], None] | None = None, log: Callable[[str], None] | None = None,
                 live=None, network=None):
        """``live``: a :class:`.live.LiveServer` that serves the session as it records (the caller
        starts and stops it); ``network``: the :class:`.network.LinkSettings` of a two-host session
        (:mod:`.network`), or None for one host."""
        self.options = options
        self._live = live
        self.network = network
        self._log = log or (lambda text: None)
        self.parameters = parameters
        self.settings = settings
        self._stop = threading.Event()
        self._supervisor = Supervisor(settings, options.duration, self._stop, self._log, status_sink)
        self._released_ns: int | None = None
        self._ended_ns: int | None = None

    def request_stop(self) -> None:
        """Ask for a clean stop (safe from a signal handler)."""
        self._stop.set()

    def run(self) -> SessionOutcome:
        import rclpy
        from rclpy.context import Context

        from ..nodes.params import events_executor
        from ..nodes.qos import offered
        from .bag import message_class
        from .recorder import Recorder

        supervisor = self._supervisor
        bag = self.options.bag
        live = self._live
        writer = BagWriter(bag)
        kept = {**self.parameters, SETTINGS_SECTION: {"ros__parameters": asdict(self.settings)}}
        (bag / "session.yaml").write_text(yaml.safe_dump(kept, sort_keys=False))
        params_file = bag / "logs" / "startup.yaml"  # the session's parameters, held (HOLD_PARAMETERS)
        params_file.parent.mkdir(parents=True, exist_ok=True)
        params_file.write_text(yaml.safe_dump(held_parameters(self.parameters), sort_keys=False))
        lease = claim_domain()
        env = lease.environment()
        env["ROS_LOG_DIR"] = str((bag / "logs" / "ros").resolve())
        hosts = None if self.network is None else TwoHosts(lease.domain_id, self.network)
        recorder_env = env if hosts is None else hosts.environment(ROBOT, env)
        for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR", *NETWORK_VARIABLES):
            if key in recorder_env:
                os.environ[key] = recorder_env[key]
            else:
                os.environ.pop(key, None)
        os.environ.pop("ROS_LOCALHOST_ONLY", None)
        processes: list[NodeProcess] = []
        context = Context()
        executor = None
        spinner = None
        recording = threading.Event()
        recording.set()
        recorder = None
        node = None
        failed, message = None, ""
        try:
            if hosts is not None:  # the recorder is on the robot's side, with its DDS threads
                hosts.create()
                hosts.enter(ROBOT)
                self._log(f"two hosts: {hosts.namespaces[OPERATOR]} ({hosts.addresses[OPERATOR]}, haptic_master) and "
                          f"{hosts.namespaces[ROBOT]} ({hosts.addresses[ROBOT]}); link {self.network.delay_ms:g} ms "
                          f"round trip, jitter {self.network.jitter_ms:g} ms, loss {self.network.loss_percent:g} %"
                          + (" (a user-space link: this kernel has no netem)" if hosts.emulated else ""))
            # The recorder's participant exists before the nodes start, so that each node's
            # discovery announcements find it at once (no wait for the periodic re-announcement).
            rclpy.init(context=context, domain_id=lease.domain_id, signal_handler_options=_no_signal_handlers())
            node = rclpy.create_node("tov_session_recorder", context=context)
            topics = dict(RECORDED_TYPES)
            if live is not None:
                if self.options.operator == LIVE_OPERATOR:
                    live.teleop = node.create_publisher(message_class(TOPICS[TELEOP].type), TELEOP,
                                                        offered(TELEOP)).publish
                    topics[TELEOP] = TOPICS[TELEOP].type
                self._log(f"serving the session live on ws://{live.host}:{live.port} (Foxglove)")
            recorder = Recorder(node, [writer] + ([live] if live is not None else []), topics,
                                self.settings.flush_period_s)
            commanded = watch_slave_commands(node)
            deciding = watch_operator_decision(node)
            clients = parameter_clients(node, self.parameters)
            executor = events_executor(context)
            executor.add_node(node)
            spinner = threading.Thread(target=_spin_recorder, args=(executor, context, recording),
                                       name="recorder executor", daemon=True)
            spinner.start()
            heard = "localhost only" if hosts is None else "the two hosts' link only"
            self._log(f"ROS_DOMAIN_ID {lease.domain_id} ({heard}); recording to {bag}")
            deadline = time.monotonic() + self.settings.startup_timeout_s
            for stage in sorted({spec.stage for spec in NODES}):
                specs = [spec for spec in NODES if spec.stage == stage]
                for spec in specs:
                    side = OPERATOR if spec.name == HAPTIC_MASTER else ROBOT
                    processes.append(NodeProcess(spec, params_file, bag / "logs",
                                                 env if hosts is None else hosts.environment(side, env)))
                self._log("started " + ", ".join(f"{p.name} (pid {p.pid})" for p in processes[-len(specs):]))
                failed, message = supervisor.wait_until_up(node, recorder, processes, specs, deadline)
                if failed is not None or self._stop.is_set():
                    break
            if failed is None and not self._stop.is_set():
                self._stop.wait(self.settings.hold_s)
                failed, message = supervisor.wait_until_commanded(commanded, processes, deadline)
            if failed is None and not self._stop.is_set():
                failed, message = supervisor.release(clients, self.parameters)
            if failed is None and not self._stop.is_set():
                self._released_ns = time.time_ns()
                self._log("all nodes up, every topic flowing, operator and cue released: session started")
                if recorder.grant is not None and not recorder.grant.granted:
                    self._log(recorder.grant.describe())
                if live is not None and self.options.operator == LIVE_OPERATOR:  # or a person at the wheel
                    def engaged() -> bool:
                        return deciding.is_set() or live.clients > 0
                else:
                    engaged = deciding.is_set
                failed, message = supervisor.supervise(recorder, processes, engaged)
                self._ended_ns = time.time_ns()
            elif failed is not None:
                supervisor.reason = "startup_failed"
        finally:
            stop_processes(processes, self.settings.stop_timeout_s, self.settings.kill_timeout_s)
            recording.clear()
            if spinner is not None:
                spinner.join(timeout=2.0)
            if executor is not None:
                executor.shutdown(timeout_sec=2.0)
            if recorder is not None:
                recorder.stop()
            self._add_transform_tree(writer)
            writer.close()
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown(context=context)
            for process in processes:
                process.close()
            if hosts is not None:
                counts = hosts.link_counts()
                if counts is not None:
                    self._log("link: " + "; ".join(f"{direction} {c['forwarded']} packets, {c['lost']} lost"
                                                   for direction, c in counts.items()))
                hosts.remove()
            domain_id = lease.domain_id
            lease.release()
        return SessionOutcome(EXIT_OK if failed is None else EXIT_NODE_FAILED, failed, message,
                              supervisor.reason, domain_id, bag, {p.name: p.pid for p in processes}, supervisor.cpu,
                              self._released_ns, self._ended_ns, supervisor.realtime)

    def _add_transform_tree(self, writer: BagWriter) -> None:
        """/tf and /tf_static derived from the recorded topics (session/transforms.py), after the
        run, so that deriving them never competes with the nodes for the CPU."""
        from .transforms import add_tf_to_bag

        try:
            added = add_tf_to_bag(writer, master_base_rotation(self.parameters))
        except (ValueError, OSError) as error:  # a bag without its tree is still a bag
            self._log(f"no {TF} in the bag: {error}")
            return
        self._log(f"{TF}, {TF_STATIC}: {added} messages derived from the recorded joint states and object poses")


RECORDER_SPIN_S = 0.05


def _spin_recorder(executor, context, recording: threading.Event) -> None:
    """The recorder node's executor thread while ``recording`` is set: discovery, parameter
    clients and watchers (the messages themselves are taken by the recorder's own thread)."""
    while recording.is_set() and context.ok():
        executor.spin_once(timeout_sec=RECORDER_SPIN_S)


def _no_signal_handlers():
    """rclpy must not install its own SIGINT handler: the session handles the signals."""
    from rclpy.signals import SignalHandlerOptions

    return SignalHandlerOptions.NO
