"""``tov_session``: run one shared-control session, record it, summarise it.

    tov_session [--trajectory t1|t2|t3|FILE] [--scene original|paper|FILE]
                [--operator passive|goal|regrasp|none] [--guidance on|off]
                [--duration S] [--bag DIR] [--config FILE] [--set NODE.PARAM=VALUE ...]
                [--seed N] [--quiet] [--no-plot] [--foxglove [--foxglove-port P]]
                [--network two-hosts [--delay MS] [--jitter MS] [--loss PCT]]

Writes ``DIR/`` (rosbag2 bag, MCAP storage: ``metadata.yaml``, ``DIR_0.mcap``), ``DIR/summary.json``
(schema: :data:`.bag.SUMMARY_KEYS`), ``DIR/session.yaml`` (the parameters of the run),
``DIR/logs/`` (each node's stdout and stderr; ``run.json``: the run phase's
system-clock span, the CPU use per process and the real-time scheduling each was granted) and ``DIR.png``
(H and |f| over time).
An existing ``DIR`` is replaced if it is a bag (or empty), refused otherwise.

``--foxglove`` serves the session live to the Foxglove app while it records
(``ws://127.0.0.1:P``, default port 8765; :mod:`.live`): the recorded topics, ``/tf``,
``/tf_static`` and ``/robot_description``, for the layout ``config/foxglove/session.json``.
``--operator foxglove`` (implies ``--foxglove``) lets a person drive the master from the app's
Teleop panel (``/operator/teleop``); the session then ends on ``--duration`` or Ctrl-C, not on a
resting master while a client is connected.

``--network two-hosts`` runs the operator's side (haptic_master) and the robot's side (the
other nodes and the recorder) in two network namespaces joined by a link with ``--delay`` (the
round trip, ms), ``--jitter`` and ``--loss`` (:mod:`.network`); it needs root and removes the
namespaces at the end, whatever ends the session.

Exit codes: 0 the session ran (to ``--duration``, until the master settled, or until
SIGINT/SIGTERM); 1 a node died or did not come up (named on stderr and in the summary);
2 bad input (options, config file, path file, bag directory).
"""
from __future__ import annotations

import argparse
import json
import shutil
import signal
import sys
import time
from dataclasses import asdict
from pathlib import Path

from ..errors import InputError
from ..resources import config_file
from .bag import METADATA_FILE, SUMMARY_FILE, write_summary
from .config import (EXIT_BAD_INPUT, LIVE_OPERATOR, OPERATORS, SessionOptions, load_config, master_base_rotation,
                     session_parameters)
from .live import DEFAULT_PORT
from .orchestrator import EXIT_NODE_FAILED, Session
from .supervisor import Status

PROGRAM = "tov_session"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROGRAM, description="Run, record and summarise one shared-control session.")
    p.add_argument("--trajectory", default=None,
                   help="object path: t1, t2, t3 or a path YAML file (default: the config's, else t2)")
    p.add_argument("--scene", default=None,
                   help="where t1, t2, t3 place the object and where the arm starts: original, paper or a scene "
                        "YAML (default: the config's, else original)")
    p.add_argument("--operator", default=None, choices=OPERATORS,
                   help="simulated operator, or foxglove: a person in the Foxglove app (default: the config's, "
                        "else goal)")
    p.add_argument("--guidance", default=None, choices=("on", "off"),
                   help="render the TOV force cue (default: the config's, else on)")
    p.add_argument("--duration", type=float, default=30.0,
                   help="session length in s after start-up (default 30); it ends earlier once the master settled")
    p.add_argument("--bag", type=Path, default=None, help="bag directory (default bags/session_<UTC time>)")
    p.add_argument("--config", type=Path, default=None, help="params file (default: the package's session.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="NODE.PARAM=VALUE",
                   help="override one parameter of a node (or of tov_session); repeatable")
    p.add_argument("--seed", type=int, default=None, help="random seed of the simulated operator")
    p.add_argument("--quiet", action="store_true", help="no status line")
    p.add_argument("--no-plot", action="store_true", help="do not write the PNG plot")
    p.add_argument("--foxglove", action="store_true", help="serve the session live to the Foxglove app")
    p.add_argument("--foxglove-port", type=int, default=DEFAULT_PORT,
                   help=f"--foxglove: the WebSocket port (default {DEFAULT_PORT}; 0: any free port)")
    p.add_argument("--network", default="none", choices=("none", "two-hosts"),
                   help="two-hosts: the operator's and the robot's side in two network namespaces joined by a "
                        "link with --delay, --jitter and --loss (needs root)")
    p.add_argument("--delay", type=float, default=0.0, help="--network two-hosts: round-trip delay (ms)")
    p.add_argument("--jitter", type=float, default=0.0, help="--network two-hosts: round-trip jitter (ms)")
    p.add_argument("--loss", type=float, default=0.0, help="--network two-hosts: loss per direction (%%)")
    return p


def prepare_bag_directory(bag: Path) -> None:
    """Remove an existing bag at ``bag``; refuse to touch a directory that is not a bag."""
    if not bag.exists():
        return
    if not bag.is_dir():
        raise InputError(str(bag), "--bag", "exists and is not a directory")
    entries = list(bag.iterdir())
    is_bag = any(e.name in (METADATA_FILE, SUMMARY_FILE) or e.suffix == ".mcap" for e in entries)
    if entries and not is_bag:
        raise InputError(str(bag), "--bag", "exists and is not a bag directory; not overwriting it")
    shutil.rmtree(bag)


