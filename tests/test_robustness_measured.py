"""Robustness on measured derivatives: the 7-point bluff table of tests/sparse_tables.py.

Before issue 19 every figure read 1.00 m/s (the lowest searched speed) and every
sensitivity 0: the study fitted the table without the section's mass bound, that fit was
unstable at the lowest speed, and the evaluator turned "unstable at the lowest speed" into
that speed. The expectations here come from a flutter determinant written in this file
(the classic frequency-domain eigenproblem in ω² at fixed k, on the table's interpolant),
and the sensitivities from its central finite differences.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np
import pytest
from scipy.optimize import brentq
from sparse_tables import sparse_table

from ersa.config import Air, Config, DerivativeAero, Section
from ersa.errors import ErsaError
from ersa.flutter import critical_speed, pk_critical_speed
from ersa.models.system import build_model
from ersa.rfa import FlutterDerivatives
from ersa.robustness import DERIVATIVES, RobustnessSettings, prepare, robustness

SECTION = Section(mass=17800.0, inertia=2.10e6, half_width=15.5, frequency_vertical=0.100,
                  frequency_torsional=0.18985)  # Great Belt East, erection stage
RHO = 1.25
TABLE = sparse_table("bluff", noise=0.03, seed=1)   # 7 rows, V* = 5–35, 3 % noise
CONFIG = Config(SECTION, Air(RHO), DerivativeAero(TABLE, "bluff.csv"))
V_RANGE = (20.0, 60.0)


def determinant_speed(table: FlutterDerivatives) -> float:
    """Flutter speed [m/s] of the undamped section: at fixed k, harmonic motion
    q e^{iωt} solves K q = ω² [M + (πρb⁴/k²) S Q(k) S] q (U = ωb/k, S = diag(1/b, 1));
    flutter is where an eigenvalue ω² turns real, the lowest U = b √ω² / k of them."""
    b, m, inertia = SECTION.half_width, SECTION.mass, SECTION.inertia
    M = np.diag([m, inertia])
    K = np.diag([m * (2 * math.pi * SECTION.frequency_vertical) ** 2,
                 inertia * (2 * math.pi * SECTION.frequency_torsional) ** 2])
    S = np.diag([1.0 / b, 1.0])

    def roots(k: float) -> np.ndarray:
        total = M + math.pi * RHO * b**4 / k**2 * S @ table.transfer(k) @ S
        lam = np.linalg.eigvals(np.linalg.solve(total, K))
        return lam[np.argsort(lam.real)]

    ks = np.geomspace(0.05, 1.5, 400)
    imag = np.array([roots(k).imag for k in ks])
    speeds = []
    for j in range(2):
        for i in np.flatnonzero(np.sign(imag[1:, j]) != np.sign(imag[:-1, j])):
            k = brentq(lambda kk, j=j: roots(kk)[j].imag, ks[i], ks[i + 1], xtol=1e-13)
            lam = roots(k)[j].real
            if lam > 0:
                speeds.append(b * math.sqrt(lam) / k)
    return min(speeds)


def scaled(table: FlutterDerivatives, name: str, factor: float) -> FlutterDerivatives:
    """The table with Scanlan's ``name`` multiplied by ``factor`` at every V*."""
    values = table.to_scanlan()
    values[name] = values[name] * factor
    return FlutterDerivatives.from_scanlan(**values)


@cache
def pk_study():
    settings = RobustnessSettings(method="pk", samples=8, scatter=0.05, v_range=V_RANGE,
                                  v_step=1.0, tol=1e-5)
    return robustness(CONFIG, None, settings)


def test_the_determinant_and_pk_agree_on_the_table():
    v = determinant_speed(TABLE)
    pk = pk_critical_speed(CONFIG, derivatives=TABLE, v_range=V_RANGE, tol=1e-6)
    assert pk.kind == "flutter" and pk.v_crit == pytest.approx(v, rel=1e-3)


