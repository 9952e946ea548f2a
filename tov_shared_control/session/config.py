"""A session's configuration: options, the params file, node parameter sets, coupling frames.

:func:`session_parameters` merges, in order of precedence, ``--set node.param=value``
overrides (:func:`parse_override`), the session options (:class:`SessionOptions`, mapped onto
node parameters by :data:`OPTION_PARAMETERS`), the YAML params file (:func:`load_config`: one
``ros__parameters`` section per node, plus the ``tov_session`` section of
:class:`SessionSettings`) and the defaults. The goal and re-grasping operators' targets are
derived here from the slave's start and the object path (:func:`operator_goal`,
:func:`regrasp_coupling`), so that the master is told in its own frame where the session's
goal grasp is. :data:`HOLD_PARAMETERS` are the values the nodes start with until the session
releases them (:func:`held_parameters`, :func:`released_parameters`).

Everything here is plain data and validation: no process is started and no ROS is needed.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..contract import HAPTIC_MASTER, PATH_PROVIDER, SLAVE_ARM, TOV_CUE
from ..errors import InputError, read_yaml
from ..geometry.path import PAPER_TRAJECTORIES, load_path
from ..grasps.scene import ORIGINAL, Scene, packaged_scene, scene_path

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
    NodeSpec(PATH_PROVIDER, "path_provider", "path_provider", 0),
    NodeSpec(SLAVE_ARM, "slave_arm_sim", "slave_arm", 0),
    NodeSpec(TOV_CUE, "tov_cue_node", "tov_cue", 0),
    NodeSpec(HAPTIC_MASTER, "haptic_master_sim", "haptic_master", 1),
)
NODE_NAMES = tuple(spec.name for spec in NODES)
NODE_MODULES = {spec.name: spec.module for spec in NODES}
IMPLICIT_PARAMETERS = ("use_sim_time",)  # declared by every rclpy node

# Session options -> (node, parameter).
OPTION_PARAMETERS: dict[str, tuple[str, str]] = {
    "trajectory": (PATH_PROVIDER, "path"),
    "operator": (HAPTIC_MASTER, "operator"),
    "guidance": (TOV_CUE, "guidance"),
    "seed": (HAPTIC_MASTER, "seed"),
    "scene": (PATH_PROVIDER, "scene"),
}
OPERATORS = ("passive", "goal", "regrasp", "none", "foxglove")
GOAL_OPERATORS = ("goal", "regrasp")  # both aim at tov_session.goal_grasp
LIVE_OPERATOR = "foxglove"
"""The session's operator option for a person in the Foxglove app: the master's ``teleop``
operator, driven by the live server's clients (it needs the server)."""
OPERATOR_OF_OPTION = {LIVE_OPERATOR: "teleop"}  # session option -> haptic_master's operator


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
    from ..nodes.conversions import checked_quaternion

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
    scene: str | None = None  # None: the config's, else original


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
            # every node gets the parameters of /**, so each must declare them
            for node in (NODE_NAMES if name == "/**" else (name,)):
                check_declared(node, str(key), source, f"{name}.ros__parameters.{key}")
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
    if node != SETTINGS_SECTION:
        check_declared(node, parameter, "--set", key)
    return node, parameter, value


def _resolve_scene(provider: dict[str, Any], source: str) -> Scene:
    """The scene of ``path_provider.scene`` (a file made absolute there), or InputError naming it."""
    spec = provider.get("scene", ORIGINAL)
    if not isinstance(spec, str):
        raise InputError(source, "path_provider.ros__parameters.scene", f"expected a string, got {spec!r}")
    scene = Scene.load(spec)  # an InputError names the scene file and key
    if spec != ORIGINAL and packaged_scene(spec) is None:  # a file of the user's
        provider["scene"] = str(Path(spec).resolve())  # took it: the nodes may run elsewhere
    return scene


def resolve_trajectory(spec: str) -> str:
    """A paper trajectory name as is, a path file made absolute; the file is validated."""
    load_path(spec)  # raises InputError naming the file and key
    return spec if spec in PAPER_TRAJECTORIES else str(Path(spec).resolve())


@functools.cache
def node_specs(module: str) -> dict[str, Any]:
    """The ``ParameterSpec`` table of a node module (its ``SPECS``) by parameter name."""
    import importlib

    return {spec.name: spec for spec in importlib.import_module(f"{PACKAGE}.nodes.{module}").SPECS}


