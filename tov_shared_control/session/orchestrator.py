"""One shared-control session: the four nodes as processes, a recorder, a supervised run.

:class:`Session` runs, in order:

1. configuration: the YAML params file (one ``ros__parameters`` section per node, plus the
   ``tov_session`` section of :class:`SessionSettings`), the session options mapped onto node
   parameters (:data:`OPTION_PARAMETERS`) and ``--set node.param=value`` overrides, merged
   into ``<bag>/session.yaml`` (the exact parameters of the run, kept with the bag; the nodes
   start from ``<bag>/logs/startup.yaml``, the same with the hold of step 5);
2. an unused ``ROS_DOMAIN_ID`` heard only on this machine (:func:`.domain.claim_domain`), so
   concurrent sessions never hear each other;
3. the recorder (:mod:`.recorder`) in this process, on its own executor thread, before the
   nodes (their discovery announcements then find it at once);
4. the nodes, each its own process in its own process group, killed by the kernel if this
   process dies (``PR_SET_PDEATHSIG``), stdout/stderr to ``<bag>/logs/<node>.{stdout,stderr}``;
5. start-up, in stages (the haptic master last), with the operator holding the master still
   and the cue off (:data:`HOLD_PARAMETERS`): bounded wait until every node is in the graph and
   every topic has delivered a message (the error names the nodes that did not come up and
   their silent topics), then ``hold_s``, then until the slave reports on ``/slave/status``
   that it receives ``/master/twist`` (its own DDS match with the master, which can lag the
   recorder's by seconds: a velocity-coupled slave that misses the first twists of the
   operator loses that motion for good); then the session's operator and guidance are set
   through the nodes' parameter services, which starts the session;
6. the run, until ``duration`` (from the end of start-up) or until the master has settled
   (speed below ``settle_speed`` for ``settle_time_s`` after ``min_time_s``), a stop request
   (SIGINT/SIGTERM: :meth:`Session.request_stop`), or a node dying; a status line per second;
7. the stop: SIGINT to every node, SIGTERM after ``stop_timeout_s``, SIGKILL after
   ``kill_timeout_s``; then the recorder stops and the bag is finalised.

The outcome's exit code is 0 for a completed or requested stop, 1 if a node died or did not
come up (``failed_node`` names it, the message quotes its last stderr lines).
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import yaml

from .. import realtime
from ..errors import InputError, read_yaml
from ..path import PAPER_TRAJECTORIES, load_path
from .bag import TOPIC_TYPES, BagWriter
from ..realtime import process_grant
from .domain import claim_domain
from .processes import cpu_seconds

EXIT_OK = 0
EXIT_NODE_FAILED = 1
EXIT_BAD_INPUT = 2
SETTINGS_SECTION = "tov_session"
PACKAGE = "tov_shared_control"


@dataclass(frozen=True)
class NodeSpec:
    name: str        # ROS node name
    executable: str  # console script
    module: str      # tov_shared_control.nodes.<module>, its main() runs the node
    stage: int       # start-up stage: a stage starts once the previous ones are up


# The haptic master (with its simulated operator) starts last, once the cue node computes:
# the operator never moves the arm before the cue exists, and the arm holds still until then
# (the slave halts without master commands).
NODES: tuple[NodeSpec, ...] = (
    NodeSpec("path_provider", "path_provider", "path_provider", 0),
    NodeSpec("slave_arm", "slave_arm_sim", "slave_arm", 0),
    NodeSpec("tov_cue", "tov_cue_node", "tov_cue", 0),
    NodeSpec("haptic_master", "haptic_master_sim", "haptic_master", 1),
)
NODE_NAMES = tuple(spec.name for spec in NODES)

# Which node publishes each topic of the contract (docs/design.md §4), for start-up errors.
PUBLISHER_OF: dict[str, str] = {
    "/robot_description": "slave_arm", "/object/path": "path_provider", "/object/pose": "path_provider",
    "/slave/joint_states": "slave_arm", "/slave/gripper_pose": "slave_arm",
    "/master/pose": "haptic_master", "/master/twist": "haptic_master",
    "/operator/wrench": "haptic_master", "/master/cue_wrench": "tov_cue",
    "/tov/cost": "tov_cue", "/diagnostics": "tov_cue", "/tov/markers": "tov_cue",
}

# The slave's own status (not recorded): before the release, it must say the slave is commanded.
SLAVE_STATUS = "/slave/status"

# Topics that must deliver before the session starts. /tov/cost is published only while a
# joint path exists for the current grasp, so it may be legitimately silent.
REQUIRED_TOPICS = tuple(topic for topic in TOPIC_TYPES if topic != "/tov/cost")

# Session options -> (node, parameter).
OPTION_PARAMETERS: dict[str, tuple[str, str]] = {
    "trajectory": ("path_provider", "path"),
    "operator": ("haptic_master", "operator"),
    "guidance": ("tov_cue", "guidance"),
    "seed": ("haptic_master", "seed"),
}
OPERATORS = ("passive", "goal", "regrasp", "none")
GOAL_OPERATORS = ("goal", "regrasp")  # both aim at tov_session.goal_grasp


@dataclass
class SessionSettings:
    """The ``tov_session`` section of the config (orchestrator timing and thresholds)."""

    startup_timeout_s: float = 30.0   # every node up and every topic flowing within this
    hold_s: float = 2.0               # then the master holds this long before the operator starts:
                                      # the nodes' own DDS matching may lag behind the recorder's
    settle_speed: float = 0.002       # m/s: master linear speed below which it is at rest
    settle_angular_speed: float = 0.02  # rad/s: master angular speed below which it is at rest
    settle_time_s: float = 2.0        # at rest this long ends the session ...
    min_time_s: float = 5.0           # ... but not before this
    stop_timeout_s: float = 3.0       # SIGINT -> SIGTERM after this
    kill_timeout_s: float = 2.0       # SIGTERM -> SIGKILL after this
    flush_period_s: float = 0.5       # bag chunk flush period (≤ 1 s)
    robot: str = "viper_s850"         # robot (packaged name or URDF) for the summary's recomputation
    goal_grasp: list = field(default_factory=lambda: [0.0, -0.015, 0.026, -0.96593, 0.0, 0.0, 0.25882])
    """The goal operator's intended grasp oTg (x, y, z, qx, qy, qz, qw). Default: the top grasp
    tilted by 30° about the object's x axis (``tilt_x_+30`` of config/grasps/viper_t2_candidates.yaml),
    so that the operator moves away from the arm's start at the top grasp."""

    @classmethod
    def from_section(cls, section: dict[str, Any], source: str) -> "SessionSettings":
        """Settings from the ``ros__parameters`` of the ``tov_session`` section."""
        known = {f.name: f for f in fields(cls)}
        values: dict[str, Any] = {}
        for key, value in section.items():
            name = f"{SETTINGS_SECTION}.ros__parameters.{key}"
            if key not in known:
                raise InputError(source, name, f"unknown key (known: {', '.join(known)})")
            if key == "goal_grasp":
                _check_pose(source, name, value)
            elif known[key].type == "str" or isinstance(known[key].default, str):
                if not isinstance(value, str):
                    raise InputError(source, name, f"expected a string, got {value!r}")
            elif (isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
                  or value < 0):
                raise InputError(source, name, f"expected a number ≥ 0, got {value!r}")
            values[key] = value
        settings = cls(**values)
        if not 0 < settings.flush_period_s <= 1.0:
            raise InputError(source, f"{SETTINGS_SECTION}.ros__parameters.flush_period_s",
                             "expected a value in (0, 1] s")
        return settings


