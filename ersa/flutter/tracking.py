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

The state space's sweep needs no eigenvectors where the eigenvalues alone are clear
(:func:`track_sweep` with ``values``, :class:`PredictedSteps`): each mode's eigenvalue is
predicted from its last two speeds, linearly in v, and takes the candidate nearest the
prediction when that is at most :data:`PREDICTED_RATIO` times as far as the next nearest,
one to one, and no two modes pass within :data:`NEAR` of each other in the step. Only
where that fails (a crossing or veering pair) are the eigenvectors computed, at that
speed and the one before, and the step taken by the full cost above; the eigenvectors go
on deciding until the eigenvalues alone agree with them (docs/theory.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

CLEAR_RATIO = 0.5
"""An assignment is clear when each mode's cost is at most this fraction of the cost of
the best other candidate (its own eigenvalue is at least twice as near)."""

PREDICTED_RATIO = 0.25
"""The eigenvalue-only step of a sweep is taken when each mode's distance from its predicted
eigenvalue is at most this fraction of its distance to the next nearest candidate (four
times nearer); otherwise the eigenvectors decide (:func:`track_sweep`)."""

NEAR = 1.0
"""Two modes pass near each other within a step when their separation comes within this
multiple of its change over the step: then the eigenvectors decide (:class:`PredictedSteps`)."""

CHUNK = 1_000_000
"""Most elements of one of :class:`PredictedSteps`'s work arrays (a sweep of 20 000 speeds
over 48 modes is decided in blocks)."""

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


def clear_minima(cost: np.ndarray, ratio: float = CLEAR_RATIO) -> np.ndarray | None:
    """The columns :func:`assign` gives one cost matrix (n modes, m candidates) when every
    mode's own minimum is a different candidate and each is clear (cost at most ``ratio``,
    by default :data:`CLEAR_RATIO`, times its second smallest, the best other candidate's),
    else None (then :func:`assign` and :func:`verdict` tell the pair apart). The same
    decision as theirs, without their general bookkeeping: the step of a sweep that nothing
    perturbs."""
    n, m = cost.shape
    if m < 2:
        return None
    columns = cost.argmin(axis=1)
    ordered = np.sort(columns)
    if (ordered[1:] == ordered[:-1]).any():  # two modes want one root
        return None
    own = cost[np.arange(n), columns]
    second = np.partition(cost, 1, axis=1)[:, 1]  # the own minimum is the smallest
    # clear: a perfect match, or at most `ratio` times the best other candidate's cost
    return columns if ((own <= ratio * second) | (own <= 1e-9)).all() else None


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
                floor: float | None = None, values: np.ndarray | None = None
                ) -> tuple[np.ndarray, Encounters]:
    """The modes of ``start`` tracked along ``speeds`` through the eigenvalues and
    eigenvectors ``eigen(v)`` of one matrix per speed (the state space).

    ``start`` holds the modes at ``v_start`` (default ``speeds[0]``); the step between
    sweep points is refined as :func:`continue_modes` does, by default to the sweep's
    step / 2^:data:`REFINEMENTS`. With ``values`` (n_speeds, m), the eigenvalues of the
    matrix at each sweep speed, the steps are taken on them alone where that is clear
    (:class:`PredictedSteps`), and ``eigen`` is called only where it is not: at that speed
    and the one before (for the modes' eigenvectors there). The first step, and each step
    after one the eigenvalues could not decide, is taken by the eigenvectors until the
    eigenvalues alone agree with them. Returns the eigenvalues (n_speeds, n_modes) and the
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

    speeds = np.asarray(speeds, dtype=float)
    if floor is None:
        gaps = np.diff(speeds)
        floor = (float(np.min(gaps)) if gaps.size else 1.0) / 2**REFINEMENTS
    v_prev = float(speeds[0] if v_start is None else v_start)
    fast = None
    if values is not None and speeds.size > 2 and v_prev == speeds[0] \
            and np.all(np.diff(speeds) != 0):
        fast = PredictedSteps(speeds, np.asarray(values))
    where: list[np.ndarray | None] = [None] * speeds.size  # the modes among fast's roots
    tracked, modes, k = [], start, 0
    vectors_needed = True  # the first step has no predictor: the eigenvectors decide it
    while k < speeds.size:
        v = float(speeds[k])
        if v != v_prev:
            if fast is not None and not vectors_needed:
                taken = fast.run(k, where[k - 1], where[k - 2] if k >= 2 else None)
                for columns in taken:
                    where[k] = columns
                    tracked.append(fast.roots[k, columns])
                    k += 1
                if taken:
                    modes, v_prev = Modes(tracked[-1], None), float(speeds[k - 1])
                    continue
            taken = None if fast is None or k < 2 else fast.run(k, where[k - 1], where[k - 2],
                                                                  limit=1)
            if modes.vectors is None:  # the eigenvectors at v_prev, in the modes' order
                modes = with_vectors(modes, *eigen(v_prev))
            modes = continue_modes(step, v_prev, modes, v, floor, encounters)
            # past a step the eigenvalues could not decide, the eigenvectors go on deciding
            # until the eigenvalues alone are clear and agree with them
            where[k] = None if fast is None else fast.locate(k, modes.values)
            vectors_needed = not taken or where[k] is None or \
                not np.array_equal(taken[0], where[k])
        elif fast is not None:
            where[k] = fast.locate(k, modes.values)
        tracked.append(modes.values)
        v_prev, k = v, k + 1
    return np.array(tracked).reshape(len(speeds), start.values.size), encounters


class PredictedSteps:
    """The eigenvalue-only steps of a sweep, decided for every root at every speed at once.

    Each root of speed k − 1 with Im λ > 0 (a row; the modes are among them) is predicted
    at speed k linearly in v from its value and that of its nearest root at k − 2, and
    takes the candidate (Im λ ≥ 0) of speed k nearest that prediction, by
    |λ_j − p̂| / |p̂|. :meth:`run` then follows the modes through these choices while they
    are clear (each at most :data:`PREDICTED_RATIO` times its next nearest candidate's
    distance), one to one, consistent (the mode's own root at k − 2 is the one its
    velocity was taken from) and no two modes pass near each other. A prediction off by
    O(Δv²) keeps that margin except where two roots come near each other: a crossing or
    veering pair, which the eigenvectors tell apart.

    Parameters
    ----------
    speeds : (K,) array
        The sweep [m/s], strictly monotonic.
    values : (K, m) array
        The eigenvalues of the matrix at each speed [1/s].
    """

    def __init__(self, speeds: np.ndarray, values: np.ndarray) -> None:
        kind = np.where(values.imag > 0, 0, np.where(values.imag == 0, 1, 2))
        order = np.argsort(kind, axis=1, kind="stable")  # oscillating, real, conjugates
        kind = np.take_along_axis(kind, order, axis=1)
        width = int(np.max(np.sum(kind < 2, axis=1)))
        self.rows = max(int(np.max(np.sum(kind == 0, axis=1))), 1)
        roots = np.take_along_axis(values, order, axis=1)[:, :width]
        valid = kind[:, :width] < 2
        self.roots = np.where(valid, roots, 1e150 + 1e150j)  # far from every root
        self.speeds = speeds
        # the real roots are no rows: their back, column and clarity say "not clear"
        self.back = np.full(self.roots.shape, -1)
        self.columns = np.zeros(self.roots.shape, dtype=int)
        self.clear = np.zeros(self.roots.shape, dtype=bool)
        # in blocks of speeds, so that a block's (speeds, rows, roots) arrays stay small
        block = max(1, CHUNK // (self.rows * width))
        for first in range(1, speeds.size, block):
            self._decide(first, min(speeds.size, first + block), valid)

    def _decide(self, first: int, end: int, valid: np.ndarray) -> None:
        """``back`` of speeds first … end − 1, then their predictions and choices (from
        speed 2 on)."""
        rows, roots, speeds = self.rows, self.roots, self.speeds
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            # back[k, r]: the root of speed k − 1 nearest row r of speed k
            distance = np.abs(roots[first:end, :rows, None] - roots[first - 1:end - 1, None, :])
            distance[~np.broadcast_to(valid[first - 1:end - 1, None, :], distance.shape)] = \
                np.inf
            self.back[first:end, :rows] = np.argmin(distance, axis=2)
            first = max(first, 2)
            if first >= end or roots.shape[1] < 2:
                return
            # the rows of k − 1 predicted at k
            now = roots[first - 1:end - 1, :rows]
            before = np.take_along_axis(roots[first - 2:end - 2], self.back[first - 1:end - 1,
                                                                             :rows], axis=1)
            ratio = (speeds[first:end] - speeds[first - 1:end - 1]) \
                / (speeds[first - 1:end - 1] - speeds[first - 2:end - 2])
            predicted = now + (now - before) * ratio[:, None]
            cost = np.abs(roots[first:end, None, :] - predicted[:, :, None])
            cost /= np.maximum(np.abs(predicted), 1e-300)[:, :, None]
            cost[~np.broadcast_to(valid[first:end, None, :], cost.shape)] = np.inf
            columns = np.argmin(cost, axis=2)
            own = np.take_along_axis(cost, columns[..., None], axis=2)[..., 0]
            second = np.partition(cost, 1, axis=2)[..., 1]
            self.columns[first:end, :rows] = columns
            self.clear[first:end, :rows] = np.isfinite(own) & (
                (own <= PREDICTED_RATIO * second) | (own <= 1e-9))

    def run(self, k: int, now: np.ndarray | None, before: np.ndarray | None,
            limit: int | None = None) -> list[np.ndarray]:
        """The modes' roots (indices into ``roots``) at speeds k, k + 1, … (at most
        ``limit``) taken by eigenvalue alone from their roots ``now`` at k − 1 and
        ``before`` at k − 2, up to the first step that is not clear."""
        most = max(1, CHUNK // max(1, now.size if now is not None else 1) ** 2)
        end = min(self.speeds.size, k + (most if limit is None else min(limit, most)))
        if k < 2 or k >= end or now is None or before is None:
            return []
        chain = [before, now]  # the choices followed to the end, then checked all at once
        for j in range(k, end):
            chain.append(self.columns[j, chain[-1]])
        chain = np.array(chain)  # (2 + steps, n): the modes' roots from speed k − 2 on
        rows, steps = chain[1:-1], end - k
        ok = (np.take_along_axis(self.back[k - 1:end - 1], rows, axis=1) == chain[:-2]).all(1)
        ok &= np.take_along_axis(self.clear[k:end], rows, axis=1).all(axis=1)
        ordered = np.sort(chain[2:], axis=1)
        ok &= (ordered[:, 1:] != ordered[:, :-1]).all(axis=1)  # one to one
        # a velocity from another root than the mode's own, a real root, an unclear or
        # shared choice: the run stops before that step
        steps = int(np.argmin(ok)) if not ok.all() else steps
        if steps == 0:
            return []
        # two modes whose roots pass near each other within a step (a crossing, or a
        # veering that swaps their shapes) are told apart by their eigenvectors: the
        # separation s(t) = s0 + t (s1 − s0), t in [0, 1], comes within NEAR |s1 − s0|
        # of zero
        values = np.take_along_axis(self.roots[k - 1:k + steps], chain[1:steps + 2], axis=1)
        s0 = values[:-1, :, None] - values[:-1, None, :]
        change = (values[1:, :, None] - values[1:, None, :]) - s0
        size = change.real**2 + change.imag**2
        t = np.clip(-(change.real * s0.real + change.imag * s0.imag)
                    / np.maximum(size, 1e-300), 0.0, 1.0)
        closest = s0 + t * change
        # strictly below: a mode with itself (s0 = s1 = 0) is never near
        near = (closest.real**2 + closest.imag**2 < NEAR**2 * size).any(axis=(1, 2))
        if near.any():
            steps = int(np.argmax(near))
        return list(chain[2:2 + steps])

    def locate(self, k: int, values: np.ndarray) -> np.ndarray | None:
        """The roots of speed k that are ``values`` (the same eigenvalues from another
        solve, equal to round-off), or None where that is not clear one to one."""
        cost = np.abs(self.roots[k] - values[:, None])
        cost /= np.maximum(np.abs(values), 1e-300)[:, None]
        return clear_minima(cost, PREDICTED_RATIO)


def with_vectors(modes: Modes, values: np.ndarray, vectors: np.ndarray) -> Modes:
    """``modes`` (their eigenvalues only) with their eigenvectors, from the eigenvalues and
    eigenvectors of the same matrix: each mode takes the root its eigenvalue is (to
    round-off), one to one."""
    upper = np.flatnonzero(values.imag >= 0)
    if upper.size < modes.values.size:  # not for a real A
        return Modes(modes.values, None)
    cost = assignment_cost(modes.values, None, values[upper])
    columns = clear_minima(cost)
    if columns is None:  # a double root: one to one all the same
        columns = assign(cost)[0]
    columns = upper[columns]
    return Modes(values[columns], vectors[:, columns])


def track_modes(eigenvalue_sets: list[np.ndarray]) -> np.ndarray:
    """Order each set of eigenvalues like the previous one: one to one, by the assignment
    of least total distance in the complex plane (no eigenvectors given)."""
    tracked = [np.asarray(eigenvalue_sets[0])]
    for values in eigenvalue_sets[1:]:
        values = np.asarray(values)
        tracked.append(values[assign(assignment_cost(tracked[-1], None, values, upper=False))[0]])
    return np.array(tracked)
