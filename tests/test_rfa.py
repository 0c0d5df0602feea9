"""Flutter derivatives, Theodorsen's plate and the RFA fits (Eqs. 14–20)."""

from __future__ import annotations

import json
import math

import independent
import numpy as np
import pytest
from figures import check_derivatives_figure, check_png, record

import ersa
from ersa.cli import main
from ersa.models import aerodata
from ersa.rfa import (
    FitConstraints,
    FlutterDerivatives,
    fit_minimum_state,
    fit_roger,
    flat_plate_derivatives,
    read_derivatives,
    theodorsen_function,
)
from ersa.rfa.fitting import _bounded_lstsq

V_RED = np.linspace(2.0, 20.0, 15)
K = np.pi / V_RED


@pytest.fixture(scope="module")
def paper_rfa():
    return ersa.load_config(ersa.example_path()).aero


def test_scanlan_factors_on_a_hand_example():
    # Eqs. (16)–(17): c'_hh = 2/π H4*, c''_hh = 2/π H1*, c'_hα = 4/π H3*, c''_hα = 4/π H2*,
    # c'_αh = 4/π A4*, c''_αh = 4/π A1*, c'_αα = 8/π A3*, c''_αα = 8/π A2*; K = 2k
    fd = FlutterDerivatives.from_scanlan(K=[1.0], H1=[1.0], H2=[2.0], H3=[3.0], H4=[4.0],
                                         A1=[5.0], A2=[6.0], A3=[7.0], A4=[8.0])
    assert fd.k[0] == 0.5
    c = fd.coefficients[0]
    pi = math.pi
    assert c[0, 0] == pytest.approx(2 / pi * 4 + 2j / pi * 1)
    assert c[0, 1] == pytest.approx(4 / pi * 3 + 4j / pi * 2)
    assert c[1, 0] == pytest.approx(4 / pi * 8 + 4j / pi * 5)
    assert c[1, 1] == pytest.approx(8 / pi * 7 + 8j / pi * 6)


def test_scanlan_round_trip_is_exact(paper_rfa):
    fd = FlutterDerivatives.from_transfer_matrix(K, paper_rfa.evaluate(K))
    back = FlutterDerivatives.from_scanlan(**fd.to_scanlan())
    np.testing.assert_allclose(back.k, fd.k, rtol=0, atol=0)
    np.testing.assert_allclose(back.coefficients, fd.coefficients, rtol=1e-15)


def test_csv_round_trip_in_both_notations(paper_rfa, tmp_path):
    fd = FlutterDerivatives.from_transfer_matrix(K, paper_rfa.evaluate(K))
    for notation in ("complex", "scanlan"):
        path = tmp_path / f"{notation}.csv"
        fd.to_csv(path, notation=notation, comment="test data")
        back = read_derivatives(path)
        np.testing.assert_allclose(back.coefficients, fd.coefficients, rtol=1e-9)
    text = (tmp_path / "complex.csv").read_text().replace("k,chh_re", "v_red,chh_re")
    rows = text.splitlines()
    first = rows[2].split(",")
    rows[2] = ",".join([repr(math.pi / float(first[0]))] + first[1:])
    (tmp_path / "vred.csv").write_text("\n".join(rows[:3]) + "\n")
    assert read_derivatives(tmp_path / "vred.csv").k[0] == pytest.approx(float(first[0]))


@pytest.mark.parametrize("body, key, problem", [
    ("k,chh_re,chh_im,cha_re,cha_im,cah_re,cah_im,caa_re,caa_im\n0.1,1,1,1,1,1,nan,1,1\n",
     "row 3, column cah_im", "finite number"),
    ("K,H1,H2,h1*\n0.1,1,1,1\n", "row 2, column h1*", "repeats a column"),  # repeated
    # rows are averaged (tests/test_derivatives.py), a repeated column is an error
    ("k,chh_re,chh_im\n0.1,1,1\n", "row 2", "header must be"),
    ("K,H1,H2,H3,H4,A1,A2,A3,A4\n0.1,1,1,1,1,1,1,1\n", "row 3", "has 8 values"),
    ("K,H1,H2,H3,H4,A1,A2,A3,A4\n-0.1,1,1,1,1,1,1,1,1\n", "row 3, column K", "positive"),
    ("K,H1,H2,H3,H4,A1,A2,A3,A4\n0.1,1,1,1,1,1,1,1,x\n", "row 3, column A4", "finite"),
])
def test_bad_csv_names_file_row_and_column(tmp_path, body, key, problem):
    path = tmp_path / "bad.csv"
    path.write_text("# a comment\n" + body)  # rows count the file's lines
    with pytest.raises(ersa.ConfigError) as info:
        read_derivatives(path)
    assert str(info.value).startswith(f"{path}: {key}: ") and problem in str(info.value)


