"""Equations of motion from the Lagrangian by CasADi's differentiation, Eqs. (4)–(6)."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ersa.models.coordinates import Coordinates


@dataclass(frozen=True)
class EquationsOfMotion:
    """M(q) q̈ + c(q, q̇) + g(q, u) = Q, the Euler–Lagrange equations of L = T − V.

    Attributes
    ----------
    mass_matrix : ca.SX
        M = ∂²T/∂q̇², shape (n, n).
    coriolis : ca.SX
        c = (∂²T/∂q̇∂q) q̇ − ∂T/∂q, the Coriolis and centrifugal terms.
    potential : ca.SX
        g = ∂V/∂q, the stiffness and gravity terms.
    """

    mass_matrix: ca.SX
    coriolis: ca.SX
    potential: ca.SX


def _scattered_points(shape: tuple[int, int], seed: int, bound: float) -> np.ndarray:
    """Pseudo-random points uniform in [−bound, bound] (SplitMix64 of a counter, the
    seed's stream): numpy.random's import (tens of ms) is not paid by every model build."""
    with np.errstate(over="ignore"):  # the hash wraps modulo 2⁶⁴ by design
        z = (np.arange(1, 1 + shape[0] * shape[1], dtype=np.uint64)
             + np.uint64(seed) * np.uint64(0x632BE59BD9B4E019)) * np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    unit = (z >> np.uint64(11)).astype(float) * 2.0**-53  # 53 random bits in [0, 1)
    return (bound * (2.0 * unit - 1.0)).reshape(shape)


def fold_constant_entries(matrix: ca.SX, symbols: ca.SX, samples: int = 24,
                          seed: int = 0) -> ca.SX:
    """Replace entries that do not vary with ``symbols`` by their constant value.

    Differentiating energies written from positions leaves identities such as
    e²(sin²γ + cos²γ) or b cos α − b cos α unsimplified. Each entry is evaluated at
    random points (angles over several turns); one that takes the same value at all of
    them is an identity in disguise and becomes a constant, which keeps the structural
    zeros of the mass matrix and shortens the generated code.
    """
    entries = ca.Function("entries", [symbols], [ca.vec(matrix)])
    points = _scattered_points((samples, symbols.numel()), seed, 4 * np.pi)
    values = np.hstack([np.array(entries(p)) for p in points])  # (entries, samples)
    folded = ca.SX(matrix)
    rows = matrix.size1()
    for index in range(values.shape[0]):
        column = values[index]
        if np.allclose(column, column[0], rtol=1e-13, atol=1e-13 * max(1.0, abs(column[0]))):
            folded[index % rows, index // rows] = float(column[0])
    return ca.sparsify(folded)  # exact zeros become structural, for a cheaper solve


def euler_lagrange(kinetic: ca.SX, potential: ca.SX, q: Coordinates,
                   inputs: ca.SX | None = None) -> EquationsOfMotion:
    """Derive the equations of motion (Eq. 6) from kinetic and potential energy.

    Parameters
    ----------
    kinetic : ca.SX
        Kinetic energy T(q, q̇) [J/m]. It must not depend on control inputs.
    potential : ca.SX
        Potential energy V(q, u) [J/m]; control inputs enter as fixed parameters.
    q : Coordinates
    inputs : ca.SX, optional
        Control input symbols, checked not to enter T.

    Examples
    --------
    A pendulum, T = ½ m l² θ̇², V = −m g l cos θ:

    >>> q = Coordinates(["theta"])
    >>> eom = euler_lagrange(0.5 * q.rate("theta") ** 2, -9.81 * ca.cos(q["theta"]), q)
    >>> float(ca.substitute(eom.potential, q["theta"], 0.5))  # m g l sin θ
    4.703...
    """
    if inputs is not None and inputs.numel() and ca.depends_on(kinetic, inputs):
        raise ValueError("the kinetic energy must not depend on the control inputs")
    momentum = ca.gradient(kinetic, q.qdot)
    mass_matrix = fold_constant_entries(ca.jacobian(momentum, q.qdot), q.q)
    coriolis = ca.mtimes(ca.jacobian(momentum, q.q), q.qdot) - ca.gradient(kinetic, q.q)
    return EquationsOfMotion(mass_matrix, coriolis, ca.gradient(potential, q.q))


def solve_mass_matrix(mass: ca.SX, rhs: ca.SX) -> ca.SX:
    """M⁻¹ f by Gaussian elimination without pivoting, written out symbolically.

    The mass matrix comes from a positive kinetic energy, so its symmetric part is
    positive definite (the A2 added mass of Eq. 19 keeps it so), and elimination without
    pivoting cannot meet a zero pivot. Compared with CasADi's symbolic QR it needs no
    square roots and about half the operations, and it skips structural zeros.
    """
    n = mass.size1()
    a = [[mass[i, j] for j in range(n)] for i in range(n)]
    b = [rhs[i] for i in range(n)]
    for k in range(n):  # forward elimination
        for i in range(k + 1, n):
            if ca.is_equal(a[i][k], 0):
                continue
            factor = a[i][k] / a[k][k]
            for j in range(k + 1, n):
                a[i][j] = a[i][j] - factor * a[k][j]
            b[i] = b[i] - factor * b[k]
    x = [None] * n
    for i in reversed(range(n)):  # back substitution
        total = b[i]
        for j in range(i + 1, n):
            total = total - a[i][j] * x[j]
        x[i] = total / a[i][i]
    return ca.vertcat(*x)
