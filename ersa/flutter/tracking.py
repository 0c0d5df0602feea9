"""The one mode tracker of both flutter methods: eigenvalues assigned to modes one to one
at each wind speed, with the speed step refined where the assignment is ambiguous.

At each speed every tracked mode (its eigenvalue p and eigenvector φ at the previous
speed) is matched to one of the candidate eigenvalues λ_j (those with Im λ ≥ 0) by the
assignment problem (:func:`scipy.optimize.linear_sum_assignment`) on the cost

    c_ij = (1 − MAC(φ_i, ψ_j)) + |λ_j − p_i| / |p_i|,

MAC the modal assurance criterion of the eigenvectors. The state space assigns the
eigenvalues of its one matrix per speed (:func:`track_sweep`); p-k iterates each mode at
its own k and, at every k, assigns all the modes to that matrix's eigenvalues and gives
the mode its own (``ersa.flutter.pk``). So two modes can never take the same eigenvalue,
and two modes close in frequency but of different shape (MAC ≈ 0) are told apart by their
shapes. An assignment is *clear* when every mode's cost is at most :data:`CLEAR_RATIO`
times that of its best alternative; where it is not, the speed step is halved
(:func:`continue_modes`) down to a floor, and two modes that still cannot be told apart
there are reported: they come together (docs/theory.md, p-k).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

CLEAR_RATIO = 0.5
"""An assignment is clear when each mode's cost is at most this fraction of the cost of
the best other candidate (its own eigenvalue is at least twice as near)."""

REFINEMENTS = 8
"""How many times a speed step may be halved where the assignment is ambiguous (the floor
is the step / 2⁸)."""


@dataclass(frozen=True)
class Assignment:
    """How clearly the modes of a speed were identified.

    Attributes
    ----------
    clear : bool
        Every mode's cost is at most :data:`CLEAR_RATIO` times its best alternative's.
    pair : tuple of int or None
        When not clear: the least clear mode and the mode that took its best alternative
        (the same index twice when no tracked mode took it).
    mac : float
        The MAC between the new eigenvectors of that mode and its partner (nan without
        vectors or without a partner).
    """

    clear: bool
    pair: tuple[int, int] | None = None
    mac: float = float("nan")


def mac_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """MAC(a_i, b_j) = |a_iᴴ b_j|² / (|a_i|² |b_j|²) of the columns of ``a`` (N, n) and
    of ``b`` (..., N, m), shape (..., n, m)."""
    cross = np.abs(a.conj().T @ b) ** 2
    na = np.sum(a.real**2 + a.imag**2, axis=0)
    nb = np.sum(b.real**2 + b.imag**2, axis=-2)
    return cross / np.maximum(na[:, None] * nb[..., None, :], 1e-300)  # a zero vector: 0


def assignment_cost(values: np.ndarray, vectors: np.ndarray | None, candidates: np.ndarray,
                    candidate_vectors: np.ndarray | None = None, *, upper: bool = True
                    ) -> np.ndarray:
    """The cost c_ij of mode i (eigenvalue ``values[i]``, eigenvector ``vectors[:, i]``)
    taking candidate j (``candidates`` (..., m), eigenvectors (..., N, m)), shape
    (..., n, m). With ``upper`` the candidates with Im λ < 0 (the conjugates) are
    excluded (infinite cost); the MAC term is left out without vectors."""
    scale = np.maximum(np.abs(values), 1e-12 * max(float(np.max(np.abs(values))), 1e-300))
    cost = np.abs(candidates[..., None, :] - values[:, None]) / scale[:, None]
    if vectors is not None and candidate_vectors is not None:
        cost = cost + 1.0 - mac_matrix(vectors, candidate_vectors)
    return np.where(candidates[..., None, :].imag < 0, np.inf, cost) if upper else cost


def assign(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The one-to-one assignment of least total cost in each of a stack of cost matrices
    (..., n modes, m ≥ n candidates), with how clear it is.

    Returns the candidate each mode takes (..., n); the ratio of its cost to that of its
    best other candidate (..., n; clear when at most :data:`CLEAR_RATIO`); and the mode
    that took that other candidate (..., n; the mode itself when none did).
    """
    shape = cost.shape
    cost = cost.reshape((-1,) + shape[-2:])
    n = shape[-2]
    columns = np.argmin(cost, axis=2)  # every mode at its own minimum: already optimal
    ordered = np.sort(columns, axis=1)
    for q in np.flatnonzero(np.any(ordered[:, 1:] == ordered[:, :-1], axis=1)):
        # only where two modes want one root (scipy.optimize is slow to import: ersa flutter
        # loads it only here)
        from scipy.optimize import linear_sum_assignment

        rows, cols = linear_sum_assignment(cost[q])
        columns[q] = cols[np.argsort(rows)]
    stack, mode = np.arange(cost.shape[0])[:, None], np.arange(n)[None, :]
    own = cost[stack, mode, columns]
    other = cost.copy()
    other[stack, mode, columns] = np.inf
    alternative = np.argmin(other, axis=2)
    second = other[stack, mode, alternative]
    # no other candidate (second = inf) or a perfect match: clear
    ratio = np.where(own <= 1e-9, 0.0, own / np.maximum(second, 1e-300))
    taken = columns[:, None, :] == alternative[:, :, None]
    partner = np.where(taken.any(axis=2), np.argmax(taken, axis=2), np.arange(n))
    return tuple(a.reshape(shape[:-1]) for a in (columns, ratio, partner))


