"""The p-k method on flutter derivatives, without any RFA (Starossek's complex notation).

The structure (deck, damper and linearised controller, no air) is linearised about its
equilibrium: ẋ = A_s x + B_f f with f the generalised forces on (h, α). With harmonic
aerodynamics of Eq. (14), f = πρv²b² S Q(k) S q (S = diag(1/b, 1)), every mode's
eigenvalue p of A(k) = A_s + B_f πρv²b² S Q(k) S C_q is iterated until its reduced
frequency k = |Im p| b / v is the one Q was evaluated at. At flutter p = iω, so the
critical speed is exact for the given derivatives.

Each mode starts from its own converged value at the neighbouring sweep speed; a fixed
point that does not settle falls back to a secant (then damped) iteration on k, and a mode
that still does not converge is reported, never raised. Static divergence is the speed at
which det(A(k → 0)) changes sign, i.e. the static aeroelastic stiffness
K_s − πρv²b² S Q(0) S turns singular (docs/theory.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ersa.config import Config, DerivativeAero, QuasiSteadyAero, TheodorsenAero
from ersa.errors import ErsaError
from ersa.flutter.continuation import ITERATIONS, Continued, correct
from ersa.flutter.modes import oscillatory_growth
from ersa.flutter.statespace import (
    FlutterResult,
    analyse_sweep,
    coupled_states,
    free_coordinates,
    free_states,
    operating_point,
    static_label,
    structural_labels,
    sweep_speeds,
)
from ersa.flutter.tracking import (
    REFINEMENTS,
    Assignment,
    Encounters,
    Modes,
    assign,
    assignment_cost,
    continue_modes,
    verdict,
)
from ersa.models.linear import forced
from ersa.models.system import BridgeModel, build_model
from ersa.rfa.approximation import RationalFunctionApproximation
from ersa.rfa.derivatives import FlutterDerivatives

TransferFunction = Callable[[float], np.ndarray]
"""Q(k) for a reduced frequency k, shape (2, 2) (or (n, 2, 2) for an array of n)."""

SOLVERS = ("continuation", "full")
"""The p-k solvers of :func:`pk_critical_speed`."""

K_STATIC = 1e-6
"""The reduced frequency that stands for k → 0: Q there is the static stiffness."""

AGREEMENT = 0.01
"""Relative difference between the RFA's state-space speed and p-k on the raw
derivatives above which ``flutter`` and ``verify`` warn."""


@dataclass(frozen=True)
class AeroTransfer:
    """Q(k) as p-k uses it, and where it comes from.

    ``kind`` is ``"derivatives"`` (a table, interpolated), ``"theodorsen"`` (closed
    form), ``"rfa"`` (the RFA evaluated: not independent of it) or ``"given"``;
    ``table`` is the data of a table (for its range of k).
    """

    q: Callable[[np.ndarray], np.ndarray]
    kind: str
    table: FlutterDerivatives | None = None


def structural_matrices(model: BridgeModel, state: np.ndarray | None = None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A_s, B_f and C_q of a model built without aerodynamics: C_q selects h and α, or
    a span model's modal coordinates (whose generalised forces f are the modal ones)."""
    if model.aerodynamics:
        raise ErsaError("p-k needs the structural model: build it with aerodynamics=False")
    n_f = model.rhs_forced.size1_in(1)
    A, B, _ = forced(model, 0.0, state)
    names = ("h", "alpha") if model.modal is None else \
        tuple(f"q_{m}" for m in model.modal.modes)
    C = np.zeros((n_f, model.n_states))
    for i, name in enumerate(names):
        C[i, model.index(name)] = 1.0
    return A, B, C


def _vectorised(transfer: TransferFunction) -> Callable[[np.ndarray], np.ndarray]:
    """``transfer`` called on an array of k at once, or point by point if it cannot."""
    def q(k: np.ndarray) -> np.ndarray:
        k = np.asarray(k, dtype=float)
        try:
            value = np.asarray(transfer(k), dtype=complex)
            if value.shape[:k.ndim] == k.shape and value.ndim == k.ndim + 2:
                return value
        except Exception:  # a scalar-only callable: fall back to one call per k
            pass
        values = [np.asarray(transfer(float(x)), dtype=complex) for x in k.ravel()]
        return np.array(values).reshape(k.shape + values[0].shape)
    return q


