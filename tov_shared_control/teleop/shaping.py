"""What the cue renders beyond the paper: ∇H kept on the object's admissible grasps, or a
spring to the suggested grasp (docs/design.md §2; the set and its maths: :mod:`.grasp_set`).

The paper renders the descent gradient as it is. :class:`CueShaping` chooses, for one grasp
``X = oTg`` and its descent gradient ``g`` (:func:`.cue.descent_gradient`):

- a ``suggestion`` ``X*`` is known (``suggest = global``, once the search has finished): the
  bounded spring :meth:`~.grasp_set.ObjectModel.spring` towards it (``suggestion_gain``,
  ``suggestion_limit``). It needs no local gradient, so it also guides out of grasps whose
  path has no joint solution;
- else ``constraint = admissible``: :meth:`~.grasp_set.ObjectModel.cue_gradient`, ``g``
  projected onto the admissible set plus a bounded pull back to it (``pull_gain``,
  ``pull_limit``), the push towards a bound capped at ``boundary_gain`` times the clearance;
- else ``g`` itself (the paper's cue).

The node (``tov_cue``) and the in-process simulation call the same :meth:`CueShaping.shape`
with the same defaults, so the two backends render the same cue.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..grasps.grasp_set import ObjectModel

CONSTRAINTS = ("none", "admissible")
SUGGEST = ("off", "global")

SOURCE_SUGGESTION = "suggestion"
SOURCE_GRADIENT = "gradient"
SOURCE_ADMISSIBLE = "admissible"


@dataclass(frozen=True)
class CueShaping:
    """The shaping parameters (the ``tov_cue`` parameters of the same names and defaults)."""

    constraint: str = "none"
    suggest: str = "off"
    object: str = "box"
    pull_gain: float = 100.0
    pull_limit: float = 0.05
    boundary_gain: float = 1000.0
    suggestion_gain: float = 100.0
    suggestion_limit: float = 0.05

    def __post_init__(self) -> None:
        if self.constraint not in CONSTRAINTS:
            raise ValueError(f"constraint: expected one of {'|'.join(CONSTRAINTS)}, got {self.constraint!r}")
        if self.suggest not in SUGGEST:
            raise ValueError(f"suggest: expected one of {'|'.join(SUGGEST)}, got {self.suggest!r}")
        for name in ("pull_gain", "boundary_gain", "suggestion_gain"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name}: must be ≥ 0, got {getattr(self, name)}")
        for name in ("pull_limit", "suggestion_limit"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")

    @property
    def paper(self) -> bool:
        """The paper's cue: ∇H as it is."""
        return self.constraint == "none" and self.suggest == "off"

    def shape(self, model: ObjectModel, grasp: np.ndarray, gradient: np.ndarray | None,
              suggestion: np.ndarray | None) -> tuple[np.ndarray | None, str]:
        """``(what the cue renders, its source)`` for the grasp ``oTg`` with descent gradient
        ``gradient`` (None: none this cycle) and the suggested grasp (None: not known yet); the
        source is :data:`SOURCE_SUGGESTION`, :data:`SOURCE_ADMISSIBLE` or :data:`SOURCE_GRADIENT`."""
        if suggestion is not None:
            return model.spring(grasp, suggestion, self.suggestion_gain, self.suggestion_limit), SOURCE_SUGGESTION
        if gradient is None or self.constraint == "none":
            return gradient, SOURCE_GRADIENT
        return (model.cue_gradient(grasp, gradient, self.pull_gain, self.pull_limit, self.boundary_gain).gradient,
                SOURCE_ADMISSIBLE)
