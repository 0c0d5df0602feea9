"""Small numerical pieces shared by the analyses: one of each.

* :func:`find_root`: the bracketing root search (Brent's method, as scipy's ``brentq``),
  which never raises on a bracket whose ends do not have opposite signs (a noisy or flat
  function) but says so;
* :func:`pchip_coefficients`: the shape-preserving cubic (PCHIP) of scipy's
  ``PchipInterpolator``, in numpy (scipy.interpolate costs a command 0.3–0.5 s to import);
* :func:`blend_gains`: the gain-scheduled blend of Eq. (12), on numbers, numpy arrays or
  CasADi expressions;
* :func:`solve_convex`, :func:`solved` and :func:`status_text`: every cvxpy solve of ersa
  (the LMIs, the RFA's mass bound), with one feasibility rule: only ``"optimal"`` counts.
* :func:`balancing`: the diagonal units of states and inputs that balance a set of linear
  design models (:class:`Scaling`), in which every SDP and NLP of the design is posed.
* :func:`content_key`: a digest of a description's content (frozen dataclasses, mappings,
  sequences, numbers, arrays), the key of every in-memory cache of built models.
* :func:`single_threaded_blas`: one BLAS thread while ersa's many small dense solves run
  (the RFA fits): a threaded BLAS makes them 30–100 times slower on a busy machine.
* :func:`without_huge_pages`: numpy's large arrays without transparent huge pages while
  the runs of a simulation batch make and drop them, and :func:`reused_heap`: the C heap
  keeping the memory of those arrays for the next ones meanwhile.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

__all__ = ["RootResult", "Scaling", "balancing", "blend_gains", "content_key", "find_root",
           "pchip_coefficients", "single_threaded_blas", "solve_convex", "solved",
           "reused_heap", "status_text", "without_huge_pages"]


@dataclass(frozen=True)
class RootResult:
    """Outcome of :func:`find_root`.

    Attributes
    ----------
    root : float or None
        The root found, None when the ends do not bracket one.
    lo, hi : float
        The tightest evaluated bracket: ``lo`` carries the sign of f at the lower end, ``hi``
        the other (the initial ends when no root is bracketed).
    f_lo, f_hi : float
        f at ``lo`` and ``hi``.
    converged : bool
        True when the bracket was narrowed to ``xtol``.
    uncertain : bool
        True when the ends did not have opposite signs (or f was not finite there), so
        nothing can be said of a root inside.
    evaluations : int
        Calls of f, the given end values not counted.
    """

    root: float | None
    lo: float
    hi: float
    f_lo: float
    f_hi: float
    converged: bool
    uncertain: bool
    evaluations: int


def _sign(value: float) -> int:
    return (value > 0) - (value < 0)


def find_root(f: Callable[[float], float], lo: float, hi: float, *,
              f_lo: float | None = None, f_hi: float | None = None,
              xtol: float = 1e-8, maxiter: int = 100) -> RootResult:
    """A root of ``f`` in ``[lo, hi]`` by Brent's method (as :func:`scipy.optimize.brentq`).

    Parameters
    ----------
    f : callable
        Scalar function of one float. A predicate may be passed as ``±1`` (for example
        ``lambda x: 1.0 if unstable(x) else -1.0``): the search then narrows the bracket
        around the switch like a bisection.
    lo, hi : float
        The bracket.
    f_lo, f_hi : float, optional
        f at ``lo`` and ``hi`` when already known (not evaluated again).
    xtol : float
        Absolute tolerance on the root: the final bracket is narrower than ``xtol``.
    maxiter : int
        Iteration limit of ``brentq``; reaching it gives ``converged=False``.

    Returns
    -------
    RootResult
        Never raises for a bracket without a sign change: ``uncertain`` is then True and
        ``root`` None.

    Examples
    --------
    >>> result = find_root(lambda x: x * x - 2.0, 0.0, 2.0, xtol=1e-12)
    >>> round(result.root, 10), result.converged
    (1.4142135624, True)
    >>> find_root(lambda x: x * x + 1.0, -1.0, 1.0).uncertain
    True
    """
    lo, hi = float(lo), float(hi)
    evaluated: list[tuple[float, float]] = []

    def counted(x: float) -> float:
        value = float(f(x))
        evaluated.append((x, value))
        return value

    f_lo = counted(lo) if f_lo is None else float(f_lo)
    f_hi = counted(hi) if f_hi is None else float(f_hi)
    if not (math.isfinite(f_lo) and math.isfinite(f_hi)) or _sign(f_lo) * _sign(f_hi) > 0:
        return RootResult(None, lo, hi, f_lo, f_hi, False, True, len(evaluated))
    if f_lo == 0.0 or f_hi == 0.0:
        root = lo if f_lo == 0.0 else hi
        return RootResult(root, lo, hi, f_lo, f_hi, True, False, len(evaluated))
    known = {lo: f_lo, hi: f_hi}

    def g(x: float) -> float:
        return known[x] if x in known else counted(x)

    evaluated.clear()
    root, converged = _brent(g, lo, hi, f_lo, f_hi, xtol, maxiter)
    # The tightest evaluated pair with opposite signs around the switch.
    s_lo = _sign(f_lo)
    b_lo, v_lo, b_hi, v_hi = lo, f_lo, hi, f_hi
    for x, value in evaluated:
        if not math.isfinite(value):
            continue
        if _sign(value) == s_lo and x > b_lo and x < b_hi:
            b_lo, v_lo = x, value
        elif _sign(value) == -s_lo and b_lo < x < b_hi:
            b_hi, v_hi = x, value
    return RootResult(None if root is None else float(root), b_lo, b_hi, v_lo, v_hi,
                      converged, False, len(evaluated))


def _brent(f: Callable[[float], float], a: float, b: float, fa: float, fb: float,
           xtol: float, maxiter: int, rtol: float = 4 * 2.220446049250313e-16
           ) -> tuple[float | None, bool]:
    """Brent's method as scipy's ``brentq`` (its brentq.c, line for line) in Python:
    the same iterates, without importing scipy.optimize (0.2–0.6 s) into every command
    that searches one root. (None, False) when f is not finite inside the bracket."""
    xpre, xcur, fpre, fcur = a, b, fa, fb
    xblk = fblk = spre = scur = 0.0
    for _ in range(maxiter):
        if fpre != 0 and fcur != 0 and (fpre > 0) != (fcur > 0):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0 or abs(sbis) < delta:
            return xcur, True
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:  # secant
                stry = -fcur * (xcur - xpre) / (fcur - fpre)
            else:  # inverse quadratic interpolation
                dpre = (fpre - fcur) / (xpre - xcur)
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):
                spre, scur = scur, stry
            else:  # bisection
                spre, scur = sbis, sbis
        else:
            spre, scur = sbis, sbis
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0 else -delta)
        fcur = f(xcur)
        if not math.isfinite(fcur):
            return None, False
    return xcur, False


def pchip_coefficients(x: Any, y: Any, slopes: str = "harmonic") -> Any:
    """Piecewise-cubic coefficients of a shape-preserving Hermite cubic through (x, y):
    shape (4, n − 1, ...), highest power first, in powers of (x − x_i) on [x_i, x_{i+1}].

    ``slopes = "harmonic"`` is scipy's PCHIP (``PchipInterpolator(x, y, axis=0).c``):
    Fritsch & Butland's weighted harmonic mean of the secants inside. ``"parabolic"``
    takes the slope of the parabola through three points (exact for quadratics, so
    third-order accurate on smooth data) and limits it as Hyman (1983) does: zero at a
    local extremum of the data, at most three times the smaller neighbouring secant
    elsewhere. Both use the three-point shape-preserving formula at the ends, and both
    keep every cubic monotone between monotone data (the slopes lie in Fritsch and
    Carlson's square [0, 3]² of the secant), so the interpolant never leaves the range of
    its two neighbouring points.

    Examples
    --------
    >>> c = pchip_coefficients([0.0, 1.0, 2.0], [0.0, 1.0, 1.0])
    >>> c.shape, float(c[3, 1]), float(c[2, 1])  # y and slope at x = 1: flat (extremum)
    ((4, 2), 1.0, 0.0)
    """
    import numpy as np

    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    h = np.diff(x).reshape((-1,) + (1,) * (y.ndim - 1))
    m = np.diff(y, axis=0) / h
    if x.size == 2:
        d = np.concatenate([m, m])
    else:
        d = np.zeros_like(y)
        w1, w2 = 2 * h[1:] + h[:-1], h[1:] + 2 * h[:-1]
        same = (np.sign(m[1:]) == np.sign(m[:-1])) & (m[1:] != 0) & (m[:-1] != 0)
        if slopes == "parabolic":
            h0, h1 = h[:-1], h[1:]
            mean = (h1 * m[:-1] + h0 * m[1:]) / (h0 + h1)
            limit = 3.0 * np.minimum(np.abs(m[:-1]), np.abs(m[1:]))
            mean = np.sign(mean) * np.minimum(np.abs(mean), limit)
        elif slopes == "harmonic":
            with np.errstate(divide="ignore", invalid="ignore"):
                mean = (w1 + w2) / (w1 / m[:-1] + w2 / m[1:])
        else:
            raise ValueError(f"slopes must be harmonic or parabolic, got {slopes!r}")
        d[1:-1] = np.where(same, mean, 0.0)
        for end, (h0, h1, m0, m1) in ((0, (h[0], h[1], m[0], m[1])),
                                      (-1, (h[-1], h[-2], m[-1], m[-2]))):
            e = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
            e = np.where(np.sign(e) != np.sign(m0), 0.0, e)
            e = np.where((np.sign(m0) != np.sign(m1)) & (np.abs(e) > 3 * np.abs(m0)),
                         3 * m0, e)
            d[end] = e
    t = (d[:-1] + d[1:] - 2 * m) / h
    return np.stack([t / h, (m - d[:-1]) / h - t, d[:-1], y[:-1]])


def blend_gains(K1: Any, K2: Any, rho: Any) -> Any:
    """The gain-scheduled blend of Eq. (12): ½(1 + ρ) K1 + ½(1 − ρ) K2.

    ``rho`` is cos γ of the arm, so K1 acts at ρ = 1 and K2 at ρ = −1. Works on floats,
    sequences, numpy arrays and CasADi expressions (sequences become numpy arrays).

    Parameters
    ----------
    K1, K2 : array_like or casadi expression
        The gains at ρ = 1 and ρ = −1.
    rho : float, array or casadi expression
        The scheduling parameter ρ ∈ [−1, 1].

    Examples
    --------
    >>> blend_gains((1.0, 2.0), (3.0, 4.0), 0.0).tolist()
    [2.0, 3.0]
    """
    K1, K2 = (K if type(K).__module__.startswith("casadi") or isinstance(K, float | int)
              else _array(K) for K in (K1, K2))
    return 0.5 * ((1 + rho) * K1 + (1 - rho) * K2)


def _array(value: Any) -> Any:
    import numpy as np

    return np.asarray(value, dtype=float)


class _ProcessSetting:
    """A process-wide setting held by nested or concurrent users: ``apply()`` runs as the
    first of them enters, ``restore()`` as the last leaves (:meth:`held`)."""

    def __init__(self, apply: Callable[[], None], restore: Callable[[], None]) -> None:
        self._lock = threading.Lock()
        self._apply, self._restore = apply, restore
        self.users = 0

    @contextmanager
    def held(self) -> Iterator[None]:
        with self._lock:
            if self.users == 0:
                self._apply()
            self.users += 1
        try:
            yield
        finally:
            with self._lock:
                self.users -= 1
                if self.users == 0:
                    self._restore()


_BLAS_STATE: dict[str, Any] = {"limit": None}  # the limit is process-wide


def _limit_blas() -> None:
    if "controller" not in _BLAS_STATE:
        import scipy.linalg  # noqa: F401 - scipy's own OpenBLAS: loaded, limited too
        from threadpoolctl import ThreadpoolController

        _BLAS_STATE["controller"] = ThreadpoolController()
    _BLAS_STATE["limit"] = _BLAS_STATE["controller"].limit(limits=1, user_api="blas")


def _restore_blas() -> None:
    _BLAS_STATE["limit"].restore_original_limits()
    _BLAS_STATE["limit"] = None


_BLAS = _ProcessSetting(_limit_blas, _restore_blas)


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run the block (or the decorated function) with one BLAS thread, then restore.

    The RFA fits solve thousands of least-squares problems of a few hundred rows and a
    dozen columns. OpenBLAS runs one of more than about 9 000 entries on all its threads
    (its dgemv threshold), and on a 2-core machine shared with other work a call then waits
    for a second core: 848 × 12 rows took 6–16 ms of CPU (25–60 ms wall) against 0.2 ms on
    one thread. One thread costs nothing on these sizes. The limit is set by the first of
    nested or concurrent users and restored by the last. The loaded BLAS libraries are
    found once (a scan of about 5 ms); setting the limit then takes some 20 µs, so that a
    wind record (:mod:`ersa.wind.synthesis`) can take it on every call.

    Examples
    --------
    >>> import numpy as np
    >>> with single_threaded_blas():
    ...     x = np.linalg.lstsq(np.eye(3), np.ones(3), rcond=None)[0]
    >>> x.tolist()
    [1.0, 1.0, 1.0]
    """
    with _BLAS.held():
        yield


_PAGES_STATE: dict[str, Any] = {"before": True}  # numpy's setting is global


def _hugepage_switch() -> Callable[[bool], Any] | None:
    """numpy's private ``_set_madvise_hugepage``, None where it has none."""
    import numpy as np

    core = getattr(np, "_core", None) or getattr(np, "core", None)
    return getattr(getattr(core, "multiarray", None), "_set_madvise_hugepage", None)


def _pages_off() -> None:
    switch = _hugepage_switch()
    if switch is not None:
        _PAGES_STATE["before"] = bool(switch(False))


def _pages_back() -> None:
    switch = _hugepage_switch()
    if switch is not None:
        switch(_PAGES_STATE["before"])


_PAGES = _ProcessSetting(_pages_off, _pages_back)


@contextmanager
def without_huge_pages() -> Iterator[None]:
    """Run the block with numpy asking no transparent huge pages for its large arrays
    (numpy's default on Linux is ``madvise(MADV_HUGEPAGE)`` on each one of 4 MiB or
    more), then restore; set by the first of nested or concurrent users, restored by the
    last. A forked child inherits the setting.

    Why: the runs of a batch make and drop arrays of tens of MB (winds, states, outputs).
    With huge pages, 18 scenarios of 3600 s took 0.15-0.84 s of kernel time (median
    0.46 s, of 2.3-3.3 s) in one process, and this process's share of them beside a
    forked child 0.57-0.65 s; without, that share took 0.16-0.22 s and its user time was
    the same (``ersa bench``
    (b2), benchmarks/README.md). Where numpy offers no switch (a private function), the
    block runs unchanged. The results are the same bit for bit.
    """
    with _PAGES.held():
        yield


_HEAP_STATE: dict[str, Any] = {}
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h
HEAP_KEPT_BYTES = 1 << 30
"""Free memory the C heap keeps for reuse inside :func:`reused_heap` [bytes]."""
HEAP_MMAP_BYTES = 8 << 20
"""Allocations up to this size come from the C heap inside :func:`reused_heap` [bytes];
larger ones are mapped on their own: those are a long run's kept states and outputs,
which need fresh pages either way (18 scenarios of 3600 s: 153 500 page faults against
157 700 with glibc's largest threshold, 32 MiB)."""
HEAP_TRIM_BYTES = 2 * HEAP_MMAP_BYTES
"""The trim threshold after :func:`reused_heap` [bytes]: twice the mapping threshold, as
glibc's adaptive rule sets it once it has seen an array of that size freed."""


def _libc() -> Any:
    """The C library's ``mallopt`` and ``malloc_trim`` where they are glibc's, else None."""
    if "libc" not in _HEAP_STATE:
        libc = None
        try:
            import ctypes
            import sys

            if sys.platform.startswith("linux"):
                candidate = ctypes.CDLL(None)
                if hasattr(candidate, "mallopt") and hasattr(candidate, "malloc_trim"):
                    libc = candidate
        except (OSError, AttributeError):
            libc = None
        _HEAP_STATE["libc"] = libc
    return _HEAP_STATE["libc"]


@contextmanager
def reused_heap() -> Iterator[None]:
    """Run the block with the C heap keeping the memory numpy frees for its next arrays,
    then give it back; set by the first of nested or concurrent users, undone by the last.
    A forked child inherits the setting.

    Why: glibc returns a freed array of more than its (adaptive) threshold to the system,
    and the next one of that size starts on fresh pages, each zeroed by the kernel at its
    first write (a page fault of 3-4 µs on the 2-core VM, which also streams the 4 KiB of
    zeros). A batch of scenarios makes and drops such arrays many times: the wind records'
    blocks of Eq. (22), the runs' wind rows. 18 scenarios of 300 s took 22 500 page faults
    and 0.07 s of kernel time of 0.41 s in one process; inside this block they take the
    results' own pages only (``ersa bench`` (b2), benchmarks/README.md). Afterwards the
    free memory is given back, and the heap keeps the thresholds glibc's adaptive rule
    would have after an array of :data:`HEAP_MMAP_BYTES` (mapped above it, trimmed
    above twice it; a first ``mallopt`` ends the adaptation for the process). Elsewhere
    than glibc the block runs unchanged; the results are the same bit for bit either way.
    """
    with _HEAP.held():
        yield


def _heap_kept() -> None:
    libc = _libc()
    if libc is not None:
        libc.mallopt(_M_MMAP_THRESHOLD, HEAP_MMAP_BYTES)
        libc.mallopt(_M_TRIM_THRESHOLD, HEAP_KEPT_BYTES)


def _heap_back() -> None:
    libc = _libc()
    if libc is not None:
        libc.mallopt(_M_TRIM_THRESHOLD, HEAP_TRIM_BYTES)
        libc.malloc_trim(0)


_HEAP = _ProcessSetting(_heap_kept, _heap_back)


SOLVED = "optimal"
"""The one cvxpy status ersa accepts as a solution: ``optimal_inaccurate`` is not a
certificate (an LMI "solved" inaccurately may be infeasible), so it counts as a failure."""


def solve_convex(problem: Any, options: dict | None = None,
                 fallback: dict | None = None) -> str:
    """Solve a cvxpy ``problem`` with Clarabel and return its status, never a warning.

    cvxpy warns ("Solution may be inaccurate ...") on an inaccurate solve; that status is
    returned like any other and reported in ersa's words (:func:`status_text`) by the
    caller, so the warning is silenced here and never reaches the user.

    Parameters
    ----------
    problem : cvxpy.Problem
    options : dict, optional
        Clarabel settings.
    fallback : dict, optional
        Settings to try again with when the solve with ``options`` stops with an error
        (an older Clarabel refuses a newer setting).

    Returns
    -------
    str
        cvxpy's status (``"optimal"``, ``"optimal_inaccurate"``, ``"infeasible"``, ...), or
        ``"solver error: <first line>"`` when the solver stopped with an exception.
    """
    import warnings

    import cvxpy as cp

    if fallback is not None:
        try:
            status = solve_convex(problem, options)
        except (ValueError, TypeError):  # a setting this Clarabel does not know
            status = "solver error"
        if not status.startswith("solver error"):
            return status
        options = fallback
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            problem.solve(solver=cp.CLARABEL, **(options or {}))
    except cp.error.SolverError as exc:  # never a bare solver exception to the user
        return f"solver error: {(str(exc) or 'failed').splitlines()[0]}"
    return str(problem.status)


def solved(status: str) -> bool:
    """Whether a :func:`solve_convex` status is a solution (``"optimal"`` only)."""
    return status == SOLVED


def status_text(status: str) -> str:
    """A :func:`solve_convex` status in ersa's words, for messages.

    Examples
    --------
    >>> status_text("optimal_inaccurate")
    'the solver stopped short of its accuracy (optimal_inaccurate), so nothing is certified'
    >>> status_text("infeasible")
    'infeasible'
    """
    if status.endswith("_inaccurate"):
        return f"the solver stopped short of its accuracy ({status}), so nothing is certified"
    if status.startswith("solver error"):
        return f"the solver stopped without a certificate ({status})"
    return status


@dataclass(frozen=True, eq=False)
class Scaling:
    """Diagonal scaling of the design models' states and inputs: x = diag(state) x̃,
    u = diag(input) ũ (:func:`balancing`).

    Attributes
    ----------
    state_names : tuple of str
        The states of :attr:`state` (the union over the models).
    state : numpy.ndarray
        Unit of each state in its SI unit (rad, m, rad/s, m/s, the lag states' own).
    input : numpy.ndarray
        Unit of each input in its SI unit.
    """

    state_names: tuple[str, ...]
    state: Any
    input: Any

    def of(self, names: Sequence[str]) -> Any:
        """The state units of ``names`` (a model's states, in its order)."""
        return self.state[[self.state_names.index(n) for n in names]]

    def scaled(self, model: Any) -> tuple[Any, Any, Any]:
        """(Ã, B̃_u, B̃_w) of ``model`` in the scaled units."""
        d = self.of(model.state_names)
        return (model.A * (1 / d)[:, None] * d[None, :],
                model.B_u * (1 / d)[:, None] * self.input[None, :], model.B_w / d[:, None])

    def unscale_gain(self, K_scaled: Any, names: Sequence[str]) -> Any:
        """The gain K [SI] on the states ``names`` of ũ = K̃ x̃: K = diag(input) K̃ diag(1/d)."""
        return self.input[:, None] * K_scaled / self.of(names)[None, :]


_SPREAD = 1e6  # largest ratio of two units; beyond it a state is decoupled, not small


def balancing(models: Sequence[Any],
              typical: dict[str, float] | None = None) -> Scaling:
    """Units of the states and inputs that balance the design models (before every SDP
    and NLP of the design).

    The matrix [[|A|, |B_u|], [|C|, 0]], summed over the models, is balanced by
    :func:`scipy.linalg.matrix_balance` (powers of two, no permutation): the feedback
    row |C| couples the measured states to the inputs, so a coordinate that feeds back
    nowhere in the open loop (ERA's free arm angles, whose columns of A are zero) is
    scaled by the way the inputs act on it rather than left arbitrary. The result is then
    multiplied by one common factor (a similarity: it changes neither Ã nor B̃ C̃) so that
    the largest ``typical`` magnitude is one scaled unit.

    Parameters
    ----------
    models : sequence of LinearModel
        Design models (:func:`ersa.design.design_models`): ``A``, ``B_u``, ``C_meas``,
        ``state_names``.
    typical : dict, optional
        Typical magnitudes of states by name, e.g. the initial-state box {"alpha": 0.0349}.

    Returns
    -------
    Scaling

    Examples
    --------
    >>> import ersa
    >>> from ersa.design import design_models
    >>> from ersa.numerics import balancing
    >>> models = design_models(ersa.load_config(ersa.example_path()), "rmd", speeds=[40.0])
    >>> s = balancing(models, {"alpha": 0.0349})
    >>> float(s.of(["alpha"])[0]) <= 0.0349  # the largest typical magnitude is one unit
    True
    """
    import numpy as np
    from scipy.linalg import matrix_balance  # here: scipy.linalg is slow to import

    names: list[str] = []
    for m in sorted(models, key=lambda m: -m.n_states):
        names += [n for n in m.state_names if n not in names]
    n, n_in = len(names), models[0].B_u.shape[1]
    M = np.zeros((n + n_in, n + n_in))
    for m in models:
        ix = [names.index(s) for s in m.state_names]
        M[np.ix_(ix, ix)] += np.abs(m.A)
        M[np.ix_(ix, range(n, n + n_in))] += np.abs(m.B_u)
        measured = (np.abs(m.C_meas).sum(axis=0) > 0).astype(float)  # u = K y reads these
        M[np.ix_(range(n, n + n_in), ix)] += measured[None, :]
    np.fill_diagonal(M, 0.0)  # balancing ignores the diagonal anyway
    _, (s, _) = matrix_balance(M, permute=False, separate=True)
    s = np.asarray(s, dtype=float)
    centre = math.exp(float(np.median(np.log(s))))
    s = np.clip(s, centre / _SPREAD, centre * _SPREAD)
    if typical:
        known = [(names.index(k), abs(v)) for k, v in typical.items() if k in names and v]
        if known:
            s = s * max(v / s[i] for i, v in known)
    return Scaling(tuple(names), s[:n], s[n:])


class _Opaque(Exception):
    """An object :func:`content_key` cannot see into (a function, a CasADi symbol)."""


def _feed(digest, obj: Any) -> None:
    if obj is None or isinstance(obj, bool | int | str | bytes):
        digest.update(f"{type(obj).__name__}:{obj!r};".encode())
    elif isinstance(obj, float):
        digest.update(f"f:{obj.hex()};".encode())  # exact: 0.1 + 0.2 is not 0.3
    elif isinstance(obj, complex):
        digest.update(f"c:{obj.real.hex()},{obj.imag.hex()};".encode())
    elif type(obj).__module__ == "numpy" or hasattr(obj, "__array_interface__"):
        import numpy as np

        array = np.asarray(obj)
        if array.dtype == object:
            digest.update(f"o{array.shape};".encode())
            for item in array.ravel():
                _feed(digest, item)
        else:
            digest.update(f"a:{array.dtype.str}{array.shape};".encode())
            digest.update(np.ascontiguousarray(array).tobytes())
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        kind = type(obj)
        # the class itself, not only its name: a class defined again (a notebook's cell,
        # a reloaded module) may derive other equations from the same fields
        digest.update(f"d:{kind.__module__}.{kind.__qualname__}#{id(kind)}(".encode())
        for item in dataclasses.fields(obj):
            if item.name.startswith("_"):  # a private cache (e.g. splines), not content
                continue
            digest.update(f"{item.name}=".encode())
            _feed(digest, getattr(obj, item.name))
        digest.update(b");")
    elif isinstance(obj, Mapping):
        digest.update(f"m:{type(obj).__qualname__}{{".encode())
        for key in sorted(obj, key=repr):
            _feed(digest, key)
            _feed(digest, obj[key])
        digest.update(b"};")
    elif isinstance(obj, tuple | list | frozenset | set):
        items = sorted(obj, key=repr) if isinstance(obj, frozenset | set) else obj
        digest.update(f"s:{type(obj).__name__}[".encode())
        for item in items:
            _feed(digest, item)
        digest.update(b"];")
    else:
        raise _Opaque(type(obj).__qualname__)


def content_key(*objects: Any) -> str | None:
    """A digest of the content of ``objects``, or None where one holds something whose
    content cannot be read (a function, a CasADi expression): then nothing may be cached.

    Two descriptions with equal fields (floats compared bit for bit, arrays by dtype, shape
    and bytes, dataclasses also by their class; a field whose name begins with ``_`` is a
    private cache and left out) have one key, whether or not they are the same objects;
    this is what lets a model be built once per description. A key holds for this process
    only (a class counts by its identity, so one defined anew is another description).

    Examples
    --------
    >>> import numpy as np
    >>> content_key((1.0, np.arange(3))) == content_key((1.0, np.arange(3)))
    True
    >>> content_key(0.1 + 0.2) == content_key(0.3), content_key(print)
    (False, None)
    """
    digest = hashlib.sha256()
    try:
        for obj in objects:
            _feed(digest, obj)
    except _Opaque:
        return None
    return digest.hexdigest()