def _pointwise(table: FlutterDerivatives) -> Callable[[np.ndarray], np.ndarray]:
    """The table's Q(k) on the few k of a p-k iteration: its scalar fast path per k."""
    def q(k: np.ndarray) -> np.ndarray:
        k = np.asarray(k, dtype=float)
        if k.size > 8:
            return table.interpolate(k)
        return np.array([table.transfer(x) for x in k.ravel()]).reshape(k.shape + (2, 2))
    return q


def aero_transfer(aero, derivatives: FlutterDerivatives | None = None,
                  transfer: TransferFunction | None = None) -> AeroTransfer:
    """The Q(k) p-k evaluates for an ``[aero]`` description.

    Theodorsen's plate is evaluated in closed form at every k; an RFA by its own formula
    (so p-k then checks the eigenvalue analysis, not the fit); measured derivatives by
    their interpolant, with the data's range of k.
    """
    if transfer is not None:
        return AeroTransfer(_vectorised(transfer), "given")
    if derivatives is None and isinstance(aero, DerivativeAero):
        derivatives = aero.derivatives()
    if derivatives is not None:
        return AeroTransfer(_pointwise(derivatives), "derivatives", derivatives)
    if isinstance(aero, TheodorsenAero):
        return AeroTransfer(_vectorised(aero.transfer), "theodorsen")
    if isinstance(aero, QuasiSteadyAero):
        return AeroTransfer(_vectorised(aero.transfer), "quasi-steady")
    if isinstance(aero, RationalFunctionApproximation):
        return AeroTransfer(aero.evaluate, "rfa")
    raise TypeError(f"unknown aerodynamic model {type(aero).__name__}")


def _predicted(history: list, previous: Modes, v: float) -> np.ndarray:
    """The roots at v extrapolated along the speed from ``previous`` and the speed solved
    before it (where ``history`` holds both): the start of the iteration on k, one
    secant step closer than ``previous`` alone. Only the start: each mode still takes the
    root the assignment from ``previous`` gives it."""
    speeds = [i for i, (_, modes) in enumerate(history) if modes is previous]
    if not speeds or speeds[-1] == 0:
        return previous.values
    (v0, before), (v1, _) = history[speeds[-1] - 1], history[speeds[-1]]
    if v1 == v0 or before.values.shape != previous.values.shape or \
            before.converged is None or not np.all(before.converged & previous.converged):
        return previous.values
    return previous.values + (previous.values - before.values) * (v - v1) / (v1 - v0)


