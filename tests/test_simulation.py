"""Time integration: conservation laws, RK4 against CVODES, divergence, buffeting."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ersa


def drift(model, x0, duration=300.0, dt=0.01):
    run = ersa.simulate(model, 0.0, duration, x0, dt=dt)
    energy = np.asarray(model.energy.map(len(run.time))(run.states.T)).ravel()
    return run, np.max(np.abs(energy - energy[0])) / abs(energy[0])


@pytest.mark.parametrize("x0", [
    {"h": 0.2, "alpha": 0.05, "gamma1": 0.4, "gamma2": -1.0, "gamma1_dot": 0.3},
    {"alpha": -0.1, "gamma1": 3.0, "gamma2": 0.3, "alpha_dot": 0.01, "gamma2_dot": 4.0},
])
def test_era_conserves_mechanical_energy_without_air_damping_and_control(example, x0):
    # the motors' gravity compensation is a non-conservative torque: off here, and
    # accounted for as work in test_motor_work_equals_energy_change
    era = dataclasses.replace(example.dampers["era"], controller=None,
                              gravity_compensation=False)
    model = ersa.build_model(example, era, aerodynamics=False)
    run, rel = drift(model, x0)
    assert not run.diverged and run.t_final == pytest.approx(300.0)
    assert np.ptp(run["gamma1"]) > 0.1  # the arms really move
    assert rel < 1e-6


@pytest.mark.parametrize("name, x0", [("rmd", {"alpha": 0.05, "gamma_dot": 1.0}),
                                      ("memd", {"alpha": 0.05, "h": 0.1}),
                                      ("none", {"alpha": 0.05, "h": 0.1})])
def test_other_dampers_conserve_energy_without_control(example, name, x0):
    model = ersa.build_model(example, name, controller=None, aerodynamics=False) \
        if name != "none" else ersa.build_model(example, None, aerodynamics=False)
    assert drift(model, x0)[1] < 1e-6


@pytest.mark.parametrize("integrator", ["rk4", "cvodes"])
def test_damped_bare_deck_in_still_air_follows_the_closed_form(example, integrator):
    """Two uncoupled damped oscillators: x(t) = x0 e^(−ζωt) (cos ω_d t + ζ/√(1−ζ²) sin ω_d t)
    with ω = √(k/m), ω_d = ω √(1 − ζ²), for heave and torsion."""
    section = dataclasses.replace(example.section, damping_ratio_vertical=0.02,
                                  damping_ratio_torsional=0.05)
    model = ersa.build_model(dataclasses.replace(example, section=section), None,
                             aerodynamics=False)
    run = ersa.simulate(model, 0.0, 60.0, {"h": 0.1, "alpha": 0.02}, dt=0.01,
                        integrator=integrator)
    t = run.time
    for name, x0, k, m, zeta in (
            ("h", 0.1, section.stiffness_vertical, section.mass, 0.02),
            ("alpha", 0.02, section.stiffness_torsional, section.inertia, 0.05)):
        w = np.sqrt(k / m)
        wd = w * np.sqrt(1 - zeta**2)
        exact = x0 * np.exp(-zeta * w * t) * (np.cos(wd * t)
                                              + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
        # RK4 at ω dt ≈ 0.012 is accurate to about 1e-9 of x0; CVODES to its tolerances
        assert np.max(np.abs(run[name] - exact)) < 1e-6 * x0, name


def test_motor_work_equals_energy_change(example):
    """With control and compensation on but no air, the motors' work is the change of
    mechanical energy: ΔE = ∫ (M_c1 (γ̇1 − α̇) + M_c2 (γ̇2 − α̇)) dt."""
    model = ersa.build_model(example, "era", aerodynamics=False)
    run = ersa.simulate(model, 0.0, 60.0, {"alpha": 0.03, "gamma2": 0.5}, dt=0.005)
    energy = np.asarray(model.energy.map(len(run.time))(run.states.T)).ravel()
    power = (run["Mc1"] * (run["gamma1_dot"] - run["alpha_dot"])
             + run["Mc2"] * (run["gamma2_dot"] - run["alpha_dot"]))
    work = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(run.time))])
    scale = np.max(np.abs(energy - energy[0]))
    assert scale > 1.0
    assert np.max(np.abs(energy - energy[0] - work)) < 1e-4 * scale


def test_rk4_and_cvodes_agree_on_a_controlled_run(example):
    model = ersa.build_model(example, "era")
    rk4 = ersa.simulate(model, 45.0, 60.0, {"alpha": 0.0349}, dt=0.01)
    cv = ersa.simulate(model, 45.0, 60.0, {"alpha": 0.0349}, dt=0.01, integrator="cvodes")
    assert cv.integrator == "cvodes" and rk4.time.shape == cv.time.shape
    for name in ("alpha", "h", "gamma1", "gamma2", "ae1"):
        scale = np.max(np.abs(cv[name]))
        assert np.max(np.abs(rk4[name] - cv[name])) < 1e-5 * scale, name
    assert rk4.energy() == pytest.approx(cv.energy(), rel=1e-4)


def test_bare_deck_decays_below_and_grows_above_the_critical_speed(example):
    model = ersa.build_model(example, None)
    slow = ersa.simulate(model, 37.0, 300.0, {"alpha": 0.01})
    fast = ersa.simulate(model, 41.0, 300.0, {"alpha": 0.01})
    assert slow.max_abs(0.1)["alpha"] < 0.5 * 0.01
    assert fast.max_abs(0.1)["alpha"] > 2 * 0.01


def test_era_with_paper_gains_decays_at_45(example):
    run = ersa.simulate(ersa.build_model(example, "era"), 45.0, 300.0, {"alpha": 0.0349})
    assert not run.diverged
    assert run.max_abs(0.1)["alpha"] < 1e-3 * 0.0349
    # E_c and max |W_c| of Eq. (29) with ERA's dynamic torques (docs/theory.md §9), from
    # the simulated torques and arm rates by the trapezoidal rule
    power = np.abs(run["M1"] * run["gamma1_dot"]) + np.abs(run["M2"] * run["gamma2_dot"])
    assert run.energy() == pytest.approx(np.trapezoid(power, run.time), rel=1e-6)
    assert run.peak("power") == pytest.approx(np.max(power), rel=1e-12)


def test_flutter_is_stopped_cleanly(example):
    model = ersa.build_model(example, None)
    run = ersa.simulate(model, 60.0, 600.0, {"alpha": 0.01})
    assert run.diverged and run.t_diverged == run.t_final < 600.0
    assert np.all(np.isfinite(run.states)) and np.all(np.isfinite(run.outputs))
    assert abs(run["alpha"][-1]) <= 1.0  # the last sample kept is the last one in bounds
    assert np.max(np.abs(run["alpha"])) > 10 * 0.01  # and the flutter really grew


def test_buffeting_static_response_matches_closed_form(example):
    """A constant fluctuation w gives the static deflection of Eq. (21) against the deck's
    stiffness softened by A0 (lag states settle to zero)."""
    section = dataclasses.replace(example.section, damping_ratio_vertical=0.05,
                                  damping_ratio_torsional=0.05)
    config = dataclasses.replace(example, section=section)
    model = ersa.build_model(config, None)
    v, w = 30.0, 1.5
    run = ersa.simulate(model, v, 1200.0, wind=lambda t: np.full_like(t, w), dt=0.05)
    s, st, rho, b = section, config.static_coefficients, config.air.density, section.half_width
    S = np.diag([1 / b, 1.0])
    stiffness = np.diag([s.stiffness_vertical, s.stiffness_torsional]) \
        - np.pi * rho * v**2 * b**2 * S @ config.aero.A0 @ S
    # forces of Eq. (21): linear in alpha, split into constant part and slope
    pre = np.pi * rho * v * b**2 * w
    constant = pre * np.array([-2 / b * st.lift / np.pi, 4 * st.moment / np.pi])
    slope = pre * np.array([-2 / b * st.lift_slope / np.pi, 4 * st.moment_slope / np.pi])
    stiffness[:, 1] -= slope
    expected = np.linalg.solve(stiffness, constant)
    np.testing.assert_allclose([run["h"][-1], run["alpha"][-1]], expected, rtol=1e-4)
    assert run["wind"][-1] == w


def test_wind_samples_must_cover_the_run(example):
    model = ersa.build_model(example, None)
    t = np.linspace(0, 5, 11)
    with pytest.raises(ersa.SimulationError, match="covers 0–5 s"):
        ersa.simulate(model, 30.0, 10.0, wind=(t, np.zeros_like(t)))
    with pytest.raises(ersa.SimulationError, match="duration must be positive"):
        ersa.simulate(model, 30.0, -1.0)
    with pytest.raises(KeyError, match="no state 'beta'"):
        ersa.simulate(model, 30.0, 1.0, {"beta": 1.0})


def test_result_exports(example, tmp_path):
    model = ersa.build_model(example, "era")
    run = ersa.simulate(model, 40.0, 2.0, {"alpha": 0.01})
    path = tmp_path / "out" / "run.csv"
    run.to_csv(path)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "h", "alpha"] and "Mc1" in header and "power" in header
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (101, len(header))
    np.testing.assert_allclose(data[:, header.index("gamma2")], run["gamma2"], rtol=1e-8)
    assert set(run.to_dict()) == {"t", *run.names}
    # Mc1 includes the gravity compensation of Eq. (7)
    g = 178 * 2 * ersa.GRAVITY
    np.testing.assert_allclose(run["Mc1"], run["M1"] + g * np.cos(run["gamma1"]))
