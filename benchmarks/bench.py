"""Benchmarks of ersa against the baselines a user would otherwise write.

Run from a source checkout, as ``ersa bench [--quick] [--all] [--json]`` or as a script
that keeps the figures::

    python benchmarks/bench.py [results.json]

They live outside the package (speed targets are not part of ersa), so a non-editable
install has no ``ersa bench``.

Every figure is measured in the same run, so ratios are meaningful on a shared, noisy
machine: each contender is timed several times and the best time kept.

(a) one 300 s ERA scenario in turbulent wind (v = 35 m/s, Tu = 20 %, dt = 0.02 s), the
    same wind record and equations for every contender: ersa compiled, ersa in CasADi's
    virtual machine, ``scipy.integrate.solve_ivp`` (RK45, rtol 1e-6) on a plain numpy
    right-hand side with the wind interpolated, and a plain numpy RK4 loop;
(b) 100 scenarios batched (2 processes, 2 threads, 1 worker) against a loop of 100
    compiled runs, 5 rounds (:func:`hundred_scenarios`);
(c) one linear critical-speed computation;
(d) RFA fits with 2 lags (the example's table, and a 7-point one) against as many bare
    numpy least-squares solves, and `ersa flutter --method statespace` on the 7-point
    table with an empty fit cache (wall and CPU time, and against a filled cache);
(e) one LMI synthesis;
(f) start-up: ``ersa flutter`` as a new process on the 7-point table (p-k, and state space
    with the fit cached) and on the example, against a bare ``python -c pass`` and
    ``import numpy, casadi`` (the floor of any ersa command);
(g) p-k in-process on that table, against numpy solving the same number of eigenvalue
    problems of the same size;
(h) one ``lmi`` design of ``ersa design`` (ERA, scheduled, 3 design speeds × 2 vertices, the
    models built beforehand), as a ratio against (e), the ERA preset, in the same run;
(mc) 500 Monte Carlo samples of the ERA's linear critical speed under uncertain derivatives
    (:mod:`ersa.robustness`) against 500 calls of (c), the baseline of a model per sample;
(i) one ``tune`` design (ERA, 3 design speeds × 2 vertices, an H2 bound on σ_α), as a
    multiple of (c) measured in the same run;
(j) with ``all_studies`` (``ersa bench --all``): the ERA nonlinear stage at its defaults,
    as a multiple of one boundary at Table 1's amplitudes measured in the same run;
(s) with ``all_studies``: one optimal-control bound (:mod:`ersa.bound`) at one amplitude,
    full bisection with the issue's settings (:func:`bound_bisection`), in wall and CPU
    time, the compilation of its NLP timed apart;
(t) with ``all_studies``: NMPC steps (:mod:`ersa.sim.nmpc`, examples/era_nmpc_controller.toml)
    at 43 m/s from 0.1745 rad: the median solve time (wall and CPU) against the sample time,
    the fallbacks and the machine;
(k) the scenario of (a) through an actuator with every item (saturation, rate limit, lag,
    delay, sampling, sensor noise; docs/actuators.md) against the ideal one of (a);
(l) ``ersa margins`` of ERA through that actuator (delay and gain margins, critical speed
    against delay);
(m) multimode flutter of a span model with 12 modes and 2 lags (docs/span.md): the model
    built and its critical speed by state space, against a plain numpy eigenvalue sweep of
    the same strip-theory system (N lags × n modes lag states, scipy's brentq);
(o) with ``ersa bench --design``: :func:`run_design_benchmark`, whether ``ersa design
    --target-speed`` finds a gain on 5 decks × 4 dampers wherever a Nelder–Mead baseline
    does (benchmarks/design_bridges.py), and the time per design;
(n) a 600 s scenario of a span model in spanwise turbulence (docs/turbulence.md): the 12
    coupled sine modes of (m) on a 1624 m span, the ERA as one device at 0.4 L over 100 m,
    u and w at 50 stations: the wind synthesis, its projection on the modes, the bare and
    the controlled runs (dt = 0.02 s), models built beforehand. The synthesis's baseline
    is the same field by numpy's Cholesky per frequency.
(o) the same span in the frequency domain (:mod:`ersa.buffeting`): 2000 frequencies, 12
    modes, the loads on the 50 stations of the mode shapes with coherence, u and w, ERA
    (model built, PSDs, RMS, peaks), against 0.5 s; the bare and controlled responses as a
    ratio to the 600 s scenario of (n).
(p) ``ersa flutter examples/fe_bridge.toml`` (12 modes in close pairs, modal masses, a 2-lag
    RFA, the state-space sweep with its tracking and the cached p-k check) as a new process,
    warm (fit and check cached), as a ratio to ``import numpy, casadi`` in the same run;
    the cold run once beside it.
(b2) batched scenarios: the example's 3 dampers × wind records through
    ``ersa.run_scenarios`` sequentially, on 2 threads and on 2 forked processes, with CPU
    times and the way chosen (:func:`scenario_batch`); ``ersa compare``'s table and the
    flutter boundary the same way (:func:`analysis_batches`);
(q) a scenario's time against its duration and the span's stations, fitted exponents,
    numpy baselines beside (:func:`scenario_growth`).
(r) p-k (continuation) and the state space on the sine-mode spans of (m) with 2 to 48
    modes: times, growth exponents and the ratios to numpy's solves and eigvals of the
    same size in the same run (:func:`mode_growth`).
"""

from __future__ import annotations

import dataclasses
import math
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ersa.config import GRAVITY, Config, DerivativeAero
from ersa.numerics import blend_gains
from ersa.rfa.derivatives import FlutterDerivatives

TARGETS = {
    "scenario_vs_solve_ivp": 30.0, "scenario_vs_numpy_rk4": 50.0, "scenario_seconds": 0.020,
    "batch_speedup": 1.8, "critical_speed_seconds": 0.2, "rfa_fit_seconds": 3.0,
    "lmi_seconds": 2.0, "flutter_startup_seconds": 0.5, "pk_seconds": 0.09,
    "design_lmi_seconds": 2.0,
    "robustness_500_seconds": 10.0,
    "tune_seconds": 30.0, "nonlinear_stage_seconds": 180.0,
    "actuated_vs_ideal": 2.0, "margins_seconds": 5.0, "span_scenario_seconds": 2.0,
    "span_buffeting_seconds": 0.5,
    "fe_bridge_flutter_seconds": 1.0,
}
SPAN_STATIONS = 50
"""Turbulence stations of benchmark (n)."""
BUFFETING_FREQUENCIES = 2000
"""Frequencies of benchmark (o)."""


def point_damper(config: Config, name: str = "era", position: float = 0.4,
                 length: float = 100.0) -> Config:
    """``config`` with damper ``name`` as one device at ``position`` × L over ``length`` m
    (benchmark (n))."""
    from ersa.structure import Placement

    placements = dict(config.placements)
    placements[name] = Placement(positions=(position * config.structure.span,), length=length)
    return dataclasses.replace(config, placements=placements)


def span_scenario(config: Config, models: tuple, stations: np.ndarray, duration: float,
                  dt: float = 0.02, wind_speed: float = 35.0, turbulence_intensity: float = 0.05,
                  seed: int = 1) -> tuple:
    """Benchmark (n)'s work: the field of u and w at ``stations``, its modal loads, and
    one run of each of ``models`` (built with ``turbulence="modal"``)."""
    from ersa.models.aero import spanwise_buffeting
    from ersa.sim import SimulationSettings, simulate
    from ersa.wind.field import FieldSettings, generate_field

    field = generate_field(wind_speed, turbulence_intensity, duration, dt, stations, seed,
                           FieldSettings(components=("u", "w")))
    loads = spanwise_buffeting(config.structure, stations, config.static_coefficients,
                               config.air.density, config.section.half_width, wind_speed,
                               field.u, field.w)
    settings = SimulationSettings(dt=dt)
    runs = [simulate(m, wind_speed, duration, {"alpha": 0.01}, wind=(field.t, loads),
                     settings=settings) for m in models]
    return field, loads, runs

BENCH_ACTUATOR = {"max_input": (3000.0,), "max_rate": (20000.0,), "time_constant": 0.02,
                  "delay": 0.04, "sample_time": 0.04,
                  "sensor_noise": (("alpha", 1e-5), ("alpha_dot", 1e-5))}
"""The actuator of benchmarks (k) and (l)."""


def bound_bisection(config, quick: bool = False) -> tuple[dict, dict]:
    """(s): one optimal-control bound of the paper's gains at 0.1745 rad, full bisection, with
    the issue's settings (60 s horizon, 0.25 s intervals; 8 s with ``quick``) and the default
    tolerance. The NLP is built and compiled first (or read from the compiled-code cache)
    and timed apart, as ``bound_compile``; the bisection is timed in wall and CPU time.

    Returns
    -------
    (times, results)
        times ``bound_compile``, ``bound_one_amplitude`` [s wall], ``bound_one_amplitude_cpu``
        [s] and ``bound_per_problem`` [s wall]; results ``alpha0``, ``horizon``, ``tol``,
        ``v_bound``, ``v_controller`` and ``problems``.
    """
    from ersa.bound import BoundSettings, bound_solver, optimal_bound
    from ersa.flutter.aeromodel import build_model

    settings = BoundSettings(horizon=8.0 if quick else 60.0)
    start = time.perf_counter()
    bound_solver(build_model(config, config.resolve_damper("era")), settings, False)
    compile_s = time.perf_counter() - start
    start, cpu = time.perf_counter(), time.process_time()
    bound = optimal_bound(config, "era", [0.1745], settings)
    wall = time.perf_counter() - start
    times = {"bound_compile": compile_s, "bound_one_amplitude": wall,
             "bound_one_amplitude_cpu": time.process_time() - cpu,
             "bound_per_problem": wall / max(1, bound.evaluations[0])}
    return times, {"alpha0": 0.1745, "horizon": settings.horizon, "tol": settings.tol,
                   "v_bound": bound.v_bound[0], "v_controller": bound.v_controller[0],
                   "problems": bound.evaluations[0]}


def hundred_scenarios(model, duration: float, x0, wind, dt: float, n: int = 100,
                      rounds: int = 5) -> dict:
    """(b): ``n`` scenarios of ``duration`` [s] (speeds 30–38 m/s, one wind record) as a
    loop of :func:`ersa.simulate` calls (the sequential baseline: what a script does), as
    one :func:`ersa.sim.simulate_batch` on one worker (the batch's own overhead, no
    parallelism) and on 2 workers each way (processes, threads), back to back ``rounds``
    times. Per contender the best wall time and per way the median over the rounds of
    each round's loop (and one-worker batch) over it, with the range, and whether its
    results equal the loop's bit for bit. The machine's noise moves single rounds by
    ±20 %, so the median is the figure (a round's ratio above 2 is that noise, or the
    loop's per-call set-up, which a batch pays once)."""
    from ersa.sim import SimulationSettings, simulate, simulate_batch

    speeds = np.linspace(30.0, 38.0, n)
    winds = [wind] * n
    one = SimulationSettings(dt=dt, threads=1)
    contenders = {"batch_1": one, "processes": SimulationSettings(dt=dt, parallel="processes"),
                  "threads": SimulationSettings(dt=dt, parallel="threads")}
    simulate_batch(model, speeds[:2], duration, [x0] * 2, winds=winds[:2], settings=one)
    walls: dict[str, list[float]] = {name: [] for name in ("loop", *contenders)}
    identical = dict.fromkeys(contenders, True)
    for _ in range(rounds):
        start = time.perf_counter()
        reference = [simulate(model, v, duration, x0, wind=wind, settings=one)
                     for v in speeds]
        walls["loop"].append(time.perf_counter() - start)
        for name, settings in contenders.items():
            start = time.perf_counter()
            runs = simulate_batch(model, speeds, duration, [x0] * n, winds=winds,
                                  settings=settings)
            walls[name].append(time.perf_counter() - start)
            identical[name] = identical[name] and all(
                np.array_equal(a.states, b.states) for a, b in zip(runs, reference,
                                                                   strict=True))
            del runs
        del reference
    out: dict = {"scenarios": n, "rounds": rounds,
                 "default": SimulationSettings().resolved_parallel,
                 "loop": {"best": min(walls["loop"])}}
    for name in contenders:
        against = {base: np.asarray(walls[base]) / np.asarray(walls[name])
                   for base in ("loop", "batch_1")}
        out[name] = {"best": min(walls[name]), "identical": identical[name],
                     "speedup_median": float(np.median(against["loop"])),
                     "speedup_range": (float(against["loop"].min()),
                                       float(against["loop"].max())),
                     "parallel_median": float(np.median(against["batch_1"]))}
    return out


