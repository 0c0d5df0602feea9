"""Compiled and batched simulation: same numbers as the virtual machine and as scipy's
integrator, fallbacks, bench."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import ersa
from ersa.cli import load_benchmarks, main
from ersa.models.system import clear_model_cache
from ersa.sim import SimulationSettings, simulate, simulate_batch
from ersa.sim import compiled as jit
from ersa.wind import generate_wind

BENCH = load_benchmarks()  # benchmarks/bench.py, outside the package
numpy_era_rhs, numpy_rk4 = BENCH.numpy_era_rhs, BENCH.numpy_rk4


@pytest.fixture(scope="module")
def turbulent(example):
    return ersa.build_model(example, "era"), generate_wind(35.0, 0.2, 60.0, 0.02, seed=3)


def test_compiled_equals_virtual_machine(turbulent):
    model, wind = turbulent
    fast = simulate(model, 35.0, 60.0, {"alpha": 0.01}, wind=wind.samples)
    slow = simulate(model, 35.0, 60.0, {"alpha": 0.01}, wind=wind.samples,
                    settings=SimulationSettings(compiled=False))
    np.testing.assert_allclose(fast.states, slow.states, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(fast.outputs, slow.outputs, rtol=1e-9, atol=1e-9)
    assert fast.output_names == slow.output_names


def test_compiled_rk4_against_scipys_dop853(example):
    """The compiled RK4 against an independent integrator (scipy's DOP853 at rtol 1e-11)
    on the model's right-hand side: the global error is O(dt⁴), measured 8.6e-9 of each
    state's range at dt = 0.02 s (at dt = 0.04 s it is 16x larger and fails the bound)."""
    from scipy.integrate import solve_ivp

    model = ersa.build_model(example, "era")
    x0 = model.initial_state(alpha=0.01)
    run = simulate(model, 35.0, 20.0, x0, dt=0.02)
    sol = solve_ivp(lambda _t, x: np.asarray(model.rhs(x, 0.0, 35.0)).ravel(), (0.0, 20.0),
                    x0, t_eval=run.time, method="DOP853", rtol=1e-11, atol=1e-13)
    error = np.max(np.abs(sol.y.T - run.states) / np.max(np.abs(sol.y), axis=1))
    assert error < 5e-8


def test_fused_outputs_equal_the_output_function(turbulent):
    model, wind = turbulent
    run = simulate(model, 35.0, 20.0, {"alpha": 0.01}, wind=wind.samples)
    w = run["wind"]
    w_rate = np.gradient(w, 0.02)
    direct = np.asarray(model.outputs.map(len(run.time))(run.states.T, w, w_rate, 35.0)).T
    np.testing.assert_allclose(run.outputs, direct, rtol=1e-10, atol=1e-10)


def test_compiled_cvodes_equals_virtual_machine(example):
    model = ersa.build_model(example, "rmd")
    a = simulate(model, 40.0, 20.0, {"alpha": 0.02}, integrator="cvodes")
    b = simulate(model, 40.0, 20.0, {"alpha": 0.02},
                 settings=SimulationSettings(integrator="cvodes", compiled=False))
    np.testing.assert_allclose(a.states, b.states, rtol=1e-7, atol=1e-10)


def test_batch_equals_sequential(turbulent):
    model, wind = turbulent
    speeds = [30.0, 35.0, 50.0, 60.0]
    x0s = [{"alpha": a} for a in (0.01, 0.02, 0.03, 0.2)]
    batch = simulate_batch(model, speeds, 60.0, x0s, winds=[wind.samples] * 4)
    for v, x0, run in zip(speeds, x0s, batch, strict=True):
        alone = simulate(model, v, 60.0, x0, wind=wind.samples)
        assert run.wind_speed == v and run.diverged == alone.diverged
        np.testing.assert_array_equal(run.states, alone.states)
    assert batch[-1].diverged and not batch[0].diverged


def test_no_compiler_falls_back_with_one_warning(turbulent, monkeypatch, capsys):
    model, wind = turbulent
    reference = simulate(model, 35.0, 10.0, {"alpha": 0.01}, wind=wind.samples)
    monkeypatch.setattr(jit, "compiler", lambda: None)
    monkeypatch.setattr(jit, "_WARNED", False)
    fresh = ersa.build_model(ersa.load_config(ersa.example_path()), "era")
    first = simulate(fresh, 35.0, 10.0, {"alpha": 0.01}, wind=wind.samples)
    simulate(fresh, 35.0, 10.0, {"alpha": 0.01}, wind=wind.samples, dt=0.01)
    err = capsys.readouterr().err
    assert err.count("no C compiler found") == 1
    np.testing.assert_allclose(first.states, reference.states, rtol=1e-10, atol=1e-12)


def test_compiled_library_is_cached_by_content(example, tmp_path, monkeypatch):
    monkeypatch.setenv("ERSA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(jit, "_LOADED", {})  # forget what this process has loaded
    clear_model_cache()  # and the models it has built, with their compiled steps
    model = ersa.build_model(example, "memd")
    simulate(model, 30.0, 5.0, {"alpha": 0.01}, dt=0.01)
    built = sorted(p.name for p in (tmp_path / "jit").glob("*.so"))
    assert built
    clear_model_cache()
    other = ersa.build_model(example, "memd")  # a new model object, the same equations
    assert other is not model
    jit._LOADED.clear()
    simulate(other, 30.0, 5.0, {"alpha": 0.01}, dt=0.01)
    assert sorted(p.name for p in (tmp_path / "jit").glob("*.so")) == built


def test_benchmark_baseline_uses_the_same_equations(example):
    model = ersa.build_model(example, "era")
    rhs = numpy_era_rhs(example)
    rng = np.random.default_rng(11)
    for _ in range(50):
        x = rng.normal(0, [0.3, 0.05, 1.5, 1.5, 0.2, 0.03, 1.0, 1.0, 0.05, 0.05])
        w, v = rng.normal(0, 3), rng.uniform(5, 60)
        np.testing.assert_allclose(rhs(x, w, v), np.asarray(model.rhs(x, w, v)).ravel(),
                                   rtol=1e-9, atol=1e-9)
    wind = generate_wind(35.0, 0.2, 10.0, 0.02, seed=2)
    x0 = model.initial_state(alpha=0.01)
    loop = numpy_rk4(rhs, x0, wind.t, wind.u, 35.0)
    run = simulate(model, 35.0, 10.0, x0, wind=wind.samples)
    np.testing.assert_allclose(loop, run.states, rtol=1e-8, atol=1e-10)


@pytest.mark.slow  # about 1-2 min: every benchmark, shortened
def test_bench_quick_reports_every_figure(capsys):
    assert main(["bench", "--quick", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    times, ratios = data["times"], data["ratios"]
    for key in ("ersa_compiled", "ersa_uncompiled", "numpy_rk4", "solve_ivp_rk45",
                "sequential_100", "batched_100", "critical_speed", "rfa_fit", "design_lmi",
                "robustness_500", "tune_design", "span_scenario", "span_field_markov",
                "span_field_cholesky", "aero_model_cold_10_points", "span_buffeting",
                "span_buffeting_bare_and_era"):
        assert math.isfinite(times[key])
    # every ratio is formed from the times reported beside it, in the same run
    for ratio, (slow, fast) in {"scenario_vs_solve_ivp": ("solve_ivp_rk45", "ersa_compiled"),
                                "scenario_vs_numpy_rk4": ("numpy_rk4", "ersa_compiled"),
                                "scenario_vs_uncompiled": ("ersa_uncompiled", "ersa_compiled"),
                                "robustness_vs_critical_speed": ("critical_speed_x500",
                                                                 "robustness_500"),
                                "field_vs_cholesky": ("span_field_cholesky",
                                                      "span_field_markov"),
                                "scenario_vs_buffeting": ("span_scenario",
                                                          "span_buffeting_bare_and_era")
                                }.items():
        assert ratios[ratio] == pytest.approx(times[slow] / times[fast], rel=1e-12)
    # (b)'s speed-up is the median of its rounds' ratios (one round in --quick)
    b = data["batch_100"]
    assert ratios["batch_speedup"] == b[b["default"]]["speedup_median"]
    assert ratios["batch_speedup"] == pytest.approx(times["sequential_100"]
                                                    / times["batched_100"], rel=1e-12)
    # the tuning's outcome is reported as found (its success is tests/test_tune.py's job)
    assert isinstance(data["tune_success"], bool) and data["tune_status"]
    (line,) = [t for t in BENCH.format_report(data).splitlines() if t.startswith("(i)")]
    assert data["tune_status"] in line
    assert ("requirements met" if data["tune_success"] else "FAILED") in line
    assert data["ratios"]["scenario_vs_numpy_rk4"] > 1
    assert data["agreement_max_abs_alpha"] < 1e-8


def test_bench_without_a_source_checkout_says_how_to_run_it(tmp_path, monkeypatch, capsys):
    # as from a non-editable install: no benchmarks/ beside the package nor in the folder
    import ersa.cli as cli

    monkeypatch.setattr(cli, "__file__", str(tmp_path / "site-packages" / "ersa" / "cli.py"))
    monkeypatch.chdir(tmp_path)
    assert main(["bench", "--quick"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.splitlines()) == 1, err
    assert err.startswith("ersa: error: bench runs the benchmarks of a source checkout")
    assert "benchmarks/bench.py" in err and "pip install -e ." in err


def test_hundred_scenarios_batches_equal_the_loop_bit_for_bit(example):
    """(b) of ``ersa bench`` on 4 short scenarios, one round: each way's results equal the
    loop's bit for bit, and with one round each median is that round's loop over batch."""
    model = ersa.build_model(example, "era")
    wind = generate_wind(35.0, 0.2, 2.0, 0.02, seed=3)
    out = BENCH.hundred_scenarios(model, 2.0, model.initial_state(alpha=0.01), wind.samples,
                                  0.02, n=4, rounds=1)
    for way in ("batch_1", "processes", "threads"):
        assert out[way]["identical"] is True
        assert out[way]["speedup_median"] == pytest.approx(out["loop"]["best"]
                                                           / out[way]["best"], rel=1e-12)
        assert out[way]["speedup_range"][0] == out[way]["speedup_range"][1]
    assert out["batch_1"]["parallel_median"] == 1.0
    assert any(line.startswith("(b) 4 scenarios") for line in BENCH.hundred_report(
        {"batch_100": out}))


def test_an_nlp_compiled_in_parts_solves_as_the_virtual_machine(tmp_path, monkeypatch, capsys):
    """compiled_nlpsol builds the NLP's functions as translation units compiled side by
    side and linked into one library (jit._NLP_PARTS): the library holds every function,
    nothing falls back to the virtual machine, and IPOPT on it finds the constrained
    Rosenbrock optimum that the virtual machine's solver finds, and that of the closed
    form: min (1 - x)² + 100 (y - x²)² on x² + y² ≤ 1 lies on the circle, at (0.7864, 0.6177)
    (the stationarity conditions solved by scipy here)."""
    import ctypes

    import casadi as ca
    from scipy.optimize import brentq

    if not jit.jit_enabled():
        pytest.skip("no C compiler")
    monkeypatch.setenv("ERSA_CACHE_DIR", str(tmp_path))
    w = ca.MX.sym("w", 2)
    nlp = {"x": w, "f": (1 - w[0]) ** 2 + 100 * (w[1] - w[0] ** 2) ** 2,
           "g": w[0] ** 2 + w[1] ** 2}
    options = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12}}
    args = {"x0": [0.0, 0.0], "lbg": -np.inf, "ubg": 1.0}
    compiled = jit.compiled_nlpsol("parts_test", "ipopt", nlp, options)(**args)
    virtual = ca.nlpsol("vm", "ipopt", nlp, options)(**args)
    assert "virtual machine" not in capsys.readouterr().err
    (library,) = (tmp_path / "jit").glob("parts_test_*.so")
    handle = ctypes.CDLL(str(library))
    for name in ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l", "nlp_grad"):
        assert hasattr(handle, name), name
    x, y = np.asarray(compiled["x"]).ravel()
    np.testing.assert_allclose([x, y], np.asarray(virtual["x"]).ravel(), atol=1e-9)

    # on the circle x = cos t, y = sin t: d/dt f = 0
    def slope(t):
        c, s = np.cos(t), np.sin(t)
        return 2 * (1 - c) * s + 200 * (s - c * c) * (c + 2 * c * s)
    t = brentq(slope, 0.5, 1.0)
    np.testing.assert_allclose([x, y], [np.cos(t), np.sin(t)], atol=1e-6)


def test_a_unit_that_does_not_compile_fails_the_build_in_one_line(tmp_path):
    """One bad translation unit of several: one SolverError line with the compiler's
    message, no library, and no build folder or compiler process left behind."""
    from ersa.errors import SolverError

    if not jit.jit_enabled():
        pytest.skip("no C compiler")
    library = tmp_path / "two.so"
    with pytest.raises(SolverError) as caught:
        jit._build(("int good(void) { return 1; }\n", "this is not C\n"), library)
    message = str(caught.value)
    assert message.startswith("compiling generated code failed (")
    assert "\n" not in message and "error" in message
    assert not library.exists() and list(tmp_path.iterdir()) == []
    jit._build(("int one(void) { return 1; }\n", "int two(void) { return 2; }\n"), library)
    import ctypes
    handle = ctypes.CDLL(str(library))
    assert (handle.one(), handle.two()) == (1, 2)


def test_a_stopped_compiler_takes_its_children_with_it(tmp_path):
    """A compiler driver's children (cc1, as) outlive a SIGKILL of the driver alone: the
    assembler wrote its object file into the build folder after it was removed, which
    left the folder behind (seen once in CI, the test above). Here the second command's
    child writes a file 0.5 s on; the first command fails 0.2 s in, the second is
    stopped, and 1 s later there is still no file."""
    import time

    from ersa.errors import SolverError

    late = tmp_path / "late.o"
    commands = [["sh", "-c", "sleep 0.2; echo broken >&2; exit 1"],
                ["sh", "-c", f"(sleep 0.5; touch {late}) & wait"]]
    with pytest.raises(SolverError, match="broken"):
        jit._compile(commands, tmp_path)
    time.sleep(1.0)
    assert not late.exists()
