"""Regression tests of a review: wrong-looking-right numbers and crashes on odd input."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

import ersa
from ersa.boundary import BoundarySettings, flutter_boundary
from ersa.cli import main
from ersa.flutter import critical_speed, pk_critical_speed
from ersa.scenarios import Scenario, run_scenario

EXAMPLE = str(ersa.example_path())


def test_checkpoint_belongs_to_the_description_not_to_the_file_name(example_data,
                                                                    write_config, tmp_path):
    path = write_config(example_data)
    checkpoint = tmp_path / "ck.json"
    settings = BoundarySettings(duration=120.0, tol=0.5)
    first = flutter_boundary(ersa.load_config(path), "era", [0.0175], settings, workers=1,
                             checkpoint=checkpoint)
    example_data["section"]["frequency_torsional"] = 0.25
    path.write_text(path.read_text().replace("0.18985", "0.25"))
    with pytest.raises(ersa.ErsaError, match="belongs to another configuration"):
        flutter_boundary(ersa.load_config(path), "era", [0.0175], settings, workers=1,
                         checkpoint=checkpoint)
    assert first.v_crit[0] is not None


def test_unstable_at_the_lowest_speed_is_not_a_critical_speed(example):
    for result in (critical_speed(ersa.build_model(example, None), v_range=(45.0, 60.0)),
                   pk_critical_speed(example, None, v_range=(45.0, 60.0))):
        assert result.v_crit is None and result.unstable_at_lowest_speed
        assert "already unstable at 45 m/s" in result.message


def test_diverged_scenarios_give_no_criteria(example, capsys):
    result = run_scenario(example, "era", Scenario(wind_speed=80.0, duration=60.0))
    assert result.diverged
    assert np.isnan(result.criteria["J3"]) and result.criteria["J2"] == pytest.approx(2.0)
    assert main(["scenario", EXAMPLE, "--damper", "era", "--v", "80", "--duration", "60",
                 "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["criteria"]["J3"] is None  # valid JSON: null, not NaN
    assert "diverged" in captured.err


def test_cvodes_keeps_the_states_before_it_gives_up(example):
    model = ersa.build_model(example, None)
    run = ersa.simulate(model, 120.0, 300.0, {"alpha": 0.01}, integrator="cvodes")
    rk4 = ersa.simulate(model, 120.0, 300.0, {"alpha": 0.01})
    assert run.diverged and run.t_final > 1.0
    assert run.t_final == pytest.approx(rk4.t_final, abs=1.0)


@pytest.mark.parametrize("args", [
    ["fit-rfa", "--theodorsen", "--lags", "0"],
    ["fit-rfa", "--theodorsen", "--lag-values", "0", "0.5"],
    ["fit-rfa", "--theodorsen", "--steady-state", "nan", "0", "0", "0"],
    ["flutter", EXAMPLE, "--damper", "none", "--v-step", "0"],
    ["flutter", EXAMPLE, "--damper", "era", "--gamma", "nan"],
    ["design-device", EXAMPLE, "--damper", "era", "--span", "1624", "--gear", "0"],
    ["design-device", EXAMPLE, "--damper", "era", "--span", "1624", "--j9", "1", "--j10",
     "1", "--j11", "1", "--j12", "0"],
    ["boundary", EXAMPLE, "--damper", "era", "--workers", "0", "--quiet"],
    ["boundary", EXAMPLE, "--damper", "era", "--tol", "0", "--quiet"],
    ["boundary", EXAMPLE, "--damper", "era", "--alpha0", "nan", "--quiet"],
    ["simulate", EXAMPLE, "--damper", "era", "--alpha0", "inf"],
    ["simulate", EXAMPLE, "--damper", "era", "--dt", "0"],
    ["simulate", EXAMPLE, "--damper", "era", "--duration", "10", "--dt", "100"],
    ["compare", EXAMPLE, "--out", "/proc/table2.md"],
    ["reproduce", "--quick", "--out", "/proc/report"],
])
def test_bad_arguments_are_one_line_and_exit_2(args, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("ersa: error: ") and "Traceback" not in "\n".join(err)


def test_written_files_follow_the_umask(tmp_path):
    from ersa.io import atomic_write_text

    path = atomic_write_text(tmp_path / "x.txt", "hello")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask


def test_dt_zero_is_not_replaced_silently(example):
    with pytest.raises(ersa.SimulationError, match="dt must be positive"):
        ersa.simulate(ersa.build_model(example, None), 30.0, 10.0, dt=0.0)


def test_lags_stay_in_their_box_even_without_a_mass_term():
    """With A2 = 0 an unbounded polish rebuilt the mass term from one huge lag."""
    from ersa.rfa import FitConstraints, fit_minimum_state, read_derivatives
    from ersa.rfa.fitting import lag_bounds

    data = read_derivatives(ersa.example_path("great_belt_derivatives.csv"))
    fit = fit_minimum_state(data, 2, FitConstraints(no_mass_term=True), solver="numpy")
    low, high = lag_bounds(data.k)
    assert np.all(fit.lags >= low * (1 - 1e-9)) and np.all(fit.lags <= high * (1 + 1e-9))
    np.testing.assert_allclose(fit.rfa.A2, 0.0, atol=1e-12)


def test_scenario_wind_is_the_same_realisation_at_a_finer_step(example):
    coarse = Scenario(turbulence_intensity=0.05, dt=0.02).wind()
    fine = Scenario(turbulence_intensity=0.05, dt=0.01).wind()
    assert coarse.method == fine.method == "shinozuka"
    # the same cosines and phases; only the exact-Tu rescaling sees the other samples
    np.testing.assert_allclose(fine.u[::2], coarse.u, rtol=0, atol=1e-4 * coarse.sigma)


@pytest.mark.parametrize("edit, problem", [
    (lambda text: text.replace("A0 = [[-0.0163", "A0 = [[true"),
     r"aero.A0: entry \[0\]\[0\] must be a number"),
    (lambda text: text.replace("K1 = [1.8220", 'K1 = ["1.8220"'),
     r"controller.K1: entry \[0\] must be a number"),
    (lambda text: text.replace("mass = 17800.0", "mass = " + "1" * 400), "too large"),
])
def test_toml_values_of_the_wrong_kind(tmp_path, edit, problem):
    path = tmp_path / "bad.toml"
    path.write_text(edit(ersa.example_path().read_text()))
    with pytest.raises(ersa.ConfigError, match=problem):
        ersa.load_config(path)


def test_lmi_reports_the_largest_feasible_decay_with_the_wind(example):
    from ersa.errors import LMIInfeasible
    from ersa.lmi import LMISettings, design_gains

    with pytest.raises(LMIInfeasible, match=r"at most about [0-9.]+ is feasible"):
        design_gains(example, "era", LMISettings(decay_rate=0.2), design_speed=35.0)
    with pytest.raises(ersa.ErsaError, match="design wind speed must be positive"):
        design_gains(example, "era", design_speed=-10.0)