def test_robustness_on_the_bluff_table_is_centred_on_pk():
    result = pk_study()
    v = determinant_speed(TABLE)
    assert result.v_crit_nominal == pytest.approx(v, rel=0.005)
    q = result.quantiles()
    assert q["5"] < q["50"] < q["95"]
    assert q["5"] < result.v_crit_nominal < q["95"]
    assert 0.8 * v < q["5"] and q["95"] < 1.2 * v
    assert result.below_range == 0 and result.warnings == ()
    assert result.worst_case.v_crit <= np.min(result.samples)


def test_robustness_sensitivities_match_finite_differences_of_the_determinant():
    """∂v/∂ε_j for X_j → (1 + ε_j) X_j, by central differences (ε = ±1 %) here."""
    result = pk_study()
    eps = 0.01
    for name in DERIVATIVES:
        fd = (determinant_speed(scaled(TABLE, name, 1 + eps))
              - determinant_speed(scaled(TABLE, name, 1 - eps))) / (2 * eps)
        assert result.sensitivities[name] == pytest.approx(fd, rel=0.01, abs=0.01), name
    assert max(abs(s) for s in result.sensitivities.values()) > 1.0  # not all zero


def test_statespace_sensitivities_match_finite_differences_of_the_rfa_model():
    """The eigenvalue gradient of the study against central differences of the state-space
    critical speed of a model built anew from the changed RFA."""
    settings = RobustnessSettings(samples=2, v_range=V_RANGE, tol=1e-7)
    problem = prepare(CONFIG, None, settings)
    from ersa.robustness import _rfa, _sensitivities

    nominal = problem.critical_speed(np.zeros((8, settings.functions)))
    by_relative, _ = _sensitivities(problem, nominal)
    eps = 1e-3
    for j in (DERIVATIVES.index("A2"), DERIVATIVES.index("H3"), DERIVATIVES.index("A1")):
        speeds = []
        for sign in (1.0, -1.0):
            theta = problem.theta0 + problem.relative_map[:, j] * sign * eps
            config = dataclasses.replace(CONFIG, aero=_rfa(theta, problem.rfa.lags))
            speeds.append(critical_speed(build_model(config), v_range=V_RANGE,
                                         tol=1e-7).v_crit)
        fd = (speeds[0] - speeds[1]) / (2 * eps)
        assert by_relative[j] == pytest.approx(fd, rel=0.01, abs=0.01), DERIVATIVES[j]


def test_statespace_robustness_nominal_is_pk_on_the_bluff_table():
    result = robustness(CONFIG, None, RobustnessSettings(samples=4, v_range=V_RANGE))
    assert result.v_crit_nominal == pytest.approx(determinant_speed(TABLE), rel=0.005)


def test_samples_unstable_at_the_lowest_speed_are_counted_not_valued():
    """Starting the search just below the nominal speed puts part of the samples below
    the range: they are counted and warned about, and no figure reads the lowest speed."""
    nominal = prepare(CONFIG, None, RobustnessSettings(samples=1)).critical_speed(
        np.zeros((8, 3)))
    lowest = round(nominal - 0.3, 2)
    settings = RobustnessSettings(samples=24, scatter=0.1, v_range=(lowest, 80.0))
    result = robustness(CONFIG, None, settings)
    below = int(np.count_nonzero(np.isnan(result.samples)))
    assert 0 < below < result.samples.size and result.below_range == below
    assert any(f"{below} of 24 samples" in w for w in result.warnings)
    valued = result.samples[~np.isnan(result.samples)]
    assert np.all(valued > lowest)
    assert result.quantiles([0.0])["0"] == pytest.approx(valued.min())
    summary = result.summary()
    assert summary["below_range"] == below and summary["samples"].count(None) == below
    assert result.probability_below(lowest + 1e-9) == pytest.approx(below / 24)
    assert result.worst_case.v_crit is None and result.conservative_quantile(1.0) is None


def test_a_nominal_model_unstable_at_the_lowest_speed_is_refused():
    nominal = pk_critical_speed(CONFIG, derivatives=TABLE, v_range=V_RANGE).v_crit
    settings = RobustnessSettings(samples=2, method="pk", v_range=(nominal + 2.0, 80.0))
    with pytest.raises(ErsaError, match="unstable at the lowest searched speed"):
        robustness(CONFIG, None, settings)
