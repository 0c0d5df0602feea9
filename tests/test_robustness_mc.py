"""Uncertain flutter derivatives (ersa.robustness): Monte Carlo, operator, sensitivities,
worst case, determinism, verification and the command."""

from __future__ import annotations

import dataclasses
import json
import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from figures import check_label, check_line, check_png, data_lines, panels, record, rules
from scipy.stats import norm

import ersa
from ersa.cli import main
from ersa.errors import ConfigError, InputError
from ersa.flutter import critical_speed
from ersa.rfa import fit_roger, flat_plate_derivatives
from ersa.rfa.derivatives import FlutterDerivatives
from ersa.robustness import (
    DERIVATIVES,
    RobustnessRequirements,
    RobustnessSettings,
    draw_coefficients,
    perturbation_basis,
    prepare,
    rfa_operator,
    robustness,
    run_samples,
    standard_deviation,
)
from ersa.verification import robustness_checks

EXAMPLE = str(ersa.example_path())


@pytest.fixture(scope="module")
def rmd_problem(example):
    return prepare(example, "rmd", RobustnessSettings(scatter=0.1, samples=12, seed=3))


def test_zero_scatter_gives_the_nominal_critical_speed_in_every_sample(example):
    settings = RobustnessSettings(scatter=0.0, samples=6)
    result = robustness(example, "era", settings)
    independent = critical_speed(ersa.build_model(example, "era"), v_range=(1.0, 150.0),
                                 tol=1e-6).v_crit
    assert result.v_crit_nominal == pytest.approx(independent, abs=1e-5)
    np.testing.assert_allclose(result.samples, independent, atol=1e-5)
    assert result.worst_case.v_crit == pytest.approx(independent, abs=1e-5)


def test_median_of_a_symmetric_perturbation_is_within_one_percent_of_nominal(example):
    result = robustness(example, None, RobustnessSettings(scatter=0.05, samples=200))
    q = result.quantiles()
    assert abs(q["50"] - result.v_crit_nominal) <= 0.01 * result.v_crit_nominal
    assert q["5"] < q["50"] < q["95"]
    # the empirical distribution: of 200 distinct samples exactly 100 lie below the median
    assert result.probability_below(q["50"]) == 0.5


def test_basis_has_unit_pointwise_variance_and_samples_the_stated_scatter():
    v = np.linspace(2.0, 20.0, 15)
    for functions in (1, 3, 5):
        phi = perturbation_basis(v, functions)
        np.testing.assert_allclose((phi**2).sum(axis=1), 1.0, rtol=1e-12)
    settings = RobustnessSettings(samples=4000, seed=7)
    xi = draw_coefficients(settings)
    assert np.abs(xi).max() <= settings.truncation
    delta = xi @ perturbation_basis(v, settings.functions).T   # (samples, 8, points)
    # pointwise standard deviation 1 less the truncation at 3: sqrt(1 - 6 φ(3) / (2Φ(3) - 1))
    # = 0.9866; an estimate from 4000 samples scatters by 1/sqrt(8000) = 0.011, and the
    # largest of 120 correlated estimates lies within 3.6 of those (measured 0.030)
    truncated = math.sqrt(1 - 6 * norm.pdf(3) / (2 * norm.cdf(3) - 1))
    np.testing.assert_allclose(delta.std(axis=0), truncated, atol=0.04)
    # smooth: neighbouring points strongly correlated, unlike independent noise
    c = np.corrcoef(delta[:, 0, 0], delta[:, 0, 1])[0, 1]
    assert c > 0.95


def test_operator_reproduces_a_full_refit_with_fixed_lags():
    data = flat_plate_derivatives()
    lags = [0.1, 0.4]
    nominal = fit_roger(data, lags).rfa
    rng = np.random.default_rng(0)
    factor = 1.0 + 0.1 * rng.standard_normal((data.k.size, 2, 2))
    perturbed = dataclasses.replace(data, coefficients=data.coefficients * factor)
    refit = fit_roger(perturbed, lags).rfa
    dq = perturbed.transfer_matrix() - data.transfer_matrix()
    L = rfa_operator(nominal, data.k, np.abs(data.transfer_matrix()).max(axis=0))
    dtheta = L @ np.concatenate([dq.real.ravel(), dq.imag.ravel()])
    n = nominal.n_lags
    for name, start, shape in (("A0", 0, (2, 2)), ("A1", 4, (2, 2)), ("A2", 8, (2, 2)),
                               ("D", 12, (2, n))):
        size = int(np.prod(shape))
        got = getattr(nominal, name) + dtheta[start:start + size].reshape(shape)
        np.testing.assert_allclose(got, getattr(refit, name), rtol=1e-8, atol=1e-8,
                                   err_msg=name)
    np.testing.assert_array_equal(dtheta[12 + 2 * n:], 0.0)  # E is kept


