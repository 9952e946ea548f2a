"""``tov_bench``: wall time of H and of its gradient as the cue node computes them.

Setting: the Viper s850, trajectory T2, the top grasp of the default scene
(:data:`.scene.TOP_GRASP_Q`), for each sample count N:

(a) ``h_only``: H alone, cold — continuation IK along s from ``q_start``, no warm start.
(b) ``h_grad``: H and the exact gradient as one haptic cycle runs them: warm-started from
    the previous cycle's result after a grasp change of 0.1 mm and 0.1 mrad (a 1 kHz loop
    with the master moving at 10 cm/s), ``q_start`` being the IK of the new grasp at s = 0.
    The change reverses every :data:`STEPS_PER_SWEEP` cycles so the grasp stays within
    5 mm / 5 mrad of the start.
(c) ``fd``: the same cycles with central finite differences of the same H instead of the
    exact gradient (:meth:`.TOVProblem.finite_difference_gradient`, 12 warm-started
    evaluations, same IK tolerance).

``--urdf FILE --tip FRAME --q0 "q1 ... qn"`` times another arm (``--urdf panda``, a packaged
robot, needs no ``--q0``: its top grasp); an arm with more than 6 joints runs the
minimum-norm path (:mod:`..costs.redundant`): (a) is its continuation along s, (b) its Newton solve
of all rows from the previous cycle's path and the adjoint gradient (docs/design.md §8).

Reported: median and p99 of each (ms), the speed-up (c)/(b) of the medians, and the largest
relative error of the exact gradient against (c) over the timed grasps. Timing uses
``time.perf_counter`` after a warm-up, with the garbage collector off in the timing loops.
``--json`` prints a list with one object per N; the machine is described on stderr.

``--cost effort|weighted`` times that cost (docs/design.md §9) instead of H, the same way:
(a) its value cold, (b) value and exact gradient warm, (c) central differences of the same
cost. The object is the packaged box (``config/objects/box.yaml``, its mass), the duration
the default 4 s; with ``weighted`` the weight is 1.

``--collision`` times the collision-aware cost instead (docs/design.md §10): ``H + w_c C`` and
its exact gradient (``tov+collision``) for the Viper on T1 among the 3 boards of
``config/obstacles/shelf.yaml``, the same warm-started haptic cycles (b) from the top grasp,
whose forearm crosses the shelf's top board (the worst case: every cycle has tens of
penetrating pairs to compute exactly); beside it, (b) for H alone in the same run, and how
many pair distances coal computed per cycle.

``--soak MINUTES [--bag DIR] [--interval S]`` runs the soak benchmark instead: a real
``tov_session`` for that long, its memory, deadlines and bag checked (:mod:`.soak`).
``--session [--duration S] [--load N] [--bag DIR] [--foxglove]`` runs one session and reports its
rates, latencies, CPU per process, lost motion and real-time scheduling (:mod:`.session_bench`);
with ``--foxglove``, two in the same run: without the live server, then with it and a viewer.
"""
from __future__ import annotations

import gc
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..costs.collision import ArmCollisionModel, CollisionSettings
from ..costs.registry import Cost, CostSpec
from ..costs.effort import EffortSettings
from ..errors import InputError
from ..grasps.grasp_set import ObjectModel
from ..geometry.kinematics import RobotModel
from ..geometry.lie import exp6
from ..costs.obstacles import ObstacleScene
from ..geometry.path import load_path
from ..costs.redundant import tov_problem
from ..resources import DEFAULT_TIP, DEFAULT_URDF
from ..costs.tov import TOVProblem, relative_error
from .common import (Parser, machine_description, native_stderr_silenced, packaged_top_grasp, packaged_urdf,
                     parse_numbers, run)

PROG = "tov_bench"
TRAJECTORY = "t2"
STEP_TRANSLATION = 1e-4  # m per cycle: 10 cm/s at 1 kHz
STEP_ROTATION = 1e-4  # rad per cycle
STEPS_PER_SWEEP = 50
WARMUP = 5


@dataclass(frozen=True)
class Timing:
    median_ms: float
    p99_ms: float

    @classmethod
    def of(cls, seconds: Sequence[float]) -> "Timing":
        ms = 1e3 * np.asarray(seconds)
        return cls(float(np.median(ms)), float(np.percentile(ms, 99)))

    def to_dict(self) -> dict:
        return {"median": self.median_ms, "p99": self.p99_ms}


