"""An open-loop input schedule through the compiled RK4 simulator.

The closed-loop runs of :mod:`ersa.sim.integrators` feed the damper's law back at every RK4
stage; here the inputs u are given instead, held constant over each interval of a
schedule (zero-order hold), and the model's open-loop right-hand side ``rhs_open`` is
stepped by the classic RK4 at ``dt``. The step is chained with ``mapaccum`` over one
interval and compiled once (:func:`ersa.sim.compiled.compile_function`), as the
closed-loop chunks are. This is how the optimal torques of :mod:`ersa.bound` are checked
independently of the optimiser's own integrator.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np

from ersa.errors import SimulationError
from ersa.models.coordinates import Coordinates
from ersa.models.deck import deck_kinetic_energy, deck_potential_energy
from ersa.models.system import BridgeModel
from ersa.sim.compiled import compile_function
from ersa.sim.result import SimulationResult

__all__ = ["DOP853", "RK4", "deck_energy", "has_input_power", "held_interval",
           "interval_function", "simulate_inputs"]

_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_TRANSCRIPTIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

SMOOTH = 1e-3
"""Relative smoothing of |W_c| in an optimiser's J9 (√(p² + (ε p_ref)²))."""

RK4 = (((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)), (1 / 6, 1 / 3, 1 / 3, 1 / 6))
"""The classic fourth-order Runge–Kutta step as (rows of A, b); the nodes c are not needed:
over a step the inputs are held and the air is calm, so the right-hand side is autonomous."""

DOP853 = (
    ((),
     (0.05260015195876773,),
     (0.0197250569845379, 0.0591751709536137),
     (0.02958758547680685, 0.0, 0.08876275643042054),
     (0.2413651341592667, 0.0, -0.8845494793282861, 0.924834003261792),
     (0.037037037037037035, 0.0, 0.0, 0.17082860872947386, 0.12546768756682242),
     (0.037109375, 0.0, 0.0, 0.17025221101954405, 0.06021653898045596, -0.017578125),
     (0.03709200011850479, 0.0, 0.0, 0.17038392571223998, 0.10726203044637328,
      -0.015319437748624402, 0.008273789163814023),
     (0.6241109587160757, 0.0, 0.0, -3.3608926294469414, -0.868219346841726,
      27.59209969944671, 20.154067550477894, -43.48988418106996),
     (0.47766253643826434, 0.0, 0.0, -2.4881146199716677, -0.590290826836843,
      21.230051448181193, 15.279233632882423, -33.28821096898486, -0.020331201708508627),
     (-0.9371424300859873, 0.0, 0.0, 5.186372428844064, 1.0914373489967295,
      -8.149787010746927, -18.52006565999696, 22.739487099350505, 2.4936055526796523,
      -3.0467644718982196),
     (2.273310147516538, 0.0, 0.0, -10.53449546673725, -2.0008720582248625,
      -17.9589318631188, 27.94888452941996, -2.8589982771350235, -8.87285693353063,
      12.360567175794303, 0.6433927460157636)),
    (0.054293734116568765, 0.0, 0.0, 0.0, 0.0, 4.450312892752409, 1.8915178993145003,
     -5.801203960010585, 0.3111643669578199, -0.1521609496625161, 0.20136540080403034,
     0.04471061572777259))
"""The eighth-order step of Dormand and Prince's DOP853 (12 stages; Hairer, Nørsett and
Wanner, *Solving Ordinary Differential Equations I*, 2nd ed., §II.10), without its error
estimator, as (rows of A, b). For optimal control over long open-loop horizons, where the
final state's sensitivity to the step's error is large (:mod:`ersa.bound`)."""

SCHEMES = {"rk4": RK4, "rk8": DOP853}
"""Explicit Runge–Kutta steps by name."""


def _explicit_step(f: Callable[[ca.SX], ca.SX], state: ca.SX, h: float, table) -> ca.SX:
    """One explicit Runge–Kutta step of ``table`` (rows of A, b) from ``state``."""
    rows, weights = table
    stages: list[ca.SX] = []
    for row in rows:
        stages.append(f(state + h * sum((a * k for a, k in zip(row, stages, strict=False)
                                          if a != 0), ca.SX.zeros(state.shape))))
    return state + h * sum((b * k for b, k in zip(weights, stages, strict=True) if b != 0),
                           ca.SX.zeros(state.shape))


