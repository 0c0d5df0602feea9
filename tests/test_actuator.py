"""The actuator as built: description, saturation, rate limit, lag, delay, sampling, noise,
end stops, and their figures in simulate / scenario."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import ersa
from ersa.actuator import Actuator
from ersa.boundary import BoundarySettings, flutter_boundary
from ersa.cli import main
from ersa.errors import ConfigError
from ersa.models.actuator import contact_frequency
from ersa.scenarios import Scenario, run_scenario


def with_actuator(config, name: str = "era", **values):
    return dataclasses.replace(config.damper(name), actuator=Actuator(**values))


def run(config, damper, v=45.0, duration=60.0, alpha0=0.05, **kwargs):
    return ersa.simulate(ersa.build_model(config, damper), v, duration, {"alpha": alpha0},
                         **kwargs)


# --------------------------------------------------------------------------- description
def test_the_actuator_table_is_read_and_checked(example_data, write_config):
    example_data["dampers"]["era"]["actuator"] = {
        "max_input": 4000.0, "max_rate": [2e4, 3e4], "max_stroke": 2.0, "delay": 0.04,
        "time_constant": 0.02, "sample_time": 0.02, "seed": 7,
        "sensor_noise": {"alpha": 1e-4, "alpha_dot": 5e-4}}
    actuator = ersa.load_config(write_config(example_data)).damper("era").actuator
    assert actuator.max_input == (4000.0,) and actuator.max_rate == (2e4, 3e4)
    assert actuator.bound("max_input", 2) == (4000.0, 4000.0)
    assert (actuator.max_stroke, actuator.delay, actuator.sample_time) == (2.0, 0.04, 0.02)
    assert dict(actuator.sensor_noise) == {"alpha": 1e-4, "alpha_dot": 5e-4}
    assert actuator.seed == 7 and actuator.key == "dampers.era.actuator"


@pytest.mark.parametrize("table, key, words", [
    ({"max_input": -1.0}, "dampers.era.actuator.max_input", "positive"),
    ({"delay": float("inf")}, "dampers.era.actuator.delay", "finite"),
    ({"max_rate": [1.0, 2.0, 3.0]}, "dampers.era.actuator.max_rate", "one value or 2"),
    ({"lag": 0.1}, "dampers.era.actuator.lag", "unknown key"),
    ({"sensor_noise": {"alpha": -1e-3}}, "dampers.era.actuator.sensor_noise.alpha",
     "negative"),
    ({"seed": 1.5}, "dampers.era.actuator.seed", "whole number"),
])
def test_bad_actuator_values_name_their_key(example_data, write_config, table, key, words):
    example_data["dampers"]["era"]["actuator"] = table
    with pytest.raises(ConfigError, match=words) as error:
        ersa.load_config(write_config(example_data))
    assert error.value.key == key


def test_a_stroke_needs_a_coordinate_of_the_dampers_own(example_data, write_config):
    example_data["dampers"]["memd"]["actuator"] = {"max_stroke": 1.0}
    with pytest.raises(ConfigError, match="max_input") as error:
        ersa.load_config(write_config(example_data))
    assert error.value.key == "dampers.memd.actuator.max_stroke"


def test_delay_and_sample_time_must_be_whole_steps(example):
    with pytest.raises(ConfigError, match=r"not a whole number of simulation steps dt = 0.03"):
        run(example, with_actuator(example, delay=0.05), duration=1.0, dt=0.03)
    with pytest.raises(ConfigError, match="sample_time"):
        run(example, with_actuator(example, sample_time=0.05), duration=1.0, dt=0.02)
    with pytest.raises(ConfigError, match="dt/2"):
        run(example, with_actuator(example, time_constant=0.005), duration=1.0, dt=0.02)
    with pytest.raises(ConfigError, match="no state 'beta'"):
        run(example, with_actuator(example, sensor_noise=(("beta", 1.0),)), duration=1.0)
    with pytest.raises(ersa.ErsaError, match="rk4 only"):
        run(example, with_actuator(example, delay=0.04), duration=1.0, integrator="cvodes")


# --------------------------------------------------------------------------- saturation
def test_a_bound_never_reached_changes_nothing(example):
    ideal = run(example, "era")
    for limits in ({"max_input": (1e12,)}, {"sensor_noise": (("alpha", 0.0),)}):
        limited = run(example, with_actuator(example, **limits))
        np.testing.assert_array_equal(limited.states, ideal.states)  # bitwise
        np.testing.assert_array_equal(limited["M1_applied"], ideal["M1"])
        assert limited.actuator["saturation_fraction"] == {"M1": 0.0, "M2": 0.0}
        assert limited.actuator["end_stop_hits"] == 0
        assert limited.units["M1_applied"] == limited.units["M1"] == "N m/m"


def test_a_tight_bound_lowers_the_large_amplitude_boundary(example):
    settings = BoundarySettings(duration=120.0, tol=0.5)
    ideal = flutter_boundary(example, "era", [0.1745], settings, workers=1).v_crit[0]
    tight = with_actuator(example, max_input=(2000.0,))
    result = flutter_boundary(example, tight, [0.1745], settings, workers=1)
    limited = result.v_crit[0]
    assert limited < ideal - 1.0
    assert result.summary()["actuator"]["max_input"] == [2000.0]
    sim = run(example, tight, v=35.0, alpha0=0.1745, duration=60.0)
    fraction = sim.actuator["saturation_fraction"]
    for name in ("M1", "M2"):  # the share of samples where the law asks for more
        command = sim[f"{name}_command"]
        assert fraction[name] == pytest.approx(np.mean(np.abs(command) > 2000.0), abs=1e-12)
        assert 0.1 < fraction[name] < 0.9  # measured 0.52 and 0.51
        np.testing.assert_array_equal(sim[f"{name}_applied"], np.clip(command, -2000, 2000))
    # at the smallest amplitude the torques stay below the bound: the same boundary
    small = flutter_boundary(example, tight, [0.0035], settings, workers=1).v_crit[0]
    ideal_small = flutter_boundary(example, "era", [0.0035], settings, workers=1).v_crit[0]
    assert small == pytest.approx(ideal_small, abs=settings.tol)


def test_the_rate_limit_holds_and_is_reported(example):
    sim = run(example, with_actuator(example, max_rate=(1000.0,), time_constant=0.04),
              v=40.0)
    peak = sim.actuator["peak_rate"]
    assert max(peak.values()) == pytest.approx(1000.0, rel=1e-6)  # reached, not exceeded
    free = run(example, with_actuator(example, time_constant=0.04), v=40.0)
    assert min(free.actuator["peak_rate"].values()) > 1000.0


# --------------------------------------------------------------------------- lag, ZOH
def relative_error(a, b) -> float:
    return float(np.max(np.abs(a["alpha"] - b["alpha"])) / np.max(np.abs(b["alpha"])))


def test_a_fast_lag_tends_to_the_ideal_actuator(example):
    ideal = run(example, "era", v=40.0, duration=30.0, dt=0.001)
    errors = [relative_error(run(example, with_actuator(example, time_constant=T), v=40.0,
                                 duration=30.0, dt=0.001), ideal) for T in (0.004, 0.002)]
    assert errors[1] < 3e-3
    # first order in T: measured 2.0001 (the O(T²) remainder), so 0.5 % catches any other
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.005)


def test_the_lag_is_a_first_order_filter_of_the_command(example):
    """T u̇_applied = u_command − u_applied, against scipy's lsim of 1 / (T s + 1) driven by
    the simulated command (linear interpolation between samples: measured 3e-5)."""
    from scipy import signal

    sim = run(example, with_actuator(example, time_constant=0.04), v=40.0, dt=0.01)
    applied = sim["M1_applied"]
    _, expected, _ = signal.lsim(([1.0], [0.04, 1.0]), sim["M1_command"], sim.time,
                                 X0=[0.04 * applied[0]])
    assert np.max(np.abs(expected - applied)) < 2e-4 * np.max(np.abs(applied))
    assert np.max(np.abs(sim["M1_command"] - applied)) > 1e-2 * np.max(np.abs(applied))


def test_zoh_with_a_tiny_sample_time_reproduces_the_continuous_controller(example):
    ideal = run(example, "era", v=40.0, duration=30.0, dt=0.0005)
    sampled = run(example, with_actuator(example, sample_time=0.0005), v=40.0, duration=30.0,
                  dt=0.0005)
    assert relative_error(sampled, ideal) < 1e-3
    coarse = run(example, with_actuator(example, sample_time=0.05), v=40.0, duration=30.0,
                 dt=0.0005)
    assert relative_error(coarse, ideal) > 10 * relative_error(sampled, ideal)


def test_a_delay_of_whole_steps_shifts_the_command(example):
    delayed = run(example, with_actuator(example, delay=0.2), v=40.0, duration=20.0)
    shift = 10  # 0.2 s at dt = 0.02 s
    np.testing.assert_allclose(delayed["M1_applied"][shift:], delayed["M1_command"][shift:])
    # the command of the delayed loop is its law evaluated 10 steps earlier
    np.testing.assert_allclose(delayed["M1_applied"][shift:], delayed["M1"][:-shift],
                               rtol=1e-12, atol=1e-9)


def test_sensor_noise_is_seeded(example):
    noisy = {"sensor_noise": (("alpha", 1e-4), ("alpha_dot", 1e-4))}
    a = run(example, with_actuator(example, **noisy, seed=3), duration=20.0)
    b = run(example, with_actuator(example, **noisy, seed=3), duration=20.0)
    c = run(example, with_actuator(example, **noisy, seed=4), duration=20.0)
    np.testing.assert_array_equal(a.states, b.states)
    assert not np.array_equal(a.states, c.states)
    ideal = run(example, "era", duration=20.0)
    # the noise moves the command by about gain × std: visible, small
    difference = np.abs(a["M1_command"] - ideal["M1"])
    assert 0 < np.median(difference) < 0.05 * np.max(np.abs(ideal["M1"]))


# --------------------------------------------------------------------------- end stops
def test_the_end_stop_dissipates_and_counts_its_hits(example):
    era = dataclasses.replace(example.damper("era"), controller=None,
                              gravity_compensation=False,
                              actuator=Actuator(max_stroke=0.1))
    model = ersa.build_model(example, era, aerodynamics=False, structural_damping=False)
    sim = ersa.simulate(model, 0.0, 20.0, dt=0.005)  # the free arms fall onto their stops
    energy = np.array([float(model.energy(x)) for x in sim.states])
    scale = era.mass * era.arm_length * 9.81
    assert np.max(energy) <= 1e-9 * scale  # never more than at the start (E = 0)
    assert energy[-1] < -0.05 * scale        # the dashpot took energy out
    hits = sim.actuator["end_stop_hits_by_coordinate"]
    assert hits["gamma1"] >= 1 and hits["gamma2"] >= 1
    assert sim.actuator["end_stop_hits"] == hits["gamma1"] + hits["gamma2"]
    # the arm comes to rest on its stop, pressed in by its weight: k δ = m_c e_c g cos γ
    # with k = M_cc ω_c² (docs/actuators.md), M_cc = m_c e_c² for a point mass on its arm
    k = era.mass * era.arm_length**2 * contact_frequency(example.section) ** 2
    rest = abs(sim["gamma1"][-1])
    assert rest - 0.1 == pytest.approx(scale * np.cos(rest) / k, rel=1e-2)
    assert np.max(np.abs(sim["gamma1"])) < 0.1 + 3 * (rest - 0.1)  # a soft landing
    free = ersa.simulate(ersa.build_model(example, dataclasses.replace(era, actuator=None),
                                          aerodynamics=False, structural_damping=False),
                         0.0, 20.0, dt=0.005)
    assert np.max(np.abs(free["gamma1"])) > 1.0  # without the stop the arm swings far


def test_the_stop_needs_a_step_that_resolves_its_contact(example):
    fast = 1.0 / contact_frequency(example.section)
    with pytest.raises(ConfigError, match="contact frequency"):
        run(example, with_actuator(example, max_stroke=0.5), duration=1.0, dt=2 * fast)


# --------------------------------------------------------------------------- reports
def test_simulate_and_scenario_report_the_actuator(example_data, write_config, capsys):
    example_data["dampers"]["era"]["actuator"] = {"max_input": 200.0, "max_stroke": 1.5}
    path = str(write_config(example_data))
    assert main(["simulate", path, "--damper", "era", "--v", "40", "--alpha0", "0.1",
                 "--duration", "20", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["actuator"]["saturation_fraction"]["M1"] > 0
    assert set(data["actuator"]) >= {"saturation_fraction", "peak_rate", "end_stop_hits"}
    config = ersa.load_config(path)
    result = run_scenario(config, "era", Scenario(turbulence_intensity=0.2, duration=60.0))
    assert {"saturation_M1", "peak_rate_M2", "end_stop_hits"} <= set(result.criteria)
    assert result.criteria["saturation_M1"] > 0


# --------------------------------------------------------------------------- applied inputs
def applied_energy(sim) -> float:
    """E_c of Eq. (29) from the run's own columns: ∫ Σ |M_i,applied γ̇_i| dt (trapezoid)."""
    power = sum(np.abs(sim[f"M{i}_applied"] * sim[f"gamma{i}_dot"]) for i in (1, 2))
    return float(np.trapezoid(power, sim.time))