def grasp_cycle(problem: TOVProblem, q_start: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """One sweep out and back: the grasps of ``2·STEPS_PER_SWEEP`` cycles and their ``q_start``.

    Each cycle moves the grasp by ``exp(±ξ)`` (0.1 mm and 0.1 mrad along a fixed oblique
    direction); ``q_start`` follows by Newton IK of the new grasp at ``s = 0``.
    """
    direction = np.array([1.0, -2.0, 0.5, 0.3, 1.0, -0.7])
    xi = np.concatenate([STEP_TRANSLATION * direction[:3] / np.linalg.norm(direction[:3]),
                         STEP_ROTATION * direction[3:] / np.linalg.norm(direction[3:])])
    start_pose = problem.path.pose(np.array([0.0]))[0]
    grasp, q = problem.grasp_at(q_start), np.array(q_start, dtype=float)
    grasps, configurations = [], []
    for cycle in range(2 * STEPS_PER_SWEEP):
        sign = 1.0 if cycle < STEPS_PER_SWEEP else -1.0
        grasp = grasp @ exp6(sign * xi)
        q, _, _, _, converged, _ = problem.ik.newton(q[None], (start_pose @ grasp)[None])
        if not converged.all():
            raise RuntimeError("the benchmark's start configuration does not follow the grasp")
        q = q[0]
        grasps.append(grasp)
        configurations.append(q)
    return grasps, configurations


def timed(call: Callable[[], object], repeats: int) -> list[float]:
    """Wall times of ``repeats`` calls after a warm-up, with the garbage collector off."""
    for _ in range(WARMUP):
        call()
    times = []
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeats):
            start = time.perf_counter()
            call()
            times.append(time.perf_counter() - start)
    finally:
        if enabled:
            gc.enable()
    return times


class CostCycle:
    """A :class:`.Cost` called as :func:`bench` calls a TOVProblem: ``evaluate(grasp, q, mode,
    warm_start)`` with ``mode`` none, exact, or fd (central differences of the same cost)."""

    def __init__(self, cost: Cost):
        self.cost = cost

    def evaluate(self, grasp: np.ndarray, q_start: np.ndarray, mode: str = "none", warm_start=None):
        if mode != "fd":
            return self.cost.evaluate(grasp, q_start, mode, warm_start)
        result = self.cost.evaluate(grasp, q_start, "none", warm_start)
        result.gradient = self.cost.finite_difference_gradient(grasp, q_start, result)
        return result


def cost_cycle(problem: TOVProblem, kind: str) -> CostCycle:
    """The cost ``kind`` on ``problem``, with the packaged box (module docstring)."""
    spec = CostSpec.parse(kind, {"tov": 1.0, "effort": 1.0} if kind == "weighted" else None)
    payload = ObjectModel.load("box").payload()
    return CostCycle(Cost(spec, problem, {"effort": EffortSettings(payload)}))


def bench(robot: RobotModel, samples: int, repeats: int, slow_repeats: int, q0: np.ndarray,
          cost: str = "tov") -> dict:
    """The figures of one sample count (module docstring), the grasp held at ``q0``."""
    problem = tov_problem(robot, load_path(TRAJECTORY), samples)
    evaluator = problem if cost == "tov" else cost_cycle(problem, cost)
    grasp = problem.grasp_at(q0)
    reference = evaluator.evaluate(grasp, q0)
    if reference.status != "ok":
        raise RuntimeError(f"the top grasp is not feasible at N = {samples}: {reference.message}")
    h_only = timed(lambda: evaluator.evaluate(grasp, q0), slow_repeats)

    grasps, configurations = grasp_cycle(problem, q0)
    exact: dict[int, np.ndarray] = {}
    errors: list[float] = []

    def cycles(mode: str) -> Callable[[], None]:
        """Consecutive haptic cycles along the sweep, from the top grasp, each warm-started."""
        previous, count = reference, 0

        def call() -> None:
            nonlocal previous, count
            k = count % len(grasps)
            result = evaluator.evaluate(grasps[k], configurations[k], mode, warm_start=previous)
            if result.gradient is None:
                raise RuntimeError(f"no gradient at cycle {count} ({result.status}: {result.message})")
            if mode == "exact":
                exact[k] = result.gradient
            else:
                errors.append(relative_error(exact[k], result.gradient))
            previous, count = result, count + 1
        return call

    # (b) runs through the whole sweep at least once, so (c) can be compared at every grasp.
    h_grad = timed(cycles("exact"), max(repeats, len(grasps) - WARMUP))
    fd = timed(cycles("fd"), slow_repeats)
    b, c = Timing.of(h_grad), Timing.of(fd)
    return {
        "samples": samples,
        "cost": cost,
        "h_only_ms": Timing.of(h_only).to_dict(),
        "h_grad_ms": b.to_dict(),
        "fd_ms": c.to_dict(),
        "speedup_vs_fd": c.median_ms / b.median_ms,
        "grad_rel_error": max(errors),
    }


