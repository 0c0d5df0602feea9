"""The ``nmpc`` controller type (ersa.sim.nmpc): its TOML table, the loop's hard limits and
its fallback to the damper's linear law.

The issue's figures (the boundary at 0.1745 rad above the tuned gains', the solve time
against the sample time) are a slow study: each sample is an IPOPT solve.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import ersa
from ersa.actuator import Actuator
from ersa.controllers import GainScheduled, ModelPredictive
from ersa.models.system import replace_controller

EXAMPLE = ersa.example_path()

TABLE = """
[controller]
type = "nmpc"
horizon = 6.0
sample_time = 0.25
weights = { deck_energy = 1.0, control_power = 1e-4 }
max_input = [12130.0]

[controller.fallback]
type = "gain-scheduled"
K1 = [1.8220, 0.3781, -0.5744, -1.2840]
K2 = [-2.3249, -0.4523, -0.5630, -1.2060]
"""


@pytest.fixture(scope="module")
def config():
    return ersa.load_config(EXAMPLE)


def test_nmpc_table_is_read_as_the_issue_writes_it(tmp_path):
    path = tmp_path / "nmpc.toml"
    path.write_text(TABLE)
    c = ersa.load_controller(path)
    assert isinstance(c, ModelPredictive)
    assert (c.horizon, c.sample_time, c.n_intervals) == (6.0, 0.25, 24)
    assert (c.deck_energy, c.control_power) == (1.0, 1e-4)
    assert c.max_input == (12130.0,)
    assert c.fallback == GainScheduled((1.8220, 0.3781, -0.5744, -1.2840),
                                       (-2.3249, -0.4523, -0.5630, -1.2060))
    assert c.to_table()["weights"] == {"deck_energy": 1.0, "control_power": 1e-4}
    assert c.terminal_cost == "none"
    path.write_text(TABLE.replace("[controller.fallback]",
                                  "terminal_cost = \"lyapunov\"\n[controller.fallback]"))
    lyapunov = ersa.load_controller(path)
    assert lyapunov.terminal_cost == "lyapunov"
    assert lyapunov.to_table()["terminal_cost"] == "lyapunov"


@pytest.mark.parametrize(("text", "key", "problem"), [
    ("horizon = 1.1", "horizon", "whole number"),
    ("weights = { deck_energy = 1.0, control_pwr = 1.0 }", "weights.control_pwr",
     "unknown key"),
    ("weights = { deck_energy = 0.0 }", "weights.deck_energy", "positive"),
    ("max_iterations = 0", "max_iterations", "whole number"),
    ("terminal_cost = \"riccatti\"", "terminal_cost", "must be one of none, lyapunov"),
    ("terminal_cost = 1", "terminal_cost", "must be a string"),
    ("fallback = { type = \"nmpc\", horizon = 1.0, sample_time = 0.5 }", "fallback.type",
     "feedback law"),
])
def test_bad_nmpc_tables_name_the_key(tmp_path, text, key, problem):
    lines = [line for line in TABLE.splitlines()
             if not line.startswith(text.split(" ")[0] + " ")]
    head = lines.index("[controller.fallback]")
    lines.insert(head, text)
    if text.startswith("fallback"):
        lines = lines[:head + 1]
    path = tmp_path / "bad.toml"
    path.write_text("\n".join(lines))
    with pytest.raises(ersa.ConfigError, match=problem) as error:
        ersa.load_controller(path)
    assert f"controller.{key}" in str(error.value)


def test_a_damper_without_inputs_refuses_nmpc(config, tmp_path):
    from ersa.config import damper_types

    cls = next(c for c in damper_types().values() if not c.inputs) if any(
        not c.inputs for c in damper_types().values()) else None
    if cls is None:
        pytest.skip("every registered damper has inputs")
    assert cls.controller_problem(ModelPredictive(1.0, 0.5))[1].startswith("nmpc needs")


def _nmpc_model(config, **changes):
    """A cheap NMPC of the example's ERA (1 s horizon, 2 sub-steps, 5 iterations)."""
    era = config.damper("era")
    c = ModelPredictive(horizon=1.0, sample_time=0.25, deck_energy=1.0, control_power=1e-4,
                        substeps=2, max_iterations=5, max_input=(3000.0,),
                        fallback=era.controller)
    return ersa.build_model(config, replace_controller(era, dataclasses.replace(c, **changes)))


