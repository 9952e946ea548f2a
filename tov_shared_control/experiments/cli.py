"""``tov_experiment {two_link,exp1,exp2,accuracy,all,exp3,redundant,effort,collision} --out DIR``: the paper's
experiments, and beyond them.

``all`` runs the paper's experiments; ``exp3`` (beyond the paper: the admissible cue and the
global suggestion against the paper's cue) runs only when asked for, as it takes as long as
experiment 2 once more. ``redundant`` (beyond the paper: a 7-joint arm whose slave lowers H in
its null space, :mod:`.redundant`) runs on the simulation backend only and writes its own
``redundant_report.md`` and ``redundant.png``. ``effort`` (the torque-level effort beside H,
:mod:`.effort_cost`) also runs only when asked for, always on the simulation backend, and
writes its own ``DIR/report.md``. So does ``collision`` (the TOV cue, the collision-aware cue
and the collision-aware suggestion on T1 with the shelf), through the node system only.
``scene`` scans candidate scenes (object position, rotation signs of
T2/T3, the arm's start branch) by the criteria of :mod:`.scene_scan`, writes ``scene.csv``
and the chosen scene as ``scene.yaml`` (shipped as ``config/scenes/paper.yaml``).
Experiments 1–3 run in ``--scene`` (default ``paper``; ``original`` is the scene before).

Writes the CSV files, ``setup.json``, PNG figures and ``DIR/report.md`` (the paper's numbers
beside ours). ``--from-csv`` only regenerates the figures and the report from the CSV files.
Progress bars go to stderr. Exit codes: 0 done, 1 a session failed, 2 bad input (one line
on stderr).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..errors import InputError
from ..grasps.scene import ORIGINAL, Scene
from . import (accuracy, collision, effort_cost, exp1, exp2, exp3, redundant, report, runner, scene_scan, trials,
               two_link)
from .progress import ProgressBar
from .tables import write_csv

EXPERIMENTS = ("two_link", "exp1", "exp2", "accuracy")
BEYOND_THE_PAPER = ("exp3", "scene", "redundant", "effort", "collision")
NODE_SYSTEM = ("exp1", "exp2", "exp3", "collision")
BACKEND_NOTES = {
    "simulation": "in-process simulation of the node system (the nodes' core classes: master dynamics and "
                  "operator models, slave controller, TOV cue shaper, at the node rates); it does NOT go "
                  "through DDS.",
    "session": "the node system: one `tov_session` per trial (haptic_master_sim, slave_arm_sim, path_provider, "
               "tov_cue_node over DDS in their own ROS domain, recorded to MCAP bags under bags/); traces read "
               "back from the bags.",
}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tov_experiment", description=__doc__.splitlines()[0])
    p.add_argument("experiment", choices=EXPERIMENTS + ("all",) + BEYOND_THE_PAPER)
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--from-csv", action="store_true", help="only regenerate the figures and report.md from the CSVs")
    p.add_argument("--points", type=int, default=81, help="two_link: grasp points along the edge (≥ 2)")
    p.add_argument("--grasps", type=int, default=100, help="accuracy: random grasps per trajectory (≥ 1)")
    p.add_argument("--trials", type=int, default=6,
                   help="exp2, exp3, redundant, collision: trials per trajectory and condition (≥ 1)")
    p.add_argument("--duration", type=float, default=15.0,
                   help="exp2, exp3, redundant, collision: seconds per trial (> 0)")
    p.add_argument("--exp1-duration", type=float, default=20.0, help="exp1: seconds per run (> 0)")
    p.add_argument("--trajectories", default="t1,t2,t3", help="exp2, exp3: comma-separated subset of t1,t2,t3")
    p.add_argument("--backend", choices=runner.BACKENDS,
                   help=f"how exp1/exp2/exp3 run the node system (default: {runner.BACKENDS[0]}; "
                        "redundant and effort: simulation only; collision: session only)")
    p.add_argument("--suggestion-workers", type=int, default=1,
                   help="exp3, scene: processes of the global suggestion search (≥ 1)")
    p.add_argument("--scene", default=None,
                   help="exp1/exp2/exp3: the scene (paper, original, or a scene YAML file; default paper); "
                        "collision runs in the original scene, where its shelf stands")
    p.add_argument("--resume", action="store_true",
                   help="session backend: read back the trials whose bag in DIR/bags already holds a finished "
                        "session instead of running them again")
    p.add_argument("--startup-timeout", type=float, default=None,
                   help="session backend: each session's start-up timeout in s (default the session's, 30; "
                        "raise it on a loaded machine)")
    p.add_argument("--operators", default=",".join(exp2.OPERATORS),
                   help="exp2: comma-separated operator models (goal, regrasp; default both)")
    p.add_argument("--cues", default=",".join(exp2.CUES),
                   help="exp2: comma-separated cues of the guided runs (paper, admissible; default both)")
    return p


def _check(args: argparse.Namespace) -> None:
    if args.points < 2:
        raise InputError("--points", "", f"need at least 2 grasp points, got {args.points}")
    for name in ("grasps", "trials", "suggestion_workers"):
        if getattr(args, name) < 1:
            raise InputError("--" + name.replace("_", "-"), "", f"must be ≥ 1, got {getattr(args, name)}")
    for name in ("duration", "exp1_duration"):
        if not getattr(args, name) > 0:
            raise InputError("--" + name.replace("_", "-"), "", f"must be > 0, got {getattr(args, name)}")
    names = tuple(t.strip() for t in args.trajectories.split(",") if t.strip())
    if not names or any(t not in ("t1", "t2", "t3") for t in names):
        raise InputError("--trajectories", "",
                         f"expected a comma-separated subset of t1,t2,t3, got {args.trajectories!r}")
    args.trajectories = names
    if args.experiment == "redundant" and args.backend not in (None, "simulation"):
        raise InputError("--backend", "", "redundant runs on the simulation backend only")
    if args.experiment == "collision" and args.backend not in (None, "session") and not args.from_csv:
        raise InputError("--backend", "", "the collision experiment runs through the node system only (session)")
    args.backend = args.backend or ("simulation" if args.experiment == "redundant" else runner.BACKENDS[0])
    args.scene = args.scene or (ORIGINAL if args.experiment == "collision" else "paper")
    if args.experiment == "collision":
        collision.check_scene(args.scene)  # before any output is written
    operators = tuple(o.strip() for o in args.operators.split(",") if o.strip())
    if not operators or any(o not in exp2.OPERATORS for o in operators):
        raise InputError("--operators", "", f"expected a comma-separated subset of {','.join(exp2.OPERATORS)}, "
                                            f"got {args.operators!r}")
    args.operators = operators
    cues = tuple(c.strip() for c in args.cues.split(",") if c.strip())
    if not cues or any(c not in exp2.CUES for c in cues) or len(set(cues)) < len(cues):
        raise InputError("--cues", "", f"expected a comma-separated subset of {','.join(exp2.CUES)}, "
                                       f"got {args.cues!r}")
    args.cues = cues


def run(args: argparse.Namespace) -> Path:
    out: Path = args.out
    if args.experiment == "effort":
        if args.from_csv:
            raise InputError("--from-csv", "", "effort writes its report as it runs (no --from-csv)")
        return effort_cost.run(out, args.trajectories)
    chosen = EXPERIMENTS if args.experiment == "all" else (args.experiment,)
    if args.experiment == "redundant":
        if args.from_csv:
            return redundant.from_csv(out)
        started = time.monotonic()
        rows, info = redundant.run(args.trials, args.duration, args.trajectories)
        info["wall_time_s"] = time.monotonic() - started
        return redundant.write(out, rows, info)
    if args.from_csv:
        return report.write(out, chosen)
    out.mkdir(parents=True, exist_ok=True)
    if args.experiment == "scene":
        return _scene(out, args.suggestion_workers)
    scene = Scene.load(args.scene)
    trials_runner = runner.Runner(args.backend, out / "bags", args.suggestion_workers, scene, args.resume,
                                  args.startup_timeout)
    if any(name in chosen for name in NODE_SYSTEM):
        report.update_setup(out, "backend", {"name": args.backend, "note": BACKEND_NOTES[args.backend]})
        report.update_setup(out, "node_system", trials.setup(scene))
    for name in chosen:
        started = time.monotonic()
        if name == "two_link":
            rows, path_rows = two_link.run(args.points)
            write_csv(out / report.CSV["two_link"], two_link.COLUMNS, rows)
            write_csv(out / report.CSV["two_link_path"], two_link.PATH_COLUMNS, path_rows)
            info = two_link.setup()
        elif name == "exp1":
            tables, moved = exp1.run(args.exp1_duration, trials_runner)
            write_csv(out / report.CSV["exp1"], exp1.COLUMNS, tables["exact"])
            write_csv(out / report.CSV["exp1_paper"], exp1.COLUMNS, tables["paper"])
            info = {"trajectory": exp1.TRAJECTORY, "duration_s": args.exp1_duration, "operator": "passive",
                    "grasp_moved": moved}
        elif name == "exp2":
            rows = exp2.run(args.trials, args.duration, args.trajectories, trials_runner, args.operators, args.cues)
            write_csv(out / report.CSV["exp2"], exp2.COLUMNS, rows)
            info = {"trials": args.trials, "duration_s": args.duration, "operators": list(args.operators),
                    "cues": list(args.cues), "object": exp2.OBJECT, "trajectories": list(args.trajectories),
                    "scene": scene.name}
        elif name == "exp3":
            rows, info = exp3.run(args.trials, args.duration, args.trajectories, trials_runner)
            write_csv(out / report.CSV["exp3"], exp3.COLUMNS, rows)
        elif name == "collision":
            rows, info = collision.run(args.trials, args.duration, trials_runner)
            write_csv(out / report.CSV["collision"], collision.COLUMNS, rows)
        else:
            rows, info = accuracy.run(args.grasps)
            write_csv(out / report.CSV["accuracy"], accuracy.COLUMNS, rows)
        info["wall_time_s"] = time.monotonic() - started
        report.update_setup(out, name, info)
    return report.write(out, chosen)


def _scene(out: Path, workers: int) -> Path:
    """``scene``: the scan, ``scene.csv``, the chosen ``scene.yaml`` and the report."""
    import yaml

    started = time.monotonic()
    candidates = scene_scan.candidates()
    bar = ProgressBar(len(candidates), "scene")
    rows = scene_scan.scan(workers, bar.update)
    bar.close()
    write_csv(out / report.CSV["scene"], scene_scan.COLUMNS, rows)
    chosen = next((row for row in rows if row["chosen"]), None)
    if chosen is not None:
        (out / "scene.yaml").write_text(yaml.safe_dump(scene_scan.scene_of(chosen).to_dict(), sort_keys=False))
    report.update_setup(out, "scene", {"wall_time_s": time.monotonic() - started, "candidates": len(rows),
                                       "chosen": None if chosen is None else int(chosen["candidate"])})
    return report.write(out, ("scene",))


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        _check(args)
        file = run(args)
    except (InputError, ValueError) as error:
        print(f"tov_experiment: {error}", file=sys.stderr)
        return 2
    except RuntimeError as error:
        print(f"tov_experiment: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("tov_experiment: interrupted", file=sys.stderr)
        return 130
    print(file)
    return 0


if __name__ == "__main__":
    sys.exit(main())
