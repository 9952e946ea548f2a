"""Re-run the cue on a recorded session: the same human motion, other cue parameters.

:func:`rerun_cue` replays the cue's inputs of a bag (:data:`CUE_INPUTS`) on the bag's own
time (``/clock``, stamps as recorded) into a fresh ``tov_cue_node`` process started with the
bag's ``tov_cue`` parameters, the ``overrides`` and ``use_sim_time: true``, in a
``ROS_DOMAIN_ID`` of its own; it records the node's outputs (:data:`CUE_OUTPUTS`) into a new
bag whose receive times are on the same (bag) time, and compares them with the recorded ones
(:func:`compare`):

- per topic, the recorded and the re-run message counts;
- ``/tov/cost``: each re-run sample against the recorded sample nearest in time (within
  :data:`MATCH_WINDOW_NS`), relative difference ``|H' − H| / |H|``, median and max;
- ``/master/cue_wrench``: the cosine ``f'·f / (|f'| |f|)`` of the force parts of the same
  pairs, over the session's run phase (from ``summary.json``; before it the recorded cue was
  held off), for pairs where both forces exceed :data:`FORCE_FLOOR_N`.

With no parameter changed, the re-run ``/tov/cost`` follows the recorded one (a test checks
the median relative difference ≤ 1e-3 on ``bags/sample_session``). The operator is not
re-run: the recorded gripper motion is replayed whatever the new cue says.
"""
from __future__ import annotations

import json
import os
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..contract import (COST, CUE_WRENCH, DIAGNOSTICS, GRIPPER_POSE, JOINT_STATES, MARKERS, OBJECT_PATH, OBJECT_POSE,
                        RECORDED_TYPES)
from .bag import BagWriter, IncompleteBagWarning, read_messages, read_summary

CUE_INPUTS = (OBJECT_PATH, OBJECT_POSE, JOINT_STATES, GRIPPER_POSE)
CUE_OUTPUTS = (CUE_WRENCH, COST, DIAGNOSTICS, MARKERS)
MATCH_WINDOW_NS = 20_000_000
FORCE_FLOOR_N = 1e-3
STARTUP_TIMEOUT_S = 60.0
SETTLE_S = 0.5  # after the last input, for the last outputs to arrive
COMPARISON_FILE = "comparison.json"


@dataclass(frozen=True)
class RerunResult:
    bag: Path
    sent: int
    comparison: dict[str, Any]


def cue_parameters(bag: Path, overrides: list[str]) -> dict[str, Any]:
    """The bag's ``tov_cue`` parameters with ``NAME=VALUE`` overrides and ``use_sim_time``."""
    from .config import as_parameter_type, parse_override

    try:
        recorded = yaml.safe_load((bag / "session.yaml").read_text()) or {}
    except FileNotFoundError:
        raise FileNotFoundError(f"{bag}: no session.yaml (the parameters of the recorded run)") from None
    parameters = dict((recorded.get("tov_cue") or {}).get("ros__parameters") or {})
    for text in overrides:
        _, name, value = parse_override(f"tov_cue.{text}")
        parameters[name] = value
    parameters = {name: as_parameter_type("tov_cue", name, value) for name, value in parameters.items()}
    parameters["use_sim_time"] = True
    return parameters


def rerun_cue(bag: Path, out: Path, overrides: list[str] | None = None, rate: float = 1.0,
              stop: threading.Event | None = None) -> RerunResult:
    """Replay ``bag``'s cue inputs into a fresh cue node, record its outputs into ``out``, compare."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from .config import NODES
    from .domain import claim_domain
    from .launch import NodeProcess, stop_processes
    from .recorder import Recorder
    from .playback import replay

    bag, out = Path(bag), Path(out)
    parameters = cue_parameters(bag, overrides or [])
    stop = stop or threading.Event()
    writer = BagWriter(out)
    (out / "session.yaml").write_text(yaml.safe_dump({"tov_cue": {"ros__parameters": parameters}}, sort_keys=False))
    lease = claim_domain()
    env = lease.environment()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # this process's participant too
    spec = next(s for s in NODES if s.name == "tov_cue")
    cue = NodeProcess(spec, out / "session.yaml", out / "logs", env)
    sim_time = [0]
    context = Context()
    executor = spinner = recorder = None
    sent = 0
    try:
        rclpy.init(context=context, domain_id=lease.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("tov_rerun_recorder", context=context)
        recorder = Recorder(node, writer, {t: RECORDED_TYPES[t] for t in CUE_OUTPUTS}, clock=lambda: sim_time[0])
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        _wait_for_cue_node(node, cue, stop)
        sent = replay(bag, rate=rate, topics=list(CUE_INPUTS), stop=stop, context=context, clock=True,
                      on_time=lambda t_ns: sim_time.__setitem__(0, t_ns))
        stop.wait(SETTLE_S)
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
            spinner.join(timeout=2.0)
        if recorder is not None:
            recorder.stop()
        stop_processes([cue], 3.0, 2.0)
        cue.close()
        rclpy.try_shutdown(context=context)
        writer.close()
        lease.release()
    comparison = compare(bag, out)
    (out / COMPARISON_FILE).write_text(json.dumps(comparison, indent=2) + "\n")
    return RerunResult(out, sent, comparison)


def _wait_for_cue_node(node, cue, stop: threading.Event) -> None:
    """Until the cue node offers every output and listens to every input (or fails)."""
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while not stop.is_set():
        if cue.poll() is not None:
            tail = "\n  ".join(cue.stderr_tail())
            raise RuntimeError(f"tov_cue_node exited with code {cue.poll()} at start-up:\n  {tail}")
        outputs = all(node.get_publishers_info_by_topic(t) for t in CUE_OUTPUTS)
        inputs = all(node.get_subscriptions_info_by_topic(t) for t in CUE_INPUTS)
        if outputs and inputs:
            return
        if time.monotonic() > deadline:
            raise RuntimeError(f"tov_cue_node did not come up within {STARTUP_TIMEOUT_S:g} s")
        time.sleep(0.05)


# -- comparison -----------------------------------------------------------------------------------
def _series(bag: Path, topic: str) -> tuple[np.ndarray, list[Any]]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteBagWarning)
        entries = [(t_ns, message) for _, t_ns, message in read_messages(bag, [topic])]
    return np.array([t for t, _ in entries], dtype=np.int64), [m for _, m in entries]


def _nearest(times: np.ndarray, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the nearest ``times`` entry for each query, and whether it is within the window."""
    if times.size == 0:
        return np.zeros(queries.size, dtype=int), np.zeros(queries.size, dtype=bool)
    right = np.clip(np.searchsorted(times, queries), 0, times.size - 1)
    left = np.clip(right - 1, 0, times.size - 1)
    index = np.where(np.abs(times[left] - queries) <= np.abs(times[right] - queries), left, right)
    return index, np.abs(times[index] - queries) <= MATCH_WINDOW_NS


