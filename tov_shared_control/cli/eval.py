"""``tov_eval``: the TOV of a grasp (or a ranked list of grasps) for any URDF arm, offline.

A candidate grasp is given by the arm configuration ``q0`` at which the gripper holds the
object at the start of the path: the grasp is ``oTg = rTo(0)⁻¹ FK(q0)``
(:meth:`.TOVProblem.grasp_at`), and the joint path along the object path starts at ``q0``.

    tov_eval --urdf arm.urdf --tip tool0 --path my_path.yaml --q0 "0 -1.2 2.1 0 0.6 0" --json
    tov_eval --path t2 --grasps candidates.yaml          # ranked by H, best first
    tov_eval --path t2 --best --object box               # the best admissible grasp of an object
    tov_eval --urdf panda --path t2 --json               # a redundant arm (7 joints)

``--urdf`` takes a URDF file or the name of a packaged robot (``viper_s850``, ``panda``).
An arm with more than 6 joints follows the minimum-norm joint path from ``q0``
(:mod:`..costs.redundant`, docs/design.md §8); ``--json`` then adds ``gradient_nullspace``, the
derivative of H with respect to a self-motion of ``q0`` (n values, in the null space of
``J(q0)``). ``--gradient paper`` and ``--best`` are for six joints.

Output: a readable block (or, with ``--json``, one JSON object: :meth:`.CostResult.summary`
plus ``grasp`` and ``q0``; with ``--grasps``, a JSON list ranked by the cost, infeasible last).

Costs (docs/design.md §9). ``--cost tov`` (the default) is H. ``--cost effort`` is the
torque-level effort E of the object held along the path timed over ``--duration`` seconds
(:mod:`..costs.effort`); ``--cost weighted`` is ``H/H₀ + w·E/E₀`` (``--effort-weight w``, the
normalisers taken at the evaluated grasp itself, so for one grasp the cost is ``1 + w``; with
``--grasps``, at the first candidate with a joint path). The object is ``--object`` (default:
the packaged ``box``) with ``--object-mass`` and ``--object-inertia`` overriding its mass and
principal moments (object axes; a uniform box by default). The JSON then carries ``cost_name``,
``cost``, ``gradient_body`` (dC/dξ) and ``terms`` (each term's value), and still ``H``.

With ``--best --object FILE`` (an object model YAML, or the name of a packaged one such as
``box``), the grasps are not given but searched: multi-start gradient descent of H over the
object's admissible grasps (:mod:`..grasps.suggestion`, one worker process per core or
``--workers``); ``--q0`` is then the seed configuration of the IK of each grasp. The output
is the best grasp and the runners-up (distinct local minima), each with the TOV figures as
above plus ``face``, ``closing_faces`` (the pair the fingers close on, e.g. ``+y/-y``) and the
parameters ``u, v, roll, standoff, turn``, and how many starts were
rejected (unreachable or infeasible).

With ``--obstacles FILE`` (a scene YAML, or a packaged one such as ``shelf``) the collision
cost C of the post-grasp motion (docs/design.md §10) is computed too, and ``--cost`` chooses
what ``cost`` and ``gradient_body`` are: ``tov`` (H; the default without obstacles),
``collision`` (C) or ``tov+collision`` (``H + w_c C``, ``w_c = --collision-weight``; the
default with obstacles). The output then also has ``min_clearance`` (m, the smallest
arm-obstacle distance along the path), ``collision_pairs`` (every pair that penetrates, with
its deepest distance) and ``closest_pair`` (the witness points of the smallest distance); a
penetration makes ``status`` ``collision`` (a result, exit code 0). ``H`` is always reported.

    tov_eval --path t1 --obstacles shelf --json

Exit codes: 0 when the evaluation ran, *also when the grasp is infeasible*: an IK failure,
a branch jump or a joint-limit violation is a result (``status`` and ``message`` say which),
not an error. 2 for bad input (a missing or malformed file, an unknown frame, a wrong joint
count, a non-numeric value), with one line on stderr naming the file or option and the key.

Grasps file (YAML): a list of candidates, each a mapping with a unique ``name`` and the arm
configuration ``q`` (one number per joint of the chain to ``--tip``, radians or metres)::

    - name: top
      q: [-0.463648, -1.208687, 3.943448, 0.0, 0.406832, 2.677945]
    - name: top_yaw_90
      q: [...]
"""
from __future__ import annotations

