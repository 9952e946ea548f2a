"""``tov_bench --soak MINUTES``: a real ``tov_session`` run for minutes, watched from outside.

The session: the package's ``session.yaml`` on T2, with the scripted operator (``none``) moving
the master from its start to the displacement of the default goal grasp
(``tov_session.goal_grasp``, the goal operator's target) and back, every :data:`SCRIPT_PERIOD_S`
for the whole run, and the settle stop pushed past the run. The goal operator would reach its
goal within seconds and the session would then end on "settled"; a resting master also leaves
the cue node re-evaluating one grasp, whereas the moving one keeps the warm-started IK, the cue
shaping and the slave's tracking under way, which is what a soak must exercise.

While it runs, every ``interval`` seconds the orchestrator's process tree (``/proc/*/stat``
parent pids) gives each process — ``tov_session`` (orchestrator and recorder) and the four
nodes, named by their executable — its resident set (``VmRSS`` of ``/proc/<pid>/status``) and
CPU time (user + system). After it, three criteria:

1. **memory**: per process, the median RSS of the last tenth of the run against the median of
   its second tenth (minutes 9–10 against 1–2 of a 10-minute soak, after the warm-up); the
   growth must stay within :data:`MEMORY_GROWTH_LIMIT`.
2. **deadlines**: from the bag, in windows of :data:`WINDOW_S` (shorter for runs under a minute,
   :data:`MIN_WINDOWS` at least) after the first tenth, the achieved rate of
   ``/master/cue_wrench``, ``/master/twist`` and ``/slave/joint_states`` (publishers' header
   stamps, against their nominal rate in the bag's ``session.yaml``) and the fraction of late
   periods (a stamp interval over :data:`LATE_FACTOR` nominal periods); for the cue's compute
   time (``compute_ms`` of ``/tov/diagnostics``, 10 Hz), the median per window and the fraction
   of diagnostics windows whose slowest cycle (``compute_ms_max``) overran the cue period.
   A least-squares line through the windows gives each slope (per minute) and its one-sided
   p-value (t-test of the slope against zero, towards "worse", ``n − 2`` degrees of freedom).
   A drift fails when it is both large and real: the fitted change over the run loses more
   than :data:`RATE_DRIFT_LIMIT` of the nominal rate or adds more than
   :data:`LATE_DRIFT_LIMIT` to a late fraction, *and* its p-value is below
   :data:`DRIFT_SIGNIFICANCE`. (Window-to-window scatter on a busy 2-core machine is ±20 % of
   a late fraction, so a trendless run can fit a 0.07 change by chance: the change alone
   would fail it.)
3. **bag**: finalised (``metadata.yaml`` written, MCAP footer present: no
   :class:`~..session.bag.IncompleteBagWarning`), its per-topic message counts equal to those
   read back with :func:`~..session.bag.read_messages`, every contract topic present, and no
   receive gap over :data:`GAP_LIMIT_S` in the high-rate topics. Next to each receive gap the
   publisher's largest header-stamp gap is reported: when the two are alike, the publisher
   stalled (starved of CPU) rather than the recording losing messages.

The table (or ``--json``: the figures) ends with a PASS/FAIL line per criterion; the exit
code is 0 when all pass, 1 otherwise (also when the session itself failed), 2 on bad input.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import yaml
from scipy.stats import t as student_t

from ..errors import InputError
from ..session.bag import METADATA_FILE, TOPIC_TYPES, IncompleteBagWarning, read_messages
from ..session.orchestrator import EXIT_BAD_INPUT, NODES, SessionOptions, cpu_seconds, load_config, session_parameters

MEMORY_GROWTH_LIMIT = 0.10   # relative RSS growth, last tenth against the second tenth
RATE_DRIFT_LIMIT = 0.05      # fitted rate change over the run, fraction of the nominal rate
LATE_DRIFT_LIMIT = 0.05      # fitted change of a late fraction over the run
DRIFT_SIGNIFICANCE = 0.01    # one-sided p-value below which a fitted drift is taken as real
LATE_FACTOR = 1.5            # a period is late when its stamp interval exceeds this many periods
GAP_LIMIT_S = 1.0            # largest receive gap of a high-rate topic in a complete bag
WINDOW_S = 10.0
MIN_WINDOWS = 6
WARMUP_FRACTION = 0.1        # the first tenth of a run is warm-up
SCRIPT_PERIOD_S = 20.0       # the operator's out-and-back period
SESSION_MARGIN_S = 120.0     # start-up, stop and summary time allowed beyond the duration
ORCHESTRATOR = "tov_session"

# Topic -> (node, parameter) of its nominal rate.
DEADLINE_TOPICS: dict[str, tuple[str, str]] = {
    "/master/cue_wrench": ("tov_cue", "rate"),
    "/master/twist": ("haptic_master", "publish_rate"),
    "/slave/joint_states": ("slave_arm", "rate"),
}
COMPUTE = "compute_ms"
GAP_TOPICS = ("/slave/joint_states", "/slave/gripper_pose", "/master/twist", "/master/pose",
              "/operator/wrench", "/master/cue_wrench")


# -- processes -------------------------------------------------------------------------------------
def parent_pids() -> dict[int, int]:
    """``{pid: parent pid}`` of every process, from ``/proc/<pid>/stat``."""
    parents = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    return parents


def descendants(root: int, parents: Mapping[int, int]) -> list[int]:
    """The pids below ``root`` in the process tree (children, their children, ...)."""
    children: dict[int, list[int]] = defaultdict(list)
    for pid, parent in parents.items():
        children[parent].append(pid)
    found, todo = [], list(children[root])
    while todo:
        pid = todo.pop()
        found.append(pid)
        todo.extend(children[pid])
    return sorted(found)


def process_name(pid: int) -> str | None:
    """The node a process runs (its executable among the session's nodes), else None."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    executables = {spec.executable.encode(): spec.name for spec in NODES}
    return next((executables[arg] for arg in argv if arg in executables), None)


def rss_kib(pid: int) -> int | None:
    """Resident set size (KiB) of a live process, ``VmRSS`` of ``/proc/<pid>/status``."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


@dataclass
class Samples:
    """Per process, the sample times (s, monotonic) with RSS (KiB) and CPU time (s)."""

    t: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    rss: dict[str, list[int]] = field(default_factory=lambda: defaultdict(list))
    cpu: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    load: list[tuple[float, float]] = field(default_factory=list)  # (t, 1-minute load average)

    def take(self, root: int, now: float) -> set[str]:
        """Sample ``root`` (as the orchestrator) and its node processes; the names sampled."""
        named = {ORCHESTRATOR: root}
        for pid in descendants(root, parent_pids()):
            name = process_name(pid)
            if name is not None:
                named.setdefault(name, pid)
        sampled = set()
        for name, pid in named.items():
            rss, cpu = rss_kib(pid), cpu_seconds(pid)
            if rss is None or cpu is None:
                continue
            self.t[name].append(now)
            self.rss[name].append(rss)
            self.cpu[name].append(cpu)
            sampled.add(name)
        self.load.append((now, os.getloadavg()[0]))
        return sampled


def run_phase(samples: Samples) -> tuple[float, float] | None:
    """The span during which every node process was sampled, or None."""
    names = [spec.name for spec in NODES]
    if not all(samples.t.get(name) for name in names):
        return None
    start = max(samples.t[name][0] for name in names)
    end = min(samples.t[name][-1] for name in names)
    return (start, end) if end > start else None


# -- criterion 1: memory ---------------------------------------------------------------------------
def memory_growth(t: Sequence[float], rss_kib_values: Sequence[float], start: float, end: float) -> dict[str, Any]:
    """Median RSS of the second tenth of ``[start, end]`` (after warm-up) and of the last tenth;
    ``growth`` = final / baseline − 1, ``passed`` if within :data:`MEMORY_GROWTH_LIMIT`."""
    t, rss = np.asarray(t, dtype=float), np.asarray(rss_kib_values, dtype=float)
    tenth = (end - start) * WARMUP_FRACTION
    baseline = rss[(t >= start + tenth) & (t <= start + 2 * tenth)]
    final = rss[(t >= end - tenth) & (t <= end)]
    if not len(baseline) or not len(final):
        return {"baseline_mib": None, "final_mib": None, "growth": None, "samples": int(len(t)), "passed": False}
    b, f = float(np.median(baseline)) / 1024, float(np.median(final)) / 1024
    growth = f / b - 1.0
    return {"baseline_mib": b, "final_mib": f, "growth": growth, "samples": int(len(t)),
            "passed": bool(growth <= MEMORY_GROWTH_LIMIT)}


def cpu_percent(t: Sequence[float], cpu: Sequence[float], start: float, end: float) -> float | None:
    """CPU use (% of one core) between the first and last sample inside ``[start, end]``."""
    t, cpu = np.asarray(t, dtype=float), np.asarray(cpu, dtype=float)
    inside = (t >= start) & (t <= end)
    if inside.sum() < 2:
        return None
    ti, ci = t[inside], cpu[inside]
    return float(100.0 * (ci[-1] - ci[0]) / (ti[-1] - ti[0]))


# -- criterion 2: deadlines ------------------------------------------------------------------------
def windows(start: float, end: float) -> np.ndarray:
    """Window edges over ``[start, end]`` after warm-up: :data:`WINDOW_S` wide, narrower if
    fewer than :data:`MIN_WINDOWS` fit; a partial last window is dropped."""
    begin = start + WARMUP_FRACTION * (end - start)
    width = min(WINDOW_S, (end - begin) / MIN_WINDOWS)
    if not width > 0:
        return np.zeros(0)
    count = int((end - begin) / width + 1e-9)
    return begin + width * np.arange(count + 1)


def slope_per_minute(t: np.ndarray, y: np.ndarray) -> tuple[float, float] | None:
    """Least-squares slope of ``y`` against ``t`` (s), per minute, and its standard error
    (``inf`` with 2 points, 0 for an exact line); None under 2 finite points."""
    ok = np.isfinite(y)
    if ok.sum() < 2 or np.ptp(t[ok]) == 0:
        return None
    minutes, values = t[ok] / 60.0, y[ok]
    slope, intercept = np.polyfit(minutes, values, 1)
    if ok.sum() == 2:
        return float(slope), math.inf
    residual = values - (slope * minutes + intercept)
    spread = float(np.sum((minutes - minutes.mean()) ** 2))
    return float(slope), math.sqrt(float(residual @ residual) / (ok.sum() - 2) / spread)


def drift_p_value(slope: float, standard_error: float, degrees_of_freedom: int, worse: float) -> float:
    """One-sided p-value of a slope against zero in the ``worse`` direction (+1: rising is worse,
    −1: falling is worse), from Student's t with ``degrees_of_freedom``."""
    if standard_error == 0.0:
        return 0.0 if worse * slope > 0 else 1.0
    return float(student_t.sf(worse * slope / standard_error, degrees_of_freedom))


def deadline_trend(stamps_s: Sequence[float], nominal_hz: float, edges: np.ndarray) -> dict[str, Any]:
    """Per window: achieved rate (messages / width) and late fraction (stamp intervals over
    :data:`LATE_FACTOR` / ``nominal_hz``) of a periodic publisher; their slopes and the verdict."""
    stamps = np.sort(np.asarray(stamps_s, dtype=float))
    intervals, ends = np.diff(stamps), stamps[1:]
    late_limit = LATE_FACTOR / nominal_hz
    rate, late = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        rate.append(float(np.count_nonzero((stamps >= a) & (stamps < b)) / (b - a)))
        inside = (ends >= a) & (ends < b)
        late.append(float(np.mean(intervals[inside] > late_limit)) if inside.any() else 1.0)
    return _trend(edges, {"rate_hz": rate, "late_fraction": late}, nominal_hz)


def compute_trend(stamps_s: Sequence[float], compute_ms: Sequence[float], compute_ms_max: Sequence[float],
                  cue_hz: float, edges: np.ndarray) -> dict[str, Any]:
    """Per window: median ``compute_ms`` and the fraction of diagnostics whose slowest cycle
    overran the cue period; their slopes and the verdict."""
    t = np.asarray(stamps_s, dtype=float)
    median, late = [], []
    period_ms = 1e3 / cue_hz
    for a, b in zip(edges[:-1], edges[1:]):
        inside = (t >= a) & (t < b)
        median.append(float(np.median(np.asarray(compute_ms)[inside])) if inside.any() else float("nan"))
        late.append(float(np.mean(np.asarray(compute_ms_max)[inside] > period_ms)) if inside.any() else 1.0)
    return _trend(edges, {"median_ms": median, "late_fraction": late}, None)


def _trend(edges: np.ndarray, series: dict[str, list[float]], nominal_hz: float | None) -> dict[str, Any]:
    centres = 0.5 * (edges[:-1] + edges[1:])
    span_min = float(edges[-1] - edges[0]) / 60.0 if len(edges) > 1 else 0.0
    result: dict[str, Any] = {"windows": len(centres), "window_s": float(edges[1] - edges[0]) if len(edges) > 1 else 0.0,
                              "first_window_s": float(edges[0]) if len(edges) else None}
    passed = len(centres) >= 2
    limits = {"rate_hz": (-1.0, RATE_DRIFT_LIMIT * (nominal_hz or 0.0)), "late_fraction": (1.0, LATE_DRIFT_LIMIT)}
    for key, values in series.items():
        y = np.asarray(values, dtype=float)
        fit = slope_per_minute(centres, y)
        result[key] = [round(v, 6) if np.isfinite(v) else None for v in values]
        result[f"{key}_mean"] = float(np.nanmean(y)) if np.isfinite(y).any() else None
        result[f"{key}_slope_per_min"] = None if fit is None else fit[0]
        if fit is None:
            passed = False
        elif key in limits:
            worse, limit = limits[key]
            p_value = drift_p_value(*fit, int(np.isfinite(y).sum()) - 2, worse)
            result[f"{key}_slope_p"] = p_value
            passed &= not (worse * fit[0] * span_min > limit and p_value < DRIFT_SIGNIFICANCE)
    if nominal_hz is not None:
        result["nominal_hz"] = nominal_hz
    result["passed"] = bool(passed)
    return result


# -- criterion 3: the bag --------------------------------------------------------------------------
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
    counts: dict[str, int] = defaultdict(int)
    receive: dict[str, list[int]] = {topic: [] for topic in GAP_TOPICS}
    stamps: dict[str, list[float]] = {topic: [] for topic in GAP_TOPICS}
    diagnostics: dict[str, list[float]] = {"t": [], COMPUTE: [], f"{COMPUTE}_max": []}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IncompleteBagWarning)
        for topic, t_ns, message in read_messages(bag):
            counts[topic] += 1
            if topic in receive:
                receive[topic].append(t_ns)
            if topic in stamps:
                stamps[topic].append(message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec)
            elif topic == "/tov/diagnostics" and message.status:
                values = {kv.key: kv.value for kv in message.status[0].values}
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


