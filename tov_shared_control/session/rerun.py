"""Re-run the cue on a recorded session: the same inputs, in the recorded order, on the recorded time.

:func:`rerun_cue` builds a ``tov_cue`` node (:class:`..nodes.tov_cue.TOVCueNode`) in this process
with the parameters it started with in the recorded session (``logs/startup.yaml``: the session's,
held until the release; else ``session.yaml``), the ``overrides`` and ``use_sim_time``, and steps
it itself in the order of the recorded receive times, its clock set to each one. No executor, no
DDS delivery and no wall clock take part, so the result does not depend on this machine's timing:

- each recorded input (:data:`CUE_INPUTS`) goes to the callback that received it;
- each recorded change of a ``tov_cue`` parameter (``/parameter_events``: the session's release,
  a change made at run time) is set at its time, unless ``overrides`` names the parameter;
- a cycle runs where the recorded node ran one. A recorded ``/master/cue_wrench`` names, by its
  stamp, the gripper pose its cycle was computed from (docs/design.md §7); one that repeats the
  previous stamp came from a timer cycle (no new pose), which runs on that pose even where the
  bag already holds a newer one (it was on its way to the node). With ``rate`` overridden the cycles are
  the node's own instead: its pacer takes them from every recorded gripper pose, and a timer
  cycle runs when none ran for :data:`..nodes.tov_cue.LATE` periods of bag time;
- the markers at ``marker_rate`` of bag time.

The cue's rate limit runs on the stamps of the poses it is computed from, not on the wall clock
(:mod:`..nodes.tov_cue`), so with the recorded parameters every cycle computes what the recorded
one did. The outputs (:data:`CUE_OUTPUTS`) go into a new bag at the bag time they were produced,
and :func:`compare` sets them beside the recorded ones. The k-th recorded cue of a stamp is
paired with the k-th re-run cue of that stamp (and a ``/tov/cost``, published in its cue's
cycle, with the cue before it):

- ``cue``: over the recorded run phase (``summary.json``; before it the cue was held off), the
  share of recorded cues that have a re-run pair, the share of pairs equal to
  :data:`EQUAL_TOLERANCE` (largest wrench component), and the share whose zero/non-zero state
  agrees (a zero cue: every component exactly 0);
- ``cost``: relative differences ``|H' − H| / |H|`` of the pairs, median and max;
- ``cue_force``: the cosine of the pairs' forces where both exceed :data:`FORCE_FLOOR_N`.

The operator is not re-run: the recorded gripper motion is replayed whatever the new cue says.
A bag recorded before ``/parameter_events`` was recorded has no changes to apply: the node then
runs with the recorded parameters from the start.
"""
from __future__ import annotations

import json
import threading
import warnings
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import yaml

from ..contract import (COST, CUE_WRENCH, DIAGNOSTICS, GRIPPER_POSE, JOINT_STATES, MARKERS, OBJECT_PATH, OBJECT_POSE,
                        PARAMETER_EVENTS, RECORDED_TYPES, TOV_CUE)
from .bag import BagWriter, IncompleteBagWarning, bag_info, read_raw, read_summary

CUE_INPUTS = (OBJECT_PATH, OBJECT_POSE, JOINT_STATES, GRIPPER_POSE)
CUE_OUTPUTS = (CUE_WRENCH, COST, DIAGNOSTICS, MARKERS)
EQUAL_TOLERANCE = 1e-6
FORCE_FLOOR_N = 1e-3
COMPARISON_FILE = "comparison.json"
RECENT_POSES = 64  # gripper poses kept for a timer cycle that ran before a newer one reached the node
STARTUP_FILE = Path("logs") / "startup.yaml"
PARAMETERS_FILE = "session.yaml"


@dataclass(frozen=True)
class RerunResult:
    bag: Path
    cycles: int
    comparison: dict[str, Any]