import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..costs.collision import DEFAULT_D_SAFE, ArmCollisionModel, CollisionProblem, CollisionSettings, CollisionTerm
from ..costs.registry import TOV, Cost, CostSpec, cost_kinds
from ..costs.effort import DEFAULT_DURATION, EffortSettings
from ..errors import InputError, read_yaml
from ..grasps.grasp_set import ObjectModel
from ..geometry.kinematics import RobotModel
from ..geometry.lie import matrix_to_quaternion
from ..costs.obstacles import ObstacleScene
from ..geometry.path import PAPER_TRAJECTORIES
from ..costs.redundant import tov_problem
from ..resources import DEFAULT_TIP, DEFAULT_URDF, robot_file
from ..grasps.scene import ORIGINAL, PANDA, Scene, scene_path
from ..grasps.suggestion import SearchSettings, SearchSetup, suggest
from .common import (Parser, format_vector, native_stderr_silenced, packaged_top_grasp, packaged_urdf, parse_axes,
                     parse_numbers, run)

PROG = "tov_eval"
GRADIENTS = ("exact", "paper", "fd")
COLLISION_COSTS = ("collision", "tov+collision")
DEFAULT_COLLISION_WEIGHT = 10.0


@dataclass(frozen=True)
class Setup:
    """Everything needed to rebuild the evaluator in a worker process (picklable)."""

    urdf: str
    tip: str
    path: str
    samples: int
    gradient: str
    task_axes: tuple[int, ...] | None
    cost: str = TOV
    effort_weight: float = 1.0
    object: str = "box"
    object_mass: float | None = None
    object_inertia: tuple[float, float, float] | None = None
    duration: float = DEFAULT_DURATION
    normalisers: tuple[tuple[str, float], ...] | None = None
    """weighted: the normalisers C_k⁰ shared by every worker (None: frozen at the first grasp)."""
    obstacles: str | None = None
    collision_weight: float = DEFAULT_COLLISION_WEIGHT
    d_safe: float = DEFAULT_D_SAFE
    scene: str = ORIGINAL
    """Where t1|t2|t3 place the object (a path file places it itself)."""


@dataclass(frozen=True)
class Candidate:
    name: str
    q: np.ndarray


