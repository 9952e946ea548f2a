"""Node parameters from a spec table, validated at start-up and at run time, and ``run_node``.

Every node lists its parameters as :class:`ParameterSpec` rows (name, default, description,
accepted range or choices, read-only) and builds a :class:`Parameters` from them. It then

- declares each one with a ``ParameterDescriptor`` of its real type (double, integer, bool,
  string, double array: the type of its default), its ``FloatingPointRange`` /
  ``IntegerRange``, description and read-only flag, so that rclpy itself refuses a value of
  another type or out of range, at start-up and at run time, and parameter tools see both;
- checks what a descriptor cannot express (:meth:`ParameterSpec.problem`): the choices of a
  string, the length and finiteness of a list, the finiteness of an unbounded number, and a
  spec's own ``check`` (a file must exist, a quaternion must be unit);
- reports a bad start-up value as :class:`ParameterError`, a ``ValueError`` whose one-line
  message is ``"parameter <name>: <problem and accepted range>"``; :func:`run_node` prints it
  as ``"<exe>: parameter <name>: ..."`` and returns exit code 2;
- refuses to start with a parameter it does not declare (a typo such as ``-p trajectory:=t9``
  for ``path``, from the command line or a params file, also under ``/**``): the
  :class:`ParameterError` names it and the nearest declared name (:func:`unknown_parameter`);
- refuses a bad run-time change (``SetParametersResult(successful=False, reason=...)``: rclpy's
  reason for a type or range, ours for the rest, in an ``on_set_parameters`` callback);
  accepted changes are handed to the node's ``on_change`` hook after they are set.

A number parameter is a double: an integer value (``rate: 250``) is refused as of the wrong
type, as every typed ROS 2 parameter does; ``tov_session`` writes the integers of its config
and ``--set`` options as doubles where the node's parameter is one
(:func:`..session.config.session_parameters`).

:func:`load_robot` turns the usual ``urdf``/``tip_frame`` parameters into a ``RobotModel``
(same error style); :func:`run_node` is the body of every node's ``main()``: it spins the node
with rclpy's ``EventsExecutor`` (a third of the per-message cost of the ``SingleThreadedExecutor``
here, docs/design.md §7), driven by ``spin_once`` (its ``spin()`` busy-loops in rclpy 7.1.6).
"""
from __future__ import annotations

import difflib
import io
import math
import os
import signal
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.context import Context
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from .conversions import checked_quaternion
from .. import realtime
from ..contract import LEGACY_RATE_PARAMETERS
from ..errors import InputError
from ..geometry.kinematics import RobotModel
from ..resources import robot_file

PACKAGED_ROBOTS = ("viper_s850", "panda", "planar_2link")

EXIT_OK = 0
EXIT_BAD_PARAMETER = 2

Check = Callable[[Any], "str | None"]
# The ROS parameter type of each spec kind (the type of its default).
PARAMETER_TYPES = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
                   bool: ParameterType.PARAMETER_BOOL, str: ParameterType.PARAMETER_STRING,
                   list: ParameterType.PARAMETER_DOUBLE_ARRAY}


