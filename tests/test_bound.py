"""The optimal-control bound (ersa.bound): optimality against feedback laws, the replay
through the compiled simulator, the command.

The default tests use a coarse problem (12 s horizon, 0.5 s intervals, RK4 at 0.025 s:
COARSE, compiled once and shared by the fixture, the dominance checks and the command)
and, for the default "rk8" transcription, a 4 s problem in CasADi's virtual machine
(EXACT: compiling the rk8 NLP's exact Hessian took 101-188 s of a cold default suite);
the Table 1 checks and the issue's figures (60 s, 0.25 s, rk8, as the prototype of
issue 23) are slow.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

import ersa
from ersa import cli
from ersa.bound import BoundSettings, deck_energy, optimal_bound, solve_free_vibration
from ersa.boundary import BoundarySettings, flutter_boundary
from ersa.paper import TABLE1
from ersa.sim.openloop import simulate_inputs

EXAMPLE = ersa.example_path()
TUNED = Path(__file__).parents[1] / "examples" / "era_tuned_controller.toml"
# RK4 (4 stages) where the step's accuracy is not what is checked: its NLP is half the C
# source of rk8's (8 MB against 16 MB), and an interval is 80 stages against rk8's 120
COARSE = BoundSettings(horizon=12.0, interval=0.5, substeps=20, method="rk4", tol=1.0)
# the default transcription (rk8 at 0.025 s) on a problem small enough for the virtual machine
EXACT = BoundSettings(horizon=4.0, interval=0.5, substeps=10, tol=1.0)
# `ersa design examples/great_belt_erection.toml --damper era --no-verify` (docs/design.md,
# "The nonlinear stage"): its gains and its boundary at Table 1's amplitudes, the record of
# that run (inputs of the dominance check below, not expectations)
DESIGN_GAINS = {"K1": (2.088255846819756, -0.0691519830427352, -0.14915939752783042,
                       -1.567417745789808),
                "K2": (-0.9671795623139038, -0.3355799865087904, -1.1726260273517959,
                       -2.196226491297102)}
DESIGN_SPEEDS = [55.59, 54.41, 52.15, 46.45, 43.63]


@pytest.fixture(scope="module")
def config():
    return ersa.load_config(EXAMPLE)


def test_zero_schedule_replays_the_uncontrolled_run(config):
    """Zero inputs held through simulate_inputs are the closed loop without a controller
    (a second path through ersa.simulate, the same RK4 step)."""
    model = ersa.build_model(config, "era")
    free = ersa.build_model(config, "era", controller=None)
    x0 = model.initial_state(alpha=0.05)
    replay = simulate_inputs(model, 40.0, x0, np.zeros((2, 40)), 0.5, 0.0125)
    reference = ersa.simulate(free, 40.0, 20.0, x0, dt=0.0125)
    assert replay.time[-1] == pytest.approx(20.0)
    assert np.allclose(replay.states, reference.states, rtol=1e-9, atol=1e-12)


@pytest.fixture(scope="module")
def at_controller_boundary(config):
    """The coarse optimal problem (COARSE: RK4, compiled once for the module) at 0.1745 rad
    at the paper's gains' boundary speed, with the controller's own peak torque, beside the
    controller's run."""
    alpha0 = 0.1745
    v_c = flutter_boundary(config, "era", [alpha0], BoundarySettings(), workers=1).v_crit[0]
    model = ersa.build_model(config, "era")
    x0 = model.initial_state(alpha=alpha0)
    own = ersa.simulate(model, v_c, COARSE.horizon, x0, dt=COARSE.replay_dt)
    limit = (own.peak("M1"), own.peak("M2"))
    run = solve_free_vibration(model, v_c, x0, limit, COARSE)
    return model, own, run, limit


def test_optimal_final_energy_is_at_most_the_controllers(at_controller_boundary):
    """The controller's torques are admissible (its own peak is the bound), so the optimum
    leaves the deck no more energy than the controller does over the same horizon; and it
    makes the deck decay at the controller's boundary (a bound below it would be a bug)."""
    model, own, run, limit = at_controller_boundary
    e_own = deck_energy(own.states[-1], model.state_names, model.section)
    assert run.solver_status == "Solve_Succeeded"
    assert run.replay_final_energy <= e_own * (1 + 1e-3)
    assert run.replay_final_energy < run.initial_energy
    assert not run.unstable
    assert np.all(np.abs(run.inputs) <= np.array(limit)[:, None] * (1 + 1e-9))