def node_spec(module: str, name: str) -> Any:
    """The ``ParameterSpec`` of parameter ``name`` of a node module, or None."""
    return node_specs(module).get(name)


def check_declared(node: str, name: str, source: str, key: str) -> None:
    """``InputError`` naming ``key`` unless ``node`` declares parameter ``name``: the node would
    refuse to start with it (a typo), so the session refuses it before starting anything."""
    from ..nodes.params import unknown_parameter

    specs = node_specs(NODE_MODULES[node])
    if name not in specs and name not in IMPLICIT_PARAMETERS:
        raise InputError(source, key, unknown_parameter(node, name, specs))


def node_default(module: str, name: str) -> Any:
    """The default of parameter ``name`` of a node module: what the node runs with when the
    session's parameters leave it out."""
    return node_spec(module, name).default


def as_parameter_type(module: str, name: str, value: Any) -> Any:
    """``value`` as a double if it is an integer and parameter ``name`` of the node module a
    double: the nodes' parameters are typed and refuse ``rate: 250`` for a double, which YAML
    and ``--set`` write whenever a number has no decimal point."""
    if isinstance(value, int) and not isinstance(value, bool):
        spec = node_spec(module, name)
        if spec is not None and spec.kind is float:
            return float(value)
    return value


def as_node_types(sections: dict[str, Any]) -> None:
    """:func:`as_parameter_type` on every value of the node sections, in place."""
    for name in NODE_NAMES:
        section = sections[name]["ros__parameters"]
        for key, value in section.items():
            section[key] = as_parameter_type(NODE_MODULES[name], key, value)


def operator_goal(parameters: dict[str, Any], goal_grasp: list[float]) -> list[float]:
    """The goal operator's master displacement (``haptic_master.operator_goal``) that brings the
    gripper to the grasp ``goal_grasp`` (oTg: x, y, z, qx, qy, qz, qw) on the object at the path
    start, from the slave's start ``rTg0 = FK(q0)`` through the slave's coupling
    (:func:`..teleop.slave.master_displacement`).
    """
    from ..geometry.lie import make_transform, matrix_to_quaternion, quaternion_to_matrix
    from ..teleop.slave import master_displacement

    gripper_start, object_start, coupling = _coupling_frames(parameters)
    goal = object_start @ make_transform(quaternion_to_matrix(np.asarray(goal_grasp[3:], dtype=float)),
                                         np.asarray(goal_grasp[:3], dtype=float))
    translation, rotation = master_displacement(gripper_start, goal, coupling)
    return [float(v) for v in translation] + [float(v) for v in matrix_to_quaternion(rotation)]


def regrasp_coupling(parameters: dict[str, Any]) -> dict[str, Any]:
    """The re-grasping operator's coupling parameters (``haptic_master.regrasp_*``): the grasp
    ``oTg`` at the master's start (the slave's start configuration on the object at the path
    start), ``oRm = rRo(0)ᵀ rRm`` and the slave's scales."""
    from ..geometry.lie import inverse, matrix_to_quaternion

    gripper_start, object_start, coupling = _coupling_frames(parameters)
    grasp = inverse(object_start) @ gripper_start
    return {"regrasp_start_grasp": [float(v) for v in grasp[:3, 3]]
            + [float(v) for v in matrix_to_quaternion(grasp[:3, :3])],
            "regrasp_frame_rotation": [float(v) for v in matrix_to_quaternion(
                object_start[:3, :3].T @ coupling.master_base_rotation)],
            "regrasp_linear_scale": coupling.linear_scale, "regrasp_angular_scale": coupling.angular_scale}


def _coupling_frames(parameters: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, Any]:
    """``(rTg0 = FK(q0), rTo(0), the slave's coupling settings)`` of the session's slave and path."""
    from ..geometry.kinematics import RobotModel
    from ..geometry.lie import quaternion_to_matrix
    from ..resources import robot_file
    from ..teleop.slave import SlaveSettings

    slave = parameters[SLAVE_ARM]["ros__parameters"]

    def value(name: str) -> Any:
        return slave[name] if name in slave else node_default("slave_arm", name)

    urdf = Path(value("urdf"))
    robot = RobotModel.from_urdf(urdf if urdf.suffix == ".urdf" else robot_file(str(urdf)), value("tip_frame"))
    q0 = robot.check_configuration(np.asarray(value("initial_joint_positions"), dtype=float),
                                   "initial_joint_positions")
    coupling = SlaveSettings(linear_scale=float(value("linear_scale")), angular_scale=float(value("angular_scale")),
                             master_base_rotation=quaternion_to_matrix(
                                 np.asarray(value("master_base_rotation"), dtype=float)))
    provider = parameters[PATH_PROVIDER]["ros__parameters"]
    object_start = scene_path(provider.get("scene", ORIGINAL), provider["path"]).pose(0.0)
    return robot.tip_pose(q0[None])[0], object_start, coupling


