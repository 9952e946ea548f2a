"""One interface for the grasp costs: TOV, and the costs added beside it (docs/design.md §9).

A cost is a named combination of *terms*. Every term is a function ``C_k(X)`` of the grasp
``X = oTg`` with its gradient ``∇C_k = dC_k/dξ`` for the right perturbation ``X ← X exp(ξ)``
(docs/design.md §2). The kinds:

    tov        C(X) = H(X)                                  (eqs. 5–7)
    <term>     C(X) = C_term(X)                             (any registered term, e.g. effort)
    weighted   C(X) = Σ_k w_k C_k(X) / C_k⁰,   ∇C = Σ_k (w_k / C_k⁰) ∇C_k
    a+b+…      C(X) = Σ_k w_k C_k(X),          ∇C = Σ_k w_k ∇C_k   (a plain sum, e.g. tov+collision)

A sum names its terms (``tov+collision``: ``H + w_c C``); its weights default to 1 and carry
the units (no normalisers). ``weighted`` takes its terms and weights ``w_k`` from ``CostSpec.weights`` (default
``tov: 1, effort: 1``, i.e. ``H/H₀ + w·E/E₀``). The normalisers ``C_k⁰`` make the terms
dimensionless and comparable: given explicitly (``CostSpec.normalisers``) or, by default,
frozen at the first grasp the cost evaluates with a joint path (in the cue: the operator's
grasp when the path arrives), i.e. ``C_k⁰ = C_k(X₀)``. They are constants afterwards, so the
gradient is exact; a new :class:`Cost` (a new path) takes new normalisers.

Every evaluation first solves the TOV problem (:class:`.tov.TOVProblem`): its joint path, its
status (an infeasible grasp is a result, not an error) and its joint-limit violation gradient
are shared by all kinds, so the cue renders every kind the same way (:func:`.cue.descent_gradient`
reads ``status``, ``gradient`` and ``limit_gradient`` of a :class:`CostResult`). ``H`` is always
reported, whatever the kind.

A term implements the interface of :mod:`.term` and knows nothing of this registry, which
lists the terms the package ships with (:mod:`.effort`, :mod:`.collision`); a new term is
added by :func:`register_term` with a factory ``CostContext → CostTerm``; its settings travel
in ``CostContext.settings[name]``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Callable, Mapping

import numpy as np

from .collision import CollisionTerm
from .effort import EffortTerm
from ..geometry.ik import JointPath
from ..geometry.kinematics import RobotModel
from ..geometry.lie import exp6
from ..geometry.path import ObjectPath
from .term import CostContext, CostTerm, TermValue
from .tov import TOVProblem, TOVResult

TOV = "tov"
WEIGHTED = "weighted"
SUM = "+"
DEFAULT_WEIGHTS: Mapping[str, float] = MappingProxyType({"tov": 1.0, "effort": 1.0})


TermFactory = Callable[[CostContext], CostTerm]
# The terms the package ships with; register_term adds a user's own.
_TERMS: dict[str, TermFactory] = {EffortTerm.name: EffortTerm, CollisionTerm.name: CollisionTerm}


def register_term(name: str, factory: TermFactory) -> None:
    """Make ``name`` a cost kind and a term of ``weighted``."""
    if name in (TOV, WEIGHTED) or not name.isidentifier():
        raise ValueError(f"cannot register a cost term named {name!r}")
    _TERMS[name] = factory


def term_names() -> tuple[str, ...]:
    """``tov`` (built in: :class:`Cost` solves it for every kind) and the registered terms."""
    return (TOV,) + tuple(_TERMS)


def cost_kinds() -> tuple[str, ...]:
    """Every name :meth:`CostSpec.parse` accepts."""
    return term_names() + (WEIGHTED,)


@dataclass(frozen=True)
class CostSpec:
    """Which cost: ``kind`` and, for ``weighted``, the weights ``w_k`` and normalisers ``C_k⁰``."""

    kind: str = TOV
    weights: Mapping[str, float] = field(default_factory=dict)
    normalisers: Mapping[str, float] | None = None

    @classmethod
    def parse(cls, kind: str, weights: Mapping[str, float] | None = None,
              normalisers: Mapping[str, float] | None = None, source: str = "cost") -> "CostSpec":
        """A checked spec, or a ``ValueError`` naming ``source`` (a parameter or option)."""
        if isinstance(kind, str) and SUM in kind:
            return cls._sum(kind, weights, normalisers, source)
        if kind not in cost_kinds():
            raise ValueError(f"{source}: unknown cost {kind!r} (expected one of {', '.join(cost_kinds())}, "
                             f"or a sum of terms such as tov+{term_names()[-1]})")
        if kind != WEIGHTED:
            if weights or normalisers:
                raise ValueError(f"{source}: weights and normalisers apply to the weighted cost only")
            return cls(kind, MappingProxyType({kind: 1.0}), MappingProxyType({kind: 1.0}))
        weights = dict(DEFAULT_WEIGHTS if weights is None else weights)
        if not weights:
            raise ValueError(f"{source}: the weighted cost needs at least one weighted term")
        for name, weight in weights.items():
            if name not in term_names():
                raise ValueError(f"{source}: unknown cost term {name!r} (terms: {', '.join(term_names())})")
            if not (np.isfinite(weight) and weight >= 0.0):
                raise ValueError(f"{source}: weight of {name} must be finite and ≥ 0, got {weight}")
        if normalisers is not None:
            normalisers = dict(normalisers)
            if set(normalisers) != set(weights):
                raise ValueError(f"{source}: normalisers must name the weighted terms {sorted(weights)}")
            for name, value in normalisers.items():
                if not (np.isfinite(value) and value > 0.0):
                    raise ValueError(f"{source}: normaliser of {name} must be finite and > 0, got {value}")
            normalisers = MappingProxyType(normalisers)
        return cls(kind, MappingProxyType(weights), normalisers)

    @classmethod
    def _sum(cls, kind: str, weights: Mapping[str, float] | None, normalisers: Mapping[str, float] | None,
             source: str) -> "CostSpec":
        """``a+b+…``: ``Σ w_k C_k`` with unit normalisers (module docstring)."""
        terms = kind.split(SUM)
        unknown = [name for name in terms if name not in term_names()]
        if unknown or len(set(terms)) != len(terms):
            raise ValueError(f"{source}: {kind!r} is not a sum of distinct terms (terms: {', '.join(term_names())})")
        if normalisers:
            raise ValueError(f"{source}: a sum has no normalisers (its weights carry the units)")
        weights = dict(weights or {})
        if set(weights) - set(terms):
            raise ValueError(f"{source}: weights name terms that are not in {kind!r}: "
                             f"{sorted(set(weights) - set(terms))}")
        full = {name: float(weights.get(name, 1.0)) for name in terms}
        for name, weight in full.items():
            if not (np.isfinite(weight) and weight >= 0.0):
                raise ValueError(f"{source}: weight of {name} must be finite and ≥ 0, got {weight}")
        return cls(kind, MappingProxyType(full), MappingProxyType(dict.fromkeys(terms, 1.0)))

    @property
    def terms(self) -> tuple[str, ...]:
        return tuple(self.weights)


@dataclass
class CostResult:
    """A cost at one grasp. ``value`` is ``inf`` and ``gradient`` ``None`` without a joint path."""

    kind: str
    value: float
    gradient: np.ndarray | None
    status: str
    message: str
    tov: TOVResult
    terms: dict[str, TermValue]

    # The TOV figures every kind reports (the cue's diagnostics and markers read them).
    @property
    def H(self) -> float:
        return self.tov.H

    @property
    def grasp(self) -> np.ndarray:
        return self.tov.grasp

    @property
    def limit_gradient(self) -> np.ndarray | None:
        return self.tov.limit_gradient

    @property
    def joint_path(self) -> JointPath:
        return self.tov.joint_path

    @property
    def ik_ok(self) -> bool:
        return self.tov.ik_ok

    @property
    def a_min(self) -> float:
        return self.tov.a_min

    @property
    def joint_velocity_integral(self) -> float:
        return self.tov.joint_velocity_integral

    def summary(self) -> dict:
        """JSON-ready figures: the TOV summary, then ``cost_name``, ``cost``, ``gradient_body``
        (dC/dξ; dH/dξ for ``tov``) and each term's value."""
        def number(x: float) -> float | None:
            return float(x) if np.isfinite(x) else None

        out = self.tov.summary()
        out.update({
            "cost_name": self.kind,
            "cost": number(self.value),
            "gradient_body": None if self.gradient is None else [float(x) for x in self.gradient],
            "terms": {name: number(term.value) for name, term in self.terms.items()},
        })
        return out