def _numpy_rk4(model, speed, x0, inputs, interval, dt):
    """The held inputs through a plain RK4 written here (one call of the model's open-loop
    right-hand side per stage, numpy between them): neither the optimiser's integrator
    nor the compiled simulator."""
    calm = np.zeros(model.n_wind)

    def f(x, u):
        return np.asarray(model.rhs_open(x, u, calm, speed), dtype=float).ravel()
    x = np.asarray(x0, dtype=float).copy()
    for u in np.asarray(inputs, dtype=float).T:
        for _ in range(int(round(interval / dt))):
            k1 = f(x, u)
            k2 = f(x + dt / 2 * k1, u)
            k3 = f(x + dt / 2 * k2, u)
            k4 = f(x + dt * k3, u)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_eighth_order_step_against_an_adaptive_reference(config):
    """The optimiser's "rk8" step (DOP853's eighth-order weights, ersa.sim.openloop) on the
    example's nonlinear open loop, arms spinning and a torque held, against scipy's adaptive
    DOP853 at rtol 1e-13 (an independent integrator): one 0.25 s interval of 10 steps is
    within 1e-11, RK4's 10 steps are 1e5 times further off, and from 6 to 12 steps rk8's
    error falls by 2⁷–2⁹ (order 8; RK4's by 2³–2⁵)."""
    from scipy.integrate import solve_ivp

    from ersa.sim.openloop import interval_function

    model = ersa.build_model(config, "era")
    x0 = model.initial_state(alpha=0.0873)
    x0[model.index("gamma1_dot")], x0[model.index("gamma2_dot")] = 12.0, -9.0
    x0[model.index("h_dot")] = 0.5
    u = np.array([5000.0, -3000.0])
    calm = np.zeros(model.n_wind)
    exact = solve_ivp(lambda _t, x: np.asarray(model.rhs_open(x, u, calm, 48.0)).ravel(),
                      (0.0, 0.25), x0, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]

    def error(substeps, method):
        after, _ = interval_function(model, 0.25, substeps, method)(x0, u, 48.0, 1.0)
        return np.abs(np.asarray(after).ravel() - exact).max() / np.abs(exact).max()
    assert error(10, "rk8") < 1e-11
    assert error(10, "rk4") > 1e5 * error(10, "rk8")
    assert 2 ** 7 < error(6, "rk8") / error(12, "rk8") < 2 ** 9
    assert 2 ** 3 < error(6, "rk4") / error(12, "rk4") < 2 ** 5
    with pytest.raises(ValueError, match="rk8"):
        interval_function(model, 0.25, 1, "euler")
    with pytest.raises(ersa.InputError, match="method"):
        BoundSettings(method="euler")


def test_optimal_torques_replayed_give_the_same_final_energy(config, monkeypatch):
    """The default transcription end to end (the "rk8" step at 0.025 s, BoundSettings'
    defaults but a 4 s horizon: EXACT) at 0.1745 rad, 44 m/s, in CasADi's virtual machine
    (4 s of CPU, where compiling the rk8 NLP took minutes): the solve converges, the
    optimum removes energy but E(T) stays a sizeable share of E(0) (so that 1 % means
    something), and the optimal torques replayed open loop through the compiled simulator
    (RK4 at ``replay_dt``, what the verdicts use) and through a numpy RK4 written here both
    give the optimiser's final deck energy (its own step on the shooting nodes) within
    1 %."""
    monkeypatch.setenv("ERSA_JIT", "0")
    model = ersa.build_model(config, "era")
    x0 = model.initial_state(alpha=0.1745)
    run = solve_free_vibration(model, 44.0, x0, (12125.0, 12125.0), EXACT)
    assert EXACT.method == "rk8" and EXACT.substeps == BoundSettings().substeps
    assert run.solver_status == "Solve_Succeeded"
    assert 0.05 * run.initial_energy < run.final_energy < run.initial_energy
    assert run.replay_final_energy == pytest.approx(run.final_energy, rel=0.01)
    x_end = _numpy_rk4(model, 44.0, x0, run.inputs, EXACT.interval, EXACT.replay_dt)
    assert deck_energy(x_end, model.state_names, model.section) == pytest.approx(
        run.final_energy, rel=0.01)
    assert run.J9 > 0