class ParameterError(ValueError):
    """A bad parameter value: ``str(error)`` is ``"parameter <name>: <problem>"``."""

    def __init__(self, name: str, problem: str):
        self.name = name
        self.problem = problem
        super().__init__(f"parameter {name}: {problem}")


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: its default fixes the type (float, int, bool, str or list of floats).

    ``range`` is an inclusive ``(low, high)`` for numbers; ``choices`` the accepted strings;
    ``length`` the length of a list parameter; ``check`` an extra test returning a problem
    description (or ``None``) for values the range cannot express (a file must exist, a
    quaternion must be unit). ``aliases`` are names a user may write for it by mistake (the
    ``tov_session`` option that sets it, e.g. ``trajectory`` for ``path``): a node started with
    one names this parameter as the one meant.
    """

    name: str
    default: Any
    description: str
    range: tuple[float, float] | None = None
    choices: tuple[str, ...] | None = None
    length: int | None = None
    read_only: bool = False
    check: Check | None = None
    aliases: tuple[str, ...] = ()

    @property
    def kind(self) -> type:
        return type(self.default)

    def accepted(self) -> str:
        """What the parameter accepts, in words (for error messages and descriptions)."""
        if self.choices is not None:
            return "one of " + "|".join(self.choices)
        if self.kind is bool:
            return "true or false"
        if self.kind is list:
            return f"a list of {self.length} numbers"
        if self.kind is str:
            return "a string"
        noun = "an integer" if self.kind is int else "a number"
        if self.range is None:
            return noun
        low, high = self.range
        return f"{noun} in [{_number(low)}, {_number(high)}]"

    def descriptor(self) -> ParameterDescriptor:
        """The statically typed descriptor: rclpy checks the type and the range of every value."""
        descriptor = ParameterDescriptor(name=self.name, type=PARAMETER_TYPES[self.kind], read_only=self.read_only,
                                         description=f"{self.description} ({self.accepted()})")
        if self.range is not None and self.kind is float:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.range[0]), to_value=float(self.range[1]), step=0.0)]
        elif self.range is not None and self.kind is int:
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.range[0]), to_value=int(self.range[1]), step=1)]
        if self.choices is not None:
            descriptor.additional_constraints = "one of: " + ", ".join(self.choices)
        return descriptor

    def normalised(self, value: Any) -> Any:
        """An accepted value as the spec's type (``list`` for rclpy's array of a double array)."""
        if self.kind is list:
            return [float(v) for v in value]
        return value

    def problem(self, value: Any) -> str | None:
        """Why ``value``, of the spec's type and in its range (rclpy checked both), is not
        accepted, or ``None``."""
        accepted = self.accepted()
        if self.kind is float and self.range is None and not math.isfinite(value):
            return f"expected {accepted}, got {value!r}"  # a range refuses NaN and what lies beyond it
        if self.kind is str and self.choices is not None and value not in self.choices:
            return f"unknown value {value!r}: expected {accepted}"
        if self.kind is list:
            if self.length is not None and len(value) != self.length:
                return f"expected {accepted}, got {len(value)}"
            if not all(math.isfinite(v) for v in value):
                return f"expected {accepted}, got a non-finite value"
        if self.check is not None:
            return self.check(value)
        return None


def _number(value: float) -> str:
    return "inf" if value == math.inf else "-inf" if value == -math.inf else f"{value:g}"


class Parameters:
    """The declared, validated parameters of ``node``; ``params["name"]`` is the current value.

    ``on_change(changed)`` is called with ``{name: value}`` after an accepted run-time change.
    ``cross_check(values)`` may return a problem ``(name, text)`` for combinations of values
    (it sees the would-be values of all parameters) or ``None``.
    """

    def __init__(self, node: Node, specs: Sequence[ParameterSpec],
                 on_change: Callable[[dict[str, Any]], None] | None = None,
                 cross_check: Callable[[Mapping[str, Any]], "tuple[str, str] | None"] | None = None):
        self.specs = {spec.name: spec for spec in specs}
        self._on_change = on_change
        self._cross_check = cross_check
        self._values: dict[str, Any] = {}
        for spec in specs:
            try:
                value = node.declare_parameter(spec.name, spec.default, spec.descriptor()).value
            except InvalidParameterTypeException:
                written = " written with a decimal point" if spec.kind is float else ""
                raise ParameterError(spec.name, f"wrong type: expected {spec.accepted()}{written}") from None
            except InvalidParameterValueException:
                raise ParameterError(spec.name, f"out of range: expected {spec.accepted()}") from None
            problem = spec.problem(value)
            if problem is not None:
                raise ParameterError(spec.name, problem)
            self._values[spec.name] = spec.normalised(value)
        self._check_combination(self._values)
        self._refuse_unknown(node)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def _refuse_unknown(self, node: Node) -> None:
        """A start-up value for a parameter this node does not declare is a typo, not a default."""
        # rclpy keeps the values rcl resolved for this node (command line and params files) here
        given = getattr(node, "_parameter_overrides", {})
        for name in sorted(given):
            if not node.has_parameter(name):
                raise ParameterError(name, unknown_parameter(node.get_name(), name, self.specs))

    def __getitem__(self, name: str) -> Any:
        return self._values[name]

    def values(self) -> dict[str, Any]:
        return dict(self._values)

    def _check_combination(self, values: Mapping[str, Any]) -> None:
        if self._cross_check is None:
            return
        found = self._cross_check(values)
        if found is not None:
            raise ParameterError(*found)

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        proposed = dict(self._values)
        for parameter in parameters:
            spec = self.specs.get(parameter.name)
            if spec is None:
                continue
            problem = spec.problem(parameter.value)
            if problem is not None:
                return SetParametersResult(successful=False, reason=str(ParameterError(spec.name, problem)))
            proposed[spec.name] = parameter.value
        try:
            self._check_combination(proposed)
        except ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, parameters: list[Parameter]) -> None:
        changed = {}
        for parameter in parameters:
            spec = self.specs.get(parameter.name)
            if spec is not None:
                self._values[spec.name] = changed[spec.name] = spec.normalised(parameter.value)
        if changed and self._on_change is not None:
            self._on_change(changed)


def unknown_parameter(node: str, name: str, specs: Mapping[str, ParameterSpec]) -> str:
    """The problem text for a parameter ``name`` that ``node`` does not declare, with the one
    likely meant: the parameters that replaced it (:data:`..contract.LEGACY_RATE_PARAMETERS`,
    for a file written before the streams had rates of their own), the parameter it is an alias
    of, else the nearest declared name (by difflib's similarity ratio)."""
    replaced_by = [new for (owner, new), old in LEGACY_RATE_PARAMETERS.items()
                   if owner == node and old == name and new in specs]
    if replaced_by:
        return f"not a parameter of {node} any more (replaced by {' and '.join(replaced_by)})"
    meant = [spec.name for spec in specs.values() if name in spec.aliases]
    meant = meant or difflib.get_close_matches(name, list(specs), n=1, cutoff=0.0)
    return f"not a parameter of {node}" + (f" (nearest: {meant[0]})" if meant else "")


def urdf_file(spec: str) -> Path:
    """The URDF named by a ``urdf`` parameter: a packaged robot (``viper_s850``) or a file."""
    if spec and "/" not in spec and not spec.endswith(".urdf"):
        return robot_file(spec)
    return Path(spec)


def check_urdf(spec: str) -> str | None:
    """The ``check`` of a ``urdf`` parameter spec."""
    if not urdf_file(spec).is_file():
        return f"URDF file {spec!r} not found (expected a file or a packaged robot: {', '.join(PACKAGED_ROBOTS)})"
    return None


def named_problem(error: ValueError) -> tuple[str, str]:
    """``(name, problem)`` of a core settings error whose message is ``"name: problem"``."""
    name, _, problem = str(error).partition(": ")
    return name, problem


def check_quaternion(value: Sequence[float]) -> str | None:
    """The ``check`` of a quaternion (x, y, z, w) parameter spec: finite and of unit norm."""
    try:
        checked_quaternion(value)
    except ValueError as error:
        return str(error).split(": ", 1)[-1]
    return None


def load_robot(urdf: str, tip_frame: str) -> RobotModel:
    """The robot of the ``urdf`` and ``tip_frame`` parameters, or a :class:`ParameterError` naming one."""
    try:
        return RobotModel.from_urdf(urdf_file(urdf), tip_frame)
    except InputError as error:
        raise ParameterError("tip_frame" if error.key == "tip" else "urdf", str(error)) from None


SPIN_TIMEOUT_S = 0.1
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def events_executor(context: Context) -> Executor:
    """rclpy's ``EventsExecutor`` for ``context``, or a ``SingleThreadedExecutor`` where it cannot run.

    Its constructor calls ``faulthandler.enable()``, which needs a ``sys.stderr`` with a file
    descriptor: a caller that captured stderr (a test, an embedding application) gets the
    single-threaded executor instead of an exception.
    """
    try:
        sys.stderr.fileno()
    except (AttributeError, ValueError, io.UnsupportedOperation):
        return SingleThreadedExecutor(context=context)
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context)


