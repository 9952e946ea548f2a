"""Is a session bag complete? One read of it: per-topic counts against ``metadata.yaml``,
finalisation, receive gaps and publishers' stamp gaps, and the cue's compute times.

Complete = finalised (``metadata.yaml`` written, MCAP footer present: no
:class:`~.bag.IncompleteBagWarning`), per-topic counts equal to those read back, every contract
topic present, and no receive gap over :data:`GAP_LIMIT_S` in the high-rate topics. Beside each
receive gap the publisher's largest header-stamp gap is reported: when the two are alike, the
publisher stalled (starved of CPU) rather than the recording losing messages.
"""
from __future__ import annotations

import warnings
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import yaml

from ..contract import (CUE_WRENCH, DIAGNOSTICS_TOPICS, GRIPPER_POSE, JOINT_STATES, MASTER_POSE, MASTER_TWIST,
                        OPERATOR_WRENCH, RATE_PARAMETERS, RECORDED_TYPES, TOV_CUE)
from .bag import METADATA_FILE, IncompleteBagWarning, message_class, node_status, read_raw

GAP_LIMIT_S = 1.0            # largest receive gap of a high-rate topic in a complete bag
COMPUTE = "compute_ms"       # the cue's compute time among its diagnostics values
# Topic -> (node, parameter) of its nominal rate.
DEADLINE_TOPICS: dict[str, tuple[str, str]] = {topic: RATE_PARAMETERS[topic]
                                               for topic in (CUE_WRENCH, MASTER_TWIST, JOINT_STATES)}
GAP_TOPICS = (JOINT_STATES, GRIPPER_POSE, MASTER_TWIST, MASTER_POSE,
              OPERATOR_WRENCH, CUE_WRENCH)


@dataclass
class BagScan:
    """One pass over a bag with :func:`read_messages`."""

    counts: dict[str, int]
    metadata_counts: dict[str, int] | None
    finalised: bool
    receive_s: dict[str, np.ndarray]       # GAP_TOPICS: receive times (s since the first one)
    stamp_s: dict[str, np.ndarray]         # GAP_TOPICS (DEADLINE_TOPICS among them): header stamps (s)
    diagnostics: dict[str, np.ndarray]     # t (stamp), compute_ms, compute_ms_max

    @property
    def span(self) -> tuple[float, float]:
        """From the latest first to the earliest last stamp of the deadline topics."""
        stamps = [self.stamp_s[topic] for topic in DEADLINE_TOPICS if len(self.stamp_s[topic])]
        if len(stamps) < len(DEADLINE_TOPICS):
            return (0.0, 0.0)
        return max(float(s[0]) for s in stamps), min(float(s[-1]) for s in stamps)


def metadata_counts(bag: Path) -> dict[str, int] | None:
    """Per-topic message counts of ``metadata.yaml``, None if there is none (or unreadable)."""
    try:
        info = yaml.safe_load((bag / METADATA_FILE).read_text())["rosbag2_bagfile_information"]
        return {entry["topic_metadata"]["name"]: int(entry["message_count"])
                for entry in info["topics_with_message_count"]}
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return None


def scan_bag(bag: Path) -> BagScan:
    """Counts, receive times, stamps and the cue's compute times, in one read of the bag."""
    from rclpy.serialization import deserialize_message

    counts: dict[str, int] = defaultdict(int)
    receive: dict[str, list[int]] = {topic: [] for topic in GAP_TOPICS}
    stamps: dict[str, list[float]] = {topic: [] for topic in GAP_TOPICS}
    diagnostics: dict[str, list[float]] = {"t": [], COMPUTE: [], f"{COMPUTE}_max": []}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IncompleteBagWarning)
        for topic, type_name, t_ns, data in read_raw(bag):
            counts[topic] += 1
            if topic not in receive and topic not in DIAGNOSTICS_TOPICS:
                continue  # counted only: not worth deserialising
            message = deserialize_message(data, message_class(type_name))
            if topic in receive:
                receive[topic].append(t_ns)
            if topic in stamps:
                stamps[topic].append(message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec)
            elif topic in DIAGNOSTICS_TOPICS and node_status(message, TOV_CUE) is not None:
                values = {kv.key: kv.value for kv in node_status(message, TOV_CUE).values}
                try:
                    sample = [float(values[COMPUTE]), float(values.get(f"{COMPUTE}_max", values[COMPUTE]))]
                except (KeyError, ValueError):
                    continue
                diagnostics["t"].append(message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec)
                diagnostics[COMPUTE].append(sample[0])
                diagnostics[f"{COMPUTE}_max"].append(sample[1])
    finalised = not any(issubclass(w.category, IncompleteBagWarning) for w in caught)
    origin = min((v[0] for v in receive.values() if v), default=0)  # ns since the epoch overflow float precision
    return BagScan(dict(counts), metadata_counts(bag), finalised,
                   {k: 1e-9 * (np.asarray(v, dtype=np.int64) - origin) for k, v in receive.items()},
                   {k: np.asarray(v, dtype=float) for k, v in stamps.items()},
                   {k: np.asarray(v, dtype=float) for k, v in diagnostics.items()})


def max_gap(times_s: Sequence[float]) -> float | None:
    """Largest interval between consecutive times (s), None under two times."""
    t = np.sort(np.asarray(times_s, dtype=float))
    return float(np.diff(t).max()) if len(t) >= 2 else None


def bag_completeness(scan: BagScan, topics: Iterable[str] = tuple(RECORDED_TYPES)) -> dict[str, Any]:
    """Criterion 3 on a scanned bag (module docstring)."""
    topics = list(topics)
    missing = [topic for topic in topics if scan.counts.get(topic, 0) == 0]
    mismatched = {} if scan.metadata_counts is None else {
        topic: {"metadata": scan.metadata_counts.get(topic, 0), "read": scan.counts.get(topic, 0)}
        for topic in set(scan.metadata_counts) | set(scan.counts)
        if scan.metadata_counts.get(topic, 0) != scan.counts.get(topic, 0)}
    gaps = {topic: max_gap(t) for topic, t in scan.receive_s.items()}
    # The publisher's own largest stamp gap: a receive gap this large is the publisher stalling
    # (no CPU), not messages lost between it and the bag.
    stamp_gaps = {topic: max_gap(scan.stamp_s[topic]) for topic in scan.receive_s if topic in scan.stamp_s}
    long_gaps = {topic: gap for topic, gap in gaps.items() if gap is None or gap > GAP_LIMIT_S}
    passed = scan.finalised and scan.metadata_counts is not None and not missing and not mismatched and not long_gaps
    return {"finalised": scan.finalised, "metadata": scan.metadata_counts is not None,
            "messages": int(sum(scan.counts.values())), "counts": dict(sorted(scan.counts.items())),
            "count_mismatches": mismatched, "missing_topics": missing, "max_gap_s": gaps,
            "max_stamp_gap_s": stamp_gaps, "long_gaps": long_gaps, "passed": bool(passed)}