def bag_completeness(scan: BagScan, topics: Iterable[str] = tuple(TOPIC_TYPES)) -> dict[str, Any]:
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


# -- the session -----------------------------------------------------------------------------------
def script_waypoints(goal: Sequence[float], duration_s: float) -> list[float]:
    """``script_waypoints`` of the scripted operator: start, ``goal`` (a master displacement
    x, y, z, qx, qy, qz, qw), start, ... every half :data:`SCRIPT_PERIOD_S`, past ``duration_s``."""
    home = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    values: list[float] = []
    half = SCRIPT_PERIOD_S / 2
    for k in range(int((duration_s + SESSION_MARGIN_S) / half) + 2):
        values += [k * half, *(home if k % 2 == 0 else list(goal))]
    return values


def session_command(duration_s: float, bag: Path) -> list[str]:
    """``tov_session`` (this interpreter, this code) for the soak (module docstring)."""
    from ..resources import config_file

    config = config_file("session.yaml")
    parameters, _, _ = session_parameters(load_config(config), SessionOptions(operator="goal"), str(config))
    goal = parameters["haptic_master"]["ros__parameters"]["operator_goal"]
    script = "[" + ", ".join(f"{v:.9f}" for v in script_waypoints(goal, duration_s)) + "]"
    return [sys.executable, "-m", "tov_shared_control.session.cli", "--trajectory", "t2", "--operator", "none",
            "--duration", f"{duration_s:g}", "--bag", str(bag), "--quiet", "--no-plot",
            "--set", f"haptic_master.script_waypoints={script}",
            "--set", f"tov_session.settle_time_s={duration_s + SESSION_MARGIN_S:g}"]