def held_interval(model: BridgeModel, dt: float, steps: int) -> ca.Function:
    """``chunk(x0, u, v, W) -> X``: ``steps`` RK4 steps of dt with u held, compiled.

    W (n_wind, 2 steps + 1) is the wind fluctuation at every half step (the closed-loop
    step's stages: v(t), v(t + dt/2), v(t + dt)); X (n_states, steps) the states after
    each step.
    """
    per_model = _CACHE.setdefault(model, {})
    key = (dt, steps)
    if key not in per_model:
        x = ca.SX.sym("x", model.n_states)
        u = ca.SX.sym("u", len(model.input_names))
        v = ca.SX.sym("v")
        m = model.n_wind
        w0, wh, w1 = ca.SX.sym("w0", m), ca.SX.sym("wh", m), ca.SX.sym("w1", m)
        k1 = model.rhs_open(x, u, w0, v)
        k2 = model.rhs_open(x + dt / 2 * k1, u, wh, v)
        k3 = model.rhs_open(x + dt / 2 * k2, u, wh, v)
        k4 = model.rhs_open(x + dt * k3, u, w1, v)
        step = ca.Function("rk4_held", [x, u, w0, wh, w1, v],
                           [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)], {"cse": True})
        # u and v repeat over the interval: mapaccum's non-accumulated inputs are per step
        xs, us, vs = ca.MX.sym("x", model.n_states), ca.MX.sym("u", u.numel()), ca.MX.sym("v")
        W = ca.MX.sym("W", m, 2 * steps + 1)
        chained = step.mapaccum("rk4_held_chunk", steps)
        X = chained(xs, ca.repmat(us, 1, steps), W[:, 0:2 * steps:2], W[:, 1:2 * steps:2],
                    W[:, 2:2 * steps + 1:2], ca.repmat(vs, 1, steps))
        per_model[key] = compile_function(ca.Function("rk4_held_interval", [xs, us, vs, W],
                                                      [X]))
    return per_model[key]


def interval_function(model: BridgeModel, interval: float, substeps: int,
                      method: str = "rk4") -> ca.Function:
    """``F(x, u, v, p_ref) -> (x after one interval, ∫ smoothed |W_c| dt over it)`` in calm
    air by ``substeps`` explicit Runge–Kutta steps of ``method`` (:data:`SCHEMES`: "rk4",
    or "rk8", DOP853's eighth-order step), as symbolic SX (for optimal control:
    :mod:`ersa.bound`, :mod:`ersa.sim.nmpc`).

    |W_c| is smoothed as √(W_c² + (ε p_ref)²) with ε = 1e-3 so that the optimiser sees a
    differentiable control energy; p_ref [W/m] sets the scale; its integral is the
    trapezoid of each step. For a damper whose power needs the rate of its inputs
    (:func:`has_input_power` False, e.g. the MEMD's slider, whose held position has no
    finite velocity) the work is zero: callers refuse to weight it.
    """
    if method not in SCHEMES:
        raise ValueError(f"unknown Runge–Kutta scheme {method!r}; one of {sorted(SCHEMES)}")
    per_model = _TRANSCRIPTIONS.setdefault(model, {})
    key = (interval, substeps, method)
    if key in per_model:
        return per_model[key]
    x, u, v = ca.SX.sym("x", model.n_states), ca.SX.sym("u", len(model.input_names)), \
        ca.SX.sym("v")
    p_ref = ca.SX.sym("p_ref")
    calm = ca.SX.zeros(model.n_wind)
    h = interval / substeps
    power = model.output_names.index("power")

    def f(state: ca.SX) -> ca.SX:
        return model.rhs_open(state, u, calm, v)

    def p(state: ca.SX) -> ca.SX:
        if model.outputs_open is None:  # no power of held inputs (see has_input_power)
            return ca.SX(0)
        raw = model.outputs_open(state, u, calm, calm, v)[power]
        return ca.sqrt(raw ** 2 + (SMOOTH * p_ref) ** 2)
    state, work = x, 0
    for _ in range(substeps):
        if method == "rk4":  # written out: the same expressions (and compiled code) as before
            k1 = f(state)
            k2 = f(state + h / 2 * k1)
            k3 = f(state + h / 2 * k2)
            k4 = f(state + h * k3)
            after = state + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        else:
            after = _explicit_step(f, state, h, SCHEMES[method])
        work += h / 2 * (p(state) + p(after))
        state = after
    fn = ca.Function("ocp_interval", [x, u, v, p_ref], [state, work])
    per_model[key] = fn
    return fn


def has_input_power(model: BridgeModel) -> bool:
    """Whether the control power |W_c| of given inputs is defined for ``model``: False for a
    damper whose power needs the inputs' rates (the MEMD's slider position: a held
    position jumps at every interval), whose J9 of a held schedule is then not defined."""
    return model.outputs_open is not None


