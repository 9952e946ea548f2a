"""Analysis of a recorded session: the grasp along time, H recomputed, the session summary.

The grasp at time ``t`` is ``oTg(t) = rTo(t)⁻¹ · rTg(t)`` from the last ``/object/pose`` and
``/slave/gripper_pose`` received by ``t`` (the object sits at the path start ``rTo(0)``
until it is grasped, so this is the grasp the cue node evaluates). Recomputing ``H`` uses
the core library only: a :class:`~tov_shared_control.tov.TOVProblem` on the recorded
``/object/path`` with the cue node's sample count (``samples`` of its ``/diagnostics`` status), the
joint path anchored at the last ``/slave/joint_states`` (``q_start``), warm-started from the
previous evaluation as in the cue node. The recorded ``/tov/cost`` at ``t`` was computed from
inputs the cue node had received slightly before ``t``, so while the gripper moves the two
differ by about ``|∇H|·|ξ̇|·latency``; they agree once it is at rest.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..contract import (COST, CUE_WRENCH, DIAGNOSTICS_TOPICS, GRIPPER_POSE, JOINT_STATES, MASTER_TWIST, OBJECT_PATH,
                        OBJECT_POSE, TOV_CUE)
from ..nodes.conversions import (joint_state_to_q, path_to_object_path, pose_stamped_to_matrix,
                                 time_to_nanoseconds, twist_stamped_to_numpy, wrench_stamped_to_numpy)
from ..geometry.kinematics import RobotModel
from ..geometry.lie import inverse, matrix_to_quaternion
from ..geometry.path import ObjectPath
from ..resources import DEFAULT_TIP, DEFAULT_URDF, robot_file
from ..costs.tov import TOVProblem, TOVResult
from .bag import node_status, read_messages

NANOSECONDS = 1_000_000_000
DEFAULT_SAMPLES = 100


@dataclass
class SessionData:
    """The recorded signals of a session; times ``*_t`` in seconds since ``start_ns``."""

    start_ns: int = 0
    end_ns: int = 0
    path: ObjectPath | None = None
    object_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    object_poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    gripper_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    gripper_poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    gripper_stamp_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    joint_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint_states: list = field(default_factory=list)
    cost_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cost: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cue_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cue: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    cue_stamp_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    cue_receipt_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    master_twist_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    master_twist: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    diagnostics_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    diagnostics: list[dict[str, str]] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) / NANOSECONDS

    def samples(self) -> int:
        """The cue node's sample count (from its diagnostics), or the default."""
        for values in reversed(self.diagnostics):
            try:
                return int(values["samples"])
            except (KeyError, ValueError):
                continue
        return DEFAULT_SAMPLES

    def rate(self, topic_t: np.ndarray) -> float:
        """Mean rate (Hz) of a series over its own span."""
        if len(topic_t) < 2 or topic_t[-1] <= topic_t[0]:
            return 0.0
        return (len(topic_t) - 1) / float(topic_t[-1] - topic_t[0])


ANALYSED_TOPICS = (OBJECT_PATH, OBJECT_POSE, GRIPPER_POSE, JOINT_STATES,
                   COST, CUE_WRENCH, MASTER_TWIST, *DIAGNOSTICS_TOPICS)
CUE_DIAGNOSTICS = DIAGNOSTICS_TOPICS[0]