TIMED_COSTS = ("tov", "effort", "weighted")
COLLISION_TRAJECTORY = "t1"
COLLISION_SCENE = "shelf"
COLLISION_WEIGHT = 10.0


def bench_collision(robot: RobotModel, samples: int, repeats: int, q0: np.ndarray) -> dict:
    """``--collision`` (module docstring): median and p99 of ``tov+collision`` and of H alone."""
    problem = TOVProblem(robot, load_path(COLLISION_TRAJECTORY), samples)
    scene = ObstacleScene.load(COLLISION_SCENE)
    cost = Cost(CostSpec.parse("tov+collision", {"collision": COLLISION_WEIGHT}), problem,
                {"collision": CollisionSettings(scene)})
    grasps, configurations = grasp_cycle(problem, q0)
    pairs: list[int] = []

    def cycles(evaluate, record: bool) -> Callable[[], None]:
        previous, count = evaluate(problem.grasp_at(q0), q0, None), 0

        def call() -> None:
            nonlocal previous, count
            k = count % len(grasps)
            previous, count = evaluate(grasps[k], configurations[k], previous), count + 1
            if previous.gradient is None:
                raise RuntimeError(f"no gradient at cycle {count} ({previous.status}: {previous.message})")
            if record:
                pairs.append(previous.terms["collision"].detail.exact_pairs)
        return call

    combined = timed(cycles(lambda g, q, w: cost.evaluate(g, q, "exact", warm_start=w), True), repeats)
    alone = timed(cycles(lambda g, q, w: problem.evaluate(g, q, "exact", warm_start=w), False), repeats)
    return {"samples": samples, "obstacles": len(scene), "tov_collision_ms": Timing.of(combined).to_dict(),
            "tov_ms": Timing.of(alone).to_dict(), "exact_pairs_median": float(np.median(pairs)),
            "pairs_total": samples * len(scene) * len(ArmCollisionModel.from_urdf(robot).geometries)}


def collision_table(records: list[dict], machine: dict) -> str:
    lines = [f"tov_bench --collision: Viper s850, trajectory {COLLISION_TRAJECTORY.upper()}, top grasp, "
             f"{COLLISION_SCENE} ({records[0]['obstacles']} obstacles), w_c = {COLLISION_WEIGHT:g}; "
             f"{machine['cpu']}, {machine['cores']} cores",
             "times in ms, median / p99 of warm haptic cycles with the exact gradient",
             f"{'N':>5}  {'H + w_c C':>17}  {'H alone':>17}  {'coal pairs / all pairs':>22}"]
    for r in records:
        def cell(key: str, r: dict = r) -> str:
            return f"{r[key]['median']:.3f} / {r[key]['p99']:.3f}".rjust(17)
        pairs = f"{r['exact_pairs_median']:.0f} / {r['pairs_total']}"
        lines.append(f"{r['samples']:>5}  {cell('tov_collision_ms')}  {cell('tov_ms')}  {pairs:>22}")
    return "\n".join(lines)


def table(records: list[dict], machine: dict, robot: str) -> str:
    cost = records[0]["cost"] if records else "tov"
    lines = [
        f"tov_bench: {robot}, trajectory {TRAJECTORY.upper()}, top grasp, cost {cost}; "
        f"{machine['cpu']}, {machine['cores']} cores, Python {machine['python']}, "
        f"numpy {machine['numpy']}, Pinocchio {machine['pinocchio']}",
        "times in ms, median / p99; (a) H cold, (b) H + exact gradient warm (1 kHz cycle), "
        "(c) central differences warm",
        f"{'N':>5}  {'(a) H only':>15}  {'(b) H + gradient':>17}  {'(c) finite diff':>17}  "
        f"{'(c)/(b)':>8}  {'grad rel err':>12}",
    ]
    for r in records:
        def cell(key: str, width: int, r: dict = r) -> str:
            return f"{r[key]['median']:.3f} / {r[key]['p99']:.3f}".rjust(width)
        lines.append(f"{r['samples']:>5}  {cell('h_only_ms', 15)}  {cell('h_grad_ms', 17)}  "
                     f"{cell('fd_ms', 17)}  {r['speedup_vs_fd']:>8.1f}  {r['grad_rel_error']:>12.2e}")
    return "\n".join(lines)


