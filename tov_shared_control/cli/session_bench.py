"""``tov_bench --session [--duration S] [--load N] [--foxglove] [--json]``: rates, latencies and CPU of a session.

The session: ``tov_session`` on T2 with the passive operator and the cue on (the package's
``session.yaml``), for ``duration`` seconds after start-up, the settle stop pushed past the run.
With ``--load N``, N busy processes (one endless Python loop each) run beside it from before its
start-up to after its stop: the goal is that the rates hold with one per core (``--load 2`` here).

Figures, over the run phase (``logs/run.json``: from the release of the operator to the stop)
after its first :data:`WARMUP_S`:

- per topic: the achieved rate (header stamps inside the window / window length) against the
  nominal rate of its node's parameter (the bag's ``session.yaml``), and the latency
  ``receive − header.stamp`` (ms: p50, p99, max), the receive time being the middleware's
  reception at the recorder (one machine, one system clock). Under the stamp rule
  (docs/design.md §7) the cue's own latency
  is the gripper-pose-to-cue latency; ``cue_latency`` also gives the split of
  :func:`..session.analysis.cue_latency` (the newest gripper pose stamped no later than the cue);
- CPU per process (% of one core, utime + stime over the run phase, measured by ``tov_session``)
  and the total, with the load average before and after;
- lost motion: the velocity coupling (eq. 23) moves the gripper by ``Λ·rRm·Δp_m`` when the
  master moves by ``Δp_m``; the difference to the gripper's recorded displacement over the run
  phase, ``|Λ rRm Δp_m − Δp_g|`` (mm), is the motion the slave missed (halted on a stale
  command, a stall longer than ``command_timeout``), with the master's displacement and path
  length beside it.
  The slave's own limits (joint limits, singularity slow-down) also count here;
- real-time scheduling granted to each process (read from ``/proc`` by ``tov_session``).

With ``--foxglove`` the session runs twice in the same invocation, on the same machine: as
above, then with ``--foxglove`` and a viewer in this process (:class:`.foxglove_client.FoxgloveClient`,
as the app connects) that subscribes to every channel, stays :data:`VIEW_S`, leaves for
:data:`AWAY_S` and comes back, until the session ends; both sets of figures are reported, with
the messages the viewer received and this process's own CPU (the viewer's: a Foxglove app on the
same machine costs at least that).

Rates and CPU of a whole session depend on everything else the machine runs: the load average
is part of the figures.
"""
from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..contract import (CUE_WRENCH, GRIPPER_POSE, JOINT_STATES, MASTER_POSE, MASTER_TWIST, OBJECT_POSE, OPERATOR_WRENCH,
                        RATE_PARAMETERS)
from ..nodes.conversions import time_to_nanoseconds
from ..errors import InputError
from ..geometry.lie import quaternion_to_matrix
from ..session.bag import read_messages
from .soak import nominal_rates, session_margin, source_environment

WARMUP_S = 2.0
BUSY_LOOP = "while True:\n    pass\n"
VIEW_S = 4.0  # the viewer stays subscribed this long, ...
AWAY_S = 1.0  # ... then is away this long

# Topic -> (node, parameter) of its nominal rate.
RATE_TOPICS: dict[str, tuple[str, str]] = {
    topic: RATE_PARAMETERS[topic]
    for topic in (MASTER_POSE, MASTER_TWIST, OPERATOR_WRENCH, JOINT_STATES, GRIPPER_POSE, CUE_WRENCH, OBJECT_POSE)}


def session_command(duration_s: float, bag: Path, foxglove_port: int | None = None) -> list[str]:
    """``tov_session`` (this interpreter, this code): passive operator on T2, cue on; served live
    on ``foxglove_port`` if given."""
    live = [] if foxglove_port is None else ["--foxglove", "--foxglove-port", str(foxglove_port)]
    return [sys.executable, "-m", "tov_shared_control.session.cli", "--trajectory", "t2", "--operator", "passive",
            "--guidance", "on", "--duration", f"{duration_s:g}", "--bag", str(bag), "--quiet", "--no-plot",
            "--set", f"tov_session.settle_time_s={duration_s + session_margin(duration_s):g}", *live]


def run_session(duration_s: float, bag: Path, load: int, foxglove_port: int | None = None
                ) -> tuple[int, str, dict[str, float], dict[str, Any] | None]:
    """Run the session beside ``load`` busy processes, and a viewer if it is served on
    ``foxglove_port``: (exit code, stderr tail, load averages, the viewer's figures or None)."""
    busy = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP], stdin=subprocess.DEVNULL) for _ in range(load)]
    load_before = os.getloadavg()[0]
    viewer = None
    try:
        session = subprocess.Popen(session_command(duration_s, bag, foxglove_port), env=source_environment(),
                                   stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                   text=True)
        try:
            if foxglove_port is not None:
                viewer = asyncio.run(_view(f"ws://127.0.0.1:{foxglove_port}", session))
            _, stderr = session.communicate(timeout=duration_s + session_margin(duration_s))
        finally:
            if session.poll() is None:
                session.kill()
                session.communicate()
    finally:
        load_after = os.getloadavg()[0]
        for process in busy:
            process.kill()
            process.wait()
    return session.returncode, "\n".join(stderr.strip().splitlines()[-5:]), {"before": load_before,
                                                                           "end": load_after}, viewer