def _check_pose(source: str, key: str, value: Any) -> None:
    from ..conversions import checked_quaternion

    if not isinstance(value, list) or len(value) != 7 or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
        raise InputError(source, key, f"expected 7 numbers x, y, z, qx, qy, qz, qw, got {value!r}")
    try:
        checked_quaternion(value[3:])
    except ValueError as error:
        raise InputError(source, key, str(error)) from None


@dataclass
class SessionOptions:
    trajectory: str | None = None  # None: the config's, else SESSION_DEFAULTS
    operator: str | None = None
    guidance: str | None = None
    duration: float = 30.0
    bag: Path = Path("bags/session")
    overrides: list[str] = field(default_factory=list)
    seed: int | None = None


# -- configuration -------------------------------------------------------------------------------
def load_config(path: Path) -> dict[str, Any]:
    """The params file as ``{section: {...}}``; a malformed file raises InputError(file, key)."""
    source = str(path)
    document = read_yaml(path)
    if document is None:
        document = {}
    if not isinstance(document, dict):
        raise InputError(source, "", "expected a mapping of node sections")
    for name, section in document.items():
        if name not in NODE_NAMES and name not in ("/**", SETTINGS_SECTION):
            raise InputError(source, str(name), f"unknown section (nodes: {', '.join(NODE_NAMES)}; "
                                                f"orchestrator: {SETTINGS_SECTION})")
        if not isinstance(section, dict) or set(section) != {"ros__parameters"}:
            raise InputError(source, str(name), "expected exactly one key 'ros__parameters'")
        parameters = section["ros__parameters"]
        if parameters is None:
            section["ros__parameters"] = parameters = {}
        if not isinstance(parameters, dict):
            raise InputError(source, f"{name}.ros__parameters", "expected a mapping of parameters")
        if name == SETTINGS_SECTION:
            continue  # checked by SessionSettings.from_section
        for key, value in parameters.items():
            _check_parameter_value(source, f"{name}.ros__parameters.{key}", value)
    return document