def clear_minima(cost: np.ndarray) -> np.ndarray | None:
    """The columns :func:`assign` gives one cost matrix (n modes, m candidates) when every
    mode's own minimum is a different candidate and each is clear (cost at most
    :data:`CLEAR_RATIO` times its second smallest, the best other candidate's), else None
    (then :func:`assign` and :func:`verdict` tell the pair apart). The same decision as
    theirs, without their general bookkeeping: the step of a sweep that nothing perturbs."""
    n, m = cost.shape
    if m < 2:
        return None
    columns = np.argmin(cost, axis=1)
    ordered = np.sort(columns)
    if np.any(ordered[1:] == ordered[:-1]):  # two modes want one root
        return None
    own = cost[np.arange(n), columns]
    second = np.partition(cost, 1, axis=1)[:, 1]  # the own minimum is the smallest
    ratio = np.where(own <= 1e-9, 0.0, own / np.maximum(second, 1e-300))
    return columns if float(np.max(ratio, initial=0.0)) <= CLEAR_RATIO else None


def verdict(ratio: np.ndarray, partner: np.ndarray, vectors: np.ndarray | None
            ) -> Assignment:
    """The :class:`Assignment` of one set of modes from :func:`assign`'s ratio and
    partner per mode, with the MAC of the least clear mode and its partner in the
    modes' new eigenvectors (columns of ``vectors``)."""
    worst = int(np.argmax(ratio))
    if ratio[worst] <= CLEAR_RATIO:
        return Assignment(True)
    other = int(partner[worst])
    mac = float("nan") if vectors is None or other == worst else \
        float(mac_matrix(vectors[:, [worst]], vectors[:, [other]])[0, 0])
    return Assignment(False, (worst, other), mac)


@dataclass(frozen=True)
class Modes:
    """Tracked modes at one speed: eigenvalues (n,) [1/s] and eigenvectors (N, n)."""

    values: np.ndarray
    vectors: np.ndarray | None
    converged: np.ndarray | None = None
    """(n,) whether each mode's iteration converged (p-k), else ``None``."""


class Encounters:
    """Where two modes could not be told apart even at the finest step: the speed [m/s]
    and the MAC of each pair of modes (by index), once per pair (its first speed)."""

    def __init__(self) -> None:
        self.seen: dict[tuple[int, int], tuple[float, float]] = {}

    def add(self, v: float, assignment: Assignment) -> None:
        if assignment.pair is None:
            return
        key = tuple(sorted(assignment.pair))
        if key not in self.seen:
            self.seen[key] = (float(v), assignment.mac)

    def warnings(self, labels: list[str], method: str, result) -> tuple[str, ...]:
        """One line per pair of modes that came together up to the critical speed of
        ``result`` (a :class:`~ersa.flutter.FlutterResult`; above it, or above the lowest
        speed when that is already unstable, the tracking changes no result)."""
        upto = result.v_crit
        if result.unstable_at_lowest_speed:
            upto = float(result.speeds[0])
        lines = []
        for (i, j), (v, mac) in sorted(self.seen.items(), key=lambda kv: kv[1][0]):
            if upto is not None and v > upto:
                continue
            shape = "" if not np.isfinite(mac) else f" (MAC {mac:.2f})"
            who = f"modes {labels[i]} and {labels[j]} come" if i != j else \
                f"mode {labels[i]} and a root no mode follows come"
            lines.append(f"{who} together near {v:.4g} m/s{shape}: the {method} tracking "
                         "cannot tell them apart even at its finest speed step, so their "
                         "labels may swap there")
        return tuple(lines)


