"""The interface of a cost term (docs/design.md §9): what a term returns and what it is built from.

A term is a function ``C_k(X)`` of the grasp ``X = oTg`` with its gradient ``∇C_k = dC_k/dξ``
for the right perturbation ``X ← X exp(ξ)`` (docs/design.md §2), evaluated on the TOV joint
path of the same grasp. The terms (:mod:`.effort`, :mod:`.collision`, a user's own) depend
on this module only; :mod:`.registry` knows them and combines them into a cost.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol

import numpy as np

from .tov import TOVProblem, TOVResult


@dataclass(frozen=True)
class TermValue:
    """One term at one grasp: ``value`` (inf when undefined), ``gradient`` (6,) or ``None``."""

    value: float
    gradient: np.ndarray | None = None
    status: str = "ok"
    message: str = ""
    detail: Any = field(default=None, repr=False, compare=False)
    """Term-specific data (e.g. the effort's torques), and the warm start of the next call."""


class CostTerm(Protocol):
    """A cost term ``C_k(X)``; ``tov`` is the TOV result of the same grasp (its joint path)."""

    name: str

    def evaluate(self, grasp: np.ndarray, q_start: np.ndarray, tov: TOVResult,
                 warm_start: TermValue | None, gradient: bool) -> TermValue: ...


@dataclass(frozen=True)
class CostContext:
    """What a term factory may use: the TOV problem (robot, path, samples) and its settings."""

    problem: TOVProblem
    settings: Mapping[str, Any] = field(default_factory=dict)

    def setting(self, term: str, default: Any = None) -> Any:
        return self.settings.get(term, default)