def _check_parameter_value(source: str, key: str, value: Any) -> None:
    """A ROS parameter value: a scalar or a non-empty list of one scalar type."""
    scalar = (bool, int, float, str)
    if isinstance(value, scalar):
        return
    if isinstance(value, list) and value and all(isinstance(v, scalar) for v in value) \
            and len({type(v) for v in value}) == 1:
        return
    raise InputError(source, key, f"not a ROS parameter value (a scalar or a list of one type): {value!r}")


def parse_override(text: str) -> tuple[str, str, Any]:
    """``node.param=value`` -> (node, param, value); the value is a YAML scalar or list."""
    key, separator, raw = text.partition("=")
    node, dot, parameter = key.strip().partition(".")
    if not separator or not dot or not node or not parameter:
        raise InputError("--set", text, "expected node.parameter=value")
    if node not in NODE_NAMES and node != SETTINGS_SECTION:
        raise InputError("--set", key, f"unknown node {node!r} (nodes: {', '.join(NODE_NAMES)}; "
                                       f"orchestrator: {SETTINGS_SECTION})")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    if value is None:
        raise InputError("--set", key, "empty value")
    _check_parameter_value("--set", key, value)
    return node, parameter, value


def resolve_trajectory(spec: str) -> str:
    """A paper trajectory name as is, a path file made absolute; the file is validated."""
    load_path(spec)  # raises InputError naming the file and key
    return spec if spec in PAPER_TRAJECTORIES else str(Path(spec).resolve())


def _node_default(module: str, name: str) -> Any:
    """The default of parameter ``name`` of a node module (its ``SPECS`` table)."""
    import importlib

    specs = importlib.import_module(f"{PACKAGE}.nodes.{module}").SPECS
    return next(spec.default for spec in specs if spec.name == name)


def operator_goal(parameters: dict[str, Any], goal_grasp: list[float]) -> list[float]:
    """The goal operator's master displacement (``haptic_master.operator_goal``) that brings the
    gripper to the grasp ``goal_grasp`` (oTg: x, y, z, qx, qy, qz, qw) on the object at the path
    start, from the slave's start ``rTg0 = FK(q0)`` through the slave's coupling
    (:func:`..slave.master_displacement`).
    """
    from ..lie import make_transform, matrix_to_quaternion, quaternion_to_matrix
    from ..slave import master_displacement

    gripper_start, object_start, coupling = _coupling_frames(parameters)
    goal = object_start @ make_transform(quaternion_to_matrix(np.asarray(goal_grasp[3:], dtype=float)),
                                         np.asarray(goal_grasp[:3], dtype=float))
    translation, rotation = master_displacement(gripper_start, goal, coupling)
    return [float(v) for v in translation] + [float(v) for v in matrix_to_quaternion(rotation)]


