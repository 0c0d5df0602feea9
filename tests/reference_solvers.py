"""Second methods for the tests: scipy's solvers on ersa's model, not ersa's own.

Each one takes ersa's description, model or linearised matrices and solves the problem a
second way (scipy's linear simulation, central differences, scipy's Lyapunov solver), so
a test compares two methods, not one method with itself. :class:`ModalPK` uses no ersa
at all: a modal p-k in numpy that the span tests share. ``tests/independent.py`` goes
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


class ModalPK:
    """An independent p-k of the modal equations M q̈ + C q̇ + K q = πρv²b² Σ_ab Q_ab(k)
    I_ab q (numpy and scipy only, no ersa): each mode iterated on k at every speed with full
    eigendecompositions, at each k the eigenvector of largest MAC with the mode's vector at
    the previous speed.

    Parameters
    ----------
    h, alpha : (n_modes, n_harmonics) arrays
        Each mode's h [m] and α [rad] as coefficients of sin(jπx/L), j = 1, 2, …: the mass
        and strip integrals are the closed form ∫ sin_i sin_j dx = L/2 δ_ij.
    span : float
        L [m].
    mass, inertia : float
        Per metre [kg/m, kg m²/m].
    omega, zeta : (n_modes,) arrays
        Still-air circular frequencies [rad/s] and damping ratios.
    half_width, density : float
        b [m] and ρ [kg/m³].
    transfer : callable
        Q(k), the 2×2 complex matrix of (−A_L b, M_L) = πρv²b² Q (h/b, α).
    """

    def __init__(self, h, alpha, span, mass, inertia, omega, zeta, half_width, density,
                 transfer):
        h, alpha = np.asarray(h, dtype=float), np.asarray(alpha, dtype=float)
        scaled = np.stack([h / half_width, alpha])  # (2, n_modes, n_harmonics)
        self.I = 0.5 * span * np.einsum("ain,bjn->abij", scaled, scaled)
        M = 0.5 * span * (mass * h @ h.T + inertia * alpha @ alpha.T)
        self.M, self.n = M, h.shape[0]
        self.K = np.diag(np.asarray(omega) ** 2 * np.diag(M))
        self.C = np.diag(2 * np.asarray(zeta) * np.asarray(omega) * np.diag(M))
        self.Minv = np.linalg.inv(M)
        self.b, self.rho, self.Q = half_width, density, transfer

    def matrix(self, v: float, k: float) -> np.ndarray:
        """The first-order system matrix at speed v [m/s] with Q at reduced frequency k."""
        F = np.pi * self.rho * v**2 * self.b**2 * np.einsum("ab,abij->ij", self.Q(k), self.I)
        n = self.n
        A = np.zeros((2 * n, 2 * n), dtype=complex)
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -self.Minv @ (self.K - F)
        A[n:, n:] = -self.Minv @ self.C
        return A

    def still_air(self):
        """The roots of positive frequency at v = 0 and their eigenvectors."""
        values, vectors = np.linalg.eig(self.matrix(0.0, 1.0))
        up = np.flatnonzero(values.imag > 0)
        return values[up], vectors[:, up]

    def at(self, v: float, values, vectors):
        """Each mode iterated on k at v from its root and vector at the previous speed."""
        new_values, new_vectors = values.copy(), vectors.copy()
        for j in range(values.size):
            p, ref = values[j], vectors[:, j]
            for _ in range(200):
                k = max(abs(p.imag) * self.b / v, 1e-6)
                lam, vec = np.linalg.eig(self.matrix(v, k))
                mac = np.abs(ref.conj() @ vec) ** 2 / (
                    np.linalg.norm(ref) ** 2 * np.linalg.norm(vec, axis=0) ** 2)
                mac[lam.imag < 0] = -1
                i = int(np.argmax(mac))
                done = abs(abs(lam[i].imag) * self.b / v - k) < 1e-11
                p = lam[i]
                if done:
                    break
            new_values[j], new_vectors[:, j] = p, vec[:, i]
        return new_values, new_vectors

    def flutter_speed(self, v_max: float, step: float) -> float:
        """The first speed [m/s] where a root's real part crosses zero, marched from still
        air by ``step`` and refined by Brent's method (xtol 1e-9) from the bracket's start."""
        from scipy.optimize import brentq

        values, vectors = self.still_air()
        v = 0.0
        while v < v_max:
            v_next = v + step
            after = self.at(v_next, values, vectors)
            if np.max(after[0].real) > 0:
                def growth(u, state=(values, vectors)):
                    return float(np.max(self.at(u, *state)[0].real))

                return brentq(growth, v, v_next, xtol=1e-9)
            v, (values, vectors) = v_next, after
        raise AssertionError(f"no flutter below {v_max} m/s")

    def divergence_speed(self, v_max: float) -> float:
        """Where det(K − πρv²b² Σ Q_ab(0) I_ab) changes sign first [m/s], from 1 m/s."""
        from scipy.optimize import brentq

        Q0 = self.Q(0.0).real

        def det(v):
            return np.linalg.det(self.K - np.pi * self.rho * v**2 * self.b**2
                                 * np.einsum("ab,abij->ij", Q0, self.I))
        speeds = np.arange(1.0, v_max, 0.5)
        signs = np.sign([det(v) for v in speeds])
        i = int(np.flatnonzero(signs[1:] != signs[:-1])[0])
        return brentq(det, speeds[i], speeds[i + 1], xtol=1e-9)