Step = Callable[[float, Modes], tuple[Modes, Assignment]]
"""Solve at a speed from the modes at the previous one: the new modes and the
assignment that identified them."""


def continue_modes(step: Step, v0: float, start: Modes, v1: float, floor: float,
                   encounters: Encounters | None = None) -> Modes:
    """The modes at ``v1`` continued from ``start`` at ``v0``, the step halved where the
    assignment is ambiguous until it is clear or shorter than ``floor`` [m/s]; an
    assignment still ambiguous there is added to ``encounters``."""
    modes, assignment = step(v1, start)
    if assignment.clear:
        return modes
    if abs(v1 - v0) <= floor:
        if encounters is not None:
            encounters.add(v1, assignment)
        return modes
    middle = 0.5 * (v0 + v1)
    halfway = continue_modes(step, v0, start, middle, floor, encounters)
    return continue_modes(step, middle, halfway, v1, floor, encounters)


def track_sweep(speeds: np.ndarray, eigen: Callable[[float], tuple[np.ndarray, np.ndarray]],
                start: Modes, v_start: float | None = None,
                floor: float | None = None) -> tuple[np.ndarray, Encounters]:
    """The modes of ``start`` tracked along ``speeds`` through the eigenvalues and
    eigenvectors ``eigen(v)`` of one matrix per speed (the state space).

    ``start`` holds the modes at ``v_start`` (default ``speeds[0]``); the step between
    sweep points is refined as :func:`continue_modes` does, by default to the sweep's
    step / 2^:data:`REFINEMENTS`. Returns the eigenvalues (n_speeds, n_modes) and the
    modes that came together.
    """
    encounters = Encounters()

    def step(v: float, previous: Modes) -> tuple[Modes, Assignment]:
        values, vectors = eigen(v)
        upper = np.flatnonzero(values.imag >= 0)  # the conjugates are never candidates
        if upper.size < previous.values.size:  # not for a real A
            return previous, Assignment(True)
        values, vectors = values[upper], vectors[:, upper]
        cost = assignment_cost(previous.values, previous.vectors, values, vectors)
        columns = clear_minima(cost)
        if columns is not None:  # the usual step, at a few numpy calls
            return Modes(values[columns], vectors[:, columns]), Assignment(True)
        columns, ratio, partner = assign(cost)
        found = verdict(ratio, partner, vectors[:, columns])
        return Modes(values[columns], vectors[:, columns]), found

    if floor is None:
        gaps = np.diff(speeds)
        floor = (float(np.min(gaps)) if gaps.size else 1.0) / 2**REFINEMENTS
    tracked, modes, v_prev = [], start, speeds[0] if v_start is None else v_start
    for v in speeds:
        if v != v_prev:
            modes = continue_modes(step, float(v_prev), modes, float(v), floor, encounters)
        tracked.append(modes.values)
        v_prev = v
    return np.array(tracked).reshape(len(speeds), start.values.size), encounters


def track_modes(eigenvalue_sets: list[np.ndarray]) -> np.ndarray:
    """Order each set of eigenvalues like the previous one: one to one, by the assignment
    of least total distance in the complex plane (no eigenvectors given)."""
    tracked = [np.asarray(eigenvalue_sets[0])]
    for values in eigenvalue_sets[1:]:
        values = np.asarray(values)
        tracked.append(values[assign(assignment_cost(tracked[-1], None, values, upper=False))[0]])
    return np.array(tracked)