def regrasp_coupling(parameters: dict[str, Any]) -> dict[str, Any]:
    """The re-grasping operator's coupling parameters (``haptic_master.regrasp_*``): the grasp
    ``oTg`` at the master's start (the slave's start configuration on the object at the path
    start), ``oRm = rRo(0)ᵀ rRm`` and the slave's scales."""
    from ..lie import inverse, matrix_to_quaternion

    gripper_start, object_start, coupling = _coupling_frames(parameters)
    grasp = inverse(object_start) @ gripper_start
    return {"regrasp_start_grasp": [float(v) for v in grasp[:3, 3]]
            + [float(v) for v in matrix_to_quaternion(grasp[:3, :3])],
            "regrasp_frame_rotation": [float(v) for v in matrix_to_quaternion(
                object_start[:3, :3].T @ coupling.master_base_rotation)],
            "regrasp_linear_scale": coupling.linear_scale, "regrasp_angular_scale": coupling.angular_scale}


def _coupling_frames(parameters: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, Any]:
    """``(rTg0 = FK(q0), rTo(0), the slave's coupling settings)`` of the session's slave and path."""
    from ..kinematics import RobotModel
    from ..lie import quaternion_to_matrix
    from ..resources import robot_file
    from ..slave import SlaveSettings

    slave = parameters["slave_arm"]["ros__parameters"]

    def value(name: str) -> Any:
        return slave[name] if name in slave else _node_default("slave_arm", name)

    urdf = Path(value("urdf"))
    robot = RobotModel.from_urdf(urdf if urdf.suffix == ".urdf" else robot_file(str(urdf)), value("tip_frame"))
    q0 = robot.check_configuration(np.asarray(value("initial_joint_positions"), dtype=float),
                                   "initial_joint_positions")
    coupling = SlaveSettings(linear_scale=float(value("linear_scale")), angular_scale=float(value("angular_scale")),
                             master_base_rotation=quaternion_to_matrix(
                                 np.asarray(value("master_base_rotation"), dtype=float)))
    object_start = load_path(parameters["path_provider"]["ros__parameters"]["path"]).pose(0.0)
    return robot.tip_pose(q0[None])[0], object_start, coupling


SESSION_DEFAULTS = {"trajectory": "t2", "operator": "goal", "guidance": "on"}


def session_parameters(document: dict[str, Any], options: SessionOptions, source: str
                       ) -> tuple[dict[str, Any], SessionSettings, dict[str, str]]:
    """The node sections for this run, the orchestrator settings, and the effective
    trajectory/operator/guidance. Precedence: ``--set`` > option > config file > default."""
    merged = {name: {"ros__parameters": dict(document.get(name, {}).get("ros__parameters", {}))}
              for name in NODE_NAMES}
    if "/**" in document:
        merged["/**"] = {"ros__parameters": dict(document["/**"]["ros__parameters"])}
    settings_section = dict(document.get(SETTINGS_SECTION, {}).get("ros__parameters", {}))
    option_values = {"trajectory": options.trajectory, "operator": options.operator,
                     "guidance": None if options.guidance is None else options.guidance == "on",
                     "seed": options.seed}
    for option, value in option_values.items():
        node, parameter = OPTION_PARAMETERS[option]
        section = merged[node]["ros__parameters"]
        if value is not None:
            section[parameter] = value
        elif option in SESSION_DEFAULTS and parameter not in section:
            default = SESSION_DEFAULTS[option]
            section[parameter] = default == "on" if option == "guidance" else default
    for text in options.overrides:
        node, parameter, value = parse_override(text)
        if node == SETTINGS_SECTION:
            settings_section[parameter] = value
        else:
            merged[node]["ros__parameters"][parameter] = value
    settings = SessionSettings.from_section(settings_section, source)
    provider = merged["path_provider"]["ros__parameters"]
    if not isinstance(provider["path"], str):
        raise InputError(source, "path_provider.ros__parameters.path", f"expected a string, got {provider['path']!r}")
    provider["path"] = resolve_trajectory(provider["path"])
    master = merged["haptic_master"]["ros__parameters"]
    if master["operator"] in GOAL_OPERATORS and "operator_goal" not in master:
        try:
            master["operator_goal"] = operator_goal(merged, settings.goal_grasp)
        except ValueError as error:  # bad slave_arm parameters (robot, joint positions, scales)
            raise InputError(source, "haptic_master.ros__parameters.operator_goal",
                             f"cannot derive it from tov_session.goal_grasp and slave_arm: {error}") from None
    if master["operator"] == "regrasp":
        for key, value in regrasp_coupling(merged).items():
            master.setdefault(key, value)
    guidance = merged["tov_cue"]["ros__parameters"]["guidance"]
    effective = {"trajectory": provider["path"],
                 "operator": str(master["operator"]),
                 "guidance": "on" if guidance is True else "off" if guidance is False else str(guidance)}
    return merged, settings, effective