def best_time(fn: Callable[[], object], repeats: int = 3) -> float:
    """The best wall time of ``repeats`` calls [s]."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def best_cpu_time(fn: Callable[[], object], repeats: int = 3) -> float:
    """The best CPU time (all threads of the process) of ``repeats`` calls [s]: on a shared
    machine the wall time measures the load as much as the code."""
    times = []
    for _ in range(repeats):
        start = time.process_time()
        fn()
        times.append(time.process_time() - start)
    return min(times)


def numpy_era_rhs(config: Config) -> Callable[[np.ndarray, float, float], np.ndarray]:
    """The ERA closed loop with RFA and buffeting written out by hand in numpy: the
    baseline's right-hand side f(x, w, v), Eqs. (8)–(12), (19)–(21).

    State x = (h, α, γ1, γ2, ḣ, α̇, γ̇1, γ̇2, ae1, ae2), as in ersa's model.
    """
    s, era, rfa, st = config.section, config.dampers["era"], config.aero, \
        config.static_coefficients
    rho, b = config.air.density, s.half_width
    mc, e, bc = era.mass, era.arm_length, era.eccentricity
    norm = era.normalisation(s)
    K1, K2 = np.array(era.controller.K1), np.array(era.controller.K2)
    S = np.diag([1 / b, 1.0])
    added = math.pi * rho * b**4 * S @ rfa.A2 @ S
    A0, A1, D, E, R = rfa.A0, rfa.A1, rfa.D, rfa.E, rfa.lags
    Jc = era.arm_inertia + mc * e**2
    mce, mceb, weight = mc * e, mc * e * bc, mc * e * GRAVITY

    def rhs(x: np.ndarray, w: float, v: float) -> np.ndarray:
        h, a, g1, g2, hd, ad, g1d, g2d = x[:8]
        lag = x[8:]
        torques = []
        for g, gd in ((g1, g1d), (g2, g2d)):  # Eq. (12)
            z = np.array([norm.beta_c * a, norm.beta_c * norm.tau * ad, g, norm.tau * gd])
            gain = blend_gains(K1, K2, math.cos(g))
            torques.append(norm.torque_scale * gain @ z)
        M1, M2 = torques
        xs, xs_dot = np.array([h / b, a]), np.array([hd / b, ad])
        aero = math.pi * rho * b**2 * S @ (v**2 * A0 @ xs + v * b * A1 @ xs_dot
                                           + v**2 * D @ lag)
        pre = math.pi * rho * v * b**2 * w
        buffet = np.array([-2 * pre / b * (st.lift + st.lift_slope * a) / math.pi,
                           4 * pre * (st.moment + st.moment_slope * a) / math.pi])
        c1, c2, d1, d2 = math.cos(g1), math.cos(g2), math.cos(g1 - a), math.cos(g2 - a)
        mass = np.array([
            [s.mass + 2 * mc - added[0, 0], -added[0, 1], -mce * c1, mce * c2],
            [-added[1, 0], s.inertia + 2 * mc * bc**2 - added[1, 1], mceb * d1, mceb * d2],
            [-mce * c1, mceb * d1, Jc, 0.0],
            [mce * c2, mceb * d2, 0.0, Jc]])
        force = np.array([
            aero[0] + buffet[0] - s.damping_vertical * hd - s.stiffness_vertical * h
            + mce * (-g1d**2 * math.sin(g1) + g2d**2 * math.sin(g2)),
            aero[1] + buffet[1] - (M1 + M2) - s.damping_torsional * ad
            - s.stiffness_torsional * a
            + mceb * (g1d**2 * math.sin(g1 - a) + g2d**2 * math.sin(g2 - a))
            - weight * (c1 - c2),
            M1 - mceb * ad**2 * math.sin(g1 - a),
            M2 - mceb * ad**2 * math.sin(g2 - a)])
        accelerations = np.linalg.solve(mass, force)
        lag_rate = -(v / b) * R * lag + E @ xs_dot
        return np.concatenate([x[4:8], accelerations, lag_rate])
    return rhs


def numpy_rk4(rhs, x0: np.ndarray, t: np.ndarray, u: np.ndarray, v: float) -> np.ndarray:
    """The classic RK4 loop at the record's step, v(t) at half steps interpolated.

    Parameters
    ----------
    rhs : callable
        ``rhs(x, w, v) -> xdot``.
    x0 : numpy.ndarray
        Initial state.
    t, u : numpy.ndarray
        Record times [s] and fluctuation [m/s].
    v : float
        Mean wind speed [m/s].
    """
    dt = t[1] - t[0]
    x = np.array(x0, dtype=float)
    out = np.empty((t.size, x.size))
    out[0] = x
    for k in range(t.size - 1):
        w0, w2 = u[k], u[k + 1]
        w1 = 0.5 * (w0 + w2)
        k1 = rhs(x, w0, v)
        k2 = rhs(x + dt / 2 * k1, w1, v)
        k3 = rhs(x + dt / 2 * k2, w1, v)
        k4 = rhs(x + dt * k3, w2, v)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k + 1] = x
    return out


def run_benchmarks(quick: bool = False, progress: Callable[[str], None] | None = None,
                   all_studies: bool = False) -> dict:
    """Measure (a)–(i), (k)–(n) and (mc), and (j), (s) with ``all_studies``; ``quick``
    shortens the runs for smoke tests."""
    import dataclasses

    from scipy.integrate import solve_ivp

    import ersa
    from ersa.flutter import critical_speed
    from ersa.rfa import read_derivatives
    from ersa.sim import SimulationSettings, simulate
    from ersa.sim.compiled import jit_enabled
    from ersa.wind import generate_wind

    say = progress or (lambda _text: None)
    repeats = 1 if quick else 3
    config = ersa.load_config(ersa.example_path())
    model = ersa.build_model(config, "era")
    duration = 30.0 if quick else 300.0
    v, dt = 35.0, 0.02
    wind = generate_wind(v, 0.2, duration, dt, seed=1)
    x0 = model.initial_state(alpha=0.0)
    compiled = SimulationSettings(dt=dt)
    vm = dataclasses.replace(compiled, compiled=False)
    results: dict = {"machine": {"platform": platform.platform(),
                                 "processor": platform.processor() or platform.machine(),
                                 "python": platform.python_version(),
                                 "jit": jit_enabled()},
                     "duration_s": duration, "times": {}, "ratios": {}}
    times, ratios = results["times"], results["ratios"]

    say("(a) compiling and timing one scenario")
    start = time.perf_counter()
    reference = simulate(model, v, duration, x0, wind=wind.samples, settings=compiled)
    times["first_call_with_compile"] = time.perf_counter() - start
    times["ersa_compiled"] = best_time(
        lambda: simulate(model, v, duration, x0, wind=wind.samples, settings=compiled),
        repeats + 2)
    times["ersa_uncompiled"] = best_time(
        lambda: simulate(model, v, duration, x0, wind=wind.samples, settings=vm), repeats)
    rhs = numpy_era_rhs(config)
    say("(a) numpy RK4 loop")
    times["numpy_rk4"] = best_time(lambda: numpy_rk4(rhs, x0, wind.t, wind.u, v), 1)
    say("(a) scipy solve_ivp RK45")

    def ivp():
        return solve_ivp(lambda t, x: rhs(x, float(np.interp(t, wind.t, wind.u)), v),
                         (0.0, duration), x0, method="RK45", rtol=1e-6, t_eval=wind.t)
    times["solve_ivp_rk45"] = best_time(ivp, 1)
    baseline = numpy_rk4(rhs, x0, wind.t, wind.u, v)
    results["agreement_max_abs_alpha"] = float(np.max(np.abs(baseline[:, 1]
                                                             - reference["alpha"])))
    ratios["scenario_vs_solve_ivp"] = times["solve_ivp_rk45"] / times["ersa_compiled"]
    ratios["scenario_vs_numpy_rk4"] = times["numpy_rk4"] / times["ersa_compiled"]
    ratios["scenario_vs_uncompiled"] = times["ersa_uncompiled"] / times["ersa_compiled"]

    say("(b) 100 scenarios: batched against sequential")
    results["batch_100"] = hundred_scenarios(model, duration, x0, wind.samples, dt,
                                             20 if quick else 100, 1 if quick else 5)
    b = results["batch_100"]
    times["sequential_100"] = b["loop"]["best"]
    times["batched_100"] = b[b["default"]]["best"]
    ratios["batch_speedup"] = b[b["default"]]["speedup_median"]

    say("(c) linear critical speed")
    times["critical_speed"] = best_time(lambda: critical_speed(model), repeats + 2)
    say("(d) RFA fits with 2 lags, and a cold-cache flutter run on a 7-point table")
    _fit_benchmarks(config, read_derivatives(ersa.example_path("great_belt_derivatives.csv")),
                    results, repeats, subprocesses=not quick)
    say("(d) the cold checked aerodynamic model (ersa.aero_model) of a 10-point table")
    times.update(aero_model_times())
    say("(e) LMI synthesis")
    try:
        from ersa.lmi import design_gains

        times["lmi_synthesis"] = best_time(lambda: design_gains(config, "era"), repeats)
    except ImportError:
        times["lmi_synthesis"] = None
    say("(f) start-up of ersa flutter")
    times.update(startup_times(1 if quick else 5))
    ratios["flutter_pk_vs_python"] = times["flutter_pk_csv"] / times["python_pass"]
    ratios["flutter_statespace_vs_python"] = (times["flutter_statespace_csv"]
                                              / times["python_pass"])
    ratios["flutter_pk_vs_numpy_casadi"] = times["flutter_pk_csv"] / times["numpy_casadi"]
    ratios["flutter_era_vs_numpy_casadi"] = (times["flutter_example_era_median"]
                                             / times["numpy_casadi_runs_median"])
    say("(g) p-k in-process")
    times.update(pk_times(repeats + 2))
    ratios["pk_vs_numpy_eig"] = times["pk_full_in_process"] / times["numpy_eig_same_problems"]
    ratios["pk_full_vs_continuation"] = times["pk_full_in_process"] / times["pk_in_process"]
    say("(h) lmi design, ERA over 3 speeds x 2 vertices")
    from ersa.design import DesignSettings, design_models, lmi_design, requirements

    era = config.damper("era")
    design_set = design_models(config, era, speeds=[25.0, 37.0, 49.0])
    req = requirements(DesignSettings(), era, config.section)
    times["design_lmi"] = best_time(lambda: lmi_design(design_set, req, scheduled=True),
                                    repeats)
    if times["lmi_synthesis"]:
        ratios["design_lmi_vs_preset"] = times["design_lmi"] / times["lmi_synthesis"]
    say("(mc) Monte Carlo over uncertain derivatives")
    from ersa.robustness import RobustnessSettings, draw_coefficients, prepare, run_samples

    n_mc, workers = (50, 1) if quick else (500, 2)  # the target is set for two cores
    mc = RobustnessSettings(samples=n_mc, v_range=(1.0, 100.0))
    start = time.perf_counter()
    problem = prepare(config, "era", mc)
    times["robustness_prepare"] = time.perf_counter() - start
    draws = draw_coefficients(mc)
    times["robustness_samples"] = best_time(
        lambda: run_samples(problem, draws, workers=workers), 1)
    # per 500 samples (prepared once), against 500 critical_speed calls, a model given
    times["robustness_500"] = times["robustness_prepare"] + \
        times["robustness_samples"] * 500 / n_mc
    times["critical_speed_x500"] = 500 * times["critical_speed"]
    ratios["robustness_vs_critical_speed"] = times["critical_speed_x500"] / \
        times["robustness_500"]
    say("(i) tune design: ERA, 3 design speeds, H2 bound")
    from ersa.design import design_models
    from ersa.design.tune import TuneSettings, structure, tune_controller

    def tune() -> object:
        # the same problem in --quick: a lone design speed of 48 m/s, tried there before,
        # ends IPOPT at its iteration limit and succeeds or not by the restart's luck
        models = design_models(config, "era", speeds=[35.0, 42.0, 48.0])
        return tune_controller(models, TuneSettings(min_damping=0.03, max_alpha_rms=0.02),
                               structure(config.dampers["era"], config.section))
    start = time.perf_counter()
    tuned = tune()
    times["tune_design"] = time.perf_counter() - start
    # reported as found: a failed tuning is a finding of the run, not a benchmark error
    results["tune_success"] = bool(tuned.success)
    results["tune_status"] = str(tuned.status)
    results["tune_min_damping"] = float(min(tuned.min_damping))
    ratios["tune_vs_critical_speed"] = times["tune_design"] / times["critical_speed"]
    if all_studies:
        say("(j) ERA nonlinear stage (about 2-3 minutes)")
        from ersa.boundary import flutter_boundary
        from ersa.design.nonlinear import NonlinearSettings, nonlinear_stage

        stage_settings = NonlinearSettings()
        times["boundary_table1"] = best_time(lambda: flutter_boundary(
            config, "era", stage_settings.alpha0, stage_settings.boundary, workers=2), 1)
        start = time.perf_counter()
        stage = nonlinear_stage(config, "era", stage_settings, workers=2)
        times["nonlinear_stage"] = time.perf_counter() - start
        results["nonlinear_stage"] = {"ratios": list(stage.ratios),
                                      "energy_ratio": stage.energy_ratio,
                                      "evaluations": stage.evaluations}
        ratios["stage_vs_boundary"] = times["nonlinear_stage"] / times["boundary_table1"]
        say("(s) optimal-control bound at one amplitude, full bisection (a few minutes)")
        bound_times, results["bound"] = bound_bisection(config, quick)
        times.update(bound_times)
        say("(t) NMPC steps of the example's ERA (examples/era_nmpc_controller.toml)")
        from ersa.models.system import replace_controller

        nmpc = replace_controller(config.damper("era"), ersa.load_controller(
            Path(__file__).parents[1] / "examples" / "era_nmpc_controller.toml"))
        model = ersa.build_model(config, nmpc)
        start = time.perf_counter()
        run = ersa.simulate(model, 43.0, 1.0 if quick else 2.0, {"alpha": 0.1745})
        times["nmpc_run"] = time.perf_counter() - start
        results["nmpc"] = dict(run.controller)
    say("(k) the scenario through an actuator")
    from ersa.actuator import Actuator
    from ersa.margins import MarginSettings, compute_margins

    actuated_era = dataclasses.replace(config.dampers["era"],
                                       actuator=Actuator(**BENCH_ACTUATOR))
    actuated = ersa.build_model(config, actuated_era)
    simulate(actuated, v, duration, x0, wind=wind.samples, settings=compiled)  # compile
    times["actuated_scenario"] = best_time(
        lambda: simulate(actuated, v, duration, x0, wind=wind.samples, settings=compiled),
        repeats + 2)
    ratios["actuated_vs_ideal"] = times["actuated_scenario"] / times["ersa_compiled"]
    say("(l) ersa margins")
    times["margins"] = best_time(
        lambda: compute_margins(ersa.build_model(config, actuated_era), MarginSettings()),
        repeats)
    say("(m) multimode flutter, 12 modes and 2 lags")
    _multimode_benchmarks(results, repeats)
    say("(p) ersa flutter on the full bridge, warm")
    times.update(fe_bridge_times(1 if quick else 3))
    ratios["fe_bridge_vs_numpy_casadi"] = (times["fe_bridge_flutter_warm"]
                                           / times["fe_bridge_numpy_casadi"])
    ratios["fe_bridge_vs_numpy_casadi_cpu"] = (times["fe_bridge_flutter_warm_cpu"]
                                               / times["fe_bridge_numpy_casadi_cpu"])
    span_benchmarks(results, quick, repeats, say)
    say("(b2) batched scenarios; (q) scenario time against stations and duration")
    scenario_benchmarks(config, results, quick, repeats)
    results["targets"] = {
        "scenario_vs_solve_ivp": ratios["scenario_vs_solve_ivp"] >= 30,
        "scenario_vs_numpy_rk4": ratios["scenario_vs_numpy_rk4"] >= 50,
        "scenario_under_20ms": times["ersa_compiled"] < 0.020,
        "batch_speedup_1.8x": ratios["batch_speedup"] >= 1.8,
        "critical_speed_under_0.2s": times["critical_speed"] < 0.2,
        "rfa_fit_under_3s": times["rfa_fit"] < 3.0,
        "aero_model_cold_10_points_cpu_under_3s": times["aero_model_cold_10_points_cpu"] < 3.0,
        "cold_flutter_7_points_cpu_under_3s": None if times["flutter_cold_7_points_cpu"] is None
        else times["flutter_cold_7_points_cpu"] < 3.0,
        "lmi_under_2s": None if times["lmi_synthesis"] is None else
        times["lmi_synthesis"] < 2.0,
        "flutter_csv_under_0.5s": max(times["flutter_pk_csv"],
                                      times["flutter_statespace_csv"]) < 0.5,
        "flutter_era_median_under_0.5s": times["flutter_example_era_median"] < 0.5,
        "pk_under_0.09s": times["pk_in_process"] < 0.09,
        "design_lmi_under_2s": times["design_lmi"] < 2.0,
        "robustness_500_under_10s": times["robustness_500"] < 10.0,
        "tune_under_30s": times["tune_design"] < 30.0 and results["tune_success"],
        "nonlinear_stage_under_3min": times["nonlinear_stage"] < 180.0 if all_studies
        else None,
        "actuated_within_2x": ratios["actuated_vs_ideal"] <= 2.0,
        "margins_under_5s": times["margins"] < 5.0,
        "multimode_flutter_12_modes_under_0.5s": times["multimode_flutter_12"] < 0.5,
        "span_scenario_under_2s": times["span_scenario"] < 2.0,
        "span_buffeting_under_0.5s": times["span_buffeting"] < 0.5,
        "span_buffeting_cpu_under_0.5s": times["span_buffeting_cpu"] < 0.5,
        "scenario_batch_speedup_1.8x": ratios["scenario_batch_speedup"] >= 1.8,
    }
    say("(r) p-k and state space against the number of modes")
    results["mode_growth"] = mode_growth(MODE_COUNTS_QUICK if quick else MODE_COUNTS)
    growth = results["mode_growth"]
    results["targets"].update({
        "pk_48_modes_under_5s": growth["pk_seconds"]["48"] < 5.0
        if "48" in growth["pk_seconds"] else None,
        "pk_24_modes_under_1.5s": growth["pk_seconds"]["24"] < 1.5
        if "24" in growth["pk_seconds"] else None,
        "statespace_within_1.5x_numpy": max(
            figures["statespace_vs_numpy"] for setting in growth["threads"].values()
            for n, figures in setting.items() if int(n) >= 12) <= 1.5 if not quick else None})
    return results


MODE_COUNTS = (2, 4, 8, 12, 24, 48)
"""Modes of the sine-mode spans of benchmark (r)."""
MODE_COUNTS_QUICK = (2, 4, 8)


def span_benchmarks(results: dict, quick: bool, repeats: int,
                    say: Callable[[str], None] = lambda _text: None) -> None:
    """(n) the span scenario in spanwise turbulence and (o) the same span in the frequency
    domain, measured in the same run (wall and CPU time), into ``results``."""
    times, ratios = results["times"], results["ratios"]
    say("(n) span scenario in spanwise turbulence")
    import tempfile

    import ersa

    with tempfile.TemporaryDirectory() as tmp:  # quick: a smoke test of 4 modes
        span = point_damper(span_benchmark_config(tmp, 4 if quick else 12))
    models = tuple(ersa.build_model(span, d, turbulence="modal") for d in (None, "era"))
    span_duration = 60.0 if quick else 600.0
    stations = np.linspace(0.0, span.structure.span, SPAN_STATIONS)
    span_scenario(span, models, stations, span_duration)  # compiles
    times["span_scenario"] = best_time(
        lambda: span_scenario(span, models, stations, span_duration), repeats)
    from ersa.wind.field import FieldSettings, generate_field

    def field(method: str):
        return generate_field(35.0, 0.05, span_duration, 0.02, stations, 1,
                              FieldSettings(components=("u", "w"), method=method))
    times["span_field_markov"] = best_time(lambda: field("markov"), repeats)
    times["span_field_cholesky"] = best_time(lambda: field("cholesky"), repeats)
    ratios["field_vs_cholesky"] = times["span_field_cholesky"] / times["span_field_markov"]
    say("(o) frequency-domain buffeting of the span")
    from ersa.buffeting import buffeting_response

    with tempfile.TemporaryDirectory() as tmp:  # the mode shapes on 50 stations
        fd_span = point_damper(span_benchmark_config(tmp, 4 if quick else 12, SPAN_STATIONS))
    fd_grid = np.geomspace(1e-3, 1.0, BUFFETING_FREQUENCIES)
    fd_settings = FieldSettings(components=("u", "w"))

    def frequency_domain(damper):
        return buffeting_response(fd_span, damper, 35.0, 0.05, settings=fd_settings,
                                  frequencies=fd_grid, duration=span_duration)
    from ersa.models.system import clear_model_cache

    def cold():  # the structural model built too (the model cache emptied first)
        clear_model_cache()
        return frequency_domain("era")
    frequency_domain("era")  # imports
    times["span_buffeting_cold_cpu"] = best_cpu_time(cold, repeats)
    frequency_domain("era")  # the model cached again
    times["span_buffeting"] = best_time(lambda: frequency_domain("era"), repeats)
    times["span_buffeting_cpu"] = best_cpu_time(lambda: frequency_domain("era"), repeats)
    # bare and controlled, as the scenario of (n) runs both
    times["span_buffeting_bare_and_era"] = best_time(
        lambda: [frequency_domain(d) for d in (None, "era")], repeats)
    times["span_buffeting_bare_and_era_cpu"] = best_cpu_time(
        lambda: [frequency_domain(d) for d in (None, "era")], repeats)
    times["span_scenario_cpu"] = best_cpu_time(
        lambda: span_scenario(span, models, stations, span_duration), repeats)
    ratios["scenario_vs_buffeting"] = times["span_scenario"] / \
        times["span_buffeting_bare_and_era"]
    ratios["scenario_vs_buffeting_cpu"] = times["span_scenario_cpu"] / \
        times["span_buffeting_bare_and_era_cpu"]
    results["span_duration_s"] = span_duration
    results["span_modes"] = span.structure.n_modes


def span_report(results: dict) -> list[str]:
    """The lines of (n) and (o) (:func:`span_benchmarks`)."""
    t, r = results["times"], results["ratios"]
    lines: list[str] = []
    if "span_scenario" in t:
        lines += [f"(n) {results['span_duration_s']:g} s span scenario, "
                  f"{results['span_modes']} modes, ERA, "
                  f"{SPAN_STATIONS} stations of u and w:",
                  f"    wind + loads + 2 runs     {t['span_scenario']:8.2f} s  (target < 2)",
                  f"    field (closed-form factor) {1e3 * t['span_field_markov']:7.1f} ms, "
                  f"numpy Cholesky {1e3 * t['span_field_cholesky']:.1f} ms: "
                  f"{r['field_vs_cholesky']:.1f}x"]
    if "span_buffeting" in t:
        lines += [f"(o) frequency-domain buffeting, {BUFFETING_FREQUENCIES} frequencies, "
                  f"{results['span_modes']} modes, {SPAN_STATIONS} stations, u and w, ERA:",
                  f"    one response {t['span_buffeting']:.3f} s wall, "
                  f"{t['span_buffeting_cpu']:.3f} s CPU (target < 0.5); with the model "
                  f"built {t['span_buffeting_cold_cpu']:.3f} s CPU",
                  f"    the scenario of (n) takes {r['scenario_vs_buffeting']:.1f}x the bare + "
                  f"ERA responses in wall time ({t['span_buffeting_bare_and_era']:.3f} s), "
                  f"{r['scenario_vs_buffeting_cpu']:.1f}x in CPU time "
                  f"({t['span_scenario_cpu']:.2f} s against "
                  f"{t['span_buffeting_bare_and_era_cpu']:.3f} s)"]
    return lines


def growth_exponent(counts, seconds, smallest: float = 0) -> float | None:
    """The exponent a of t ∝ N^a, least squares in log-log over the sizes ≥ ``smallest``
    (small spans are dominated by fixed costs); a missing time (None) is skipped."""
    pairs = [(math.log(n), math.log(t)) for n, t in zip(counts, seconds, strict=True)
             if n >= smallest and t is not None and t > 0]
    if len(pairs) < 2:
        return None
    x, y = np.array(pairs).T
    return float(np.polyfit(x, y, 1)[0])


def mode_growth(counts=MODE_COUNTS, pk: bool = True, repeats: int | None = None) -> dict:
    """(r): p-k (continuation) and the state space on benchmark (m)'s sine-mode spans of
    ``counts`` modes (1 to 100 m/s in steps of 0.5), each against a numpy baseline of the
    same work measured in the same run, with the growth exponents.

    - p-k (left out with ``pk=False``): wall and CPU time of
      :func:`ersa.flutter.pk_critical_speed`; its baseline is numpy's
      :func:`numpy.linalg.solve` on as many systems of the same size (stacked per speed, 4
      right-hand sides), the floor of the Newton corrector's linear algebra.
    - state space: :func:`ersa.flutter.critical_speed` on the built model (the build is
      timed apart) against :func:`numpy.linalg.eigvals` of the same
      A(v) at every sweep speed (one stacked call), and against :func:`numpy.linalg.eig`
      (eigenvectors too), wall and CPU time, best of ``repeats`` (default 3, 2 from 24
      modes) taken in turn, after a first call on the model (``statespace_first_*``: it
      also builds the Jacobian function and the fit of A(v) that the later calls
      reuse). Each is timed with BLAS on one thread (the figures without suffix) and on
      all cores (``threads``: the same figures for both settings, the ratios each
      against numpy's at the same setting).
    """
    import os
    import tempfile

    from threadpoolctl import threadpool_limits

    import ersa
    from ersa.flutter import critical_speed, pk_critical_speed
    from ersa.flutter.statespace import state_matrices, sweep_speeds

    out: dict = {key: {} for key in (
        "pk_seconds", "pk_cpu_seconds", "pk_numpy_solves_seconds", "pk_vs_numpy",
        "pk_linear_solves", "pk_v_crit", "statespace_seconds", "statespace_cpu_seconds",
        "build_seconds", "numpy_eigvals_seconds", "numpy_eigvals_cpu_seconds",
        "numpy_eig_seconds", "statespace_vs_numpy", "statespace_vs_numpy_cpu",
        "statespace_vs_numpy_eig", "statespace_v_crit", "states", "statespace_first_seconds",
        "statespace_first_cpu_seconds")}
    settings = {"1": 1, str(os.cpu_count() or 1): os.cpu_count() or 1}
    out["threads"] = {label: {} for label in settings}
    speeds = sweep_speeds((1.0, 100.0), 0.5)
    rng = np.random.default_rng(0)
    for n in counts:
        key = str(n)
        with tempfile.TemporaryDirectory() as tmp:
            config = span_benchmark_config(tmp, n)
        if pk:
            start, cpu = time.perf_counter(), time.process_time()
            result = pk_critical_speed(config)
            out["pk_seconds"][key] = time.perf_counter() - start
            out["pk_cpu_seconds"][key] = time.process_time() - cpu
            solves, size = int(result.details["linear_solves"]), 2 * len(result.labels)
            stack = max(1, len(result.labels))
            T = rng.normal(size=(stack, size, size)) + 1j * rng.normal(size=(stack, size, size))
            rhs = rng.normal(size=(stack, size, 4)) + 0j
            calls = max(1, solves // stack)
            out["pk_numpy_solves_seconds"][key] = best_time(
                lambda T=T, rhs=rhs, calls=calls: [np.linalg.solve(T, rhs)
                                                   for _ in range(calls)], 1)
            out["pk_vs_numpy"][key] = (out["pk_seconds"][key]
                                       / out["pk_numpy_solves_seconds"][key])
            out["pk_linear_solves"][key] = solves
            out["pk_v_crit"][key] = result.v_crit
        start = time.perf_counter()
        model = ersa.build_model(config)
        out["build_seconds"][key] = time.perf_counter() - start
        # the first call on the model also builds its Jacobian function and the fit of
        # A(v) (reused by the calls after it), timed apart
        start, cpu = time.perf_counter(), time.process_time()
        ss = critical_speed(model, (1.0, 100.0), 0.5)
        out["statespace_first_seconds"][key] = time.perf_counter() - start
        out["statespace_first_cpu_seconds"][key] = time.process_time() - cpu
        keep = [model.state_names.index(name) for name in ss.details["states"]]
        A = np.array([state_matrices(model, v)[0][np.ix_(keep, keep)] for v in speeds])
        runs = {"statespace": lambda model=model: critical_speed(model, (1.0, 100.0), 0.5),
                "numpy_eigvals": lambda A=A: np.linalg.eigvals(A),
                "numpy_eig": lambda A=A: np.linalg.eig(A)}
        # best of each, taken in turn (the thread settings too): a shared machine's load
        # then weighs on all of them the same
        times = {(label, name): ([], []) for label in settings for name in runs}
        for _ in range(repeats or (3 if n < 24 else 2)):
            for label, limit in settings.items():
                with threadpool_limits(limit, user_api="blas"):
                    for name, run in runs.items():
                        start, cpu = time.perf_counter(), time.process_time()
                        run()
                        times[label, name][0].append(time.perf_counter() - start)
                        times[label, name][1].append(time.process_time() - cpu)
        for label in settings:
            best = {name: (min(times[label, name][0]), min(times[label, name][1]))
                    for name in runs}
            ersa_wall, ersa_cpu = best["statespace"]
            out["threads"][label][key] = {
                "statespace_seconds": ersa_wall, "statespace_cpu_seconds": ersa_cpu,
                "numpy_eigvals_seconds": best["numpy_eigvals"][0],
                "numpy_eigvals_cpu_seconds": best["numpy_eigvals"][1],
                "numpy_eig_seconds": best["numpy_eig"][0],
                "statespace_vs_numpy": ersa_wall / best["numpy_eigvals"][0],
                "statespace_vs_numpy_cpu": ersa_cpu / best["numpy_eigvals"][1],
                "statespace_vs_numpy_eig": ersa_wall / best["numpy_eig"][0]}
        for name, value in out["threads"]["1"][key].items():
            out[name][key] = value
        out["statespace_v_crit"][key] = ss.v_crit
        out["states"][key] = len(keep)
    for name in ("pk_seconds", "pk_numpy_solves_seconds", "statespace_seconds",
                 "numpy_eigvals_seconds"):
        values = out[name]
        out[name.replace("seconds", "exponent")] = growth_exponent(
            [int(n) for n in values], list(values.values()), smallest=8) if values else None
    return out


def span_benchmark_config(folder, n_modes: int = 12, stations: int = 49):
    """A span model of the example's deck with ``n_modes`` sine modes (alternately
    vertical and torsional, wave numbers 1, 1, 2, 2, …; each torsional mode carries a third
    of the next odd harmonic, so the modes couple), written as TOML and CSV into
    ``folder``; returns the loaded :class:`~ersa.config.Config`. Shared with the spanwise
    turbulence benchmark."""
    import tomllib
    from pathlib import Path

    import ersa
    from ersa.io import toml_dumps

    folder = Path(folder)
    span = 1624.0
    x = np.linspace(0.0, span, stations)
    names, columns, modes = [], {}, {}
    for i in range(n_modes):
        n = i // 2 + 1
        torsional = i % 2 == 1
        name = f"{'TS' if torsional else 'VS'}{n}"
        shape = np.sin(n * math.pi * x / span)
        if torsional:
            shape = shape + np.sin((n + 2 - n % 2) * math.pi * x / span) / 3
        columns[f"{name}.{'alpha' if torsional else 'h'}"] = shape
        modes[name] = {"frequency": (0.19 if torsional else 0.10) * (1 + 0.35 * (n - 1)),
                       "damping_ratio": 0.005}
        names.append(name)
    lines = ["x," + ",".join(columns)] + [
        ",".join(f"{v:.12g}" for v in (xi, *(c[j] for c in columns.values())))
        for j, xi in enumerate(x)]
    (folder / "bench_modes.csv").write_text("\n".join(lines) + "\n")
    document = tomllib.loads(ersa.example_path().read_text(encoding="utf-8"))
    document.pop("paper_example", None)
    section = document["section"]
    document["section"] = {k: section[k] for k in ("mass", "inertia", "half_width")}
    document["structure"] = {"model": "modal", "span": span, "mode_shapes": "bench_modes.csv",
                             "modes": modes}
    (folder / "bench_span.toml").write_text(toml_dumps(document))
    return ersa.load_config(folder / "bench_span.toml")


def numpy_multimode_growth(config: Config) -> Callable[[float], float]:
    """max Re λ(v) of a span model's strip-theory state space written in numpy: the
    baseline of (m), with N lag states per mode and lag (no rank reduction)."""
    st, s, rfa, rho = config.structure, config.section, config.aero, config.air.density
    b = s.half_width
    scale = np.array([1 / b, 1.0])
    phi = st.shapes[:, :2, :] * scale[None, :, None]
    w = st.weights

    def project(matrix):
        return np.einsum("s,sam,ab,sbn->mn", w, phi, matrix, phi)

    M = st.generalized_mass(s.mass, s.inertia)
    omega = np.array([m.omega for m in st.modes])
    zeta = np.array([m.damping_ratio for m in st.modes])
    K = np.diag(omega**2 * np.diag(M))
    C = np.diag(2 * zeta * omega * np.diag(M))
    n, N = st.n_modes, rfa.n_lags
    p = math.pi * rho * b**2
    Minv = np.linalg.inv(M - p * b**2 * project(rfa.A2))
    K0, K1 = project(rfa.A0), project(rfa.A1)
    G = [project(np.outer(rfa.D[:, j], rfa.E[j, :])) for j in range(N)]

    def growth(v: float) -> float:
        A = np.zeros((2 * n + N * n, 2 * n + N * n))
        A[:n, n:2 * n] = np.eye(n)
        A[n:2 * n, :n] = -Minv @ (K - p * v**2 * K0)
        A[n:2 * n, n:2 * n] = -Minv @ (C - p * v * b * K1)
        for j in range(N):
            rows = slice(2 * n + j * n, 2 * n + (j + 1) * n)
            A[n:2 * n, rows] = Minv @ (p * v**2 * G[j])
            A[rows, rows] = -(v / b) * rfa.lags[j] * np.eye(n)
            A[rows, n:2 * n] = np.eye(n)
        return float(np.max(np.linalg.eigvals(A).real))
    return growth


def _multimode_benchmarks(results: dict, repeats: int) -> None:
    """(m): ersa's model building and state-space critical speed of a 12-mode span model
    against the numpy sweep of the same system with brentq, same range and step."""
    import tempfile

    from scipy.optimize import brentq

    import ersa
    from ersa.flutter import critical_speed

    times, ratios = results["times"], results["ratios"]
    with tempfile.TemporaryDirectory() as tmp:
        config = span_benchmark_config(tmp)

        def ersa_run():
            return critical_speed(ersa.build_model(config), (1.0, 100.0), 0.5)

        result = ersa_run()
        times["multimode_flutter_12"] = best_time(ersa_run, repeats)
        growth = numpy_multimode_growth(config)

        def numpy_run():
            speeds = np.arange(1.0, 100.25, 0.5)
            rates = np.array([growth(v) for v in speeds])
            i = int(np.flatnonzero(rates > 0)[0])
            return brentq(growth, speeds[i - 1], speeds[i], xtol=0.01)

        baseline = numpy_run()
        times["multimode_flutter_12_numpy"] = best_time(numpy_run, repeats)
    results["multimode_v_crit"] = {"ersa": result.v_crit, "numpy": float(baseline),
                                   "lag_states": int(sum(ersa.build_model(config)
                                                         .modal.lag_ranks))}
    ratios["multimode_flutter_vs_numpy"] = (times["multimode_flutter_12"]
                                            / times["multimode_flutter_12_numpy"])


def _sparse_deck(folder) -> tuple[str, Config]:
    """A description on a 7-point flat-plate table (V* = 5 … 35) in ``folder``."""
    from pathlib import Path

    import ersa

    seven_point_table().to_csv(Path(folder) / "table.csv", notation="scanlan")
    s = ersa.load_config(ersa.example_path()).section
    path = Path(folder) / "deck.toml"
    path.write_text(f"[section]\nmass = {s.mass}\ninertia = {s.inertia}\nhalf_width = "
                    f"{s.half_width}\nfrequency_vertical = {s.frequency_vertical}\n"
                    f"frequency_torsional = {s.frequency_torsional}\n"
                    '[aero]\nmodel = "derivatives"\nderivatives = "table.csv"\n')
    return str(path), ersa.load_config(path)


def startup_times(repeats: int) -> dict[str, float]:
    """Best wall times of new processes [s]: python alone, numpy + casadi, and
    ``ersa flutter`` (p-k and state space on a table, the fit cached; the example)."""
    import subprocess
    import sys
    import tempfile

    import ersa

    with tempfile.TemporaryDirectory() as folder:
        deck, _ = _sparse_deck(folder)
        env = _process_env(folder)

        def run(*args: str) -> Callable[[], object]:
            return lambda: subprocess.run([sys.executable, *args], env=env, check=True,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        flutter = ("-m", "ersa.cli", "flutter")
        example = str(ersa.example_path())
        run(*flutter, deck)()  # fits once, into the cache
        run(*flutter, deck, "--method", "pk")()  # and writes the bytecode
        run(*flutter, example, "--damper", "none")()
        out = {"python_pass": best_time(run("-c", "pass"), repeats),
               "numpy_casadi": best_time(run("-c", "import numpy, casadi"), repeats),
               "flutter_pk_csv": best_time(run(*flutter, deck, "--method", "pk"), repeats),
               "flutter_statespace_csv": best_time(run(*flutter, deck), repeats),
               "flutter_example": best_time(run(*flutter, example, "--damper", "none"),
                                            repeats)}
        # the issue's command: median and best wall, and CPU, beside the floor's
        for name, args in (("flutter_example_era", (*flutter, example, "--damper", "era")),
                           ("numpy_casadi_runs", ("-c", "import numpy, casadi"))):
            walls, cpus = _process_runs(args, env, max(repeats, 3))
            out |= {f"{name}_median": float(np.median(walls)), f"{name}_best": min(walls),
                    f"{name}_cpu_median": float(np.median(cpus))}
        return out


def _process_env(folder: str) -> dict[str, str]:
    """The environment of a timed new process: caches in ``folder``, and compiled bytecode
    as an installed package has it (a session that forbids writing it,
    ``PYTHONDONTWRITEBYTECODE``, would time Python compiling every module instead)."""
    import os

    env = dict(os.environ, ERSA_CACHE_DIR=os.path.join(folder, "cache"),
               PYTHONPYCACHEPREFIX=os.path.join(folder, "pyc"))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _process_runs(args, env: dict[str, str], n: int) -> tuple[list[float], list[float]]:
    """Wall and CPU (user + system) times [s] of ``n`` new processes ``python ARGS``."""
    import os
    import subprocess
    import sys

    walls, cpus = [], []
    for _ in range(n):
        before, start = os.times(), time.perf_counter()
        subprocess.run([sys.executable, *args], env=env, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        walls.append(time.perf_counter() - start)
        after = os.times()
        cpus.append(after.children_user + after.children_system
                    - before.children_user - before.children_system)
    return walls, cpus


def fe_bridge_times(repeats: int) -> dict[str, float]:
    """``ersa flutter examples/fe_bridge.toml`` (12 modes, 3 close pairs, 2-lag RFA, the
    state-space sweep with its tracking and the p-k check) as a new process with the fit
    and the check cached, against ``python -c "import numpy, casadi"`` (the floor of any
    command) in the same run: best wall times and the CPU time of the best-of runs [s].
    The cold run (fit, checks, p-k) is timed once."""
    import resource
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "fe_bridge.toml"
    with tempfile.TemporaryDirectory() as folder:
        env = _process_env(folder)

        def timed(args: list[str], n: int) -> tuple[float, float]:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            wall = best_time(lambda: subprocess.run([sys.executable, *args], env=env,
                                                    check=True, capture_output=True), n)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime) / n
            return wall, cpu

        command = ["-m", "ersa.cli", "flutter", str(example)]
        cold, cold_cpu = timed(command, 1)  # fits and checks into the cache
        warm, warm_cpu = timed(command, repeats)
        floor, floor_cpu = timed(["-c", "import numpy, casadi"], repeats)
    return {"fe_bridge_flutter_cold": cold, "fe_bridge_flutter_cold_cpu": cold_cpu,
            "fe_bridge_flutter_warm": warm, "fe_bridge_flutter_warm_cpu": warm_cpu,
            "fe_bridge_numpy_casadi": floor, "fe_bridge_numpy_casadi_cpu": floor_cpu}


def pk_times(repeats: int) -> dict[str, float]:
    """p-k on the 7-point table in-process, and numpy on as many eigenvalue problems of
    the same size (one call each, as the p-k iteration makes them) [s]."""
    import tempfile

    from ersa.flutter import pk_critical_speed

    with tempfile.TemporaryDirectory() as folder:
        _, config = _sparse_deck(folder)
    result = pk_critical_speed(config, solver="full")
    n = int(result.details["eigenproblems"])
    rng = np.random.default_rng(0)
    size = 2 * len(result.labels)
    matrices = rng.normal(size=(n, size, size))
    return {"pk_in_process": best_time(lambda: pk_critical_speed(config), repeats),
            "pk_full_in_process": best_time(lambda: pk_critical_speed(config, solver="full"),
                                            repeats),
            "numpy_eig_same_problems": best_time(
                lambda: [np.linalg.eigvals(m) for m in matrices], repeats),
            "pk_eigenproblems": float(n)}


def seven_point_table() -> FlutterDerivatives:
    """Theodorsen's plate at the 7 reduced velocities V* = U/(fB) = 5, 10, …, 35 of a
    typical published table (V* = π/k)."""
    from ersa.rfa.theodorsen import flat_plate_derivatives

    return flat_plate_derivatives(np.pi / np.arange(35.0, 4.0, -5.0))


def ten_point_table() -> FlutterDerivatives:
    """Issue 19's bluff table: Theodorsen's plate at 10 points V* = 2 … 20 with H1* × 0.9,
    A1* × 0.8, A2* × (1 − V*/8) (positive above V* = 8) and 3 % seeded noise."""
    from ersa.rfa.derivatives import SCANLAN_COLUMNS
    from ersa.rfa.theodorsen import flat_plate_transfer

    k = math.pi / np.linspace(2.0, 20.0, 10)
    s = FlutterDerivatives.from_transfer_matrix(k, flat_plate_transfer(k)).to_scanlan()
    v_star = 2 * math.pi / s["K"]
    s["H1"], s["A1"], s["A2"] = 0.9 * s["H1"], 0.8 * s["A1"], s["A2"] * (1 - v_star / 8)
    rng = np.random.default_rng(19)
    return FlutterDerivatives.from_scanlan(s["K"], "ten-point bluff table", **{
        n: s[n] * (1 + 0.03 * rng.uniform(-1, 1, k.size)) for n in SCANLAN_COLUMNS})


def aero_model_times() -> dict[str, float]:
    """Wall and CPU time [s] of a cold :func:`ersa.aero_model` (p-k on the raw table, the
    candidate fits and their checks, no cache) on :func:`ten_point_table` for issue 19's
    28 m deck (m 17 t/m, I 1.5e6 kg m²/m, f 0.18 / 0.42 Hz, ζ 0.5 %)."""
    from ersa.config import Air, Section
    from ersa.errors import ErsaError
    from ersa.flutter.aeromodel import aero_model

    section = Section(mass=17000.0, inertia=1.5e6, half_width=14.0, frequency_vertical=0.18,
                      frequency_torsional=0.42, damping_ratio_vertical=0.005,
                      damping_ratio_torsional=0.005)
    config = Config(section, Air(1.25), DerivativeAero(ten_point_table(), "ten.csv"))
    start, cpu = time.perf_counter(), time.process_time()
    record = aero_model(config, use_cache=False)
    if not record.accepted:
        raise ErsaError(f"bench: the ten-point table's fit was not accepted: {record.message}")
    return {"aero_model_cold_10_points": time.perf_counter() - start,
            "aero_model_cold_10_points_cpu": time.process_time() - cpu}


def _fit_benchmarks(config: Config, data: FlutterDerivatives, results: dict,
                    repeats: int, subprocesses: bool = True) -> None:
    """(d): the fit of the example's table and of a 7-point table (with the example's
    mass bound), each against the same number of bare numpy least-squares solves of its
    linear subproblem's size; and ``ersa flutter`` on the 7-point table as a subprocess
    with an empty fit cache, then with the cache filled (skipped without ``subprocesses``)."""
    import os
    import resource
    import subprocess
    import sys
    import tempfile
    import tomllib
    from pathlib import Path

    import ersa
    from ersa.io import toml_dumps
    from ersa.models.aerodata import fit_constraints
    from ersa.rfa import fit_rfa

    times, ratios = results["times"], results["ratios"]
    seven = seven_point_table()
    aero = dataclasses.replace(config, aero=DerivativeAero(seven, "seven.csv"))
    constraints = fit_constraints(aero.aero, config.section, config.air)
    for key, table, cons in (("rfa_fit", data, None), ("rfa_fit_7_points", seven,
                                                          constraints)):
        start = time.perf_counter()
        count = fit_rfa(table, 2, constraints=cons).evaluations
        times[key] = time.perf_counter() - start
        rng = np.random.default_rng(0)
        G, y = rng.normal(size=(8 * table.k.size, 16)), rng.normal(size=8 * table.k.size)
        times[key + "_lstsq"] = best_time(
            lambda n=count, G=G, y=y: [np.linalg.lstsq(G, y, rcond=None) for _ in range(n)],
            repeats)
        ratios[key + "_vs_lstsq"] = times[key] / times[key + "_lstsq"]
        if key == "rfa_fit":
            results["fit_evaluations"] = count
    if not subprocesses:
        for key in ("flutter_cold_7_points", "flutter_warm_7_points"):
            times[key] = times[key + "_cpu"] = None
        ratios["flutter_cold_vs_warm_cpu"] = None
        return
    with tempfile.TemporaryDirectory() as tmp:
        seven.to_csv(Path(tmp) / "seven.csv", "scanlan", "Theodorsen's plate, V* = 5 ... 35")
        document = tomllib.loads(ersa.example_path().read_text(encoding="utf-8"))
        static = document["aero"].get("static")
        document["aero"] = {"model": "derivatives", "derivatives": "seven.csv"}
        if static:
            document["aero"]["static"] = static
        (Path(tmp) / "seven.toml").write_text(toml_dumps(document), encoding="utf-8")
        env = dict(os.environ, ERSA_CACHE_DIR=str(Path(tmp) / "cache"))
        command = [sys.executable, "-m", "ersa.cli", "flutter", str(Path(tmp) / "seven.toml"),
                   "--damper", "none", "--method", "statespace"]
        for key in ("flutter_cold_7_points", "flutter_warm_7_points"):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            times[key] = best_time(lambda: subprocess.run(command, env=env, check=True,
                                                          capture_output=True), 1)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            # CPU time too: on a shared machine the wall time mostly measures the others
            times[key + "_cpu"] = (after.ru_utime + after.ru_stime
                                   - before.ru_utime - before.ru_stime)
        ratios["flutter_cold_vs_warm_cpu"] = (times["flutter_cold_7_points_cpu"]
                                              / times["flutter_warm_7_points_cpu"])


def hundred_report(results: dict) -> list[str]:
    """The lines of (b)."""
    b = results["batch_100"]
    lines = [f"(b) {b['scenarios']} scenarios, {b['rounds']} rounds: the sequential loop of "
             f"simulate calls {b['loop']['best']:.3f} s (best); batched on 2 workers, "
             "median of the rounds' loop over batch (target >= 1.8x):"]
    for way in ("processes", "threads"):
        e = b[way]
        lines.append(f"    {way:<9} {e['best']:.3f} s best, {e['speedup_median']:.2f}x "
                     f"({e['speedup_range'][0]:.2f}-{e['speedup_range'][1]:.2f}x); against "
                     f"the same batch on 1 worker {e['parallel_median']:.2f}x; identical "
                     f"{e['identical']}")
    lines.append(f"    the 1-worker batch {b['batch_1']['best']:.3f} s best; the library's "
                 f"default: {b['default']}")
    return lines


def format_report(results: dict) -> str:
    """The benchmark figures as a readable table."""
    t, r = results["times"], results["ratios"]
    lines = [f"machine: {results['machine']['platform']} ({results['machine']['processor']}), "
             f"python {results['machine']['python']}, jit {results['machine']['jit']}",
             f"(a) one {results['duration_s']:g} s ERA scenario, Tu = 20 %, dt = 0.02 s:"]
    for key in ("ersa_compiled", "ersa_uncompiled", "numpy_rk4", "solve_ivp_rk45",
                "first_call_with_compile"):
        lines.append(f"    {key:<26} {1e3 * t[key]:10.1f} ms")
    lines += [f"    solve_ivp / ersa  {r['scenario_vs_solve_ivp']:8.1f}x   (target >= 30x)",
              f"    numpy RK4 / ersa  {r['scenario_vs_numpy_rk4']:8.1f}x   (target >= 50x)",
              f"    uncompiled / ersa {r['scenario_vs_uncompiled']:8.1f}x",
              *hundred_report(results),
              f"(c) linear critical speed   {1e3 * t['critical_speed']:8.1f} ms (target < 200)",
              f"(d) RFA fit, 2 lags         {t['rfa_fit']:8.2f} s  (target < 3), "
              f"{r['rfa_fit_vs_lstsq']:.1f}x its {results['fit_evaluations']} bare "
              "least-squares solves",
              f"    7-point table fit         {t['rfa_fit_7_points']:8.2f} s, "
              f"{r['rfa_fit_7_points_vs_lstsq']:.1f}x its bare solves",
              "    cold-cache `ersa flutter --method statespace`, 7 points " + (
                  "not measured (--quick)" if t["flutter_cold_7_points"] is None else
                  f"{t['flutter_cold_7_points']:6.2f} s (CPU {t['flutter_cold_7_points_cpu']:.2f}"
                  f" s, target < 3), warm {t['flutter_warm_7_points']:.2f} s (CPU "
                  f"{t['flutter_warm_7_points_cpu']:.2f} s), cold / warm CPU "
                  f"{r['flutter_cold_vs_warm_cpu']:.2f}x")]
    lines.append(f"    cold ersa.aero_model, 10 points {t['aero_model_cold_10_points']:6.2f} s "
                 f"(CPU {t['aero_model_cold_10_points_cpu']:.2f} s, target < 3; fit and "
                 "checks against p-k)")
    lmi = t.get("lmi_synthesis")
    lines.append("(e) LMI synthesis           " + ("not available" if lmi is None else
                                                  f"{lmi:8.2f} s  (target < 2)"))
    lines += ["(f) start-up, new process (best wall time):",
              f"    python -c pass            {1e3 * t['python_pass']:8.1f} ms",
              f"    import numpy, casadi      {1e3 * t['numpy_casadi']:8.1f} ms",
              f"    flutter, p-k on a CSV     {1e3 * t['flutter_pk_csv']:8.1f} ms "
              f"({r['flutter_pk_vs_python']:.1f}x python, target < 500 ms)",
              f"    flutter, state space, CSV {1e3 * t['flutter_statespace_csv']:8.1f} ms "
              f"({r['flutter_statespace_vs_python']:.1f}x python, fit cached)",
              f"    flutter, the example      {1e3 * t['flutter_example']:8.1f} ms",
              f"    flutter, the example, ERA {1e3 * t['flutter_example_era_median']:8.1f} ms "
              f"median wall (best {1e3 * t['flutter_example_era_best']:.1f}, CPU "
              f"{1e3 * t['flutter_example_era_cpu_median']:.1f}; target < 500 ms), "
              f"{r['flutter_era_vs_numpy_casadi']:.2f}x `import numpy, casadi` "
              f"({1e3 * t['numpy_casadi_runs_median']:.1f} ms median, CPU "
              f"{1e3 * t['numpy_casadi_runs_cpu_median']:.1f})",
              f"(g) p-k in-process          {1e3 * t['pk_in_process']:8.1f} ms "
              f"(target 40-90 ms); the full sweep {1e3 * t['pk_full_in_process']:.1f} ms, "
              f"{r['pk_vs_numpy_eig']:.1f}x numpy on its {t['pk_eigenproblems']:.0f} "
              "eigenvalue problems"]
    ratio = r.get("design_lmi_vs_preset")
    lines.append(f"(h) lmi design, 6 models    {t['design_lmi']:8.2f} s  (target < 2)"
                 + ("" if ratio is None else f", {ratio:.1f}x the ERA preset (e)"))
    if "robustness_500" in t:
        lines.append(f"(mc) 500 Monte Carlo samples {t['robustness_500']:8.2f} s  (target < 10; "
                     f"{r['robustness_vs_critical_speed']:.1f}x faster than 500 x (c))")
    lines.append(f"(i) tune design, ERA       {t['tune_design']:8.2f} s  (target < 30), "
                 f"{r['tune_vs_critical_speed']:.0f}x a critical speed, "
                 + ("requirements met" if results["tune_success"] else "FAILED")
                 + f" (IPOPT {results['tune_status']}, least damping ratio "
                 f"{results['tune_min_damping']:.4f} for 0.03)")
    if "nonlinear_stage" in t:
        stage = results["nonlinear_stage"]
        lines.append(f"(j) ERA nonlinear stage    {t['nonlinear_stage']:8.1f} s  (target < 180), "
                     f"{r['stage_vs_boundary']:.0f}x a boundary; v/v_start "
                     f"{min(stage['ratios']):.4f} to {max(stage['ratios']):.4f} at J9 ratio "
                     f"{stage['energy_ratio']:.3f}")
    if "bound_one_amplitude" in t:
        b = results["bound"]
        lines.append(f"(s) optimal-control bound  {t['bound_one_amplitude']:8.1f} s wall, "
                     f"{t['bound_one_amplitude_cpu']:.1f} s CPU for {b['problems']} problems "
                     f"({b['horizon']:g} s horizon, tol {b['tol']:g} m/s; compiling the NLP "
                     f"beforehand {t['bound_compile']:.1f} s wall): {b['v_bound']:.2f} m/s "
                     f"beside the controller's {b['v_controller']:.2f} m/s at alpha0 = "
                     f"{b['alpha0']:g} rad")
    if "nmpc" in results:
        n = results["nmpc"]
        lines.append(f"(t) NMPC step ({n['horizon']:g} s horizon, {n['intervals']} intervals, "
                     f"terminal cost {n['terminal_cost']}): median "
                     f"{1e3 * n['median_solve_s']:.0f} ms wall, {1e3 * n['median_cpu_s']:.0f} ms "
                     f"CPU against the sample time {1e3 * n['sample_time']:.0f} ms "
                     f"({'real time' if n['real_time'] else 'NOT real time'}; "
                     f"{n['fallbacks']} of {n['samples']} samples fell back) on {n['hardware']}")
    if "actuated_scenario" in t:
        lines += [f"(k) scenario through the actuator {1e3 * t['actuated_scenario']:8.1f} ms, "
                  f"{r['actuated_vs_ideal']:.2f}x the ideal (target <= 2x)",
                  f"(l) ersa margins            {t['margins']:8.2f} s  (target < 5)"]
    mm = results["multimode_v_crit"]
    lines.append(f"(m) multimode flutter, 12 modes, 2 lags: {t['multimode_flutter_12']:.3f} s "
                 f"(target < 0.5, model built and swept), numpy sweep of the same system "
                 f"{t['multimode_flutter_12_numpy']:.3f} s, ratio "
                 f"{r['multimode_flutter_vs_numpy']:.2f}; v_crit {mm['ersa']:.2f} against "
                 f"{mm['numpy']:.2f} m/s, {mm['lag_states']} lag states")
    lines.append(f"(p) ersa flutter examples/fe_bridge.toml, warm "
                 f"{t['fe_bridge_flutter_warm']:.2f} s (CPU "
                 f"{t['fe_bridge_flutter_warm_cpu']:.2f} s, target < 1), "
                 f"{r['fe_bridge_vs_numpy_casadi']:.1f}x `import numpy, casadi` "
                 f"({r['fe_bridge_vs_numpy_casadi_cpu']:.1f}x in CPU); cold "
                 f"{t['fe_bridge_flutter_cold']:.1f} s (CPU "
                 f"{t['fe_bridge_flutter_cold_cpu']:.1f} s)")
    lines += span_report(results)
    lines += scenario_report(results)
    if "mode_growth" in results:
        g = results["mode_growth"]
        lines.append("(r) sine-mode spans, 1-100 m/s by 0.5: seconds (CPU) against modes")
        lines.append("    modes  p-k (continuation)     numpy solves  ratio   state space"
                     "            numpy eigvals  ratio  (eig)")
        for n in g["pk_seconds"]:
            lines.append(
                f"    {n:>5}  {g['pk_seconds'][n]:7.3f} ({g['pk_cpu_seconds'][n]:6.3f})"
                f"  {g['pk_numpy_solves_seconds'][n]:12.3f}  {g['pk_vs_numpy'][n]:5.1f}"
                f"   {g['statespace_seconds'][n]:7.3f} ({g['statespace_cpu_seconds'][n]:6.3f})"
                f"  {g['numpy_eigvals_seconds'][n]:13.3f}  {g['statespace_vs_numpy'][n]:5.2f}"
                f"  ({g['statespace_vs_numpy_eig'][n]:.2f})")
        for label, setting in g.get("threads", {}).items():
            lines.append(f"    state space / numpy eigvals, BLAS on {label} thread(s), wall (CPU): "
                         + ", ".join(f"{n}: {f['statespace_vs_numpy']:.2f} "
                                     f"({f['statespace_vs_numpy_cpu']:.2f})"
                                     for n, f in setting.items()))

        def exponent(name):
            value = g.get(name)
            return "n/a" if value is None else f"{value:.2f}"
        lines.append(f"    growth exponents (N >= 8): p-k {exponent('pk_exponent')}, its numpy "
                     f"solves {exponent('pk_numpy_solves_exponent')}; state space "
                     f"{exponent('statespace_exponent')}, numpy eigvals "
                     f"{exponent('numpy_eigvals_exponent')} (targets: p-k 48 modes < 5 s, "
                     "24 < 1.5 s; state space <= 1.5x numpy)")
    return "\n".join(lines)


def run_design_benchmark(quick: bool = False,
                         progress: Callable[[str], None] | None = None) -> dict:
    """(o) ``ersa bench --design``: ``benchmarks/design_bridges.py``, whether ``ersa design
    --target-speed`` finds a gain on 5 decks that are not the paper's × ERA, RMD, MEMD and
    the shipped AMD wherever the Nelder–Mead baselines do (the one that ignores the input
    limit, and the fair one that respects it), each gain confirmed by ``ersa flutter
    --controller``; the time per design (target < 60 s). ``quick``: the issue's bridge
    alone, without the scenario peaks. About 30-60 min in full on 2 cores."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parent / "design_bridges.py"
    spec = importlib.util.spec_from_file_location("design_bridges", path)
    bridges = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bridges  # its dataclasses look their module up
    spec.loader.exec_module(bridges)
    rows = bridges.run(["issue20"] if quick else None, peaks=not quick, progress=progress)
    seconds = [r["ersa_seconds"] for r in rows]
    cpu = [r["ersa_cpu_seconds"] for r in rows if "ersa_cpu_seconds" in r]
    counts = {}
    for tag in ("free", "fair"):
        base = [r for r in rows if r[f"{tag}_found"]]
        counts[tag] = {"baseline": len(base), "ersa_too": sum(r["ersa_found"] for r in base),
                       "ersa_only": sum(r["ersa_found"] and not r[f"{tag}_found"]
                                        for r in rows)}
    return {"design_rows": rows, "design_counts": counts, "pairs": len(rows),
            "design_seconds": {"median": float(np.median(seconds)), "most": max(seconds),
                               "cpu_median": float(np.median(cpu)) if cpu else None,
                               "cpu_most": max(cpu) if cpu else None},
            "design_report": bridges.report(rows)}