def _robot(name: str, source: str):
    """The robot model of ``tov_session.robot`` (for the summary), or InputError."""
    from .analysis import load_robot

    try:
        return load_robot(name)
    except (ValueError, OSError) as error:
        raise InputError(source, "tov_session.ros__parameters.robot", str(error).splitlines()[0]) from None


def _live_server(port: int, parameters: dict):
    """The live server on ``port`` (:mod:`.live`), or InputError naming ``--foxglove-port``."""
    from .live import LiveServer, ServeError

    try:
        return LiveServer(port, master_base_rotation=master_base_rotation(parameters))
    except (ServeError, ValueError) as error:
        raise InputError("--foxglove-port", "", str(error)) from None


def _network(args):
    """The link of ``--network two-hosts`` (:mod:`.network`), or None; InputError for a bad one."""
    from .network import LinkSettings, has_permission

    if args.network == "none":
        for option in ("delay", "jitter", "loss"):
            if getattr(args, option):
                raise InputError(f"--{option}", "", "only with --network two-hosts")
        return None
    try:
        link = LinkSettings(args.delay, args.jitter, args.loss)
    except ValueError as error:
        option, _, problem = str(error).partition(": ")
        raise InputError(option, "", problem) from None
    if not has_permission():
        raise InputError("--network", "two-hosts", "creating network namespaces needs root (CAP_NET_ADMIN)")
    return link


def _print_status(status: Status) -> None:
    end = "\r" if sys.stdout.isatty() else "\n"
    print(status.line(), end=end, flush=True)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    bag = args.bag if args.bag is not None else Path("bags") / time.strftime("session_%Y%m%d_%H%M%S", time.gmtime())
    options = SessionOptions(trajectory=args.trajectory, operator=args.operator, guidance=args.guidance,
                             duration=args.duration, bag=bag, overrides=args.overrides, seed=args.seed,
                             scene=args.scene)
    live = None
    config = args.config if args.config is not None else config_file("session.yaml")
    try:
        if not args.duration > 0:
            raise InputError("--duration", "", f"expected a positive number of seconds, got {args.duration}")
        parameters, settings, effective = session_parameters(load_config(config), options, str(config))
        robot = _robot(settings.robot, str(config))
        network = _network(args)
        if args.foxglove or args.operator == LIVE_OPERATOR:  # before the bag: a port in use loses nothing
            live = _live_server(args.foxglove_port, parameters)
        prepare_bag_directory(bag)
    except InputError as error:
        if live is not None:
            live.close()
        print(f"{PROGRAM}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT

    session = Session(options, parameters, settings, None if args.quiet else _print_status,
                      None if args.quiet else lambda text: print(f"{PROGRAM}: {text}", flush=True), live, network)
    previous = {number: signal.signal(number, lambda *_: session.request_stop())
                for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        outcome = session.run()
    except OSError as error:  # the two hosts could not be made (session/network.py)
        print(f"{PROGRAM}: --network two-hosts: {error}", file=sys.stderr)
        return EXIT_NODE_FAILED
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        if live is not None:
            live.close()
    if not args.quiet and sys.stdout.isatty():
        print()
    if outcome.message:
        print(f"{PROGRAM}: {outcome.message}", file=sys.stderr)

    from .analysis import format_summary, load_session, session_summary, topic_rates

    data = load_session(bag)
    released_s = (None if outcome.released_ns is None or data.start_ns == 0
                  else (outcome.released_ns - data.start_ns) / 1e9)
    summary = session_summary(data, robot, **effective, exit_code=outcome.exit_code,
                              failed_node=outcome.failed_node, bag=str(bag), end_reason=outcome.reason,
                              released_ns=outcome.released_ns, ended_ns=outcome.ended_ns)
    write_summary(bag, summary)
    if outcome.released_ns is not None and outcome.ended_ns is not None:
        (bag / "logs" / "run.json").write_text(json.dumps(
            {"run_started_ns": outcome.released_ns, "run_ended_ns": outcome.ended_ns,
             "cpu_percent_of_one_core": outcome.cpu, "cpu_total": sum(outcome.cpu.values()),
             "realtime": outcome.realtime, "network": None if network is None else asdict(network)},
            indent=2) + "\n")
    if not args.quiet:
        print(f"session ended: {outcome.reason} (ROS_DOMAIN_ID {outcome.domain_id})")
        if outcome.cpu:
            print(f"cpu (% of one core): total {sum(outcome.cpu.values()):.0f}; "
                  + ", ".join(f"{name} {value:.0f}" for name, value in outcome.cpu.items()))
        if outcome.realtime:
            print("real-time scheduling: " + ", ".join(
                f"{name} {'not allowed' if grant == 'none' else grant}" for name, grant in outcome.realtime.items()))
    print(format_summary(summary))
    if not args.quiet:
        print("rates (Hz): " + ", ".join(f"{topic} {rate:.0f}" for topic, rate in topic_rates(data).items()))
    if not args.no_plot and len(data.cost_t):
        from .plots import plot_cost_and_cue

        png = plot_cost_and_cue(data, bag.parent / f"{bag.name}.png", released_s)
        print(f"plot: {png}")
    return outcome.exit_code


if __name__ == "__main__":
    sys.exit(main())