@pytest.mark.parametrize("compensation", [False, True])
def test_power_and_torque_criteria_use_the_applied_torques(example, compensation):
    bound = 300.0
    era = dataclasses.replace(with_actuator(example, max_input=(bound,)),
                              gravity_compensation=compensation)
    result = run_scenario(example, era, Scenario(turbulence_intensity=0.2, duration=60.0))
    sim, criteria = result.controlled, result.criteria
    assert not result.diverged
    assert criteria["saturation_M1"] > 0.05  # the law asks for more than the bound
    assert np.max(np.abs(sim["M1"])) > 1.2 * bound
    weight = era.mass * era.arm_length * 9.81
    for i, sign in ((1, 1.0), (2, -1.0)):
        # Mc_i = applied dynamic torque + the compensation of Eq. (7), from the run's γ_i
        g = sign * weight * np.cos(sim[f"gamma{i}"]) if compensation else 0.0
        np.testing.assert_allclose(sim[f"Mc{i}"] - g, sim[f"M{i}_applied"], rtol=0,
                                   atol=1e-9 * weight)
        assert np.max(np.abs(sim[f"Mc{i}"] - g)) <= bound * (1 + 1e-12)
    assert criteria["J11"] <= bound + (weight if compensation else 0.0)
    if not compensation:
        assert criteria["J11"] == pytest.approx(bound, rel=1e-12)  # reached, not exceeded
    # J9 = E_c is the integral of the applied torques' power, not of the law's
    assert criteria["J9"] == pytest.approx(applied_energy(sim), rel=1e-3)
    law = float(np.trapezoid(sum(np.abs(sim[f"M{i}"] * sim[f"gamma{i}_dot"])
                                 for i in (1, 2)), sim.time))
    assert abs(law - criteria["J9"]) > 1e-2 * criteria["J9"]  # 10x the tolerance above
    assert criteria["J10"] <= 2 * bound * np.max(np.abs(
        np.column_stack([sim["gamma1_dot"], sim["gamma2_dot"]]))) * (1 + 1e-12)