def test_failed_solves_fall_back_to_the_linear_law_sampled_and_held(config, monkeypatch):
    """When every solve fails, the loop is the damper's linear law, clipped to max_input
    and held over each sample: what the actuated simulator computes on its own for an
    actuator with that saturation and sample time (docs/actuators.md)."""
    from ersa.sim import nmpc

    model = _nmpc_model(config)
    problem = nmpc.nmpc_controller(model)

    def failing(**_):
        return {"x": np.full(problem.solver.nnz_in(0), np.nan),
                "g": np.zeros(problem.lbg.size), "lam_x": np.zeros(problem.solver.nnz_in(0)),
                "lam_g": np.zeros(problem.lbg.size)}

    class Failing:
        def __call__(self, **kwargs):
            return failing(**kwargs)

        def stats(self):
            return {"return_status": "Infeasible_Problem_Detected"}

    monkeypatch.setitem(nmpc._PROBLEMS, model, dataclasses.replace(
        problem, solver=Failing(), cold_solver=Failing()))
    run = ersa.simulate(model, 42.0, 20.0, {"alpha": 0.1745}, dt=0.025)
    assert run.controller["fallbacks"] == run.controller["samples"] == 80
    era = config.damper("era")
    sampled = dataclasses.replace(era, actuator=Actuator(max_input=(3000.0, 3000.0),
                                                         sample_time=0.25))
    reference = ersa.simulate(ersa.build_model(config, sampled), 42.0, 20.0,
                              {"alpha": 0.1745}, dt=0.025)
    assert run.time.shape == reference.time.shape
    assert np.allclose(run["alpha"], reference["alpha"], rtol=1e-6, atol=1e-9)
    assert np.abs(run["M1"]).max() == pytest.approx(3000.0)


def test_nmpc_keeps_the_hard_limits_and_reports_its_solves(config):
    """A short NMPC run: every applied torque within max_input, one solve per sample, the
    solve times and the machine reported."""
    model = _nmpc_model(config)
    run = ersa.simulate(model, 40.0, 1.0, {"alpha": 0.05}, dt=0.025)
    figures = run.controller
    assert figures["samples"] == 4
    assert sum(figures["statuses"].values()) == 4
    assert 0 <= figures["fallbacks"] <= 4
    assert np.all(np.abs(run["M1"]) <= 3000.0 * (1 + 1e-9))
    assert np.all(np.abs(run["M2"]) <= 3000.0 * (1 + 1e-9))
    assert figures["median_solve_s"] > 0 and "cores" in figures["hardware"]
    assert run.time[-1] == pytest.approx(1.0)


@pytest.mark.slow
def test_nmpc_boundary_above_the_tuned_gains_at_ten_degrees(config):
    """Issue 23: at 0.1745 rad the NMPC's boundary is above the tuned gains' 42.70 m/s
    (examples/era_tuned_controller.toml's own record), at no more than 2x their J9 (each at
    the stable edge of its boundary over the boundary's 300 s), with the median CPU time of
    a solve below the 0.25 s sample (CPU: the wall time depends on the machine's load)."""
    from ersa.boundary import BoundarySettings, energy_at_boundary, flutter_boundary

    root = Path(__file__).parents[1] / "examples"
    era = replace_controller(config.damper("era"),
                             ersa.load_controller(root / "era_nmpc_controller.toml"))
    tuned = replace_controller(config.damper("era"),
                               ersa.load_controller(root / "era_tuned_controller.toml"))
    result = flutter_boundary(config, era, [0.1745], BoundarySettings(
        v_range=(42.70, 44.50), tol=0.25, max_expand=0), workers=1)
    assert result.v_crit[0] is not None and result.v_crit[0] - 0.125 > 42.70
    energy = energy_at_boundary(config, era, tuned, result, workers=1)
    assert energy.kind[0] == "decaying" and energy.reference_kind[0] == "decaying"
    assert energy.reference_v_edge[0] == pytest.approx(42.70, abs=0.15)
    assert energy.ratio[0] <= 2.0
    assert energy.controller[0]["median_cpu_s"] < 0.25