def source_environment() -> dict[str, str]:
    import tov_shared_control

    root = str(Path(tov_shared_control.__file__).resolve().parent.parent)
    return {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}


def run_session(duration_s: float, bag: Path, interval_s: float) -> tuple[int, str, Samples, float]:
    """Run the session, sampling its processes; (exit code, its stderr, samples, wall time)."""
    samples = Samples()
    began = time.monotonic()
    with tempfile.TemporaryFile() as stderr:
        process = subprocess.Popen(session_command(duration_s, bag), env=source_environment(),
                                   stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=stderr)
        deadline = began + duration_s + SESSION_MARGIN_S
        try:
            while process.poll() is None:
                now = time.monotonic()
                if now > deadline:
                    process.send_signal(signal.SIGINT)
                    deadline = float("inf")
                samples.take(process.pid, now)
                try:
                    process.wait(timeout=max(0.0, interval_s - (time.monotonic() - now)))
                except subprocess.TimeoutExpired:
                    pass
        except KeyboardInterrupt:
            process.send_signal(signal.SIGINT)
            process.wait(timeout=SESSION_MARGIN_S)
            raise
        stderr.seek(0)
        text = stderr.read().decode(errors="replace").strip()
    return process.returncode, text, samples, time.monotonic() - began


def nominal_rates(bag: Path, topics: Mapping[str, tuple[str, str]] = DEADLINE_TOPICS) -> dict[str, float]:
    """Nominal rate of each of ``topics`` (topic -> (node, rate parameter)): the bag's
    ``session.yaml``, else the node default."""
    import importlib

    try:
        document = yaml.safe_load((bag / "session.yaml").read_text()) or {}
    except (OSError, yaml.YAMLError):
        document = {}
    modules = {spec.name: spec.module for spec in NODES}
    rates = {}
    for topic, (node, parameter) in topics.items():
        section = (document.get(node) or {}).get("ros__parameters") or {}
        if parameter not in section:
            specs = importlib.import_module(f"tov_shared_control.nodes.{modules[node]}").SPECS
            section = {parameter: next(spec.default for spec in specs if spec.name == parameter)}
        rates[topic] = float(section[parameter])
    return rates


