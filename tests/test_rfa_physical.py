"""RFA fits that stay physical on sparse tables: the mass bound, the lag warnings, weights
by frequency range and the fit options of ``[aero]`` (docs/derivatives.md)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import ersa
from ersa.cli import main
from ersa.config import DerivativeAero
from ersa.flutter import critical_speed, pk_critical_speed
from ersa.models.aerodata import fit_constraints, fit_report
from ersa.rfa import FitConstraints, FlutterDerivatives, fit_minimum_state, read_derivatives
from ersa.rfa.constraints import mass_ratio
from ersa.rfa.theodorsen import flat_plate_transfer

SEVEN = np.arange(5.0, 36.0, 5.0)  # V* = U/(fB) = π/k of a typical published table


def humped_plate(v_star: np.ndarray, curvature: float = 2.0) -> FlutterDerivatives:
    """Theodorsen's plate with H1* bent by (1 + c x²), x = (V* − 20)/15: smooth data that a
    2-lag RFA cannot follow exactly, so that on 7 points the unconstrained fit trades the
    mass term against a lag at the top of its box (the reported A2_hh ≈ 24.7)."""
    k = np.pi / v_star
    scanlan = FlutterDerivatives.from_transfer_matrix(k, flat_plate_transfer(k)).to_scanlan()
    scanlan["H1"] = scanlan["H1"] * (1 + curvature * ((v_star - 20) / 15) ** 2)
    return FlutterDerivatives.from_scanlan(**scanlan, source=f"humped plate, {k.size} points")


def total_mass_margin(config, rfa) -> float:
    """The smallest eigenvalue of M^-1/2 (M − πρb⁴ S sym(A2) S) M^-1/2 (1: no added mass)."""
    s, rho = config.section, config.air.density
    S = np.diag([1 / s.half_width, 1.0])
    added = math.pi * rho * s.half_width**4 * S @ (0.5 * (rfa.A2 + rfa.A2.T)) @ S
    M = np.array([[s.mass, s.static_unbalance], [s.static_unbalance, s.inertia]])
    root = np.linalg.inv(np.linalg.cholesky(M))
    return float(np.linalg.eigvalsh(root @ (M - added) @ root.T).min())


def plain_fit(config):
    """The fit with the description's own options: the fitting layer alone, without the
    selection and check of ``ersa.aero_model``."""
    aero = config.aero
    return fit_report(aero.data, aero.lags, aero.method,
                      fit_constraints(aero, config.section, config.air)).rfa


def with_table(config, data, **options):
    return dataclasses.replace(config, aero=DerivativeAero(data, "table.csv", **options))


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    """An empty fit cache for every test, on disk and in memory."""
    from ersa.models import aerodata

    monkeypatch.setenv("ERSA_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(aerodata, "_MEMORY", {})


@pytest.mark.slow  # about 2.5 min: several cold fits with their p-k checks
def test_mass_bound_keeps_the_mass_positive_definite_and_the_flutter_speed(example):
    sparse = humped_plate(SEVEN)
    # without the section (as before): negative heave mass, unstable at every speed
    free = fit_minimum_state(sparse, 2)
    assert free.rfa.A2[0, 0] > 20 and total_mass_margin(example, free.rfa) < 0
    assert any("upper bound" in line for line in free.warnings)
    assert critical_speed(ersa.build_model(dataclasses.replace(example, aero=free.rfa),
                                           None)).unstable_at_lowest_speed
    # with it: M − M_aero ⪰ margin · M
    config = with_table(example, sparse)
    rfa = plain_fit(config)
    margin = FitConstraints().mass_margin
    assert total_mass_margin(config, rfa) >= margin - 1e-6
    bounded = fit_minimum_state(sparse, 2, fit_constraints(config.aero, config.section,
                                                           config.air))
    assert bounded.details["mass_bound_active"] and bounded.details["final_solver"] == \
        "clarabel"
    np.testing.assert_allclose(bounded.rfa.A2, rfa.A2, rtol=1e-9)
    # the flutter speed: p-k on a dense version of the same data is the reference
    dense = pk_critical_speed(with_table(example, humped_plate(np.linspace(5, 35, 61))), None)
    k_flutter = 2 * np.pi * dense.frequency_hz * example.section.half_width / dense.v_crit
    assert sparse.k[0] < k_flutter < sparse.k[-1]
    plain = critical_speed(ersa.build_model(config, None))
    # the description's model is the checked one (ersa.aero_model): within the 0.5 % of its
    # acceptance rule of p-k on the dense table (the unchecked fit was 1.2 % low)
    assert abs(plain.v_crit / dense.v_crit - 1) < 0.005
    # weighting the table's interval around the flutter frequency brings it within 0.5 %
    # (measured 0.13 %)
    lo, hi = sparse.k[sparse.k <= k_flutter][-1], sparse.k[sparse.k >= k_flutter][0]
    weighted = with_table(example, sparse, fit=FitConstraints(weight_range=(lo, hi)))
    assert total_mass_margin(weighted, plain_fit(weighted)) >= margin - 1e-6
    result = critical_speed(ersa.build_model(weighted, None))
    assert result.v_crit == pytest.approx(dense.v_crit, rel=0.005)


def test_lags_at_a_bound_and_coincident_lags_warn():
    # the truth's lags lie below the search box: both fitted lags collapse onto its floor
    truth = ersa.RationalFunctionApproximation(
        A0=[[0.1, -2.0], [0.05, 1.0]], A1=[[-1.5, -0.4], [0.3, -0.2]],
        A2=[[-0.8, 0.0], [0.0, -0.12]], D=[[0.4, -0.2], [-0.1, 0.3]],
        E=[[-0.3, 1.0], [0.8, 0.2]], lags=[1e-4, 2e-4])
    k = np.pi / SEVEN
    fit = fit_minimum_state(FlutterDerivatives.from_transfer_matrix(k, truth.evaluate(k)), 2)
    text = "\n".join(fit.warnings)
    assert "R1" in text and "lower bound" in text and "coincide" in text
    assert fit.summary()["warnings"] == list(fit.warnings)


def test_bluff_deck_with_a2_growing_as_v_squared_warns():
    k = np.pi / SEVEN
    scanlan = FlutterDerivatives.from_transfer_matrix(k, flat_plate_transfer(k)).to_scanlan()
    scanlan["A2"] = 0.02 * SEVEN**2  # torsional damping ever more negative: bluff deck
    fit = fit_minimum_state(FlutterDerivatives.from_scanlan(**scanlan), 2)
    # a good fit of c(k) is possible only with a lag at the top of the box: it says so
    assert fit.max_rel_error < 0.035  # measured 2.9 %
    assert any("sits at the upper bound" in line for line in fit.warnings)


def test_no_warning_on_the_example_or_the_seven_point_plate(example):
    data = read_derivatives(ersa.example_path("great_belt_derivatives.csv"))
    constraints = fit_constraints(DerivativeAero(data, ""), example.section, example.air)
    fit = fit_minimum_state(data, 2, constraints)
    assert fit.warnings == () and not fit.details["mass_bound_active"]
    np.testing.assert_allclose(fit.lags, [0.2021, 0.5840], rtol=1e-4)
    k = np.pi / SEVEN
    plate = fit_minimum_state(FlutterDerivatives.from_transfer_matrix(k, flat_plate_transfer(k)),
                              2, constraints)
    assert plate.warnings == () and plate.max_rel_error < 0.003  # measured 0.14 %


def test_recovery_of_a_known_rfa_with_the_mass_bound_given(example):
    paper = example.aero
    k = np.pi / np.linspace(2.0, 20.0, 15)
    data = FlutterDerivatives.from_transfer_matrix(k, paper.evaluate(k))
    fit = fit_minimum_state(data, 2, fit_constraints(DerivativeAero(data, ""),
                                                     example.section, example.air))
    np.testing.assert_allclose(fit.lags, paper.lags, rtol=1e-6)
    assert fit.max_rel_error < 1e-6


def in_range_error(fit, lo: float, hi: float) -> float:
    q = fit.data.transfer_matrix()
    inside = (fit.data.k >= lo) & (fit.data.k <= hi)
    diff = np.abs(fit.rfa.evaluate(fit.data.k[inside]) - q[inside])
    return float((diff / np.abs(q).max(axis=0)).max())


def test_weights_move_the_error_into_the_weighted_range():
    data = humped_plate(SEVEN)
    lo, hi = 0.2, 0.35
    plain = fit_minimum_state(data, 2, FitConstraints(no_mass_term=True))
    weighted = fit_minimum_state(data, 2, FitConstraints(no_mass_term=True,
                                                         weight_range=(lo, hi)))
    assert in_range_error(weighted, lo, hi) < 0.5 * in_range_error(plain, lo, hi)
    assert weighted.max_rel_error >= plain.max_rel_error  # paid for outside the range
    np.testing.assert_allclose(weighted.rfa.A2, 0.0, atol=0)


def test_fit_options_from_a_description(example_data, write_config, tmp_path):
    csv = tmp_path / "seven.csv"
    humped_plate(SEVEN).to_csv(csv, "scanlan")
    static = example_data["aero"]["static"]
    example_data["aero"] = {"model": "derivatives", "derivatives": str(csv),
                            "mass_term": False, "static": static}
    config = ersa.load_config(write_config(example_data))
    assert config.aero.fit.no_mass_term
    rfa = plain_fit(config)
    assert np.all(rfa.A2 == 0.0)
    example_data["aero"].update(mass_term=True, weight_range=[0.2, 0.35], weight=5.0,
                                mass_margin=0.3, lag_bounds=[0.01, 3.0])
    config = ersa.load_config(write_config(example_data, "weighted.toml"))
    fit = config.aero.fit
    assert (fit.weight_range, fit.weight, fit.mass_margin, fit.lag_bounds) == \
        ((0.2, 0.35), 5.0, 0.3, (0.01, 3.0))
    rfa = plain_fit(config)
    assert np.all(rfa.lags >= 0.01) and np.all(rfa.lags <= 3.0)
    assert total_mass_margin(config, rfa) >= 0.3 - 1e-6
    assert len(list((tmp_path / "cache" / "rfa").glob("*.toml"))) == 2  # two cache keys
    for key, value, problem in (("mass_margin", 1.0, "below 1"),
                                ("weight_range", [0.5, 0.1], "lo < hi"),
                                ("weight", 0.0, "positive")):
        bad = dict(example_data["aero"], **{key: value})
        with pytest.raises(ersa.ConfigError, match=f"aero.{key}: .*{problem}"):
            ersa.load_config(write_config(dict(example_data, aero=bad), "bad.toml"))


def test_cli_fit_rfa_weights_bound_and_errors(capsys, tmp_path):
    csv = tmp_path / "seven.csv"
    humped_plate(SEVEN).to_csv(csv, "scanlan")
    assert main(["fit-rfa", str(csv), "--section", str(ersa.example_path()), "--error-at",
                 "0.3", "--json"]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    assert result["mass_bound_active"] and "mass bound is active" in captured.err
    assert result["warnings"] and all(line in captured.err for line in result["warnings"])
    assert result["error_at"][0]["k"] == 0.3 and 0 < result["error_at"][0]["error"] < 0.1
    assert result["k_range"] == pytest.approx([np.pi / 35, np.pi / 5])
    assert main(["fit-rfa", str(csv), "--weight-range", "0.2", "0.35", "--weight", "10",
                 "--no-mass-term", "--error-at", "0.3"]) == 0
    out = capsys.readouterr().out
    assert "at k = 0.3:" in out and "maximum:" in out


def test_mass_ratio_is_the_a2_that_cancels_the_structural_mass(example):
    """A2 = mass_ratio makes the model's added mass (models/aero.py) equal −M exactly."""
    import casadi as ca

    from ersa.models.aero import aeroelastic_terms

    s = dataclasses.replace(example.section, static_unbalance=1500.0)
    mu = mass_ratio(s.mass, s.static_unbalance, s.inertia, example.air.density, s.half_width)
    rfa = dataclasses.replace(example.aero, A2=mu)
    x = ca.SX.sym("x", 2)
    terms = aeroelastic_terms(rfa, example.air.density, s.half_width, x, x,
                              ca.SX.sym("ae", 2), ca.SX.sym("v"))
    M = np.array([[s.mass, s.static_unbalance], [s.static_unbalance, s.inertia]])
    np.testing.assert_allclose(terms.added_mass, -M, rtol=1e-12)


