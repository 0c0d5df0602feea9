"""The fit's modes against p-k's from still air to flutter: an RFA whose aerodynamic mass
A2 moves a still-air frequency is not accepted, whatever its flutter speed.

The case: the 28 m deck of tests/test_aero_model.py (m 17 t/m, I 1.5e6 kg m²/m,
f 0.18 / 0.42 Hz, b 14 m) on Theodorsen's plate at V* = 2–20 (10 points) with a
mass-like term added to the moment, Q_αα += −a k² (a = 3): inside the table it is an
inertia −πρb⁴ a on α (a third of the deck's, μ_αα = I/(πρb⁴) = 9.9), which the best fit
takes into its A2. Outside the table, below V* = 2 (low wind), the default 'quasi-steady'
extrapolation holds Re Q, so the table's forces vanish with the wind and p-k's still-air
frequencies are the structure's, √(k_α/I)/2π; the fit keeps its A2 at every speed. The
expectations are computed here: the structure's frequencies from K and M, the fit's
still-air frequencies from K and M − πρb⁴ S A2 S (numpy's eigenvalues of the 2×2 pencil,
not ersa's state space).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_aero_model import F_A, F_H, INERTIA, MASS, RHO, ZETA, B, deck_config, write_deck

import ersa
from ersa.cli import main
from ersa.flutter import critical_speed, pk_critical_speed
from ersa.flutter.aeromodel import check_fit
from ersa.rfa import FlutterDerivatives, fit_rfa
from ersa.rfa.constraints import FitConstraints, mass_ratio
from ersa.rfa.theodorsen import flat_plate_transfer

A_MASS = 3.0
"""a of the table's Q_αα += −a k²."""
V_RANGE = (1.0, 150.0)


def massy_table(a: float = A_MASS) -> FlutterDerivatives:
    v_star = np.linspace(2.0, 20.0, 10)
    k = math.pi / v_star
    q = flat_plate_transfer(k).copy()
    q[:, 1, 1] -= a * k**2
    return FlutterDerivatives.from_transfer_matrix(k, q, "massy")


def still_air_hz(a2: np.ndarray | None = None) -> np.ndarray:
    """Undamped still-air frequencies [Hz] of the section, ascending: √eig(M_t⁻¹K)/2π with
    K = diag(m ω_h², I ω_α²) and M_t = M − πρb⁴ S A2 S, S = diag(1/b, 1) (A2 = 0: the
    structure alone)."""
    b = B / 2
    M = np.diag([MASS, INERTIA])
    K = np.diag([MASS * (2 * math.pi * F_H) ** 2, INERTIA * (2 * math.pi * F_A) ** 2])
    if a2 is not None:
        S = np.diag([1 / b, 1.0])
        M = M - math.pi * RHO * b**4 * S @ np.asarray(a2) @ S
    return np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real)) / (2 * math.pi)