def test_operator_recovers_a_change_the_rfa_can_represent(example):
    rfa = example.aero
    k = np.pi / np.geomspace(60.0, 1.0, 60)
    change = dataclasses.replace(rfa, A0=0.1 * rfa.A0, A1=-0.2 * rfa.A1, A2=0.3 * rfa.A2,
                                 D=0.05 * rfa.D)
    dq = change.evaluate(k)  # Eq. (18) is linear in A0, A1, A2, D for fixed E and R
    dtheta = rfa_operator(rfa, k) @ np.concatenate([dq.real.ravel(), dq.imag.ravel()])
    expected = np.concatenate([change.A0.ravel(), change.A1.ravel(), change.A2.ravel(),
                               change.D.ravel()])
    np.testing.assert_allclose(dtheta[:16], expected, rtol=1e-9, atol=1e-12)


def test_sensitivities_agree_with_finite_differences(example):
    problem = prepare(example, "era", RobustnessSettings(tol=1e-10, samples=1))
    v0 = problem.evaluator.critical(problem.theta0)
    grad, eigenvalue = problem.evaluator.gradient(problem.theta0, v0)
    assert abs(eigenvalue.real) < 1e-6  # the critical eigenvalue sits on the axis
    by_relative = grad @ problem.relative_map
    step = 1e-4
    for j, name in enumerate(DERIVATIVES):
        eps = np.zeros(len(DERIVATIVES))
        eps[j] = step
        up = problem.evaluator.critical(problem.theta0 + problem.relative_map @ eps)
        down = problem.evaluator.critical(problem.theta0 - problem.relative_map @ eps)
        fd = (up - down) / (2 * step)
        assert by_relative[j] == pytest.approx(fd, rel=1e-3, abs=1e-3), name


def test_same_seed_same_samples_with_any_number_of_workers(rmd_problem):
    xi = draw_coefficients(rmd_problem.settings)
    one = run_samples(rmd_problem, xi, workers=1)
    two = run_samples(rmd_problem, xi, workers=2)
    with ThreadPoolExecutor(3) as pool:
        threads = run_samples(rmd_problem, xi, executor=pool, workers=3)
    np.testing.assert_array_equal(one, two)
    np.testing.assert_array_equal(one, threads)
    assert np.all(np.isfinite(one)) and np.ptp(one) > 0


def test_worst_case_lies_at_or_below_every_sample_and_is_a_usable_model(example, rmd_problem):
    result = robustness(example, "rmd", problem=rmd_problem)
    worst = result.worst_case
    assert worst.v_crit <= result.samples.min()
    assert worst.v_crit <= result.corner.v_crit + 1e-6
    assert np.abs(worst.coefficients).max() <= rmd_problem.settings.truncation + 1e-12
    # the design hook: the perturbed RFA in an ordinary model gives the same speed
    model = ersa.build_model(worst.config(example), "rmd")
    v = critical_speed(model, v_range=(1.0, 150.0), tol=1e-6).v_crit
    assert v == pytest.approx(worst.v_crit, abs=1e-4)
    models = result.design_models(lowest=2)
    assert [m.label for m in models[:2]] == ["worst case", "corner"]
    assert [m.v_crit for m in models[2:]] == sorted(result.samples)[:2]


def test_pk_and_state_space_agree_on_a_change_the_rfa_can_follow(example):
    # every derivative 5 % larger: Q → 1.05 Q, which the operator maps exactly
    problem = prepare(example, None, RobustnessSettings(samples=1))
    eps = np.full(len(DERIVATIVES), 0.05)
    ss = problem.evaluator.critical(problem.theta0 + problem.relative_map @ eps)
    scaled = dataclasses.replace(problem.derivatives,
                                 coefficients=1.05 * problem.derivatives.coefficients)
    pk_problem = prepare(example, None, RobustnessSettings(samples=1, method="pk"))
    pk = ersa.robustness._pk(example, None, scaled, pk_problem.settings)
    assert pk == pytest.approx(ss, rel=2e-3)
    assert ss < problem.evaluator.critical(problem.theta0)  # more aerodynamics: lower v