def test_a_bound_never_reached_leaves_the_criteria_unchanged(example):
    scenario = Scenario(turbulence_intensity=0.2, duration=30.0)
    ideal = run_scenario(example, "era", scenario)
    limited = run_scenario(example, with_actuator(example, max_input=(1e12,)), scenario,
                           uncontrolled=ideal.uncontrolled)
    np.testing.assert_array_equal(limited.controlled.states, ideal.controlled.states)
    for key in ("J3", "J5", "J9", "J10", "J11", "J12", "J13"):
        assert limited.criteria[key] == pytest.approx(ideal.criteria[key], rel=1e-12), key
    assert limited.criteria["J9"] == pytest.approx(applied_energy(limited.controlled),
                                                   rel=1e-3)


def test_the_accelerations_reported_are_those_of_the_applied_torques(example):
    model = ersa.build_model(example, with_actuator(example, max_input=(300.0,)))
    sim = ersa.simulate(model, 35.0, 10.0, {"alpha": 0.05})
    # the reported α̈ against the finite difference of the simulated α̇ (central, O(dt²))
    rate = np.gradient(sim["alpha_dot"], sim.time)[1:-1]
    np.testing.assert_allclose(sim["alpha_ddot"][1:-1], rate, rtol=0,
                               atol=2e-3 * np.max(np.abs(rate)))


def test_an_input_that_is_its_own_criterion_counts_as_applied(example):
    # RMD's J11 is its input Mc itself: behind a saturating actuator, the applied torque's
    scenario = Scenario(turbulence_intensity=0.2, duration=60.0)
    ideal = run_scenario(example, "rmd", scenario)
    bound = 0.5 * ideal.criteria["J11"]
    rmd = dataclasses.replace(example.damper("rmd"), actuator=Actuator(max_input=(bound,)))
    result = run_scenario(example, rmd, scenario, uncontrolled=ideal.uncontrolled)
    sim = result.controlled
    assert not result.diverged and result.criteria["saturation_Mc"] > 0.05
    assert result.criteria["J11"] == pytest.approx(bound, rel=1e-12)
    assert np.max(np.abs(sim["Mc"])) > 1.2 * bound  # the law's torque, not counted
    # W_c = I_c γ̈ γ̇ (Eq. 29) with the applied torque driving the rotor
    energy = float(np.trapezoid(np.abs(sim["Mc_applied"] * sim["gamma_dot"]), sim.time))
    assert result.criteria["J9"] == pytest.approx(energy, rel=1e-3)
