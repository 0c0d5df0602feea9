"""Bracket and bisect the value where a stable/unstable predicate switches.

:func:`find_threshold` and :func:`find_thresholds_batch` bracket and bisect a predicate
such as "the free vibration at wind speed v is unstable"
(:func:`~ersa.analysis.envelope.classify_response`), the latter for many problems in
lockstep so that a simulator can run one trial speed per problem (e.g. per α0) in a single
batched call. Both drive the same
state machine, so a batched search gives exactly the sequential results; a plain root
search on a continuous function is :func:`ersa.numerics.find_root`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = ["GROWTHS", "Threshold", "find_threshold", "find_thresholds_batch"]

GROWTHS = ("linear", "doubling")
"""How the expansion step grows: equal steps, or steps that double (after
``doubling_after`` equal ones)."""


@dataclass(frozen=True)
class Threshold:
    """The stability threshold found by :func:`find_threshold`.

    Attributes
    ----------
    value : float or None
        Midpoint of the final bracket, within ``tol / 2`` of the threshold when the
        predicate is monotone (stable below, unstable above); None when no bracket was
        found. ``hi`` is the conservative choice (lowest value found unstable).
    lo, hi : float
        Final bracket: ``lo`` was found stable, ``hi`` unstable, ``hi - lo <= tol``.
        Unbracketed: the lowest and highest values evaluated.
    evaluations : tuple of (float, bool)
        Every (value, unstable) evaluated, in order.
    bracketed : bool
        False when the bracket could not be found within ``max_expand`` steps (or the
        lower limit); ``reason`` then says on which side the threshold lies.
    reason : str
        One line on the outcome.
    """

    value: float | None
    lo: float
    hi: float
    evaluations: tuple[tuple[float, bool], ...]
    bracketed: bool
    reason: str = ""

    @property
    def n_evaluations(self) -> int:
        """Number of calls of the predicate for this problem."""
        return len(self.evaluations)


@dataclass
class _Search:
    """Bracket-and-bisect state machine of one problem (shared by both drivers)."""

    lo: float
    hi: float
    tol: float
    step: float
    max_expand: int
    lower_limit: float
    doubling_after: int | None = None  # None: equal steps
    phase: str = "lo"          # lo, hi, down, up, bisect, done, failed
    expansions: int = 0
    trial: float = math.nan
    reason: str = ""
    evaluations: list[tuple[float, bool]] = field(default_factory=list)

    def _step(self) -> float:
        """The next expansion's step: ``step``, and beyond ``doubling_after`` expansions
        twice the last."""
        if self.doubling_after is None or self.expansions < self.doubling_after:
            return self.step
        return self.step * 2.0 ** (self.expansions - self.doubling_after + 1)

    def next_value(self) -> float | None:
        """The next value to evaluate, or None when finished."""
        if self.phase == "lo":
            self.trial = self.lo
        elif self.phase == "hi":
            self.trial = self.hi
        elif self.phase == "down":
            if self.hi <= self.lower_limit:
                return self._fail(f"unstable at every value tried, down to the lower limit "
                                  f"{self.lower_limit:g}")
            if self.expansions >= self.max_expand:
                return self._fail(f"unstable at every value tried, down to {self.hi:g} "
                                  f"({self.max_expand} expansion steps)")
            self.trial = max(self.hi - self._step(), self.lower_limit)
        elif self.phase == "up":
            if self.expansions >= self.max_expand:
                return self._fail(f"stable at every value tried, up to {self.lo:g} "
                                  f"({self.max_expand} expansion steps)")
            self.trial = self.lo + self._step()
        elif self.phase == "bisect":
            if self.hi - self.lo <= self.tol * (1.0 + 1e-9):
                self.phase = "done"
                self.reason = f"bracketed to [{self.lo:g}, {self.hi:g}]"
                return None
            self.trial = 0.5 * (self.lo + self.hi)
        else:
            return None
        return self.trial

    def _fail(self, reason: str) -> None:
        self.phase, self.reason = "failed", reason
        return None

    def report(self, unstable: bool) -> None:
        """Record the verdict on the value returned by the last :meth:`next_value`."""
        value, unstable = self.trial, bool(unstable)
        self.evaluations.append((value, unstable))
        if self.phase == "lo":
            if unstable:                  # threshold below lo: lo is an upper bound
                self.hi, self.phase = value, "down"
            else:
                self.phase = "hi"
        elif self.phase == "hi":
            if unstable:
                self.phase = "bisect"
            else:                         # threshold above hi: hi is a lower bound
                self.lo, self.phase = value, "up"
        elif self.phase == "down":
            self.expansions += 1
            if unstable:
                self.hi = value
            else:
                self.lo, self.phase = value, "bisect"
        elif self.phase == "up":
            self.expansions += 1
            if unstable:
                self.hi, self.phase = value, "bisect"
            else:
                self.lo = value
        elif self.phase == "bisect":
            if unstable:
                self.hi = value
            else:
                self.lo = value

    def result(self) -> Threshold:
        evaluations = tuple(self.evaluations)
        if self.phase == "done":
            return Threshold(0.5 * (self.lo + self.hi), self.lo, self.hi, evaluations, True,
                             self.reason)
        values = [v for v, _ in evaluations]
        return Threshold(None, min(values), max(values), evaluations, False, self.reason)


def _check_search(lo: float, hi: float, tol: float, step: float | None, max_expand: int,
                  lower_limit: float | None, growth: str = "linear",
                  doubling_after: int = 0) -> tuple[float, float, int | None]:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"lo and hi must be finite, got {lo!r} and {hi!r}")
    if not lo < hi:
        raise ValueError(f"lo must be below hi, got lo={lo!r}, hi={hi!r}")
    if not (math.isfinite(tol) and tol > 0.0):
        raise ValueError(f"tol must be finite and > 0, got {tol!r}")
    if step is not None and not (math.isfinite(step) and step > 0.0):
        raise ValueError(f"step must be finite and > 0, got {step!r}")
    if isinstance(max_expand, bool) or not isinstance(max_expand, int | np.integer) \
            or max_expand < 0:
        raise ValueError(f"max_expand must be an integer >= 0, got {max_expand!r}")
    limit = -math.inf if lower_limit is None else float(lower_limit)
    if math.isnan(limit) or limit > lo:
        raise ValueError(f"lower_limit must be <= lo, got {lower_limit!r} with lo={lo!r}")
    if growth not in GROWTHS:
        raise ValueError(f"growth must be one of {', '.join(GROWTHS)}, got {growth!r}")
    if isinstance(doubling_after, bool) or not isinstance(doubling_after, int | np.integer) \
            or doubling_after < 0:
        raise ValueError(f"doubling_after must be an integer >= 0, got {doubling_after!r}")
    return ((hi - lo if step is None else float(step)), limit,
            int(doubling_after) if growth == "doubling" else None)


def find_threshold(is_unstable: Callable[[float], bool], lo: float, hi: float,
                   tol: float = 0.1, step: float | None = None, max_expand: int = 10,
                   on_evaluate: Callable[[float, bool], object] | None = None, *,
                   lower_limit: float | None = None, growth: str = "linear",
                   doubling_after: int = 0) -> Threshold:
    """Bracket and bisect the value where a predicate turns from stable to unstable.

    The predicate is assumed monotone: stable (False) below the threshold, unstable (True)
    above, e.g. a free vibration at wind speed v classified by :func:`classify_response`.

    1. Bracket. ``is_unstable(lo)`` is evaluated first. If it is True, lo becomes the
       upper bound and the lower bound steps down by ``step`` until a stable value is
       found. Otherwise ``is_unstable(hi)``; if False, hi becomes the lower bound and the
       upper bound steps up by ``step`` until an unstable value is found. With
       ``growth="doubling"`` each step beyond the first ``doubling_after`` is twice the
       last (a threshold far from the first guess is reached in logarithmically many
       steps; the bisection then starts from the last step's width). At most
       ``max_expand`` steps are taken in all; beyond them (or once the lower bound has
       reached ``lower_limit``) the result has ``bracketed=False`` and ``value=None``.
    2. Bisect the bracket [lo, hi] until ``hi - lo <= tol``.

    From a bracket of width w, that is 2 + ceil(log2(w / tol)) evaluations.

    Parameters
    ----------
    is_unstable : callable
        ``is_unstable(value: float) -> bool``; True when unstable at ``value``.
    lo, hi : float
        Initial bracket, lo < hi [unit of the value, e.g. m/s].
    tol : float
        Width of the final bracket [same unit] (default 0.1).
    step : float, optional
        Expansion step [same unit]; the initial width ``hi - lo`` by default.
    max_expand : int
        Most expansion steps beyond the initial bracket (default 10).
    on_evaluate : callable, optional
        ``on_evaluate(value, unstable)`` after every evaluation, e.g. for progress.
    lower_limit : float, optional
        The lower bound never steps below this (e.g. 0.0 for a wind speed); none by
        default. Must be <= lo.
    growth : {"linear", "doubling"}
        Equal expansion steps (default), or steps that double after ``doubling_after``
        equal ones (:data:`GROWTHS`).
    doubling_after : int
        With ``growth="doubling"``: the expansion steps of ``step`` before the first of
        twice the last (default 0: the expansions are 2, 4, 8, ... ``step``; 2: ``step``,
        ``step``, 2, 4, ... ``step``); ignored for "linear".

    Returns
    -------
    Threshold

    Raises
    ------
    ValueError
        For a bracket that is not finite with lo < hi, a tol or step that is not > 0, a
        max_expand or doubling_after that is not a non-negative integer, lower_limit > lo,
        or an unknown growth.

    Examples
    --------
    >>> found = find_threshold(lambda v: v > 47.31, 30.0, 50.0, tol=0.1)
    >>> found.bracketed, round(found.value, 3), found.n_evaluations
    (True, 47.305, 10)
    >>> far = find_threshold(lambda v: v > 130.0, 30.0, 34.0, growth="doubling")
    >>> [v for v, _ in far.evaluations[:6]]
    [30.0, 34.0, 42.0, 58.0, 90.0, 154.0]
    """
    lo, hi = float(lo), float(hi)
    step_value, limit, doubling = _check_search(lo, hi, tol, step, max_expand, lower_limit,
                                                growth, doubling_after)
    search = _Search(lo, hi, float(tol), step_value, int(max_expand), limit, doubling)
    while (value := search.next_value()) is not None:
        unstable = bool(is_unstable(value))
        search.report(unstable)
        if on_evaluate is not None:
            on_evaluate(value, unstable)
    return search.result()


def find_thresholds_batch(is_unstable_many: Callable[[np.ndarray], np.ndarray],
                          lo: float | Sequence[float] | np.ndarray,
                          hi: float | Sequence[float] | np.ndarray, n_problems: int,
                          tol: float = 0.1, step: float | Sequence[float] | None = None,
                          max_expand: int = 10,
                          on_evaluate: Callable[[np.ndarray, np.ndarray], object] | None = None,
                          *, lower_limit: float | None = None, growth: str = "linear",
                          doubling_after: int = 0) -> tuple[Threshold, ...]:
    """:func:`find_threshold` for many problems at once, one trial value per problem.

    All problems bracket and bisect in lockstep: each round, ``is_unstable_many`` gets the
    next trial value of every problem (e.g. the next wind speed for each α0) and can
    evaluate them in a single batched simulation. Each problem follows exactly the
    sequence of :func:`find_threshold` with the same arguments, so the results equal the
    sequential ones.

    Parameters
    ----------
    is_unstable_many : callable
        ``is_unstable_many(values) -> bool array``, both of shape (n_problems,). Problems
        already finished get NaN in ``values``; their entries of the result are ignored
        (skip their simulation). It is never called with every entry NaN.
    lo, hi : float or array_like
        Initial brackets, scalars or shape (n_problems,), lo < hi for each.
    n_problems : int
        Number of problems, >= 1.
    tol : float
        Width of the final brackets (default 0.1).
    step : float or array_like, optional
        Expansion steps, scalar or shape (n_problems,); ``hi - lo`` by default.
    max_expand : int
        Most expansion steps per problem (default 10).
    on_evaluate : callable, optional
        ``on_evaluate(values, unstable)`` after every round, with the arrays passed to and
        returned by ``is_unstable_many``.
    lower_limit, growth, doubling_after
        As in :func:`find_threshold`, for every problem.

    Returns
    -------
    tuple of Threshold
        One per problem, in order.

    Raises
    ------
    ValueError
        For bad arguments (as in :func:`find_threshold`, per problem), shapes that do not
        broadcast to (n_problems,), or a result of ``is_unstable_many`` of another shape.

    Examples
    --------
    >>> import numpy as np
    >>> limits = np.array([31.7, 40.0, 56.2])
    >>> found = find_thresholds_batch(lambda v: v > limits, 35.0, 50.0, 3)
    >>> [round(f.value, 2) for f in found]
    [31.69, 40.01, 56.18]
    """
    if isinstance(n_problems, bool) or not isinstance(n_problems, int | np.integer) \
            or n_problems < 1:
        raise ValueError(f"n_problems must be an integer >= 1, got {n_problems!r}")
    n = int(n_problems)

    def per_problem(name: str, value) -> np.ndarray:
        array = np.asarray(value, dtype=float)
        if array.ndim > 1 or (array.ndim == 1 and array.size != n):
            raise ValueError(f"{name} must be a scalar or have shape ({n},), got {array.shape}")
        return np.broadcast_to(array, (n,))

    los, his = per_problem("lo", lo), per_problem("hi", hi)
    steps = [None] * n if step is None else list(per_problem("step", step))
    searches = []
    for k in range(n):
        step_k, limit, doubling = _check_search(float(los[k]), float(his[k]), tol, steps[k],
                                                max_expand, lower_limit, growth,
                                                doubling_after)
        searches.append(_Search(float(los[k]), float(his[k]), float(tol), step_k,
                                int(max_expand), limit, doubling))
    while True:
        values = np.array([np.nan if (v := s.next_value()) is None else v for s in searches])
        active = np.isfinite(values)
        if not active.any():
            break
        unstable = np.asarray(is_unstable_many(values.copy()))
        if unstable.shape != (n,):
            raise ValueError(f"is_unstable_many returned shape {unstable.shape}, expected ({n},)")
        unstable = unstable.astype(bool)
        for k in np.flatnonzero(active):
            searches[k].report(bool(unstable[k]))
        if on_evaluate is not None:
            on_evaluate(values, unstable)
    return tuple(s.result() for s in searches)