def load_session(bag_dir: str | Path) -> SessionData:
    """Read the analysed topics of a bag (finalised or cut short by a killed writer)."""
    series: dict[str, list] = {topic: [] for topic in ANALYSED_TOPICS}
    times: dict[str, list[int]] = {topic: [] for topic in ANALYSED_TOPICS}
    data = SessionData()
    first, last = None, 0
    stamps: dict[str, list[int]] = {GRIPPER_POSE: [], CUE_WRENCH: []}
    for topic, t_ns, message in read_messages(bag_dir, ANALYSED_TOPICS):
        first = t_ns if first is None else min(first, t_ns)
        last = max(last, t_ns)
        if topic == OBJECT_PATH:
            times[topic].append(t_ns)
            try:
                data.path = path_to_object_path(message)
            except ValueError:
                pass
            continue
        if topic in (OBJECT_POSE, GRIPPER_POSE):
            value: Any = pose_stamped_to_matrix(message, topic)
        elif topic == COST:
            value = float(message.data)
        elif topic == CUE_WRENCH:
            value = wrench_stamped_to_numpy(message, topic)
        elif topic == MASTER_TWIST:
            value = twist_stamped_to_numpy(message, topic)
        elif topic in DIAGNOSTICS_TOPICS:
            status = node_status(message, TOV_CUE)
            if status is None:
                continue
            topic = CUE_DIAGNOSTICS  # one series, whichever topic the bag has
            value = {kv.key: kv.value for kv in status.values}
            value["level"] = str(int.from_bytes(status.level, "little")
                                 if isinstance(status.level, bytes) else int(status.level))
            value["message"] = status.message
        else:
            value = message
        series[topic].append(value)
        times[topic].append(t_ns)
        if topic in stamps:
            stamps[topic].append(time_to_nanoseconds(message.header.stamp))
    if first is None:
        return data
    data.start_ns, data.end_ns = first, last

    def t(topic: str) -> np.ndarray:
        return (np.asarray(times[topic], dtype=np.int64) - first) / NANOSECONDS

    def stack(topic: str, shape: tuple[int, ...]) -> np.ndarray:
        return np.array(series[topic]).reshape((-1, *shape)) if series[topic] else np.zeros((0, *shape))

    data.object_t, data.object_poses = t(OBJECT_POSE), stack(OBJECT_POSE, (4, 4))
    data.gripper_t, data.gripper_poses = t(GRIPPER_POSE), stack(GRIPPER_POSE, (4, 4))
    data.joint_t, data.joint_states = t(JOINT_STATES), series[JOINT_STATES]
    data.cost_t, data.cost = t(COST), np.asarray(series[COST], dtype=float)
    data.cue_t, data.cue = t(CUE_WRENCH), stack(CUE_WRENCH, (6,))
    data.gripper_stamp_ns = np.asarray(stamps[GRIPPER_POSE], dtype=np.int64)
    data.cue_stamp_ns = np.asarray(stamps[CUE_WRENCH], dtype=np.int64)
    data.cue_receipt_ns = np.asarray(times[CUE_WRENCH], dtype=np.int64)
    data.master_twist_t, data.master_twist = t(MASTER_TWIST), stack(MASTER_TWIST, (6,))
    data.diagnostics_t, data.diagnostics = t(CUE_DIAGNOSTICS), series[CUE_DIAGNOSTICS]
    data.counts = {topic: len(values) for topic, values in times.items()}
    return data


