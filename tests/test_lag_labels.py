"""Mode labels from structural participation: a root mostly of lag states is a lag root.

A 0 Hz aerodynamic lag root used to take the label of the coordinate it moved most
("heave 1" with a 4-lag fit, "torsion 1" with an RMD), so the real mode became "heave 2".
The roots here are known: a matrix built from a structure (heave 1 rad/s, torsion 2 rad/s)
and a lag pair at −0.05 ± 0.3i, weakly coupled; and a deck whose still-air frequencies are
its section's, with a 4-lag fit that has an oscillating lag pair near 0 Hz.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import ersa
from ersa.config import DerivativeAero
from ersa.errors import ErsaError
from ersa.flutter import critical_speed, pk_critical_speed
from ersa.flutter.modes import LAG_LABEL, lag_participation, mode_labels
from ersa.rfa import FlutterDerivatives
from ersa.rfa.theodorsen import flat_plate_transfer


def _coupled(eps: float) -> tuple[np.ndarray, list[int]]:
    """States (h, α, ḣ, α̇, ae1, ae2); the lag pair below the heave frequency."""
    A = np.zeros((6, 6))
    A[0, 2] = A[1, 3] = 1.0
    A[2, 0], A[3, 1] = -1.0**2, -2.0**2          # ω_h = 1, ω_α = 2 rad/s
    A[2, 2], A[3, 3] = -0.02, -0.04              # 1 % damping
    A[4:, 4:] = [[-0.05, 0.3], [-0.3, -0.05]]    # the lag pair −0.05 ± 0.3i
    A[2:4, 4:] = eps * np.array([[1.0, 0.5], [-0.3, 1.0]])   # lag forces on the deck
    A[4:, 2:4] = np.array([[1.0, 0.2], [0.4, 1.0]])          # deck rates drive the lags
    return A, [4, 5]


@pytest.mark.parametrize("eps", [1e-3, 3e-2])
def test_a_lag_pair_below_the_heave_frequency_is_labelled_a_lag_root(eps):
    A, lags = _coupled(eps)
    values, right = np.linalg.eig(A)
    order = np.flatnonzero(values.imag > 0)
    order = order[np.argsort(values[order].imag)]
    freqs = values[order].imag
    # the known roots, to the order of the coupling
    assert freqs == pytest.approx([0.3, 1.0, 2.0], abs=20 * eps)
    shares = lag_participation(np.linalg.inv(right)[order], right[:, order], lags)
    assert shares[0] == pytest.approx(1.0, abs=0.05) and np.all(np.abs(shares[1:]) < 0.05)
    mass = np.eye(2)
    coords = right[:2][:, order]
    assert mode_labels(coords, freqs, ["h", "alpha"], mass, shares) == \
        [f"{LAG_LABEL} 1", "heave 1", "torsion 1"]
    # without the participation the lag root takes a structural name and shifts its number
    old = mode_labels(coords, freqs, ["h", "alpha"], mass)
    assert old[0] in ("heave 1", "torsion 1") and old[1:] != ["heave 1", "torsion 1"]


def test_participation_needs_no_common_unit():
    """Scaling the lag states (another unit) or the deck's leaves the shares unchanged."""
    A, lags = _coupled(3e-2)
    T = np.diag([15.5, 1.0, 15.5, 1.0, 1e-3, 40.0])
    shares = []
    for matrix in (A, T @ A @ np.linalg.inv(T)):
        values, right = np.linalg.eig(matrix)
        order = np.argsort(values.imag)
        shares.append(lag_participation(np.linalg.inv(right)[order], right[:, order], lags))
    assert shares[0] == pytest.approx(shares[1], abs=1e-9)