class Cost:
    """A :class:`CostSpec` evaluated on one robot, path and sample count."""

    def __init__(self, spec: CostSpec, problem: TOVProblem, settings: Mapping[str, Any] | None = None):
        self.spec = spec
        self.problem = problem
        context = CostContext(problem, dict(settings or {}))
        self._terms: dict[str, CostTerm] = {name: _TERMS[name](context) for name in spec.terms if name != TOV}
        self.normalisers: dict[str, float] | None = None if spec.normalisers is None else dict(spec.normalisers)

    @classmethod
    def build(cls, spec: CostSpec, robot: RobotModel, path: ObjectPath, samples: int = 100,
              settings: Mapping[str, Any] | None = None) -> "Cost":
        return cls(spec, TOVProblem(robot, path, samples), settings)

    @property
    def kind(self) -> str:
        return self.spec.kind

    def grasp_at(self, q: np.ndarray) -> np.ndarray:
        return self.problem.grasp_at(q)

    def evaluate(self, grasp: np.ndarray, q_start: np.ndarray, gradient: str = "exact",
                 warm_start: CostResult | None = None) -> CostResult:
        """The cost of ``grasp`` with the joint path starting at ``q_start``.

        ``gradient``: ``none``, or the TOV gradient mode (``exact``, ``paper``, ``fd``) when
        H is a term; every other term's gradient is exact. ``warm_start``: the result of a
        nearby grasp (the previous haptic cycle).
        """
        wants_gradient = gradient != "none"
        uses_tov = TOV in self.spec.weights
        tov = self.problem.evaluate(grasp, q_start, gradient if uses_tov else "none",
                                    warm_start=None if warm_start is None else warm_start.tov)
        if wants_gradient and not uses_tov and tov.status == "joint_limits":
            tov.limit_gradient = self.problem.limit_gradient(tov.joint_path)
        values: dict[str, TermValue] = {}
        if uses_tov:
            values[TOV] = TermValue(tov.H, tov.gradient, tov.status, tov.message)
        for name, term in self._terms.items():
            if not np.isfinite(tov.H):
                values[name] = TermValue(np.inf, None, tov.status, tov.message)
                continue
            previous = None if warm_start is None else warm_start.terms.get(name)
            values[name] = term.evaluate(tov.grasp, q_start, tov, previous, wants_gradient)
        value, combined = self._combine(values, wants_gradient)
        status, message = tov.status, tov.message
        failed = [term for name, term in values.items() if name != TOV and term.status != "ok"]
        if status == "ok" and failed:
            status, message = failed[0].status, failed[0].message
        return CostResult(self.kind, value, combined, status, message, tov, values)

    def finite_difference_gradient(self, grasp: np.ndarray, q_start: np.ndarray, base: CostResult,
                                   step: float = 1e-6) -> np.ndarray | None:
        """Central differences of ``C(X exp(±ε e_i))``, each warm-started from ``base``."""
        gradient = np.empty(6)
        for i in range(6):
            xi = np.zeros(6)
            xi[i] = step
            plus = self.evaluate(grasp @ exp6(xi), q_start, "none", base).value
            minus = self.evaluate(grasp @ exp6(-xi), q_start, "none", base).value
            gradient[i] = (plus - minus) / (2 * step)
        return gradient if np.all(np.isfinite(gradient)) else None

    def _combine(self, values: dict[str, TermValue], wants_gradient: bool) -> tuple[float, np.ndarray | None]:
        if not all(np.isfinite(term.value) for term in values.values()):
            return np.inf, None
        if self.normalisers is None:
            self.normalisers = {name: _normaliser(name, term.value) for name, term in values.items()}
        scales = {name: self.spec.weights[name] / self.normalisers[name] for name in values}
        value = float(sum(scales[name] * term.value for name, term in values.items()))
        if not wants_gradient or any(term.gradient is None for term in values.values()):
            return value, None
        return value, sum(scales[name] * term.gradient for name, term in values.items())


def _normaliser(name: str, value: float) -> float:
    if not value > 0.0:
        raise ValueError(f"cost normaliser of {name}: the reference value {value} is not > 0; give normalisers")
    return float(value)
