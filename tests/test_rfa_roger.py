"""Roger's fit keeps its lags in the lag box, and the fit's pointwise error per derivative.

Expectations from outside the fit: Theodorsen's closed form between the samples and its
static limit Q(0) = [[0, −2], [0, 1]] (C(0) = 1), an RFA that reproduces its data exactly
(so a perturbation put into one row is the only error), and the box itself.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from sparse_tables import sparse_table

from ersa.cli import main
from ersa.config import Air, Config, DerivativeAero, Section
from ersa.errors import InputError
from ersa.rfa import (
    FitConstraints,
    FlutterDerivatives,
    RationalFunctionApproximation,
    fit_rfa,
    pointwise_errors,
)
from ersa.rfa.fitting import ROGER_SEPARATION, lag_bounds
from ersa.rfa.theodorsen import flat_plate_transfer

TABLES = {"plate": sparse_table("plate"), "noisy plate": sparse_table("plate", noise=0.03, seed=1),
          "bluff": sparse_table("bluff", noise=0.03, seed=1)}


def _inside(lags: np.ndarray, box: tuple[float, float]) -> bool:
    return bool(np.all(lags >= box[0] * (1 - 1e-9)) and np.all(lags <= box[1] * (1 + 1e-9)))


@pytest.mark.parametrize("name", list(TABLES))
@pytest.mark.parametrize("lags", [2, 3])
def test_roger_lags_stay_in_the_default_box_and_apart(name, lags):
    """Before, the unbounded search put a bluff table's lag at 4018 (box: up to 6.3)."""
    data = TABLES[name]
    fit = fit_rfa(data, lags, "roger")
    distinct = np.unique(fit.lags)
    assert distinct.size == lags
    assert _inside(distinct, lag_bounds(data.k))
    assert np.all(np.diff(np.log(distinct)) >= math.log(ROGER_SEPARATION) - 1e-9)
    assert np.all(np.isfinite(fit.rfa.D)) and np.abs(fit.rfa.A0).max() < 100


def test_roger_honours_an_explicit_lag_bound_through_the_description():
    """``[aero] lag_bounds`` reaches Roger's search through the description's fit."""
    box = (0.05, 0.5)
    section = Section(mass=17000.0, inertia=1.5e6, half_width=14.0,
                      frequency_vertical=0.18, frequency_torsional=0.42)
    aero = DerivativeAero(TABLES["bluff"], "bluff.csv", lags=2, method="roger",
                          fit=FitConstraints(lag_bounds=box))
    from ersa.flutter.aeromodel import aero_model

    rfa = aero_model(Config(section, Air(1.25), aero)).rfa  # the description's one model
    assert _inside(rfa.lags, box)
    with pytest.raises(InputError, match="no room"):
        fit_rfa(TABLES["bluff"], 3, "roger", FitConstraints(lag_bounds=(0.1, 0.12)))
    with pytest.raises(InputError, match="outside the lag bounds"):
        fit_rfa(TABLES["bluff"], [0.01, 0.2], "roger", FitConstraints(lag_bounds=box))


def test_roger_on_the_plate_reproduces_theodorsen_between_the_samples():
    """7 plate points (V* = 5–35): the bounded fit matches the closed form between the
    samples and its A0 tends to the plate's Q(0) as lags are added."""
    data = TABLES["plate"]
    k = np.geomspace(data.k_min, data.k_max, 60)
    exact = flat_plate_transfer(k)
    errors, gaps = [], []
    for lags in (1, 2, 3):
        fit = fit_rfa(data, lags, "roger")
        errors.append(np.abs(fit.rfa.evaluate(k) - exact).max() / np.abs(exact).max())
        gaps.append(np.abs(fit.rfa.A0 - [[0.0, -2.0], [0.0, 1.0]]).max())
    assert errors[0] < 0.02 and errors[1] < 0.003 and errors[2] < 5e-4
    assert gaps[0] > gaps[1] > gaps[2] and gaps[1] < 0.1