def pk_critical_speed(config: Config, damper=None, derivatives: FlutterDerivatives | None = None,
                      *, transfer: TransferFunction | None = None,
                      v_range: tuple[float, float] = (1.0, 100.0), v_step: float = 0.5,
                      gamma: float | None = None, tol: float = 0.01,
                      max_iterations: int = 100, solver: str = "continuation",
                      whole_curve: bool = False) -> FlutterResult:
    """Critical wind speed (flutter or static divergence) by the p-k method.

    Parameters
    ----------
    config : Config
        Section and air; ``config.aero`` supplies Q(k) unless given (see
        :func:`aero_transfer`).
    damper : str or Damper or None
        As for :func:`ersa.build_model`; its controller is linearised with it.
    derivatives : FlutterDerivatives, optional
        Tabulated derivatives, interpolated in k.
    transfer : callable, optional
        Q(k) directly (e.g. Theodorsen's closed form); overrides ``derivatives``.
    v_range, v_step, tol
        Searched speeds, sweep step and tolerance of the critical speed [m/s].
    max_iterations : int
        Iterations on k per mode and speed before it is reported as not converged.
    solver : {"continuation", "full"}
        ``"continuation"`` follows each mode's root in v by its eigenvalue derivative and a
        Newton corrector on that root alone (:mod:`ersa.flutter.continuation`), a full
        eigendecomposition only where a step is ambiguous even at the finest speed step;
        ``"full"`` (``--method pk-full``) iterates every mode on full eigendecompositions at
        every speed. Both assign the modes by the one tracker and give the same speeds.
    whole_curve : bool
        Sweep the whole range. By default the continuation stops at the first sweep speed
        past the first flutter (the divergence comes from det A(k → 0) over the whole
        range), so ``speeds`` and ``eigenvalues`` end there; ``"full"`` always sweeps it all.

    Examples
    --------
    >>> import ersa
    >>> from ersa.flutter import pk_critical_speed
    >>> result = pk_critical_speed(ersa.load_config(ersa.example_path()))
    >>> round(result.v_crit, 1), result.critical_mode, result.details["aero"]
    (39.1, 'torsion 1', 'rfa')
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    aero = aero_transfer(config.aero, derivatives, transfer)
    if config.structure is not None and transfer is None:
        from ersa.models.modal import lateral_transfer

        three = lateral_transfer(config) if np.any(config.structure.shapes[:, 2, :]) else None
        if three is not None:  # the lateral component with its derivatives (docs/span.md)
            aero = AeroTransfer(_vectorised(three), aero.kind, aero.table)
    q_of = aero.q
    model = build_model(config, damper, aerodynamics=False)
    x0 = operating_point(model, gamma)
    A_s, B_f, C_q = structural_matrices(model, x0)
    n_f = B_f.shape[1]
    keep = coupled_states(A_s + B_f @ np.ones((n_f, n_f)) @ C_q)
    A_s, B_f, C_q = A_s[np.ix_(keep, keep)], B_f[keep], C_q[:, keep]
    # A(v, k) = A_s + B_f Q C_q: first integrals of every Q (two generic ones and none)
    generic = np.random.default_rng(0).standard_normal((n_f, n_f))
    keep, reduction = free_states(model, keep, [A_s + B_f @ G @ C_q for G in (
        np.zeros((n_f, n_f)), np.ones((n_f, n_f)), generic)])
    A_s, B_f, C_q = reduction.apply(A_s), reduction.P @ B_f, C_q @ reduction.Q
    b, rho = config.section.half_width, config.air.density
    coupling = aero_coupling(config, B_f, C_q, q_of(np.array([1.0])).shape[-1])
    speeds = sweep_speeds(v_range, v_step)

    # the forces enter the rate rows and read the coordinates' columns only: the products
    # are formed on that block
    rows = _block_index(np.flatnonzero(np.any(coupling != 0, axis=(0, 1, 3))))
    cols = _block_index(np.flatnonzero(np.any(coupling != 0, axis=(0, 1, 2))))
    compact = coupling[:, :, rows][:, :, :, cols]
    n_x = A_s.shape[0]

    def spread(q: np.ndarray) -> np.ndarray:
        """Σ_ab q_ab W[a, b] for q (..., c, c): the full (..., N, N) matrices."""
        out = np.zeros(q.shape[:-2] + (n_x, n_x), dtype=complex)
        block = aero_matrices(q, compact)
        if isinstance(rows, slice) and isinstance(cols, slice):
            out[..., rows, cols] = block
        else:
            out[..., np.asarray(rows)[:, None], np.asarray(cols)[None, :]] = block
        return out

    def aero_part(v: float, k: np.ndarray) -> np.ndarray:
        """A(v, k) − A_s for each k, (m, N, N)."""
        with np.errstate(all="ignore"):  # reported below if not finite
            q = q_of(k)
        if not np.all(np.isfinite(q)):
            raise ErsaError(f"the aerodynamic transfer Q(k) is not finite at k = "
                            f"{float(np.ravel(k)[0]):.4g} ({aero.kind})")
        return spread(math.pi * rho * v**2 * b**2 * q)

    def matrices(v: float, k: np.ndarray) -> np.ndarray:
        return A_s + aero_part(v, k)

    values0, vectors0 = np.linalg.eig(A_s)
    osc = np.flatnonzero(values0.imag > 1e-9)
    if osc.size == 0:
        raise ErsaError("p-k found no oscillatory structural mode to follow")
    osc = osc[np.argsort(values0[osc].imag)]
    still_air = Modes(values0[osc], vectors0[:, osc])

    def k_of(p: np.ndarray, v: float) -> np.ndarray:
        return np.maximum(np.abs(p.imag) * b / v, K_STATIC)

    solved = [0, 0]  # eigenvalue problems and linear solves, for ersa bench

    def step(v: float, previous: Modes) -> tuple[Modes, Assignment]:
        """Each mode's p at v continued from ``previous`` (the modes at the speed before)
        by the fixed point k ← k(p(k)), accelerated by secant steps on r(k) = k(p(k)) − k,
        all modes at once. At every k each mode takes the eigenvalue the one-to-one
        assignment of all the previous modes gives it (ersa.flutter.tracking)."""
        n = previous.values.size
        p = np.array(previous.values, dtype=complex)
        vectors = np.array(previous.vectors, dtype=complex)
        ratio, partner = np.zeros(n), np.arange(n)
        k = k_of(_predicted(history, previous, v), v)
        done = np.zeros(n, dtype=bool)
        k_prev = np.full(n, np.nan)
        r_prev = np.full(n, np.nan)

        def identify(todo: np.ndarray, kk: np.ndarray) -> np.ndarray:
            values, vecs = np.linalg.eig(matrices(v, kk))
            # A(k) is complex: its roots have no exact conjugates and fewer than n may lie
            # in Im p ≥ 0, so all are candidates (a mirror root is 2|Im p| away)
            columns, ratios, partners = assign(assignment_cost(
                previous.values, previous.vectors, values, vecs, upper=False))
            rows = np.arange(todo.size)
            own = columns[rows, todo]
            vectors[:, todo] = vecs[rows, :, own].T
            ratio[todo], partner[todo] = ratios[rows, todo], partners[rows, todo]
            return values[rows, own]

        for _ in range(min(30, max_iterations)):
            todo = np.flatnonzero(~done)
            solved[0] += todo.size
            new = identify(todo, k[todo])
            g = k_of(new, v)
            r = g - k[todo]
            p[todo] = new
            done[todo[np.abs(r) <= 1e-10 + 1e-9 * g]] = True
            with np.errstate(divide="ignore", invalid="ignore"):
                secant = k[todo] - r * (k[todo] - k_prev[todo]) / (r - r_prev[todo])
            k_prev[todo], r_prev[todo] = k[todo], r
            k[todo] = np.where(np.isfinite(secant) & (secant > 0), secant, g)
            if done.all():
                break
        for j in np.flatnonzero(~done):  # a cycling or diverging secant: damped iteration
            index = np.array([j])
            p[j], done[j] = _secant(lambda kk, index=index: complex(
                identify(index, np.array([kk]))[0]),
                lambda pp: float(k_of(np.array([pp]), v)[0]), float(k[j]), max_iterations)
        modes = Modes(p, vectors, done)
        history[:] = [*history[-3:], (v, modes)]
        return modes, verdict(ratio, partner, vectors)

    history: list = []  # the last few (v, modes) solved, for the start of the next speed

    floor = v_step / 2**REFINEMENTS
    encounters = Encounters()
    scale = math.pi * rho * b**2

    def slopes_k(v: float, k: np.ndarray) -> np.ndarray:
        """∂A/∂k by a central difference of Q (Newton's Jacobian only: the roots do not
        depend on its accuracy)."""
        h = 1e-5 * k
        with np.errstate(all="ignore"):
            q = q_of(np.concatenate([k + h, k - h]))
        dq = (q[:k.size] - q[k.size:]) / (2 * h)[:, None, None]
        return spread(scale * v**2 * dq)

    fallbacks = [0]

    def fast(v: float, previous: Modes) -> tuple[Modes, Assignment]:
        """The modes at v continued from ``previous``: predicted by their tangents and
        corrected by Newton (ersa.flutter.continuation); accepted when the one tracker
        assigns the corrected roots to the modes one to one, the step halved where that
        assignment is not clear (continue_modes); otherwise solved in full (``step``)."""
        v0 = getattr(previous, "speed", 0.0)
        p, x = previous.values, previous.vectors
        if getattr(previous, "slopes", None) is not None:
            p, x = p + previous.slopes * (v - v0), x + previous.vector_slopes * (v - v0)
        p, x, slope, vector_slope, ok, count = correct(aero_part, slopes_k, A_s, v, b, p, x,
                                                       K_STATIC, min(ITERATIONS,
                                                                     max_iterations))
        solved[1] += count
        if ok.all() and np.all(p.imag > 0):
            columns, ratio, partner = assign(assignment_cost(previous.values,
                                                             previous.vectors, p, x))
            if np.all(columns == np.arange(p.size)):
                return Continued(p, x, ok, v, slope, vector_slope), verdict(ratio, partner, x)
        # Newton did not converge, or a root went to another mode: this step in full, whose
        # own assignment then refines the step as before (never costlier than the full sweep)
        fallbacks[0] += 1
        modes, found = step(v, previous)
        return Continued(modes.values, modes.vectors, modes.converged, v), found

    solve_at = fast if solver == "continuation" else step

    def advance(v0: float, modes: Modes, v1: float) -> Modes:
        return continue_modes(solve_at, v0, modes, v1, floor, encounters)

    states, v_prev, modes = [], 0.0, Continued(still_air.values, still_air.vectors)
    for v in speeds:
        modes = advance(v_prev, modes, float(v))
        states.append(modes)
        v_prev = float(v)
        # the question is answered at the first flutter: stop (divergence: det, below)
        if solver == "continuation" and not whole_curve and \
                oscillatory_growth(modes.values) > 0:
            break
    swept = len(states)
    tracked = np.array([m.values for m in states])
    converged = np.array([m.converged for m in states])
    labels = structural_labels(model, x0, keep, still_air.vectors, still_air.values.imag)
    tracker_labels, warnings = list(labels), []  # the tracker's order, before sorting
    order = np.argsort(tracked[0].imag, kind="stable")
    tracked, converged = tracked[:, order], converged[:, order]
    labels = [labels[j] for j in order]
    q0 = q_of(np.array([K_STATIC]))[0].real  # the static limit: real

    def static(v: float) -> np.ndarray:
        return A_s + math.pi * rho * v**2 * b**2 * np.einsum("ab,abxy->xy", q0, coupling)

    def continued(v: float, i: int) -> Modes:
        return advance(float(speeds[i - 1]), states[i - 1], v)

    flutter_values = np.array([oscillatory_growth(p) for p in tracked])
    det_values = np.array([np.linalg.det(static(v)) for v in speeds])
    if swept < speeds.size:  # past the first flutter: only the divergence is searched
        flutter_values = np.concatenate([flutter_values, np.full(speeds.size - swept,
                                                                 np.nan)])
        tracked = np.concatenate([tracked, np.full((speeds.size - swept, tracked.shape[1]),
                                                   np.nan)])
    details: dict = {"aero": aero.kind, "free_coordinates": free_coordinates(model, keep)}
    real_low = np.linalg.eigvals(static(speeds[0]))
    details["_real_unstable_at_lowest"] = bool(np.any(real_low[real_low.imag == 0].real > 0))
    if flutter_values[0] > 0 or details["_real_unstable_at_lowest"]:
        details["lowest_speed_reason"] = _pk_lowest_speed_reason(
            values0, tracked[0], labels, speeds[0], b, aero.table)
    if aero.kind == "rfa":
        details["note"] = ("p-k evaluates the RFA itself: it checks the eigenvalue analysis, "
                           "not the fit to any derivatives")

    def critical_at(v: float, i: int, kind: str) -> tuple[complex, dict | None, str | None]:
        label = None
        if kind == "divergence":
            values, vectors = np.linalg.eig(static(v))
            j = int(np.argmin(np.abs(values)))  # the root through zero
            label = static_label(model, keep, static(v), A_s)
        else:
            modes = continued(v, i)
            values, vectors = modes.values, modes.vectors
            j = int(np.argmax(np.where(values.imag > 0, values.real, -np.inf)))
        if model.modal is not None:  # a span model: the modes taking part
            from ersa.flutter.multimode import mode_participation, participating

            names = [model.state_names[i] for i in keep]
            shape, shares = mode_participation(model, names, vectors[:, j])
            details.update(mode_shares=shares, flutter_modes=participating(shares))
            return complex(values[j]), shape, label
        h, alpha = C_q @ vectors[:, j]
        shape = {"h/b": complex(h / b / alpha), "alpha": complex(1.0)} if alpha != 0 else \
            {"h/b": complex(1.0), "alpha": complex(0.0)}
        return complex(values[j]), shape, label

    result = analyse_sweep("pk", speeds, tracked, labels, flutter_values,
                           lambda v, i: oscillatory_growth(continued(v, i).values),
                           det_values,
                           lambda v, i: float(np.linalg.det(static(v))), tol, critical_at,
                           model.damper_name, details, warnings)
    k_crit = k_flutter = None
    if result.v_crit is not None:
        k_crit = 2 * math.pi * result.frequency_hz * b / result.v_crit  # 0 for divergence
    if result.kind == "flutter":
        k_flutter = k_crit
    elif result.v_flutter is not None:  # flutter above a divergence: its own k
        p = continued(result.v_flutter, int(np.searchsorted(speeds, result.v_flutter))).values
        j = int(np.argmax(np.where(p.imag > 0, p.real, -np.inf)))
        k_flutter = float(k_of(p[j:j + 1], result.v_flutter)[0])
    details["k_crit"], details["k_flutter"] = k_crit, k_flutter
    details["eigenproblems"] = solved[0]
    details["pk_solver"] = solver
    details["linear_solves"] = solved[1]
    details["full_steps"] = fallbacks[0]
    if swept < speeds.size:  # the sweep as solved: up to the first flutter
        result = dataclasses.replace(result, speeds=speeds[:swept],
                                     eigenvalues=result.eigenvalues[:swept])
        speeds, tracked = speeds[:swept], tracked[:swept]
    last = len(speeds) if result.v_crit is None else int(np.searchsorted(speeds, result.v_crit))
    extra = list(encounters.warnings(tracker_labels, "p-k", result))
    stuck = [(labels[j], speeds[:last][~converged[:last, j]]) for j in range(len(labels))
             if not converged[:last, j].all()]
    for label, where in stuck:
        extra.append(f"p-k did not converge for {label} at {where.size} speed(s) from "
                     f"{where[0]:g} m/s; its values there are the last iterate")
    if aero.table is not None:
        details["k_range_data"] = [aero.table.k_min, aero.table.k_max]
        upto = max(last, 1)
        k_seen = np.abs(tracked[:upto].imag) * b / speeds[:upto, None]
        k_seen = k_seen[tracked[:upto].imag > 0]
        note = aero.table.range_note(k_seen.min(), k_seen.max()) if k_seen.size else None
        if note and k_flutter:  # a divergence has k = 0: no flutter frequency to place
            inside = aero.table.k_min <= k_flutter <= aero.table.k_max
            note += (f"; the flutter frequency (k = {k_flutter:.3g}, "
                     f"V* = {math.pi / k_flutter:.3g})"
                     + (" lies inside the data" if inside else " lies OUTSIDE the data"))
        if note:
            extra.append(note)
    # p-k follows every root that oscillates in still air: another can only come from a
    # real still-air root (a controller's), so the continuation looks only then
    real_roots = values0.size > 2 * osc.size
    grows = _untracked_growth(speeds[:last], tracked[:last], step, matrices, k_of) \
        if real_roots or solver == "full" else None
    if grows is not None:
        details["untracked_unstable_from"] = grows
        extra.append(f"a root that does not oscillate without wind (e.g. a heavily damped "
                     f"controller mode) oscillates and grows from {grows:g} m/s: p-k follows "
                     "only the modes that oscillate in still air; compare the state space")
    if not extra:
        return result
    return dataclasses.replace(result, warnings=result.warnings + tuple(extra))


def _block_index(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice when it is a contiguous run (fast assignment), else itself."""
    if index.size and np.all(np.diff(index) == 1):
        return slice(int(index[0]), int(index[-1]) + 1)
    return index