def test_scatter_from_repeated_measurements(example):
    k = np.pi / np.linspace(2.0, 20.0, 15)
    c = example.aero.evaluate(k) / k[:, None, None] ** 2
    # two rows at ±5 % on every other point; the others measured once
    twice = k[::2]
    data = FlutterDerivatives(np.r_[k, twice], np.r_[c * np.where(
        np.isin(k, twice), 1.05, 1.0)[:, None, None], 0.95 * c[::2]], "repeats.csv")
    sigma = standard_deviation(data, RobustnessSettings(from_data=True))
    values = np.abs(np.stack([data.to_scanlan()[name] for name in DERIVATIVES]))
    # sample standard deviation of (1.05 X, 0.95 X): 0.1 |X| / √2
    np.testing.assert_allclose(sigma[:, ::2], 0.1 / np.sqrt(2) * values[:, ::2],
                               rtol=1e-9, atol=1e-12)
    # a point measured once takes the scatter interpolated between its neighbours (in V*)
    v = data.reduced_velocity
    expected = np.interp(v[1], v[[2, 0]], sigma[:, [2, 0]][0])
    assert sigma[0, 1] == pytest.approx(expected)
    with pytest.raises(ConfigError, match="repeated measurements"):
        standard_deviation(FlutterDerivatives(k, c, "single.csv"),
                           RobustnessSettings(from_data=True))


def test_per_derivative_scatter_and_bad_settings(example):
    problem = prepare(example, None, RobustnessSettings(scatter={"A2": 0.2}, samples=1))
    assert np.all(problem.sigma[DERIVATIVES.index("A2")] > 0)
    assert np.all(np.delete(problem.sigma, DERIVATIVES.index("A2"), axis=0) == 0)
    for bad in ({"scatter": {"Z9": 0.1}}, {"scatter": -0.1}, {"functions": 2},
                {"samples": 0}, {"method": "exact"}):
        with pytest.raises(InputError):
            RobustnessSettings(**bad)


def test_verification_requirements_pass_and_fail():
    checks = robustness_checks(50.0, 46.0, RobustnessRequirements(v_required=47.0))
    assert [c.passed for c in checks] == [True, False]   # 46 ≥ 45, 46 < 47
    assert checks[0].expected == pytest.approx(45.0)


def test_cli_json_and_errors(capsys, tmp_path, monkeypatch):
    drawn = record(monkeypatch, "plot_robustness")
    plot = tmp_path / "p.png"
    assert main(["robustness", EXAMPLE, "--damper", "none", "--samples", "20", "--scatter",
                 "0.05", "--json", "--plot", str(plot)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"v_crit_nominal", "samples", "quantiles", "worst_case",
                        "sensitivities"}
    assert len(out["samples"]) == 20 and set(out["quantiles"]) == {"5", "50", "95"}
    assert out["worst_case"]["v_crit"] <= min(out["samples"])
    assert set(out["sensitivities"]) == set(DERIVATIVES)
    check_png(plot)
    figure, _ = drawn.one()
    dist, sens = panels(figure, 2)
    check_label(dist.get_xlabel(), "critical speed", "m/s")
    check_label(dist.get_ylabel(), "P(v_{crit} < v)", "-")
    # the empirical distribution of the JSON's samples, computed here
    samples = np.sort(out["samples"])
    (cdf,) = data_lines(dist)
    check_line(cdf, samples, np.arange(1, samples.size + 1) / samples.size)
    marked = rules(dist, "v")
    quantiles = [out["quantiles"][p] for p in ("5", "50", "95")]
    np.testing.assert_allclose(quantiles, np.quantile(samples, [0.05, 0.5, 0.95]), rtol=1e-12)
    assert marked == [out["v_crit_nominal"], *quantiles, out["worst_case"]["v_crit"]]
    check_label(sens.get_ylabel(), r"\partial v_{crit}", "m/s")
    bars = sens.patches
    assert [t.get_text() for t in sens.get_xticklabels()] == [f"{n}*" for n in DERIVATIVES]
    np.testing.assert_allclose([b.get_height() for b in bars],
                               [out["sensitivities"][n] for n in DERIVATIVES], rtol=1e-12)
    assert main(["robustness", EXAMPLE, "--damper", "none", "--samples", "0"]) == 2
    assert "samples must be 1 to 100000" in capsys.readouterr().err
    capsys.readouterr()
    assert main(["robustness", EXAMPLE, "--scatter", "0.1", "--scatter-from-data"]) == 2
    assert capsys.readouterr().err.startswith("ersa: error: ersa robustness: argument")


def test_cli_help_states_the_settings_defaults():
    from ersa.cli import build_parser

    defaults = RobustnessSettings()
    parser = build_parser()
    action = {a.dest: a for sub in parser._subparsers._group_actions
              for a in sub.choices["robustness"]._actions}
    for key in ("scatter", "samples", "seed", "functions", "truncation"):
        assert f"({getattr(defaults, key):g})" in action[key].help, key


def test_samples_through_a_dask_executor(rmd_problem):
    distributed = pytest.importorskip("distributed")
    xi = draw_coefficients(dataclasses.replace(rmd_problem.settings, samples=4))
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=2,
                            dashboard_address=None) as client:
        dask = run_samples(rmd_problem, xi, executor=client.get_executor(), workers=2)
    np.testing.assert_array_equal(dask, run_samples(rmd_problem, xi, workers=1))


