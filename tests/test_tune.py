"""Structured tuning (CasADi nlpsol + IPOPT): requirements met, checked independently."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from reference_solvers import central_jacobian, stationary_variance

import ersa
from ersa.design import design_models
from ersa.design.h2 import Turbulence, fit_shaping_filter
from ersa.design.tune import TuneSettings, damping_ratios, structure, tune_controller
from ersa.flutter.statespace import coupled_states, critical_speed
from ersa.scenarios import Scenario, run_scenario


def independent_poles(config, damper, controller, speed, vertex):
    """Poles of the closed loop built from the description with the tuned controller,
    linearised here by central differences of its equations of motion at rest (arms at
    γ = 0 or π for ERA's vertices): neither the tuning's Jacobians nor ersa.flutter's."""
    model = ersa.build_model(config, dataclasses.replace(damper, controller=controller))
    x0 = model.initial_state()
    if vertex is not None:
        for name in model.coordinate_names:
            if name.startswith("gamma"):
                x0[model.index(name)] = 0.0 if vertex > 0 else math.pi
    A = central_jacobian(lambda x: model.rhs(x, 0.0, speed), x0)
    B = central_jacobian(lambda w: model.rhs(x0, w, speed), np.zeros(1))
    keep = coupled_states(A)  # a free rotor angle only integrates: not a pole of the loop
    return np.linalg.eigvals(A[np.ix_(keep, keep)]), model, (A, B), keep


def zeta(poles: np.ndarray) -> np.ndarray:
    """Damping ratios ζ = −Re λ / |λ|."""
    return -poles.real / np.abs(poles)


CASES = {  # damper: measurements of the design models (the native structure's signals)
    "rmd": ["alpha_dot"],
    "memd": ["alpha", "alpha_dot"],
    "era": None,
}


@pytest.mark.parametrize("name", list(CASES))
def test_tune_meets_requirements_at_every_model(example, name):
    damper = example.dampers[name]
    speeds = [35.0, 42.0, 48.0]
    models = design_models(example, name, speeds=speeds, measurements=CASES[name])
    settings = TuneSettings(min_damping=0.03, max_alpha_rms=0.02)
    start = structure(damper, example.section)
    result = tune_controller(models, settings, start)
    assert result.success, result.status
    assert type(result.controller) is type(damper.controller)
    # the objective: the mean of σ_u² over models and inputs relative to the start's,
    # by scipy's Lyapunov solver here, also after a re-solve (ERA's case re-solves; a
    # re-solve relative to its own start read 0.571 against 0.531); 1e-3: the NLP's
    # covariance variables hold to IPOPT's tolerance (4e-4 measured)
    def input_variances(p):
        return np.concatenate([stationary_variance(
            m.A + m.B_u @ np.array(start.gain_for(m, p)), m.B_w,
            np.array(start.gain_for(m, p)),
            fit_shaping_filter(Turbulence(m.speed, settings.turbulence_intensity)))
            for m in models])
    effort = np.mean(input_variances(result.parameters)
                     / input_variances(start.parameters.start))
    assert result.objective == pytest.approx(effort, rel=1e-3)
    for model in models:
        poles, built, (A, B), keep = independent_poles(example, damper, result.controller,
                                                       model.speed, model.vertex)
        assert np.min(zeta(poles)) >= 0.03 - 1e-5, model.label
        # σ_α by scipy's Lyapunov solver (assembled in the test) on that linearisation
        shaping = fit_shaping_filter(Turbulence(model.speed, settings.turbulence_intensity))
        C = np.eye(keep.size)[[list(keep).index(built.index("alpha"))]]
        sigma = math.sqrt(stationary_variance(A[np.ix_(keep, keep)], B[keep], C, shaping)[0])
        reported = [c for c in result.constraints
                    if c.name == "alpha_rms" and c.model == model.label]
        # the reference itself scatters by up to 1.0e-6 relative over difference steps of
        # 1e-3 ... 1e-7 (measured: the Lyapunov solve magnifies the differences' round-off),
        # so 1e-6 failed on another CPU; a wrong loop or filter is off by far more
        assert reported and reported[0].value == pytest.approx(sigma, rel=1e-5)
        assert sigma <= 0.02 * (1 + 1e-6)
    # each requirement is reported with value, bound and active flag; at the least
    # effort some pole requirement (damping ratio or decay rate) is active
    poles = [c for c in result.constraints if c.name in ("min_damping", "min_decay")]
    assert len(poles) == 2 * len(models) and any(c.active for c in poles)
    for c in poles:
        assert c.value >= c.bound * (1 - 1e-4)


def rmd_min_effort(example, start_gain: float):
    damper = example.dampers["rmd"]
    models = design_models(example, "rmd", speeds=[45.0], measurements=["alpha_dot"])
    s = structure(damper, example.section,
                  controller=ersa.RateFeedback(start_gain))
    return tune_controller(models, TuneSettings(min_damping=0.05), s)


def test_tune_from_several_starts_reaches_the_analytic_optimum(example):
    """Single-gain rate feedback at one speed: the input RMS falls with the gain as long
    as it stays above the damping bound, so the optimum is the smallest gain with
    ζ_min(g) = 0.05, found here independently by bisection on the poles of a finite-difference
    linearisation."""
    damper = example.dampers["rmd"]

    def least(gain: float) -> float:
        poles = independent_poles(example, damper, ersa.RateFeedback(gain), 45.0, None)[0]
        return float(np.min(zeta(poles)))
    lo, hi = 50.0, 400.0
    assert least(lo) < 0.05 < least(hi)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if least(mid) < 0.05 else (lo, mid)
    found = [rmd_min_effort(example, g).controller.gain for g in (130.0, 250.0, 400.0)]
    assert found == pytest.approx([0.5 * (lo + hi)] * 3, rel=1e-5)


@pytest.mark.parametrize("name, measurements", [("rmd", ["alpha_dot"]),
                                                ("memd", ["alpha", "alpha_dot"])])
def test_example_designs_reach_the_papers_j1_with_no_more_energy(example, name,
                                                                 measurements):
    """The paper's J1 = 27.2 % over 39.1 m/s (49.7 m/s) with no more J9 than the paper's
    controller in the same scenario (300 s, 35 m/s, Tu = 5 %)."""
    damper = example.dampers[name]
    models = design_models(example, name, speeds=[35.0, 49.7], measurements=measurements)
    result = tune_controller(models, TuneSettings(min_damping=0.001, h2_speeds=(35.0,)),
                             structure(damper, example.section))
    assert result.success
    tuned = dataclasses.replace(damper, controller=result.controller)
    v_crit = critical_speed(ersa.build_model(example, tuned), v_range=(1.0, 150.0)).v_crit
    assert v_crit >= 49.7
    scenario = Scenario(turbulence_intensity=0.05)
    j9 = run_scenario(example, tuned, scenario).criteria["J9"]
    j9_paper = run_scenario(example, damper, scenario).criteria["J9"]
    assert j9 <= j9_paper


def test_damping_objective_respects_the_input_budget(example):
    """Maximise the least damping ratio at 35 and 45 m/s with σ_u ≤ 0.15 m at 35 m/s
    (the paper's gains: 0.13 m): the budget is met and binds, and the damping rises."""
    damper = example.dampers["memd"]
    models = design_models(example, "memd", speeds=[35.0, 45.0],
                           measurements=["alpha", "alpha_dot"])
    budget = 0.15
    s = structure(damper, example.section)
    result = tune_controller(models, TuneSettings(objective="damping", max_input_rms=budget,
                                                  h2_speeds=(35.0,)), s)
    assert result.success, result.status
    rms = [c for c in result.constraints if c.name == "u_rms"]
    assert len(rms) == 1 and rms[0].value <= budget * (1 + 1e-3) and rms[0].active
    start = min(float(np.min(damping_ratios(np.linalg.eigvals(
        m.A + m.B_u @ np.array(s.gain_for(m, s.parameters.start)))))) for m in models)
    assert min(result.min_damping) > start + 0.01
    assert -result.objective == pytest.approx(min(result.min_damping), abs=1e-6)


@pytest.mark.parametrize("name", ["rmd", "memd"])
def test_design_command_tunes_the_native_structure(example, name):
    """ersa design --method tune --structure native: the current controller tuned for the
    default requirements, raising the linear critical speed > 15 % over the passive one."""
    from ersa.design import DesignSettings, design_controller

    result = design_controller(example, name, DesignSettings(method="tune", structure="native",
                                                             verify=False))
    assert type(result.controller) is type(example.dampers[name].controller)
    assert result.critical_speed["statespace"] > 1.15 * result.critical_speed["passive"]
    assert all({"value", "bound", "active"} <= set(c) for c in result.constraints)