def aero_matrices(q: np.ndarray, coupling: np.ndarray) -> np.ndarray:
    """Σ_ab q_ab W[a, b] for complex q (..., c, c) and the real coupling W (c, c, r, s):
    two real matrix products (an einsum of the complex q with W is ten times slower)."""
    q = np.asarray(q, dtype=complex)
    if np.iscomplexobj(coupling):
        return np.einsum("...ab,abxy->...xy", q, coupling)
    c, rows, cols = coupling.shape[0], coupling.shape[2], coupling.shape[3]
    flat = q.reshape(-1, c * c)
    W = coupling.reshape(c * c, rows * cols)
    out = (flat.real @ W) + 1j * (flat.imag @ W)
    return out.reshape(q.shape[:-2] + (rows, cols))


def aero_coupling(config: Config, B_f: np.ndarray, C_q: np.ndarray, components: int = 2
                  ) -> np.ndarray:
    """W[a, b] with A(k) = A_s + πρv²b² Σ_ab Q_ab(k) W[a, b], shape (c, c, n_x, n_x).

    W[a, b] = B_f X[a, b] C_q with X of :func:`generalised_coupling`, so each iteration
    stays one eigenvalue problem of the structure's size.
    """
    return np.einsum("xm,abmn,ny->abxy", B_f, generalised_coupling(config, components), C_q)