def run_node(node_factory: Callable[..., Node], args: Sequence[str] | None = None,
             executable: str | None = None, realtime_role: str | None = None) -> int:
    """Run one node until SIGINT/SIGTERM; the exit code for ``main()``.

    ``node_factory(context=...)`` builds the node in a context of its own. A
    :class:`ParameterError` (or another ``ValueError`` from bad input) while building it is
    printed as one line ``"<exe>: <error>"`` on stderr and gives exit code 2; ``<exe>`` is
    ``executable``, by default the program name. With ``realtime_role`` the process asks for
    real-time scheduling first (:mod:`..realtime`): its executor and DDS threads inherit it.

    A signal only ends the spin loop; then the executor stops, the node is destroyed (its
    device loop with it) and the context shut down, in that order. rclpy's own handlers shut
    the context down at once, under a callback or a device loop that may be publishing
    ("publisher's context is invalid", logged as a fatal error on about one stop in six).
    """
    executable = executable or os.path.basename(sys.argv[0]) or "node"
    # Before rclpy starts its threads (DDS receive, executor): they inherit the policy.
    grant = realtime.request(realtime_role) if realtime_role is not None else None
    stop = threading.Event()
    previous = {number: signal.signal(number, lambda *_: stop.set()) for number in STOP_SIGNALS}
    context = Context()
    try:
        try:
            rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as error:  # rclpy reports bad --ros-args as RCLError
            print(f"{executable}: {str(error).strip().splitlines()[0]}", file=sys.stderr)
            return EXIT_BAD_PARAMETER
        node = None
        executor = events_executor(context)
        try:
            try:
                node = node_factory(context=context)
            except (ValueError, ParameterException) as error:
                print(f"{executable}: {error}", file=sys.stderr)
                return EXIT_BAD_PARAMETER
            if grant is not None:
                node.get_logger().info(grant.describe())
            executor.add_node(node)
            while not stop.is_set():
                executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        finally:
            executor.shutdown()
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown(context=context)
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    return EXIT_OK
