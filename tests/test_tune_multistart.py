"""The multi-start tuner of ``ersa design --method tune`` (ersa.design.tune.design_tune):
its pieces and its designs checked against independent computations (numpy's poles of
the model linearised by ersa.flutter, scipy Lyapunov solves, closed forms)."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import integrate, linalg

import ersa
from ersa.design import DesignSettings, design_controller, design_models
from ersa.design.tune import (
    NoGainFound,
    _Loop,
    _loops,
    _ScenarioFigures,
    _template,
    bfgs,
    integral_variance,
    structure,
    violation,
)
from ersa.errors import InputError
from ersa.flutter.statespace import state_matrices

# issue 20's bridge, not the paper's: m 14.5 t/m, I 1.1e6 kg m²/m, B 26 m, 0.14 / 0.33 Hz,
# 0.5 %, Theodorsen; ERA 145 kg/m per arm at e = 11 m
ISSUE_BRIDGE = {
    "section": {"mass": 14500.0, "inertia": 1.1e6, "half_width": 13.0,
                "frequency_vertical": 0.14, "frequency_torsional": 0.33,
                "damping_ratio_vertical": 0.005, "damping_ratio_torsional": 0.005},
    "aero": {"model": "theodorsen"},
    "dampers": {"era": {"type": "era", "mass": 145.0, "arm_length": 2.0,
                        "eccentricity": 11.0}},
}


@pytest.fixture(scope="module")
def issue_bridge(tmp_path_factory):
    from ersa.io import toml_dumps

    path = tmp_path_factory.mktemp("bridge") / "issue_bridge.toml"
    path.write_text(toml_dumps(ISSUE_BRIDGE))
    return ersa.load_config(path)


def _random_loop(seed: int) -> tuple[np.ndarray, np.ndarray, _Loop]:
    rng = np.random.default_rng(seed)
    A, D = rng.standard_normal((5, 5)), rng.standard_normal((2, 5, 5))
    return A, D, _Loop(SimpleNamespace(A=A), D, np.zeros((2, 1, 5)))


@pytest.mark.parametrize("zeta, decay", [(0.0, 0.0), (0.3, 0.0), (0.0, 0.2)])
def test_violation_and_its_eigenvalue_sensitivity_against_numpy(zeta, decay):
    """φ is the largest of Re λ + σ and Re λ + ζ|λ| over numpy's poles, and its gradient
    (w^H D v / w^H v) is the central difference of that, computed by numpy."""
    A, D, loop = _random_loop(3)

    def independent(theta):
        lam = np.linalg.eigvals(A + np.tensordot(theta, D, 1))
        return float(np.max(np.maximum(lam.real + decay, lam.real + zeta * np.abs(lam))))

    theta = np.array([0.1, -0.2])
    phi, grad = violation([loop], theta, zeta, decay)
    assert phi == pytest.approx(independent(theta), abs=1e-12)
    h = 1e-6
    fd = [(independent(theta + h * e) - independent(theta - h * e)) / (2 * h)
          for e in np.eye(2)]
    assert grad == pytest.approx(fd, rel=1e-5, abs=1e-8)


def test_bfgs_minimises_a_nonsmooth_function():
    """|x0 − 1| + 10 |x1 + 2| + ½ (x0 − 1)²: minimum 0 at (1, −2), a kink in each
    coordinate (BFGS with a weak Wolfe search, as Lewis & Overton)."""
    def f(x):
        value = abs(x[0] - 1) + 10 * abs(x[1] + 2) + 0.5 * (x[0] - 1) ** 2
        return value, np.array([np.sign(x[0] - 1) + (x[0] - 1), 10 * np.sign(x[1] + 2)])

    x, value, _ = bfgs(f, np.array([3.0, 4.0]), max_iter=500)
    assert x == pytest.approx([1.0, -2.0], abs=1e-5) and value < 1e-4


def test_drift_variance_against_a_quadrature_of_the_autocovariance():
    """Var ∫₀ᵀ x_i dt = ∫∫ R(t − s) = 2 ∫₀ᵀ (T − τ) [e^{Aτ} P]_ii dτ by quadrature, for a
    stable 3-state system, and the integrated Ornstein–Uhlenbeck closed form."""
    rng = np.random.default_rng(1)
    A = rng.standard_normal((3, 3)) - 3 * np.eye(3)
    B = rng.standard_normal((3, 1))
    P = linalg.solve_continuous_lyapunov(A, -B @ B.T)
    T = 7.0
    quad = 2 * integrate.quad(lambda tau: (T - tau) * (linalg.expm(A * tau) @ P)[1, 1],
                              0, T, limit=200, epsrel=1e-10)[0]
    assert integral_variance(A, P, 1, T) == pytest.approx(quad, rel=1e-7)
    a, q = 0.3, 2.0  # ẋ = −a x + √q ξ: Var = (q / a²) (T − (1 − e^{−aT}) / a)
    exact = q / a**2 * (T - (1 - math.exp(-a * T)) / a)
    assert integral_variance(np.array([[-a]]), np.array([[q / (2 * a)]]), 0, T) == \
        pytest.approx(exact, rel=1e-10)


def test_rmd_scenario_figures_against_a_lyapunov_solve_and_the_gaussian_product(example):
    """σ of M_c and the J9 proxy E|W_c| = I_c E|γ̈ γ̇| of the paper's RMD at 35 m/s,
    Tu = 5 %: the tuner's figures against scipy's Lyapunov solve of the closed loop that
    ersa.flutter linearises, and E|XY| = (2/π) σ_X σ_Y (√(1 − ρ²) + ρ asin ρ) of two
    jointly Gaussian signals (the tuner samples 1500 points: 8 %)."""
    damper = example.dampers["rmd"]
    settings = DesignSettings(method="tune", structure="native")
    passive = dataclasses.replace(damper, controller=None)
    models = design_models(example, passive, speeds=[35.0],
                           measurements=["alpha_dot", "gamma_dot"])
    template, current = _template(damper, settings, models)
    s = structure(damper, example.section, template)
    loop = _loops(models, s, np.ones(1))[0]
    figures = _ScenarioFigures(example, damper, template, loop, np.ones(1), 0.05, 300.0,
                               "davenport", True, False)
    fig = figures(np.array([130.0]))
    # independent: the closed loop of the description with its gain 130
    model = ersa.build_model(example, damper)
    A, B_w, _ = state_matrices(model, 35.0, np.zeros(model.n_states))
    keep = [model.index(n) for n in ("h", "alpha", "h_dot", "alpha_dot", "gamma_dot",
                                     "ae1", "ae2")]
    A, B_w = A[np.ix_(keep, keep)], B_w[keep].reshape(-1, 1)
    g = figures.shaping
    n, nf = A.shape[0], g.A.shape[0]
    A_a = np.block([[A, B_w @ g.C], [np.zeros((nf, n)), g.A]])
    A_a[4, 4] -= 0.1 * np.min(np.abs(g.poles))  # the documented leak of the free rate
    B_a = np.vstack([np.zeros((n, 1)), g.B])
    P = linalg.solve_continuous_lyapunov(A_a, -B_a @ B_a.T)
    inertia = 0.5 * damper.mass * damper.radius**2
    k = np.zeros(n + nf)
    k[3] = 130.0 * inertia  # M_c = 130 I_c α̇
    assert fig["input_rms"][0] == pytest.approx(math.sqrt(k @ P @ k), rel=1e-5)
    x = A_a[4] * inertia  # I_c γ̈ on (x, x_f), the leak aside
    x[4] += 0.1 * np.min(np.abs(g.poles)) * inertia
    y = np.eye(n + nf)[4]  # γ̇
    sx, sy = math.sqrt(x @ P @ x), math.sqrt(y @ P @ y)
    rho = (x @ P @ y) / (sx * sy)
    product = 2 / math.pi * sx * sy * (math.sqrt(1 - rho**2) + rho * math.asin(rho))
    assert fig["power"] == pytest.approx(product, rel=0.08)
    assert fig["J9_proxy"] == pytest.approx(300.0 * fig["power"])


def test_tune_finds_a_stabilising_era_gain_on_another_bridge(issue_bridge):
    """The issue's bridge at 81.3 m/s (1.15 × its 70.7 m/s), ζ ≥ 0.5 %, σ ≥ 0.005 1/s:
    one static ERA gain from no LMI start. Checked by numpy's poles of the closed loop of
    the description with the tuned controller, linearised by ersa.flutter, at the design
    speeds, at 1 m/s and a quarter of the target (the tuner's guard models: near still
    air) and both arm vertices (γ = 0, π)."""
    result = design_controller(issue_bridge, "era", DesignSettings(
        method="tune", structure="state-feedback", target_speed=81.3, min_damping=0.005,
        decay_rate=0.005, starts=3, lmi_start=False, verify=False))
    era = dataclasses.replace(issue_bridge.dampers["era"], controller=result.controller)
    model = ersa.build_model(issue_bridge, era)
    for speed in (1.0, 0.25 * 81.3, 0.5 * 81.3, 0.75 * 81.3, 81.3):
        for gamma in (0.0, math.pi):
            x0 = model.initial_state(gamma1=gamma, gamma2=gamma)
            A, _, _ = state_matrices(model, speed, x0)
            assert np.max(np.linalg.eigvals(A).real) < 0, (speed, gamma)
    assert result.status.startswith("tuned")  # tuned, never certified


def test_no_gain_found_is_not_infeasible(example):
    """Damping 0.9 at every pole is out of reach of one RMD rate gain: the tuner says it
    found none after its starts, and does not call the problem infeasible."""
    with pytest.raises(NoGainFound) as info:
        design_controller(example, "rmd", DesignSettings(
            method="tune", structure="native", min_damping=0.9, starts=2, lmi_start=False,
            verify=False))
    text = str(info.value)
    assert "no gain found after" in text and "not a proof" in text
    assert "infeasible" not in text


def test_objectives_and_their_default_requirements():
    assert DesignSettings(method="tune", objective="min-energy").min_damping == 0.001
    assert DesignSettings().min_damping == 0.02 and DesignSettings().decay_rate == 0.02
    assert DesignSettings(objective="min-energy", method="tune",
                          min_damping=0.01).min_damping == 0.01
    assert DesignSettings(objective="min-energy").method == "tune"
    # auto: the LMI (and, in ersa design, the boundary stage for a damper that schedules)
    assert DesignSettings(objective="min-input").method == "auto"
    with pytest.raises(InputError, match="needs method tune"):
        DesignSettings(method="lmi", objective="max-speed")
    with pytest.raises(InputError, match="objective must be one of"):
        DesignSettings(method="tune", objective="fastest")


def test_verification_flags_an_excess_beside_its_limit(example):
    """Twice the paper's RMD gain against the paper's: the scenario's peak torque and J9
    are reported beside their limits; a limit below the peak (measured by an independent
    run of the scenario) is flagged, one above is not."""
    from ersa.controllers import RateFeedback
    from ersa.scenarios import Scenario, run_scenario
    from ersa.verification import verify_against_current

    current = example.dampers["rmd"]
    designed = dataclasses.replace(current, controller=RateFeedback(260.0))
    run = run_scenario(example, designed, Scenario(turbulence_intensity=0.05, duration=60.0))
    peak = float(np.max(np.abs(run.controlled["Mc"])))
    out = verify_against_current(example, current, designed, alpha0=(0.0349,),
                                 duration=60.0, limits={"Mc": 0.9 * peak, "gamma": 1e6},
                                 j9_at_most_current=True)
    rows = {r["name"]: r for r in out["limits"]}
    assert rows["peak |Mc|"]["value"] == pytest.approx(peak, rel=1e-9)
    assert rows["peak |Mc|"]["exceeded"] and not rows["peak |gamma|"]["exceeded"]
    assert rows["J9 [J/m]"]["exceeded"] == (out["J9_ratio"] > 1)
    assert any("peak |Mc|" in flag and "exceeds its limit" in flag for flag in out["flags"])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["rmd", "memd"])
def test_min_energy_reaches_the_target_with_no_more_j9_than_the_papers(example, name):
    """Issue 20: --objective min-energy --target-speed 49.7 on the paper's example: the
    linear critical speed (ersa.flutter, as `ersa flutter --controller`) at least 49.7
    m/s, and J9 of the 300 s, 35 m/s, Tu = 5 % scenario no higher than the paper's
    controller's (which reaches 49.8 m/s)."""
    from ersa.flutter.statespace import critical_speed
    from ersa.scenarios import Scenario, run_scenario

    result = design_controller(example, name, DesignSettings(
        method="tune", structure="native", objective="min-energy", target_speed=49.7,
        verify=False))
    tuned = dataclasses.replace(example.dampers[name], controller=result.controller)
    v = critical_speed(ersa.build_model(example, tuned), v_range=(1.0, 150.0)).v_crit
    assert v >= 49.7
    scenario = Scenario(turbulence_intensity=0.05)
    assert run_scenario(example, tuned, scenario).criteria["J9"] <= \
        run_scenario(example, name, scenario).criteria["J9"]


def test_cli_objective_the_lmi_cannot_take_is_a_clear_error(capsys):
    from ersa.cli import main

    code = main(["design", str(ersa.example_path()), "--damper", "rmd", "--method", "lmi",
                 "--objective", "min-energy", "--no-verify"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("ersa: error:") and "needs method tune" in err