def generalised_coupling(config: Config, components: int = 2) -> np.ndarray:
    """X[a, b], shape (c, c, n_F, n_F): the generalised self-excited forces are
    πρv²b² Σ_ab Q_ab(k) X[a, b] q on the generalised coordinates q (h, α; a span's modal
    coordinates). For the section X[a, b] = S e_a e_bᵀ S, S = diag(1/b, 1); for a span
    model the strip integrals I_ab = ∫ φs,a φs,b dx (docs/span.md)."""
    if config.structure is not None:
        from ersa.flutter.multimode import strip_integrals

        return strip_integrals(config, components)
    S = np.diag([1.0 / config.section.half_width, 1.0])
    return np.einsum("ma,bn->abmn", S, S)


def _untracked_growth(speeds: np.ndarray, tracked: np.ndarray, step, matrices, k_of
                      ) -> float | None:
    """The first sweep speed at which an oscillating root that p-k does not follow (it is
    real in still air) grows, once iterated to its own k; ``None`` if none does.

    At each speed the eigenvalues of A(k) at the lowest tracked k not assigned to a tracked
    mode (ersa.flutter.tracking) are candidates; only those in the right half-plane are
    iterated (rarely any).
    """
    if tracked.shape[1] == 0:
        return None
    for v, modes in zip(speeds, tracked, strict=True):
        values, vectors = np.linalg.eig(matrices(v, k_of(modes[:1], v))[0])
        osc = values.imag > 1e-9
        values, vectors = values[osc], vectors[:, osc]
        if values.size <= modes.size:
            continue
        followed = np.zeros(values.size, dtype=bool)
        followed[assign(assignment_cost(modes, None, values))[0]] = True
        others = np.flatnonzero(~followed & (values.real > 0))
        if others.size == 0:
            continue
        roots = step(float(v), Modes(values[others], vectors[:, others]))[0]
        apart = np.min(np.abs(roots.values[:, None] - modes[None, :]), axis=1) > \
            1e-6 * np.maximum(np.abs(roots.values), 1.0)
        if np.any(roots.converged & apart & (roots.values.real > 0)
                  & (roots.values.imag > 1e-9)):
            return float(v)
    return None