def test_too_few_points_for_the_fit(tmp_path, paper_rfa):
    fd = FlutterDerivatives.from_transfer_matrix(K[:4], paper_rfa.evaluate(K[:4]))
    fd.to_csv(tmp_path / "few.csv")
    with pytest.raises(ersa.ConfigError, match="has 4 data rows; the fit needs at least 5"):
        read_derivatives(tmp_path / "few.csv", min_points=5)


def test_theodorsen_function_matches_tables():
    # tabulated C(k) = F + iG (e.g. Bisplinghoff, Ashley & Halfman)
    table = {0.1: 0.8319 - 0.1723j, 0.5: 0.5979 - 0.1507j, 1.0: 0.5394 - 0.1003j}
    for k, value in table.items():
        assert abs(theodorsen_function(k) - value) < 2e-4
    assert abs(theodorsen_function(1e-6) - 1) < 1e-4 and abs(theodorsen_function(1e3) - 0.5) < 1e-3
    q = flat_plate_derivatives(np.array([1e-7])).transfer_matrix()[0]
    assert q[0, 1].real == pytest.approx(-2, abs=1e-5) and q[1, 1].real == pytest.approx(1, 1e-5)


def test_minimum_state_recovers_a_known_rfa(paper_rfa):
    fd = FlutterDerivatives.from_transfer_matrix(K, paper_rfa.evaluate(K))
    fit = fit_minimum_state(fd, 2)
    np.testing.assert_allclose(fit.lags, paper_rfa.lags, rtol=1e-6)
    k_dense = np.pi / np.linspace(2, 20, 200)
    truth = paper_rfa.evaluate(k_dense)
    error = np.abs(fit.rfa.evaluate(k_dense) - truth).max(axis=0) / np.abs(truth).max(axis=0)
    assert error.max() < 1e-6 and fit.max_rel_error < 1e-6
    assert fit.details["final_solver"] == "numpy" and fit.warnings == ()  # bound inactive


def test_minimum_state_with_three_lags_recovers_another_rfa():
    truth = ersa.RationalFunctionApproximation(
        A0=[[0.1, -2.0], [0.05, 1.0]], A1=[[-1.5, -0.4], [0.3, -0.2]],
        A2=[[-0.8, 0.0], [0.0, -0.12]], D=[[0.4, -0.2, 0.1], [-0.1, 0.05, 0.3]],
        E=[[-0.3, 1.0], [0.8, 0.2], [0.1, -0.6]], lags=[0.1, 0.35, 1.2])
    k = np.pi / np.geomspace(1.5, 30, 30)
    fit = fit_minimum_state(FlutterDerivatives.from_transfer_matrix(k, truth.evaluate(k)), 3,
                            solver="numpy", starts=4)
    assert fit.max_rel_error < 1e-6
    np.testing.assert_allclose(np.sort(fit.lags), truth.lags, rtol=1e-4)


def test_noisy_scanlan_data_gives_an_rfa_close_to_the_truth(paper_rfa, tmp_path):
    rng = np.random.default_rng(5)
    k = np.pi / np.linspace(2, 20, 20)
    q = paper_rfa.evaluate(k)
    noisy = q * (1 + 0.01 * rng.standard_normal(q.shape))  # 1 % noise
    FlutterDerivatives.from_transfer_matrix(k, noisy).to_csv(tmp_path / "d.csv", "scanlan")
    fit = fit_minimum_state(read_derivatives(tmp_path / "d.csv"), 2, solver="numpy")
    k_dense = np.pi / np.linspace(2, 20, 100)
    truth = paper_rfa.evaluate(k_dense)
    error = np.abs(fit.rfa.evaluate(k_dense) - truth).max(axis=0) / np.abs(truth).max(axis=0)
    # a least-squares fit through 1 % noise errs by about the noise (measured 1.1 %)
    assert error.max() < 0.015