async def _view(url: str, session: subprocess.Popen) -> dict[str, Any]:
    """A viewer of ``url`` while ``session`` runs: subscribes to every channel for :data:`VIEW_S`,
    leaves for :data:`AWAY_S`, comes back; what it received and the CPU it took."""
    from .foxglove_client import FoxgloveClient

    visits, received = 0, 0
    cpu_start, wall_start = time.process_time(), time.monotonic()
    while session.poll() is None:
        try:
            async with FoxgloveClient(url) as client:
                await client.wait_for(lambda: client.info is not None, VIEW_S)
                await asyncio.sleep(0.2)  # the channels advertised so far (the nodes come up in stages)
                await client.subscribe(sorted(client.channels))
                await asyncio.sleep(VIEW_S)
                visits += 1
                received += sum(len(messages) for messages in client.messages.values())
        except (OSError, TimeoutError):  # not serving yet, or no longer
            pass
        await asyncio.sleep(AWAY_S)
    wall = time.monotonic() - wall_start
    return {"visits": visits, "messages": received, "messages_per_s": received / wall,
            "cpu_percent_of_one_core": 100.0 * (time.process_time() - cpu_start) / wall}


def percentiles(values_ms: np.ndarray) -> dict[str, float | None]:
    if not len(values_ms):
        return {"p50": None, "p99": None, "max": None}
    return {"p50": float(np.percentile(values_ms, 50)), "p99": float(np.percentile(values_ms, 99)),
            "max": float(values_ms.max())}


def _position(message) -> np.ndarray:
    p = message.pose.position
    return np.array([p.x, p.y, p.z])


def _coupling(bag: Path) -> tuple[float, np.ndarray]:
    """``(λ_v, rRm)`` of the slave in the bag's ``session.yaml`` (node defaults where absent)."""
    from ..nodes.slave_arm import SPECS

    defaults = {spec.name: spec.default for spec in SPECS}
    try:
        section = (yaml.safe_load((bag / "session.yaml").read_text()) or {}).get("slave_arm", {})
        values = {**defaults, **(section.get("ros__parameters") or {})}
    except (OSError, yaml.YAMLError, AttributeError):
        values = defaults
    return float(values["linear_scale"]), quaternion_to_matrix(np.asarray(values["master_base_rotation"], float))


def analyse(bag: Path) -> dict[str, Any]:
    """The figures of a bag recorded by :func:`run_session` (module docstring)."""
    from ..session.analysis import cue_latency, load_session

    run = json.loads((bag / "logs" / "run.json").read_text())
    start_ns, end_ns = run["run_started_ns"] + int(WARMUP_S * 1e9), run["run_ended_ns"]
    if end_ns <= start_ns:
        raise RuntimeError(f"the run phase of {bag} is shorter than the warm-up ({WARMUP_S:g} s)")
    stamps: dict[str, list[int]] = {topic: [] for topic in RATE_TOPICS}
    receipts: dict[str, list[int]] = {topic: [] for topic in RATE_TOPICS}
    positions: dict[str, list[np.ndarray]] = {MASTER_POSE: [], GRIPPER_POSE: []}
    for topic, t_ns, message in read_messages(bag, tuple(RATE_TOPICS)):
        stamp = time_to_nanoseconds(message.header.stamp)
        if not start_ns <= stamp <= end_ns:
            continue
        stamps[topic].append(stamp)
        receipts[topic].append(t_ns)
        if topic in positions:
            positions[topic].append(_position(message))
    window_s = (end_ns - start_ns) / 1e9
    nominal = nominal_rates(bag, RATE_TOPICS)
    topics = {}
    for topic in RATE_TOPICS:
        latency = (np.asarray(receipts[topic], dtype=np.int64) - np.asarray(stamps[topic], dtype=np.int64)) / 1e6
        rate = len(stamps[topic]) / window_s
        topics[topic] = {"nominal_hz": nominal[topic], "rate_hz": rate, "rate_fraction": rate / nominal[topic],
                         "count": len(stamps[topic]), "latency_ms": percentiles(latency)}
    scale, rotation = _coupling(bag)
    master, gripper = positions[MASTER_POSE], positions[GRIPPER_POSE]
    lost = None
    if len(master) >= 2 and len(gripper) >= 2:
        expected = scale * rotation @ (master[-1] - master[0])
        moved = gripper[-1] - gripper[0]
        lost = {"lost_mm": 1e3 * float(np.linalg.norm(expected - moved)),
                "gripper_expected_mm": 1e3 * float(np.linalg.norm(expected)),
                "gripper_moved_mm": 1e3 * float(np.linalg.norm(moved)),
                "master_path_mm": 1e3 * float(np.sum(np.linalg.norm(np.diff(master, axis=0), axis=1)))}
    return {"window_s": window_s, "topics": topics, "cue_latency": cue_latency(load_session(bag)),
            "cpu_percent_of_one_core": run["cpu_percent_of_one_core"], "cpu_total": run["cpu_total"],
            "realtime": run["realtime"], "lost_motion": lost}