def cue_parameters(bag: Path, overrides: list[str]) -> tuple[dict[str, Any], set[str]]:
    """The ``tov_cue`` parameters the recorded node started with, the ``NAME=VALUE`` overrides and
    ``use_sim_time``; and the names overridden."""
    from .config import as_parameter_type, parse_override

    source = bag / STARTUP_FILE if (bag / STARTUP_FILE).is_file() else bag / PARAMETERS_FILE
    try:
        recorded = yaml.safe_load(source.read_text()) or {}
    except FileNotFoundError:
        raise FileNotFoundError(f"{bag}: no {PARAMETERS_FILE} (the parameters of the recorded run)") from None
    parameters = dict((recorded.get(TOV_CUE) or {}).get("ros__parameters") or {})
    overridden = set()
    for text in overrides:
        _, name, value = parse_override(f"{TOV_CUE}.{text}")
        parameters[name] = value
        overridden.add(name)
    parameters = {name: as_parameter_type(TOV_CUE, name, value) for name, value in parameters.items()}
    parameters["use_sim_time"] = True
    return parameters, overridden


def recorded_changes(message, overridden: set[str]) -> list[tuple[str, Any]]:
    """``(name, value)`` of the ``tov_cue`` parameters a ParameterEvent changed, but the overridden ones."""
    from rclpy.parameter import parameter_value_to_python

    if message.node.lstrip("/") != TOV_CUE:
        return []
    return [(p.name, parameter_value_to_python(p.value)) for p in message.changed_parameters
            if p.name not in overridden]


class _Capture:
    """Stands in for a publisher of the node: what it publishes goes into the new bag at bag time."""

    def __init__(self, writer: BagWriter, topic: str, clock: list[int]):
        self._writer, self._topic, self._clock = writer, topic, clock
        writer.add_topic(topic, RECORDED_TYPES[topic])

    def publish(self, message) -> None:
        from rclpy.serialization import serialize_message

        data = message if isinstance(message, bytes) else serialize_message(message)
        self._writer.write(self._topic, self._clock[0], data)


def _stamp(data: bytes, count: int) -> int | None:
    """The header stamp (ns) of a recorded pose (``count`` 7) or wrench (6); None if it does not decode."""
    from ..nodes.messaging import decode_stamped

    decoded = decode_stamped(data, count, pose=count == 7)
    return None if decoded is None else decoded[0]


