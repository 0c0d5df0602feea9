"""The nonlinear design stage: parametric model, objective evaluation, the ERA study."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ersa
from ersa.boundary import BoundarySettings
from ersa.controllers import ProportionalDerivative, RateFeedback, StateFeedback
from ersa.design.nonlinear import NonlinearSettings, StageProblem, nonlinear_stage
from ersa.design.parameters import gain_parameters
from ersa.paper import PAPER_GAINS
from ersa.scenarios import Scenario, run_scenario


@pytest.mark.parametrize("controller", [
    PAPER_GAINS, RateFeedback(130.0), ProportionalDerivative(-7.0, -104.0),
    StateFeedback(("alpha", "alpha_dot"), ((1.0, 0.0),)),
])
def test_parameter_vector_round_trip(controller):
    p = gain_parameters(controller)
    assert p.build(list(p.start)) == controller
    assert len(p.names) == p.start.size


SHORT = NonlinearSettings(alpha0=(0.0349, 0.1745), search_tol=0.5,
                          boundary=BoundarySettings(duration=120.0),
                          scenario=Scenario(turbulence_intensity=0.05, duration=60.0))


@pytest.fixture(scope="module")
def problem(example):
    problem = StageProblem(example, "era", SHORT)
    problem.reference()
    return problem


def test_parametric_model_is_the_plain_model(example, problem):
    """Gains as constant states give the same trajectories as gains folded in."""
    theta = np.array([1.1, 0.9, 1.2, 0.8, 1.0, 1.05, 0.95, 1.1])
    gains = problem.parameters.build(list(problem.parameters.start * theta))
    plain = ersa.build_model(example, dataclasses.replace(example.dampers["era"],
                                                          controller=gains))
    a = ersa.simulate(plain, 45.0, 20.0, {"alpha": 0.05})
    b = ersa.simulate(problem.model, 45.0, 20.0,
                      problem._state(theta, alpha=0.05))
    for name in ("alpha", "gamma1", "gamma2", "power"):
        assert np.allclose(a[name], b[name], rtol=1e-10, atol=1e-12)


def eq29_energy(config, damper) -> float:
    """J9 = ∫ (|M1 γ̇1| + |M2 γ̇2|) dt of Eq. (29), dynamic torques only (docs/theory.md §9),
    by the trapezoidal rule on the scenario's simulated record."""
    run = run_scenario(config, damper, SHORT.scenario).controlled
    power = np.abs(run["M1"] * run["gamma1_dot"]) + np.abs(run["M2"] * run["gamma2_dot"])
    return float(np.trapezoid(power, run.time))


def test_objective_evaluation(example, problem):
    one = problem.evaluate(np.ones(8))
    assert one.score == 1.0 and one.energy_ratio == 1.0  # the start scores exactly 1
    theta = np.full(8, 1.1)
    e = problem.evaluate(theta)
    gains = problem.parameters.build(list(problem.parameters.start * theta))
    tuned = dataclasses.replace(example.dampers["era"], controller=gains)
    # each boundary speed brackets free vibrations simulated here for twice the sweep's
    # 120 s: 1 m/s below α decays, 1 m/s above it grows
    model = ersa.build_model(example, tuned)
    for alpha0, v in zip(SHORT.alpha0, e.v_crit, strict=True):
        below = ersa.simulate(model, v - 1.0, 240.0, {"alpha": alpha0})
        above = ersa.simulate(model, v + 1.0, 240.0, {"alpha": alpha0})
        assert not below.diverged and below.max_abs(0.1)["alpha"] < 0.5 * alpha0
        assert above.diverged or above.max_abs(0.1)["alpha"] > 2 * alpha0
    # J9 of the tuned and of the paper's gains by Eq. (29) integrated here
    j9, j9_paper = eq29_energy(example, tuned), eq29_energy(example, "era")
    assert e.j9 == pytest.approx(j9, rel=1e-3)
    assert problem.reference_j9 == pytest.approx(j9_paper, rel=1e-3)
    assert e.energy_ratio == pytest.approx(j9 / j9_paper, rel=2e-3)
    # docs/design.md: −min_i v_i / v_ref,i + penalty · max(0, J9 ratio − budget), from the
    # ingredients checked above
    assert e.score == pytest.approx(min(v / r for v, r in zip(e.v_crit, problem.reference_v,
                                                             strict=True)), rel=1e-12)
    assert e.objective == pytest.approx(
        -e.score + SHORT.penalty * max(0.0, j9 / j9_paper - SHORT.energy_budget), abs=0.02)


@pytest.mark.slow
def test_era_stage_beats_the_papers_gains(example):
    """Required: at least as good as the paper's gains at every amplitude of Table 1
    with no more J9; the stage is run for J9 ≤ 0.9 of theirs."""
    result = nonlinear_stage(example, "era", NonlinearSettings(), workers=2)
    assert all(r >= 1.0 for r in result.ratios), result.ratios
    assert result.energy_ratio <= 0.9


def test_epigraph_search_finds_the_analytic_optimum():
    """The stage's COBYLA search on its epigraph form, on boundaries and J9 given by
    formulas: v_i/v_ref,i = θ_i and J9/J9_ref = (θ1² + θ2²)/2, budget 0.9 (held at
    (1 − 10⁻³) · 0.9). max min_i θ_i subject to it is at θ1 = θ2 = √(0.9 (1 − 10⁻³)), by
    symmetry and since the constraint is active; the best point within the budget must
    reach it, and the start (θ = 1, J9 ratio 1) is outside the budget."""
    from types import SimpleNamespace

    from ersa.design.nonlinear import Evaluation, _epigraph_phase

    settings = NonlinearSettings(alpha0=(0.01, 0.1), max_evaluations=80)
    problem = SimpleNamespace(settings=settings, parameters=SimpleNamespace(start=np.ones(2)),
                              reference_v=np.array([50.0, 40.0]), history=[])

    def objective(theta):
        theta = np.asarray(theta, dtype=float)
        ratio = 0.5 * float(theta @ theta)
        score = float(theta.min())
        value = -score + settings.penalty * max(0.0, ratio - settings.energy_budget)
        problem.history.append(Evaluation(theta, (50.0 * theta[0], 40.0 * theta[1]),
                                          100.0 * ratio, score, ratio, value))
        return value
    objective(np.ones(2))
    _epigraph_phase(problem, objective)
    assert len(problem.history) <= settings.max_evaluations
    within = [e for e in problem.history if e.energy_ratio <= settings.energy_budget]
    best = max(within, key=lambda e: e.score)
    assert best.score == pytest.approx(np.sqrt(0.9 * (1 - 1e-3)), abs=2e-3)