def test_replay_check_against_a_numpy_rk4_and_its_convergence(config):
    """ersa.bound.replay_check on a coarse optimum at 0.1745 rad, 44 m/s (E(T) a sizeable
    share of E(0)), against the numpy RK4 written here at the replay's step, half and a
    quarter of it: its figures in units of E_deck(0) are those differences, and RK4's
    fourth order holds (each halving about 16 times closer), so the replay at dt/2 is the
    better one and |E(dt) − E(dt/2)| the replay's own error."""
    from ersa.bound import replay_check

    settings = dataclasses.replace(COARSE, replay_dt=0.0125)  # the NLP is COARSE's
    model = ersa.build_model(config, "era")
    x0 = model.initial_state(alpha=0.1745)
    run = solve_free_vibration(model, 44.0, x0, (12125.0, 12125.0), settings)
    e0, e_opt = run.initial_energy, run.final_energy
    assert e_opt > 0.05 * e0
    energies = [deck_energy(_numpy_rk4(model, 44.0, x0, run.inputs, settings.interval, dt),
                            model.state_names, model.section)
                for dt in (0.0125, 0.00625, 0.003125)]
    first, second = energies[0] - energies[1], energies[1] - energies[2]
    assert 10 < first / second < 24  # 2^4 = 16
    check = replay_check(model, run, settings)
    assert check.step_error == pytest.approx(abs(first) / e0, rel=1e-3)
    assert check.in_e0 == pytest.approx(abs(energies[0] - e_opt) / e0, rel=1e-3, abs=1e-9)
    assert check.relative == pytest.approx(check.in_e0 * e0 / e_opt, rel=1e-12)
    # the optimiser (DOP853's step) against the converged replay, and the check's verdict
    assert abs(e_opt - energies[2]) < 0.01 * e_opt
    assert check.agrees == (abs(energies[0] - e_opt) <= 0.01 * e_opt)


def test_replay_agreement_rule_with_the_rest_floor():
    """The 1 % of issue 23 is taken of max(E_opt(T), REPLAY_FLOOR · E_deck(0)): figures of
    the example (docs/design.md, "The replay check"), worked out by hand."""
    from ersa.bound import REPLAY_FLOOR, replay_agrees

    assert 0.01 * REPLAY_FLOOR <= 0.9 ** 2 / 1e4  # at rest: 1e4 times below the criterion
    e0 = 1.0
    # 0.0349 rad, 56.35 m/s: both at rest, 11.7 % apart but 1.6e-14 of E(0)
    assert replay_agrees(1.41e-13, 1.575e-13, e0)
    # 54.35 m/s: the optimiser 5.9e-12, the replay 9.5e-7 (1e-6 of E(0), within 1e-5)
    assert replay_agrees(5.946e-12, 9.515e-7, e0)
    # a replay 2e-5 of E(0) off an optimum at rest fails, as does one at 1e12
    assert not replay_agrees(1.41e-13, 2e-5, e0)
    assert not replay_agrees(8e-16, 1e12, e0)
    # above the floor it is the plain 1 %: 0.0873 rad, and the former RK4 at 0.0125 s
    assert replay_agrees(0.080817, 0.080827, e0)
    assert not replay_agrees(0.0345, 0.1433, e0)
    assert not replay_agrees(0.5, 0.5051, e0) and replay_agrees(0.5, 0.5049, e0)
    assert not replay_agrees(0.5, math.inf, e0) and not replay_agrees(0.5, math.nan, e0)