def _index_at(times: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Index of the last sample received by each time in ``at`` (-1 if none yet)."""
    return np.searchsorted(times, at, side="right") - 1


def grasps_at(data: SessionData, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``oTg`` (M, 4, 4) at the times ``at`` and a mask of the times where both poses exist."""
    at = np.asarray(at, dtype=float)
    i_object, i_gripper = _index_at(data.object_t, at), _index_at(data.gripper_t, at)
    valid = (i_object >= 0) & (i_gripper >= 0)
    grasps = np.tile(np.eye(4), (len(at), 1, 1))
    if np.any(valid):
        grasps[valid] = inverse(data.object_poses[i_object[valid]]) @ data.gripper_poses[i_gripper[valid]]
    return grasps, valid


def gripper_object_distance(data: SessionData, at: np.ndarray) -> np.ndarray:
    """Distance (m) from the gripper tool point to the object CoM at the times ``at``."""
    grasps, valid = grasps_at(data, at)
    distance = np.linalg.norm(grasps[:, :3, 3], axis=1)
    distance[~valid] = np.nan
    return distance


def load_robot(name_or_file: str = DEFAULT_URDF, tip: str = DEFAULT_TIP) -> RobotModel:
    """The robot of the session: a packaged robot name or a URDF file."""
    path = Path(name_or_file)
    return RobotModel.from_urdf(path if path.suffix == ".urdf" else robot_file(name_or_file), tip)


@dataclass
class Recomputation:
    """``H`` and the joint velocity integral recomputed at the recorded ``/tov/cost`` times."""

    t: np.ndarray
    H: np.ndarray
    joint_velocity_integral: np.ndarray
    H_recorded: np.ndarray
    status: list[str]
    last: TOVResult | None

    def difference(self) -> dict[str, float | int | None]:
        """Max and median of |H_recomputed − H_recorded| (absolute and relative), finite pairs."""
        both = np.isfinite(self.H) & np.isfinite(self.H_recorded)
        if not np.any(both):
            return {"compared": 0, "max_abs": None, "median_abs": None, "max_rel": None, "median_rel": None}
        absolute = np.abs(self.H[both] - self.H_recorded[both])
        relative = absolute / np.maximum(np.abs(self.H_recorded[both]), 1e-12)
        return {"compared": int(both.sum()), "max_abs": float(absolute.max()),
                "median_abs": float(np.median(absolute)), "max_rel": float(relative.max()),
                "median_rel": float(np.median(relative))}


def recompute_cost(data: SessionData, robot: RobotModel, samples: int | None = None,
                   max_points: int = 2000) -> Recomputation:
    """Recompute ``H`` along the recorded grasp trajectory (at most ``max_points`` times)."""
    if data.path is None:
        raise ValueError("the bag has no /object/path: cannot recompute H")
    problem = TOVProblem(robot, data.path, samples or data.samples())
    index = np.arange(len(data.cost_t))
    if len(index) > max_points:
        index = np.unique(np.linspace(0, len(index) - 1, max_points).round().astype(int))
    at = data.cost_t[index]
    grasps, valid = grasps_at(data, at)
    i_joint = _index_at(data.joint_t, at)
    H = np.full(len(at), np.nan)
    jvi = np.full(len(at), np.nan)
    status = ["no_input"] * len(at)
    previous: TOVResult | None = None
    for k in np.flatnonzero(valid & (i_joint >= 0)):
        try:
            q_start = joint_state_to_q(data.joint_states[i_joint[k]], robot)
            result = problem.evaluate(grasps[k], q_start, warm_start=previous)
        except ValueError as error:
            status[k] = f"invalid: {error}"
            continue
        H[k], jvi[k], status[k] = result.H, result.joint_velocity_integral, result.status
        previous = result if np.isfinite(result.H) else None  # a path beyond the limits still seeds the next
    return Recomputation(at, H, jvi, data.cost[index], status, previous)


def final_grasp(data: SessionData) -> dict[str, list[float]] | None:
    """The grasp ``oTg`` at the end of the session as position + quaternion (x, y, z, w)."""
    if not len(data.object_t) or not len(data.gripper_t):
        return None
    grasp = inverse(data.object_poses[-1]) @ data.gripper_poses[-1]
    return {"position": [float(v) for v in grasp[:3, 3]],
            "orientation": [float(v) for v in matrix_to_quaternion(grasp[:3, :3])]}


def final_joint_velocity_integral(data: SessionData, robot: RobotModel) -> float | None:
    """∫|dq/ds| ds of the final grasp (core library), else the cue node's last report."""
    if data.path is not None and len(data.object_t) and len(data.gripper_t) and data.joint_states:
        try:
            problem = TOVProblem(robot, data.path, data.samples())
            result = problem.evaluate(inverse(data.object_poses[-1]) @ data.gripper_poses[-1],
                                      joint_state_to_q(data.joint_states[-1], robot))
            if result.ik_ok and np.isfinite(result.joint_velocity_integral):
                return float(result.joint_velocity_integral)
        except ValueError:
            pass
    for values in reversed(data.diagnostics):
        try:
            value = float(values["joint_velocity_integral"])
        except (KeyError, ValueError):
            continue
        return value if np.isfinite(value) else None
    return None


def _finite_or_none(values: np.ndarray, index: int) -> float | None:
    finite = values[np.isfinite(values)]
    return float(finite[index]) if len(finite) else None


def session_summary(data: SessionData, robot: RobotModel, *, trajectory: str, operator: str,
                    guidance: str, exit_code: int, failed_node: str | None, bag: str,
                    end_reason: str | None = None, released_ns: int | None = None,
                    ended_ns: int | None = None) -> dict[str, Any]:
    """The session summary (schema: :data:`.bag.SUMMARY_KEYS`); ``released_ns`` and ``ended_ns``
    are on the recorder's clock, reported in s since the bag's first message."""
    def since_start(t_ns: int | None) -> float | None:
        return None if t_ns is None or data.start_ns == 0 else round((t_ns - data.start_ns) / NANOSECONDS, 3)

    return {
        "trajectory": trajectory, "operator": operator, "guidance": guidance,
        "duration_s": round(data.duration_s, 3),
        "H_start": _finite_or_none(data.cost, 0), "H_end": _finite_or_none(data.cost, -1),
        "joint_velocity_integral": final_joint_velocity_integral(data, robot),
        "final_grasp": final_grasp(data),
        "exit_code": int(exit_code), "failed_node": failed_node, "end_reason": end_reason,
        "released_s": since_start(released_ns), "ended_s": since_start(ended_ns), "bag": bag,
    }


def topic_rates(data: SessionData) -> dict[str, float]:
    """Mean receive rate (Hz) of the analysed high-rate topics."""
    return {GRIPPER_POSE: data.rate(data.gripper_t), JOINT_STATES: data.rate(data.joint_t),
            MASTER_TWIST: data.rate(data.master_twist_t), CUE_WRENCH: data.rate(data.cue_t),
            COST: data.rate(data.cost_t), OBJECT_POSE: data.rate(data.object_t)}


def cue_latency(data: SessionData) -> dict[str, dict[str, float] | int]:
    """Pose -> cue latency across processes, in ms (p50, p99, max), over the session.

    For each ``/master/cue_wrench`` W, let P be the newest ``/slave/gripper_pose`` whose header
    stamp is not after W's stamp (the newest pose the cue cycle can have used). Then

    - ``cycle``  = stamp(W) − stamp(P): waiting for the cue timer + computing the cue;
    - ``transport`` = receipt(W) − stamp(W): DDS delivery to the recorder;
    - ``end_to_end`` = receipt(W) − stamp(P): gripper pose published -> its cue received.

    Stamps are the publishers' system clock, receipts the recorder's (one machine, one clock).
    """
    if not len(data.cue_stamp_ns) or not len(data.gripper_stamp_ns):
        return {"count": 0}
    pose_stamps = np.sort(data.gripper_stamp_ns)
    index = np.searchsorted(pose_stamps, data.cue_stamp_ns, side="right") - 1
    used = index >= 0
    pose = pose_stamps[index[used]]
    parts = {"cycle": data.cue_stamp_ns[used] - pose, "transport": data.cue_receipt_ns[used] - data.cue_stamp_ns[used],
             "end_to_end": data.cue_receipt_ns[used] - pose}
    result: dict[str, dict[str, float] | int] = {"count": int(used.sum())}
    for name, values in parts.items():
        ms = values / 1e6
        result[name] = {"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)),
                        "max": float(ms.max())}
    return result


def format_summary(summary: dict[str, Any]) -> str:
    """The summary as a few human-readable lines."""
    def number(value: Any, digits: int = 4) -> str:
        return "n/a" if value is None else f"{value:.{digits}g}"
    grasp = summary["final_grasp"]
    lines = [f"session: trajectory {summary['trajectory']}, operator {summary['operator']}, "
             f"guidance {summary['guidance']}, {summary['duration_s']:.1f} s, bag {summary['bag']}",
             f"H start {number(summary['H_start'])} -> end {number(summary['H_end'])}; joint velocity "
             f"integral of the final grasp {number(summary['joint_velocity_integral'])}"]
    if grasp is not None:
        p, q = grasp["position"], grasp["orientation"]
        lines.append("final grasp oTg: position [" + ", ".join(f"{v:.4f}" for v in p) + "] m, "
                     "orientation xyzw [" + ", ".join(f"{v:.4f}" for v in q) + "]")
    if summary["failed_node"]:
        lines.append(f"failed node: {summary['failed_node']} (exit code {summary['exit_code']})")
    return "\n".join(lines)
