"""p-k by continuation: each mode's root followed in the wind speed by a predictor (its
eigenvalue derivative) and a Newton corrector that solves only for that root.

At a speed v a mode is a root of the p-k equations

    (A(v, k) − p I) x = 0,   lᴴ x = 1,   k = Im p · b / v,

in the unknowns x (complex), σ = Re p and ω = Im p (real). Newton's step on them needs one
linear solve with T = A(v, k) − p I per iteration (not an eigendecomposition): with
u = (∂A/∂k · b/v − i) x,

    T dx − x dσ + u dω = −R,   lᴴ dx = 1 − lᴴ x,

so dx = T⁻¹(−R + x dσ − u dω) and lᴴ dx gives a real 2 × 2 system for (dσ, dω). The same
factorisation, with ∂R/∂v = (∂A/∂v − ∂A/∂k · k/v) x as one more right-hand side, gives the
tangent (dp/dv, dx/dv) of the implicit function theorem: the predictor of the next speed.
All modes are solved at once (one stacked :func:`numpy.linalg.solve` per iteration).
Which root a mode took is checked by the one mode tracker (:mod:`ersa.flutter.tracking`):
``ersa.flutter.pk`` accepts a step only when the tracker assigns the corrected roots to
the modes one to one and clearly, and halves it (or solves it in full) otherwise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ersa.flutter.tracking import Modes

RESIDUAL = 1e-13
"""Backward error ‖R‖ / (‖A‖ ‖x‖) at which a root counts as converged."""

STEP = 1e-9
"""A Newton step at most this fraction of |p| (and of ‖x‖) ends the iteration: the error
left is of the order of its square."""

ITERATIONS = 10
"""Newton iterations per mode and speed before the step is declared failed."""


@dataclass(frozen=True)
class Continued(Modes):
    """Modes at ``speed`` [m/s] with their tangents dp/dv [1/s per m/s] and dx/dv
    (``None`` where unknown, e.g. in still air or after a full solve)."""

    speed: float = 0.0
    slopes: np.ndarray | None = None
    vector_slopes: np.ndarray | None = None


def _real_pair(c1: np.ndarray, c2: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(dσ, dω) real with c1 dσ − c2 dω = g, elementwise (complex c1, c2, g)."""
    det = -c1.real * c2.imag + c2.real * c1.imag
    det = np.where(det == 0, 1e-300, det)
    d_sigma = (-g.real * c2.imag + c2.real * g.imag) / det
    d_omega = (c1.real * g.imag - c1.imag * g.real) / det
    return d_sigma, d_omega


def correct(aero: Callable[[float, np.ndarray], np.ndarray],
            slopes_k: Callable[[float, np.ndarray], np.ndarray], A_s: np.ndarray, v: float,
            b: float, p: np.ndarray, x: np.ndarray, k_floor: float,
            iterations: int = ITERATIONS
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Newton on the p-k equations of every mode at speed ``v`` from the guesses ``p`` (m,)
    and ``x`` (N, m) (normalised by lᴴ x = 1 with l = x / ‖x‖² of the guess).

    ``aero(v, k)`` is the aerodynamic part A(v, k) − A_s for an array of k, shape
    (m, N, N), proportional to v² at fixed k; ``slopes_k(v, k)`` is ∂A/∂k. Returns the
    roots, their vectors, dp/dv, dx/dv (at the last iterate solved), which converged
    within ``iterations`` (m,) and the number of linear solves made.
    """
    p = np.array(p, dtype=complex)
    x = np.array(x, dtype=complex)
    m, n = p.size, A_s.shape[0]
    ell = x / np.sum(np.abs(x) ** 2, axis=0)
    slope = np.zeros(m, dtype=complex)
    vector_slope = np.zeros_like(x)
    done = np.zeros(m, dtype=bool)
    solved = np.zeros(m, dtype=bool)  # has a tangent
    solves = 0
    norm_s = float(np.linalg.norm(A_s))
    for _ in range(iterations):
        todo = np.flatnonzero(~done)
        if todo.size == 0:
            break
        pt, xt, lt = p[todo], x[:, todo].T, ell[:, todo].T  # xt (t, N)
        k = np.maximum(np.abs(pt.imag) * b / v, k_floor)
        F = aero(v, k)
        Fx = (F @ xt[..., None])[..., 0]
        residual = xt @ A_s.T + Fx - pt[:, None] * xt
        scale = (norm_s + np.linalg.norm(F[0]) + np.abs(pt)) * np.linalg.norm(xt, axis=1)
        small = np.linalg.norm(residual, axis=1) <= RESIDUAL * scale
        # a root already at round-off with its tangent known: done without a solve
        finished = small & solved[todo]
        done[todo[finished]] = True
        if finished.all():
            break
        if finished.any():
            keep = ~finished
            todo, pt, xt, lt, k, F, Fx, residual, small = (
                a[keep] for a in (todo, pt, xt, lt, k, F, Fx, residual, small))
        Akx = (slopes_k(v, k) @ xt[..., None])[..., 0]
        sign = np.sign(pt.imag)
        u = Akx * (sign * b / v)[:, None] - 1j * xt
        r_v = (2.0 / v) * Fx - Akx * (k / v)[:, None]
        T = F + A_s  # A − p I, in place
        T.reshape(todo.size, -1)[:, ::n + 1] -= pt[:, None]
        rhs = np.stack([residual, xt, u, r_v], axis=-1)
        with np.errstate(all="ignore"):
            try:
                z = np.linalg.solve(T, rhs)
            except np.linalg.LinAlgError:  # an exact root: T singular (its vector stands)
                z = np.stack([np.linalg.lstsq(t, r, rcond=None)[0] for t, r in
                              zip(T, rhs, strict=True)])
        solves += todo.size
        solved[todo] = True
        proj = np.einsum("tn,tnc->tc", lt.conj(), z)
        a, c1, c2, w = proj[:, 0], proj[:, 1], proj[:, 2], proj[:, 3]
        e = 1.0 - np.einsum("tn,tn->t", lt.conj(), xt)
        ds, dw = _real_pair(c1, c2, e + a)
        ts, tw = _real_pair(c1, c2, w)
        dx = -z[..., 0] + z[..., 1] * ds[:, None] - z[..., 2] * dw[:, None]
        tx = -z[..., 3] + z[..., 1] * ts[:, None] - z[..., 2] * tw[:, None]
        slope[todo], vector_slope[:, todo] = ts + 1j * tw, tx.T
        step = ds + 1j * dw
        finite = np.isfinite(step) & np.all(np.isfinite(dx), axis=1)
        move = ~small & finite
        p[todo[move]] += step[move]
        x[:, todo[move]] += dx[move].T
        # converged: the residual was at round-off, or the step is small enough that the
        # quadratic convergence leaves an error of its square
        tiny = move & (np.abs(step) <= STEP * np.abs(pt)) & \
            (np.linalg.norm(dx, axis=1) <= STEP * np.linalg.norm(xt, axis=1))
        done[todo[small | tiny]] = True
        if not np.all(finite | small):  # a failed solve: that mode's step fails
            break
    return p, x, slope, vector_slope, done, solves
