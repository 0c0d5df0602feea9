"""Delay and gain margins: closed forms, two methods, the simulator, the CLI."""

from __future__ import annotations

import dataclasses
import json
import math

import control
import numpy as np
import pytest
from figures import check_label, check_line, check_png, data_lines, panels, record

import ersa
from ersa.actuator import Actuator
from ersa.cli import main
from ersa.flutter import state_matrices
from ersa.flutter.statespace import coupled_states
from ersa.margins import (
    Loop,
    MarginSettings,
    closed_loop_growth,
    closed_loop_matrix,
    compute_margins,
    delay_margin,
    discrete_closed_loop,
    gain_margins,
    loop_at,
    zoh_discretise,
)
from ersa.numerics import find_root

EXAMPLE = str(ersa.example_path())


# --------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("a, b, k", [(0.5, 1.0, 2.0), (-1.0, 2.0, 3.0), (0.0, 1.0, 1.0),
                                     (2.0, 0.5, 10.0)])
def test_scalar_loop_delay_margin(a, b, k):
    # ẋ = a x − b k x(t − τ): at s = iω, b k e^{−iωτ} = a − iω, so ω = √(b²k² − a²) and
    # cos ωτ = a / (b k): τ* = arccos(a / (b k)) / √(b²k² − a²)
    loop = Loop(np.array([[a]]), np.array([[b]]), np.array([[-k]]))
    expected = math.acos(a / (b * k)) / math.sqrt((b * k) ** 2 - a**2)
    assert delay_margin(loop) == pytest.approx(expected, rel=1e-9)


def test_scalar_loop_without_a_destabilising_delay():
    # b k < |a| with a < 0: |G(iω)| < 1 everywhere, no delay destabilises
    loop = Loop(np.array([[-3.0]]), np.array([[1.0]]), np.array([[-1.0]]))
    assert delay_margin(loop) == math.inf
    unstable = Loop(np.array([[3.0]]), np.array([[1.0]]), np.array([[-1.0]]))
    assert delay_margin(unstable) == 0.0


@pytest.mark.parametrize("omega0, bk", [(1.0, 0.3), (2.0, 1.5), (0.5, 4.0)])
def test_second_order_loop_delay_margin(omega0, bk):
    # ẍ + ω0² x = −b k ẋ(t − τ): crossings where |ω² − ω0²| = b k ω; above ω0 the phase
    # needs ωτ = π/2, below it 3π/2
    A = np.array([[0.0, 1.0], [-omega0**2, 0.0]])
    loop = Loop(A, np.array([[0.0], [1.0]]), np.array([[0.0, -bk]]))
    w1 = 0.5 * (bk + math.sqrt(bk**2 + 4 * omega0**2))
    w2 = 0.5 * (-bk + math.sqrt(bk**2 + 4 * omega0**2))
    expected = min(math.pi / (2 * w1), 3 * math.pi / (2 * w2))
    assert delay_margin(loop) == pytest.approx(expected, rel=1e-9)


def test_gain_margins_closed_form():
    # ẋ = a x − κ b k x: stable for κ > a/(bk); with a delay and a = 0, for κ k τ < π/2
    loop = Loop(np.array([[0.5]]), np.array([[1.0]]), np.array([[-2.0]]))
    low, high = gain_margins(loop)
    assert low == pytest.approx(0.25, rel=1e-8) and high == math.inf
    delayed = Loop(np.array([[0.0]]), np.array([[1.0]]), np.array([[-2.0]]), delay=0.1)
    low, high = gain_margins(delayed, pade_order=10)
    assert low == 0.0
    assert high == pytest.approx(math.pi / (2 * 2.0 * 0.1), rel=1e-6)


# --------------------------------------------------------------------------- the bridge
@pytest.fixture(scope="module")
def era_model():
    return ersa.build_model(ersa.load_config(ersa.example_path()), "era")


def test_the_loop_closes_into_the_flutter_models_matrix(era_model):
    loop = loop_at(era_model, 45.0)
    A = state_matrices(era_model, 45.0)[0]
    keep = coupled_states(A)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(closed_loop_matrix(loop))),
                               np.sort_complex(np.linalg.eigvals(A[np.ix_(keep, keep)])),
                               rtol=1e-9, atol=1e-12)