def _secant(eigenvalue: Callable[[float], complex], k_of: Callable[[complex], float],
            k: float, max_iterations: int) -> tuple[complex, bool]:
    """Solve k = k(p(k)) by the secant method on r(k) = k(p(k)) − k, damped where the
    secant step leaves k > 0 or fails to shrink |r|: for a fixed point that cycles."""
    p = eigenvalue(k)
    r = k_of(p) - k
    k_prev, r_prev = k, r
    k = k + 0.5 * r
    for _ in range(max_iterations):
        p = eigenvalue(k)
        r = k_of(p) - k
        if abs(r) <= 1e-10 + 1e-9 * k:
            return p, True
        step = -r * (k - k_prev) / (r - r_prev) if r != r_prev else 0.5 * r
        if not math.isfinite(step) or k + step <= 0 or abs(r) > abs(r_prev):
            step = 0.5 * r
        k_prev, r_prev = k, r
        k = max(k + step, K_STATIC)
    return p, False


def _pk_lowest_speed_reason(still_air: np.ndarray, modes: np.ndarray, labels: list[str],
                            v: float, b: float, table: FlutterDerivatives | None) -> str:
    if np.max(still_air.real) > 0:
        return ("the structure with its controller is unstable without wind (an eigenvalue "
                f"of the structure grows at {np.max(still_air.real):+.3g} 1/s)")
    if np.max(modes.real) > 0:
        j = int(np.argmax(modes.real))
        growth = f"mode {labels[j]} grows at {modes[j].real:+.3g} 1/s"
        k = abs(modes[j].imag) * b / v
        if table is not None and k > table.k_max:
            # at low speed p-k reads the table far below its V*: the growth is extrapolated
            v_in = abs(modes[j].imag) * b / table.k_max
            return (f"{growth} where p-k reads the derivatives at V* = {math.pi / k:.3g}, "
                    f"below the data's V* >= {math.pi / table.k_max:.3g}: the growth comes "
                    f"from the '{table.extrapolation}' extrapolation, not from the data; the "
                    f"mode reaches the data at about {v_in:.0f} m/s: start the speed range "
                    "there")
        return (f"{growth}; the critical speed is below the range: lower the start of the "
                "speed range")
    return "a non-oscillating root grows (statically unstable at the lowest speed)"


