"""Buffeting scenarios, the criteria of Table 2 and the comparison of dampers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from reference_solvers import linear_j3

import ersa
from ersa.cli import main
from ersa.performance import performance_criteria
from ersa.scenarios import Scenario, compare_dampers, run_scenario
from ersa.sim import SimulationResult


def synthetic(names_states, names_outputs, t, states, outputs):
    return SimulationResult(t, np.column_stack(states), tuple(names_states),
                            np.column_stack(outputs), tuple(names_outputs), 35.0)


def test_energy_integral_of_an_analytic_motion_equals_its_closed_form(example):
    """RMD moved along γ = A sin ωt: |W_c| = I_c A² ω³ |sin ωt cos ωt|, so over whole
    half-periods E_c = I_c A² ω³ T / π (Eq. 29)."""
    model = ersa.build_model(example, "rmd", aerodynamics=False)
    rmd = example.dampers["rmd"]
    A, w = 0.4, 0.9
    t = np.linspace(0.0, 10 * math.pi / w, 20001)
    x = np.zeros((t.size, model.n_states))
    x[:, model.index("gamma")] = A * np.sin(w * t)
    x[:, model.index("gamma_dot")] = A * w * np.cos(w * t)
    x[:, model.index("alpha_dot")] = -A * w**2 * np.sin(w * t) / 130.0  # γ̈ = 130 α̇
    y = np.asarray(model.outputs.map(t.size)(x.T, 0, 0, 0)).T
    result = SimulationResult(t, x, model.state_names, y, model.output_names, 0.0)
    np.testing.assert_allclose(result["gamma_ddot"], -A * w**2 * np.sin(w * t), atol=1e-12)
    expected = rmd.rotor_inertia * A**2 * w**3 * t[-1] / math.pi
    assert result.energy() == pytest.approx(expected, rel=1e-6)
    assert result.peak("power") == pytest.approx(rmd.rotor_inertia * A**2 * w**3 / 2, rel=1e-6)


def test_criteria_on_synthetic_signals(example):
    t = np.linspace(0, 300, 30001)
    s = np.sin(0.7 * t)
    uc = synthetic(["alpha"], ["alpha_ddot", "power"], t, [2 * s], [-2 * 0.49 * s, 0 * s])
    c = synthetic(["alpha", "gamma1", "gamma2"],
                  ["alpha_ddot", "power", "power_gravity_net", "Mc1", "Mc2", "gamma1_dot",
                   "gamma2_dot"], t,
                  [0.5 * s, 0.3 * s, -0.8 * s],
                  [-0.5 * 0.49 * s, np.full_like(t, 2.0), np.full_like(t, 0.5), 3500 + 10 * s,
                   -3600 + 0 * s, 0.2 * s, 0.1 * s])
    j = performance_criteria(c, uc, example.dampers["era"], example.section)
    assert j["J2"] == pytest.approx(2.0)
    assert j["J3"] == pytest.approx(0.25, rel=1e-12)
    assert j["J5"] == pytest.approx(0.25, rel=1e-12)
    assert j["J9"] == pytest.approx(600.0, rel=1e-12) and j["J10"] == 2.0
    assert j["J9_gravity_net"] == pytest.approx(150.0, rel=1e-12)
    assert j["J11"] == pytest.approx(3600.0) and j["J12"] == pytest.approx(0.2, rel=1e-6)
    assert j["J13"] == pytest.approx(0.8, rel=1e-6)


@pytest.mark.parametrize("damper", ["era", "rmd", "memd"])
def test_scenario_shares_the_wind_and_damps_the_deck(example, damper):
    """J3 of the nonlinear runs against scipy's lsim of the loops linearised at rest, driven
    by the same record: at Tu = 1 % the response is linear (measured within 0.4-0.5 %;
    2 % leaves room for the buffeting term's product of α and the gust)."""
    result = run_scenario(example, damper, Scenario(turbulence_intensity=0.01,
                                                    duration=120.0))
    assert np.array_equal(result.controlled["wind"], result.uncontrolled["wind"])
    assert np.std(result.wind.u) / 35.0 == pytest.approx(0.01, rel=1e-9)
    j3 = result.criteria["J3"]
    assert j3 == pytest.approx(linear_j3(example, damper, result), rel=0.02)
    assert j3 < 0.75  # measured 0.58 (ERA), 0.70 (RMD, MEMD) over 120 s from rest
    if damper == "era":  # the compensation m_c g e_c cos γ is included in J11
        assert result.criteria["J11"] > ersa.GRAVITY * 178 * 2
    with pytest.raises(ersa.ErsaError, match="needs a damper"):
        run_scenario(example, "none")


def test_buffeting_needs_static_coefficients(example):
    import dataclasses

    bare = dataclasses.replace(example, static_coefficients=None)
    with pytest.raises(ersa.ErsaError, match=r"aero.static: buffeting \(Eq. 21\)"):
        run_scenario(bare, "era", Scenario(duration=10.0))


@pytest.fixture(scope="module")
def table2(example):
    return compare_dampers(example)


def test_comparison_reproduces_the_papers_energy_argument(table2, golden, printed):
    d = table2["dampers"]
    assert table2["tu"] == [0.01, 0.05, 0.2]
    figures = golden["table2"]

    def ratio(key, a, b):
        return [d[a][key][i] / d[b][key][i] for i in range(3)]

    printed(ratio("J9", "rmd", "era"), figures["j9_rmd_over_era"], "J9 RMD/ERA")
    printed(ratio("J9", "memd", "era"), figures["j9_memd_over_era"], "J9 MEMD/ERA")
    printed(ratio("J10", "rmd", "era"), figures["j10_rmd_over_era"], "J10 RMD/ERA")
    printed(d["era"]["J3"], figures["j3_era"], "J3 of ERA")
    for name, text in figures["j1"].items():
        printed(d[name]["J1"], text, f"J1 of {name}")
    assert "boundary" in table2["j1_source"]["era"]
    # Against the paper's Table 2, per Tu. What differs from the paper: the reconstructed
    # section (docs/theory.md §11: I and f_h), the buffeting coefficients it does not print,
    # the turbulence record. Measured: RMD/ERA +10.8-11.0 %, MEMD/ERA +31-32 % (MEMD's J9
    # holds the jerk of α, so the wind's cut-off, §8), ERA's J3 +10-28 %. The tolerances
    # are those differences with 2 points to spare; the tight checks follow.
    paper = {"era": [1.25e2, 3.06e3, 5.07e4], "rmd": [1.78e3, 4.37e4, 7.21e5],
             "memd": [1.75e2, 4.27e3, 6.93e4]}
    for i in range(3):
        assert ratio("J9", "rmd", "era")[i] == pytest.approx(
            paper["rmd"][i] / paper["era"][i], rel=0.13)
        assert ratio("J9", "memd", "era")[i] == pytest.approx(
            paper["memd"][i] / paper["era"][i], rel=0.34)
        assert d["era"]["J3"][i] == pytest.approx([0.30, 0.31, 0.22][i], rel=0.30)
    # the paper's order of the dampers at every Tu: ERA < MEMD < RMD in J9 and J10
    for key in ("J9", "J10"):
        assert all(e < m < r for e, m, r in zip(d["era"][key], d["memd"][key], d["rmd"][key],
                                                strict=True))
    # Independent of the paper: at Tu = 1 % and 5 % the response is linear in the wind
    # (test_h2: σ_α ∝ Tu to 1e-6), so 5x Tu gives 25x J9 (measured 24.95, the paper 24.5),
    # and the RMD/ERA ratio does not depend on Tu (measured 15.77 at both; the paper
    # 14.24 and 14.28)
    for name in ("era", "rmd", "memd"):
        assert d[name]["J9"][1] / d[name]["J9"][0] == pytest.approx(25, rel=0.02)
    assert ratio("J9", "rmd", "era")[1] == pytest.approx(ratio("J9", "rmd", "era")[0],
                                                         rel=0.005)
    # J1 against the paper's 27.2 % (measured 27.4 %: the reconstructed section)
    assert d["rmd"]["J1"] == pytest.approx(27.2, abs=0.5)
    assert set(d["era"]) >= {"J1", "J2", "J3", "J5", "J9", "J10", "J11", "J12", "J13",
                             "J9_gravity_net", "J9_gravity_abs"}


def test_cli_wind_scenario_and_compare(tmp_path, capsys, monkeypatch):
    out = tmp_path / "wind.csv"
    assert main(["wind", "--v", "35", "--tu", "0.05", "--duration", "600", "--dt", "0.1",
                 "--seed", "1", "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    lines = [line for line in out.read_text().splitlines() if not line.startswith("#")]
    data = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    assert np.std(data[:, 1]) / 35 == pytest.approx(0.05, rel=1e-3)
    assert info["turbulence_intensity"] == pytest.approx(0.05, rel=1e-6)
    assert lines[0] == "t,u" and data.shape == (6001, 2)
    example = str(ersa.example_path())
    plot = tmp_path / "fig4.png"
    from ersa import plots

    drawn, draw = [], plots.plot_scenario  # the figure the command draws, kept to read

    def keep(result, path=None, **kwargs):
        drawn.append((result, draw(result, path, **kwargs)))
        return drawn[-1][1]
    monkeypatch.setattr(plots, "plot_scenario", keep)
    assert main(["scenario", example, "--damper", "memd", "--tu", "0.2", "--duration", "60",
                 "--plot", str(plot), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (result, figure), = drawn
    top, middle, bottom = figure.axes
    assert [line.get_label() for line in top.get_lines()] == ["uncontrolled", "controlled"]
    assert top.get_ylabel() == r"$\alpha$ [rad]" and bottom.get_xlabel() == "t [s]"
    uc, c = (line.get_ydata() for line in top.get_lines())
    np.testing.assert_array_equal(c, result.controlled["alpha"])
    # J3 of Table 2, σ_α,c / σ_α,uc, from the plotted curves
    assert summary["criteria"]["J3"] == pytest.approx(np.std(c) / np.std(uc), rel=1e-12)
    assert summary["criteria"]["J3"] < 1
    # MEMD's mass follows Eq. (28)'s law u = −7 α − 104 α̇ of the paper, in m
    (u,) = middle.get_lines()
    assert u.get_label() == "u [m]" and middle.get_ylabel() == "damper displacement [m]"
    run = result.controlled
    np.testing.assert_allclose(u.get_ydata(), -7.0 * run["alpha"] - 104.0 * run["alpha_dot"],
                               rtol=1e-12, atol=1e-15)
    assert [line.get_label() for line in bottom.get_lines()] == ["Fc [N/m]"]
    assert bottom.get_ylabel() == "control signal [N/m]"
    table = tmp_path / "table2.md"
    assert main(["compare", example, "--tu", "0.05", "--duration", "60", "--out", str(table),
                 "--json"]) == 0
    comparison = json.loads(capsys.readouterr().out)
    assert set(comparison["dampers"]) == {"era", "rmd", "memd"}
    assert len(comparison["dampers"]["era"]["J9"]) == 1
    assert "(paper)" in table.read_text() and "| J9 |" in table.read_text()


def test_tabulated_static_coefficients(example_data, write_config):
    """A table sampled from the linear coefficients gives the same buffeting response."""
    linear = ersa.load_config(write_config(example_data, "linear.toml"))
    a = [-0.3, -0.1, 0.0, 0.1, 0.3]
    st = example_data["aero"]["static"]
    example_data["aero"]["static"] = {
        "drag": 0.597, "alpha": a, "lift": [st["lift"] + st["lift_slope"] * x for x in a],
        "moment": [st["moment"] + st["moment_slope"] * x for x in a]}
    tabulated = ersa.load_config(write_config(example_data, "table.toml"))
    assert tabulated.static_coefficients.tabulated
    for alpha in (-0.5, -0.05, 0.2, 0.6):  # inside and, linearly extrapolated, outside
        assert tabulated.static_coefficients.paper_lift(alpha) == pytest.approx(
            linear.static_coefficients.paper_lift(alpha), rel=1e-12)
    scenario = Scenario(turbulence_intensity=0.2, duration=60.0)
    a_run = run_scenario(linear, "era", scenario).controlled
    b_run = run_scenario(tabulated, "era", scenario).controlled
    np.testing.assert_allclose(a_run.states, b_run.states, rtol=1e-9, atol=1e-12)
    example_data["aero"]["static"]["alpha"] = [0.1, 0.0, -0.1, 0.2, 0.3]
    with pytest.raises(ersa.ConfigError, match="aero.static.alpha: .*strictly increasing"):
        ersa.load_config(write_config(example_data, "bad.toml"))
    example_data["aero"]["static"]["alpha"] = a
    example_data["aero"]["static"]["lift"] = [0.0, 0.1]
    with pytest.raises(ersa.ConfigError, match="aero.static.lift: must have shape 5"):
        ersa.load_config(write_config(example_data, "bad2.toml"))


def test_casadi_static_coefficients_match_the_numeric_ones():
    """The models layer's CasADi interpolation against the description's numeric one, on a
    table that is not linear, inside it and extrapolated on both sides."""
    import casadi as ca

    from ersa.models.aero import static_coefficients

    table = ersa.StaticCoefficients(alpha_table=(-0.2, 0.0, 0.1, 0.25),
                                    lift_table=(-0.5, 0.05, 0.6, 0.7),
                                    moment_table=(0.1, 0.03, -0.02, -0.2))
    alpha = ca.SX.sym("alpha")
    lift, moment = (ca.Function("c", [alpha], [c]) for c in static_coefficients(table, alpha))
    for a in (-0.4, -0.2, -0.07, 0.0, 0.05, 0.2, 0.25, 0.5):
        assert float(lift(a)) == pytest.approx(table.paper_lift(a), rel=1e-12, abs=1e-15)
        assert float(moment(a)) == pytest.approx(table.paper_moment(a), rel=1e-12, abs=1e-15)
