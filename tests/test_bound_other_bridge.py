"""The optimal-control bound and NMPC on a bridge and dampers that are not the paper's:
examples/other_bridge.toml (Theodorsen's flat plate, B = 26 m) with the user damper of
examples/active_mass_damper.py (AMD, no controller given), MEMD, RMD and ERA.

The expectations are independent of the optimiser: with a vanishing input bound the bound
is the speed where the passive deck's energy falls to 0.81 of its start over the horizon,
found here from the linearised model by the exact exponential (scipy's expm and brentq);
a bracketing rule checked on a known threshold; limits read from the damper's own
description.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

import ersa
from ersa import cli
from ersa.bound import BoundSettings, _bracket_and_bisect, optimal_bound, solve_free_vibration
from ersa.sim.openloop import deck_energy, has_input_power, simulate_inputs

OTHER = Path(__file__).parents[1] / "examples" / "other_bridge.toml"
# a short problem: 6 s of 0.5 s intervals, RK4 at 0.025 s (the verdicts are the compiled
# simulator's replay; rk4's NLP is half the C source of the default rk8's to compile; the
# rk8 transcription is checked end to end in tests/test_bound.py and below)
SHORT = BoundSettings(horizon=6.0, interval=0.5, substeps=20, method="rk4", tol=0.25)


@pytest.fixture(scope="module")
def config():
    return ersa.load_config(OTHER)


def _passive_ratio(model, speed: float, x0: np.ndarray, horizon: float) -> float:
    """√(E_deck(T) / E_deck(0)) of the zero-input deck, linearised at rest, by expm."""
    from ersa.models.linear import open_loop

    A = open_loop(model, speed)[0]
    x = scipy.linalg.expm(A * horizon) @ x0
    return math.sqrt(deck_energy(x, model.state_names, model.section)
                     / deck_energy(x0, model.state_names, model.section))


def test_a_vanishing_input_bound_is_the_passive_decks_energy_criterion(config):
    """With |F| <= 1 mN/m the optimal inputs can do nothing, so the bound is the speed where
    the passive AMD deck's √(E(T)/E(0)) crosses the decay criterion 0.9 over the horizon:
    here by expm of the linearised model (69.34 m/s at 6 s, 68.89 at 12 s; the passive AMD's
    linear flutter speed is 67.77 m/s)."""
    settings = BoundSettings(**{**SHORT.__dict__, "max_input": (1e-3,)})
    result = optimal_bound(config, "amd", [0.0873], settings)
    model = ersa.build_model(config, "amd")
    x0 = model.initial_state(alpha=0.0873)
    speeds = np.arange(40.0, 84.0, 1.0)
    ratios = [_passive_ratio(model, v, x0, settings.horizon) - 0.9 for v in speeds]
    first = next(i for i, r in enumerate(ratios) if r > 0)
    expected = scipy.optimize.brentq(
        lambda v: _passive_ratio(model, v, x0, settings.horizon) - 0.9,
        speeds[first - 1], speeds[first])
    assert result.max_input == ((1e-3,),)
    assert result.v_bound[0] == pytest.approx(expected, abs=settings.tol / 2 + 0.02)


def test_an_uncontrolled_damper_takes_its_stated_limit(config):
    """The AMD has no controller, so its own peak is zero: the bound takes the damper's
    stated force limit (ActiveMassDamper.input_limits, 5 kN/m), not an error; and the
    passive damper being an admissible input history, the bound is at or above its
    free-vibration boundary (67.77 m/s, the passive AMD's flutter speed)."""
    result = optimal_bound(config, "amd", [0.0873], SHORT)
    assert result.max_input == ((5000.0,),)
    assert result.v_controller[0] == pytest.approx(67.77, abs=0.1)
    assert result.v_bound[0] is not None
    assert result.v_bound[0] >= result.v_controller[0]


def _threshold_at(value: float):
    calls: list[float] = []

    def unstable(speed: float) -> bool:
        calls.append(speed)
        return speed > value
    return unstable, calls


@pytest.mark.parametrize(("start", "threshold"), [(19.27, 82.6), (70.0, 2.5), (40.0, 41.3)])
def test_the_bracket_widens_until_the_verdict_changes(start, threshold):
    """On another bridge (or without a controller) the bound may lie far from the
    controller's boundary: the bracket widens past the six 4 m/s steps, both ways, and no
    speed is solved twice."""
    unstable, calls = _threshold_at(threshold)
    found = _bracket_and_bisect(unstable, start, BoundSettings(tol=0.1))
    assert found.bracketed
    assert abs(found.value - threshold) <= 0.05
    assert len(calls) == len(set(calls))


def test_an_unbracketed_bound_says_where_it_stopped():
    unstable, calls = _threshold_at(math.inf)
    found = _bracket_and_bisect(unstable, 30.0, BoundSettings(tol=0.1))
    assert not found.bracketed and found.value is None
    assert "still make the deck decay at 562" in found.reason
    # the first bracket, six 4 m/s steps, six that double: 30 + 4 + 24 + 504 m/s
    assert calls == [30.0, 34.0, 38.0, 42.0, 46.0, 50.0, 54.0, 58.0, 66.0, 82.0, 114.0,
                     178.0, 306.0, 562.0]
    unstable, calls = _threshold_at(-math.inf)
    found = _bracket_and_bisect(unstable, 70.0, BoundSettings(tol=0.1))
    assert not found.bracketed and "down to 1 m/s" in found.reason
    assert calls == [70.0, 66.0, 62.0, 58.0, 54.0, 50.0, 46.0, 38.0, 22.0, 1.0]


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


def test_no_controller_and_no_stated_limit_is_one_line(config):
    """The RMD states no torque limit and has no controller: one line naming --max-input
    and the input's unit, before any boundary run."""
    code, out, err = _run(["bound", str(OTHER), "--damper", "rmd", "--quiet"])
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ersa: error: --max-input")
    assert "rmd" in lines[0] and "N m/m" in lines[0] and "Traceback" not in err


def test_the_memd_has_no_j9_of_held_inputs(config):
    """The MEMD's power needs its slider's velocity, which a held position does not have:
    the replay reports no power (NaN, not the uncontrolled law's zero) and a weight on J9
    is refused in one line."""
    model = ersa.build_model(config, "memd")
    assert not has_input_power(model) and has_input_power(ersa.build_model(config, "amd"))
    x0 = model.initial_state(alpha=0.05)
    replay = simulate_inputs(model, 30.0, x0, np.full((1, 4), 2.0), 0.5, 0.05)
    assert np.all(np.isnan(replay["power"])) and math.isnan(replay.energy())
    code, out, err = _run(["bound", str(OTHER), "--damper", "memd", "--energy-weight",
                           "0.1", "--quiet"])
    assert code == 2 and err.startswith("ersa: error: --energy-weight") and "memd" in err


def test_two_inputs_with_their_own_bounds_and_a_rate_limit(config, monkeypatch):
    """ERA's two motors with different bounds and a rate limit: every optimal torque is
    within its own bound and every jump between intervals within rate · interval. (In
    CasADi's virtual machine: compiling ERA's exact Hessian takes minutes, this small
    problem solves in seconds without.)"""
    monkeypatch.setenv("ERSA_JIT", "0")
    settings = BoundSettings(horizon=4.0, interval=0.5, substeps=10, tol=1.0)
    model = ersa.build_model(config, "era")
    x0 = model.initial_state(alpha=0.0873)
    limit, rate = (3000.0, 1500.0), (2000.0, 4000.0)
    run = solve_free_vibration(model, 50.0, x0, limit, settings, max_rate=rate)
    assert run.solver_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert np.all(np.abs(run.inputs) <= np.array(limit)[:, None] * (1 + 1e-9))
    jumps = np.abs(np.diff(run.inputs, axis=1))
    assert np.all(jumps <= np.array(rate)[:, None] * settings.interval * (1 + 1e-6))
    # the rate limit binds somewhere (else this would check nothing)
    assert np.any(jumps >= 0.99 * np.array(rate)[:, None] * settings.interval)
    # the optimum leaves the deck less energy than no input at all (an admissible history)
    free = simulate_inputs(model, 50.0, x0, np.zeros((2, settings.n_intervals)),
                           settings.interval, settings.replay_dt)
    e_free = deck_energy(free.states[-1], model.state_names, model.section)
    assert run.replay_final_energy < e_free


# ------------------------------------------------------------------ nmpc on another damper
AMD_NMPC = Path(__file__).parents[1] / "examples" / "amd_nmpc_controller.toml"


def _with_nmpc(config, name: str, **changes):
    from ersa.controllers import ModelPredictive
    from ersa.models.system import replace_controller

    damper = config.damper(name)
    c = ModelPredictive(**{"horizon": 1.0, "sample_time": 0.25, "substeps": 2,
                           "max_iterations": 5, **changes})
    return replace_controller(damper, c, "test")


def test_nmpc_limits_come_from_the_damper_and_the_tighter_of_actuator_and_controller(config):
    """The AMD states its force limit (5 kN/m): the NMPC needs no max_input of its own.
    With both an actuator max_input and the controller's, the tighter one per input is the
    hard constraint; the actuator's rate limit becomes the jump per sample."""
    from ersa.actuator import Actuator
    from ersa.sim.nmpc import _limits

    amd = _with_nmpc(config, "amd")
    limit, jump = _limits(ersa.build_model(config, amd), amd.controller)
    assert limit.tolist() == [5000.0] and jump is None
    # ERA's two motors: m_c e_c g each, 145 kg/m x 2 m x g, from the description
    bare = _with_nmpc(config, "era")
    limit, _ = _limits(ersa.build_model(config, bare), bare.controller)
    assert limit == pytest.approx([145.0 * 2.0 * 9.81] * 2, rel=1e-3)
    era = _with_nmpc(config, "era", max_input=(6000.0, 9000.0))
    for own, expected in (((8000.0,), [6000.0, 8000.0]), ((4000.0, 9500.0), [4000.0, 9000.0])):
        actuated = dataclasses.replace(era, actuator=Actuator(max_input=own, max_rate=(2e4,)))
        limit, jump = _limits(ersa.build_model(config, actuated), era.controller)
        assert limit.tolist() == expected
        assert jump == pytest.approx(2e4 * 0.25 / np.array(expected))


def test_nmpc_refuses_a_power_weight_the_damper_cannot_give(config):
    """The MEMD's power needs its slider's velocity: a control_power weight is refused
    naming the key, no weight is fine."""
    from ersa.sim.nmpc import nmpc_controller

    with pytest.raises(ersa.ErsaError, match="control_power"):
        nmpc_controller(ersa.build_model(config, _with_nmpc(config, "memd",
                                                            control_power=1.0)))
    assert nmpc_controller(ersa.build_model(config, _with_nmpc(config, "memd"))) is not None


def test_the_amd_nmpc_example_holds_the_deck_above_the_passive_flutter_speed(config):
    """examples/amd_nmpc_controller.toml at 80 m/s, above the passive AMD's flutter speed
    (67.77 m/s): the passive deck's energy grows over 10 s, the NMPC's falls, with every
    force within the damper's 5 kN/m and the solve times reported."""
    amd = config.damper("amd")
    from ersa.models.system import replace_controller

    nmpc = replace_controller(amd, ersa.load_controller(AMD_NMPC), str(AMD_NMPC))
    model = ersa.build_model(config, nmpc)
    x0 = model.initial_state(alpha=0.0873)
    run = ersa.simulate(model, 80.0, 10.0, x0, dt=0.025)
    passive = ersa.simulate(ersa.build_model(config, amd), 80.0, 10.0, x0, dt=0.025)
    e0 = deck_energy(x0, model.state_names, model.section)

    def final(r):
        return deck_energy(r.states[-1], model.state_names, model.section) / e0
    assert final(passive) > 1.0 > 0.5 > final(run)
    assert np.all(np.abs(run["F"]) <= 5000.0 * (1 + 1e-9))
    figures = run.controller
    assert figures["samples"] == 40 and figures["max_input"] == [5000.0]
    assert figures["median_solve_s"] > 0 and isinstance(figures["real_time"], bool)


def test_a_scenario_reports_the_nmpc_solve_times(config):
    """`ersa scenario --controller nmpc.toml` prints the loop's solve times against the
    sample time (as `simulate` does) and gives them in --json as `controller`."""
    import json

    argv = ["scenario", str(OTHER), "--damper", "amd", "--controller", str(AMD_NMPC), "--v",
            "60", "--tu", "0.05", "--duration", "5"]
    code, out, _ = _run(argv)
    assert code == 0
    last = out.strip().splitlines()[-1]
    assert last.startswith("nmpc: 20 samples") and "against the sample time 250 ms" in last
    code, out, _ = _run(argv + ["--json"])
    figures = json.loads(out)["controller"]
    assert code == 0 and figures["samples"] == 20 and figures["sample_time"] == 0.25
    assert figures["max_input"] == [5000.0]


def test_failed_nmpc_solves_apply_the_clipped_fallback_on_the_amd(config, monkeypatch):
    """Every solve failing, the AMD's loop is its fallback law sampled every 0.25 s,
    clipped to the damper's 5 kN/m and held: here that loop is written out sample by
    sample, the law from the fallback's gain and the measured coordinates in numpy."""
    from ersa.models.system import replace_controller
    from ersa.sim import nmpc

    controller = ersa.load_controller(AMD_NMPC)
    model = ersa.build_model(config, replace_controller(config.damper("amd"), controller,
                                                        str(AMD_NMPC)))
    problem = nmpc.nmpc_controller(model)
    n = problem.solver.nnz_in(0)

    class Failing:
        def __call__(self, **_):
            return {"x": np.full(n, np.nan), "g": np.zeros(problem.lbg.size), "f": np.nan,
                    "lam_x": np.zeros(n), "lam_g": np.zeros(problem.lbg.size)}

        def stats(self):
            return {"return_status": "Infeasible_Problem_Detected"}

    monkeypatch.setitem(nmpc._PROBLEMS, model, dataclasses.replace(
        problem, solver=Failing(), cold_solver=Failing()))
    x0 = model.initial_state(alpha=0.0873)
    run = ersa.simulate(model, 70.0, 5.0, x0, dt=0.025)
    assert run.controller["fallbacks"] == run.controller["samples"] == 20
    gain = np.array(controller.fallback.gain[0])
    index = [model.state_names.index(name) for name in controller.fallback.measurements]
    state, forces = x0, []
    for _ in range(20):
        forces.append(float(np.clip(gain @ state[index], -5000.0, 5000.0)))
        state = simulate_inputs(model, 70.0, state, [[forces[-1]]], 0.25, 0.025).states[-1]
    assert max(abs(f) for f in forces) == pytest.approx(5000.0)  # the clip binds
    assert np.allclose(run["F"][::10][:20], forces, rtol=1e-6, atol=1e-6)
    assert np.allclose(run.states[-1], state, rtol=1e-6, atol=1e-9)
