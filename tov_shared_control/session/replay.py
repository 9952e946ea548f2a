"""``tov_replay``: republish a recorded session, or analyse it.

    tov_replay BAG [--rate R] [--topics T [T ...]] [--keep-stamps | --clock]
    tov_replay BAG --foxglove [--foxglove-port P] [--rate R] [--topics T [T ...]]
    tov_replay BAG --rerun-cue [--param NAME=VALUE ...] --out NEWBAG
    tov_replay BAG --analyze [--out DIR] [--robot NAME|URDF] [--max-points N]

Republishing (:mod:`.playback`) sends every recorded message on its topic at the recorded timing (scaled by
``--rate``), in this process's ``ROS_DOMAIN_ID``, with the QoS the publishers offered
(``/object/path`` latched: reliable + transient-local), so the cue node or any subscriber
can be run again against a recorded session. Header stamps are shifted by the replay's
start offset (so staleness checks see fresh inputs) unless ``--keep-stamps``. ``--clock``
also publishes ``/clock`` from the recorded times (stamps kept), for nodes run with
``use_sim_time:=true``, as ``ros2 bag play --clock`` does.

``--foxglove`` serves the bag to the Foxglove app instead, at its recorded pace (scaled by
``--rate``), over the same WebSocket server and channels as a live session (``tov_session
--foxglove``, :mod:`.live`; the bag's own ``/tf``), so the same layout works on it.

``--rerun-cue`` re-runs the cue on the recorded human motion with other parameters
(:mod:`.rerun`): a ``tov_cue`` node stepped through the recorded inputs in their recorded
order on the bag's time, its outputs into NEWBAG, and the comparison with the recorded outputs
printed (and saved as ``NEWBAG/comparison.json``). It does not depend on this machine's timing.

``--analyze`` recomputes H along the recorded grasp trajectory with the core library
(:mod:`.analysis`), compares it with the recorded ``/tov/cost`` (max and median difference),
prints the session summary and the topic rates, and writes ``DIR/<bag>_cost.png`` (H and the
joint velocity integral over time, as the paper's Fig. 5) and ``DIR/<bag>_gripper_path.png``
(3D and projections) and ``DIR/<bag>_analysis.json`` (summary, differences, rates). DIR defaults to the bag's
parent directory.

A bag whose writer was killed is read up to its last complete chunk (with a warning).
Exit codes: 0 done (or stopped by SIGINT/SIGTERM), 2 bad input (no such bag, no messages, a
malformed ``--param`` or one the cue node refuses, a port in use).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import warnings
from pathlib import Path

from ..contract import CLOCK
from .bag import IncompleteBagWarning
from .live import DEFAULT_HOST, DEFAULT_PORT, ServeError
from .playback import replay, serve
from .rerun import format_comparison, rerun_cue

PROGRAM = "tov_replay"
EXIT_OK = 0
EXIT_BAD_INPUT = 2


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROGRAM, description="Republish or analyse a recorded session bag.")
    p.add_argument("bag", type=Path, help="bag directory (rosbag2, MCAP storage)")
    p.add_argument("--rate", type=float, default=1.0, help="replay speed factor (default 1)")
    p.add_argument("--topics", nargs="+", default=None, help="republish only these topics")
    p.add_argument("--keep-stamps", action="store_true", help="do not shift header stamps to the replay time")
    p.add_argument("--clock", action="store_true",
                   help=f"publish {CLOCK} from the recorded times (stamps kept), for nodes with use_sim_time")
    p.add_argument("--foxglove", action="store_true", help="serve the bag to the Foxglove app instead of ROS")
    p.add_argument("--foxglove-port", type=int, default=DEFAULT_PORT,
                   help=f"--foxglove: the WebSocket port (default {DEFAULT_PORT})")
    p.add_argument("--rerun-cue", action="store_true",
                   help="re-run the cue on the recorded inputs in their recorded order, record its outputs into "
                        "--out NEWBAG and compare them with the recorded ones")
    p.add_argument("--param", nargs="+", action="extend", default=[], metavar="NAME=VALUE",
                   help="--rerun-cue: a tov_cue parameter that differs from the recorded run (YAML value)")
    p.add_argument("--analyze", action="store_true", help="recompute H, compare, summarise and plot instead")
    p.add_argument("--out", type=Path, default=None,
                   help="--analyze: where the PNGs go (default: beside the bag); --rerun-cue: the new bag")
    p.add_argument("--robot", default=None, help="robot for --analyze: packaged name or URDF (default: the session's)")
    p.add_argument("--max-points", type=int, default=2000, help="--analyze: at most this many H recomputations")
    return p


# -- analysis -----------------------------------------------------------------------------------------
def _session_robot(bag: Path) -> str:
    """The cue node's ``urdf`` parameter from the bag's ``session.yaml``, else the default."""
    import yaml

    from ..resources import DEFAULT_URDF

    try:
        parameters = yaml.safe_load((bag / "session.yaml").read_text())
        return str(parameters["tov_cue"]["ros__parameters"].get("urdf", DEFAULT_URDF))
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return DEFAULT_URDF


def analyze(bag: Path, out: Path | None = None, robot_name: str | None = None, max_points: int = 2000) -> dict:
    """Recompute, compare, summarise and plot one bag; returns the report (also printed)."""
    from .analysis import (cue_latency, format_summary, load_robot, load_session, recompute_cost, session_summary,
                           topic_rates)
    from .bag import read_summary
    from .plots import plot_cost_history, plot_gripper_path

    data = load_session(bag)
    if data.start_ns == 0:
        raise ValueError(f"{bag}: the bag holds no message of the analysed topics")
    robot = load_robot(robot_name or _session_robot(bag))
    recomputed = recompute_cost(data, robot, max_points=max_points)
    try:
        recorded = read_summary(bag)
        context = {k: recorded[k] for k in ("trajectory", "operator", "guidance", "exit_code", "failed_node",
                                            "end_reason")}
    except (FileNotFoundError, ValueError):
        recorded = {}
        context = {"trajectory": "?", "operator": "?", "guidance": "?", "exit_code": 0, "failed_node": None}
    summary = session_summary(data, robot, bag=str(bag), **context)
    # the run phase is known only to the session that recorded the bag
    summary.update({key: recorded[key] for key in ("released_s", "ended_s") if key in recorded})
    out = out or bag.parent
    cost_png = plot_cost_history(data, recomputed, out / f"{bag.name}_cost.png")
    path_png = plot_gripper_path(data, out / f"{bag.name}_gripper_path.png")
    difference = recomputed.difference()
    print(format_summary(summary))
    print(f"H recomputed at {difference['compared']} of {len(data.cost_t)} recorded /tov/cost samples: "
          + ("no comparable sample" if difference["max_abs"] is None else
             f"|ΔH| max {difference['max_abs']:.3g} median {difference['median_abs']:.3g} "
             f"(relative max {difference['max_rel']:.3g} median {difference['median_rel']:.3g})"))
    rates = topic_rates(data)
    print("rates (Hz): " + ", ".join(f"{t} {r:.1f}" for t, r in rates.items()))
    latency = cue_latency(data)
    if latency["count"]:
        print("cue latency pose -> wrench (ms, p50/p99): " + ", ".join(
            f"{name} {latency[name]['p50']:.2f}/{latency[name]['p99']:.2f}"
            for name in ("cycle", "transport", "end_to_end")))
    print(f"plots: {cost_png}, {path_png}")
    return {"summary": summary, "difference": difference, "rates": rates, "latency_ms": latency,
            "plots": [str(cost_png), str(path_png)]}


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("once", IncompleteBagWarning)
        warnings.showwarning = lambda message, *_, **__: print(f"{PROGRAM}: warning: {message}", file=sys.stderr)
        try:
            if args.analyze:
                report = analyze(args.bag, args.out, args.robot, args.max_points)
                report_file = (args.out or args.bag.parent) / f"{args.bag.name}_analysis.json"
                report_file.write_text(json.dumps(report, indent=2) + "\n")
                print(f"report: {report_file}")
                return EXIT_OK
            stop = threading.Event()
            for number in (signal.SIGINT, signal.SIGTERM):
                signal.signal(number, lambda *_: stop.set())
            if args.rerun_cue:
                if args.out is None:
                    raise ValueError("--rerun-cue: give the new bag with --out NEWBAG")
                result = rerun_cue(args.bag, args.out, args.param, stop)
                print(f"{PROGRAM}: {result.cycles} cue cycles re-run; outputs in {result.bag}")
                print(format_comparison(result.comparison))
                return EXIT_OK
            if args.param:
                raise ValueError("--param: only with --rerun-cue")
            if args.foxglove:
                try:
                    sent = serve(args.bag, args.foxglove_port, args.rate, args.topics, stop, lambda port: print(
                        f"{PROGRAM}: serving {args.bag} on ws://{DEFAULT_HOST}:{port} (Foxglove)", flush=True))
                except ServeError as error:
                    raise ValueError(f"--foxglove-port: {error}") from None
                print(f"{PROGRAM}: sent {sent} messages")
                return EXIT_OK
            sent = replay(args.bag, args.rate, args.topics, not args.keep_stamps, stop, clock=args.clock)
            print(f"{PROGRAM}: sent {sent} messages")
            return EXIT_OK
        except (FileNotFoundError, FileExistsError, ValueError) as error:
            print(f"{PROGRAM}: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