def bench(duration_s: float, load: int, bag: Path | None, foxglove_port: int | None = None) -> dict[str, Any]:
    """Run the session (served live on ``foxglove_port``, with a viewer, if given) and return its figures."""
    from .common import machine_description

    with tempfile.TemporaryDirectory() as scratch:
        bag = bag if bag is not None else Path(scratch) / "session"
        code, stderr, load_average, viewer = run_session(duration_s, bag, load, foxglove_port)
        if code != 0:
            raise RuntimeError(f"tov_session exited with code {code}: {stderr}")
        figures = analyse(bag)
    return {"machine": machine_description(), "duration_s": duration_s, "busy_processes": load,
            "load_average_1min": load_average, "foxglove_viewer": viewer, **figures}


def free_port() -> int:
    """A TCP port of this machine that nothing listens on now."""
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _number(value: float | None, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


def table(figures: dict[str, Any]) -> str:
    m, load = figures["machine"], figures["load_average_1min"]
    viewer = figures.get("foxglove_viewer")
    served = "" if viewer is None else ", served live to a Foxglove viewer"
    lines = [f"tov_bench --session: passive T2 session{served}, {figures['duration_s']:g} s, "
             f"{figures['busy_processes']} busy processes beside it; {m['cpu']}, {m['cores']} cores, Python "
             f"{m['python']}; load average (1 min) {load['before']:.2f} before, {load['end']:.2f} at the end",
             f"window: {figures['window_s']:.1f} s of the run phase after {WARMUP_S:g} s; latency = reception at the "
             "recorder − header.stamp",
             f"{'topic':<21} {'nominal':>8} {'rate':>8} {'of nominal':>10} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8}"]
    for topic, t in figures["topics"].items():
        latency = t["latency_ms"]
        lines.append(f"{topic:<21} {t['nominal_hz']:>5.0f} Hz {t['rate_hz']:>5.0f} Hz "
                     f"{100 * t['rate_fraction']:>9.1f}% "
                     f"{_number(latency['p50'], '8.2f')} {_number(latency['p99'], '8.2f')} "
                     f"{_number(latency['max'], '8.2f')}")
    cue = figures["cue_latency"]
    if cue.get("count"):
        lines.append("cue from its newest gripper pose (ms, p50 / p99 / max): " + "; ".join(
            f"{part} {cue[part]['p50']:.2f} / {cue[part]['p99']:.2f} / {cue[part]['max']:.2f}"
            for part in ("cycle", "transport", "end_to_end")))
    cpu = figures["cpu_percent_of_one_core"]
    lines.append(f"CPU (% of one core): total {figures['cpu_total']:.0f}; "
                 + ", ".join(f"{name} {value:.0f}" for name, value in cpu.items()))
    lost = figures["lost_motion"]
    if lost is not None:
        lines.append(f"lost motion: {lost['lost_mm']:.2f} mm (gripper moved {lost['gripper_moved_mm']:.1f} mm of "
                     f"{lost['gripper_expected_mm']:.1f} mm commanded; master path {lost['master_path_mm']:.1f} mm)")
    lines.append("real-time scheduling: " + ", ".join(
        f"{name} {'not granted' if grant == 'none' else grant}" for name, grant in figures["realtime"].items()))
    if viewer is not None:
        lines.append(f"viewer: {viewer['visits']} visits (subscribed to every channel {VIEW_S:g} s, away "
                     f"{AWAY_S:g} s), {viewer['messages']} messages ({viewer['messages_per_s']:.0f}/s); its own CPU "
                     f"{viewer['cpu_percent_of_one_core']:.0f} % of one core")
    return "\n".join(lines)


def main(duration_s: float, load: int, bag: Path | None, as_json: bool, foxglove: bool = False) -> int:
    """The ``--session`` mode of ``tov_bench``."""
    if not 0 < duration_s <= 3600:
        raise InputError("--duration", "", f"expected seconds in (0, 3600], got {duration_s:g}")
    if not 0 <= load <= 64:
        raise InputError("--load", "", f"expected a number of busy processes in [0, 64], got {load}")
    if duration_s <= WARMUP_S:
        raise InputError("--duration", "", f"must exceed the warm-up of {WARMUP_S:g} s, got {duration_s:g}")
    if not foxglove:
        figures = bench(duration_s, load, bag)
        print(json.dumps(figures, indent=2, allow_nan=False, default=float) if as_json else table(figures))
        return 0
    if bag is not None:
        raise InputError("--bag", "", "not with --foxglove (two sessions run)")
    runs = {"without": bench(duration_s, load, None), "with_foxglove": bench(duration_s, load, None, free_port())}
    print(json.dumps(runs, indent=2, allow_nan=False, default=float) if as_json
          else "\n\n".join(table(figures) for figures in runs.values()))
    return 0