# Until every node is up, the operator holds the master at its start pose and the cue is off,
# so that nothing moves before the session starts, whatever the start-up order and the DDS
# discovery delays (a velocity-coupled slave that misses master twists would lose the motion).
# The session starts by setting these parameters to the session's values.
HOLD_PARAMETERS: dict[str, dict[str, Any]] = {
    "haptic_master": {"operator": "goal", "operator_goal": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]},
    "tov_cue": {"guidance": False},
}
RELEASE_TIMEOUT_S = 15.0  # real-time nodes beside a busy machine can starve the answer's delivery to us


def held_parameters(parameters: dict[str, Any]) -> dict[str, Any]:
    """The node parameters to start with: the session's, with :data:`HOLD_PARAMETERS`."""
    held = {name: {"ros__parameters": dict(section["ros__parameters"])} for name, section in parameters.items()}
    for name, values in HOLD_PARAMETERS.items():
        held[name]["ros__parameters"].update(values)
    return held


def released_parameters(parameters: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The session's values of the held parameters (the node defaults where it has none)."""
    module = {spec.name: spec.module for spec in NODES}
    return {name: {key: parameters[name]["ros__parameters"].get(key, _node_default(module[name], key))
                   for key in values}
            for name, values in HOLD_PARAMETERS.items()}


# -- node processes ------------------------------------------------------------------------------
# Each node runs its module's main() in this interpreter (the same code as the session, from
# an install or from the source tree). It first asks the kernel to SIGKILL it when the session
# process dies (PR_SET_PDEATHSIG = 1), and exits if the session already died before that; then
# it takes its own real-time priority (docs/design.md §7) before its slow imports, so that a
# node starting late is not starved by the session's nodes already running.
_NODE_BOOT = """\
import ctypes, os, signal, sys
ctypes.CDLL(None).prctl(1, signal.SIGKILL)
if os.getppid() != int(sys.argv[1]):
    sys.exit(1)
sys.argv = sys.argv[2:]
from {package} import realtime
realtime.request("{name}")  # the node's own priority from its first import on (not the recorder's)
from {package}.nodes.{module} import main
sys.exit(main())
"""


def node_command(spec: NodeSpec, params_file: Path) -> tuple[list[str], dict[str, str]]:
    """The command line and extra environment that start ``spec`` with this process's code."""
    import tov_shared_control

    source_root = str(Path(tov_shared_control.__file__).resolve().parent.parent)
    code = _NODE_BOOT.format(package=PACKAGE, module=spec.module, name=spec.name)
    ros_args = ["--ros-args", "--params-file", str(params_file), "-r", f"__node:={spec.name}"]
    python_path = os.pathsep.join(filter(None, [source_root, os.environ.get("PYTHONPATH")]))
    return [sys.executable, "-c", code, str(os.getpid()), spec.executable, *ros_args], {"PYTHONPATH": python_path}


class NodeProcess:
    """One node's process and its log files."""

    def __init__(self, spec: NodeSpec, params_file: Path, log_dir: Path, env: dict[str, str]):
        self.spec = spec
        command, extra_env = node_command(spec, params_file)
        log_dir.mkdir(parents=True, exist_ok=True)
        self.stderr_path = log_dir / f"{spec.name}.stderr"
        self._stdout = open(log_dir / f"{spec.name}.stdout", "wb")
        self._stderr = open(self.stderr_path, "wb")
        self.process = subprocess.Popen(
            command, env={**env, **extra_env, "PYTHONUNBUFFERED": "1"}, stdin=subprocess.DEVNULL,
            stdout=self._stdout, stderr=self._stderr, start_new_session=True)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def pid(self) -> int:
        return self.process.pid

    def poll(self) -> int | None:
        return self.process.poll()

    def signal(self, number: int) -> None:
        if self.process.poll() is None:
            try:
                os.kill(self.process.pid, number)
            except ProcessLookupError:
                pass

    def stderr_tail(self, lines: int = 8) -> list[str]:
        self._stderr.flush()
        try:
            with open(self.stderr_path, "rb") as stream:
                tail = deque(stream, maxlen=lines)
        except OSError:
            return []
        return [line.decode(errors="replace").rstrip() for line in tail if line.strip()]

    def close(self) -> None:
        self._stdout.close()
        self._stderr.close()


def stop_processes(processes: Iterable[NodeProcess], stop_timeout: float, kill_timeout: float) -> None:
    """SIGINT, then SIGTERM after ``stop_timeout``, then SIGKILL after ``kill_timeout``."""
    processes = list(processes)
    for number, timeout in ((signal.SIGINT, stop_timeout), (signal.SIGTERM, kill_timeout), (signal.SIGKILL, 5.0)):
        alive = [p for p in processes if p.poll() is None]
        if not alive:
            return
        for process in alive:
            process.signal(number)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(p.poll() is None for p in alive):
            time.sleep(0.02)


# -- the session ---------------------------------------------------------------------------------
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


class Session:
    """Runs one session; call :meth:`run` once (from the main thread)."""

    def __init__(self, options: SessionOptions, parameters: dict[str, Any], settings: SessionSettings,
                 status_sink: Callable[[Status], None] | None = None, log: Callable[[str], None] | None = None):
        self.options = options
        self._log = log or (lambda text: None)
        self.parameters = parameters
        self.settings = settings
        self._status_sink = status_sink
        self._stop = threading.Event()
        self._reason = "stopped"
        self._cpu: dict[str, float] = {}
        self._released_ns: int | None = None
        self._ended_ns: int | None = None
        self._realtime: dict[str, str] = {}

    def request_stop(self) -> None:
        """Ask for a clean stop (safe from a signal handler)."""
        self._stop.set()

    def run(self) -> SessionOutcome:
        import rclpy
        from rclpy.context import Context

        from ..nodes.params import events_executor
        from .recorder import Recorder

        bag = self.options.bag
        writer = BagWriter(bag)
        kept = {**self.parameters, SETTINGS_SECTION: {"ros__parameters": asdict(self.settings)}}
        (bag / "session.yaml").write_text(yaml.safe_dump(kept, sort_keys=False))
        params_file = bag / "logs" / "startup.yaml"  # the session's parameters, held (HOLD_PARAMETERS)
        params_file.parent.mkdir(parents=True, exist_ok=True)
        params_file.write_text(yaml.safe_dump(held_parameters(self.parameters), sort_keys=False))
        lease = claim_domain()
        env = lease.environment()
        env["ROS_LOG_DIR"] = str((bag / "logs" / "ros").resolve())
        for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
            os.environ[key] = env[key]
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
            # The recorder's participant exists before the nodes start, so that each node's
            # discovery announcements find it at once (no wait for the periodic re-announcement).
            rclpy.init(context=context, domain_id=lease.domain_id, signal_handler_options=_no_signal_handlers())
            node = rclpy.create_node("tov_session_recorder", context=context)
            recorder = Recorder(node, writer, TOPIC_TYPES, self.settings.flush_period_s)
            commanded = self._watch_slave_commands(node)
            clients = self._parameter_clients(node)
            # The EventsExecutor: the recorder takes every message of the session, and the
            # single-threaded executor's wait-set rebuild per message cost it half a core.
            executor = events_executor(context)
            executor.add_node(node)
            spinner = threading.Thread(target=_spin_recorder, args=(executor, context, recording, self._log),
                                       name="recorder", daemon=True)
            spinner.start()
            self._log(f"ROS_DOMAIN_ID {lease.domain_id} (localhost only); recording to {bag}")
            deadline = time.monotonic() + self.settings.startup_timeout_s
            for stage in sorted({spec.stage for spec in NODES}):
                specs = [spec for spec in NODES if spec.stage == stage]
                for spec in specs:
                    processes.append(NodeProcess(spec, params_file, bag / "logs", env))
                self._log("started " + ", ".join(f"{p.name} (pid {p.pid})" for p in processes[-len(specs):]))
                failed, message = self._wait_until_up(node, recorder, processes, specs, deadline)
                if failed is not None or self._stop.is_set():
                    break
            if failed is None and not self._stop.is_set():
                self._stop.wait(self.settings.hold_s)
                failed, message = self._wait_until_commanded(commanded, processes, deadline)
            if failed is None and not self._stop.is_set():
                failed, message = self._release(clients)
            if failed is None and not self._stop.is_set():
                self._released_ns = time.time_ns()
                self._log("all nodes up, every topic flowing, operator and cue released: session started")
                failed, message = self._supervise(recorder, processes)
                self._ended_ns = time.time_ns()
            elif failed is not None:
                self._reason = "startup_failed"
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
            domain_id = lease.domain_id
            lease.release()
        return SessionOutcome(EXIT_OK if failed is None else EXIT_NODE_FAILED, failed, message,
                              self._reason, domain_id, bag, {p.name: p.pid for p in processes}, self._cpu,
                              self._released_ns, self._ended_ns, self._realtime)

    def _add_transform_tree(self, writer: BagWriter) -> None:
        """/tf and /tf_static derived from the recorded topics (session/transforms.py), after the
        run, so that deriving them never competes with the nodes for the CPU."""
        from .transforms import add_tf_to_bag

        slave = self.parameters["slave_arm"]["ros__parameters"]
        rotation = slave.get("master_base_rotation", _node_default("slave_arm", "master_base_rotation"))
        try:
            added = add_tf_to_bag(writer, rotation)
        except (ValueError, OSError) as error:  # a bag without its tree is still a bag
            self._log(f"no /tf in the bag: {error}")
            return
        self._log(f"/tf, /tf_static: {added} messages derived from the recorded joint states and object poses")

    # -- phases ----------------------------------------------------------------------------------
    def _died(self, processes: list[NodeProcess], when: str) -> tuple[str | None, str]:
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

    def _parameter_clients(self, node) -> dict[str, Any]:
        """A ``SetParameters`` client per node whose parameters :meth:`_release` sets."""
        from rcl_interfaces.srv import SetParameters

        return {target: node.create_client(SetParameters, f"/{target}/set_parameters")
                for target in released_parameters(self.parameters)}

    def _release(self, clients: dict[str, Any]) -> tuple[str | None, str]:
        """Set the held parameters to the session's own values (parameter services)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        for target, values in released_parameters(self.parameters).items():
            client = clients[target]
            if not client.wait_for_service(timeout_sec=RELEASE_TIMEOUT_S):
                return target, f"node {target} offers no parameter service: cannot start the session"
            request = SetParameters.Request(
                parameters=[Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
            future = client.call_async(request)
            deadline = time.monotonic() + RELEASE_TIMEOUT_S
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.01)
            if not future.done():
                return target, f"node {target} did not answer the parameter change that starts the session"
            refused = [r.reason for r in future.result().results if not r.successful]
            if refused:
                return target, f"node {target} refused the session's parameters: {refused[0]}"
        return None, ""

    @staticmethod
    def _watch_slave_commands(node) -> threading.Event:
        """An event set once ``/slave/status`` says the slave receives commands (any status but
        ``stale_command``: while held, the master's zero twists count)."""
        from diagnostic_msgs.msg import DiagnosticArray

        commanded = threading.Event()

        def on_status(message) -> None:
            for status in message.status:
                if any(kv.key == "status" and kv.value != "stale_command" for kv in status.values):
                    commanded.set()

        node.create_subscription(DiagnosticArray, SLAVE_STATUS, on_status, 10)
        return commanded

    def _wait_until_commanded(self, commanded: threading.Event, processes: list[NodeProcess],
                              deadline: float) -> tuple[str | None, str]:
        """Until the slave receives the master's twists (or a node dies, or the start-up deadline)."""
        while not self._stop.is_set():
            failed, text = self._died(processes, "during start-up")
            if failed is not None:
                return failed, text
            if commanded.wait(0.05):
                return None, ""
            if time.monotonic() > deadline:
                return "slave_arm", (f"node slave_arm received no /master/twist within "
                                     f"{self.settings.startup_timeout_s:g} s (its {SLAVE_STATUS} says stale_command): "
                                     "the master and the slave did not match")
        return None, ""

    def _wait_until_up(self, node, recorder, processes: list[NodeProcess], specs: list[NodeSpec],
                       deadline: float) -> tuple[str | None, str]:
        """Until every node of ``specs`` is in the graph and each of its topics has delivered."""
        while not self._stop.is_set():
            failed, text = self._died(processes, "during start-up")
            if failed is not None:
                return failed, text
            names = set(node.get_node_names())
            counts = recorder.counts()
            silent = [topic for topic in REQUIRED_TOPICS if counts[topic] == 0]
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

    def _supervise(self, recorder, processes: list[NodeProcess]) -> tuple[str | None, str]:
        start = time.monotonic()
        cpu_start = self._cpu_sample(processes)
        self._realtime = {p.name: process_grant(p.pid) for p in processes}
        self._realtime["tov_session"] = process_grant(os.getpid())
        refused = [name for name, grant in self._realtime.items() if grant == "none"]
        self._log("real-time scheduling: " + ", ".join(f"{name} {grant}" for name, grant in self._realtime.items())
                  + (f" (not allowed for {', '.join(refused)}: normal priority)" if refused else ""))
        return self._run_phase(recorder, processes, start, cpu_start)

    def _run_phase(self, recorder, processes: list[NodeProcess], start: float,
                   cpu_start: dict[str, float | None]) -> tuple[str | None, str]:
        settings = self.settings
        next_status = start
        rest_since: float | None = None
        while True:
            now = time.monotonic()
            elapsed = now - start
            failed, text = self._died(processes, f"{elapsed:.1f} s into the session")
            if failed is not None:
                self._reason = "node_died"
                return failed, text
            self._cpu = self._cpu_use(cpu_start, self._cpu_sample(processes), elapsed)
            if self._stop.is_set():
                self._reason = "stopped"
                return None, ""
            if elapsed >= self.options.duration:
                self._reason = "duration"
                return None, ""
            twist = recorder.latest("/master/twist")
            if twist is not None:
                linear = twist[1].twist.linear
                angular = twist[1].twist.angular
                at_rest = (math.sqrt(linear.x ** 2 + linear.y ** 2 + linear.z ** 2) < settings.settle_speed
                           and math.sqrt(angular.x ** 2 + angular.y ** 2 + angular.z ** 2)
                           < settings.settle_angular_speed)
                rest_since = (rest_since or now) if at_rest else None
                if rest_since is not None and elapsed >= settings.min_time_s \
                        and now - rest_since >= settings.settle_time_s:
                    self._reason = "settled"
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
        from ..conversions import pose_stamped_to_matrix

        cost = recorder.latest("/tov/cost")
        cue = recorder.latest("/master/cue_wrench")
        gripper = recorder.latest("/slave/gripper_pose")
        target = recorder.latest("/object/pose")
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


RECORDER_SPIN_S = 0.05


def _spin_recorder(executor, context, recording: threading.Event, log: Callable[[str], None]) -> None:
    """The recorder's executor thread while ``recording`` is set, at the recorder's real-time
    priority where allowed (this thread only: with the session's DDS threads real-time too, the
    nodes' answers to the release were not processed in time)."""
    grant = realtime.request("recorder")
    if not grant.granted:
        log(grant.describe())
    while recording.is_set() and context.ok():
        executor.spin_once(timeout_sec=RECORDER_SPIN_S)


def _no_signal_handlers():
    """rclpy must not install its own SIGINT handler: the session handles the signals."""
    from rclpy.signals import SignalHandlerOptions

    return SignalHandlerOptions.NO