def master_base_rotation(parameters: dict[str, Any]) -> list[float]:
    """The slave's ``master_base_rotation`` rRm (x, y, z, w) in the session's parameters."""
    slave = parameters[SLAVE_ARM]["ros__parameters"]
    return slave.get("master_base_rotation", node_default("slave_arm", "master_base_rotation"))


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
    option_values = {"trajectory": options.trajectory, "operator": OPERATOR_OF_OPTION.get(options.operator,
                                                                                       options.operator),
                     "guidance": None if options.guidance is None else options.guidance == "on",
                     "seed": options.seed, "scene": options.scene}
    for option, value in option_values.items():
        node, parameter = OPTION_PARAMETERS[option]
        section = merged[node]["ros__parameters"]
        if value is not None:
            section[parameter] = value
        elif option in SESSION_DEFAULTS and parameter not in section:
            default = SESSION_DEFAULTS[option]
            section[parameter] = default == "on" if option == "guidance" else default
    overridden = set()
    for text in options.overrides:
        node, parameter, value = parse_override(text)
        if node == SETTINGS_SECTION:
            settings_section[parameter] = value
        else:
            merged[node]["ros__parameters"][parameter] = value
            overridden.add((node, parameter))
    settings = SessionSettings.from_section(settings_section, source)
    as_node_types(merged)
    provider = merged[PATH_PROVIDER]["ros__parameters"]
    if not isinstance(provider["path"], str):
        raise InputError(source, "path_provider.ros__parameters.path", f"expected a string, got {provider['path']!r}")
    provider["path"] = resolve_trajectory(provider["path"])
    scene = _resolve_scene(provider, source)
    if options.scene is not None and (SLAVE_ARM, "initial_joint_positions") not in overridden:
        # the option places the object and starts the arm holding the scene's top grasp (a params
        # file that sets path_provider.scene sets slave_arm.initial_joint_positions itself)
        merged[SLAVE_ARM]["ros__parameters"]["initial_joint_positions"] = [
            float(q) for q in scene.arm_seed_configuration]
    master = merged[HAPTIC_MASTER]["ros__parameters"]
    if master["operator"] in GOAL_OPERATORS and "operator_goal" not in master:
        try:
            master["operator_goal"] = operator_goal(merged, settings.goal_grasp)
        except ValueError as error:  # bad slave_arm parameters (robot, joint positions, scales)
            raise InputError(source, "haptic_master.ros__parameters.operator_goal",
                             f"cannot derive it from tov_session.goal_grasp and slave_arm: {error}") from None
    if master["operator"] == "regrasp":
        for key, value in regrasp_coupling(merged).items():
            master.setdefault(key, value)
    guidance = merged[TOV_CUE]["ros__parameters"]["guidance"]
    effective = {"trajectory": provider["path"],
                 "operator": str(master["operator"]),
                 "guidance": "on" if guidance is True else "off" if guidance is False else str(guidance)}
    return merged, settings, effective


# Until every node is up, the operator holds the master at its start pose and the cue is off,
# so that nothing moves before the session starts, whatever the start-up order and the DDS
# discovery delays (a velocity-coupled slave that misses master twists would lose the motion).
# The session starts by setting these parameters to the session's values.
HOLD_PARAMETERS: dict[str, dict[str, Any]] = {
    HAPTIC_MASTER: {"operator": "goal", "operator_goal": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]},
    TOV_CUE: {"guidance": False},
}


def held_parameters(parameters: dict[str, Any]) -> dict[str, Any]:
    """The node parameters to start with: the session's, with :data:`HOLD_PARAMETERS`."""
    held = {name: {"ros__parameters": dict(section["ros__parameters"])} for name, section in parameters.items()}
    for name, values in HOLD_PARAMETERS.items():
        held[name]["ros__parameters"].update(values)
    return held


def released_parameters(parameters: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The session's values of the held parameters (the node defaults where it has none)."""
    return {name: {key: parameters[name]["ros__parameters"].get(key, node_default(NODE_MODULES[name], key))
                   for key in values}
            for name, values in HOLD_PARAMETERS.items()}