def _deck_energy_matrix(section, names):
    """Q of E_deck = ½ x'Qx from the deck's m, S, I, k_h, k_α (docs/theory.md, Eqs. 2-3)."""
    Q = np.zeros((len(names), len(names)))
    h, a, hd, ad = (names.index(n) for n in ("h", "alpha", "h_dot", "alpha_dot"))
    Q[h, h], Q[a, a] = section.stiffness_vertical, section.stiffness_torsional
    Q[hd, hd], Q[ad, ad] = section.mass, section.inertia
    Q[hd, ad] = Q[ad, hd] = section.static_unbalance
    return Q


def test_the_terminal_cost_is_the_linear_laws_energy_integral(config):
    """P of terminal_cost = "lyapunov" solves A'P + PA + Q = 0 with Q the deck's energy
    written here from the section, and ½ x0'P x0 equals ∫_0^∞ E_deck dt of ẋ = A x from
    x0, integrated here by the exact matrix exponential on a fine grid."""
    from scipy.linalg import expm

    from ersa.models.linear import closed_loop
    from ersa.sim.nmpc import terminal_matrix

    model = _nmpc_model(config, terminal_cost="lyapunov")
    A = closed_loop(model, 43.0)[0]
    Q = _deck_energy_matrix(config.section, list(model.state_names))
    P = terminal_matrix(model, 43.0)
    assert np.allclose(P, P.T)
    residual = A.T @ P + P @ A + Q
    assert np.abs(residual).max() < 1e-8 * np.abs(Q).max()
    x = np.zeros(model.n_states)
    x[model.index("alpha")] = 0.1745
    dt, steps = 0.05, 6000  # 300 s, several times the slowest decay time (1 / 0.16 1/s)
    step = expm(A * dt)
    energy = []
    for _ in range(steps + 1):
        energy.append(0.5 * x @ Q @ x)
        x = step @ x
    integral = float(np.trapezoid(energy, dx=dt))
    x0 = np.zeros(model.n_states)
    x0[model.index("alpha")] = 0.1745
    assert 0.5 * x0 @ P @ x0 == pytest.approx(integral, rel=1e-3)


def test_the_lyapunov_terminal_cost_refuses_an_unstable_linear_law(config):
    """Without a fallback the 'linear law' is zero input: above the open deck's flutter
    speed its closed loop grows, and ∫E dt has no finite value."""
    from ersa.sim.nmpc import terminal_matrix

    model = _nmpc_model(config, terminal_cost="lyapunov", fallback=None)
    with pytest.raises(ersa.ErsaError, match="terminal_cost.*not stable|stable.*Re"):
        terminal_matrix(model, 70.0)


def test_nmpc_j9_is_eq29_of_the_applied_torques(config):
    """A short NMPC run with the Lyapunov terminal cost: J9 reported by the run is Eq. (29)
    ∫(|M1 γ̇1| + |M2 γ̇2|) dt computed here from its states and its held torques, and the
    held torques replayed open loop reproduce its states."""
    from ersa.sim.openloop import simulate_inputs

    model = _nmpc_model(config, terminal_cost="lyapunov", control_power=3.0)
    run = ersa.simulate(model, 43.0, 2.0, {"alpha": 0.1745}, dt=0.025)
    assert run.controller["samples"] == 8
    gd1, gd2 = run["gamma1_dot"], run["gamma2_dot"]
    power = np.abs(run["M1"] * gd1) + np.abs(run["M2"] * gd2)
    j9 = float(np.sum((power[1:] + power[:-1]) / 2 * np.diff(run.time)))
    assert run.energy("power") == pytest.approx(j9, rel=1e-9)
    held = np.vstack([run["M1"][::10][:8], run["M2"][::10][:8]])
    assert np.all(np.abs(held) <= 3000.0 * (1 + 1e-12))
    replay = simulate_inputs(model, 43.0, run.states[0], held, 0.25, dt=0.025)
    assert np.allclose(replay.states, run.states, rtol=1e-9, atol=1e-12)


