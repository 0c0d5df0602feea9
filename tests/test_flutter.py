"""Linear flutter: state space (python-control) against p-k, published values, calibration."""

from __future__ import annotations

import dataclasses
import json
import math

import independent
import numpy as np
import pytest
from figures import check_label, check_line, check_png, data_lines, panels, record, rules
from scipy.optimize import fsolve

import ersa
from ersa.cli import main
from ersa.config import Air, Config, Section, TheodorsenAero
from ersa.flutter import (
    calibrate,
    critical_speed,
    linearize,
    operating_point,
    pk_critical_speed,
    state_matrices,
)
from ersa.rfa import fit_rfa, flat_plate_transfer, read_derivatives

EXAMPLE_CSV = ersa.example_path("great_belt_derivatives.csv")


# What the example's 39.1 m/s pins: f_alpha = 0.18985 Hz was calibrated (docs/theory.md §11)
# so that the bare deck with Eq. (25) flutters at the paper's 39.1 m/s. The paper's figure is
# the calibration's target, not a check of the solution; the check is the flutter
# determinant in tests/independent.py on the same data (numpy, equations typed from the
# paper). On the same Q(k) the state space, p-k and the determinant solve one problem, so
# with a root tolerance of 1e-6 m/s they agree to 1e-4 m/s (measured: 2e-7 m/s).
TIGHT = 1e-6


@pytest.mark.parametrize("damper", ["none", "rmd", "memd", "era"])
def test_statespace_critical_speeds_against_the_flutter_determinant(example, damper, golden,
                                                                    printed):
    v, f = independent.example_flutter_speeds()[damper]
    result = critical_speed(ersa.build_model(example, damper), tol=TIGHT)
    printed(result.v_crit, golden["linear_critical_speed"][damper], f"v_crit of {damper}")
    assert result.v_crit == pytest.approx(v, abs=1e-4)
    assert result.frequency_hz == pytest.approx(f, rel=1e-5)


def test_pk_on_sampled_derivatives_agrees_with_the_determinant(example, golden, printed):
    pk = pk_critical_speed(example, None, read_derivatives(EXAMPLE_CSV), tol=TIGHT)
    printed(pk.v_crit, golden["pk_on_derivatives"]["none"], "p-k on the derivatives")
    # the determinant on a cubic spline through the same 15 samples: the two interpolants
    # of the table differ by 1.4 mm/s in v_crit (both within 4 mm/s of Eq. 25 itself)
    v, f = independent.flutter_speed(independent.example(), independent.table_transfer(),
                                     guess=(39.0, 1.0))
    assert pk.v_crit == pytest.approx(v, abs=0.005)
    assert pk.frequency_hz == pytest.approx(f, rel=1e-4)
    # with Q(k) of Eq. (25) itself p-k meets the determinant at Re p = 0
    exact = pk_critical_speed(example, None, transfer=example.aero.evaluate, tol=TIGHT)
    printed(exact.v_crit, golden["pk_critical_speed"]["none"], "p-k on Q(k) of the RFA")
    v, _ = independent.example_flutter_speeds()["none"]
    assert exact.v_crit == pytest.approx(v, abs=1e-4)
    ss = critical_speed(ersa.build_model(example, None), tol=TIGHT)
    np.testing.assert_allclose(exact.mode_shape["h/b"], ss.mode_shape["h/b"], rtol=1e-4)


@pytest.mark.parametrize("damper", ["era", "rmd", "memd"])
def test_pk_handles_the_linearised_controlled_structures(example, damper, golden, printed):
    pk = pk_critical_speed(example, damper, transfer=example.aero.evaluate, tol=TIGHT)
    printed(pk.v_crit, golden["pk_critical_speed"][damper], f"p-k v_crit of {damper}")
    v, f = independent.example_flutter_speeds()[damper]
    assert pk.v_crit == pytest.approx(v, abs=1e-4)
    assert pk.frequency_hz == pytest.approx(f, rel=1e-5)


def typical_section(lags: int) -> Config:
    """Hodges & Pierce, Introduction to Structural Dynamics and Aeroelasticity (2nd ed.,
    2011), §5.5: a = −1/5, e = −1/10 (x_θ = 1/10), μ = 20, r² = 6/25, σ = ω_h/ω_θ = 2/5."""
    b, rho, mu = 1.0, 1.0, 20.0
    m = mu * math.pi * rho * b**2
    section = Section(mass=m, inertia=6 / 25 * m * b**2, half_width=b,
                      frequency_vertical=0.4 / (2 * math.pi),
                      frequency_torsional=1 / (2 * math.pi), static_unbalance=0.1 * m * b)
    return Config(section, Air(rho), TheodorsenAero(lags=lags, pitch_axis=-0.2))


