"""The cost interface (docs/design.md §9) against independent computations.

References: the TOV problem itself for ``tov`` (the interface must not change H or ∇H), central
finite differences of the combined cost over right perturbations of the grasp, and a term with a
closed-form value and gradient registered by the test.
"""
from __future__ import annotations

import numpy as np
import pytest

from test_tov import LIMIT_CASES, start_configuration
from tov_shared_control.costs import registry as costs
from tov_shared_control.costs.registry import Cost, CostSpec
from tov_shared_control.costs.term import TermValue
from tov_shared_control.teleop.cue import descent_gradient
from tov_shared_control.geometry.lie import exp6
from tov_shared_control.geometry.path import load_path
from tov_shared_control.grasps.scene import TOP_GRASP, TOP_GRASP_Q
from tov_shared_control.costs.tov import TOVProblem, relative_error

OFFSET = np.array([0.01, 0.02, -0.01, -0.1, 0.1, -0.3])


class ReachTerm:
    """``C(X) = 1 + |t|²/ℓ²`` (t: the grasp's translation): with ``δt = R δv``,
    ``∇_v C = 2 Rᵀ t / ℓ²`` and ``∇_ω C = 0``."""

    name = "reach"
    length = 0.05

    def __init__(self, context: costs.CostContext):
        self.calls = 0

    def evaluate(self, grasp, q_start, tov, warm_start, gradient):
        self.calls += 1
        t = grasp[:3, 3]
        value = 1.0 + t @ t / self.length ** 2
        derivative = np.concatenate([2.0 * grasp[:3, :3].T @ t / self.length ** 2, np.zeros(3)])
        return TermValue(value, derivative if gradient else None)


@pytest.fixture
def reach_term(monkeypatch):
    monkeypatch.setitem(costs._TERMS, "reach", ReachTerm)
    return "reach"


@pytest.fixture(scope="module")
def problem(viper):
    return TOVProblem(viper, load_path("t2"), samples=60)


@pytest.fixture(scope="module")
def scene(problem):
    grasp = TOP_GRASP @ exp6(OFFSET)
    return grasp, start_configuration(problem, grasp, TOP_GRASP_Q)


def central_differences(cost: Cost, grasp, q_start, step=1e-6) -> np.ndarray:
    base = cost.evaluate(grasp, q_start, "none")
    gradient = np.empty(6)
    for i in range(6):
        xi = np.zeros(6)
        xi[i] = step
        plus = cost.evaluate(grasp @ exp6(xi), q_start, "none", warm_start=base).value
        minus = cost.evaluate(grasp @ exp6(-xi), q_start, "none", warm_start=base).value
        gradient[i] = (plus - minus) / (2 * step)
    return gradient


def test_tov_cost_is_the_tov_problem(problem, scene):
    grasp, q_start = scene
    cost = Cost(CostSpec.parse("tov"), problem)
    result = cost.evaluate(grasp, q_start, "exact")
    reference = problem.evaluate(grasp, q_start, "exact")
    assert result.status == reference.status == "ok"
    assert result.value == reference.H == result.H
    np.testing.assert_array_equal(result.gradient, reference.gradient)
    summary = result.summary()
    assert summary["cost_name"] == "tov" and summary["cost"] == summary["H"] == reference.H
    assert summary["gradient_body"] == [float(x) for x in reference.gradient]
    assert relative_error(result.gradient, central_differences(cost, grasp, q_start)) < 1e-6


def test_weighted_cost_gradient_matches_finite_differences(problem, scene, reach_term):
    grasp, q_start = scene
    spec = CostSpec.parse("weighted", {"tov": 1.0, reach_term: 0.7})
    cost = Cost(spec, problem)
    reference = cost.evaluate(grasp, q_start, "exact")
    # The normalisers are the terms' values at the first grasp, frozen there.
    H0 = problem.evaluate(grasp, q_start).H
    C0 = 1.0 + grasp[:3, 3] @ grasp[:3, 3] / ReachTerm.length ** 2
    assert cost.normalisers == pytest.approx({"tov": H0, reach_term: C0}, rel=1e-12)
    assert reference.value == pytest.approx(1.0 + 0.7, rel=1e-12)
    moved = grasp @ exp6(np.array([0.01, -0.01, 0.005, 0.05, -0.02, 0.1]))
    result = cost.evaluate(moved, q_start, "exact", warm_start=reference)
    assert cost.normalisers == pytest.approx({"tov": H0, reach_term: C0}, rel=1e-12)
    assert result.value == pytest.approx(result.H / H0 + 0.7 * (1.0 + moved[:3, 3] @ moved[:3, 3]
                                                                 / ReachTerm.length ** 2) / C0, rel=1e-12)
    assert relative_error(result.gradient, central_differences(cost, moved, q_start)) < 1e-6
    assert result.summary()["terms"] == pytest.approx({"tov": result.H, reach_term: result.terms[reach_term].value})