def build_parser() -> Parser:
    parser = Parser(prog=PROG, description="Wall time of the TOV cost and its gradient (module docstring of "
                                           "tov_shared_control.cli.bench).")
    parser.add_argument("--urdf", default=DEFAULT_URDF,
                        help="robot URDF file or a packaged robot (viper_s850, panda) (default: %(default)s)")
    parser.add_argument("--tip", default=DEFAULT_TIP, help="tool frame (default: %(default)s)")
    parser.add_argument("--q0", help="arm configuration holding the grasp, \"q1 ... qn\" (default for a "
                                     "packaged robot: its top grasp)")
    parser.add_argument("--samples", type=int, nargs="+", default=[25, 50, 100, 200],
                        help="sample counts N (default: %(default)s)")
    parser.add_argument("--repeats", type=int, default=300,
                        help="timed cycles of (b), H + exact gradient (default: %(default)s)")
    parser.add_argument("--slow-repeats", type=int, default=100,
                        help="timed runs of (a) cold H and (c) finite differences (default: %(default)s)")
    parser.add_argument("--cost", choices=TIMED_COSTS, default="tov",
                        help="the cost timed: tov (H, default), effort or weighted (docs/design.md §9)")
    parser.add_argument("--collision", action="store_true",
                        help="instead: the collision-aware cost H + w_c C with the shelf (module docstring)")
    parser.add_argument("--json", action="store_true",
                        help="print the figures as JSON (machine on stderr; with --soak in the JSON)")
    parser.add_argument("--soak", type=float, default=None, metavar="MINUTES",
                        help="instead: run tov_session this long and check memory, deadlines and the bag "
                             "(module docstring of tov_shared_control.cli.soak)")
    parser.add_argument("--session", action="store_true",
                        help="instead: run one passive T2 tov_session and report per-topic rates and latencies, "
                             "CPU per process, lost motion and real-time scheduling (module docstring of "
                             "tov_shared_control.cli.session_bench)")
    parser.add_argument("--duration", type=float, default=30.0,
                        help="with --session: seconds of the session after start-up (default: %(default)s)")
    parser.add_argument("--load", type=int, default=0, metavar="N",
                        help="with --session: N busy processes run beside the session (default: %(default)s)")
    parser.add_argument("--bag", type=Path, default=None, metavar="DIR",
                        help="with --soak: the session's bag directory (default bags/soak_<UTC time>); with "
                             "--session: keep the session's bag there (default: a temporary directory)")
    parser.add_argument("--foxglove", action="store_true",
                        help="with --session: run it twice, without and with the live Foxglove server and a viewer "
                             "that connects, subscribes to every channel and leaves, again and again")
    parser.add_argument("--interval", type=float, default=5.0,
                        help="with --soak: seconds between process samples (default: %(default)s)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run(PROG, lambda: _main(args))


def _main(args) -> int:
    if args.soak is not None and args.session:
        raise InputError("--session", "", "not with --soak")
    if args.soak is not None:
        return _soak(args)
    if args.session:
        from . import session_bench

        return session_bench.main(args.duration, args.load, args.bag, args.json, args.foxglove)
    if args.foxglove:
        raise InputError("--foxglove", "", "only with --session")
    if args.bag is not None:
        raise InputError("--bag", "", "only with --soak or --session")
    for option, values in (("--samples", args.samples), ("--repeats", [args.repeats]),
                           ("--slow-repeats", [args.slow_repeats])):
        if any(value < 1 for value in values):
            raise InputError(option, "", f"must be positive integers, got {values}")
    urdf = packaged_urdf(args.urdf)
    with native_stderr_silenced():
        robot = RobotModel.from_urdf(urdf, args.tip)
    if args.q0 is not None:
        try:
            q0 = robot.check_configuration(parse_numbers(args.q0, "--q0"), "q")
        except ValueError as error:
            raise InputError("--q0", "", str(error).removeprefix("q: ")) from None
    else:
        q0 = packaged_top_grasp(urdf, args.tip)
        if q0 is None:
            raise InputError("--q0", "", "required with --urdf/--tip (the default is for the packaged robots)")
    machine = machine_description()
    if args.collision:
        if args.cost != "tov":
            raise InputError("--collision", "", "times tov+collision; give no --cost")
        records = [bench_collision(robot, n, args.repeats, q0) for n in args.samples]
    else:
        records = [bench(robot, n, args.repeats, args.slow_repeats, q0, args.cost) for n in args.samples]
    if args.json:
        print(json.dumps({"machine": machine}), file=sys.stderr)
        print(json.dumps(records, indent=2))
    else:
        print(collision_table(records, machine) if args.collision else table(records, machine, robot.model.name))
    return 0


def _soak(args) -> int:
    from . import soak

    if not (0 < args.soak < float("inf")):
        raise InputError("--soak", "", f"expected a positive number of minutes, got {args.soak:g}")
    if not (0 < args.interval <= 60):
        raise InputError("--interval", "", f"expected seconds in (0, 60], got {args.interval:g}")
    return soak.main(args.soak, args.bag, args.interval, args.json)


if __name__ == "__main__":
    sys.exit(main())
