"""Nonlinear model predictive control (the ``nmpc`` controller type) in the time domain.

Every sample T_s the controller solves, from the measured state x (all states, the RFA
lag states included: the model is the observer), the optimal control problem

    minimise   [w_E · E_deck(x_N) + w_P · Σ ∫ smoothed |W_c| dt] / E_deck(x)
    over       u_0 … u_{N−1}, |u_k| ≤ u_max, |u_k − u_{k−1}| ≤ r_max T_s
    with       x_0 = x, x_{k+1} = F(x_k, u_k, v) (RK4 sub-steps, calm air),

over N = horizon / T_s intervals, with the deck's energy E_deck and Eq. (29)'s |W_c| of
:mod:`ersa.sim.openloop` (the interval of the optimal-control bound, :mod:`ersa.bound`).
With ``terminal_cost = "lyapunov"``, w_E multiplies ∫_0^T E_deck dt (trapezoid on the
samples) + ½ x_N' P x_N instead of E_deck(x_N): P (:func:`terminal_matrix`) is the
fallback law's cost-to-go of the deck's energy on its linearised closed loop at the speed,
a parameter of the problem like x, so a short horizon prices the whole decay.
The states are eliminated (single shooting): every iterate is a trajectory of the model,
so an iterate stopped by the iteration budget is still admissible. The problem is built
once per model as one CasADi ``nlpsol`` (IPOPT, limited-memory BFGS: the exact Hessian of
ERA's arms is ~50× the interval itself) whose parameters are x, v, u_{−1} and E_deck(x);
each sample reuses it, warm-started from the previous solution shifted by one interval
(primal and dual), within a fixed iteration budget. The first input is applied and held
(zero-order hold) on the plant, stepped by the compiled RK4 of
:func:`ersa.sim.openloop.held_interval` with the wind, if any, that the prediction does
not know.

A sample falls back to the damper's linear law (the controller's ``fallback``, clipped
to the limits) when IPOPT fails (or its iterate is not finite or breaks the rate limit);
the fallbacks are counted. The solve times are measured (wall and CPU) and reported
against the sample time, with the machine they were measured on.
"""

from __future__ import annotations

import math
import os
import platform
import time
import weakref
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ersa.controllers import ModelPredictive
from ersa.errors import SimulationError
from ersa.models.system import BridgeModel
from ersa.sim.openloop import deck_energy, has_input_power, held_interval, interval_function
from ersa.sim.result import SimulationResult

__all__ = ["NMPC", "deck_energy_matrix", "hardware", "is_nmpc", "nmpc_controller",
           "simulate_nmpc", "terminal_matrix"]

_ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_BUDGET = ("Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded")
_DEFECT = 1e-6
"""Largest violation of the rate limit (normalised input per sample) of an iterate that
stops at its budget and is still applied (every iterate of the problem is a trajectory
of the model, so the budget alone is no failure)."""

_PROBLEMS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def is_nmpc(model: BridgeModel) -> bool:
    """Whether the model's damper is controlled by NMPC."""
    return model.damper is not None and isinstance(model.damper.controller, ModelPredictive)