def deck_energy(state: np.ndarray | ca.SX | ca.MX, names: Sequence[str], section
                ) -> float | ca.SX | ca.MX:
    """½mḣ² + Sḣα̇ + ½Iα̇² + ½k_h h² + ½k_α α² [J/m] of a state vector named by ``names``."""
    q = Coordinates(("h", "alpha"))
    energy = deck_kinetic_energy(q, section) + deck_potential_energy(q, section)
    fn = ca.Function("deck_energy", [ca.vertcat(q.q, q.qdot)], [energy])
    index = [list(names).index(n) for n in ("h", "alpha", "h_dot", "alpha_dot")]
    picked = ca.vertcat(*[state[i] for i in index])
    value = fn(picked)
    return float(value) if isinstance(state, np.ndarray) else value


def simulate_inputs(model: BridgeModel, wind_speed: float, x0: np.ndarray,
                    inputs: np.ndarray, interval: float, dt: float = 0.025,
                    bound: float = 1e6) -> SimulationResult:
    """Free vibration in smooth flow under a given input schedule (zero-order hold).

    Parameters
    ----------
    model : BridgeModel
        A model with a damper that has inputs.
    wind_speed : float
        Mean wind speed v [m/s].
    x0 : numpy.ndarray
        Initial state (n_states,).
    inputs : numpy.ndarray
        (n_inputs, N): the input held over interval k, in the inputs' SI units.
    interval : float
        Length of each interval of the schedule [s]; a whole number of steps ``dt``.
    dt : float
        RK4 step [s].
    bound : float
        A run whose |α| exceeds ``bound`` rad (or that turns non-finite) stops as diverged.

    Returns
    -------
    SimulationResult
        States at every step, outputs ``outputs_open`` at the applied inputs (the input
        columns hold the applied u; ``power`` is |W_c| of the applied torques, NaN where
        :func:`has_input_power` is False), duration N · interval.
    """
    inputs = np.atleast_2d(np.asarray(inputs, dtype=float))
    m = len(model.input_names)
    if m == 0 or inputs.shape[0] != m:
        raise SimulationError(f"the schedule needs one row per input of {model.damper_name} "
                              f"({m}), got {inputs.shape[0]}")
    ratio = interval / dt
    steps = int(round(ratio))
    if steps < 1 or abs(ratio - steps) > 1e-9 * ratio:
        raise SimulationError(f"the interval {interval:g} s is not a whole number of steps "
                              f"dt = {dt:g} s", "dt")
    if not math.isfinite(wind_speed) or wind_speed < 0:
        raise SimulationError(f"the wind speed must be finite and >= 0, got {wind_speed}")
    chunk = held_interval(model, dt, steps)
    calm = np.zeros((model.n_wind, 2 * steps + 1))
    alpha = model.index("alpha")
    state = np.asarray(x0, dtype=float).ravel()
    states, diverged = [state[None, :]], False
    for k in range(inputs.shape[1]):
        X = np.asarray(chunk(state, inputs[:, k], wind_speed, calm)).reshape(model.n_states, -1).T
        bad = ~np.all(np.isfinite(X), axis=1) | (np.abs(X[:, alpha]) > bound)
        if bad.any():
            first = int(np.argmax(bad))
            X = X[:first + (1 if np.all(np.isfinite(X[first])) else 0)]
            diverged = True
        states.append(X)
        if diverged:
            break
        state = X[-1]
    states = np.vstack(states)
    # the input applied from each sample on: interval i // steps (the last one at the end)
    held = np.minimum(np.arange(states.shape[0]) // steps, inputs.shape[1] - 1)
    u = inputs[:, held].T
    if model.outputs_open is not None:
        fn = model.outputs_open.map(states.shape[0])
        zeros = np.zeros((model.n_wind, states.shape[0]))
        y = np.asarray(fn(states.T, u.T, zeros, zeros, wind_speed)).T
    else:
        fn = model.outputs.map(states.shape[0])
        zeros = np.zeros((model.n_wind, states.shape[0]))
        y = np.asarray(fn(states.T, zeros, zeros, wind_speed)).T
        # the law's power is not that of the applied inputs, which has none (has_input_power)
        y[:, model.output_names.index("power")] = np.nan
    y[:, :m] = u  # the applied inputs, not the law at x
    time = dt * np.arange(states.shape[0])
    return SimulationResult(time=time, states=states, state_names=model.state_names,
                            outputs=y, output_names=model.output_names,
                            wind_speed=float(wind_speed), diverged=diverged,
                            t_diverged=float(time[-1]) if diverged else None,
                            damper=model.damper_name, units=model.units)
