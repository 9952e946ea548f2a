"""The globally best admissible grasp: multi-start descent of H over the admissible set.

Parsa et al. (CASE 2020) found that showing the operator the globally best grasp shortens
reach-to-grasp time compared with the local gradient alone. This module finds it over the
set of :mod:`.grasp_set`.

A start is a chart of the set and parameters ``p = (u, v, φ, d, ψ)`` in it. Its grasp is
``X(p)``; the arm configuration holding it at ``s = 0`` is the Newton IK solution
(:meth:`.PathIK.newton`) from a seed configuration (the scene's top-grasp configuration by
default; joints whose range spans a full turn are then moved by whole turns to the middle
of their range), and starts whose IK fails or whose joint path is not feasible (``status != ok``)
are rejected. From each start, projected gradient descent in ``p``:

    g = dH/dp = Tᵀ ∇H            (∇H exact, :meth:`.TOVProblem.evaluate`; T of :mod:`.grasp_set`)
    d = −G⁻¹ g on the tangent cone (:meth:`.ObjectModel.descent_step`)
    p⁺ = clip(p + α d)           with Armijo backtracking  H(p⁺) ≤ H(p) + σ gᵀ(p⁺ − p)

where α is chosen so that the trial step has W-length ``step`` (doubled after an accepted
step, halved after a rejected one; an infeasible trial counts as rejected). Each new grasp's
configuration is the Newton solution from the previous one (the same IK branch), and the
previous TOV result warm-starts the next. It stops when the cone gradient ``|d|_G`` or the
step length falls below its tolerance, or after ``max_iterations``. Distinct end points
(W-distance ``> distinct``) are ranked by H: the best is the suggestion, the others its
runners-up. Starts run in parallel over the cores (one worker process per core, each
building its own robot and problem once).

Another cost (:mod:`..costs.registry`, e.g. ``tov+collision``: ``H + w_c C``, docs/design.md §10) is
minimised the same way when the setup names it (``SearchSetup.cost``): then ``H`` above, and
``Descent.H``, stand for that cost's value and ∇H for its gradient (Parsa et al.'s second
architecture: the suggested grasp is the one best for a collision-free post-grasp motion).
"""
from __future__ import annotations

import math
import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing.context import BaseContext
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..costs.registry import TOV, Cost, CostResult, CostSpec
from .grasp_set import PARAMETERS, Chart, ObjectModel
from ..geometry.kinematics import RobotModel
from ..geometry.path import ObjectPath
from .scene import TOP_GRASP_Q
from ..costs.tov import TOVProblem


TIE_DECIMALS = 9


