"""The cue's shaping beyond the paper: which term renders, with which gains, and its validation."""
from __future__ import annotations

import numpy as np
import pytest

from tov_shared_control.grasps.grasp_set import ObjectModel
from tov_shared_control.geometry.lie import exp6
from tov_shared_control.nodes.tov_cue import SPECS
from tov_shared_control.grasps.scene import TOP_GRASP
from tov_shared_control.teleop.shaping import (SOURCE_ADMISSIBLE, SOURCE_GRADIENT, SOURCE_SUGGESTION, CueShaping)

BOX = ObjectModel.load("box")
OFF_SET = TOP_GRASP @ exp6(np.array([0.0, 0.0, 0.04, 0.0, 0.0, 0.0]))  # 4 cm above the top face's grasps
GRADIENT = np.array([0.3, -0.2, 0.5, 0.05, 0.0, -0.1])
SUGGESTION = TOP_GRASP @ exp6(np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.2]))


def test_the_paper_cue_is_the_gradient_itself():
    shaping = CueShaping()
    assert shaping.paper
    shaped, source = shaping.shape(BOX, OFF_SET, GRADIENT, None)
    assert shaped is GRADIENT and source == SOURCE_GRADIENT
    assert shaping.shape(BOX, OFF_SET, None, None) == (None, SOURCE_GRADIENT)


def test_admissible_projects_and_pulls_back_with_its_gains():
    shaping = CueShaping(constraint="admissible", pull_gain=50.0, pull_limit=0.02, boundary_gain=10.0)
    shaped, source = shaping.shape(BOX, OFF_SET, GRADIENT, None)
    assert source == SOURCE_ADMISSIBLE
    expected = BOX.cue_gradient(OFF_SET, GRADIENT, 50.0, 0.02, 10.0).gradient
    assert np.array_equal(shaped, expected) and not np.allclose(shaped, GRADIENT)
    assert shaping.shape(BOX, OFF_SET, None, None) == (None, SOURCE_GRADIENT)  # nothing to project


def test_a_known_suggestion_takes_over_even_without_a_gradient():
    shaping = CueShaping(constraint="admissible", suggest="global", suggestion_gain=30.0, suggestion_limit=0.01)
    for gradient in (GRADIENT, None):
        shaped, source = shaping.shape(BOX, OFF_SET, gradient, SUGGESTION)
        assert source == SOURCE_SUGGESTION
        assert np.array_equal(shaped, BOX.spring(OFF_SET, SUGGESTION, 30.0, 0.01))


def test_the_node_declares_the_core_defaults():
    defaults = {spec.name: spec.default for spec in SPECS}
    core = CueShaping()
    for name in ("constraint", "suggest", "object", "pull_gain", "pull_limit", "boundary_gain",
                 "suggestion_gain", "suggestion_limit"):
        assert defaults[name] == getattr(core, name), name


@pytest.mark.parametrize("field, value", [("constraint", "cone"), ("suggest", "local"), ("pull_gain", -1.0),
                                          ("pull_limit", 0.0), ("suggestion_limit", -0.1),
                                          ("boundary_gain", float("nan"))])
def test_bad_settings_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"^{field}: "):
        CueShaping(**{field: value})