def analyse_bag(bag: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Criteria 2 and 3 of a session bag: (deadline trends per series, completeness)."""
    if not (bag / METADATA_FILE).exists() and not any(bag.glob("*.mcap")):
        return {}, {"passed": False, "finalised": False, "missing_topics": list(TOPIC_TYPES)}
    scan = scan_bag(bag)
    rates = nominal_rates(bag)
    edges = windows(*scan.span)
    deadlines = {topic: deadline_trend(scan.stamp_s[topic], rates[topic], edges) for topic in DEADLINE_TOPICS}
    d = scan.diagnostics
    deadlines[COMPUTE] = compute_trend(d["t"], d[COMPUTE], d[f"{COMPUTE}_max"], rates["/master/cue_wrench"], edges)
    return deadlines, bag_completeness(scan)


def soak(minutes: float, bag: Path, interval_s: float) -> dict[str, Any]:
    """Run the soak and return its figures (module docstring)."""
    from .common import machine_description

    load_before = os.getloadavg()
    code, stderr, samples, wall = run_session(60.0 * minutes, bag, interval_s)
    if code == EXIT_BAD_INPUT:  # tov_session refused its input (e.g. the bag directory): its one line
        raise InputError("tov_session", "", (stderr.splitlines() or ["refused its input"])[-1].removeprefix("tov_session: "))
    phase = run_phase(samples)
    start, end = phase if phase is not None else (0.0, 0.0)
    processes = {}
    for name in [ORCHESTRATOR, *(spec.name for spec in NODES)]:
        entry = memory_growth(samples.t.get(name, []), samples.rss.get(name, []), start, end)
        entry["cpu_percent"] = cpu_percent(samples.t.get(name, []), samples.cpu.get(name, []), start, end)
        t, rss = np.asarray(samples.t.get(name, [])), np.asarray(samples.rss.get(name, []), dtype=float)
        during = rss[(t >= start) & (t <= end)]
        entry["peak_mib"] = float(during.max()) / 1024 if len(during) else None
        entry["peak_total_mib"] = float(rss.max()) / 1024 if len(rss) else None  # with start-up and summary
        processes[name] = entry
    load = [value for t, value in samples.load if start <= t <= end]
    figures: dict[str, Any] = {
        "machine": machine_description(), "minutes": minutes, "bag": str(bag),
        "session": {"exit_code": code, "wall_s": round(wall, 1), "run_phase_s": round(end - start, 1),
                    "stderr_tail": stderr.splitlines()[-5:], "sample_interval_s": interval_s},
        "load_average_1min": {"before": load_before[0], "mean": float(np.mean(load)) if load else None,
                              "max": float(np.max(load)) if load else None},
        "memory": processes,
    }
    figures["deadlines"], figures["bag_check"] = analyse_bag(bag)
    figures["criteria"] = {
        "session": code == 0,
        "memory": phase is not None and all(p["passed"] for p in processes.values()),
        "deadlines": bool(figures["deadlines"]) and all(d["passed"] for d in figures["deadlines"].values()),
        "bag": figures["bag_check"]["passed"],
    }
    figures["passed"] = all(figures["criteria"].values())
    return figures


# -- report ----------------------------------------------------------------------------------------
def _number(value: float | None, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


def table(figures: dict[str, Any]) -> str:
    """The figures as a plain-text table with a PASS/FAIL line per criterion."""
    m, s, load = figures["machine"], figures["session"], figures["load_average_1min"]
    lines = [f"tov_bench --soak {figures['minutes']:g}: tov_session, T2, scripted operator (out and back "
             f"every {SCRIPT_PERIOD_S:g} s); {m['cpu']}, {m['cores']} cores, Python {m['python']}",
             f"session exit code {s['exit_code']}, run phase {s['run_phase_s']:.0f} s, wall {s['wall_s']:.0f} s; "
             f"load average (1 min) before {load['before']:.2f}, during {_number(load['mean'], '.2f')} mean / "
             f"{_number(load['max'], '.2f')} max",
             "",
             "RSS: median of the second tenth of the run (after warm-up), of the last tenth, largest sample; "
             "CPU: % of one core over the run",
             f"{'process':<15} {'RSS 2nd 10th':>12} {'RSS last':>10} {'growth':>8} {'peak':>9} {'CPU':>7}"]
    for name, p in figures["memory"].items():
        growth = "n/a" if p["growth"] is None else f"{100 * p['growth']:+.1f}%"
        lines.append(f"{name:<15} {_number(p['baseline_mib'], '9.1f')} MiB {_number(p['final_mib'], '6.1f')} MiB "
                     f"{growth:>8} {_number(p['peak_mib'], '5.1f')} MiB {_number(p['cpu_percent'], '6.1f')}%")
    lines += ["", f"{'deadlines':<20} {'nominal':>8} {'rate mean':>10} {'slope':>12} {'p':>6} {'late mean':>10} "
                  f"{'late slope':>12} {'p':>6}"]
    for topic, d in figures["deadlines"].items():
        late = (f"{_number(d['late_fraction_mean'], '.4f'):>10} {_number(d['late_fraction_slope_per_min'], '+.5f'):>8} /min "
                f"{_number(d.get('late_fraction_slope_p'), '.3f'):>6}")
        if topic == COMPUTE:
            lines.append(f"{'cue compute_ms':<20} {'':>8} {_number(d['median_ms_mean'], '7.3f'):>7} ms "
                         f"{_number(d['median_ms_slope_per_min'], '+.4f'):>7} ms/min {'':>6} {late}")
        else:
            lines.append(f"{topic:<20} {d['nominal_hz']:>5.0f} Hz {_number(d['rate_hz_mean'], '7.1f'):>7} Hz "
                         f"{_number(d['rate_hz_slope_per_min'], '+.3f'):>7} Hz/min "
                         f"{_number(d.get('rate_hz_slope_p'), '.3f'):>6} {late}")
    any_trend = next(iter(figures["deadlines"].values()), None)
    if any_trend is not None:
        lines.append(f"({any_trend['windows']} windows of {any_trend['window_s']:.0f} s after the first tenth; "
                     f"late = stamp interval > {LATE_FACTOR:g} periods; cue late = slowest cycle of a 0.1 s "
                     f"diagnostics window > the cue period)")
    b = figures["bag_check"]
    lines.append("")
    if "counts" in b:
        gaps = {topic: gap for topic, gap in b["max_gap_s"].items()}
        lines.append(f"bag: {b['messages']} messages, finalised {b['finalised']}, metadata counts = read-back "
                     f"counts: {not b['count_mismatches']}, missing topics: {b['missing_topics'] or 'none'}")
        stamp_gaps = b.get("max_stamp_gap_s", {})
        lines.append("largest receive gap (publisher's stamp gap): " + ", ".join(
            f"{t} {_number(g, '.3f')} ({_number(stamp_gaps.get(t), '.3f')}) s" for t, g in gaps.items()))
    else:
        lines.append("bag: none written")
    c = figures["criteria"]
    verdict = {True: "PASS", False: "FAIL"}
    lines += ["",
              f"{verdict[c['session']]}  session ran to its duration (exit code 0)",
              f"{verdict[c['memory']]}  memory: every process grew ≤ {100 * MEMORY_GROWTH_LIMIT:.0f} % "
              "(median of the last tenth against the second tenth)",
              f"{verdict[c['deadlines']]}  deadlines: no trend (fitted rate loss ≤ {100 * RATE_DRIFT_LIMIT:.0f} % of "
              f"nominal, late fraction rise ≤ {LATE_DRIFT_LIMIT:g} over the run, unless p ≥ {DRIFT_SIGNIFICANCE:g})",
              f"{verdict[c['bag']]}  bag complete (finalised, counts match, every topic, no gap > {GAP_LIMIT_S:g} s)"]
    return "\n".join(lines)


def main(minutes: float, bag: Path | None, interval_s: float, as_json: bool) -> int:
    """The ``--soak`` mode of ``tov_bench``: 0 all criteria pass, 1 otherwise."""
    if bag is None:
        bag = Path("bags") / time.strftime("soak_%Y%m%d_%H%M%S", time.gmtime())
    figures = soak(minutes, bag, interval_s)
    if as_json:
        print(json.dumps(figures, indent=2, allow_nan=False, default=float))
    else:
        print(table(figures))
    return 0 if figures["passed"] else 1