def _exact_rfa_data() -> tuple[RationalFunctionApproximation, FlutterDerivatives]:
    rfa = RationalFunctionApproximation(
        np.array([[0.05, -1.9], [0.01, 0.95]]), np.array([[-2.0, -2.1], [0.5, -0.4]]),
        np.array([[-1.0, 0.0], [0.0, -0.12]]), np.array([[0.3, -0.2], [0.1, 0.05]]),
        np.array([[1.0, 0.2], [0.4, 1.0]]), np.array([0.1, 0.5]))
    k = math.pi / np.linspace(2.0, 20.0, 10)
    return rfa, FlutterDerivatives.from_transfer_matrix(k, rfa.evaluate(k), "exact")


def test_pointwise_error_finds_a_local_misfit_where_the_aggregate_hides_it():
    """Data equal to an RFA except H1* at V* = 16, changed by 16 % of c_hh's size there:
    the pointwise error is 16 % at V* = 16, the aggregate (÷ max_k |Q_hh|) far smaller."""
    rfa, data = _exact_rfa_data()
    scanlan = data.to_scanlan()
    V = math.pi / data.k
    i = int(np.argmin(np.abs(V - 16.0)))
    size = math.hypot(scanlan["H1"][i], scanlan["H4"][i])
    scanlan["H1"][i] += 0.16 * size
    changed = FlutterDerivatives.from_scanlan(**scanlan)
    errors = pointwise_errors(rfa, changed)
    assert list(errors) == ["H1", "H2", "H3", "H4", "A1", "A2", "A3", "A4"]
    worst = errors["H1"]
    expected = 0.16 * size / math.hypot(scanlan["H1"][i], scanlan["H4"][i])
    assert worst.error == pytest.approx(expected, rel=1e-9)
    assert worst.reduced_velocity == pytest.approx(16.0)
    assert all(e.error < 1e-9 for n, e in errors.items() if n != "H1")
    q = changed.transfer_matrix()
    aggregate = np.abs(rfa.evaluate(changed.k) - q)[:, 0, 0].max() / np.abs(q[:, 0, 0]).max()
    assert aggregate < worst.error / 3


def test_fit_rfa_prints_and_writes_the_pointwise_errors(tmp_path, capsys):
    csv = tmp_path / "bluff.csv"
    TABLES["bluff"].to_csv(csv, notation="scanlan")
    assert main(["fit-rfa", str(csv), "--method", "roger", "--lags", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    fit = fit_rfa(TABLES["bluff"], 2, "roger")
    assert _inside(np.array(out["lags"]), lag_bounds(TABLES["bluff"].k))
    for name, e in pointwise_errors(fit.rfa, fit.data).items():
        assert out["pointwise"][name]["error"] == pytest.approx(e.error, rel=1e-6)
        assert out["pointwise"][name]["v_star"] == pytest.approx(e.reduced_velocity)
    assert main(["fit-rfa", str(csv), "--method", "roger", "--lags", "2"]) == 0
    text = capsys.readouterr().out
    assert "A2*: max" in text and "at V* =" in text


def test_flutter_runs_on_a_bounded_roger_fit(tmp_path, capsys):
    """The saved Roger fit is a model every command can read: no internal error."""
    csv, rfa = tmp_path / "bluff.csv", tmp_path / "rfa.toml"
    TABLES["bluff"].to_csv(csv, notation="scanlan")
    assert main(["fit-rfa", str(csv), "--method", "roger", "--lags", "2", "--out",
                 str(rfa)]) == 0
    toml = tmp_path / "deck.toml"
    toml.write_text("[section]\nmass = 17000.0\ninertia = 1.5e6\nhalf_width = 14.0\n"
                    "frequency_vertical = 0.18\nfrequency_torsional = 0.42\n"
                    + rfa.read_text().split("\n", 1)[1])
    capsys.readouterr()
    assert main(["flutter", str(toml), "--json"]) == 0
    assert "v_crit" in json.loads(capsys.readouterr().out)