class Evaluator:
    """One robot, one path, one gradient mode: evaluates candidate configurations ``q0``."""

    def __init__(self, setup: Setup):
        self.setup = setup
        with native_stderr_silenced():
            self.robot = RobotModel.from_urdf(setup.urdf, setup.tip)
        if setup.path not in PAPER_TRAJECTORIES and not Path(setup.path).is_file():
            raise InputError(setup.path, "", f"no such path file (nor one of {', '.join(PAPER_TRAJECTORIES)})")
        path = scene_path(setup.scene, setup.path)
        try:
            self.problem = tov_problem(self.robot, path, setup.samples, task_axes=setup.task_axes)
        except ValueError as error:  # the task does not fit the arm (planar arm without axes, ...)
            raise InputError(setup.urdf, "--task-axes", str(error)) from None
        if self.robot.nq > 6 and setup.gradient == "paper":
            raise InputError("--gradient", "", f"paper is for six joints; the arm has {self.robot.nq} (use exact)")
        self.collision: CollisionProblem | None = None
        if setup.obstacles is not None:
            self.collision = CollisionProblem(ArmCollisionModel.from_urdf(self.robot),
                                              ObstacleScene.load(setup.obstacles), setup.d_safe)
        self.cost = Cost(self._spec(), self.problem, self._cost_settings())

    def _spec(self) -> CostSpec:
        setup = self.setup
        weights = None
        if setup.cost == "weighted":
            weights = {"tov": 1.0, "effort": setup.effort_weight}
        elif setup.cost == "tov+collision":
            weights = {CollisionTerm.name: setup.collision_weight}
        try:
            return CostSpec.parse(setup.cost, weights, None if setup.normalisers is None else dict(setup.normalisers),
                                  source="--cost" if setup.cost in COLLISION_COSTS else "--effort-weight")
        except ValueError as error:  # the message names the option
            raise InputError("", "", str(error)) from None

    def _cost_settings(self) -> dict[str, Any]:
        setup = self.setup
        settings: dict[str, Any] = {}
        if self.collision is not None:
            settings[CollisionTerm.name] = CollisionSettings(self.collision.scene, setup.d_safe)
        if setup.cost in (TOV, *COLLISION_COSTS):
            return settings
        if setup.task_axes is not None:
            raise InputError("--cost", "", f"{setup.cost} needs the full 6-dof task (no --task-axes)")
        model = ObjectModel.load(setup.object)
        if setup.object_mass is not None and not (np.isfinite(setup.object_mass) and setup.object_mass > 0):
            raise InputError("--object-mass", "", f"must be > 0, got {setup.object_mass}")
        try:
            payload = model.payload(setup.object_mass, setup.object_inertia)
        except InputError:
            raise
        except ValueError as error:  # the inertia: not positive definite
            raise InputError("--object-inertia", "", str(error)) from None
        if not (np.isfinite(setup.duration) and setup.duration > 0):
            raise InputError("--duration", "", f"must be > 0, got {setup.duration}")
        settings["effort"] = EffortSettings(payload, setup.duration)
        Cost(CostSpec.parse("effort"), self.problem, settings)  # a URDF without inertials fails here
        return settings

    def check(self, q: Sequence[float], source: str, key: str) -> np.ndarray:
        try:
            return self.robot.check_configuration(q, "q")
        except ValueError as error:
            raise InputError(source, key, str(error).removeprefix("q: ")) from None

    def evaluate(self, candidate: Candidate) -> dict[str, Any]:
        grasp = self.problem.grasp_at(candidate.q)
        result = self.cost.evaluate(grasp, candidate.q, gradient=self.setup.gradient)
        record = {"name": candidate.name, **result.summary()}
        record["gradient_method"] = self.setup.gradient
        if self.collision is not None:
            term = result.terms.get(CollisionTerm.name)
            figures = term.detail if term is not None and term.detail is not None else \
                self.collision.evaluate(result.joint_path, self.problem.s, gradient=False)
            summary = figures.summary()
            record.update({key: summary[key] for key in ("min_clearance", "collision_pairs", "closest_pair")})
            record["collision_weight"] = self.setup.collision_weight if self.setup.cost == "tov+collision" else None
            record["d_safe"] = self.setup.d_safe
            if record["status"] == "ok" and figures.status == "collision":
                worst = figures.worst
                record["status"] = "collision"
                record["message"] = (f"{worst.geometry} penetrates {worst.obstacle} by "
                                     f"{-worst.distance * 1000:.1f} mm at s = {worst.s:.3f}")
        record["grasp"] = {
            "position": [float(x) for x in grasp[:3, 3]],
            "quaternion_xyzw": [float(x) for x in matrix_to_quaternion(grasp[:3, :3])],
        }
        record["q0"] = [float(x) for x in candidate.q]
        return record