def hardware() -> str:
    """The machine the solve times were measured on (CPU model, cores, load average)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load = f", load average {os.getloadavg()[0]:.1f}"
    except OSError:
        load = ""
    return f"{cpu}, {os.cpu_count()} cores{load}"


@dataclass(frozen=True, eq=False)
class NMPC:
    """The NMPC problem of one model, built once (:func:`nmpc_controller`).

    Attributes
    ----------
    solver, cold_solver : casadi.Function
        ``nlpsol`` with parameters p = (x, v, u_prev / u_max, E_deck(x), vec P) and the
        normalised inputs u / u_max (interval-major) as variables: the warm one with the
        budget ``max_iterations``, the cold one (first sample, after a fallback) 5× it.
    max_input : numpy.ndarray
        |u_i| bounds [input unit] (the hard constraints).
    max_jump : numpy.ndarray or None
        Largest change of the normalised input per sample (the rate limit), or None.
    """

    model: BridgeModel
    controller: ModelPredictive
    solver: ca.Function
    cold_solver: ca.Function
    max_input: np.ndarray
    max_jump: np.ndarray | None
    lbg: np.ndarray
    ubg: np.ndarray
    interval: ca.Function

    @property
    def n_intervals(self) -> int:
        return self.controller.n_intervals

    def split(self, w: np.ndarray) -> np.ndarray:
        """The normalised inputs (m, N) of a decision vector (interval-major)."""
        m, N = len(self.model.input_names), self.n_intervals
        return np.asarray(w, dtype=float).ravel().reshape(N, m).T

    def fallback_input(self, x: np.ndarray, previous: np.ndarray) -> np.ndarray:
        """The linear law at x within the limits (and the rate limit from ``previous``),
        normalised by ``max_input``."""
        s = np.asarray(self.model.control(x), dtype=float).ravel() / self.max_input
        s = np.clip(s, -1.0, 1.0)
        if self.max_jump is not None:
            s = np.clip(s, previous - self.max_jump, previous + self.max_jump)
        return s

    def guess(self, x: np.ndarray, speed: float, previous: np.ndarray) -> np.ndarray:
        """A first guess: the fallback law, held per interval, along its own prediction
        from x (zero input without one)."""
        e0 = _energy(self.model, x)
        state, s, inputs = np.asarray(x, dtype=float), previous, []
        for _ in range(self.n_intervals):
            s = self.fallback_input(state, s)
            inputs.append(s)
            nxt = np.asarray(self.interval(state, s * self.max_input, speed,
                                           e0 / self.controller.sample_time)[0]).ravel()
            state = nxt if np.all(np.isfinite(nxt)) else state
        return np.concatenate(inputs)


def _energy(model: BridgeModel, x: np.ndarray) -> float:
    return deck_energy(np.asarray(x, dtype=float), model.state_names, model.section)


def _limits(model: BridgeModel, controller: ModelPredictive) -> tuple[np.ndarray,
                                                                     np.ndarray | None]:
    m = len(model.input_names)
    actuator = model.actuator
    own = None if actuator is None else actuator.bound("max_input", m)
    given = None if controller.max_input is None else (
        controller.max_input * m if len(controller.max_input) == 1 else controller.max_input)
    # the tighter of the actuator's and the controller's (a controller may keep a margin
    # below its actuator), else the damper's stated limit (Damper.input_limits)
    limit = tuple(min(a, b) for a, b in zip(own, given, strict=True)) if own and given \
        else own or given or model.damper.input_limits(model.section)
    if None in limit:
        raise SimulationError(f"{model.damper_name}: nmpc needs a bound of |u| "
                              f"[{', '.join(model.damper.input_units)}]: give the "
                              "controller's max_input or the actuator's", "max_input")
    rate = None if actuator is None else actuator.bound("max_rate", m)
    if actuator is not None:
        extra = [name for name in ("delay", "time_constant", "sample_time", "max_stroke")
                 if getattr(actuator, name) is not None] + \
            (["sensor_noise"] if actuator.sensor_noise else [])
        if extra:
            raise SimulationError(f"{model.damper_name}: nmpc takes the actuator's max_input "
                                  f"and max_rate only, not {', '.join(extra)}", extra[0])
    limit = np.asarray(limit, dtype=float)
    jump = None if rate is None else np.asarray(rate, dtype=float) * controller.sample_time \
        / limit
    return limit, jump


def nmpc_controller(model: BridgeModel) -> NMPC:
    """The NMPC problem of ``model`` (its damper's ``nmpc`` controller), built once."""
    if not is_nmpc(model):
        raise SimulationError(f"{model.damper_name} has no nmpc controller")
    if model in _PROBLEMS:
        return _PROBLEMS[model]
    c: ModelPredictive = model.damper.controller
    if model.modal is not None:
        raise SimulationError("nmpc works on section models; this one is a span")
    limit, jump = _limits(model, c)
    if c.control_power > 0 and not has_input_power(model):
        raise SimulationError(f"{model.damper_name}: its control power needs the rate of its "
                              "inputs, which held inputs do not have; set weights."
                              "control_power = 0", "weights.control_power")
    n, m, N = model.n_states, len(model.input_names), c.n_intervals
    F = interval_function(model, c.sample_time, c.substeps)
    # single shooting on the inputs alone: every iterate is a trajectory of the model, so
    # one stopped at its budget is still admissible (multiple shooting's iterates are not,
    # and its Gauss-Newton iterations left defects of O(1) after 75 iterations on ERA)
    S = ca.SX.sym("S", m, N)
    x0, v, s_prev, e0 = ca.SX.sym("x0", n), ca.SX.sym("v"), ca.SX.sym("s_prev", m), \
        ca.SX.sym("e0")
    lyapunov = c.terminal_cost == "lyapunov"
    P = ca.SX.sym("P", n, n) if lyapunov else ca.SX(0, 1)
    state, work, integral = x0, 0, 0
    before = deck_energy(x0, model.state_names, model.section)
    for k in range(N):
        state, w_k = F(state, ca.DM(limit) * S[:, k], v, e0 / c.sample_time)
        work += w_k
        after = deck_energy(state, model.state_names, model.section)
        # trapezoid on the sample nodes: E_deck is smooth on T_s (it moves by the work
        # of the flow and the damper, not by the deck's own exchange of h and alpha)
        integral += c.sample_time / 2 * (before + after)
        before = after
    deck = integral + 0.5 * ca.bilin(P, state, state) if lyapunov else before
    objective = (c.deck_energy * deck + c.control_power * work) / e0
    g, lbg, ubg = [], [], []
    if jump is not None:
        g.append(ca.vec(ca.horzcat(S[:, :1] - s_prev, S[:, 1:] - S[:, :-1])))
        lbg.append(-np.tile(jump, N))
        ubg.append(np.tile(jump, N))
    nlp = {"x": ca.vec(S), "p": ca.vertcat(x0, v, s_prev, e0, ca.vec(P)), "f": objective,
           "g": ca.vertcat(*g) if g else ca.SX(0, 1)}
    lbg, ubg = (np.concatenate(lbg), np.concatenate(ubg)) if g else (np.zeros(0),
                                                                     np.zeros(0))
    # limited-memory BFGS: the exact Hessian of the arms' dynamics is ~50x the interval
    # itself (776 000 SX nodes against 14 700 for 10 sub-steps), too dear per sample
    ipopt = {"print_level": 0, "sb": "yes", "tol": 1e-8, "acceptable_tol": 1e-5,
             "acceptable_iter": 2, "hessian_approximation": "limited-memory"}
    common = {"print_time": False, "error_on_fail": False}
    solver = ca.nlpsol("nmpc", "ipopt", nlp, {
        **common,
        "ipopt": {**ipopt, "max_iter": c.max_iterations, "warm_start_init_point": "yes",
                  "warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6,
                  "mu_init": 1e-5}})
    cold = ca.nlpsol("nmpc_cold", "ipopt", nlp, {
        **common, "ipopt": {**ipopt, "max_iter": 5 * c.max_iterations}})
    problem = NMPC(model, c, solver, cold, limit, jump, lbg, ubg, F)
    _PROBLEMS[model] = problem
    return problem


def deck_energy_matrix(model: BridgeModel) -> np.ndarray:
    """Q with E_deck(x) = ½ x' Q x [J/m] (the deck's energy is a quadratic form of x)."""
    x = ca.SX.sym("x", model.n_states)
    energy = deck_energy(x, model.state_names, model.section)
    return np.array(ca.Function("deck_hessian", [x], [ca.hessian(energy, x)[0]])(
        np.zeros(model.n_states)), dtype=float)


def terminal_matrix(model: BridgeModel, wind_speed: float) -> np.ndarray:
    """P of the terminal cost ½ x' P x: the linear law's cost-to-go ∫_0^∞ E_deck dt [J s/m].

    P solves A' P + P A + Q = 0 (:func:`scipy.linalg.solve_continuous_lyapunov`), with A
    the closed loop of the damper's linear law (the NMPC's fallback) linearised at rest at
    ``wind_speed`` [m/s] (:func:`ersa.models.linear.closed_loop`) and Q the deck's energy
    (:func:`deck_energy_matrix`): along ẋ = A x, d(½ x' P x)/dt = −E_deck.

    Raises
    ------
    SimulationError
        When that closed loop is not asymptotically stable (the integral is infinite).
    """
    from scipy.linalg import solve_continuous_lyapunov

    from ersa.models.linear import closed_loop

    A = closed_loop(model, float(wind_speed))[0]
    growth = float(np.max(np.linalg.eigvals(A).real))
    if not growth < 0:
        law = "fallback law's" if model.damper.controller.fallback is not None else \
            "zero input's (no fallback law)"
        raise SimulationError(
            f"{model.damper_name}: controller.terminal_cost = \"lyapunov\" needs the {law} "
            f"linearised closed loop to be stable at {wind_speed:g} m/s; its largest "
            f"Re(lambda) is {growth:.3g} 1/s (give a stabilising fallback or terminal_cost = "
            f"\"none\")", "terminal_cost")
    P = solve_continuous_lyapunov(A.T, -deck_energy_matrix(model))
    return 0.5 * (P + P.T)


def _shift(values: np.ndarray, m: int) -> np.ndarray:
    """Interval-major values shifted by one interval, the last one repeated."""
    values = np.asarray(values, dtype=float).ravel()
    return np.concatenate([values[m:], values[-m:]]) if values.size else values


def simulate_nmpc(model: BridgeModel, wind_speed: float, duration: float, x0: np.ndarray,
                  wind_half: np.ndarray | None, dt: float,
                  bounds: np.ndarray) -> SimulationResult:
    """One run of the NMPC loop on the plant (called by :func:`ersa.simulate`).

    Parameters
    ----------
    wind_speed, duration : float
        Mean wind speed [m/s] and length of the run [s] (rounded up to whole samples).
    x0 : numpy.ndarray
        Initial state.
    wind_half : numpy.ndarray, optional
        Wind fluctuation (n_half, n_wind) at the half steps of the plant's step, or None.
    dt : float
        Plant step [s]; the sample time must be a whole number of it.
    bounds : numpy.ndarray
        |state| bounds of divergence, one per state.

    Returns
    -------
    SimulationResult
        With ``controller`` the figures of the loop: samples, fallbacks, the solve times
        (median and largest wall time, median CPU time) against the sample time,
        ``real_time`` (median below the sample time) and ``hardware``.
    """
    problem = nmpc_controller(model)
    c = problem.controller
    steps = int(round(c.sample_time / dt))
    if steps < 1 or abs(c.sample_time / dt - steps) > 1e-9 * steps:
        raise SimulationError(f"the sample time {c.sample_time:g} s is not a whole number "
                              f"of steps dt = {dt:g} s", "dt")
    samples = int(math.ceil(duration / c.sample_time - 1e-9))
    chunk = held_interval(model, dt, steps)
    m = len(model.input_names)
    terminal = terminal_matrix(model, wind_speed).ravel(order="F") \
        if c.terminal_cost == "lyapunov" else np.zeros(0)
    state = np.asarray(x0, dtype=float).ravel()
    previous = np.zeros(m)
    states, applied = [state[None, :]], []
    walls, cpus, fallbacks, statuses = [], [], 0, {}
    warm = None
    diverged = False
    calm = np.zeros((model.n_wind, 2 * steps + 1))
    for k in range(samples):
        e0 = _energy(model, state)
        p = np.concatenate([state, [wind_speed], previous, [max(e0, 1e-12)], terminal])
        solver = problem.solver if warm is not None else problem.cold_solver
        x_init = warm["x"] if warm is not None else problem.guess(state, wind_speed, previous)
        args = {"x0": x_init, "p": p, "lbg": problem.lbg, "ubg": problem.ubg,
                "lbx": -np.ones(m * problem.n_intervals), "ubx": np.ones(m * problem.n_intervals)}
        if warm is not None:
            args.update(lam_x0=warm["lam_x"], lam_g0=warm["lam_g"])
        wall, cpu = time.perf_counter(), time.process_time()
        sol = solver(**args)
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
        status = solver.stats()["return_status"]
        statuses[status] = statuses.get(status, 0) + 1
        w = np.asarray(sol["x"], dtype=float).ravel()
        g = np.asarray(sol["g"], dtype=float).ravel()
        defect = float(np.max(np.abs(g - np.clip(g, problem.lbg, problem.ubg)))) if g.size \
            else 0.0
        good = bool(np.all(np.isfinite(w)) and np.isfinite(float(sol["f"]))) and (
            status in _ACCEPTED or (status in _BUDGET and defect <= _DEFECT))
        if good:
            s = np.clip(w[:m], -1.0, 1.0)
            warm = {"x": _shift(w, m), "lam_x": _shift(np.asarray(sol["lam_x"]).ravel(), m),
                    "lam_g": _shift(np.asarray(sol["lam_g"]).ravel(), m)}
        else:
            s = problem.fallback_input(state, previous)
            fallbacks += 1
            warm = None  # the next sample starts cold from the linear law
        previous = s
        u = s * problem.max_input
        W = calm if wind_half is None else \
            wind_half[2 * k * steps:2 * (k + 1) * steps + 1].T
        if W.shape[1] < 2 * steps + 1:  # the run's last partial sample
            W = np.hstack([W, np.repeat(W[:, -1:], 2 * steps + 1 - W.shape[1], axis=1)])
        X = np.asarray(chunk(state, u, wind_speed, W)).reshape(model.n_states, -1).T
        bad = ~np.all(np.isfinite(X), axis=1) | np.any(np.abs(X) > bounds, axis=1)
        if bad.any():
            first = int(np.argmax(bad))
            X = X[:first + (1 if np.all(np.isfinite(X[first])) else 0)]
            diverged = True
        states.append(X)
        applied.append(u)
        if diverged:
            break
        state = X[-1]
    states = np.vstack(states)
    states = states[:min(states.shape[0], int(round(duration / dt)) + 1)]
    # the input applied from each sample on: sample j // steps (the last one at the end)
    held = np.array(applied)[np.minimum(np.arange(states.shape[0]) // steps, len(applied) - 1)]
    y = _outputs(model, states, held, wind_half, wind_speed, dt)
    t = dt * np.arange(states.shape[0])
    wall = np.asarray(walls)
    figures = {"type": "nmpc", "horizon": c.horizon, "intervals": c.n_intervals,
               "terminal_cost": c.terminal_cost, "samples": len(walls), "fallbacks": fallbacks,
               "statuses": statuses, "sample_time": c.sample_time,
               "median_solve_s": float(np.median(wall)), "max_solve_s": float(np.max(wall)),
               "median_cpu_s": float(np.median(cpus)),
               "real_time": bool(np.median(wall) < c.sample_time),
               "hardware": hardware(), "max_input": problem.max_input.tolist()}
    return SimulationResult(time=t, states=states, state_names=model.state_names, outputs=y,
                            output_names=model.output_names, wind_speed=float(wind_speed),
                            diverged=diverged, t_diverged=float(t[-1]) if diverged else None,
                            damper=model.damper_name, units=model.units, controller=figures)


def _outputs(model: BridgeModel, states: np.ndarray, u: np.ndarray,
             wind_half: np.ndarray | None, speed: float, dt: float) -> np.ndarray:
    """The model's outputs at the applied inputs (``outputs_open``)."""
    n = states.shape[0]
    m = len(model.input_names)
    if wind_half is None:
        w = np.zeros((n, model.n_wind))
    else:
        w = wind_half[::2][:n]
        if w.shape[0] < n:
            w = np.vstack([w, np.repeat(w[-1:], n - w.shape[0], axis=0)])
    rate = np.gradient(w, dt, axis=0) if n > 1 else np.zeros_like(w)
    if model.outputs_open is not None:
        y = np.asarray(model.outputs_open.map(n)(states.T, u.T, w.T, rate.T, speed)).T
    else:  # the law's power is not the applied inputs' (openloop.has_input_power)
        y = np.asarray(model.outputs.map(n)(states.T, w.T, rate.T, speed)).T
        y[:, model.output_names.index("power")] = np.nan
    y = np.atleast_2d(y)
    y[:, :m] = u  # the applied inputs, not the law at x
    return y