def test_energy_at_boundary_is_eq29_at_each_stable_edge(config):
    """energy_at_boundary: J9 of the paper's gains and of the tuned gains, each at v_crit −
    tol/2 of its own boundary, equal Eq. (29) integrated here from free vibrations at
    those speeds; both edges decay, and the ratio is their quotient."""
    from ersa.boundary import BoundarySettings, energy_at_boundary, flutter_boundary

    tuned = replace_controller(config.damper("era"), ersa.load_controller(
        Path(__file__).parents[1] / "examples" / "era_tuned_controller.toml"))
    settings = BoundarySettings(v_range=(40.0, 46.0), tol=0.5, duration=60.0)
    result = flutter_boundary(config, "era", [0.1745], settings, workers=1)
    energy = energy_at_boundary(config, "era", tuned, result, workers=1)
    assert energy.v_edge[0] == pytest.approx(result.v_crit[0] - 0.25)
    assert energy.kind == energy.reference_kind == ("decaying",)
    for damper, speed, j9 in (("era", energy.v_edge[0], energy.J9[0]),
                              (tuned, energy.reference_v_edge[0], energy.reference_J9[0])):
        run = ersa.simulate(ersa.build_model(config, damper), speed, 60.0, {"alpha": 0.1745},
                            dt=0.02)
        power = np.abs(run["M1"] * run["gamma1_dot"]) + np.abs(run["M2"] * run["gamma2_dot"])
        assert j9 == pytest.approx(float(np.sum((power[1:] + power[:-1]) / 2 * 0.02)),
                                   rel=1e-6)
    assert energy.ratio[0] == pytest.approx(energy.J9[0] / energy.reference_J9[0])
    assert energy.summary()["J9_ratio"] == list(energy.ratio)


def test_nmpc_with_the_lyapunov_cost_beats_its_linear_law_on_the_deck_energy(config):
    """With the Lyapunov terminal cost and no control-power weight, the NMPC minimises
    ∫_0^∞ E_deck dt, and the linear law (its fallback) is one admissible answer, so in the
    linear range (α0 = 0.01 rad, torques far inside the limit) the NMPC's closed loop
    stores less: its ∫E_deck dt over 40 s, from its own states, is below the linear law's
    ∫_0^∞ E_deck dt of e^{At} x0 computed here (measured: 315 against 850 J s/m)."""
    from scipy.linalg import expm

    from ersa.models.linear import closed_loop

    tuned = ersa.load_controller(Path(__file__).parents[1] / "examples" /
                                 "era_tuned_controller.toml")
    model = _nmpc_model(config, terminal_cost="lyapunov", control_power=0.0, horizon=2.0,
                        max_iterations=10, fallback=tuned)
    run = ersa.simulate(model, 43.0, 40.0, {"alpha": 0.01}, dt=0.025)
    assert run.controller["fallbacks"] == 0
    Q = _deck_energy_matrix(config.section, list(model.state_names))
    nmpc = float(np.trapezoid([0.5 * x @ Q @ x for x in run.states], run.time))
    step, x, linear = expm(closed_loop(model, 43.0)[0] * 0.05), run.states[0], []
    for _ in range(6001):
        linear.append(0.5 * x @ Q @ x)
        x = step @ x
    assert nmpc < 0.75 * float(np.trapezoid(linear, dx=0.05))


def test_a_bad_energy_against_file_is_refused_before_the_boundary(tmp_path, monkeypatch,
                                                                   capsys):
    """`ersa boundary --energy-against FILE` reads FILE before any boundary run: a bad
    controller file is one line and exit 2, and the (long) boundary is never started."""
    import ersa.boundary
    from ersa import cli

    def never(*_args, **_kwargs):
        raise AssertionError("the boundary ran before the file was read")
    monkeypatch.setattr(ersa.boundary, "flutter_boundary", never)
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller]\ntype = "nmpc"\nhorizon = 3.0\nsample_time = 0.25\n'
                   'terminal_cost = "riccati"\nmax_input = [1.0]\n')
    for path in (bad, tmp_path / "missing.toml"):
        code = cli.main(["boundary", str(EXAMPLE), "--damper", "era", "--alpha0", "0.1",
                         "--quiet", "--energy-against", str(path)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and str(path) in err[0], err