def deck_table() -> FlutterDerivatives:
    """The table of issue 19: Theodorsen's plate at V* = 2–20 (10 rows), H1* × 0.9,
    A1* × 0.8, A2* raised by 0.12 (V* − 8) above V* = 8, 3 % noise (seeded)."""
    V = np.linspace(2.0, 20.0, 10)
    k = math.pi / V
    s = FlutterDerivatives.from_transfer_matrix(k, flat_plate_transfer(k)).to_scanlan()
    v_star = 2 * math.pi / s["K"]
    s["H1"], s["A1"] = 0.9 * s["H1"], 0.8 * s["A1"]
    s["A2"] = s["A2"] + np.where(v_star > 8, 0.12 * (v_star - 8), 0.0)
    rng = np.random.default_rng(3)
    noisy = {n: v * (1 + 0.03 * rng.uniform(-1, 1, V.size)) for n, v in s.items() if n != "K"}
    return FlutterDerivatives.from_scanlan(s["K"], "deck", **noisy)


@pytest.mark.slow  # about 4 min a case: a cold 4-lag fit with its p-k checks
@pytest.mark.xfail(strict=True, raises=ErsaError, reason=(
    "measured 2026-12-21: build_model refuses every 4-lag candidate of this table ('no RFA "
    "reproduces p-k': weight 100 unstable from 9.53 m/s; weight 1000 with lag bounds has "
    "torsion at 0.2586 Hz at 1 m/s against p-k's 0.1898 Hz, refused by the still-air mode "
    "check; without A2 no flutter). The refusal is right; the labelling of a lag root is "
    "checked on the constructed case above. Passing again means a 4-lag fit was accepted."))
@pytest.mark.parametrize("damper", [None, "rmd"])
def test_the_4_lag_fit_of_a_deck_labels_its_lag_root_apart(damper):
    """The paper's deck (f = 0.100 / 0.190 Hz) with a 4-lag fit of the issue's table:
    its root near 0 Hz is the lag pair, and heave and torsion keep their numbers and
    their still-air frequencies.

    The 4-lag fit that reproduced p-k's flutter and divergence used to be accepted with
    an aerodynamic mass A2 that moved the still-air torsion frequency to 0.258 Hz; the
    acceptance rule now compares the modes from still air on (ersa.aero_model). The
    expectation is independent of the fit: at 1 m/s the table's forces vanish
    ('quasi-steady' extrapolation, so the raw data carry no aerodynamic mass), and the
    bare deck's frequencies are its section's, √(k/m)/2π and √(k_α/I)/2π with
    k = m (2π f_h)², k_α = I (2π f_α)²; with the RMD, p-k on the raw table at 1 m/s.
    """
    config = ersa.load_config(ersa.example_path())
    config = dataclasses.replace(config, aero=DerivativeAero(deck_table(), "deck.csv",
                                                             lags=4, lags_given=True))
    result = critical_speed(ersa.build_model(config, damper), v_range=(1.0, 150.0))
    frequencies = result.eigenvalues[0].imag / (2 * math.pi)
    labels = dict(zip(result.labels, frequencies, strict=True))
    assert "heave 2" not in labels and "torsion 2" not in labels
    s = config.section
    if damper is None:
        k_h = s.mass * (2 * math.pi * s.frequency_vertical) ** 2
        k_a = s.inertia * (2 * math.pi * s.frequency_torsional) ** 2
        still = {"heave 1": math.sqrt(k_h / s.mass) / (2 * math.pi),
                 "torsion 1": math.sqrt(k_a / s.inertia) / (2 * math.pi)}
    else:
        pk = pk_critical_speed(config, damper, v_range=(1.0, 150.0))
        still = dict(zip(pk.labels, pk.frequencies_hz[0], strict=True))
    assert labels["heave 1"] == pytest.approx(still["heave 1"], rel=0.03)
    assert labels["torsion 1"] == pytest.approx(still["torsion 1"], rel=0.03)
    lag = [f for name, f in labels.items() if name.startswith(LAG_LABEL)]
    assert lag and all(f < 0.01 for f in lag)