def _cycle_stamps(bag: Path) -> set[int]:
    """The stamps of the gripper poses the recorded node ran a cycle on: those its cues name."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteBagWarning)
        return {_stamp(data, 6) for _, _, _, data in read_raw(bag, [CUE_WRENCH])} - {None}


def _set_time(node, clock: list[int], t_ns: int) -> None:
    from rclpy.time import Time

    clock[0] = t_ns
    node.get_clock().set_ros_time_override(Time(nanoseconds=t_ns))


def rerun_cue(bag: Path, out: Path, overrides: list[str] | None = None,
              stop: threading.Event | None = None) -> RerunResult:
    """Step a ``tov_cue`` node through ``bag``'s recorded inputs, write its outputs into ``out``, compare."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message
    from rclpy.signals import SignalHandlerOptions

    from ..nodes.params import ParameterError
    from ..nodes.tov_cue import LATE, TOVCueNode
    from .bag import message_class
    from .domain import claim_domain

    bag, out = Path(bag), Path(out)
    parameters, overridden = cue_parameters(bag, overrides or [])
    stop = stop or threading.Event()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteBagWarning)
        if next(read_raw(bag), None) is None:
            raise ValueError(f"{bag}: the bag holds no message")
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out}: bag directory exists and is not empty")
    lease = claim_domain()  # the node's participant hears nothing and nobody hears it, but it exists
    context = Context()
    node = writer = None
    clock = [0]
    try:
        rclpy.init(context=context, domain_id=lease.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = TOVCueNode(context=context, parameter_overrides=[
                Parameter(name, value=value) for name, value in parameters.items()])
        except ParameterError as error:
            raise ValueError(f"--param: {error}") from None
        writer = BagWriter(out)
        (out / PARAMETERS_FILE).write_text(yaml.safe_dump({TOV_CUE: {"ros__parameters": parameters}},
                                                          sort_keys=False))
        node.wrench_publisher = _Capture(writer, CUE_WRENCH, clock)
        node.cost_publisher = _Capture(writer, COST, clock)
        node.diagnostics_publisher = _Capture(writer, DIAGNOSTICS, clock)
        node.marker_publisher = _Capture(writer, MARKERS, clock)
        own_schedule = "rate" in overridden
        cycle_stamps = set() if own_schedule else _cycle_stamps(bag)
        period_ns = 1e9 / node.params["rate"]
        marker_period_ns = 1e9 / node.params["marker_rate"]
        next_marker = None
        previous_cue = newest = None
        recent: dict[int | None, bytes] = {}  # the latest gripper poses by stamp, oldest first
        for topic, _, t_ns, data in _timeline(bag, own_schedule):
            if stop.is_set():
                break
            if own_schedule:  # the node's timer, on bag time
                while node.last_cycle_ns is not None and t_ns - node.last_cycle_ns >= LATE * period_ns:
                    _set_time(node, clock, node.last_cycle_ns + int(LATE * period_ns))
                    node.run_cycle()
            _set_time(node, clock, t_ns)
            next_marker = t_ns if next_marker is None else next_marker
            while t_ns >= next_marker:
                node.publish_markers()
                next_marker += marker_period_ns
            if topic == PARAMETER_EVENTS:
                changes = recorded_changes(deserialize_message(data, message_class(RECORDED_TYPES[topic])),
                                           overridden)
                if changes:
                    node.set_parameters([Parameter(name, value=value) for name, value in changes])
            elif topic == CUE_WRENCH:  # a recorded cue repeating the previous stamp: a timer cycle
                stamp = _stamp(data, 6)
                if stamp == previous_cue:
                    held = recent.get(stamp)
                    if held is not None and held is not recent.get(newest):  # a newer pose was still on its way
                        node.take(GRIPPER_POSE, held, paced=False)
                        node.run_cycle()
                        node.take(GRIPPER_POSE, recent[newest], paced=False)
                    else:
                        node.run_cycle()
                previous_cue = stamp
            elif topic == GRIPPER_POSE and not own_schedule:  # a cycle where the recorded node ran one
                node.take(topic, data, paced=False)
                newest = _stamp(data, 7)
                recent[newest] = data
                if len(recent) > RECENT_POSES:
                    del recent[next(iter(recent))]
                if newest in cycle_stamps:
                    node.run_cycle(newest)
            else:
                node.take(topic, data)
        cycles = node.cycle_count
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        if writer is not None:
            writer.close()
        lease.release()
    comparison = compare(bag, out)
    (out / COMPARISON_FILE).write_text(json.dumps(comparison, indent=2) + "\n")
    return RerunResult(out, cycles, comparison)


def _timeline(bag: Path, own_schedule: bool) -> Iterable[tuple[str, str, int, bytes]]:
    """The recorded messages the re-run steps through, in receive-time order."""
    topics = [*CUE_INPUTS, PARAMETER_EVENTS] + ([] if own_schedule else [CUE_WRENCH])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteBagWarning)
        yield from read_raw(bag, topics)


# -- comparison -----------------------------------------------------------------------------------
def _outputs(bag: Path) -> tuple[dict[tuple[int, int], tuple[int, np.ndarray]], dict[tuple[int, int], float]]:
    """The cues of a bag by ``(stamp, k)``, the k-th cue of that stamp, as ``(receive ns, wrench)``
    in receive order, and the costs by the key of the cue whose cycle published them."""
    from ..nodes.messaging import decode_stamped

    cues, costs = {}, {}
    seen: dict[int, int] = defaultdict(int)
    key = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteBagWarning)
        for topic, _, t_ns, data in read_raw(bag, [CUE_WRENCH, COST]):
            if topic == CUE_WRENCH:
                stamp, _, values = decode_stamped(data, 6)
                key = (stamp, seen[stamp])
                seen[stamp] += 1
                cues[key] = (t_ns, np.array(values))
            elif key is not None:
                costs[key] = float(np.frombuffer(data, dtype="<f8", count=1, offset=4)[0])
    return cues, costs


def _run_phase(bag: Path, start_ns: int) -> tuple[int, int] | None:
    """The run phase of ``summary.json`` in receive time (its times count from ``start_ns``, the
    bag's first message), or None if the bag has none."""
    try:
        summary = read_summary(bag)
    except (FileNotFoundError, ValueError):
        return None
    if summary.get("released_s") is None or summary.get("ended_s") is None:
        return None
    return start_ns + int(summary["released_s"] * 1e9), start_ns + int(summary["ended_s"] * 1e9)