def _run_phase(bag: Path, start_ns: int) -> tuple[int, int] | None:
    try:
        summary = read_summary(bag)
    except (FileNotFoundError, ValueError):
        return None
    if summary.get("released_s") is None or summary.get("ended_s") is None:
        return None
    return start_ns + int(summary["released_s"] * 1e9), start_ns + int(summary["ended_s"] * 1e9)


def compare(recorded: Path, rerun: Path) -> dict[str, Any]:
    """Counts, /tov/cost relative differences and cue-force cosines (module docstring)."""
    counts = {}
    series = {}
    for topic in CUE_OUTPUTS:
        series[topic] = (_series(recorded, topic), _series(rerun, topic))
        counts[topic] = {"recorded": len(series[topic][0][1]), "rerun": len(series[topic][1][1])}
    (cost_t, cost), (new_t, new_cost) = series[COST]
    cost_values = np.array([m.data for m in cost])
    new_values = np.array([m.data for m in new_cost])
    index, matched = _nearest(cost_t, new_t)
    relative = np.abs(new_values[matched] - cost_values[index[matched]]) / np.maximum(
        np.abs(cost_values[index[matched]]), 1e-300)
    cost_report = {"compared": int(matched.sum()),
                   "median_rel": float(np.median(relative)) if relative.size else None,
                   "max_rel": float(np.max(relative)) if relative.size else None}

    (wrench_t, wrench), (new_wt, new_wrench) = series[CUE_WRENCH]
    forces = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for m in wrench]).reshape(-1, 3)
    new_forces = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z]
                           for m in new_wrench]).reshape(-1, 3)
    index, matched = _nearest(wrench_t, new_wt)
    phase = _run_phase(recorded, _first_time(recorded))
    if phase is not None:
        matched &= (new_wt >= phase[0]) & (new_wt <= phase[1])
    a, b = new_forces[matched], forces[index[matched]]
    norms = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    strong = (np.linalg.norm(a, axis=1) > FORCE_FLOOR_N) & (np.linalg.norm(b, axis=1) > FORCE_FLOOR_N)
    cosine = np.einsum("ij,ij->i", a[strong], b[strong]) / norms[strong]
    wrench_report = {"compared": int(strong.sum()), "run_phase_only": phase is not None,
                     "cosine_median": float(np.median(cosine)) if cosine.size else None,
                     "cosine_min": float(np.min(cosine)) if cosine.size else None}
    return {"counts": counts, "cost": cost_report, "cue_force": wrench_report}


def _first_time(bag: Path) -> int:
    """The bag's first receive time (ns): ``summary.json`` times count from it."""
    from .bag import bag_info

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteBagWarning)
        return bag_info(bag).start_ns


def format_comparison(comparison: dict[str, Any]) -> str:
    lines = ["topic counts (recorded / re-run): " + ", ".join(
        f"{t} {c['recorded']}/{c['rerun']}" for t, c in comparison["counts"].items())]
    cost = comparison["cost"]
    lines.append(f"{COST}: {cost['compared']} re-run samples matched; " + (
        "none comparable" if cost["median_rel"] is None else
        f"relative difference median {cost['median_rel']:.3g}, max {cost['max_rel']:.3g}"))
    force = comparison["cue_force"]
    where = "in the run phase" if force["run_phase_only"] else "over the whole bag"
    lines.append(f"{CUE_WRENCH} force: {force['compared']} pairs {where}; " + (
        "none comparable" if force["cosine_median"] is None else
        f"cosine median {force['cosine_median']:.4f}, min {force['cosine_min']:.4f}"))
    return "\n".join(lines)