def format_design_report(results: dict) -> str:
    """(o) in lines: the table of :func:`run_design_benchmark` and its counts."""
    return "(o) design on decks that are not the paper's\n" + results["design_report"]


def main(argv: list[str] | None = None) -> None:
    """``python benchmarks/bench.py [results.json]``: the report, and the figures as JSON."""
    import json
    import sys

    from ersa.io import atomic_write_text

    argv = sys.argv[1:] if argv is None else argv
    results = run_benchmarks(progress=lambda text: print(text, file=sys.stderr))
    print(format_report(results))
    if argv:
        atomic_write_text(argv[0], json.dumps(results, indent=2))


# --------------------------------------------------------------- (b2), (q): scenarios
SCENARIO_DURATIONS = (60.0, 300.0, 1200.0, 3600.0)
"""Durations of benchmark (q) [s]; the numpy RK4 baseline runs the first two."""
SCENARIO_STATIONS = (10, 25, 50, 100, 200)
"""Turbulence stations of benchmark (q)."""
CHOLESKY_STATIONS = 100
"""Most stations of (q)'s Cholesky baseline (it grows as n³ per frequency: 43 s at 200)."""


def _load() -> list[float]:
    import os

    return [round(v, 2) for v in os.getloadavg()]


def _children_cpu() -> float:
    """CPU time [s] of this process's ended children (user + system)."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _timed(fn: Callable[[], object]) -> tuple[object, dict]:
    """``fn()`` and its wall time, this process's CPU time and its children's [s] (the
    children of :func:`ersa.workers.fork_map` reaped first: it does not wait for their
    exits; this process's CPU is read before, since OpenBLAS's threads, started again
    after a fork, busy-wait meanwhile)."""
    import resource

    from ersa.workers import reap_children

    own = resource.getrusage(resource.RUSAGE_SELF)
    start, cpu, children = time.perf_counter(), time.process_time(), _children_cpu()
    value = fn()
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    after = resource.getrusage(resource.RUSAGE_SELF)
    reap_children()
    # this process's kernel time and page faults: what the load does not change, and on
    # the 2-core VM a fresh page costs 3-5 us of kernel time (benchmarks/README.md)
    return value, {"wall": wall, "cpu": cpu, "children_cpu": _children_cpu() - children,
                   "sys": after.ru_stime - own.ru_stime,
                   "faults": after.ru_minflt - own.ru_minflt}


def _runs_digest(runs) -> str:
    """A digest of a list of scenario results, bit for bit: wind, both runs' states and
    outputs, criteria (NaN as its bits), so that two batches compare equal without one
    of them being held while the other runs (:func:`_drop`)."""
    import hashlib

    digest = hashlib.blake2b(digest_size=32)
    for run in runs:
        for array in (run.wind.u, run.controlled.states, run.controlled.outputs,
                      run.uncontrolled.states, run.uncontrolled.outputs):
            digest.update(repr(array.shape).encode())
            digest.update(np.ascontiguousarray(array).data)
        digest.update(repr(sorted((k, np.float64(v).tobytes())
                                  for k, v in run.criteria.items())).encode())
    return digest.hexdigest()


def _drop() -> None:
    """Give the freed results back to the system before the next contender runs, as in a
    fresh process: a contender would otherwise reuse the last one's pages for its results
    (no page faults), and a fork would copy the page tables of the held ones (40-55 ms of
    CPU at 3600 s)."""
    import ctypes

    libc = ctypes.CDLL(None) if platform.system() == "Linux" else None
    if libc is not None and hasattr(libc, "malloc_trim"):
        libc.malloc_trim(0)


BLAS_SPIN_SECONDS = 0.3
"""Longer than OpenBLAS's threads busy-wait before they sleep (2^28 cycles, about 0.1 s)."""