def _share(count: int, total: int) -> float | None:
    return count / total if total else None


def compare(recorded: Path, rerun: Path) -> dict[str, Any]:
    """The recorded and the re-run outputs, pair by pair (module docstring)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteBagWarning)
        infos = {"recorded": bag_info(recorded), "rerun": bag_info(rerun)}
    counts = {topic: {which: info.topics[topic].count if topic in info.topics else 0
                      for which, info in infos.items()} for topic in CUE_OUTPUTS}
    cues, costs = _outputs(recorded)
    new_cues, new_costs = _outputs(rerun)
    phase = _run_phase(recorded, infos["recorded"].start_ns)
    pairs = [(wrench, new_cues[key][1] if key in new_cues else None) for key, (t_ns, wrench) in cues.items()
             if phase is None or phase[0] <= t_ns <= phase[1]]
    matched = [(a, b) for a, b in pairs if b is not None]
    differences = np.array([np.max(np.abs(a - b)) for a, b in matched])
    same_state = sum((not a.any()) == (not b.any()) for a, b in matched)
    cue_report = {"recorded": len(pairs), "run_phase_only": phase is not None,
                  "matched_share": _share(len(matched), len(pairs)),
                  "equal_share": _share(int(np.sum(differences <= EQUAL_TOLERANCE)), len(matched)),
                  "same_zero_state_share": _share(same_state, len(matched)),
                  "max_difference": float(differences.max()) if differences.size else None,
                  "tolerance": EQUAL_TOLERANCE}

    shared = [key for key in costs if key in new_costs]
    relative = np.array([abs(new_costs[k] - costs[k]) / max(abs(costs[k]), 1e-300) for k in shared])
    cost_report = {"compared": len(shared),
                   "median_rel": float(np.median(relative)) if relative.size else None,
                   "max_rel": float(np.max(relative)) if relative.size else None}

    forces = [(a[:3], b[:3]) for a, b in matched
              if np.linalg.norm(a[:3]) > FORCE_FLOOR_N and np.linalg.norm(b[:3]) > FORCE_FLOOR_N]
    cosine = np.array([a @ b / (np.linalg.norm(a) * np.linalg.norm(b)) for a, b in forces])
    force_report = {"compared": len(forces),
                    "cosine_median": float(np.median(cosine)) if cosine.size else None,
                    "cosine_min": float(np.min(cosine)) if cosine.size else None}
    return {"counts": counts, "cue": cue_report, "cost": cost_report, "cue_force": force_report}


def _percent(share: float | None) -> str:
    return "n/a" if share is None else f"{100.0 * share:.1f} %"


def format_comparison(comparison: dict[str, Any]) -> str:
    lines = ["topic counts (recorded / re-run): " + ", ".join(
        f"{t} {c['recorded']}/{c['rerun']}" for t, c in comparison["counts"].items())]
    cue = comparison["cue"]
    where = "run-phase" if cue["run_phase_only"] else "recorded"
    lines.append(f"{CUE_WRENCH}: {cue['recorded']} {where} cues; re-run pair for {_percent(cue['matched_share'])}, "
                 f"equal to {cue['tolerance']:g} in {_percent(cue['equal_share'])}, same zero/non-zero state in "
                 f"{_percent(cue['same_zero_state_share'])}"
                 + ("" if cue["max_difference"] is None else f" (largest difference {cue['max_difference']:.3g})"))
    cost = comparison["cost"]
    lines.append(f"{COST}: {cost['compared']} pairs; " + (
        "none comparable" if cost["median_rel"] is None else
        f"relative difference median {cost['median_rel']:.3g}, max {cost['max_rel']:.3g}"))
    force = comparison["cue_force"]
    lines.append(f"{CUE_WRENCH} force: {force['compared']} pairs; " + (
        "none comparable" if force["cosine_median"] is None else
        f"cosine median {force['cosine_median']:.4f}, min {force['cosine_min']:.4f}"))
    return "\n".join(lines)