def test_roger_fit_meets_the_mass_bound_too(example):
    sparse = humped_plate(SEVEN)
    constraints = fit_constraints(DerivativeAero(sparse, ""), example.section, example.air)
    free = ersa.rfa.fit_roger(sparse, [0.15, 6.0])
    bounded = ersa.rfa.fit_roger(sparse, [0.15, 6.0], constraints)
    assert total_mass_margin(example, free.rfa) < 0.5
    assert bounded.details["mass_bound_active"]
    assert total_mass_margin(example, bounded.rfa) >= 0.5 - 1e-6


def test_error_at_a_data_point_is_the_error_there():
    fit = fit_minimum_state(humped_plate(SEVEN), 2)
    q = fit.data.transfer_matrix()
    at = np.abs(fit.rfa.evaluate(fit.data.k) - q) / np.abs(q).max(axis=0)
    for i, k in enumerate(fit.data.k):
        assert fit.error_at(k) == pytest.approx(at[i].max(), rel=1e-12)
    assert max(fit.error_at(k) for k in fit.data.k) == pytest.approx(fit.max_rel_error)


def test_flutter_reports_the_fit_at_the_flutter_frequency(example_data, write_config,
                                                          tmp_path, capsys):
    csv = tmp_path / "seven.csv"
    humped_plate(SEVEN).to_csv(csv, "scanlan")
    example_data["aero"] = {"model": "derivatives", "derivatives": str(csv)}
    path = write_config(example_data)
    assert main(["flutter", str(path), "--damper", "none", "--json"]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    fit = result["rfa_fit"]
    k = 2 * math.pi * result["frequency_hz"] * example_data["section"]["half_width"] / \
        result["v_crit"]
    assert fit["k_flutter"] == pytest.approx(k) and fit["inside_data"]
    assert 0 < fit["error_at_flutter"] < fit["max_rel_error"]
    # the record of the one checked fit (ersa.aero_model): accepted, p-k's speed beside
    record = fit["record"]
    assert record["accepted"] and record["kind"] == "fitted"
    assert result["v_crit"] == pytest.approx(record["checks"]["pk"]["v_crit"], rel=0.005)
    assert "RFA fit of" not in captured.err  # the candidates' own warnings stay in the record