@pytest.mark.parametrize("gains", ["paper", "tuned", "design"])
def test_optimum_dominates_the_gains_at_every_table1_amplitude(config, gains):
    """What the bound rests on, at every amplitude of Table 1 (cheap: the bisections are
    the slow test below). At each α0, at the gains' boundary speed (the paper's Table 1
    for its gains; the tuned file's record for the tuned ones; the record of `ersa
    design`'s run for its gains, DESIGN_GAINS) and with the gains' own
    peak torque as the bound, the gains' torques are admissible, so the optimum over the
    same horizon leaves the deck no more energy than the gains do; its torques stay within
    the bound. A bound below a feedback law's boundary would break this first. (COARSE's
    RK4 transcription: the energies compared are both the compiled simulator's at
    ``replay_dt``, so the optimiser's step only decides how good the optimum is.)"""
    from ersa.controllers import GainScheduled
    from ersa.models.system import replace_controller

    damper = config.damper("era")
    speeds = TABLE1["v_crit"]
    if gains == "tuned":
        damper = replace_controller(damper, ersa.load_controller(TUNED), str(TUNED))
        speeds = [54.65, 53.48, 51.29, 45.35, 42.70]  # the file's header
    elif gains == "design":
        damper = replace_controller(damper, GainScheduled(**DESIGN_GAINS))
        speeds = DESIGN_SPEEDS
    model = ersa.build_model(config, damper)
    for alpha0, speed in zip(TABLE1["alpha0"], speeds, strict=True):
        x0 = model.initial_state(alpha=alpha0)
        own = ersa.simulate(model, speed, COARSE.horizon, x0, dt=COARSE.replay_dt)
        limit = (own.peak("M1"), own.peak("M2"))
        run = solve_free_vibration(model, speed, x0, limit, COARSE)
        e_own = deck_energy(own.states[-1], model.state_names, model.section)
        assert run.replay_final_energy <= e_own * (1 + 1e-3), alpha0
        assert np.all(np.abs(run.inputs) <= np.array(limit)[:, None] * (1 + 1e-9))


def test_bound_command_json(config):
    """`ersa bound --json`: the four lists in the order of --alpha0, the bracket and the
    reason; the controller's boundary is Table 1's. COARSE's problem (--method rk4
    --substeps 20, so that its compiled code is shared with the tests above)."""
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = cli.main(["bound", str(EXAMPLE), "--damper", "era", "--alpha0", "0.1745",
                         "--horizon", str(COARSE.horizon), "--interval", str(COARSE.interval),
                         "--substeps", str(COARSE.substeps), "--method", COARSE.method,
                         "--tol", "4", "--quiet",
                         "--json"])
    assert code == 0
    data = json.loads(out.getvalue())
    assert set(data) == {"alpha0", "v_bound", "J9", "v_controller", "bracket", "reason",
                         "replay_mismatch", "replay_mismatch_e0", "replay_step_error",
                         "replay_agrees"}
    assert data["alpha0"] == [0.1745] and len(data["v_bound"]) == 1
    lo, hi = data["bracket"][0]
    assert hi - lo <= 4.0 and lo < data["v_bound"][0] < hi
    assert data["reason"][0].startswith("bracketed to")
    assert data["v_controller"][0] == pytest.approx(42.15, abs=0.1)  # the boundary's Table 1
    # on a 12 s horizon the end-to-start rule is stricter than the boundary's 300 s envelope,
    # so this bound may fall below the controller's (docs/design.md): only its bracket is
    # checked here, 4 m/s around the controller's boundary at the start
    assert abs(data["v_bound"][0] - data["v_controller"][0]) <= 4.0 + 4.0


def test_bad_settings_are_one_line_errors(config):
    with pytest.raises(ersa.InputError, match="whole number"):
        BoundSettings(horizon=3.0, interval=0.7)
    with pytest.raises(ersa.InputError, match="energy_weight"):
        BoundSettings(energy_weight=-1.0)
    with pytest.raises(ersa.InputError, match="inputs"):
        optimal_bound(config, "none", [0.1], COARSE)