def _let_blas_sleep() -> None:
    """Wait, untimed, until OpenBLAS's threads sleep again: a fork ends them and they come
    back after the batch, busy-waiting on the other core, whose CPU time would otherwise
    be counted in the next contender's (on an idle machine it costs no wall time)."""
    time.sleep(BLAS_SPIN_SECONDS)


WAYS = ("threads", "processes")
"""The contenders of (b2): :attr:`ersa.sim.SimulationSettings.parallel`."""


def cpu_bound(sequential_cpu: float, timing: dict, children: int = 1) -> float:
    """The speed-up a batch can have on 2 idle cores by its CPU times alone, whatever the
    load: the sequential CPU time over the larger of this process's and a child's (each
    worker of 2 runs at most on one core; with ``children`` children at once, their CPU
    is taken as evenly split among them). For threads, whose CPU is all this process's,
    it is the sequential CPU over half the batched CPU, an upper bound that does not see
    the GIL (:func:`threads_bound` does)."""
    if timing["children_cpu"] > 0:
        return sequential_cpu / max(timing["cpu"], timing["children_cpu"] / children)
    return sequential_cpu / (timing["cpu"] / 2)


def threads_bound(sequential_cpu: float, timing: dict, compiled: float) -> float:
    """:func:`cpu_bound` of a threaded batch, and at most Amdahl's bound with only the
    ``compiled`` share of the CPU (the compiled steps) free of the GIL."""
    return min(cpu_bound(sequential_cpu, timing), 1.0 / (1.0 - compiled / 2))