def rank(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Feasible grasps by increasing cost, then the infeasible ones in their given order."""
    def key(indexed: tuple[int, dict[str, Any]]) -> tuple[int, float, int]:
        index, record = indexed
        feasible = record["status"] in ("ok", "collision") and record["cost"] is not None  # C prices a collision
        return (0, record["cost"], index) if feasible else (1, 0.0, index)

    ranked = [record for _, record in sorted(enumerate(records), key=key)]
    return [{"rank": i + 1, **record} for i, record in enumerate(ranked)]


def load_candidates(file: str, evaluator: Evaluator) -> list[Candidate]:
    """The grasps file (module docstring), validated against the robot's joint count."""
    data = read_yaml(file)
    if not isinstance(data, list) or not data:
        raise InputError(file, "", "expected a non-empty list of grasps, each {name: str, q: [numbers]}")
    candidates: list[Candidate] = []
    names: set[str] = set()
    for index, entry in enumerate(data):
        key = f"[{index}]"
        if not isinstance(entry, dict):
            raise InputError(file, key, "expected a mapping {name: str, q: [numbers]}")
        unknown = sorted(set(map(str, entry)) - {"name", "q"})
        if unknown:
            raise InputError(file, f"{key}.{unknown[0]}", "unknown key (expected name, q)")
        name = entry.get("name")
        if not isinstance(name, str) or not name.strip():
            raise InputError(file, f"{key}.name", "missing or not a non-empty string")
        if name in names:
            raise InputError(file, f"{key}.name", f"duplicate name {name!r}")
        names.add(name)
        q = entry.get("q")
        if not isinstance(q, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in q):
            raise InputError(file, f"{key}.q", "missing or not a list of numbers")
        candidates.append(Candidate(name, evaluator.check(q, file, f"{key}.q")))
    return candidates


# Worker processes of --grasps: one evaluator each, built once.
_worker: Evaluator | None = None


def _start_worker(setup: Setup) -> None:
    global _worker
    _worker = Evaluator(setup)


def _evaluate_in_worker(candidate: Candidate) -> dict[str, Any]:
    assert _worker is not None
    return _worker.evaluate(candidate)


def evaluate_all(evaluator: Evaluator, candidates: list[Candidate]) -> list[dict[str, Any]]:
    """Evaluate candidates on all cores (in this process when one core or one candidate)."""
    workers = min(os.cpu_count() or 1, len(candidates))
    if workers <= 1:
        return [evaluator.evaluate(candidate) for candidate in candidates]
    records, setup = [], evaluator.setup
    if setup.cost == "weighted":  # fix the normalisers C_k⁰ at the first feasible grasp, for every worker
        while evaluator.cost.normalisers is None and len(records) < len(candidates):
            records.append(evaluator.evaluate(candidates[len(records)]))
        if evaluator.cost.normalisers is not None:
            setup = replace(setup, normalisers=tuple(evaluator.cost.normalisers.items()))
    with ProcessPoolExecutor(max_workers=workers, initializer=_start_worker, initargs=(setup,)) as pool:
        return records + list(pool.map(_evaluate_in_worker, candidates[len(records):]))


def build_parser() -> Parser:
    parser = Parser(
        prog=PROG,
        description="TOV of a grasp along an object path: H, manipulability along the path, "
                    "and the gradient dH/dξ in the gripper frame.",
        epilog="Exit code 0 also for an infeasible grasp (see 'status'); 2 for bad input.")
    parser.add_argument("--urdf", help=f"robot URDF file, or a packaged robot ({DEFAULT_URDF}, {PANDA}) "
                                       f"(default: {DEFAULT_URDF})")
    parser.add_argument("--tip", default=DEFAULT_TIP, help="tool frame of the gripper (default: %(default)s)")
    parser.add_argument("--path", default="t2",
                        help=f"object path: {', '.join(PAPER_TRAJECTORIES)} or a path YAML file (default: %(default)s)")
    parser.add_argument("--scene", default=ORIGINAL,
                        help="where t1, t2, t3 place the object: original, paper (the experiments' scene) or a "
                             "scene YAML (default: %(default)s)")
    parser.add_argument("--q0", help="arm configuration at the grasp, \"q1 ... qn\" (n joints; default for "
                                     "a packaged robot: the top grasp of the scene)")
    parser.add_argument("--grasps", metavar="FILE", help="YAML list of candidates {name, q}: evaluate and rank them")
    parser.add_argument("--samples", type=int, default=100, help="path samples N (default: %(default)s)")
    parser.add_argument("--gradient", choices=GRADIENTS,
                        help="exact (default), paper (eqs. 13-20) or fd (central differences; "
                             "the default with --task-axes)")
    parser.add_argument("--task-axes", metavar="AXES",
                        help="position task on these world axes, e.g. \"0 1\" for a planar arm")
    parser.add_argument("--obstacles", metavar="FILE",
                        help="obstacle scene YAML (or a packaged one: shelf): adds the collision cost C")
    parser.add_argument("--collision-weight", type=float, metavar="W",
                        help=f"w_c of tov+collision (default {DEFAULT_COLLISION_WEIGHT:g})")
    parser.add_argument("--d-safe", type=float, metavar="M",
                        help=f"distance (m) below which a pair costs, φ(d) = max(0, 1 − d/d_safe)² "
                             f"(default {DEFAULT_D_SAFE:g})")
    parser.add_argument("--best", action="store_true",
                        help="search the best admissible grasp of --object (multi-start descent of H)")
    parser.add_argument("--object", metavar="FILE",
                        help="object model YAML (or a packaged one: box) for --best")
    parser.add_argument("--random-starts", type=int, default=0,
                        help="--best: random starts per face chart besides the fixed ones (default: %(default)s)")
    parser.add_argument("--workers", type=int, help="--best: worker processes (default: one per core)")
    parser.add_argument("--cost", choices=tuple(dict.fromkeys(cost_kinds() + COLLISION_COSTS)),
                        help="tov: H (the default without --obstacles); effort: the torque-level effort E of "
                             "the held object along the timed path; weighted: H/H0 + w E/E0 (docs/design.md §9); "
                             "with --obstacles: collision (C) or tov+collision (H + w_c C, the default there; "
                             "docs/design.md §10)")
    parser.add_argument("--object-mass", type=float, metavar="M",
                        help="effort: the object's mass [kg] (default: the --object file's)")
    parser.add_argument("--object-inertia", type=float, nargs=3, metavar=("IXX", "IYY", "IZZ"),
                        help="effort: principal moments about the CoM, object axes [kg m^2] "
                             "(default: a uniform box of the object's size)")
    parser.add_argument("--duration", type=float, default=DEFAULT_DURATION,
                        help="effort: duration T of the post-grasp motion [s] (default: %(default)s)")
    parser.add_argument("--effort-weight", type=float, default=1.0,
                        help="weighted: the weight w of E/E0 (default: %(default)s)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run(PROG, lambda: _main(args))


def _main(args) -> int:
    if args.samples < 1:
        raise InputError("--samples", "", f"must be a positive integer, got {args.samples}")
    if args.grasps is not None and args.q0 is not None:
        raise InputError("--q0", "", "give either --q0 or --grasps, not both")
    task_axes = None if args.task_axes is None else parse_axes(args.task_axes, "--task-axes")
    gradient = args.gradient or ("exact" if task_axes is None else "fd")
    if task_axes is not None and gradient != "fd":
        raise InputError("--gradient", "", f"{gradient} needs the full 6-dof task; use fd with --task-axes")
    if args.best:
        if args.object is None:
            raise InputError("--best", "", "needs --object FILE (the object model)")
        if args.grasps is not None:
            raise InputError("--best", "", "give either --best or --grasps, not both")
        if task_axes is not None:
            raise InputError("--best", "", "needs the full 6-dof task (no --task-axes)")
        if args.random_starts < 0:
            raise InputError("--random-starts", "", f"must be ≥ 0, got {args.random_starts}")
        if args.workers is not None and args.workers < 1:
            raise InputError("--workers", "", f"must be ≥ 1, got {args.workers}")
        if args.cost not in (None, TOV):
            raise InputError("--best", "", "searches the best grasp for H only (no --cost)")
    elif args.object is not None and args.cost in (None, TOV, *COLLISION_COSTS):
        raise InputError("--object", "", "only used with --best or --cost effort|weighted")
    cost, collision_weight, d_safe = _collision_options(args, task_axes, gradient)
    effort_options = {"--object-mass": args.object_mass, "--object-inertia": args.object_inertia}
    if cost in (TOV, *COLLISION_COSTS):
        for option, value in effort_options.items():
            if value is not None:
                raise InputError(option, "", "only used with --cost effort|weighted")
    default_robot = str(robot_file(DEFAULT_URDF))
    urdf = packaged_urdf(args.urdf) if args.urdf else default_robot
    inertia = None if args.object_inertia is None else tuple(args.object_inertia)
    evaluator = Evaluator(Setup(urdf, args.tip, args.path, args.samples, gradient, task_axes, cost,
                                args.effort_weight, args.object or "box", args.object_mass, inertia, args.duration,
                                None, args.obstacles, collision_weight, d_safe, args.scene))

    if args.best:
        if evaluator.robot.nq > 6:
            raise InputError("--best", "", f"is for six joints; the arm has {evaluator.robot.nq}")
        model = ObjectModel.load(args.object)
        seed = _default_q0(args, urdf, default_robot, evaluator)
        report = best_grasps(evaluator, model, seed, args.random_starts, args.workers)
        report["object"] = args.object
        print(json.dumps(report, indent=2) if args.json else _best_text(report, evaluator.setup))
        return 0

    if args.grasps is not None:
        records = rank(evaluate_all(evaluator, load_candidates(args.grasps, evaluator)))
        print(json.dumps(records, indent=2) if args.json else _ranking_text(records, evaluator.setup))
        return 0

    record = evaluator.evaluate(Candidate("q0", _default_q0(args, urdf, default_robot, evaluator)))
    del record["name"]
    print(json.dumps(record, indent=2) if args.json else _result_text(record, evaluator.setup))
    return 0


def _collision_options(args, task_axes, gradient: str) -> tuple[str, float, float]:
    """``--cost``, ``--collision-weight``, ``--d-safe``, checked against ``--obstacles``."""
    if args.obstacles is None:
        for option, value in (("--collision-weight", args.collision_weight), ("--d-safe", args.d_safe)):
            if value is not None:
                raise InputError(option, "", "needs --obstacles FILE")
        if args.cost in COLLISION_COSTS:
            raise InputError("--cost", "", f"{args.cost} needs --obstacles FILE")
        return args.cost or TOV, DEFAULT_COLLISION_WEIGHT, DEFAULT_D_SAFE
    if task_axes is not None:
        raise InputError("--obstacles", "", "needs the full 6-dof task (no --task-axes)")
    if args.best:
        raise InputError("--obstacles", "", "not with --best (the suggestion node minimises the combined cost)")
    cost = args.cost or "tov+collision"
    if cost == "collision" and gradient != "exact":
        raise InputError("--gradient", "", "the collision cost has the exact gradient only")
    collision_weight = DEFAULT_COLLISION_WEIGHT if args.collision_weight is None else args.collision_weight
    if args.collision_weight is not None and cost != "tov+collision":
        raise InputError("--collision-weight", "", "only used with --cost tov+collision")
    if not (np.isfinite(collision_weight) and collision_weight >= 0):
        raise InputError("--collision-weight", "", f"must be finite and ≥ 0, got {collision_weight}")
    d_safe = DEFAULT_D_SAFE if args.d_safe is None else args.d_safe
    if not (np.isfinite(d_safe) and d_safe > 0):
        raise InputError("--d-safe", "", f"must be > 0 (m), got {d_safe}")
    return cost, collision_weight, d_safe


def _default_q0(args, urdf: str, default_robot: str, evaluator: Evaluator) -> np.ndarray:
    """``--q0``, or the scene's top grasp for a packaged robot (the Viper's for a scene of its own)."""
    if args.q0 is not None:
        return evaluator.check(parse_numbers(args.q0, "--q0"), "--q0", "")
    if args.scene != ORIGINAL:
        if Path(urdf).resolve() == Path(default_robot).resolve() and args.tip == DEFAULT_TIP:
            return Scene.load(args.scene).arm_seed_configuration
        raise InputError("--q0", "", f"required with --scene {args.scene} for this robot "
                                     f"(the scene's arm configuration is the {DEFAULT_URDF}'s)")
    top = packaged_top_grasp(urdf, args.tip)
    if top is not None:
        return top
    raise InputError("--q0", "", "required with --urdf/--tip (the default is for the packaged robot)")


def best_grasps(evaluator: Evaluator, model: ObjectModel, seed: np.ndarray, random_starts: int = 0,
                workers: int | None = None) -> dict[str, Any]:
    """The suggestion (best grasp and runners-up) with the TOV figures of each, as JSON."""
    setup = evaluator.setup
    search_setup = SearchSetup(setup.urdf, setup.tip, evaluator.problem.path, setup.samples, model,
                               tuple(float(x) for x in seed), SearchSettings(random_starts=random_starts))
    with native_stderr_silenced():  # workers parse the URDF again
        suggestion = suggest(search_setup, workers)
    ranked = [] if suggestion.best is None else [suggestion.best, *suggestion.runners_up]
    records = []
    for descent in ranked:
        record = evaluator.evaluate(Candidate(descent.face, descent.q_start))
        del record["name"]
        records.append({**descent.summary(), **record})
    # The figures are those of a fresh evaluation (continuation IK from q0): it may differ from
    # the descent's warm-started H in the last digits, so the order is that of the figures shown.
    records = [{"rank": i, **record} for i, record in enumerate(sorted(records, key=lambda r: r["H"]), start=1)]
    return {
        "path": setup.path, "samples": setup.samples, "gradient_method": setup.gradient,
        "starts": len(suggestion.descents), "rejected": suggestion.rejected,
        "best": records[0] if records else None, "runners_up": records[1:],
    }


def _result_text(record: dict[str, Any], setup: Setup) -> str:
    def number(value: float | None, unit: str = "") -> str:
        return "inf" if value is None else f"{value:.6g}{unit}"

    lines = [
        f"robot {Path(setup.urdf).name} (tip {setup.tip}), path {setup.path}, {record['samples']} samples",
        f"q0                       {format_vector(record['q0'])}",
        f"grasp position (m)       {format_vector(record['grasp']['position'])}",
        f"grasp quaternion xyzw    {format_vector(record['grasp']['quaternion_xyzw'])}",
        f"status                   {record['status']}" + (f" ({record['message']})" if record["message"] else ""),
        f"H                        {number(record['H'])}",
        *([f"cost ({record['cost_name']})".ljust(25) + number(record["cost"])] if record["cost_name"] != "tov" else []),
        f"a_min / a_mean           {record['a_min']:.6g} / {record['a_mean']:.6g}",
        f"joint velocity integral  {number(record['joint_velocity_integral'])}",
    ]
    if "min_clearance" in record:
        collision = record["terms"].get("collision")
        if collision is not None:
            lines.append(f"collision C              {number(collision)}")
        lines.append(f"min clearance            {number(record['min_clearance'], ' m')}")
    gradient = record["gradient_body"]
    if gradient is None:
        lines.append(f"gradient ({setup.gradient})          none (no joint path)")
    else:
        translation, rotation = np.array(gradient[:3]), np.array(gradient[3:])
        lines.append(f"gradient translation     {format_vector(translation)}  "
                     f"|{np.linalg.norm(translation):.4g}| per m")
        lines.append(f"gradient rotation        {format_vector(rotation)}  |{np.linalg.norm(rotation):.4g}| per rad")
        what = "dH/dξ" if setup.cost == TOV else f"d({setup.cost})/dξ"
        method = setup.gradient if setup.cost in (TOV, "tov+collision") else "exact"  # H's is --gradient
        lines.append(f"  ({method} gradient {what} in the gripper frame, ξ = (δv, δω))")
    if "gradient_nullspace" in record:
        lines.append(f"null-space gradient      {format_vector(record['gradient_nullspace'])}  per rad of q0")
    return "\n".join(lines)


def _ranking_text(records: list[dict[str, Any]], setup: Setup) -> str:
    width = max(len("name"), *(len(record["name"]) for record in records))
    lines = [f"robot {Path(setup.urdf).name} (tip {setup.tip}), path {setup.path}, "
             f"{setup.samples} samples, {setup.gradient} gradient; "
             f"ranked by {'H' if setup.cost == 'tov' else setup.cost}",
             f"{'rank':>4}  {'name':<{width}}  {'H':>10}  {'cost':>10}  {'a_min':>8}  {'|grad|':>9}  status"]

    def number(value: float | None) -> str:
        return "inf" if value is None else format(value, ".6g")

    for record in records:
        gradient = record["gradient_body"]
        lines.append(
            f"{record['rank']:>4}  {record['name']:<{width}}  "
            f"{number(record['H']):>10}  {number(record['cost']):>10}  {record['a_min']:>8.4f}  "
            f"{'-' if gradient is None else format(float(np.linalg.norm(gradient)), '.4g'):>9}  "
            f"{record['status']}" + (f" ({record['message']})" if record["message"] else ""))
    return "\n".join(lines)


def _best_text(report: dict[str, Any], setup: Setup) -> str:
    lines = [f"robot {Path(setup.urdf).name} (tip {setup.tip}), path {setup.path}, {setup.samples} samples, "
             f"object {report['object']}: {report['starts']} starts, {report['rejected']} rejected"]
    if report["best"] is None:
        lines.append("no admissible grasp has a feasible joint path along the path")
        return "\n".join(lines)
    lines.append(f"{'rank':>4}  {'face':<4}  {'u':>8}  {'v':>8}  {'roll':>8}  {'standoff':>8}  {'turn':>8}  "
                 f"{'H':>10}  {'a_min':>8}  status")
    for record in [report["best"], *report["runners_up"]]:
        lines.append(f"{record['rank']:>4}  {record['face']:<4}  {record['u']:>+8.4f}  {record['v']:>+8.4f}  "
                     f"{record['roll']:>+8.4f}  {record['standoff']:>+8.4f}  {record['turn']:>+8.4f}  "
                     f"{record['H']:>10.6g}  "
                     f"{record['a_min']:>8.4f}  {record['status']}")
    best = report["best"]
    lines.append(f"best q0 {format_vector(best['q0'])}")
    lines.append(f"best grasp position (m) {format_vector(best['grasp']['position'])}, "
                 f"quaternion xyzw {format_vector(best['grasp']['quaternion_xyzw'])}")
    lines.append("  (u, v: tool point on the face [m]; roll about the face normal [rad]; "
                 "standoff from the face plane [m]; turn about the closing axis, gripper y [rad])")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