def theodorsen_determinant(config: Config, guess=(2.2, 0.3)):
    """Classic flutter determinant: det(−ω² M + K − πρU²b² S Q(k) S) = 0, ω = kU/b."""
    s, b, rho = config.section, config.section.half_width, config.air.density
    M = np.array([[s.mass, s.static_unbalance], [s.static_unbalance, s.inertia]])
    K = np.diag([s.stiffness_vertical, s.stiffness_torsional])
    S = np.diag([1 / b, 1.0])

    def det(z):
        U, k = z
        w = k * U / b
        d = np.linalg.det(-w**2 * M + K - math.pi * rho * U**2 * b**2 * S
                          @ flat_plate_transfer(k, -0.2) @ S)
        return [d.real, d.imag]
    U, k = fsolve(det, guess, xtol=1e-12)
    return U, k * U / b


def test_theodorsen_typical_section_against_the_textbook():
    config = typical_section(lags=3)
    U_exact, w_exact = theodorsen_determinant(config)
    pk = pk_critical_speed(config, None, transfer=lambda k: flat_plate_transfer(k, -0.2),
                           v_range=(0.2, 4.0), v_step=0.05, tol=1e-6)
    ss = critical_speed(ersa.build_model(config, None), v_range=(0.2, 4.0), v_step=0.05,
                        tol=TIGHT)
    # exact Theodorsen aerodynamics: p-k meets the flutter determinant
    assert pk.v_crit == pytest.approx(U_exact, rel=1e-5)
    assert 2 * math.pi * pk.frequency_hz == pytest.approx(w_exact, rel=1e-5)
    # Hodges & Pierce's p-k figures cross at U/(b ω_θ) ≈ 2.18 with ω/ω_θ ≈ 0.65
    assert pk.v_crit == pytest.approx(2.18, rel=0.01)
    assert 2 * math.pi * pk.frequency_hz == pytest.approx(0.65, rel=0.01)
    # the state space on a 3-lag RFA of the plate agrees with both to the fit's error
    # (about 0.1 % in Q(k); measured 2e-4 in v_crit)
    assert ss.v_crit == pytest.approx(pk.v_crit, rel=1e-3)


def test_linearisation_equals_finite_differences(example):
    model = ersa.build_model(example, "era")
    x0 = np.zeros(model.n_states)
    x0[:4] = [0.01, 0.003, 0.2, -0.1]
    A, B, f = state_matrices(model, 45.0, x0)
    step = 1e-6
    for j in range(model.n_states):
        dx = np.zeros(model.n_states)
        dx[j] = step
        fd = (np.array(model.rhs(x0 + dx, 0, 45.0)) - np.array(model.rhs(x0 - dx, 0, 45.0)))
        np.testing.assert_allclose(A[:, j], fd.ravel() / (2 * step), rtol=1e-5, atol=1e-6)
    fd_w = (np.array(model.rhs(x0, step, 45.0)) - np.array(model.rhs(x0, -step, 45.0)))
    np.testing.assert_allclose(B.ravel(), fd_w.ravel() / (2 * step), rtol=1e-5, atol=1e-9)
    sys = linearize(model, 45.0)
    assert sys.nstates == model.n_states and sys.ninputs == 1
    assert np.all(sys.poles().real < 0)  # stable below 53.9 m/s


def test_era_linearised_about_the_k2_vertex(example):
    model = ersa.build_model(example, "era")
    assert operating_point(model, math.pi)[model.index("gamma2")] == math.pi
    k2 = critical_speed(model, state=operating_point(model, math.pi))
    assert k2.v_crit is not None and 45 < k2.v_crit < 65


def test_no_flutter_in_range_is_reported(example):
    result = critical_speed(ersa.build_model(example, "era"), v_range=(1.0, 40.0))
    assert result.v_crit is None and "no flutter between 1 and 40 m/s" in result.message


def test_modes_are_tracked_continuously(example):
    result = critical_speed(ersa.build_model(example, None), v_step=0.25)
    modes = result.oscillatory_modes()
    assert len(modes) == 2
    jumps = np.abs(np.diff(result.eigenvalues[:, modes], axis=0))
    assert jumps.max() < 0.05  # no swaps between the vertical and torsional branches
    # at the lowest speed (1 m/s) the frequencies are the structure's with the RFA's
    # added mass: (ik)² A2 in Eq. (18) gives the force πρb⁴ S A2 S q̈ whatever v is, while
    # the A0, A1 and lag terms vanish as v → 0 (at 1 m/s they move f by about 1e-4)
    data = independent.example()
    M, _, K = independent.section_matrices(data)
    b, rho = data["section"]["half_width"], data["air"]["density"]
    S = np.diag([1 / b, 1.0])
    added = -math.pi * rho * b**4 * S @ np.array(data["aero"]["A2"]) @ S
    f_still = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(M + added, K)).real)) / (
        2 * math.pi)
    assert result.speeds[0] == 1.0
    f0 = np.sort(result.frequencies_hz[0, modes])
    assert f0 == pytest.approx(f_still, rel=1e-3)


