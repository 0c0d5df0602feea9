"""What both flutter methods share: labelled mode tracking and the search for the speeds
at which a mode crosses into instability (flutter) or a real root crosses zero (static
divergence), bracketed on the sweep's own values (docs/theory.md, flutter analysis).

"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ersa.numerics import find_root

_BASE_NAMES = {"h": "heave", "alpha": "torsion"}


def mass_matrix(energy: Callable, x0: np.ndarray, rate_index: list[int]) -> np.ndarray:
    """The structural mass matrix at ``x0`` from the model's energy function.

    T is quadratic in the rates, so M_ij = E(x0+e_i+e_j) − E(x0+e_i) − E(x0+e_j) + E(x0)
    is exact (no step size), and the matrix needs no access to the symbols.
    """
    n = len(rate_index)
    # every point E is needed at: x0, x0 + e_i, x0 + e_i + e_j (i ≤ j), one batch
    upper = np.triu_indices(n)
    points = np.tile(np.asarray(x0, dtype=float)[:, None], 1 + n + upper[0].size)
    rows = np.asarray(rate_index, dtype=int)
    points[rows, 1 + np.arange(n)] += 1.0
    pairs = 1 + n + np.arange(upper[0].size)
    np.add.at(points, (rows[upper[0]], pairs), 1.0)
    np.add.at(points, (rows[upper[1]], pairs), 1.0)
    if hasattr(energy, "map"):  # a CasADi function: all points in one call
        values = np.array(energy.map(points.shape[1])(points), dtype=float).ravel()
    else:
        values = np.array([float(energy(p)) for p in points.T])
    e0, single = values[0], values[1:1 + n]
    M = np.empty((n, n))
    M[upper] = values[1 + n:] - single[upper[0]] - single[upper[1]] + e0
    M.T[upper] = M[upper]
    return M


def base_name(coordinate: str) -> str:
    """A label's stem for a coordinate: "heave" for h, "torsion" for alpha, else the name
    without its number ("gamma" for gamma1)."""
    return _BASE_NAMES.get(coordinate, re.sub(r"\d+$", "", coordinate) or coordinate)


LAG_LABEL = "aero lag"
"""The stem of the label of an aerodynamic lag root ("aero lag 1", …)."""
LAG_SHARE = 0.5
"""A root whose lag participation (:func:`lag_participation`) exceeds this is a lag root."""


def lag_participation(left: np.ndarray, right: np.ndarray, lag_rows: list[int]
                      ) -> np.ndarray:
    """The share of the aerodynamic lag states in each root, by participation factors.

    With right eigenvectors u_j (columns of ``right``) and left ones w_j (rows of
    ``left``) normalised so that w_j u_j = 1, the participation of state i in root j is
    p_ij = w_ij u_ij (Pérez-Arriaga, Verghese & Schweppe 1982: ∂λ_j/∂A_ii), and
    Σ_i p_ij = 1. The lag share is the group participation π_j = Re Σ_{i ∈ lag} p_ij:
    the part of the root that belongs to the lag states, whose complement is the
    structure's (deck, damper and controller states). Unlike a share of amplitudes or of
    kinetic energy it needs no common unit: it is unchanged by any change of coordinates
    among the lag states or among the other states. A lag root has π ≈ 1 and a
    structural root π ≈ 0 where the aerodynamic terms are small (the low speed at which
    modes are labelled); a root is a lag root when π > :data:`LAG_SHARE`, whatever its
    frequency.

    Parameters
    ----------
    left : array, shape (m, n)
        Left eigenvectors of the roots, one per row (rows of V⁻¹ for the full set).
    right : array, shape (n, m)
        Right eigenvectors, one per column.
    lag_rows : list of int
        The lag states' positions in the state vector.

    Examples
    --------
    >>> A = np.array([[0.0, 1.0, 0.0], [-1.0, -0.1, 0.05], [0.0, 0.2, -0.3]])
    >>> values, right = np.linalg.eig(A)
    >>> shares = lag_participation(np.linalg.inv(right), right, [2])
    >>> lag = int(np.argmin(np.abs(values.imag)))  # the real root near the lag's −0.3
    >>> round(float(shares[lag]), 2), bool(np.all(np.abs(np.delete(shares, lag)) < 0.05))
    (1.01, True)
    """
    left, right = np.asarray(left), np.asarray(right)
    scale = np.einsum("ji,ij->j", left, right)  # w_j u_j, 1 for V⁻¹ but kept general
    lag = np.einsum("ji,ij->j", left[:, lag_rows], right[lag_rows, :])
    return np.real(lag / scale)


def mode_labels(vectors: np.ndarray, frequencies: np.ndarray, names: list[str],
                mass: np.ndarray, lag_share: np.ndarray | None = None) -> list[str]:
    """"heave 1", "torsion 1", "gamma 1", "aero lag 1", … of each mode.

    A mode whose ``lag_share`` (:func:`lag_participation`) exceeds :data:`LAG_SHARE` is an
    aerodynamic lag root, labelled ``"aero lag n"`` whatever its frequency; the others
    are labelled by their dominant kinetic-energy share Re(q̄_i (M q)_i). ``vectors`` holds
    the coordinate amplitudes of each mode in its columns; the modes are numbered within a
    label in order of ``frequencies``, so a lag root never shifts a structural number.
    """
    bases = []
    for j in range(vectors.shape[1]):
        if lag_share is not None and lag_share[j] > LAG_SHARE:
            bases.append(LAG_LABEL)
            continue
        q = vectors[:, j]
        share = np.real(np.conj(q) * (mass @ q))
        name = names[int(np.argmax(share))]
        bases.append(base_name(name))
    labels, count = [""] * len(bases), {}
    for j in np.argsort(frequencies, kind="stable"):
        count[bases[j]] = count.get(bases[j], 0) + 1
        labels[j] = f"{bases[j]} {count[bases[j]]}"
    return labels


def oscillatory_growth(values: np.ndarray) -> float:
    """max Re p over the modes that still oscillate (Im p > 0); −inf if none does."""
    osc = values[values.imag > 0]
    return float(osc.real.max()) if osc.size else -math.inf


@dataclass(frozen=True)
class Crossing:
    """A speed found between two sweep points, with its sweep index after it."""

    v: float
    index: int
    uncertain: bool = False
    message: str = ""


def first_crossing(values: np.ndarray, speeds: np.ndarray, refine: Callable[[float, int], float],
                   tol: float, *, sign_change: bool = False) -> Crossing | None:
    """The first speed where ``values`` (one per sweep speed) turns positive, or with
    ``sign_change`` changes sign, refined by :func:`find_root` on ``refine(v, i)``
    (i: the sweep index after v, to continue from) with the sweep's values at the ends."""
    if sign_change:
        signs = np.sign(values)
        hits = np.flatnonzero((signs[1:] != signs[:-1]) & (signs[1:] != 0)) + 1
    else:
        hits = np.flatnonzero(values > 0)
    if hits.size == 0 or hits[0] == 0:
        return None
    i = int(hits[0])
    lo, hi = float(speeds[i - 1]), float(speeds[i])
    f_lo, f_hi = float(values[i - 1]), float(values[i])
    if not math.isfinite(f_lo):  # no oscillating mode at the lower end: a mode appears
        f_lo = -abs(f_hi)
    found = find_root(lambda v: _finite(refine(v, i), f_lo), lo, hi, f_lo=f_lo, f_hi=f_hi,
                      xtol=tol)
    if found.root is None:  # cannot happen with a sign change at the ends, but never raise
        return Crossing(hi, i, True, f"no clean sign change between {lo:g} and {hi:g} m/s")
    # a continuous function is nearly zero at both ends of the final bracket; noise or a
    # jump (a mode that re-solves to the other sign) is not
    residual = min(abs(found.f_lo), abs(found.f_hi))
    if residual > 0.1 * max(abs(f_lo), abs(f_hi)):
        return Crossing(found.root, i, True, f"the sign change near {found.root:.4g} m/s is "
                                             "a jump, not a clean zero crossing (noisy data?)")
    return Crossing(found.root, i)


def _finite(value: float, fallback: float) -> float:
    return value if math.isfinite(value) else fallback