def test_theodorsen_plate_with_two_lags_within_a_quarter_percent():
    """The 2-lag minimum-state optimum on v_red 2–20 errs by 0.22 % (tests/golden.toml),
    between the fitted points too: measured here against C(k) from scipy.special's
    Hankel functions on 2000 points (tests/independent.py)."""
    fit = fit_minimum_state(flat_plate_derivatives(), 2, solver="numpy")
    assert fit.max_rel_error < 0.0025
    rfa = fit.rfa
    Q = independent.rfa_transfer({"A0": rfa.A0, "A1": rfa.A1, "A2": rfa.A2, "D": rfa.D,
                                  "E": rfa.E, "R": rfa.lags})
    plate = independent.theodorsen_transfer()
    k = np.pi / np.linspace(2, 20, 2000)
    truth = np.array([plate(x) for x in k])
    error = np.abs(np.array([Q(x) for x in k]) - truth).max(axis=0) / np.abs(truth).max(axis=0)
    assert error.max() < 0.0025


def test_roger_with_given_lags_equals_numpy_least_squares(paper_rfa):
    fd = FlutterDerivatives.from_transfer_matrix(K, paper_rfa.evaluate(K))
    lags = np.array([0.15, 0.6])
    fit = fit_roger(fd, lags)
    q = fd.transfer_matrix()
    for m in range(2):
        for n in range(2):
            ik = 1j * fd.k
            basis = np.column_stack([np.ones_like(ik), ik, ik**2,
                                     *(ik / (ik + r) for r in lags)])
            scale = np.abs(q[:, m, n]).max()
            rows = np.vstack([basis.real, basis.imag]) / scale
            target = np.concatenate([q[:, m, n].real, q[:, m, n].imag]) / scale
            coef = np.linalg.lstsq(rows, target, rcond=None)[0]
            got = [fit.rfa.A0[m, n], fit.rfa.A1[m, n], fit.rfa.A2[m, n],
                   fit.rfa.D[m, n], fit.rfa.D[m, 2 + n]]
            np.testing.assert_allclose(got, coef, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(fit.rfa.lags, [0.15, 0.15, 0.6, 0.6])


@pytest.mark.parametrize("rows", [60, 848])  # 848: a fit's 106 frequencies x 8
def test_cvxpy_and_numpy_solve_the_same_subproblem(rows):
    """The exact boundary solution (solved on the QR triangle of [G y]) against Clarabel's
    LMI on the whole G."""
    rng = np.random.default_rng(1)
    G = rng.normal(size=(rows, 14))
    y = rng.normal(size=rows)
    fixed = {0: 0.3, 4: 0.0}
    free, _ = _bounded_lstsq(G, y, fixed, None, "numpy")
    assert free[0] == 0.3 and free[4] == 0.0
    a2 = free[8:12].reshape(2, 2)
    # a bound the unconstrained A2 breaks: both solvers meet it, with the same optimum
    bound = 0.5 * (a2 + a2.T) - np.diag([0.4, 0.1])
    a, active_a = _bounded_lstsq(G, y, fixed, bound, "numpy")
    b, active_b = _bounded_lstsq(G, y, fixed, bound, "cvxpy")
    assert active_a and active_b
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    for theta in (a, b):
        sym = 0.5 * (theta[8:12].reshape(2, 2) + theta[8:12].reshape(2, 2).T)
        assert np.linalg.eigvalsh(bound - sym).min() > -1e-7
    cost = [np.sum((G @ t - y) ** 2) for t in (free, a, b)]
    assert cost[0] < cost[1] == pytest.approx(cost[2], rel=1e-6)


def test_constraints_steady_state_no_mass_term_and_weights(paper_rfa):
    fd = FlutterDerivatives.from_transfer_matrix(K, paper_rfa.evaluate(K))
    steady = np.array([[0.0, -2.0], [0.0, 1.0]])
    fit = fit_minimum_state(fd, 2, FitConstraints(steady_state=steady, no_mass_term=True),
                            solver="numpy")
    np.testing.assert_allclose(fit.rfa.A0, steady, atol=1e-12)
    np.testing.assert_allclose(fit.rfa.A2, 0.0, atol=1e-12)
    # a corrupted point with zero weight is ignored
    q = fd.transfer_matrix().copy()
    q[7] *= 3.0  # (data are stored by ascending k; the weights follow that order)
    bad = FlutterDerivatives.from_transfer_matrix(fd.k, q)
    fit = fit_minimum_state(bad, 2, FitConstraints(frequency_weights=np.where(
        np.arange(K.size) == 7, 0.0, 1.0)), solver="numpy")
    np.testing.assert_allclose(fit.lags, paper_rfa.lags, rtol=1e-5)


def test_config_points_at_derivatives_and_theodorsen(example_data, write_config, tmp_path,
                                                     monkeypatch):
    monkeypatch.setenv("ERSA_CACHE_DIR", str(tmp_path / "cache"))
    example_data["aero"] = {"model": "derivatives", "lags": 2,
                            "derivatives": str(ersa.example_path("great_belt_derivatives.csv")),
                            "static": example_data["aero"]["static"]}
    config = ersa.load_config(write_config(example_data))
    model = ersa.build_model(config, "era")  # the checked model of ersa.aero_model
    assert ersa.aero_model(config).accepted
    assert model.state_names[-ersa.aero_model(config).rfa.n_lags:][0] == "ae1"
    assert len(list((tmp_path / "cache" / "aeromodel").glob("*.json"))) == 1
    # the fitting layer alone, with the description's options, recovers the sampled RFA
    aero = config.aero
    rfa = aerodata.fit_report(aero.data, aero.lags, aero.method,
                              aerodata.fit_constraints(aero, config.section, config.air)).rfa
    np.testing.assert_allclose(rfa.lags, [0.2021, 0.5840], rtol=1e-6)
    example_data["aero"] = {"model": "theodorsen", "lags": 3}
    config = ersa.load_config(write_config(example_data, "plate.toml"))
    assert aerodata.aero_rfa(config.aero).n_lags == 3
    example_data["aero"] = {"model": "derivatives", "derivatives": "missing.csv"}
    with pytest.raises(ersa.ConfigError, match="aero.derivatives: file .* does not exist"):
        ersa.load_config(write_config(example_data, "bad.toml"))


def test_cli_fit_rfa_recovers_eq25_and_pins_today(capsys, tmp_path, golden, printed,
                                                  monkeypatch):
    """The table was sampled from Eq. (25): the fit's error is 0 but for the optimiser's
    residual, whose printed 4e-10 is a regression pin; the lags are the paper's."""
    drawn = record(monkeypatch, "plot_derivatives")
    data = ersa.example_path("great_belt_derivatives.csv")
    out, plot = tmp_path / "rfa.toml", tmp_path / "fig3.png"
    assert main(["fit-rfa", str(data), "--out", str(out), "--plot", str(plot), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["max_rel_error"] < 1e-8
    printed(result["max_rel_error"], golden["fit"]["great_belt_max_rel_error"], "fit error")
    printed(result["lags"], golden["fit"]["great_belt_lags"], "fitted lags")
    assert np.allclose(result["lags"], [0.2021, 0.5840], rtol=1e-5)  # Eq. (25)'s, recovered
    assert {"A0", "A1", "A2", "D", "E"} <= set(result)
    rfa = aerodata.load_rfa(out)
    np.testing.assert_allclose(rfa.A0, result["A0"])
    check_png(plot)
    figure, (table, fitted, reference, _) = drawn.one()
    # the markers are the CSV's values, the line Eq. (18) of the fit, the dashes the plate
    csv = independent.read_table(data)
    order = np.argsort(csv["k"])
    np.testing.assert_allclose(table.k, csv["k"][order], rtol=1e-12)
    for j, name in enumerate(("chh", "cha", "cah", "caa")):
        np.testing.assert_allclose(table.coefficients[:, j // 2, j % 2],
                                   (csv[f"{name}_re"] + 1j * csv[f"{name}_im"])[order],
                                   rtol=1e-12)
    check_derivatives_figure(figure, table, fitted, reference)
    assert main(["fit-rfa"]) == 2
    assert main(["fit-rfa", "--theodorsen", "--method", "roger", "--lag-values", "0.1",
                 "0.5"]) == 0
    assert "roger RFA" in capsys.readouterr().out
