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
   time (``compute_ms`` of the cue's ``/diagnostics``, 1 Hz), the median per window and the fraction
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
   read back with :func:`~..session.bag.read_raw`, every contract topic present, and no
   receive gap over :data:`GAP_LIMIT_S` in the high-rate topics. Next to each receive gap the
   publisher's largest header-stamp gap is reported: when the two are alike, the publisher
   stalled (starved of CPU) rather than the recording losing messages.

The table (or ``--json``: the figures) ends with a PASS/FAIL line per criterion; the exit
code is 0 when all pass, 1 otherwise (also when the session itself failed), 2 on bad input.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from ..contract import CUE_WRENCH, LEGACY_RATE_PARAMETERS, RECORDED_TYPES
from ..errors import InputError
from ..session.bag import METADATA_FILE
from ..session.bag_check import COMPUTE, DEADLINE_TOPICS, GAP_LIMIT_S, bag_completeness, scan_bag
from ..session.config import (EXIT_BAD_INPUT, NODE_MODULES, NODES, SessionOptions, load_config, node_default,
                              session_parameters)
from ..session.processes import Samples
from ..session.trends import (DRIFT_SIGNIFICANCE, LATE_DRIFT_LIMIT, LATE_FACTOR, MEMORY_GROWTH_LIMIT,
                              RATE_DRIFT_LIMIT, compute_trend, cpu_percent, deadline_trend, memory_growth, windows)

SCRIPT_PERIOD_S = 20.0       # the operator's out-and-back period
SESSION_MARGIN_S = 120.0     # start-up, stop and summary time allowed beyond the duration, ...
SESSION_MARGIN_PER_S = 0.25  # ... plus this much per second of run: the /tf and the summary of a bag grow with it
ORCHESTRATOR = "tov_session"


def session_margin(duration_s: float) -> float:
    """Time allowed a session beyond its ``duration_s`` before it is stopped (s): a 10-minute
    run needs about 100 s after its run phase for the bag's /tf and the summary on a slow machine."""
    return SESSION_MARGIN_S + SESSION_MARGIN_PER_S * duration_s
NODE_EXECUTABLES = {spec.executable: spec.name for spec in NODES}


# -- the run phase -------------------------------------------------------------------------------
def run_phase(samples: Samples) -> tuple[float, float] | None:
    """The span during which every node process was sampled, or None."""
    names = [spec.name for spec in NODES]
    if not all(samples.t.get(name) for name in names):
        return None
    start = max(samples.t[name][0] for name in names)
    end = min(samples.t[name][-1] for name in names)
    return (start, end) if end > start else None


# -- the session -----------------------------------------------------------------------------------
def script_waypoints(goal: Sequence[float], duration_s: float) -> list[float]:
    """``script_waypoints`` of the scripted operator: start, ``goal`` (a master displacement
    x, y, z, qx, qy, qz, qw), start, ... every half :data:`SCRIPT_PERIOD_S`, past ``duration_s``."""
    home = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    values: list[float] = []
    half = SCRIPT_PERIOD_S / 2
    for k in range(int((duration_s + session_margin(duration_s)) / half) + 2):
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
            "--set", f"tov_session.settle_time_s={duration_s + session_margin(duration_s):g}"]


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
        deadline = began + duration_s + session_margin(duration_s)
        try:
            while process.poll() is None:
                now = time.monotonic()
                if now > deadline:
                    process.send_signal(signal.SIGINT)
                    deadline = float("inf")
                samples.take(process.pid, ORCHESTRATOR, NODE_EXECUTABLES, now)
                try:
                    process.wait(timeout=max(0.0, interval_s - (time.monotonic() - now)))
                except subprocess.TimeoutExpired:
                    pass
        except KeyboardInterrupt:
            process.send_signal(signal.SIGINT)
            process.wait(timeout=session_margin(duration_s))
            raise
        stderr.seek(0)
        text = stderr.read().decode(errors="replace").strip()
    return process.returncode, text, samples, time.monotonic() - began


def nominal_rates(bag: Path, topics: Mapping[str, tuple[str, str]] = DEADLINE_TOPICS) -> dict[str, float]:
    """Nominal rate of each of ``topics`` (topic -> (node, rate parameter)): the bag's
    ``session.yaml`` (in a session recorded before the streams had rates of their own, the
    parameter that set the rate then, :data:`~..contract.LEGACY_RATE_PARAMETERS`), else the node
    default."""
    try:
        document = yaml.safe_load((bag / "session.yaml").read_text()) or {}
    except (OSError, yaml.YAMLError):
        document = {}
    rates = {}
    for topic, (node, parameter) in topics.items():
        section = (document.get(node) or {}).get("ros__parameters") or {}
        legacy = LEGACY_RATE_PARAMETERS.get((node, parameter))
        if parameter in section:
            rates[topic] = float(section[parameter])
        elif legacy in section:
            rates[topic] = float(section[legacy])
        else:
            rates[topic] = float(node_default(NODE_MODULES[node], parameter))
    return rates


def analyse_bag(bag: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Criteria 2 and 3 of a session bag: (deadline trends per series, completeness)."""
    if not (bag / METADATA_FILE).exists() and not any(bag.glob("*.mcap")):
        return {}, {"passed": False, "finalised": False, "missing_topics": list(RECORDED_TYPES)}
    scan = scan_bag(bag)
    rates = nominal_rates(bag)
    edges = windows(*scan.span)
    deadlines = {topic: deadline_trend(scan.stamp_s[topic], rates[topic], edges) for topic in DEADLINE_TOPICS}
    d = scan.diagnostics
    deadlines[COMPUTE] = compute_trend(d["t"], d[COMPUTE], d[f"{COMPUTE}_max"], rates[CUE_WRENCH], edges)
    return deadlines, bag_completeness(scan)


def soak(minutes: float, bag: Path, interval_s: float) -> dict[str, Any]:
    """Run the soak and return its figures (module docstring)."""
    from .common import machine_description

    load_before = os.getloadavg()
    code, stderr, samples, wall = run_session(60.0 * minutes, bag, interval_s)
    if code == EXIT_BAD_INPUT:  # tov_session refused its input (e.g. the bag directory): its one line
        raise InputError("tov_session", "",
                         (stderr.splitlines() or ["refused its input"])[-1].removeprefix("tov_session: "))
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
        late = (f"{_number(d['late_fraction_mean'], '.4f'):>10} "
                f"{_number(d['late_fraction_slope_per_min'], '+.5f'):>8} /min "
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