def test_a_huge_substeps_is_refused_in_one_line_before_any_build(capsys):
    """240 intervals x 1e9 substeps would be 2.4e11 shooting nodes: refused by
    BoundSettings, and by ``ersa bound --substeps`` as one line naming the option, before
    the controller's boundary runs or the NLP is built."""
    with pytest.raises(ersa.InputError, match="shooting nodes; the limit is 100000"):
        BoundSettings(substeps=10**9)
    assert BoundSettings(substeps=100_000 // 240).substeps == 416  # 99 840 nodes: accepted
    code = cli.main(["bound", str(EXAMPLE), "--damper", "era", "--alpha0", "0.1745",
                     "--substeps", "1000000000"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("ersa: error: ") and "substeps" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["paper", "tuned", "design"])
def test_bound_is_above_feedback_boundaries_at_table1(config, controller):
    """At every Table 1 amplitude the bound (each controller's own peak torque) is at or
    above that controller's boundary: the paper's gains, the tuned gains and what
    ``ersa design`` gives for ERA, with the issue's settings (60 s, 0.25 s) to 0.5 m/s (about
    3 minutes of CPU per amplitude)."""
    from ersa.models.system import replace_controller

    damper = config.damper("era")
    if controller == "tuned":
        damper = replace_controller(damper, ersa.load_controller(TUNED), str(TUNED))
    elif controller == "design":
        from ersa.design import DesignSettings, design_controller

        designed = design_controller(config, "era", DesignSettings(verify=False))
        damper = replace_controller(damper, designed.controller)
    result = optimal_bound(config, damper, TABLE1["alpha0"], BoundSettings(tol=0.5))
    # the optimum must make the deck decay at some speed at or above v_c: the bracket's
    # lower end (the bound itself is above it, or reported as above it beyond v_max)
    failures = [f"alpha0 {a:g} rad: v_c {v_c}, v_bound {v_b}, bracket {b} ({why})"
                for a, v_b, v_c, b, why in zip(result.alpha0, result.v_bound,
                                               result.v_controller, result.bracket,
                                               result.reason, strict=True)
                if v_c is None or b[0] is None or b[0] < v_c]
    assert not failures, "; ".join(failures)


@pytest.mark.slow
def test_issue_figures_with_the_prototypes_settings(config):
    """Issue 23's prototype (60 s, 0.25 s, the paper's peak torque, here to 0.1 m/s): at
    least 47.5 m/s at 0.0873 rad and 43.5 m/s at 0.1745 rad (it found 48.23 and 44.07;
    measured 48.55 and 45.30 with the default DOP853 step, docs/design.md). The verdicts
    are the replay's, so these hold for the compiled simulator's trajectories."""
    result = optimal_bound(config, "era", [0.0873, 0.1745], BoundSettings())
    assert result.v_bound[0] >= 47.5
    assert result.v_bound[1] >= 43.5


@pytest.mark.slow
@pytest.mark.parametrize("controller, alpha0", [("paper", 0.0873), ("paper", 0.1745),
                                                ("tuned", 0.0873)])
def test_replay_of_the_bound_agrees_within_one_percent(config, controller, alpha0):
    """Issue 23: the optimal torques at the bracket's stable end, replayed through the
    compiled simulator, give the optimiser's final energy within 1 % (with the former RK4 at
    0.0125 s, 0.705 of E_deck(0) against 0.289 at 0.0873 rad; the default DOP853 step
    removes the error that the open loop magnifies:
    test_open_loop_sensitivity_far_above_flutter). With the tuned gains at 0.0873 rad the
    first optimum at the stable end (47.85 m/s) was 1.2 % off its replay, 0.0526 against
    0.0533 E_deck(0); re-solved from itself it ends at 7.6e-8 and agrees
    (docs/design.md, "The replay check")."""
    from ersa.models.system import replace_controller

    damper = config.damper("era")
    if controller == "tuned":
        damper = replace_controller(damper, ersa.load_controller(TUNED), str(TUNED))
    result = optimal_bound(config, damper, [alpha0], BoundSettings())
    assert result.replay_agrees[0], result.reason[0]
    assert result.replay_mismatch[0] < 0.01
    assert result.bracket[0][0] >= result.v_controller[0]


@pytest.mark.slow
def test_open_loop_sensitivity_far_above_flutter(config):
    """Why the optimiser's step matters (docs/design.md, "Optimal-control bound"): at
    0.0873 rad, 48.34 m/s, with the paper's gains' own peak torque at their boundary
    (43.40 m/s), the final state of 60 s of open-loop input is extremely sensitive to the
    state along the way. Measured here with finite differences of the compiled simulator
    (RK4 at 0.0015625 s, not the optimiser's integrator nor CasADi's derivatives): a
    perturbation of α̇(0) grows more than 1e6 times in the deck's energy norm
    √(2 E_deck) by T (linearly: twice the perturbation, twice the change), so RK4's error
    at the former 0.0125 s step moves the final energy of the same inputs by more than
    half. With the default "rk8" step the optimiser's final energy is the converged
    replays' within 1 % (replays at 0.003125 and 0.0015625 s within 0.1 % of each other)."""
    model = ersa.build_model(config, "era")
    x0 = model.initial_state(alpha=0.0873)
    peak = ersa.simulate(model, 43.40, 60.0, x0, dt=0.0015625).peak("M1")
    settings = BoundSettings()
    # started from the paper's gains' own run at the optimiser's step, as optimal_bound
    # starts: from rest the optimum cancels almost all of the energy (5e-6 of E_deck(0)),
    # and relative errors of a near-zero energy say nothing
    step = settings.interval / settings.substeps
    own = ersa.simulate(model, 48.34, 60.0, x0, dt=step)
    starts = np.arange(0, settings.n_intervals * settings.substeps, settings.substeps)
    guess = (own.states[:settings.n_intervals * settings.substeps + 1].T,
             np.vstack([own["M1"][starts], own["M2"][starts]]))
    run = solve_free_vibration(model, 48.34, x0, (peak, peak), settings, guess)
    assert run.solver_status == "Solve_Succeeded" and not run.unstable
    assert run.final_energy > 0.05 * run.initial_energy

    def final(x_start, dt):
        replay = simulate_inputs(model, 48.34, x_start, run.inputs, settings.interval, dt)
        return replay.states[-1]

    def energy(x):
        return deck_energy(x, model.state_names, model.section)
    converged = energy(final(x0, 0.0015625))
    assert energy(final(x0, 0.003125)) == pytest.approx(converged, rel=1e-3)
    assert run.final_energy == pytest.approx(converged, rel=0.01)
    assert abs(energy(final(x0, 0.0125)) - converged) > 0.5 * converged
    # the deck's energy norm: √(2 E) of the deck's states alone is linear in them
    deck = [model.index(s) for s in ("h", "alpha", "h_dot", "alpha_dot")]

    def norm(dx):
        picked = np.zeros(model.n_states)
        picked[deck] = dx[deck]
        return np.sqrt(2 * energy(picked))
    rate = model.index("alpha_dot")
    changes = []
    for eps in (1e-12, 2e-12):
        up, down = x0.copy(), x0.copy()
        up[rate] += eps
        down[rate] -= eps
        changes.append((final(up, 0.0015625) - final(down, 0.0015625)) / 2)
    kick = np.zeros(model.n_states)
    kick[rate] = 1e-12
    assert norm(changes[0]) / norm(kick) > 1e6
    assert norm(changes[1]) == pytest.approx(2 * norm(changes[0]), rel=0.05)


@pytest.mark.slow
def test_replay_check_where_the_optimum_brings_the_deck_to_rest(config):
    """0.0349 rad, the paper's gains' peak torque at their boundary (50.35 m/s, last
    session's bisection: an input here), the bisection's chain 50.35 → 54.35 → 56.35 m/s
    (56.35 m/s was its stable end, docs/design.md "The replay check"): the optimum brings
    the deck to rest (E(T) below 1e-6 E_deck(0)), so a relative mismatch compares tiny
    energies. A numpy RK4 written here reproduces the compiled replay at its step, the
    compiled replays converge (each halving of dt at least 8 times closer), the optimiser
    is off them by more than 1 % of E_opt(T) but by far less than 1e-5 E_deck(0), and the
    check agrees in units of E_deck(0)."""
    from ersa.bound import REPLAY_FLOOR, replay_check

    model = ersa.build_model(config, "era")
    x0 = model.initial_state(alpha=0.0349)
    settings = BoundSettings(tol=0.5)
    peak = ersa.simulate(model, 50.3515625, 60.0, x0, dt=settings.replay_dt).peak("M1")
    step = settings.interval / settings.substeps
    nodes = settings.n_intervals * settings.substeps
    own = ersa.simulate(model, 50.3515625, 60.0, x0, dt=step)
    starts = np.arange(0, nodes, settings.substeps)
    guess = (own.states[:nodes + 1].T, np.vstack([own["M1"][starts], own["M2"][starts]]))
    for speed in (50.3515625, 54.3515625, 56.3515625):
        guess = solve_free_vibration(model, speed, x0, (peak, peak), settings, guess)
        assert not guess.unstable
    run, e0 = guess, guess.initial_energy

    def energy(x):
        return deck_energy(x, model.state_names, model.section) / e0
    replays = [energy(simulate_inputs(model, run.speed, x0, run.inputs, settings.interval,
                                      dt).states[-1]) for dt in (0.0015625, 0.00078125,
                                                                 0.000390625)]
    assert replays[0] < 1e-6
    independent = energy(_numpy_rk4(model, run.speed, x0, run.inputs, settings.interval,
                                    0.0015625))
    assert independent == pytest.approx(replays[0], rel=1e-2)
    assert abs(replays[1] - replays[2]) * 8 < abs(replays[0] - replays[1])
    opt = run.final_energy / e0
    assert abs(opt - replays[2]) > 0.01 * opt          # the relative 1 % is not met ...
    assert abs(opt - replays[2]) < 0.01 * REPLAY_FLOOR  # ... and is noise in E_deck(0)
    check = replay_check(model, run, settings)
    assert check.agrees and check.relative > 0.01
    assert check.in_e0 == pytest.approx(abs(opt - replays[0]), rel=1e-9)
    assert check.step_error == pytest.approx(abs(replays[0] - replays[1]), rel=1e-9)


def test_front_plot_draws_on_a_given_axes(tmp_path):
    """plot_energy_front on the caller's Axes: one point per weight with a bound, sorted by
    J9, and the controller's boundary as a line (points without a bound are left out)."""
    from matplotlib.figure import Figure

    from ersa.plots import plot_energy_front

    front = {"alpha0": 0.1745, "energy_weight": [0.0, 0.1, 1.0],
             "v_bound": [44.9, 43.8, None], "J9": [5.1e5, 2.0e5, None],
             "v_controller": 42.15}
    axes = Figure().subplots()
    assert plot_energy_front(front, tmp_path / "f.png", ax=axes) is axes.get_figure()
    x, y = axes.lines[0].get_data()
    assert list(x) == [2.0e5, 5.1e5] and list(y) == [43.8, 44.9]
    assert axes.lines[1].get_ydata()[0] == 42.15
    assert (tmp_path / "f.png").stat().st_size > 0


@pytest.mark.slow
def test_energy_front_command_and_plot(tmp_path):
    """`ersa bound --energy-weight W1 W2 --plot`: one bound per weight, and the front drawn
    (also on a given Axes). A weight trades decay for energy (the minimiser's E(T) cannot
    fall as W rises), so the weighted bound is not above the unweighted one on the same
    bisection grid. On this 4 s horizon either may be below the controller's boundary (the
    end-to-start rule is stricter than the 300 s envelope; docs/design.md)."""
    import contextlib
    import io

    from matplotlib.figure import Figure

    from ersa.plots import plot_energy_front

    out, png = io.StringIO(), tmp_path / "front.png"
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = cli.main(["bound", str(EXAMPLE), "--damper", "era", "--alpha0", "0.1745",
                         "--horizon", "4", "--interval", "0.5", "--tol", "4", "--quiet",
                         "--energy-weight", "0", "1", "--plot", str(png), "--json"])
    assert code == 0
    front = json.loads(out.getvalue())
    assert front["energy_weight"] == [0.0, 1.0] and len(front["v_bound"]) == 2
    assert front["v_bound"][1] <= front["v_bound"][0]
    assert png.stat().st_size > 0
    axes = Figure().subplots()
    assert plot_energy_front(front, ax=axes) is axes.get_figure()