def two_core_ceiling(repeats: int = 3) -> dict:
    """What 2 processes can pay on this machine for compute-bound and memory-bound work:
    the baseline of (b2). The same kernel runs in one process, then in this process and
    a forked child at once (:func:`ersa.workers.fork_map`); the ratio is twice the one
    process's CPU time over the larger of the two concurrent ones (2.0 where the cores
    share nothing). The compute kernel is a Python integer loop; the memory kernel streams
    a 32 MB array (larger than the caches), as a long scenario's winds and states do; the
    faults kernel writes 4 × 32 MB of fresh pages, each zeroed by the kernel at its first
    write, as a batch's result arrays are.
    Best of ``repeats``."""
    import mmap

    from ersa.workers import fork_map

    def compute(_: int) -> float:
        start, total = time.process_time(), 0
        for i in range(2_000_000):
            total += i * i
        return time.process_time() - start

    def memory(_: int) -> float:
        array = np.random.default_rng(0).random(4_000_000)
        start = time.process_time()
        for _ in range(30):
            array = array * 1.0000001 + 0.5
        return time.process_time() - start

    def faults(_: int) -> float:  # fresh pages, as a batch's results take them
        start = time.process_time()
        for _ in range(4):
            region = mmap.mmap(-1, 32 << 20)
            np.frombuffer(region, dtype=np.uint8)[::mmap.PAGESIZE] = 1
            region.close()
        return time.process_time() - start

    out = {}
    for name, kernel in (("compute", compute), ("memory", memory), ("faults", faults)):
        alone = min(kernel(0) for _ in range(repeats))
        both = min(max(fork_map(kernel, [0, 1], 2)) for _ in range(repeats))
        out[name] = {"alone_cpu": alone, "concurrent_cpu": both, "ceiling": 2 * alone / both}
    out["faults"]["pages"] = 4 * (32 << 20) // mmap.PAGESIZE
    return out