def test_verify_design_reports_the_robustness_figures_as_checks(example):
    from ersa.verification import verify_design

    robust = RobustnessRequirements(v_required=200.0, settings=RobustnessSettings(
        scatter=0.05, samples=20))
    check = verify_design(example, "rmd", alpha0=[0.0349], duration=30.0, robust=robust)
    figures = check.summary()["robustness"]
    q5 = figures["quantiles"]["5"]
    robust_checks = [c for c in check.checks if c.source in ("uncertain derivatives",
                                                             "required speed")]
    assert [c.value for c in robust_checks] == [q5, q5]
    assert robust_checks[0].passed == (q5 >= 0.9 * figures["v_crit_nominal"])
    assert not robust_checks[1].passed and not check.passed   # 200 m/s is out of reach
    assert "uncertain derivatives" in check.markdown()


def test_distribution_with_samples_that_never_flutter():
    from ersa.robustness import RobustnessResult

    samples = np.array([38.0, 39.0, 41.0, np.inf, np.inf])
    result = RobustnessResult(40.0, samples, np.zeros((5, 8, 3)), {}, None, None, None)
    assert result.quantiles() == {"5": 38.0, "50": 41.0, "95": np.inf}
    assert result.probability_below(40.0) == pytest.approx(0.4)
    v, p = result.curve()   # P(v_crit ≤ v) stops at 3/5: two samples never flutter
    np.testing.assert_array_equal(v, [38.0, 39.0, 41.0])
    np.testing.assert_allclose(p, [0.2, 0.4, 0.6])


def test_rfa_residual_is_the_weighted_part_the_rfa_does_not_follow(rmd_problem):
    xi = draw_coefficients(rmd_problem.settings)
    residual = rmd_problem.rfa_residual(xi)
    assert np.all((residual > 0) & (residual <= 1.0))   # a least-squares image never grows
    one = rmd_problem.perturbed(xi[0])
    k = rmd_problem.derivatives.k
    w = 1.0 / np.abs(rmd_problem.derivatives.transfer_matrix()).max(axis=0)
    asked = one.derivatives.transfer_matrix() - rmd_problem.derivatives.transfer_matrix()
    got = one.rfa.evaluate(k) - rmd_problem.rfa.evaluate(k)
    direct = np.linalg.norm(w * (got - asked)) / np.linalg.norm(w * asked)
    assert residual[0] == pytest.approx(direct, rel=1e-9)


def test_documented_figures_of_the_example_pins_today(example, golden, printed):
    """Regression pins (tests/golden.toml [source.robustness]): the seeded Monte Carlo
    quantiles, the local worst-case search, the refits' residuals and the state-space
    sensitivities are ersa's own output today, with no source outside ersa."""
    want = golden["robustness"]
    result = robustness(example, "era", RobustnessSettings())
    printed(list(result.quantiles().values()), want["era_quantiles"], "ERA quantiles [m/s]")
    printed(result.worst_case.v_crit, want["era_worst_case"], "ERA worst case [m/s]")
    residual = result.details["rfa_residual"]
    printed([100 * residual["median"], 100 * residual["max"]],
            want["era_rfa_residual_percent"], "ERA RFA residual [%]")
    bare = prepare(example, None, RobustnessSettings(samples=1))
    grad, _ = bare.evaluator.gradient(bare.theta0, bare.evaluator.critical(bare.theta0))
    by_name = dict(zip(DERIVATIVES, grad @ bare.relative_map, strict=True))
    for name, text in want["none_sensitivities"].items():
        printed(by_name[name], text, f"state-space sensitivity to {name}* [m/s]")


@pytest.mark.slow
def test_documented_pk_sensitivities(example, golden, printed):
    """ersa's p-k sensitivities at the printed figures, which tests/test_golden.py checks
    against central differences of an independent flutter determinant."""
    problem = prepare(example, None, RobustnessSettings(samples=1, method="pk"))
    by_relative, _ = ersa.robustness._sensitivities(problem, math.nan)
    by_name = dict(zip(DERIVATIVES, by_relative, strict=True))
    for name, text in golden["robustness"]["none_pk_sensitivities"].items():
        printed(by_name[name], text, f"p-k sensitivity to {name}* [m/s]")