def test_explicit_normalisers_are_used(problem, scene, reach_term):
    grasp, q_start = scene
    cost = Cost(CostSpec.parse("weighted", {"tov": 2.0, reach_term: 0.5}, {"tov": 4.0, reach_term: 8.0}), problem)
    result = cost.evaluate(grasp, q_start, "exact")
    reach = result.terms[reach_term]
    assert result.value == pytest.approx(2.0 * result.H / 4.0 + 0.5 * reach.value / 8.0, rel=1e-12)
    np.testing.assert_allclose(result.gradient, 0.5 * result.tov.gradient + reach.gradient / 16.0, rtol=1e-12)


def test_a_single_registered_term_is_a_cost_kind(problem, scene, reach_term):
    grasp, q_start = scene
    result = Cost(CostSpec.parse(reach_term), problem).evaluate(grasp, q_start, "exact")
    assert result.kind == reach_term and result.value == result.terms[reach_term].value
    np.testing.assert_array_equal(result.gradient, result.terms[reach_term].gradient)
    assert np.isfinite(result.H) and result.tov.gradient is None  # H is reported, ∇H not needed


def test_a_grasp_without_joint_path_is_a_result(problem, reach_term):
    far = TOP_GRASP @ exp6(np.array([0.0, 0.0, -2.0, 0.0, 0.0, 0.0]))
    cost = Cost(CostSpec.parse("weighted", {"tov": 1.0, reach_term: 1.0}), problem)
    result = cost.evaluate(far, TOP_GRASP_Q, "exact")
    assert result.status != "ok" and result.value == np.inf and result.gradient is None
    assert cost.normalisers is None  # not frozen at an infeasible grasp
    assert result.summary()["cost"] is None


def test_joint_limits_give_the_violation_gradient_for_every_kind(problem, reach_term):
    _, xi, _ = LIMIT_CASES[1]  # t2: the joint path leaves joint 5's limits
    grasp = TOP_GRASP @ exp6(xi)
    q_start = start_configuration(problem, grasp, TOP_GRASP_Q)
    result = Cost(CostSpec.parse(reach_term), problem).evaluate(grasp, q_start)
    assert result.status == "joint_limits"
    np.testing.assert_allclose(result.limit_gradient, problem.limit_gradient(result.joint_path), rtol=1e-12)
    np.testing.assert_array_equal(descent_gradient(result, 3.0), 3.0 * result.limit_gradient)


@pytest.mark.parametrize("kind, weights, normalisers, message", [
    ("nope", None, None, "unknown cost 'nope'"),
    ("tov", {"tov": 2.0}, None, "weighted cost only"),
    ("weighted", {}, None, "at least one"),
    ("weighted", {"tov": -1.0}, None, "weight of tov"),
    ("weighted", {"tov": 1.0, "bogus": 1.0}, None, "unknown cost term 'bogus'"),
    ("weighted", {"tov": 1.0}, {"other": 1.0}, "must name the weighted terms"),
    ("weighted", {"tov": 1.0}, {"tov": 0.0}, "normaliser of tov"),
])
def test_bad_specs_are_one_line_errors(kind, weights, normalisers, message):
    with pytest.raises(ValueError, match=message) as error:
        CostSpec.parse(kind, weights, normalisers, source="--cost")
    assert str(error.value).startswith("--cost: ") and "\n" not in str(error.value)


def test_reserved_term_names_cannot_be_registered():
    for name in ("tov", "weighted", "not a name"):
        with pytest.raises(ValueError):
            costs.register_term(name, ReachTerm)
