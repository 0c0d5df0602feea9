"""Time integration of a :class:`~ersa.models.BridgeModel` with CasADi.

Two integrators sit behind one interface: the paper's classic fixed-step RK4
(Section 3.2), one step ``Function`` chained with ``mapaccum``, and CasADi's adaptive
CVODES. Both march in chunks so a run that flutters stops soon after it leaves the
divergence bounds, and the model's functions are built once per model and step.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ersa.controllers import ModelPredictive
from ersa.errors import SimulationError, raise_if_interrupted
from ersa.models.linear import closed_loop, jacobians
from ersa.models.system import BridgeModel
from ersa.numerics import reused_heap, single_threaded_blas, without_huge_pages
from ersa.sim.actuated import (
    actuated_step,
    actuation_plan,
    actuator_figures,
    actuator_output_names,
)
from ersa.sim.compiled import compile_function, external_function, jit_enabled
from ersa.sim.result import SimulationResult
from ersa.workers import can_fork, fork_map, result_array

WindInput = None | Callable[[np.ndarray], np.ndarray] | tuple[np.ndarray, np.ndarray]
"""Wind fluctuation v(t) [m/s]: none, a function of time, or samples ``(t, u)``; for a
model of several wind channels (``model.wind_names``) u and the function's values have
one column per channel."""


@dataclass(frozen=True)
class SimulationSettings:
    """How to integrate.

    Parameters
    ----------
    dt : float
        Step of RK4, and output interval of both integrators [s].
    integrator : {"rk4", "cvodes"}
    bounds : mapping
        A run has diverged once |state| exceeds its bound (states not named are bounded
        by ``default_bound``); non-finite values always count.
    chunk_seconds : float
        Length of the chunks between divergence checks [s].
    rtol, atol : float
        CVODES tolerances.
    compiled : bool
        Generate C for the step (or the CVODES right-hand side) and the outputs, and
        compile it once (:mod:`ersa.sim.compiled`); False keeps CasADi's virtual machine.
    threads : int
        Workers of a batch (:func:`simulate_batch`, :func:`ersa.run_scenarios`): threads
        or processes, as ``parallel`` says; 1 runs it one run after the other.
    parallel : {"auto", "processes", "threads"}
        How a batch shares its workers (:func:`map_runs`): forked processes, this one
        taking a share (:func:`ersa.workers.fork_map`), or threads; the results are the
        same bit for bit. "auto" (the default, :attr:`resolved_parallel`) takes threads
        for compiled RK4, whose steps release the GIL, and processes otherwise (CVODES,
        CasADi's virtual machine), as ``ersa bench`` (b) measured to pay
        (benchmarks/README.md: on 2 cores, 100 runs of 300 s, threads 1.89-2.41x over a
        loop of runs in the rounds' medians, processes 1.69-2.19x);
        :func:`ersa.run_scenarios` forks under "auto", since its winds and criteria hold
        the GIL (:func:`ersa.scenarios.scenario_parallel`).
    """

    dt: float = 0.02
    integrator: str = "rk4"
    bounds: Mapping[str, float] = field(default_factory=lambda: {"alpha": 1.0, "h": 20.0})
    default_bound: float = 1e6
    chunk_seconds: float = 30.0
    rtol: float = 1e-9
    atol: float = 1e-11
    compiled: bool = True
    threads: int = 2
    parallel: str = "auto"

    def __post_init__(self) -> None:
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise SimulationError(f"dt must be positive, got {self.dt}", "dt")
        if self.integrator not in ("rk4", "cvodes"):
            raise SimulationError(f"integrator must be rk4 or cvodes, got {self.integrator!r}",
                                  "integrator")
        if self.parallel not in PARALLEL:
            raise SimulationError(f"parallel must be {' or '.join(PARALLEL)}, got "
                                  f"{self.parallel!r}", "parallel")
        if isinstance(self.threads, bool) or not isinstance(self.threads, int) \
                or self.threads < 1:
            raise SimulationError(f"threads must be a whole number of at least 1, got "
                                  f"{self.threads!r}", "threads")

    @property
    def resolved_parallel(self) -> str:
        """The way a batch runs: ``parallel``, or for "auto" "threads" where the steps are
        compiled RK4 (the GIL released in each call) and "processes" otherwise."""
        if self.parallel != "auto":
            return self.parallel
        return "threads" if self.integrator == "rk4" and self.compiled and jit_enabled() \
            else "processes"


PARALLEL = ("auto", "processes", "threads")
"""The ways a batch shares its workers (:attr:`SimulationSettings.parallel`)."""


MAX_WIND_SPEED = 1e4
"""Fastest mean wind speed of a run or a linearisation [m/s] (a hundred times any gust
measured: beyond it the aerodynamic terms overflow the analyses)."""
MAX_INITIAL = 1000.0
"""Largest |value| of an initial state (m, rad or their rates)."""
MAX_STEPS = 10_000_000
"""Most output steps of one run (a 300 s run at dt = 0.02 s has 15 000): every step keeps
the states and outputs, so ten million are already gigabytes."""

_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _cached(model: BridgeModel, key: tuple, build: Callable[[], Any]) -> Any:
    per_model = _CACHE.setdefault(model, {})
    if key not in per_model:
        per_model[key] = build()
    return per_model[key]


def rk4_step(model: BridgeModel, dt: float) -> ca.Function:
    """One classic RK4 step with the outputs at its start.

    ``step(x, w, v) -> (x_next, y)`` with w = (v(t), v(t + dt/2), v(t + dt), v̇(t)) and y
    the model's outputs at (x, t); sharing k1 = f(x) with them makes the outputs almost free.
    """
    def build() -> ca.Function:
        x = ca.SX.sym("x", model.n_states)
        m = model.n_wind
        w = ca.SX.sym("w", 4 * m)
        v = ca.SX.sym("v")
        f = model.rhs
        k1 = f(x, w[0:m], v)
        k2 = f(x + dt / 2 * k1, w[m:2 * m], v)
        k3 = f(x + dt / 2 * k2, w[m:2 * m], v)
        k4 = f(x + dt * k3, w[2 * m:3 * m], v)
        return ca.Function("rk4_step", [x, w, v],
                           [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4),
                            model.outputs(x, w[0:m], w[3 * m:4 * m], v)], {"cse": True})
    return _cached(model, ("rk4", dt), build)


def _step(model: BridgeModel, dt: float) -> ca.Function:
    """The RK4 step of the model: through its actuator where it has one."""
    if model.actuator is None:
        return rk4_step(model, dt)
    return _cached(model, ("rk4-actuated", dt), lambda: actuated_step(
        model, actuation_plan(model, dt)))


def _chunk_function(model: BridgeModel, settings: SimulationSettings, steps: int):
    """``chunk(x0, W, v) -> (X, Y)``: ``steps`` steps from x0; X holds the states after each
    step, Y the outputs before it.

    RK4 chains one step with ``mapaccum`` (a loop in the generated C, never an unrolled
    horizon), compiled by :func:`~ersa.sim.compiled.compile_function`; CVODES integrates
    the compiled right-hand side (and returns X only).
    """
    compiled = settings.compiled and jit_enabled()
    if settings.integrator == "rk4":
        return _cached(model, ("rk4-chunk", settings.dt, steps, compiled), lambda: (
            compile_function(_step(model, settings.dt).mapaccum("rk4_chunk", steps, 1),
                             settings.compiled)))
    if model.actuator is not None:
        raise SimulationError("a damper with an actuator is simulated by rk4 only "
                              "(docs/actuators.md)")

    def build() -> ca.Function:
        rhs = external_function(model.rhs, (model.rhs.jacobian(),)) if settings.compiled \
            else model.rhs
        x, w = ca.MX.sym("x", model.n_states), ca.MX.sym("w", model.n_wind)
        v = ca.MX.sym("v")
        grid = settings.dt * np.arange(1, steps + 1)
        return ca.integrator("cvodes_chunk", "cvodes",
                             {"x": x, "u": w, "p": v, "ode": rhs(x, w, v)}, 0.0, grid,
                             {"abstol": settings.atol, "reltol": settings.rtol,
                              "max_num_steps": 100000,
                              # a run that blows up is reported as diverged, once; CasADi
                              # would warn at every failed evaluation (10^5 lines)
                              "show_eval_warnings": False, "disable_internal_warnings": True})
    return _cached(model, ("cvodes-chunk", settings.dt, steps, settings.rtol, settings.atol,
                           compiled), build)


def _outputs_function(model: BridgeModel, settings: SimulationSettings, samples: int):
    """The model's outputs at ``samples`` states at once (a compiled loop)."""
    compiled = settings.compiled and jit_enabled()
    return _cached(model, ("outputs", samples, compiled), lambda: compile_function(
        model.outputs.map(samples), settings.compiled))


def _evaluate_outputs(model: BridgeModel, settings: SimulationSettings, states: np.ndarray,
                      w: np.ndarray, w_rate: np.ndarray, speed: float, block: int
                      ) -> np.ndarray:
    """Outputs (n, n_y) of states (n, n_x), in blocks of ``block`` samples (the last padded)."""
    n = states.shape[0]
    block = max(1, min(block, n))
    fn = _outputs_function(model, settings, block)
    result = np.empty((n, len(model.output_names)))
    for start in range(0, n, block):
        stop = min(n, start + block)
        pad = block - (stop - start)
        x = np.vstack([states[start:stop], np.repeat(states[stop - 1:stop], pad, axis=0)])
        ws = np.vstack([w[start:stop], np.repeat(w[stop - 1:stop], pad, axis=0)])
        wr = np.vstack([w_rate[start:stop], np.repeat(w_rate[stop - 1:stop], pad, axis=0)])
        y = fn(x.T, ws.T, wr.T, np.full((1, block), speed))[0]
        result[start:stop] = y[:, :stop - start].T
    return result


def _wind_samples(wind: WindInput, times: np.ndarray, channels: int = 1) -> np.ndarray:
    """The wind at ``times``, shape (n, channels)."""
    if wind is None:
        return np.zeros((times.size, channels))
    if callable(wind):
        values = np.asarray(wind(times), dtype=float)
        if values.size != times.size * channels:
            raise SimulationError(f"the wind function must give {channels} value(s) per time")
        return values.reshape(times.size, channels)
    t_wind, u_wind = (np.asarray(a, dtype=float) for a in wind)
    u_wind = u_wind.reshape(u_wind.shape[0], -1) if u_wind.ndim else u_wind
    if t_wind.ndim != 1 or u_wind.ndim != 2 or u_wind.shape != (t_wind.size, channels) \
            or t_wind.size < 2:
        raise SimulationError(f"wind samples must be (t, u): t 1-D, u with {channels} "
                              "column(s), of equal length")
    if times[-1] > t_wind[-1] + 1e-9 or times[0] < t_wind[0] - 1e-9:
        raise SimulationError(f"the wind record covers {t_wind[0]:g}–{t_wind[-1]:g} s, "
                              f"the run needs {times[0]:g}–{times[-1]:g} s")
    return np.column_stack([np.interp(times, t_wind, u_wind[:, c]) for c in range(channels)])


def _first_violation(block: np.ndarray, limits: np.ndarray) -> int | None:
    """Index of the first column of ``block`` (n_states × k) outside the bounds."""
    # the usual case in one contiguous pass over a chunk's states (block is the transpose
    # of C-ordered rows) and one reduction without axis: |x| / limit < 1 after correct
    # rounding means |x| <= limit (division is monotone), and a NaN, an inf, or a ratio
    # that rounds to 1 goes to the exact test below, so the answer is the same
    scaled = np.abs(block.T)
    with np.errstate(divide="ignore", invalid="ignore"):  # a zero or infinite bound
        np.divide(scaled, limits, out=scaled)
    if scaled.max(initial=0.0) < 1.0:
        return None
    peak = np.max(np.abs(block), axis=1, initial=0.0)
    if np.all(np.isfinite(peak) & (peak <= limits)):
        return None
    bad = ~np.all(np.isfinite(block) & (np.abs(block) <= limits[:, None]), axis=0)
    hits = np.flatnonzero(bad)
    return int(hits[0]) if hits.size else None


def _resolve_settings(settings: SimulationSettings | None, dt: float | None,
                      integrator: str | None) -> SimulationSettings:
    settings = settings or SimulationSettings()
    if dt is not None or integrator is not None:
        settings = dataclasses.replace(settings, dt=settings.dt if dt is None else dt,
                                       integrator=integrator or settings.integrator)
    return settings


def simulate(model: BridgeModel, wind_speed: float, duration: float,
             x0: Mapping[str, float] | np.ndarray | None = None, *, wind: WindInput = None,
             settings: SimulationSettings | None = None, dt: float | None = None,
             integrator: str | None = None) -> SimulationResult:
    """Integrate the closed loop from ``x0`` for ``duration`` seconds at mean speed v.

    Parameters
    ----------
    model : BridgeModel
    wind_speed : float
        Mean wind speed v [m/s].
    duration : float
        Length of the run [s].
    x0 : mapping or array, optional
        Initial state, by name (``{"alpha": 0.01}``) or as a full vector; zero otherwise.
    wind : optional
        Wind fluctuation v(t) [m/s] for buffeting (Eq. 21): a function of time or
        samples ``(t, u)``, linearly interpolated. Zero by default (smooth flow).
    settings : SimulationSettings, optional
    dt, integrator : optional
        Shortcuts overriding ``settings.dt`` and ``settings.integrator``.

    Returns
    -------
    SimulationResult
        A diverged run ends at its first sample outside the bounds (the last finite one).

    Examples
    --------
    >>> import ersa
    >>> model = ersa.build_model(ersa.load_config(ersa.example_path()))  # bare deck
    >>> run = ersa.simulate(model, 37.0, 20.0, {"alpha": 0.01})
    >>> run.t_final, run.diverged
    (20.0, False)
    """
    return simulate_batch(model, [wind_speed], duration, [x0], winds=[wind],
                          settings=_resolve_settings(settings, dt, integrator))[0]


def simulate_batch(model: BridgeModel, wind_speeds, duration: float, x0s=None, *,
                   winds=None, settings: SimulationSettings | None = None,
                   dt: float | None = None) -> list[SimulationResult]:
    """Many runs of one model in one call, shared among ``settings.threads`` threads.

    The compiled steps release the GIL, so the threads really run at once.

    Parameters
    ----------
    wind_speeds : sequence of float
        Mean wind speed of each run [m/s].
    x0s : sequence, optional
        Initial state of each run (mapping or vector); zero by default.
    winds : sequence, optional
        Wind fluctuation of each run (see :func:`simulate`).

    Returns
    -------
    list of SimulationResult, in the order of ``wind_speeds``.

    Examples
    --------
    >>> import ersa
    >>> model = ersa.build_model(ersa.load_config(ersa.example_path()))
    >>> runs = ersa.simulate_batch(model, [37.0, 60.0], 300.0, [{"alpha": 0.01}] * 2)
    >>> [run.diverged for run in runs]
    [False, True]
    """
    settings = _resolve_settings(settings, dt, None)
    speeds = np.asarray(wind_speeds, dtype=float).ravel()
    batch = speeds.size
    _check_duration(duration, settings)
    if not np.all(np.isfinite(speeds)) or np.any(speeds < 0) or np.any(speeds > MAX_WIND_SPEED):
        raise SimulationError(f"wind speeds must lie in 0 to {MAX_WIND_SPEED:g} m/s, got "
                              f"{speeds}",
                              "wind_speed")
    x0s = [None] * batch if x0s is None else list(x0s)
    winds = [None] * batch if winds is None else list(winds)
    if len(x0s) != batch or len(winds) != batch:
        raise SimulationError("give one initial state and one wind input per wind speed")
    if _nmpc_model(model):
        return [_nmpc_run(model, float(v), duration, _initial_state(model, x0), wind, settings)
                for v, x0, wind in zip(speeds, x0s, winds, strict=True)]
    if settings.integrator == "rk4":
        _check_step(model, settings.dt, float(np.max(speeds)) if batch else 0.0)
    n_steps, chunk = prepare(model, duration, settings)
    half_times = 0.5 * settings.dt * np.arange(2 * n_steps + 1)
    # the initial states are checked up front; each wind is interpolated by its run's
    # thread (np.interp is a large share of a run's work outside the compiled step)
    runs = [(float(speeds[b]), _initial_state(model, x0s[b]), winds[b]) for b in range(batch)]

    def run(args) -> SimulationResult:
        speed, state, wind = args
        return _run(model, settings, n_steps, chunk, speed, state,
                    _wind_samples(wind, half_times, model.n_wind))
    return map_runs(run, runs, settings, steps=n_steps * batch)


def _nmpc_model(model: BridgeModel) -> bool:
    return model.damper is not None and isinstance(model.damper.controller, ModelPredictive)


def _nmpc_run(model: BridgeModel, speed: float, duration: float, x0: np.ndarray,
              wind: WindInput, settings: SimulationSettings) -> SimulationResult:
    """One run of an NMPC-controlled model (:mod:`ersa.sim.nmpc`), one after another (each
    sample is an IPOPT solve). The plant's RK4 step is the largest one not above ``dt`` that
    divides the sample time."""
    from ersa.sim.nmpc import simulate_nmpc  # the NMPC loop builds on this module's runs

    if settings.integrator != "rk4":
        raise SimulationError("an nmpc controller is simulated by rk4 only", "integrator")
    sample = model.damper.controller.sample_time
    steps = max(1, math.ceil(sample / settings.dt - 1e-9))
    dt = sample / steps
    n_half = 2 * steps * math.ceil(duration / sample - 1e-9) + 1
    times = np.minimum(0.5 * dt * np.arange(n_half), duration)  # the last sample's tail
    half = None if wind is None else _wind_samples(wind, times, model.n_wind)
    bounds = np.array([settings.bounds.get(name, settings.default_bound)
                       for name in model.state_names], dtype=float)
    return simulate_nmpc(model, speed, duration, x0, half, dt, bounds)


FORK_STEPS = 150_000
"""Fewest RK4 steps of a batch (all its runs) that :func:`map_runs` forks processes for:
about 60 ms of work on the 2-DOF deck with ERA (0.4 µs a step). A child costs 5–10 ms to
fork, start and end, and a fork ends OpenBLAS's idle threads, which come back after the
batch and busy-wait some 0.05–0.1 s of CPU on the other core (``ersa bench`` (b2)); a
smaller batch, such as one bisection step of the flutter boundary (5 runs of 300 s),
runs in this process, one run after the other."""


def map_runs(run: Callable, items, settings: SimulationSettings,
             steps: int | None = None) -> list:
    """``[run(item) for item in items]`` on ``settings.threads`` workers, in order either
    way, with the same results bit for bit.

    ``settings.parallel`` chooses the workers (:attr:`SimulationSettings.resolved_parallel`
    for "auto"). ``"processes"``: forked children share the
    items with this process (:func:`ersa.workers.fork_map`); they inherit the built models
    and the inputs, and ``run`` should return only what the caller needs, since its
    results come back by pickling (their arrays through shared memory, not copied).
    ``"threads"``: a thread pool, for compiled RK4 only (whose steps release the GIL; the
    Python around them does not). Where processes cannot be forked (not Linux, inside a
    worker, other threads of the program running) the threads are used; where neither pays, the
    items run one after the other. ``steps``, the RK4 steps of all the items where
    known, keeps a batch smaller than :data:`FORK_STEPS` in this process.

    The models of the runs must be prepared (:func:`prepare`) first: nothing is built
    in a worker.
    """
    items = list(items)
    workers = min(settings.threads, len(items))
    # one BLAS thread throughout, whichever way: the runs' products round alike in this
    # process and in a child (which inherits the limit for its life), and OpenBLAS's
    # second thread, which the fork ends and a change of the limit would start again,
    # busy-waits on no core that a run needs (0.05-0.1 s of CPU after each fork); and
    # no huge pages for the runs' large arrays, which cost more kernel time than they save
    # (ersa.numerics.without_huge_pages), whose memory the heap keeps for the next ones
    # rather than have the kernel zero fresh pages for them (ersa.numerics.reused_heap)
    forked = workers > 1 and settings.resolved_parallel == "processes" and can_fork()
    threaded = workers > 1 and not forked and settings.integrator == "rk4" \
        and settings.compiled and jit_enabled()  # threads also where no fork is possible
    with single_threaded_blas(), without_huge_pages(), reused_heap():
        if forked and (steps is None or steps >= FORK_STEPS):
            return fork_map(run, items, workers)
        if threaded:
            with ThreadPoolExecutor(workers) as pool:
                return list(pool.map(run, items))
        return [run(item) for item in items]


def _check_duration(duration: float, settings: SimulationSettings) -> None:
    """Refuse a duration that is not positive, shorter than dt, or of too many steps."""
    if not (duration > 0 and math.isfinite(duration)):
        raise SimulationError(f"duration must be positive, got {duration}", "duration")
    if settings.dt > duration:
        raise SimulationError(f"the step dt = {settings.dt:g} s exceeds the duration "
                              f"{duration:g} s", "dt")
    if duration / settings.dt > MAX_STEPS:  # checked before any array is allocated
        raise SimulationError(f"duration / dt = {duration / settings.dt:.3g} steps; the limit "
                              f"is {MAX_STEPS:.0e} steps", ("duration", "dt"))


def prepare(model: BridgeModel, duration: float, settings: SimulationSettings
            ) -> tuple[int, int]:
    """Build (and compile) what runs of ``duration`` seconds of ``model`` need, once and
    before any thread needs it: the chunks, the outputs of a last sample, the step check.

    Returns
    -------
    (n_steps, chunk) : the run's steps and the steps of a chunk.
    """
    _check_duration(duration, settings)
    n_steps = max(1, int(round(duration / settings.dt)))
    chunk = max(1, min(n_steps, int(round(settings.chunk_seconds / settings.dt))))
    for steps in {chunk, n_steps % chunk or chunk}:
        _chunk_function(model, settings, steps)
    if settings.integrator == "rk4":
        jacobians(model, "closed")  # of the step check
        if model.actuator is None:
            _outputs_function(model, settings, 1)
    return n_steps, chunk


RK4_REACH = 2.83
"""|λ| dt beyond which RK4 diverges for every direction of λ (its stability region
reaches 2√2 on the imaginary axis and 2.79 on the negative real one)."""


def _check_step(model: BridgeModel, dt: float, speed: float) -> None:
    """Refuse a step that RK4 cannot be stable with: the fastest eigenvalue of the
    linearised model at rest (at the run's speed) times dt beyond :data:`RK4_REACH`. Such
    a run would only report a numerical blow-up as divergence."""
    def build() -> float:
        A = closed_loop(model, speed, np.zeros(model.n_states))[0]
        if not np.all(np.isfinite(A)):
            return math.nan  # the run itself reports what is wrong
        return float(np.max(np.abs(np.linalg.eigvals(A)), initial=0.0))
    # once per model and speed: every scenario of a batch runs at the same speed, and the
    # linearisation and eigenvalues cost about 0.7 ms a run (4 % of a 300 s scenario)
    fastest = _cached(model, ("fastest", float(speed)), build)
    if fastest * dt > RK4_REACH:
        raise SimulationError(f"dt = {dt:g} s is too long for the model's fastest motion "
                              f"(|lambda| = {fastest:.4g} 1/s, {fastest / (2 * math.pi):.4g} Hz): "
                              f"RK4 needs dt < {RK4_REACH / fastest:.3g} s", "dt")


def _run(model: BridgeModel, settings: SimulationSettings, n_steps: int, chunk: int,
         speed: float, state: np.ndarray, w_half: np.ndarray) -> SimulationResult:
    """March one run chunk by chunk, stopping at the first sample outside the bounds."""
    step = settings.dt
    limits = np.array([settings.bounds.get(name, settings.default_bound)
                       for name in model.state_names], dtype=float)
    w = w_half[::2]  # (n, channels)
    w_rate = np.gradient(w, step, axis=0) if w.shape[0] > 1 else np.zeros_like(w)
    # per step: v(t), v(t + dt/2), v(t + dt), v̇(t), each with all channels
    m = model.n_wind
    plan = None if model.actuator is None else actuation_plan(model, step)
    rows = [w_half[0:-1:2], w_half[1::2], w_half[2::2], w_rate[:-1]]
    if plan is not None:  # the actuator's states and exogenous rows (docs/actuators.md)
        if m != 1:
            raise SimulationError("a damper with an actuator takes one wind channel (u); "
                                  f"this model has {m} ({', '.join(model.wind_names)})")
        state = plan.initial_state(model, state)
        rows.append(plan.exogenous(n_steps).T)
        limits = np.concatenate([limits, np.full(plan.n_states - plan.n_plant, np.inf)])
    # column-major, so that a chunk's columns are the contiguous block the compiled step
    # reads without a copy; it writes states and outputs straight into the run's arrays
    winds = np.hstack(rows).T
    # a worker process of a batch sends these back without a copy (ersa.workers)
    states = result_array((n_steps + 1, state.size))
    states[0] = state
    outputs = result_array((n_steps + 1, len(model.output_names) + (
        0 if plan is None else len(actuator_output_names(model))))) \
        if settings.integrator == "rk4" else None
    functions = {steps: _chunk_function(model, settings, steps)
                 for steps in {chunk, n_steps % chunk or chunk}}
    diverged = _first_violation(state[:, None], limits) is not None
    done = 0
    while done < n_steps and not diverged:
        steps = min(chunk, n_steps - done)
        fn = functions[steps]
        if settings.integrator == "rk4":
            X = fn(states[done], winds[:, done:done + steps], speed,
                   out=[states[done + 1:done + 1 + steps], outputs[done:done + steps]])[0]
        else:
            try:
                X = np.asarray(fn(x0=states[done], u=winds[m:2 * m, done:done + steps],
                                  p=speed)["xf"], dtype=float)
            except RuntimeError:  # CVODES gives up on a blow-up: keep what came before
                raise_if_interrupted()  # or it was stopped by a signal
                X = _cvodes_until_failure(model, settings, states[done],
                                          winds[m:2 * m, done:done + steps].T, speed)
                diverged = True
                if X.shape[1] == 0:
                    break
        block = X.reshape(state.size, -1)
        bad = _first_violation(block, limits)
        if bad is not None:
            diverged = True
            block = block[:, :bad + (1 if np.all(np.isfinite(block[:, bad])) else 0)]
        if settings.integrator != "rk4":
            states[done + 1:done + 1 + block.shape[1]] = block.T
        done += block.shape[1] if diverged else steps
        raise_if_interrupted()  # CVODES returns early when a signal stops it
    diverged = diverged or done < n_steps
    states = states[:done + 1]
    n = states.shape[0]
    if plan is not None:
        column = winds[:, min(n - 1, n_steps - 1)].copy()
        column[[0, 3]] = w[n - 1, 0], w_rate[n - 1, 0]
        return _actuated_result(model, settings, plan, states, outputs[:n], column, speed,
                                diverged)
    if settings.integrator == "rk4":
        # the fused outputs cover every sample but the last, which is evaluated apart
        y = outputs[:n]  # the last row is filled here, in place, by the compiled outputs
        _outputs_function(model, settings, 1)(states[n - 1], w[n - 1], w_rate[n - 1], speed,
                                               out=[y[n - 1:n]])
    else:
        y = _evaluate_outputs(model, settings, states, w[:n], w_rate[:n], speed, chunk + 1)
    time = step * np.arange(n)
    return SimulationResult(
        time=time, states=states, state_names=model.state_names, outputs=y,
        output_names=model.output_names, wind_speed=speed, diverged=diverged,
        t_diverged=float(time[-1]) if diverged else None, integrator=settings.integrator,
        damper=model.damper_name, units=model.units)


def _actuated_result(model: BridgeModel, settings: SimulationSettings, plan, states: np.ndarray,
                     outputs: np.ndarray, column: np.ndarray, speed: float, diverged: bool
                     ) -> SimulationResult:
    """The result of an actuated run, ``outputs`` filled but for the last sample's, which
    come from one more step with the exogenous ``column``."""
    n = states.shape[0]
    y = outputs
    y[n - 1] = np.asarray(_step(model, settings.dt)(states[-1], column, speed)[1],
                          dtype=float).ravel()
    names = model.output_names + actuator_output_names(model)
    time = settings.dt * np.arange(n)
    plant = states[:, :plan.n_plant]
    figures = actuator_figures(model, time, plant, {name: y[:, names.index(name)] for name in
                                                    actuator_output_names(model)})
    return SimulationResult(
        time=time, states=plant, state_names=model.state_names, outputs=y,
        output_names=names, wind_speed=speed, diverged=diverged,
        t_diverged=float(time[-1]) if diverged else None, integrator=settings.integrator,
        damper=model.damper_name, actuator=figures,
        units={**model.units, **{f"{name}_{kind}": model.units[name]
                                 for name in model.input_names if name in model.units
                                 for kind in ("applied", "command")}})


def _cvodes_until_failure(model: BridgeModel, settings: SimulationSettings, state: np.ndarray,
                          winds: np.ndarray, speed: float) -> np.ndarray:
    """Step CVODES one output interval at a time until it fails; the states before it."""
    one = _chunk_function(model, settings, 1)
    kept = []
    for w in winds:
        try:
            state = np.asarray(one(x0=state, u=w, p=speed)["xf"], dtype=float).ravel()
        except RuntimeError:
            break
        kept.append(state)
    return np.array(kept).T.reshape(model.n_states, len(kept))


def _initial_state(model: BridgeModel, x0: Mapping[str, float] | np.ndarray | None
                   ) -> np.ndarray:
    if x0 is None:
        return model.initial_state()
    state = model.initial_state(**x0) if isinstance(x0, Mapping) else \
        np.asarray(x0, dtype=float).ravel()
    if not np.all(np.isfinite(state)) or np.any(np.abs(state) > MAX_INITIAL):
        raise SimulationError(f"the initial state must be finite and at most {MAX_INITIAL:g} "
                              f"(m, rad or their rates), got {state.tolist()}", "x0")
    if state.size != model.n_states:
        raise SimulationError(f"x0 has {state.size} values, the model has {model.n_states} "
                              f"states ({', '.join(model.state_names)})")
    return state