def scenario_batch(config: Config, duration: float, seeds: int, rounds: int = 3) -> dict:
    """(b2): the example's 3 dampers × ``seeds`` wind records (a Monte Carlo over the
    records, as ``ersa compare`` runs them) through :func:`ersa.scenarios.run_scenarios`
    sequentially (1 worker) and on 2 workers each way of :data:`WAYS` (2 threads; this
    process and one forked child), back to back ``rounds`` times, with wall and CPU times
    (children's apart), the load at each round, and whether each way's results equal the
    sequential ones bit for bit. Reported: each way's best round, the spread of its
    speed-ups over the rounds, its CPU-time bound (:func:`cpu_bound`, what the load
    does not change), and the way chosen: the faster by wall time where the load
    (1-minute average) stayed below 1 during the rounds, by the CPU-time bound otherwise.
    For processes also each share's own CPU time and page faults (this process's and the
    child's, :data:`ersa.workers.LAST_SPLIT`) and the fork's CPU time, medians of the
    rounds: whether the split is even, apart from the fork and the hand-over.
    """
    import ersa
    from ersa import workers
    from ersa.scenarios import Scenario, run_scenarios, scenario_parallel
    from ersa.sim import SimulationSettings

    jobs = [(name, Scenario(duration=duration, turbulence_intensity=0.05, seed=seed))
            for seed in range(1, seeds + 1) for name in config.dampers]
    run_scenarios(config, jobs[:len(config.dampers)], threads=1)  # build and compile
    out: dict = {"scenarios": len(jobs), "load_before": _load(), "rounds": [],
                 "default": scenario_parallel(SimulationSettings().parallel)}
    identical = dict.fromkeys(WAYS, True)
    for _ in range(rounds):  # back to back, so that each round sees about the same load
        sequential, row = _timed(lambda: run_scenarios(config, jobs, threads=1))
        reference = _runs_digest(sequential)
        del sequential
        _drop()
        entry = {"sequential": row, "load": _load()[0]}
        for way in WAYS:
            workers.LAST_SPLIT.clear()  # a batch too small to fork leaves it empty
            batched, entry[way] = _timed(lambda way=way: run_scenarios(
                config, jobs, threads=2, parallel=way))
            if way == "processes" and workers.LAST_SPLIT:  # each share's own CPU time
                entry["split"] = {"fork_cpu": workers.LAST_SPLIT["fork"][0],
                                  "shares_cpu": [c for c, _ in workers.LAST_SPLIT["shares"]],
                                  "shares_faults": [f for _, f in workers.LAST_SPLIT["shares"]]}
            identical[way] = identical[way] and _runs_digest(batched) == reference
            del batched
            _drop()
            _let_blas_sleep()
        out["rounds"].append(entry)
    out["load_after"] = _load()
    models = [ersa.build_model(config, d) for d in (None, *config.dampers)]
    out["compiled_share"] = compiled_share(models, lambda: run_scenarios(config, jobs,
                                                                          threads=1))
    # Amdahl: what 2 threads can pay at most when only the compiled steps run in parallel
    # (numpy's large array operations also release the GIL, so the true bound is higher)
    out["amdahl_2_threads"] = 1.0 / (1.0 - out["compiled_share"] / 2)
    bounds = {"threads": lambda seq, t: threads_bound(seq, t, out["compiled_share"]),
              "processes": cpu_bound}
    for way in WAYS:
        best = min(out["rounds"], key=lambda r, way=way: r[way]["wall"])
        # best against best: a round's sequential run slowed by the machine would make that
        # round's own ratio read above what 2 cores can give (3.2x was seen)
        best_sequential = min(out["rounds"], key=lambda r: r["sequential"]["wall"])
        speedups = [r["sequential"]["wall"] / r[way]["wall"] for r in out["rounds"]]
        out[way] = {"best": best[way], "sequential": best_sequential["sequential"],
                    "speedup": best_sequential["sequential"]["wall"] / best[way]["wall"],
                    "speedup_median": float(np.median(speedups)),
                    "speedup_min": min(speedups), "speedup_max": max(speedups),
                    # each round's own sequential CPU against its batched one
                    "cpu_bounds": [bounds[way](r["sequential"]["cpu"], r[way])
                                   for r in out["rounds"]],
                    "identical": identical[way]}
        out[way]["cpu_bound"] = float(np.median(out[way]["cpu_bounds"]))
    splits = [r["split"] for r in out["rounds"] if "split" in r]
    # per round: this process's share over the child's, and the sequential CPU over the
    # larger share (what the split could pay without the fork and the hand-over)
    out["split"] = None if not splits else {
        "fork_cpu": float(np.median([s["fork_cpu"] for s in splits])),
        "shares_cpu": np.median([s["shares_cpu"] for s in splits], axis=0).tolist(),
        "shares_faults": np.median([s["shares_faults"] for s in splits], axis=0).tolist(),
        "share_ratio": float(np.median([s["shares_cpu"][0] / s["shares_cpu"][1]
                                        for s in splits])),
        "shares_bound": float(np.median([r["sequential"]["cpu"] / max(r["split"]["shares_cpu"])
                                         for r in out["rounds"] if "split" in r]))}
    if all("sys" in r["sequential"] for r in out["rounds"]):
        out["sequential_kernel"] = {key: float(np.median([r["sequential"][key]
                                                          for r in out["rounds"]]))
                                    for key in ("sys", "cpu", "faults")}
    quiet = max(r["load"] for r in out["rounds"]) < 1.0
    key = "speedup" if quiet else "cpu_bound"
    out["chosen_by"] = "wall time (load below 1)" if quiet else "CPU-time bound (loaded)"
    out["chosen"] = max(WAYS, key=lambda way: out[way][key])
    # the former keys of the results file
    out |= {"sequential": out["processes"]["sequential"]["wall"],
            "threads_2": out["threads"]["best"]["wall"],
            "processes_2": out["processes"]["best"]["wall"],
            "identical": identical["threads"], "processes_identical": identical["processes"]}
    return out


