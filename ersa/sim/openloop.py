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

import casadi as ca
import numpy as np

from ersa.errors import SimulationError
from ersa.models.system import BridgeModel
from ersa.sim.compiled import compile_function
from ersa.sim.result import SimulationResult

__all__ = ["simulate_inputs"]

_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _held_chunk(model: BridgeModel, dt: float, steps: int):
    """``chunk(x0, u, v) -> X``: ``steps`` RK4 steps of dt with u held, compiled."""
    per_model = _CACHE.setdefault(model, {})
    key = (dt, steps)
    if key not in per_model:
        x = ca.SX.sym("x", model.n_states)
        u = ca.SX.sym("u", len(model.input_names))
        v = ca.SX.sym("v")
        calm = ca.SX.zeros(model.n_wind)

        def f(state: ca.SX) -> ca.SX:
            return model.rhs_open(state, u, calm, v)
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        step = ca.Function("rk4_held", [x, u, v], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)],
                           {"cse": True})
        # u and v repeat over the interval: mapaccum's non-accumulated inputs are per step
        xs, us, vs = ca.MX.sym("x", model.n_states), ca.MX.sym("u", u.numel()), ca.MX.sym("v")
        chained = step.mapaccum("rk4_held_chunk", steps)
        X = chained(xs, ca.repmat(us, 1, steps), ca.repmat(vs, 1, steps))
        per_model[key] = compile_function(ca.Function("rk4_held_interval", [xs, us, vs], [X]))
    return per_model[key]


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
        columns hold the applied u; ``power`` is |W_c| of the applied torques), duration
        N · interval.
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
    chunk = _held_chunk(model, dt, steps)
    alpha = model.index("alpha")
    state = np.asarray(x0, dtype=float).ravel()
    states, diverged = [state[None, :]], False
    for k in range(inputs.shape[1]):
        X = np.asarray(chunk(state, inputs[:, k], wind_speed)[0]).reshape(model.n_states, -1).T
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
    y[:, :m] = u  # the applied inputs, not the law at x
    time = dt * np.arange(states.shape[0])
    return SimulationResult(time=time, states=states, state_names=model.state_names,
                            outputs=y, output_names=model.output_names,
                            wind_speed=float(wind_speed), diverged=diverged,
                            t_diverged=float(time[-1]) if diverged else None,
                            damper=model.damper_name, units=model.units)