def test_a_fit_that_moves_the_still_air_torsion_frequency_is_refused_by_its_check():
    """The best 1-lag fit reproduces p-k's
    flutter speed, which the former rule alone checked, but its A2 raises the still-air
    torsion frequency; the check says so in one line naming the mode, speed, both
    frequencies."""
    table = massy_table()
    config = deck_config(table)
    b = B / 2
    mu = mass_ratio(MASS, 0.0, INERTIA, RHO, b)
    # fitted as aero_model fits: the table's interpolant, dense around p-k's flutter k
    # and weighted there, the static limit A0 = Q(0) fixed, the mass bounded
    k_f = pk_critical_speed(config, v_range=V_RANGE).details["k_crit"]
    k = np.unique(np.concatenate([np.geomspace(table.k_min, table.k_max, 40),
                                  np.geomspace(0.7 * k_f, 1.4 * k_f, 15)]))
    dense = FlutterDerivatives.from_transfer_matrix(k, table.interpolate(k), "dense")
    constraints = FitConstraints(steady_state=table.transfer(1e-6).real, mass_ratio=mu,
                                 weight_range=(0.9 * k_f, 1.11 * k_f), weight=100.0)
    fit = fit_rfa(dense, 1, constraints=constraints, seed=0)
    a2 = fit.rfa.A2
    assert a2[1, 1] > 0.1 * mu[1, 1]  # the fit took a large share of the inertia away
    check = check_fit(config, fit.rfa, table, v_range=V_RANGE)
    f_struct, f_fit = still_air_hz(), still_air_hz(a2)
    assert f_fit[1] > 1.05 * f_struct[1]
    # the former rule: the critical speed alone, within 0.5 % of p-k's
    assert check["fit"]["v_crit"] == pytest.approx(check["pk"]["v_crit"], rel=0.005)
    assert not check["accepted"]
    line = check["problem"]
    assert line.startswith("mode torsion 1 at 1.00 m/s:"), line
    said_fit, said_pk = (float(x) for x in
                         line.split(":")[1].replace("against p-k's", "").split("Hz")[:2])
    # p-k on the raw table: the structure's frequency (damped, ζ = 0.5 %, and at 1 m/s)
    assert said_pk == pytest.approx(f_struct[1] * math.sqrt(1 - ZETA**2), rel=2e-3)
    # the state space on the fit: the frequency its A2 mass gives in still air
    assert said_fit == pytest.approx(f_fit[1], rel=5e-3)


def test_the_checked_model_of_that_table_is_refused_naming_the_mode(tmp_path, capsys):
    """``ersa.aero_model`` on the same table with one lag: the plain candidate is refused
    for its still-air torsion frequency, the same options without the aerodynamic mass
    (tried next) and the narrower band fail p-k's critical speed; time-domain work is then
    refused in one line that names the mode, the speed and both frequencies."""
    config = deck_config(massy_table(), lags=1, lags_given=True)
    record = ersa.aero_model(config)
    assert not record.accepted
    assert record.tried[0].startswith(
        "1 lag, weight 100 on 0.9-1.11 k_f: mode torsion 1 at 1.00 m/s:")
    assert record.tried[1].startswith("1 lag, weight 100 on 0.9-1.11 k_f, no aerodynamic "
                                      "mass (A2 = 0):")
    with pytest.raises(ersa.ErsaError, match="mode torsion 1 at 1.00 m/s"):
        ersa.build_model(config)
    path = write_deck(tmp_path, "lags = 1", damper=False)
    massy_table().to_csv(tmp_path / "deck.csv", notation="scanlan")
    capsys.readouterr()
    assert main(["simulate", path, "--damper", "none", "--v", "30", "--duration", "5"]) == 2
    err = [e for e in capsys.readouterr().err.splitlines() if e.startswith("ersa: error:")]
    assert len(err) == 1 and "mode torsion 1 at 1.00 m/s" in err[0], err
    said_pk = float(err[0].split("mode torsion 1 at 1.00 m/s: ")[1].split("against p-k's ")[1]
                    .split(" Hz")[0])
    assert said_pk == pytest.approx(still_air_hz()[1], rel=2e-3)


def test_the_rule_keeps_an_accepted_fit_whose_modes_are_right():
    """The plain plate table: its 1-lag fit passes, modes included (the apparent mass of
    the fit moves the still-air heave frequency by less than 3 %, the rule)."""
    v_star = np.linspace(2.0, 20.0, 10)
    k = math.pi / v_star
    table = FlutterDerivatives.from_transfer_matrix(k, flat_plate_transfer(k), "plate")
    config = deck_config(table, lags=1, lags_given=True)
    record = ersa.aero_model(config)
    assert record.accepted, record.tried
    assert record.candidate == "1 lag, weight 100 on 0.9-1.11 k_f"
    result = critical_speed(ersa.build_model(config), V_RANGE)
    low = dict(zip(result.labels, result.frequencies_hz[0], strict=True))
    f_struct = still_air_hz()
    assert low["heave 1"] == pytest.approx(f_struct[0], rel=0.03)
    assert low["torsion 1"] == pytest.approx(f_struct[1], rel=0.03)