def analysis_batches(config: Config, duration: float = 300.0, rounds: int = 2) -> dict:
    """(b2) the batched analyses: ``ersa compare``'s Table 2 (3 intensities × the file's
    dampers, J1 given so that only the batch is timed, and once with its J1 search) and
    the flutter boundary of ERA at Table 1's amplitudes, sequentially against 2 workers
    (compare: each way of :data:`WAYS`; boundary: forked batches of each bisection step
    in this process, ``workers=1``, and the process pool of ``workers=2``), back to back
    ``rounds`` times; the best round of each, its CPU times and whether the results are
    the same."""
    import ersa.boundary as boundary
    from ersa.scenarios import compare_dampers, critical_speed_gain_of, scenario_parallel
    from ersa.sim import SimulationSettings

    j1 = {name: critical_speed_gain_of(config, name) for name in config.dampers}
    settings = boundary.BoundarySettings(duration=duration)
    contenders = {
        "compare_sequential": lambda: compare_dampers(config, duration=duration, j1=j1,
                                                      threads=1),
        **{f"compare_{way}": lambda way=way: compare_dampers(
            config, duration=duration, j1=j1, threads=2, parallel=way) for way in WAYS},
        "compare_with_j1_sequential": lambda: compare_dampers(config, duration=duration,
                                                              threads=1),
        "compare_with_j1_processes": lambda: compare_dampers(config, duration=duration,
                                                             threads=2),
        "boundary_sequential": lambda: _one_worker_boundary(config, settings),
        "boundary_processes": lambda: boundary.flutter_boundary(config, "era",
                                                                settings=settings, workers=1),
        "boundary_pool": lambda: boundary.flutter_boundary(config, "era", settings=settings,
                                                           workers=2)}
    contenders["compare_sequential"]()  # build and compile
    _one_worker_boundary(config, settings)
    best: dict = {}
    values: dict = {}
    out: dict = {"load_before": _load(), "loads": []}
    for _ in range(rounds):
        for name, fn in contenders.items():
            values[name], timing = _timed(fn)
            _let_blas_sleep()
            if name not in best or timing["wall"] < best[name]["wall"]:
                best[name] = timing
        out["loads"].append(_load()[0])
    out["load_after"] = _load()
    out["best"] = best
    for name in best:
        kind = name.rsplit("_", 1)[0]
        base = best[f"{kind}_sequential"]
        out.setdefault("speedup", {})[name] = base["wall"] / best[name]["wall"]
        # the pool's 2 children run at once; the forked batches have one child each
        out.setdefault("cpu_bound", {})[name] = cpu_bound(
            base["cpu"], best[name], 2 if name == "boundary_pool" else 1) \
            if best[name]["children_cpu"] > 0 else None
    out["identical"] = {
        "compare": all(values[f"compare_{w}"] == values["compare_sequential"] for w in WAYS),
        "compare_with_j1": values["compare_with_j1_processes"]
        == values["compare_with_j1_sequential"],
        "boundary": values["boundary_processes"].v_crit == values["boundary_pool"].v_crit
        == values["boundary_sequential"].v_crit}
    out["default"] = scenario_parallel(SimulationSettings().parallel)  # compare's way
    return out


