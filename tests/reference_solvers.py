"""Second methods for the tests: scipy's solvers on ersa's model, not ersa's own.

Each one takes ersa's description, model or linearised matrices and solves the problem a
second way (scipy's linear simulation, central differences, scipy's Lyapunov solver), so
a test compares two methods, not one method with itself. ``tests/independent.py`` goes
further for the golden figures: no ersa at all.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

import ersa
from ersa.flutter.statespace import state_matrices


def linear_sigma(config, damper, run, name: str = "alpha") -> float:
    """σ of state ``name`` of the model linearised at rest, driven by the record
    ``run["wind"]`` from ``run``'s initial state, integrated by ``scipy.signal.lsim``."""
    model = ersa.build_model(config, damper)
    A, B, _ = state_matrices(model, run.wind_speed)
    C = np.eye(A.shape[0])[[model.index(name)]]
    _, y, _ = signal.lsim((A, B, C, np.zeros((1, B.shape[1]))), run["wind"], run.time,
                          X0=run.states[0])
    return float(np.std(y))


def linear_j3(config, damper, result) -> float:
    """J3 = σ_α,c / σ_α,uc of a scenario ``result`` recomputed on the linearised loops by
    :func:`linear_sigma`: the reference for a response that is linear in the wind."""
    return (linear_sigma(config, damper, result.controlled)
            / linear_sigma(config, None, result.uncontrolled))


def central_jacobian(f, x: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """∂f/∂x by central differences (the reference for CasADi's exact Jacobians)."""
    x = np.asarray(x, dtype=float)
    columns = [(np.asarray(f(x + step * e)).ravel() - np.asarray(f(x - step * e)).ravel())
               / (2 * step) for e in np.eye(x.size)]
    return np.column_stack(columns)


def stationary_variance(A: np.ndarray, B: np.ndarray, C: np.ndarray, shaping) -> np.ndarray:
    """Diagonal of C P Cᵀ for the loop (A, B) driven through the shaping filter
    (A_f, B_f, C_f) by unit white noise: A_a P + P A_aᵀ + B_a B_aᵀ = 0, assembled here."""
    from scipy.linalg import solve_continuous_lyapunov

    n, m = A.shape[0], shaping.A.shape[0]
    A_a = np.block([[A, B @ shaping.C], [np.zeros((m, n)), shaping.A]])
    B_a = np.vstack([np.zeros((n, shaping.B.shape[1])), shaping.B])
    P = solve_continuous_lyapunov(A_a, -B_a @ B_a.T)
    C_a = np.hstack([C, np.zeros((C.shape[0], m))])
    return np.diag(C_a @ P @ C_a.T)