def compare_with_pk(v_statespace: float | None, v_pk: float | None
                    ) -> tuple[float | None, str | None]:
    """The relative difference of the RFA's state-space speed from p-k on the raw
    derivatives, and a one-line warning when it exceeds :data:`AGREEMENT` (or only one of
    the two methods finds a critical speed)."""
    a, b = v_statespace, v_pk
    if (a is None) != (b is None):
        return None, (f"the RFA's state-space analysis and p-k on the raw derivatives "
                      f"disagree: {'none' if a is None else f'{a:.2f} m/s'} against "
                      f"{'none' if b is None else f'{b:.2f} m/s'}; check the fit")
    if a is None or b is None:
        return None, None
    difference = abs(a - b) / b
    if difference <= AGREEMENT:
        return difference, None
    return difference, (f"the RFA's state-space speed {a:.2f} m/s differs from p-k on the "
                        f"raw derivatives ({b:.2f} m/s) by {100 * difference:.1f} % (> "
                        f"{100 * AGREEMENT:g} %): the fit misses the data near the flutter "
                        "frequency")


def derivative_check(config: Config, damper, statespace: FlutterResult, *,
                     v_range: tuple[float, float] | None = None, v_step: float = 0.5,
                     gamma: float | None = None, pk: FlutterResult | None = None
                     ) -> dict | None:
    """p-k on the raw measured derivatives beside the RFA's state-space speed.

    Returns ``None`` unless ``config.aero`` holds derivatives; otherwise
    ``{"v_crit_pk": …, "kind_pk": …, "relative_difference": …, "warning": str or None}``
    with a warning when the two speeds differ by more than :data:`AGREEMENT`. ``pk``
    passes a p-k result on the same derivatives and speeds already computed, so that it
    is not solved twice.
    """
    if not isinstance(config.aero, DerivativeAero):
        return None
    try:
        if pk is None:
            pk = pk_critical_speed(config, damper, v_range=v_range or statespace.v_range,
                                   v_step=v_step, gamma=gamma)
    except ErsaError as exc:  # the state-space answer stands; say why p-k has none
        return {"v_crit_pk": None, "kind_pk": None, "relative_difference": None,
                "warning": f"p-k on the raw derivatives failed: {exc}", "pk_warnings": []}
    difference, warning = compare_with_pk(statespace.v_crit, pk.v_crit)
    return {"v_crit_pk": pk.v_crit, "kind_pk": pk.kind, "relative_difference": difference,
            "warning": warning, "pk_warnings": list(pk.warnings)}