def _one_worker_boundary(config: Config, settings):
    """The boundary of ERA with every run one after the other (the sequential baseline):
    no pool, and the bisection's batches on one worker."""
    import ersa.boundary as boundary
    from ersa.sim import SimulationSettings

    saved = boundary.SimulationSettings
    boundary.SimulationSettings = lambda **kw: SimulationSettings(threads=1, **kw)
    try:
        return boundary.flutter_boundary(config, "era", settings=settings, workers=1)
    finally:
        boundary.SimulationSettings = saved


def compiled_share(models, work: Callable[[], object]) -> float:
    """The share of the CPU time of ``work()`` (run on this thread) spent inside the
    compiled steps of ``models``, which run without the GIL: a measure of what threads can
    pay that the load of a shared machine does not change (both are this thread's CPU
    times)."""
    from ersa.sim import compiled, integrators

    spent = [0.0]
    wrapped = []
    for model in models:
        for function in integrators._CACHE.get(model, {}).values():
            if isinstance(function, compiled.NativeFunction):
                inner = function._eval

                def timed(*args, inner=inner):
                    start = time.thread_time()
                    try:
                        return inner(*args)
                    finally:
                        spent[0] += time.thread_time() - start
                function._eval = timed
                wrapped.append((function, inner))
    try:
        start = time.thread_time()  # not the process's: OpenBLAS's idle threads spin
        work()
        total = time.thread_time() - start
    finally:
        for function, inner in wrapped:
            function._eval = inner
    return spent[0] / total if total > 0 else math.nan


def scenario_growth(config: Config, quick: bool, repeats: int) -> dict:
    """(q): one ERA scenario (wind record, bare and controlled runs, criteria) against its
    duration, with one run of :func:`ersa.simulate` and the numpy RK4 loop of the same
    equations (:func:`numpy_rk4`) beside it; and the span scenario of (n) (field of u and
    w, modal loads, 2 runs of 4 modes) against the number of stations, with the field's
    numpy Cholesky baseline beside it. Times against size, and fitted exponents."""
    import tempfile

    import ersa
    from ersa.scenarios import Scenario, run_scenario
    from ersa.sim import SimulationSettings, simulate
    from ersa.wind.field import FieldSettings, generate_field

    durations = SCENARIO_DURATIONS[:2] if quick else SCENARIO_DURATIONS
    model = ersa.build_model(config, "era")
    rhs = numpy_era_rhs(config)
    x0 = model.initial_state()
    by_duration: dict = {"duration_s": list(durations), "scenario": [], "simulate": [],
                         "numpy_rk4": []}
    for duration in durations:
        scenario = Scenario(duration=duration, turbulence_intensity=0.2)
        run_scenario(config, "era", scenario)  # compiles this duration's chunks
        by_duration["scenario"].append(best_time(
            lambda s=scenario: run_scenario(config, "era", s), repeats))
        wind = scenario.wind()
        by_duration["simulate"].append(best_time(lambda w=wind, d=duration: simulate(
            model, 35.0, d, x0, wind=w.samples, settings=SimulationSettings()), repeats))
        numpy_time = None
        if duration <= (60.0 if quick else 300.0):  # its Python loop: 9 ms per simulated s
            numpy_time = best_time(lambda w=wind: numpy_rk4(rhs, x0, w.t, w.u, 35.0), 1)
        by_duration["numpy_rk4"].append(numpy_time)
    by_duration["ratio_numpy_to_simulate"] = [
        None if n is None else n / t for n, t in zip(by_duration["numpy_rk4"],
                                                      by_duration["simulate"], strict=True)]
    for key in ("scenario", "simulate", "numpy_rk4"):
        by_duration[f"exponent_{key}"] = growth_exponent(durations, by_duration[key])

    stations_list = SCENARIO_STATIONS[:2] if quick else SCENARIO_STATIONS
    span_duration = 30.0 if quick else 120.0
    with tempfile.TemporaryDirectory() as tmp:
        span = point_damper(span_benchmark_config(tmp, 4))
    models = tuple(ersa.build_model(span, d, turbulence="modal") for d in (None, "era"))
    by_stations: dict = {"stations": list(stations_list), "duration_s": span_duration,
                         "modes": span.structure.n_modes, "scenario": [], "field": [],
                         "field_cholesky": []}
    for n in stations_list:
        x = np.linspace(0.0, span.structure.span, n)
        span_scenario(span, models, x, span_duration)  # compiles
        by_stations["scenario"].append(best_time(
            lambda x=x: span_scenario(span, models, x, span_duration), repeats))
        for key, method in (("field", "markov"), ("field_cholesky", "cholesky")):
            if method == "cholesky" and n > CHOLESKY_STATIONS:
                by_stations[key].append(None)
                continue
            by_stations[key].append(best_time(lambda x=x, m=method: generate_field(
                35.0, 0.05, span_duration, 0.02, x, 1,
                FieldSettings(components=("u", "w"), method=m)), repeats))
    by_stations["ratio_cholesky_to_field"] = [
        None if c is None else c / f
        for c, f in zip(by_stations["field_cholesky"], by_stations["field"], strict=True)]
    for key in ("scenario", "field", "field_cholesky"):
        by_stations[f"exponent_{key}"] = growth_exponent(stations_list, by_stations[key])
    return {"by_duration": by_duration, "by_stations": by_stations}


def scenario_benchmarks(config: Config, results: dict, quick: bool, repeats: int) -> None:
    """(b2) and (q) into ``results``."""
    # 34 records × 3 dampers: the 100 scenarios of (b), a Monte Carlo's size; 6 records
    # (18 scenarios, 0.2 s of work) left the fork and hand-over 6 % of the batch
    batch = scenario_batch(config, 30.0 if quick else 300.0, 2 if quick else 34,
                           1 if quick else 3)
    results["scenario_batch"] = batch
    results["two_core_ceiling"] = two_core_ceiling()
    results["times"]["scenario_batch_sequential"] = batch["sequential"]
    results["times"]["scenario_batch_threads"] = batch["threads_2"]
    results["times"]["scenario_batch_processes"] = batch["processes_2"]
    # the way the library batches by default, against sequential in the same rounds
    results["ratios"]["scenario_batch_speedup"] = batch[batch["default"]]["speedup"]
    results["ratios"]["scenario_threads_speedup"] = batch["threads"]["speedup"]
    results["ratios"]["scenario_processes_speedup"] = batch["processes"]["speedup"]
    results["analysis_batches"] = analysis_batches(config, 30.0 if quick else 300.0,
                                                   1 if quick else 2)
    results["scenario_growth"] = scenario_growth(config, quick, repeats)


def _fmt_times(seconds) -> str:
    return ", ".join("–" if t is None else f"{1e3 * t:.0f}" for t in seconds) + " ms"


def _fmt_exponent(p: float | None) -> str:
    return "–" if p is None else f"{p:.2f}"


def batch_report(results: dict) -> list[str]:
    """The lines of (b2)."""
    b, r = results["scenario_batch"], results["ratios"]
    a = results.get("analysis_batches")
    lines = [
        f"(b2) {b['scenarios']} scenarios (3 dampers x wind records), load {b['load_before']}"
        f" -> {b['load_after']}, rounds at loads "
        + ", ".join(f"{x['load']:.1f}" for x in b["rounds"]) + ":"]
    for way in WAYS:
        w = b[way]
        lines.append(
            f"    {way}: {w['best']['wall']:.3f} s against sequential "
            f"{w['sequential']['wall']:.3f} s, best against best ({w['speedup']:.2f}x; "
            f"rounds median {w.get('speedup_median', w['speedup']):.2f}x, "
            f"{w['speedup_min']:.2f}-{w['speedup_max']:.2f}x; target >= 1.8x), CPU "
            f"{w['best']['cpu']:.3f} s + children {w['best']['children_cpu']:.3f} s against "
            f"{w['sequential']['cpu']:.3f} s: CPU-time bound {w['cpu_bound']:.2f}x (median;"
            f" rounds {min(w['cpu_bounds']):.2f}-{max(w['cpu_bounds']):.2f}x); "
            f"identical: {w['identical']}")
    if results.get("two_core_ceiling"):
        c = results["two_core_ceiling"]
        lines.append(
            "    the machine's own 2-process ceiling (same kernel alone, then two at once): "
            f"compute-bound {c['compute']['ceiling']:.2f}x, memory-bound "
            f"{c['memory']['ceiling']:.2f}x ({c['memory']['alone_cpu']:.3f} s alone, "
            f"{c['memory']['concurrent_cpu']:.3f} s each at once)"
            + ("" if "faults" not in c else
               f", fresh pages {c['faults']['ceiling']:.2f}x ("
               f"{1e6 * c['faults']['alone_cpu'] / c['faults']['pages']:.1f} us a page alone)"))
    if b.get("split"):
        s = b["split"]
        lines.append(
            f"    processes, per share (median of the rounds): this process "
            f"{s['shares_cpu'][0]:.3f} s CPU ({s['shares_faults'][0]:.0f} page faults), the "
            f"child {s['shares_cpu'][1]:.3f} s ({s['shares_faults'][1]:.0f}): ratio "
            f"{s['share_ratio']:.3f}; fork {1e3 * s['fork_cpu']:.1f} ms CPU; sequential CPU "
            f"over the larger share {s['shares_bound']:.2f}x")
    if b.get("sequential_kernel"):
        k = b["sequential_kernel"]
        lines.append(
            f"    sequential, in the kernel (median of the rounds): {k['sys']:.3f} s of "
            f"{k['cpu']:.3f} s CPU, {k['faults']:.0f} page faults (a fresh page: 3-5 us on "
            "this VM; the results' own pages are most of them)")
    lines += [
        f"    chosen by {b['chosen_by']}: {b['chosen']}; the library's default: "
        f"{b['default']} (scenario_batch_speedup {r['scenario_batch_speedup']:.2f}x)",
        f"    CPU in the compiled steps (no GIL) {100 * b['compiled_share']:.0f} % of the "
        f"sequential run's: threads at most {b['amdahl_2_threads']:.2f}x by Amdahl "
        "(load-independent)"]
    if a:
        lines.append("    batched analyses (wall against sequential; CPU-time bound):")
        for name, t in a["best"].items():
            bound = a["cpu_bound"][name]
            lines.append(f"      {name}: {t['wall']:.3f} s ({a['speedup'][name]:.2f}x; "
                         f"{'-' if bound is None else f'{bound:.2f}x'}), CPU {t['cpu']:.3f}"
                         f" s + children {t['children_cpu']:.3f} s")
        lines.append(f"      identical: {a['identical']}; loads {a['loads']}")
    return lines


def scenario_report(results: dict) -> list[str]:
    """The lines of (b2) and (q)."""
    if "scenario_batch" not in results:
        return []
    d = results["scenario_growth"]["by_duration"]
    s = results["scenario_growth"]["by_stations"]
    ratios = ", ".join("–" if x is None else f"{x:.0f}x" for x in d["ratio_numpy_to_simulate"])
    return batch_report(results) + [
        "(q) growth of a scenario",
        f"    ERA scenario at {', '.join(f'{x:g}' for x in d['duration_s'])} s: "
        f"{_fmt_times(d['scenario'])} (exponent {_fmt_exponent(d['exponent_scenario'])})",
        f"      one run {_fmt_times(d['simulate'])} "
        f"(exponent {_fmt_exponent(d['exponent_simulate'])}); numpy RK4 "
        f"{_fmt_times(d['numpy_rk4'])} (exponent {_fmt_exponent(d['exponent_numpy_rk4'])}),"
        f" numpy / ersa {ratios}",
        f"    span scenario, {s['modes']} modes, {s['duration_s']:g} s, at "
        f"{', '.join(str(n) for n in s['stations'])} stations: {_fmt_times(s['scenario'])} "
        f"(exponent {_fmt_exponent(s['exponent_scenario'])})",
        f"      field {_fmt_times(s['field'])} (exponent {_fmt_exponent(s['exponent_field'])});"
        f" numpy Cholesky {_fmt_times(s['field_cholesky'])} (exponent "
        f"{_fmt_exponent(s['exponent_field_cholesky'])}), Cholesky / ersa "
        + ", ".join("–" if x is None else f"{x:.1f}x" for x in s["ratio_cholesky_to_field"]),
    ]


if __name__ == "__main__":
    main()