def test_calibration_round_trips(example):
    shifted = dataclasses.replace(example, section=dataclasses.replace(
        example.section, frequency_torsional=0.21))
    v = critical_speed(ersa.build_model(shifted, None), tol=1e-8).v_crit
    value, calibrated = calibrate(example, "frequency_torsional", v)
    assert value == pytest.approx(0.21, rel=1e-5)
    inertia, _ = calibrate(example, "inertia", 39.1)
    assert inertia == pytest.approx(2.10e6, rel=2e-4)  # the example was made this way
    with pytest.raises(ersa.ErsaError, match="cannot calibrate 'colour'"):
        calibrate(example, "colour", 39.1)


def test_refitted_rfa_keeps_the_critical_speed(example):
    fit = fit_rfa(read_derivatives(EXAMPLE_CSV), 2, solver="numpy")
    # the table was sampled from Eq. (25): a 2-lag fit is exact up to the optimiser's
    # residual (measured 4e-10), so the lags come back and v_crit moves by nanometres/s
    assert fit.max_rel_error < 1e-8
    np.testing.assert_allclose(fit.rfa.lags, [0.2021, 0.5840], rtol=1e-8)
    refitted = dataclasses.replace(example, aero=fit.rfa)
    a = critical_speed(ersa.build_model(example, None), tol=TIGHT).v_crit
    b = critical_speed(ersa.build_model(refitted, None), tol=TIGHT).v_crit
    assert a == pytest.approx(b, abs=1e-5)


def test_cli_flutter_and_calibrate(capsys, tmp_path, golden, printed, monkeypatch):
    example = str(ersa.example_path())
    drawn = record(monkeypatch, "plot_flutter")
    assert main(["flutter", example, "--damper", "none", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    speeds = independent.example_flutter_speeds()
    # the CLI refines the crossing to its default 0.01 m/s
    assert data["v_crit"] == pytest.approx(speeds["none"][0], abs=0.01)
    assert data["method"] == "statespace"
    assert data["frequency_hz"] == pytest.approx(speeds["none"][1], rel=1e-4)
    plot = tmp_path / "f.png"
    assert main(["flutter", example, "--damper", "memd", "--method", "pk", "--plot",
                 str(plot), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["method"] == "pk"
    assert data["v_crit"] == pytest.approx(speeds["memd"][0], abs=0.01)
    check_png(plot)
    figure, (result, _) = drawn.one()
    ax_f, ax_z, ax_r = panels(figure, 3)
    for ax in (ax_f, ax_z):
        check_label(ax.get_xlabel(), "wind speed", "m/s")
        assert rules(ax, "v") == [data["v_crit"]]    # the critical speed marked
    check_label(ax_f.get_ylabel(), "frequency", "Hz")
    check_label(ax_z.get_ylabel(), "damping ratio", "%")
    check_label(ax_r.get_xlabel(), "Re", "1/s")
    check_label(ax_r.get_ylabel(), "Im", "rad/s")
    modes = result.oscillatory_modes()
    assert len(modes) == 2  # the deck's two branches; MEMD's slider has no mode of its own
    for n, j in enumerate(modes):
        check_line(data_lines(ax_f)[n], result.speeds, result.frequencies_hz[:, j])
        check_line(data_lines(ax_z)[n], result.speeds, 100 * result.damping_ratios[:, j])
        locus, start = data_lines(ax_r)[2 * n: 2 * n + 2]
        check_line(locus, result.eigenvalues[:, j].real, result.eigenvalues[:, j].imag)
        check_line(start, result.eigenvalues[:1, j].real, result.eigenvalues[:1, j].imag)
    # the flutter branch's damping changes sign at the marked speed
    flutter = [j for j in modes if np.any(result.damping_ratios[:, j] < 0)]
    assert len(flutter) == 1
    zeta = np.interp(data["v_crit"], result.speeds, result.damping_ratios[:, flutter[0]])
    assert abs(zeta) < 2e-3
    assert main(["calibrate", example, "--critical-speed", "39.1", "--parameter",
                 "frequency_torsional", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["parameter"] == "frequency_torsional"
    printed(data["value"], golden["calibrate"]["frequency_torsional"], "calibrated f_alpha")
    controller = tmp_path / "gains.toml"
    controller.write_text('[controller]\ntype = "gain-scheduled"\n'
                          'K1 = [1.8220, 0.3781, -0.5744, -1.2840]\n'
                          'K2 = [-2.3249, -0.4523, -0.5630, -1.2060]\n')
    assert main(["flutter", example, "--damper", "era", "--controller", str(controller),
                 "--json"]) == 0
    # the paper's K1, K2 typed in a controller file give the data file's ERA
    assert json.loads(capsys.readouterr().out)["v_crit"] == pytest.approx(speeds["era"][0],
                                                                          abs=0.01)
    controller.write_text('[controller]\ntype = "rate"\ngain = 1.0\n')
    assert main(["flutter", example, "--damper", "era", "--controller", str(controller)]) == 2
    assert "does not take a RateFeedback" in capsys.readouterr().err