@dataclass(frozen=True)
class SearchSettings:
    """Tolerances and sizes of the descent."""

    step: float = 0.02
    """W-length of the first trial step [m]."""
    min_step: float = 1e-5
    """Stop when the accepted step is shorter than this [m]."""
    gradient_tolerance: float = 1e-4
    """Stop when the cone gradient ``|d|_G`` is below this [units of H per m]."""
    max_iterations: int = 60
    armijo: float = 1e-4
    distinct: float = 0.005
    """End points closer than this (W-distance, m) are the same local minimum."""
    random_starts: int = 0
    """Random starts per chart in addition to the deterministic ones."""
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("step", "min_step", "gradient_tolerance", "distinct"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.max_iterations < 0 or self.random_starts < 0:
            raise ValueError("max_iterations and random_starts must be ≥ 0")
        if not 0 < self.armijo < 1:
            raise ValueError(f"armijo must be in (0, 1), got {self.armijo}")


@dataclass(frozen=True)
class Start:
    chart: int  # index into ObjectModel.charts
    p: np.ndarray


@dataclass
class Descent:
    """Where one start ended. ``H`` (the minimised cost: H unless the setup names another) is
    inf and ``status`` says why when it was rejected."""

    start: Start
    p: np.ndarray
    H: float
    status: str
    iterations: int
    evaluations: int
    gradient_norm: float = math.inf
    grasp: np.ndarray | None = None
    q_start: np.ndarray | None = None
    face: str = ""
    closing_faces: str = ""

    def summary(self) -> dict:
        """JSON-ready: face, the face pair the fingers close on, parameters, H and how the descent went."""
        return {
            "face": self.face,
            "closing_faces": self.closing_faces,
            **{name: float(x) for name, x in zip(PARAMETERS, self.p)},
            "H": float(self.H) if math.isfinite(self.H) else None,
            "status": self.status,
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "cone_gradient_norm": float(self.gradient_norm) if math.isfinite(self.gradient_norm) else None,
        }


@dataclass
class Suggestion:
    """The best grasp, the other distinct local minima by H, and every start's outcome."""

    best: Descent | None
    runners_up: list[Descent]
    descents: list[Descent] = field(repr=False)

    @property
    def rejected(self) -> int:
        return sum(1 for d in self.descents if not math.isfinite(d.H))


@dataclass(frozen=True)
class SearchSetup:
    """Everything a worker needs to rebuild the search (picklable)."""

    urdf: str
    tip: str
    path: ObjectPath
    samples: int
    model: ObjectModel
    seed_q: tuple[float, ...] = tuple(TOP_GRASP_Q)
    settings: SearchSettings = SearchSettings()
    cost: str = TOV
    """The cost kind minimised (:meth:`.CostSpec.parse`)."""
    cost_weights: tuple[tuple[str, float], ...] = ()
    cost_settings: tuple[tuple[str, Any], ...] = ()
    """The terms' settings (``CostContext.settings`` as pairs), e.g. the collision scene."""

    def objective(self, problem: TOVProblem) -> Cost:
        weights = dict(self.cost_weights) or None
        return Cost(CostSpec.parse(self.cost, weights, source="suggestion cost"), problem, dict(self.cost_settings))


class GraspSearch:
    """Descent of H over the admissible set of ``model`` for one problem (module docstring)."""

    def __init__(self, problem: TOVProblem, model: ObjectModel, seed_q: np.ndarray = TOP_GRASP_Q,
                 settings: SearchSettings = SearchSettings(), objective: Cost | None = None):
        self.problem = problem
        self.objective = objective or Cost(CostSpec.parse(TOV), problem)
        self.model = model
        self.seed_q = problem.robot.check_configuration(seed_q, "seed_q")
        self.settings = settings
        self._start_pose = problem.path.pose(np.zeros(1))[0]  # rTo(0)

    @classmethod
    def from_setup(cls, setup: SearchSetup) -> "GraspSearch":
        robot = RobotModel.from_urdf(setup.urdf, setup.tip)
        problem = TOVProblem(robot, setup.path, setup.samples)
        return cls(problem, setup.model, np.array(setup.seed_q), setup.settings, setup.objective(problem))

    # -- configurations ------------------------------------------------------------------------
    def configuration(self, grasp: np.ndarray, seed: np.ndarray | None = None) -> np.ndarray | None:
        """Newton IK of the gripper at ``rTo(0)·grasp`` from ``seed`` (default: ``seed_q``);
        ``None`` if it does not converge or ends outside the joint limits."""
        seed = self.seed_q if seed is None else seed
        target = (self._start_pose @ grasp)[None]
        q, *_, converged, _ = self.problem.ik.newton(seed[None], target)
        if not converged[0]:
            return None
        q = _wrapped(q[0], self.problem.robot)
        return None if self.problem.robot.limit_violations(q).any() else q

    def evaluate(self, chart: Chart, p: np.ndarray, seed: np.ndarray | None = None,
                 warm_start: CostResult | None = None
                 ) -> tuple[CostResult | None, np.ndarray | None, np.ndarray | None]:
        """``(result, dH/dp, q_start)`` of ``X(p)``; ``(None, None, None)`` without an IK solution."""
        grasp = self.model.pose(chart, p)
        q = self.configuration(grasp, seed)
        if q is None:
            return None, None, None
        result = self.objective.evaluate(grasp, q, gradient="exact", warm_start=warm_start)
        if result.status != "ok" or result.gradient is None:
            return result, None, q
        return result, self.model.tangent(chart, grasp).T @ result.gradient, q

    # -- descent ---------------------------------------------------------------------------------
    def starts(self) -> list[Start]:
        """Per chart: its centre (for a whole-circle roll, at rolls 0, ±π/2, π), plus
        ``random_starts`` uniform samples (rolls uniform on the circle or the interval)."""
        rng = np.random.default_rng(self.settings.seed)
        starts = []
        for index, chart in enumerate(self.model.charts):
            finite = np.isfinite(chart.lower)  # a whole-circle roll: centre 0
            centre = 0.5 * (np.where(finite, chart.lower, 0.0) + np.where(finite, chart.upper, 0.0))
            rolls = [0.0, 0.5 * math.pi, math.pi, -0.5 * math.pi] if chart.circular else [centre[2]]
            for roll in rolls:
                p = centre.copy()
                p[2] = roll
                starts.append(Start(index, p))
            lower, upper = chart.lower.copy(), chart.upper.copy()
            if chart.circular:
                lower[2], upper[2] = -math.pi, math.pi
            for _ in range(self.settings.random_starts):
                starts.append(Start(index, rng.uniform(lower, upper)))
        return starts

    def descend(self, start: Start) -> Descent:
        """Projected gradient descent from ``start`` (module docstring)."""
        settings, model = self.settings, self.model
        chart = model.charts[start.chart]
        p = chart.clip(start.p)
        result, gradient, q = self.evaluate(chart, p)
        evaluations = 1
        if q is None:
            return Descent(start, p, math.inf, "unreachable", 0, evaluations, face=chart.face.name)
        if gradient is None:
            return Descent(start, p, math.inf, result.status, 0, evaluations, face=chart.face.name)
        metric = np.diag(model.parameter_metric())
        step_length = settings.step
        iterations, norm = 0, math.inf
        while iterations < settings.max_iterations:
            direction = model.descent_step(chart, p, gradient)
            norm = float(np.sqrt(direction @ (metric * direction)))
            if norm <= settings.gradient_tolerance:
                break
            iterations += 1
            accepted = False
            while step_length >= settings.min_step:
                trial = chart.clip(p + (step_length / norm) * direction)
                moved = trial - p
                trial_result, trial_gradient, trial_q = self.evaluate(chart, trial, q, result)
                evaluations += 1
                if (trial_gradient is not None
                        and trial_result.value <= result.value + settings.armijo * float(gradient @ moved)):
                    p, result, gradient, q = trial, trial_result, trial_gradient, trial_q
                    accepted = True
                    step_length *= 2.0
                    break
                step_length *= 0.5
            if not accepted:
                break
        return Descent(start, p, result.value, "ok", iterations, evaluations, norm, model.pose(chart, p), q,
                       chart.face.name, chart.closing_faces)


def _wrapped(q: np.ndarray, robot: RobotModel) -> np.ndarray:
    """Joints whose range spans a full turn, moved by whole turns into ``mid ± π`` (the same
    gripper pose, with the most room on both sides for the path to turn the joint)."""
    q = q.copy()
    full = robot.upper - robot.lower >= 2 * math.pi
    middle = 0.5 * (robot.upper + robot.lower)
    q[full] = middle[full] + np.mod(q[full] - middle[full] + math.pi, 2 * math.pi) - math.pi
    return q


# Worker processes: one GraspSearch each, built once.
_worker: GraspSearch | None = None


def _start_worker(setup: SearchSetup) -> None:
    global _worker
    _worker = GraspSearch.from_setup(setup)


def _descend_in_worker(start: Start) -> Descent:
    assert _worker is not None
    return _worker.descend(start)


def rank(descents: list[Descent], model: ObjectModel, distinct: float) -> Suggestion:
    """Feasible end points by increasing H, one per local minimum (``distinct``). Values of H
    that agree to ``TIE_DECIMALS`` decimals are ties (e.g. rolls about the approach axis, to
    which H is blind when the tool point is on the last joint's axis), kept in start order,
    so the same search gives the same suggestion in any process."""
    order = {id(d): i for i, d in enumerate(descents)}
    feasible = sorted((d for d in descents if math.isfinite(d.H)),
                      key=lambda d: (round(d.H, TIE_DECIMALS), order[id(d)]))
    minima: list[Descent] = []
    for descent in feasible:
        if all(model.distance(descent.grasp, kept.grasp) > distinct for kept in minima):
            minima.append(descent)
    return Suggestion(minima[0] if minima else None, minima[1:], descents)


def suggest(setup: SearchSetup, workers: int | None = None, starts: list[Start] | None = None,
            mp_context: BaseContext | None = None) -> Suggestion:
    """The best admissible grasp from every start, over ``workers`` processes (default: the
    cores; ``1``: in this process, unless ``mp_context`` is given: then always in worker
    processes started by it)."""
    search = GraspSearch.from_setup(setup)
    starts = search.starts() if starts is None else starts
    workers = max(1, min(workers or os.cpu_count() or 1, len(starts)))
    if workers == 1 and mp_context is None:
        descents = [search.descend(start) for start in starts]
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp_context, initializer=_start_worker,
                                 initargs=(setup,)) as pool:
            descents = list(pool.map(_descend_in_worker, starts))
    return rank(descents, setup.model, setup.settings.distinct)