def test_exact_delay_margin_against_pade_of_rising_order(era_model):
    loop = loop_at(era_model, 45.0)
    exact = delay_margin(loop)

    def pade(order):
        def growth(tau):
            return closed_loop_growth(loop.replace(delay=tau), 1.0, order)
        return find_root(growth, 0.5 * exact, 1.5 * exact, xtol=1e-12).root
    errors = [abs(pade(order) - exact) for order in (2, 4, 8)]
    assert errors[2] < 1e-8 * exact
    assert errors[0] > errors[1] > errors[2]


def growth_in_simulation(config, delay, v, sample_time=None, dt=0.02):
    """Peak |α| of the last quarter of 120 s over α0 = 1e-3 rad (small: the linear range)."""
    era = dataclasses.replace(config.damper("era"),
                              actuator=Actuator(delay=delay, sample_time=sample_time))
    run = ersa.simulate(ersa.build_model(config, era), v, 120.0, {"alpha": 1e-3}, dt=dt)
    alpha = np.abs(run["alpha"])
    return alpha[-len(alpha) // 4:].max() / 1e-3


def test_delay_margin_against_simulation_on_the_bridge(example, era_model):
    v = 48.0
    tau = delay_margin(loop_at(era_model, v))
    for factor, stable in ((0.9, True), (1.1, False)):
        delay = factor * tau
        dt = delay / round(delay / 0.02)  # the delay a whole number of steps
        grown = growth_in_simulation(example, delay, v, dt=dt)
        assert (grown < 0.5) == stable and (grown > 2.0) == (not stable)


def test_discrete_loop_matrices_and_the_half_sample_of_zoh(era_model):
    loop = loop_at(era_model, 45.0)
    n = loop.A.shape[0]
    reference = control.c2d(control.ss(loop.A, loop.B, np.eye(n), 0), 0.1, "zoh")
    Phi, Gamma = zoh_discretise(loop.A, loop.B, 0.1)
    np.testing.assert_allclose(Phi, reference.A, atol=1e-12)
    np.testing.assert_allclose(Gamma, reference.B, rtol=1e-10, atol=1e-14)
    # a tiny sample time gives the continuous loop back, in growth and in the margin less
    # the zero-order hold's mean delay of half a sample
    fine = loop.replace(sample_time=1e-3)
    assert closed_loop_growth(fine) == pytest.approx(closed_loop_growth(loop), abs=2e-4)
    exact = delay_margin(loop)
    for Ts in (0.1, 0.05):
        sampled = delay_margin(loop.replace(sample_time=Ts))
        assert sampled == pytest.approx(exact - Ts / 2, abs=0.05 * Ts)
    # a delay of whole samples is a shift register of the commands: |z| of the loop equals
    # that of the plain delayed difference equation built by hand
    d = 3
    hand = np.zeros((n + 2 * (d + 1), n + 2 * (d + 1)))
    hand[:n, :n] = Phi
    hand[:n, n + 2 * (d - 1):n + 2 * d] = Gamma
    hand[n:n + 2, :n] = loop.K
    for i in range(1, d + 1):
        hand[n + 2 * i:n + 2 * (i + 1), n + 2 * (i - 1):n + 2 * i] = np.eye(2)
    ours = discrete_closed_loop(loop.replace(sample_time=0.1, delay=d * 0.1))
    assert np.max(np.abs(np.linalg.eigvals(ours))) == pytest.approx(
        np.max(np.abs(np.linalg.eigvals(hand))), rel=1e-10)


def test_sampled_delay_margin_against_simulation(example, era_model):
    v, Ts = 45.0, 0.1
    tau = delay_margin(loop_at(era_model, v).replace(sample_time=Ts))
    # whole steps of 0.02 s, within 0.94-0.98 and 1.02-1.06 of the margin
    below, above = math.floor(0.98 * tau / 0.02) * 0.02, math.ceil(1.02 * tau / 0.02) * 0.02
    assert 0.94 * tau < below < tau < above < 1.06 * tau
    assert growth_in_simulation(example, below, v, Ts) < 0.5
    assert growth_in_simulation(example, above, v, Ts) > 2.0


def test_margins_of_every_damper_and_the_lag(example):
    for name in ("era", "rmd", "memd"):
        m = compute_margins(ersa.build_model(example, name), MarginSettings(v=40.0,
                                                                             curve_points=4))
        assert 0 < m.delay_margin < math.inf
        assert 0 <= m.gain_margin_low < 1 < m.gain_margin_high
        assert m.v_crit == m.v_crit_ideal
    lagged = dataclasses.replace(example.damper("era"), actuator=Actuator(time_constant=0.05))
    model = ersa.build_model(example, lagged)
    with_lag = compute_margins(model, MarginSettings(v=40.0, curve_points=4))
    ideal = compute_margins(ersa.build_model(example, "era"), MarginSettings(v=40.0,
                                                                             curve_points=4))
    assert with_lag.delay_margin < ideal.delay_margin  # a lag eats phase
    # the margin with the lag is the delay that the lagged loop tolerates, by Padé
    loop = loop_at(model, 40.0)
    root = find_root(lambda t: closed_loop_growth(loop.replace(delay=t), 1.0, 10),
                     0.5 * with_lag.delay_margin, 1.5 * with_lag.delay_margin, xtol=1e-12)
    assert root.root == pytest.approx(with_lag.delay_margin, rel=1e-7)


def test_margins_cli(tmp_path, capsys, monkeypatch):
    drawn = record(monkeypatch, "plot_margins")
    plot = tmp_path / "margins.png"
    assert main(["margins", EXAMPLE, "--damper", "era", "--v", "45", "--json",
                 "--plot", str(plot)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {"delay_margin", "gain_margin_low", "gain_margin_high", "v"} <= set(data)
    assert data["v"] == 45.0 and 0.3 < data["delay_margin"] < 1.0
    assert len(data["curve"]["v"]) == MarginSettings.curve_points
    check_png(plot)
    figure, (margins, _) = drawn.one()
    (ax,) = panels(figure, 1)
    check_label(ax.get_xlabel(), "delay", "s")
    check_label(ax.get_ylabel(), "v_{crit}", "m/s")
    curve, marker = data_lines(ax)
    # the curve is the JSON's: speed against the delay margin at that speed
    check_line(curve, data["curve"]["delay_margin"], data["curve"]["v"])
    check_line(marker, [data["delay_margin"]], [45.0])
    assert main(["margins", EXAMPLE, "--damper", "era", "--v", "45"]) == 0
    assert "delay margin" in capsys.readouterr().out
    assert main(["margins", EXAMPLE, "--damper", "era", "--pade-order", "0"]) == 2


def test_verify_reports_requirements_pass_or_fail(example_data, write_config, capsys):
    example_data["dampers"]["rmd"]["actuator"] = {"max_input": 5e4, "delay": 0.04}
    path = str(write_config(example_data))
    args = ["verify", path, "--damper", "rmd", "--alpha0", "0.0349", "--duration", "60",
            "--json", "--strict"]
    assert main(args + ["--min-delay-margin", "0.1", "--gain-margin", "0.5", "2"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["actuator"]["delay"] == 0.04 and data["margins"]["delay_margin"] > 0.1
    stated = [c for c in data["checks"] if c["source"] == "stated requirement"]
    assert [(c["name"], c["passed"]) for c in stated] == [
        ("delay margin [s]", True), ("gain margin, low [-]", True),
        ("gain margin, high [-]", True)]
    assert main(args + ["--min-delay-margin", "5.0", "--min-boundary-speed", "1000"]) == 1
    data = json.loads(capsys.readouterr().out)
    stated = [c for c in data["checks"] if c["source"] == "stated requirement"]
    assert [(c["name"], c["passed"]) for c in stated] == [
        ("delay margin [s]", False), ("lowest boundary speed [m/s]", False)]