class BackgroundSuggestion:
    """:func:`suggest` off the caller's thread and process, for a node's control loop.

    :meth:`request` starts a search (the worker processes are *spawned*, never forked from a
    process whose middleware threads are running) and returns at once; the thread that waits
    for it holds no GIL while the processes compute. :meth:`latest` is the result of the
    newest request once it is done (``None`` before); a result of an older request that
    finishes later is dropped. ``error`` is the message of a search that raised.
    """

    def __init__(self, workers: int = 1):
        self.workers = workers
        self._lock = threading.Lock()
        self._generation = 0
        self._result: Suggestion | None = None
        self.error: str | None = None
        self._threads: list[threading.Thread] = []

    @property
    def generation(self) -> int:
        return self._generation

    def request(self, setup: SearchSetup) -> int:
        """Start a search; its generation number (results of older ones are dropped)."""
        with self._lock:
            self._generation += 1
            generation = self._generation
            self._result, self.error = None, None
        thread = threading.Thread(target=self._run, args=(setup, generation), daemon=True,
                                  name=f"suggestion-{generation}")
        self._threads = [t for t in self._threads if t.is_alive()] + [thread]
        thread.start()
        return generation

    def cancel(self) -> None:
        """Forget the running search (its result will be dropped)."""
        with self._lock:
            self._generation += 1
            self._result, self.error = None, None

    def latest(self) -> Suggestion | None:
        with self._lock:
            return self._result

    def busy(self) -> bool:
        return any(t.is_alive() for t in self._threads)

    def join(self, timeout: float) -> None:
        """Wait up to ``timeout`` s in total for the running searches."""
        end = time.monotonic() + timeout
        for thread in self._threads:
            thread.join(max(0.0, end - time.monotonic()))

    def _run(self, setup: SearchSetup, generation: int) -> None:
        try:
            result, error = suggest(setup, self.workers, mp_context=multiprocessing.get_context("spawn")), None
        except Exception as failure:  # reported, never raised into the caller's loop
            result, error = None, f"{type(failure).__name__}: {failure}"
        with self._lock:
            if generation == self._generation:
                self._result, self.error = result, error
